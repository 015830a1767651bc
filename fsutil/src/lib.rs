//! Small file helpers: atomic writes (write to a temporary file, then rename),
//! so that a killed process never leaves a half-written file behind; sealed
//! JSON, so that a run's saved state edited by hand is noticed on resume;
//! size-limited reads; and the one-writer lock of a run folder. None of them
//! follows a symbolic link or writes over a special file where it creates or
//! replaces a file ([`check_replaceable`]).
//!
//! The rule for sealed files (`state.json`, searcher snapshots,
//! `trainer.json`, `agent.json`, `result.json`, `grid.json`): the reader
//! refuses a file whose content does not match its seal, and a file with
//! no seal at all, since a seal that can be deleted guards nothing. The one
//! exception is a format that once had no seal and says its version: a file
//! that declares a version from before the seal is read as it is
//! ([`read_json_sealed_since`]; `agent.json` version 1, the shipped
//! policies). A file that belongs to one run (a searcher snapshot) names
//! that run inside its sealed part ([`write_json_sealed_for`]), so another
//! run's file, sealed as it may be, is refused.
//!
//! Every failure is an [`FsError`] that names the path and the problem.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;
use sha2::{Digest, Sha256};

/// What went wrong with a file or folder: always its path and the problem.
#[derive(Debug, thiserror::Error)]
pub enum FsError {
    /// The file system refused an operation on `path`. (The OS error is
    /// part of the message, not a `source`, so that a chain printed with
    /// `{:#}` does not show it twice.)
    #[error("{path}: {error}")]
    Io {
        /// The path being read or written.
        path: PathBuf,
        /// The underlying error.
        error: std::io::Error,
    },
    /// `path` is not what this program can read or write there: corrupt,
    /// changed after it was written, another run's, a link or a special
    /// file where a regular one must be, a file where a folder must be.
    #[error("{path}: {problem}")]
    Refused {
        /// The file or folder refused.
        path: PathBuf,
        /// Why, and what to do about it.
        problem: String,
    },
    /// The run folder `dir` is locked by another process ([`RunLock`]).
    #[error(
        "run folder {dir} is in use by {holder} (lock file {lock}): one run folder has one \
         writer; wait for that run to end or stop it, or use another folder"
    )]
    InUse {
        /// The run folder.
        dir: PathBuf,
        /// Its lock file.
        lock: PathBuf,
        /// Who holds it: `process <pid>`, or that its pid is not written yet.
        holder: String,
    },
}

impl FsError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        FsError::Io {
            path: path.into(),
            error,
        }
    }

    /// A refusal of `path`, with the problem.
    pub fn refused(path: impl Into<PathBuf>, problem: impl Into<String>) -> Self {
        FsError::Refused {
            path: path.into(),
            problem: problem.into(),
        }
    }
}

/// Result type of the file utilities.
pub type Result<T, E = FsError> = std::result::Result<T, E>;

/// The key under which [`write_json_sealed`] keeps the checksum.
pub const SEAL_KEY: &str = "sha256_of_the_rest";

/// SHA-256 (hex) of an object's canonical text: compact JSON with the keys in
/// sorted order (serde_json's maps are sorted), without [`SEAL_KEY`].
fn seal_of(object: &serde_json::Map<String, serde_json::Value>) -> String {
    let text = serde_json::to_string(object).unwrap_or_default();
    format!("{:x}", Sha256::digest(text.as_bytes()))
}

/// The key under which [`write_json_sealed_for`] names the run a file
/// belongs to, inside the sealed part.
pub const OWNER_KEY: &str = "sealed_for";

/// Writes `value` (which must serialize as a JSON object) to `path` as
/// pretty JSON, atomically, with a SHA-256 of the rest of the object under
/// [`SEAL_KEY`]. [`read_json_sealed`] checks it, so a run that resumes from
/// the file knows it resumes from what it wrote, not from a hand edit. (A
/// guard against mistakes, not against someone who recomputes the hash.)
pub fn write_json_sealed<T: Serialize>(path: impl AsRef<Path>, value: &T) -> Result<()> {
    write_sealed(path.as_ref(), value, None)
}

