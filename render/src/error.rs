//! Errors of rendering and encoding: each names what failed (the file, the
//! flag's value, the missing system package) so that a user can act on it.

use std::path::{Path, PathBuf};

/// What to install (Debian/Ubuntu) when MuJoCo's offscreen renderer cannot
/// open an EGL context: GLVND's libEGL, Mesa's EGL vendor library and Mesa's
/// DRI drivers (llvmpipe, software rasterisation). A render loads these and
/// their dependencies only (libGL, libOpenGL and libGLES are not used).
pub const EGL_PACKAGES: &str = "libegl1 libegl-mesa0 libgl1-mesa-dri";

/// An error of this crate.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No EGL context could be opened (no libEGL, no vendor library, no device).
    #[error(
        "MuJoCo's offscreen renderer could not open an EGL context ({detail}); rendering needs EGL \
         and Mesa's drivers (software rasterisation works with no GPU and no display): on \
         Debian/Ubuntu `apt-get install {EGL_PACKAGES}`, or run `scripts/setup-render.sh` (it \
         installs them as root, otherwise prints this list). Everything but `render`/`video` \
         works without them"
    )]
    NoEgl {
        /// What EGL or glutin answered.
        detail: String,
    },
    /// Rendering was turned off with `ROBOCRAFT_RENDER=off`.
    #[error("rendering is turned off (ROBOCRAFT_RENDER={0}); unset it to render")]
    Disabled(String),
    /// The renderer failed after it was set up.
    #[error("rendering failed: {0}")]
    Renderer(String),
    /// A model could not be built or does not fit the state given.
    #[error("{0}")]
    Model(String),
    /// A bad argument (names the setting and the value).
    #[error("{name} = {value}: {message}")]
    Invalid {
        /// The setting.
        name: String,
        /// Its value.
        value: String,
        /// What is wrong and what would do.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Encoding an image or video failed.
    #[error("encoding {path}: {message}")]
    Encode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Decoding an image or video failed.
    #[error("decoding {path}: {message}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The environment failed (loading a robot, stepping, a fall).
    #[error(transparent)]
    Env(#[from] robocraft_env::EnvError),
}

/// A file utility's error arrives as the env error that wraps it, as
/// everything the env crate reports does.
impl From<robocraft_fsutil::FsError> for RenderError {
    fn from(e: robocraft_fsutil::FsError) -> Self {
        Self::Env(e.into())
    }
}

impl RenderError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, e: std::io::Error) -> Self {
        Self::Io {
            path: path.to_owned(),
            message: e.to_string(),
        }
    }

    /// A bad value of setting `name`.
    pub fn invalid(name: &str, value: impl ToString, message: impl Into<String>) -> Self {
        Self::Invalid {
            name: name.into(),
            value: value.to_string(),
            message: message.into(),
        }
    }
}

/// Result type of this crate.
pub type Result<T, E = RenderError> = std::result::Result<T, E>;
