//! Small file helpers: atomic writes (write to a temporary file, then rename),
//! so that a killed process never leaves a half-written file behind.

use std::io::Write;
use std::path::Path;

use crate::error::{EnvError, Result};

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over `path`. Creates the parent folder.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| EnvError::io(dir, e))?;
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = dir.join(format!(".{file_name}.tmp{}", std::process::id()));
    let mut f = std::fs::File::create(&tmp).map_err(|e| EnvError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| EnvError::io(&tmp, e))?;
    f.sync_all().map_err(|e| EnvError::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| EnvError::io(path, e))
}