/// [`write_json_sealed`], with `owner` (a run id) under [`OWNER_KEY`] in
/// the sealed part: [`read_json_sealed_for`] refuses the file in any other
/// run, so a sealed file copied from another run folder is not taken.
pub fn write_json_sealed_for<T: Serialize>(
    path: impl AsRef<Path>,
    value: &T,
    owner: &str,
) -> Result<()> {
    write_sealed(path.as_ref(), value, Some(owner))
}

fn write_sealed<T: Serialize>(path: &Path, value: &T, owner: Option<&str>) -> Result<()> {
    let bad = |e: String| FsError::refused(path, e);
    let mut object = match serde_json::to_value(value).map_err(|e| bad(e.to_string()))? {
        serde_json::Value::Object(o) => o,
        _ => return Err(bad("only a JSON object can be sealed".into())),
    };
    if let Some(owner) = owner {
        object.insert(OWNER_KEY.into(), owner.into());
    }
    let seal = seal_of(&object);
    object.insert(SEAL_KEY.into(), seal.into());
    let text = serde_json::to_string_pretty(&object).map_err(|e| bad(e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

/// Which files without a seal a reader still takes: none
/// ([`read_json_sealed`]), or those whose integer field `key` declares a
/// format version below `first_sealed`, written before the format had a
/// seal ([`read_json_sealed_since`]).
#[derive(Clone, Copy)]
struct Unsealed<'a> {
    key: &'a str,
    first_sealed: u64,
}

/// Reads a file written by [`write_json_sealed`], refusing it when its
/// content no longer matches its seal (it was edited by hand, or is
/// damaged), and when it has no seal at all: a seal that could be deleted
/// would guard nothing. (Files of formats that once had no seal are read
/// with [`read_json_sealed_since`].)
pub fn read_json_sealed<T: DeserializeOwned>(path: impl AsRef<Path>) -> Result<T> {
    let object = read_sealed(path.as_ref(), None, None)?;
    from_object(path.as_ref(), object)
}

/// [`read_json_sealed`] for a format whose field `version_key` says its
/// version and whose versions below `first_sealed` were written without a
/// seal: such a file is read as it is; any other without a seal is refused.
pub fn read_json_sealed_since<T: DeserializeOwned>(
    path: impl AsRef<Path>,
    version_key: &str,
    first_sealed: u64,
) -> Result<T> {
    let unsealed = Unsealed {
        key: version_key,
        first_sealed,
    };
    let object = read_sealed(path.as_ref(), Some(unsealed), None)?;
    from_object(path.as_ref(), object)
}

/// Reads a file written by [`write_json_sealed_for`] for `owner`: sealed
/// as [`read_json_sealed`] requires, and naming `owner` under
/// [`OWNER_KEY`]. A file of another run, or of none, is refused.
pub fn read_json_sealed_for<T: DeserializeOwned>(path: impl AsRef<Path>, owner: &str) -> Result<T> {
    let object = read_sealed(path.as_ref(), None, Some(owner))?;
    from_object(path.as_ref(), object)
}

fn from_object<T: DeserializeOwned>(
    path: &Path,
    object: serde_json::Map<String, serde_json::Value>,
) -> Result<T> {
    serde_json::from_value(serde_json::Value::Object(object))
        .map_err(|e| FsError::refused(path, format!("corrupt: {e}")))
}

/// The object of a sealed file, its seal checked (and removed), and its
/// owner checked (and removed) when `owner` is given.
fn read_sealed(
    path: &Path,
    unsealed: Option<Unsealed<'_>>,
    owner: Option<&str>,
) -> Result<serde_json::Map<String, serde_json::Value>> {
    let bad = |e: String| FsError::refused(path, e);
    let bytes = read_limited(path, MAX_DATA_BYTES).map_err(|e| FsError::io(path, e))?;
    let value: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| bad(format!("corrupt: {e}")))?;
    let serde_json::Value::Object(mut object) = value else {
        return Err(bad("corrupt: not a JSON object".into()));
    };
    match object.remove(SEAL_KEY) {
        Some(recorded) if recorded.as_str() == Some(seal_of(&object).as_str()) => {}
        Some(_) => {
            return Err(bad(format!(
                "was changed after this program wrote it (its content no longer matches its \
                 {SEAL_KEY}): a file is read only as this program wrote it; restore the file, or \
                 start a new run"
            )));
        }
        None => {
            let old = unsealed.and_then(|u| {
                let version = object.get(u.key)?.as_u64()?;
                (version < u.first_sealed).then_some(version)
            });
            if old.is_none() || owner.is_some() {
                return Err(bad(format!(
                    "has no {SEAL_KEY}: this program seals the file when it writes it, so one \
                     without a seal was edited (the seal removed) or is not this program's{}; \
                     restore the file, or start a new run",
                    unsealed.map_or(String::new(), |u| format!(
                        " (only files of {} below {} were written without one)",
                        u.key, u.first_sealed
                    ))
                )));
            }
        }
    }
    if let Some(owner) = owner {
        match object.remove(OWNER_KEY) {
            Some(v) if v.as_str() == Some(owner) => {}
            found => {
                return Err(bad(format!(
                    "belongs to {} and not to this run ({owner}): a run resumes only from files \
                     it wrote itself; restore this run's file, or start a new run",
                    found
                        .as_ref()
                        .and_then(|v| v.as_str())
                        .map_or("no run".to_string(), |o| format!("run {o}"))
                )));
            }
        }
    }
    Ok(object)
}

/// The most this program reads from a settings file (TOML: configs,
/// profiles, grid files): far above any real one, far below a mistake.
pub const MAX_SETTINGS_BYTES: u64 = 4 << 20;
/// The most this program reads from a data file given on the command line
/// (a starts file, an ONNX model).
pub const MAX_DATA_BYTES: u64 = 512 << 20;

/// Reads at most `limit` bytes of `path`: a larger file, or an endless
/// stream (`/dev/zero`, a pipe that never closes), is an error once `limit`
/// is passed, before more memory is taken. Opening a named pipe does not
/// wait for a writer. The error is an [`std::io::Error`] (kind
/// `InvalidData`) that says the limit, for the caller to name the file.
pub fn read_limited(path: impl AsRef<Path>, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    // Blocking again for the reads: O_NONBLOCK was only for the open.
    // SAFETY: fcntl on a descriptor this function owns, with valid flags.
    unsafe {
        let fd = file.as_raw_fd();
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
    let mut bytes = Vec::new();
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "larger than {} MiB, the most this program reads from such a file",
                limit >> 20
            ),
        ));
    }
    Ok(bytes)
}

