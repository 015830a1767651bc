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

impl DeviceKind {
    /// The candle device, or an error naming the setting `field` and saying
    /// which build feature or hardware it needs.
    pub fn device(self, field: &str) -> Result<candle_core::Device> {
        let fail = |why: String| {
            AgentError::setting(field, self, format!("{why}, or use device = \"cpu\""))
        };
        match self {
            DeviceKind::Cpu => Ok(candle_core::Device::Cpu),
            DeviceKind::Cuda if !cfg!(feature = "cuda") => Err(fail(
                "this build has no CUDA support: build with `--features robocraft-agents/cuda`"
                    .into(),
            )),
            DeviceKind::Metal if !cfg!(feature = "metal") => Err(fail(
                "this build has no Metal support: build with `--features robocraft-agents/metal` on macOS"
                    .into(),
            )),
            DeviceKind::Cuda => candle_core::Device::new_cuda(0)
                .map_err(|e| fail(format!("the first CUDA GPU cannot be opened ({e})"))),
            DeviceKind::Metal => candle_core::Device::new_metal(0)
                .map_err(|e| fail(format!("the first Metal GPU cannot be opened ({e})"))),
        }
    }
}
