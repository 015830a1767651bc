//! # robocraft-python
//!
//! The `robocraft._robocraft` extension module behind the `robocraft`
//! Python package (pyo3; built as an abi3 wheel by maturin, see
//! `python/pyproject.toml` and `docs/python.md`). It holds the Rust side of
//! what Python sees; the Gymnasium classes themselves are thin Python
//! (`python/robocraft/`) over these:
//!
//! - [`env::RustEnv`]: one [`FallRecoveryEnv`], stepped with the GIL released;
//! - [`vector::RustVectorEnv`]: a [`VectorEnv`] of them on Rust threads,
//!   NumPy arrays in and out, Gymnasium 1.x autoreset modes;
//! - [`design::RustDesignSpace`]: a robot's design space, its morphologies
//!   compiled through a [`MorphologyCache`] into a [`MorphologyStore`];
//! - [`policy::RustPolicy`]: a checkpoint's or an ONNX file's actor acting on
//!   batches, and [`policy::evaluate`], the Rust evaluator over designs.
//!
//! Every error is a Python exception naming the problem ([`errors`]); a
//! panic in Rust becomes pyo3's `PanicException`, never an abort.
//!
//! [`FallRecoveryEnv`]: robocraft_env::fall_recovery::FallRecoveryEnv
//! [`VectorEnv`]: robocraft_env::vector::VectorEnv
//! [`MorphologyCache`]: robocraft_env::morphology::MorphologyCache
//! [`MorphologyStore`]: robocraft_env::morphology::MorphologyStore

use pyo3::prelude::*;

pub mod design;
pub mod env;
pub mod errors;
pub mod options;
pub mod policy;
pub mod vector;

/// The extension module.
#[pymodule]
fn _robocraft(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<env::RustEnv>()?;
    m.add_class::<env::RustRenderer>()?;
    m.add_class::<vector::RustVectorEnv>()?;
    m.add_class::<design::RustDesignSpace>()?;
    m.add_class::<policy::RustPolicy>()?;
    m.add_function(wrap_pyfunction!(policy::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(env::rust_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(options::available_robots, m)?)?;
    m.add_function(wrap_pyfunction!(options::assets_dir, m)?)?;
    Ok(())
}