/// [`read_limited`] as UTF-8 text.
pub fn read_text_limited(path: impl AsRef<Path>, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_limited(path, limit)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text ({e})"),
        )
    })
}

/// A settings file (TOML) as text: a regular file of at most
/// [`MAX_SETTINGS_BYTES`]. A named pipe or a device is refused (an empty
/// pipe would read as a file of defaults), as is a larger file.
pub fn read_settings(path: impl AsRef<Path>) -> std::io::Result<String> {
    let path = path.as_ref();
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "is {}, not a regular file: a settings file must be one",
                kind_of(&meta)
            ),
        ));
    }
    read_text_limited(path, MAX_SETTINGS_BYTES)
}

/// What a path is when it is not a regular file, for refusals.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a named pipe"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Refuses a `path` that this program would replace or truncate but that
/// is not a regular file (a symbolic link, a named pipe, a device, a
/// folder): writing over it would replace a file elsewhere, or a special
/// file, with a regular one. A path that does not exist is fine.
pub fn check_replaceable(path: &Path) -> Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_file() => Ok(()),
        Ok(meta) => Err(FsError::refused(
            path,
            format!(
                "is {}, not a regular file; refusing to write over it (give the path of a new or \
                 regular file)",
                kind_of(&meta)
            ),
        )),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(FsError::io(path, e)),
    }
}

/// Opens `path` for writing without following a symbolic link: created
/// (or, with `append`, opened at its end; otherwise truncated) only where
/// it is a regular file or new. A named pipe, a device or a link in its
/// place is refused with an error that names it, rather than written into
/// or through. For files written as a stream (logs, event files, images);
/// whole files go through [`write_atomic`].
pub fn open_for_writing(path: impl AsRef<Path>, append: bool) -> Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    let path = path.as_ref();
    check_replaceable(path)?;
    let mut options = std::fs::OpenOptions::new();
    options
        .create(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK);
    if append {
        options.append(true);
    } else {
        options.write(true).truncate(true);
    }
    let file = options.open(path).map_err(|e| FsError::io(path, e))?;
    // Checked again on what was opened: something may have been put there
    // between the check and the open.
    let meta = file.metadata().map_err(|e| FsError::io(path, e))?;
    if !meta.file_type().is_file() {
        return Err(FsError::refused(
            path,
            format!(
                "is {}, not a regular file; refusing to write into it",
                kind_of(&meta)
            ),
        ));
    }
    Ok(file)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// flushed to disk, then renamed over `path`. Creates the parent folder.
