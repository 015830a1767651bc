//! The candle device an agent's networks compute on (`device = "cpu" |
//! "cuda" | "metal"` in the `[agent]` and `[ppo]` sections).

use serde::{Deserialize, Serialize};

use crate::error::{AgentError, Result};

/// A candle device.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceKind {
    /// The CPU.
    #[default]
    Cpu,
    /// The first CUDA GPU (needs a build with the `cuda` feature).
    Cuda,
    /// The first Metal GPU (needs a build with the `metal` feature, on macOS).
    Metal,
}

impl std::fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DeviceKind::Cpu => "cpu",
            DeviceKind::Cuda => "cuda",
            DeviceKind::Metal => "metal",
        })
    }
}

impl std::str::FromStr for DeviceKind {
    type Err = AgentError;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "cpu" => Ok(DeviceKind::Cpu),
            "cuda" => Ok(DeviceKind::Cuda),
            "metal" => Ok(DeviceKind::Metal),
            _ => Err(AgentError::setting(
                "device",
                s,
                "must be 'cpu', 'cuda' or 'metal'",
            )),
        }
    }
}

impl DeviceKind {
    /// The cargo feature of `robocraft-agents` a build needs for this
    /// device, when that build lacks it (`None`: this build has it).
    pub fn missing_feature(self) -> Option<&'static str> {
        match self {
            DeviceKind::Cpu => None,
            DeviceKind::Cuda => (!cfg!(feature = "cuda")).then_some("cuda"),
            DeviceKind::Metal => (!cfg!(feature = "metal")).then_some("metal"),
        }
    }

    /// Whether this build can open the device; the error names the setting
    /// `field`, the missing cargo feature and the command that builds with it.
    pub fn ensure_built(self, field: &str) -> Result<()> {
        match self.missing_feature() {
            None => Ok(()),
            Some(feature) => Err(AgentError::setting(
                field,
                self,
                format!(
                    "this build has no {self} support (the `{feature}` feature of \
                     robocraft-agents): build with `cargo build --release -p robocraft \
                     --features robocraft-agents/{feature}`{}, or use device cpu",
                    if self == DeviceKind::Metal {
                        " on macOS"
                    } else {
                        ""
                    }
                ),
            )),
        }
    }

    /// The candle device, or an error naming the setting `field` and saying
    /// which build feature or hardware it needs.
    pub fn device(self, field: &str) -> Result<candle_core::Device> {
        self.ensure_built(field)?;
        let fail = |why: String| {
            AgentError::setting(field, self, format!("{why}, or use device = \"cpu\""))
        };
        match self {
            DeviceKind::Cpu => Ok(candle_core::Device::Cpu),
            DeviceKind::Cuda => candle_core::Device::new_cuda(0)
                .map_err(|e| fail(format!("the first CUDA GPU cannot be opened ({e})"))),
            DeviceKind::Metal => candle_core::Device::new_metal(0)
                .map_err(|e| fail(format!("the first Metal GPU cannot be opened ({e})"))),
        }
    }
}

/// Sets candle's CPU thread settings that the environment leaves unset:
/// `CANDLE_NUM_THREADS=1` and `RAYON_NUM_THREADS` = the cores this process
/// may use (rayon's own default, so rayon's pools do not change).
///
/// Why, measured on the shared two-core machine (CrossQ on candle at
/// [512, 512, 256], batch 256, `docs/candle_backend.md`): candle 0.11
/// asks for its thread count in every matrix product, and with
/// `RAYON_NUM_THREADS` unset that re-reads `/proc/cpuinfo` each time (a
/// fifth of the update); and its element-wise ops hand work to a pool of
/// `CANDLE_NUM_THREADS − 1` threads that spin while they wait, which on
/// cores other processes also use costs it a factor of eight (1.9 updates/s
/// against 15.8 with the pool off). Element-wise ops on one thread, matrix
/// products on every core, is the fastest of the settings measured.
///
/// # Safety
/// It writes environment variables: call it before the process starts
/// any thread (first thing in `main`), as no other thread may read the
/// environment meanwhile.
pub unsafe fn default_candle_threads() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: the caller guarantees that no other thread runs.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        // SAFETY: as above.
        unsafe { std::env::set_var("RAYON_NUM_THREADS", cores.to_string()) };
    }
}
