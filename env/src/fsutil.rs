//! Small file helpers: atomic writes (write to a temporary file, then rename),
//! so that a killed process never leaves a half-written file behind; sealed
//! JSON, so that a run's saved state edited by hand is noticed on resume;
//! and the one-writer lock of a run folder.

use std::io::Write;
use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;
use sha2::{Digest, Sha256};

use crate::error::{EnvError, Result};

/// The key under which [`write_json_sealed`] keeps the checksum.
pub const SEAL_KEY: &str = "sha256_of_the_rest";

/// SHA-256 (hex) of an object's canonical text: compact JSON with the keys in
/// sorted order (serde_json's maps are sorted), without [`SEAL_KEY`].
fn seal_of(object: &serde_json::Map<String, serde_json::Value>) -> String {
    let text = serde_json::to_string(object).unwrap_or_default();
    format!("{:x}", Sha256::digest(text.as_bytes()))
}

/// Writes `value` (which must serialize as a JSON object) to `path` as
/// pretty JSON, atomically, with a SHA-256 of the rest of the object under
/// [`SEAL_KEY`]. [`read_json_sealed`] checks it, so a run that resumes from
/// the file knows it resumes from what it wrote, not from a hand edit. (A
/// guard against mistakes, not against someone who recomputes the hash.)
pub fn write_json_sealed<T: Serialize>(path: impl AsRef<Path>, value: &T) -> Result<()> {
    let path = path.as_ref();
    let bad = |e: String| EnvError::Other(format!("{}: {e}", path.display()));
    let mut object = match serde_json::to_value(value).map_err(|e| bad(e.to_string()))? {
        serde_json::Value::Object(o) => o,
        _ => return Err(bad("only a JSON object can be sealed".into())),
    };
    let seal = seal_of(&object);
    object.insert(SEAL_KEY.into(), seal.into());
    let text = serde_json::to_string_pretty(&object).map_err(|e| bad(e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

/// Reads a file written by [`write_json_sealed`], refusing it when its
/// content no longer matches its seal (it was edited by hand, or is damaged).
/// A file without a seal (written by an earlier version) is read as it is.
pub fn read_json_sealed<T: DeserializeOwned>(path: impl AsRef<Path>) -> Result<T> {
    let path = path.as_ref();
    let bad = |e: String| EnvError::Other(format!("{}: {e}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| EnvError::io(path, e))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("corrupt: {e}")))?;
    let serde_json::Value::Object(mut object) = value else {
        return Err(bad("corrupt: not a JSON object".into()));
    };
    if let Some(recorded) = object.remove(SEAL_KEY)
        && recorded.as_str() != Some(seal_of(&object).as_str())
    {
        return Err(bad(format!(
            "was changed after this program wrote it (its content no longer matches its {SEAL_KEY}): \
             a run resumes only from the state it saved itself; restore the file, or start a new run"
        )));
    }
    serde_json::from_value(serde_json::Value::Object(object))
        .map_err(|e| bad(format!("corrupt: {e}")))
}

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

/// The exclusive lock of a run folder: one writer per folder.
///
/// [`RunLock::acquire`] creates (or opens) `<dir>/run.lock`, takes an
/// exclusive `flock` on it without waiting, and writes the process id into
/// it. The kernel releases the lock when the process ends, however it ends
/// (a crash or SIGKILL included), so a lock file left behind by a dead
/// process is stale, not held: the next [`RunLock::acquire`] takes it and
/// reports the dead holder's pid in [`RunLock::stale_holder`]. Dropping the
/// lock empties the file (a clean release) and unlocks it. The file itself
/// stays: deleting it would let a third process lock a new file while a
/// second still holds the old one.
///
/// A second writer gets an [`EnvError::Other`] that names the folder and
/// the holder's pid.
#[derive(Debug)]
pub struct RunLock {
    file: std::fs::File,
    path: std::path::PathBuf,
    stale: Option<u32>,
}

impl RunLock {
    /// The lock file's name inside a run folder.
    pub const FILE_NAME: &'static str = "run.lock";

    /// Locks the run folder `dir` (creating it), or fails at once naming the
    /// process that holds it.
    pub fn acquire(dir: impl AsRef<Path>) -> Result<RunLock> {
        use std::io::{Read, Seek};
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|e| EnvError::io(dir, e))?;
        let path = dir.join(Self::FILE_NAME);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| EnvError::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(EnvError::Other(held_message(dir, &path)));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(EnvError::Other(format!(
                    "{}: cannot lock the run folder ({e}); a run folder needs a file system with \
                     file locks (flock)",
                    path.display()
                )));
            }
        }
        // Ours now: a pid left in the file is a holder that died without releasing it.
        let mut previous = String::new();
        let _ = file.read_to_string(&mut previous);
        let stale = previous
            .trim()
            .parse::<u32>()
            .ok()
            .filter(|&pid| pid != std::process::id());
        let io = |e| EnvError::io(&path, e);
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        file.sync_all().map_err(io)?;
        Ok(RunLock { file, path, stale })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The pid of a previous holder that ended without releasing the lock
    /// (a crash or a kill), if the lock file named one.
    pub fn stale_holder(&self) -> Option<u32> {
        self.stale
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
    }
}

/// The error text for a folder another process holds: its pid, read from
/// the lock file (retried briefly: the holder writes it just after locking).
fn held_message(dir: &Path, path: &Path) -> String {
    let mut pid = None;
    for _ in 0..20 {
        pid = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| t.trim().parse::<u32>().ok());
        if pid.is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let holder = match pid {
        Some(pid) => format!("process {pid}"),
        None => "another process (its pid is not written yet)".into(),
    };
    format!(
        "run folder {} is in use by {holder} (lock file {}): one run folder has one writer; wait \
         for that run to end or stop it, or use another folder",
        dir.display(),
        path.display()
    )
}