///
/// The temporary file has a unique name and is created exclusively
/// (`O_EXCL`, `O_NOFOLLOW`), so that nothing planted under that name is
/// followed or reused; it is removed when the write fails. `path` itself
/// must be a regular file or new ([`check_replaceable`]): a symbolic link,
/// a named pipe or a device given as an output is refused, not replaced.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    static TEMPS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let path = path.as_ref();
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    create_folder(dir)?;
    check_replaceable(path)?;
    let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tmp = dir.join(format!(
        ".{file_name}.tmp{}-{}-{nanos:08x}",
        std::process::id(),
        TEMPS.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(FsError::io(&tmp, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        FsError::io(path, e)
    })
}

/// Creates the folder `dir` (and its parents); where a part of it is a
/// file, the error names that file rather than only "File exists".
pub fn create_folder(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| {
        let blocker = dir
            .ancestors()
            .find(|a| std::fs::metadata(a).is_ok_and(|m| !m.is_dir()));
        match blocker {
            Some(file) if !file.as_os_str().is_empty() => FsError::refused(
                dir,
                format!(
                    "cannot be created: {} is a file, not a folder",
                    file.display()
                ),
            ),
            _ => FsError::io(dir, e),
        }
    })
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
/// A second writer gets an [`FsError::InUse`] that names the folder and
/// the holder's pid.
#[derive(Debug)]
pub struct RunLock {
    file: std::fs::File,
    path: PathBuf,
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
        create_folder(dir)?;
        let path = dir.join(Self::FILE_NAME);
        // Opened without following a link and without truncating: a lock
        // file planted as a link to another file must not empty that file.
        check_replaceable(&path)?;
        let mut file = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
                .open(&path)
                .map_err(|e| FsError::io(&path, e))?
        };
        let meta = file.metadata().map_err(|e| FsError::io(&path, e))?;
        if !meta.file_type().is_file() {
            return Err(FsError::refused(
                &path,
                format!(
                    "is {}, not a regular file; a run folder's lock must be one (remove it)",
                    kind_of(&meta)
                ),
            ));
        }
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(FsError::InUse {
                    dir: dir.to_owned(),
                    holder: holder_of(&path),
                    lock: path,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(FsError::refused(
                    &path,
                    format!(
                        "cannot lock the run folder ({e}); a run folder needs a file system \
                         with file locks (flock)"
                    ),
                ));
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
        let io = |e| FsError::io(&path, e);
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

/// Who holds the lock file `path`: its pid, read from the file (retried
/// briefly: the holder writes it just after locking).
fn holder_of(path: &Path) -> String {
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
    match pid {
        Some(pid) => format!("process {pid}"),
        None => "another process (its pid is not written yet)".into(),
    }
}

/// `path` made absolute with its links resolved, for comparing paths: the
/// longest part that exists is canonicalised and the rest (not yet
/// created) appended, so an output that does not exist yet compares too.
fn resolved(path: &Path) -> std::path::PathBuf {
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_owned());
    let mut existing = absolute.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(canonical) = std::fs::canonicalize(existing) {
            return rest.iter().rev().fold(canonical, |p, n| p.join(n));
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_owned());
                existing = parent;
            }
            _ => return absolute,
        }
    }
}

/// Whether writing `output` would write over `input` or into it: the same
/// file or folder (through any links, `..` or a hard link), or a path
/// inside the folder `input`. A command refuses such an output, whatever
/// `--force` says: it would destroy what it is reading.
pub fn writes_over(output: &Path, input: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(a), Ok(b)) = (std::fs::metadata(output), std::fs::metadata(input))
        && a.dev() == b.dev()
        && a.ino() == b.ino()
    {
        return true;
    }
    let (output, input) = (resolved(output), resolved(input));
    output == input || output.starts_with(&input)
}
