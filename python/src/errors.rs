//! Rust errors as Python exceptions: bad input (a wrong action, an unknown
//! robot, a bad setting, a model MuJoCo refuses) is a `ValueError`, a
//! missing file an `OSError`, a call out of order, a diverged simulation or
//! a failed worker a `RuntimeError`; the message is the Rust error's, which names the
//! problem.

use pyo3::PyErr;
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use robocraft_agents::AgentError;
use robocraft_env::EnvError;
use robocraft_fsutil::FsError;

/// An env error as the Python exception a Gymnasium user expects.
pub fn env_err(e: EnvError) -> PyErr {
    let message = e.to_string();
    match e {
        EnvError::ActionLength { .. }
        | EnvError::NonFiniteAction { .. }
        | EnvError::UnknownRobot { .. }
        | EnvError::Mujoco { .. }
        | EnvError::Model { .. }
        | EnvError::MissingElement { .. }
        | EnvError::Profile { .. }
        | EnvError::InvalidSetting { .. }
        | EnvError::Policy(_)
        // Mostly a malformed argument: a design point of another length,
        // a start state of another model, an env index out of range.
        | EnvError::Other(_) => PyValueError::new_err(message),
        EnvError::Io { .. } | EnvError::Fs(FsError::Io { .. }) => PyOSError::new_err(message),
        // A file refused (corrupt, changed, a link or a special file) or a
        // run folder in use: bad input, as before the file utilities had
        // their own crate.
        EnvError::Fs(_) => PyValueError::new_err(message),
        _ => PyRuntimeError::new_err(message),
    }
}

/// An agent error (checkpoints, shapes) as a Python exception.
pub fn agent_err(e: AgentError) -> PyErr {
    match e {
        AgentError::Env(e) => env_err(e),
        AgentError::Checkpoint { .. }
        | AgentError::Config { .. }
        | AgentError::Shape { .. }
        | AgentError::InvalidSetting { .. } => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// An ONNX import error as a Python exception.
pub fn onnx_err(e: robocraft_onnx::OnnxError) -> PyErr {
    match e {
        robocraft_onnx::OnnxError::Io { .. } => PyOSError::new_err(e.to_string()),
        robocraft_onnx::OnnxError::Agent(e) => agent_err(e),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A rendering error as a Python exception (no EGL: a `RuntimeError`
/// naming the packages to install).
pub fn render_err(e: robocraft_render::RenderError) -> PyErr {
    match e {
        robocraft_render::RenderError::Invalid { .. } => PyValueError::new_err(e.to_string()),
        _ => PyRuntimeError::new_err(e.to_string()),
    }
}

/// A `ValueError` with `message`.
pub fn value_err(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}
