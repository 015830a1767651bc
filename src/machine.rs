//! `machine.json` in a run folder: the machine and binary each session of
//! the run used (CPU model, the SIMD features detected at run time, the
//! matrix-multiply kernels they select, threads, the binary's version), so
//! that a result that differs on another machine can be traced to it.
//!
//! Why it matters (docs/reproducibility.md): the same seed gives the same
//! run, bit for bit, with the same binary on the same CPU family; across
//! families the float reductions of the SIMD kernels (gemm's AVX-512 and
//! AVX2/FMA paths sum in different orders) round differently, and the
//! differences grow through training into different digits of the results.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// File name of the record in a run folder.
pub const MACHINE_FILE: &str = "machine.json";

/// Largest `machine.json` read back (a run has a handful of sessions).
const READ_LIMIT: u64 = 1 << 20;

/// One session's machine and binary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MachineRecord {
    /// What ran (`codesign`, `codesign --resume`, `train`).
    pub command: String,
    /// When the session started (seconds since the Unix epoch).
    pub started_unix: u64,
    /// The CPU's model name (`/proc/cpuinfo`), or "unknown".
    pub cpu_model: String,
    /// The target architecture the binary was built for.
    pub arch: String,
    /// The SIMD features detected at run time that change results.
    pub cpu_features: BTreeMap<String, bool>,
    /// The matrix-multiply kernels gemm picks on this CPU.
    pub gemm_kernels: String,
    /// Threads the run was configured with.
    pub threads: usize,
    /// Hardware threads the OS offers.
    pub available_parallelism: usize,
    /// The binary's package version.
    pub binary_version: String,
    /// The binary's size in bytes (`None`: it could not be read), which
    /// together with the version tells two builds apart.
    pub binary_bytes: Option<u64>,
}

impl MachineRecord {
    /// This machine, for a session of `command` on `threads` threads.
    pub fn detect(command: &str, threads: usize) -> Self {
        let features = detected_features();
        Self {
            command: command.to_string(),
            started_unix: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            cpu_model: cpu_model(),
            arch: std::env::consts::ARCH.to_string(),
            gemm_kernels: gemm_kernels(&features).to_string(),
            cpu_features: features,
            threads,
            available_parallelism: std::thread::available_parallelism().map_or(1, |n| n.get()),
            binary_version: env!("CARGO_PKG_VERSION").to_string(),
            binary_bytes: std::env::current_exe()
                .and_then(std::fs::metadata)
                .map(|m| m.len())
                .ok(),
        }
    }
}

/// The file: one record per session, oldest first.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MachineFile {
    /// The sessions.
    pub sessions: Vec<MachineRecord>,
}

/// [`record_session`], a failure only warned about: the record is
/// informative and must not stop a run.
pub fn record_session_or_warn(dir: &Path, command: &str, threads: usize) {
    if let Err(e) = record_session(dir, command, threads) {
        eprintln!("robocraft: no machine record in {}: {e:#}", dir.display());
    }
}

/// Adds this session's record to `dir/machine.json` (written atomically).
/// A file that cannot be read as one is replaced, with a warning: the
/// record is informative and must not stop a run.
pub fn record_session(dir: &Path, command: &str, threads: usize) -> anyhow::Result<()> {
    let path = dir.join(MACHINE_FILE);
    let mut file = MachineFile::default();
    if path.exists() {
        match robocraft_fsutil::read_text_limited(&path, READ_LIMIT)
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str::<MachineFile>(&t).map_err(|e| e.to_string()))
        {
            Ok(f) => file = f,
            Err(e) => eprintln!(
                "robocraft: {}: not a machine record ({e}); writing a new one",
                path.display()
            ),
        }
    }
    file.sessions.push(MachineRecord::detect(command, threads));
    let text = serde_json::to_string_pretty(&file)?;
    robocraft_fsutil::write_atomic(&path, text.as_bytes())?;
    Ok(())
}

/// The features gemm's and the compiler's SIMD paths depend on.
fn detected_features() -> BTreeMap<String, bool> {
    let mut f = BTreeMap::new();
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    {
        f.insert(
            "sse4.2".into(),
            std::arch::is_x86_feature_detected!("sse4.2"),
        );
        f.insert("avx".into(), std::arch::is_x86_feature_detected!("avx"));
        f.insert("avx2".into(), std::arch::is_x86_feature_detected!("avx2"));
        f.insert("fma".into(), std::arch::is_x86_feature_detected!("fma"));
        f.insert(
            "avx512f".into(),
            std::arch::is_x86_feature_detected!("avx512f"),
        );
    }
    #[cfg(target_arch = "aarch64")]
    {
        f.insert(
            "neon".into(),
            std::arch::is_aarch64_feature_detected!("neon"),
        );
    }
    f
}

/// The kernels gemm 0.19 dispatches to (`gemm-common`'s `init_gemm_fn`,
/// built with the workspace's `x86-v4` feature): AVX-512 when `avx512f` is
/// detected, else FMA (the AVX2 kernels) when `fma` is, else scalar.
fn gemm_kernels(features: &BTreeMap<String, bool>) -> &'static str {
    let has = |k: &str| features.get(k).copied().unwrap_or(false);
    if has("avx512f") {
        "avx512f"
    } else if has("fma") {
        "fma (avx2)"
    } else if has("neon") {
        "neon"
    } else {
        "scalar"
    }
}

/// The first `model name` of `/proc/cpuinfo`.
fn cpu_model() -> String {
    robocraft_fsutil::read_text_limited("/proc/cpuinfo", READ_LIMIT)
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sessions_are_appended_and_a_bad_file_is_replaced() {
        let tmp = tempfile::tempdir().unwrap();
        record_session(tmp.path(), "codesign", 2).unwrap();
        record_session(tmp.path(), "codesign --resume", 3).unwrap();
        let text = std::fs::read_to_string(tmp.path().join(MACHINE_FILE)).unwrap();
        let f: MachineFile = serde_json::from_str(&text).unwrap();
        assert_eq!(f.sessions.len(), 2);
        assert_eq!(f.sessions[1].command, "codesign --resume");
        assert_eq!(f.sessions[1].threads, 3);
        let s = &f.sessions[0];
        assert_eq!(s.binary_version, env!("CARGO_PKG_VERSION"));
        // The kernel path follows the features detected.
        assert_eq!(s.gemm_kernels, gemm_kernels(&s.cpu_features));
        #[cfg(target_arch = "x86_64")]
        assert!(s.cpu_features.contains_key("avx512f") && s.cpu_features.contains_key("fma"));
        std::fs::write(tmp.path().join(MACHINE_FILE), "not json").unwrap();
        record_session(tmp.path(), "train", 1).unwrap();
        let text = std::fs::read_to_string(tmp.path().join(MACHINE_FILE)).unwrap();
        let f: MachineFile = serde_json::from_str(&text).unwrap();
        assert_eq!(f.sessions.len(), 1);
    }

    #[test]
    fn gemm_kernels_follow_gemms_dispatch_order() {
        let f = |pairs: &[(&str, bool)]| -> BTreeMap<String, bool> {
            pairs.iter().map(|(k, v)| (k.to_string(), *v)).collect()
        };
        assert_eq!(
            gemm_kernels(&f(&[("avx512f", true), ("fma", true)])),
            "avx512f"
        );
        assert_eq!(
            gemm_kernels(&f(&[("avx512f", false), ("fma", true)])),
            "fma (avx2)"
        );
        assert_eq!(gemm_kernels(&f(&[("fma", false)])), "scalar");
    }
}
