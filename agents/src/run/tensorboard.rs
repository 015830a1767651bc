//! TensorBoard scalars: a small event-file writer and reader.
//!
//! The design card names `tensorboard-rs`; it is unmaintained, pulls in a
//! protobuf stack and some of its methods panic, so this module writes the
//! format itself. An event file is a sequence of TFRecords,
//!
//! ```text
//! u64 length (LE) · u32 masked CRC32C(length bytes) · data · u32 masked CRC32C(data)
//! ```
//!
//! with `masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8`, each record a
//! serialised `tensorflow.Event` protobuf: `wall_time` (field 1, double),
//! `step` (2, int64) and either `file_version` (3, the first record,
//! `"brain.Event:2"`) or a `Summary` (5) holding `Value`s with a `tag` (1,
//! string) and a `simple_value` (2, float). Those few fields are encoded by
//! hand. [`read_scalars`] decodes them back (the tests use it, and it checks
//! every CRC).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use crate::error::{AgentError, Result};

/// A destination for training scalars.
pub trait ScalarSink: Send {
    /// Records `value` under `tag` at `step`.
    fn scalar(&mut self, tag: &str, step: u64, value: f64);
    /// Pushes buffered records to storage.
    fn flush(&mut self);
}

/// The CRC-32C (Castagnoli) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0x82F6_3B78
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    let mut crc = !0u32;
    for &b in data {
        crc = table[((crc ^ b as u32) & 0xff) as usize] ^ (crc >> 8);
    }
    !crc
}

/// TFRecord's masked CRC.
pub fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn length_delimited(out: &mut Vec<u8>, tag: u8, bytes: &[u8]) {
    out.push(tag);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// Encodes an `Event` holding a summary with one scalar.
fn scalar_event(wall_time: f64, step: u64, tag: &str, value: f32) -> Vec<u8> {
    let mut v = Vec::with_capacity(tag.len() + 8);
    length_delimited(&mut v, 0x0a, tag.as_bytes());
    v.push(0x15);
    v.extend_from_slice(&value.to_le_bytes());
    let mut summary = Vec::with_capacity(v.len() + 2);
    length_delimited(&mut summary, 0x0a, &v);
    let mut e = Vec::with_capacity(summary.len() + 24);
    e.push(0x09);
    e.extend_from_slice(&wall_time.to_le_bytes());
    e.push(0x10);
    varint(&mut e, step);
    length_delimited(&mut e, 0x2a, &summary);
    e
}

fn version_event(wall_time: f64) -> Vec<u8> {
    let mut e = Vec::new();
    e.push(0x09);
    e.extend_from_slice(&wall_time.to_le_bytes());
    length_delimited(&mut e, 0x1a, b"brain.Event:2");
    e
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// Writes one TensorBoard event file (see the module docs).
pub struct EventWriter {
    path: PathBuf,
    out: BufWriter<File>,
    failed: bool,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<seconds>.<host>.<pid>` (a new file
    /// each time: TensorBoard reads all the files of a folder, so a resumed
    /// run adds one).
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| AgentError::io(dir, e))?;
        let host = std::fs::read_to_string("/etc/hostname")
            .ok()
            .map(|h| h.trim().to_string())
            .filter(|h| {
                !h.is_empty()
                    && h.chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.')
            })
            .unwrap_or_else(|| "robocraft".into());
        let secs = now() as u64;
        let mut n = 0;
        let path = loop {
            let p = dir.join(format!(
                "events.out.tfevents.{secs}.{host}.{}.{n}",
                std::process::id()
            ));
            if std::fs::symlink_metadata(&p).is_err() {
                break p;
            }
            n += 1;
        };
        // A new file, created exclusively: never one planted under its name.
        let file = {
            use std::os::unix::fs::OpenOptionsExt;
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .custom_flags(libc::O_NOFOLLOW)
                .open(&path)
                .map_err(|e| AgentError::io(&path, e))?
        };
        let mut w = Self {
            path,
            out: BufWriter::new(file),
            failed: false,
        };
        w.record(&version_event(now()))?;
        w.out.flush().map_err(|e| AgentError::io(&w.path, e))?;
        Ok(w)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut rec = Vec::with_capacity(data.len() + 16);
        rec.extend_from_slice(&len);
        rec.extend_from_slice(&masked_crc(&len).to_le_bytes());
        rec.extend_from_slice(data);
        rec.extend_from_slice(&masked_crc(data).to_le_bytes());
        self.out
            .write_all(&rec)
            .map_err(|e| AgentError::io(&self.path, e))
    }

    /// Writes one scalar.
    pub fn add_scalar(&mut self, tag: &str, step: u64, value: f32) -> Result<()> {
        self.record(&scalar_event(now(), step, tag, value))
    }
}

impl ScalarSink for EventWriter {
    /// Logging must not stop training: the first write error is reported on
    /// stderr and logging stops.
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        if self.failed {
            return;
        }
        if let Err(e) = self.add_scalar(tag, step, value as f32) {
            eprintln!("TensorBoard logging stopped: {e}");
            self.failed = true;
        }
    }

    fn flush(&mut self) {
        if !self.failed && self.out.flush().is_err() {
            self.failed = true;
        }
    }
}

impl Drop for EventWriter {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

/// An [`EventWriter`] shared between the trainer (which logs through it)
/// and the run loop (which flushes it before each checkpoint, so that a
/// checkpoint never holds a step whose scalars are still in a buffer).
#[derive(Clone)]
pub struct SharedWriter(std::sync::Arc<std::sync::Mutex<EventWriter>>);

impl SharedWriter {
    /// Shares `writer`.
    pub fn new(writer: EventWriter) -> Self {
        Self(std::sync::Arc::new(std::sync::Mutex::new(writer)))
    }

    /// Pushes every buffered record to the file, or says why it cannot.
    pub fn flush_now(&self) -> Result<()> {
        let mut w = self.0.lock().unwrap_or_else(|p| p.into_inner());
        w.out.flush().map_err(|e| AgentError::io(&w.path, e))
    }
}

impl ScalarSink for SharedWriter {
    fn scalar(&mut self, tag: &str, step: u64, value: f64) {
        let mut w = self.0.lock().unwrap_or_else(|p| p.into_inner());
        w.scalar(tag, step, value);
    }

    fn flush(&mut self) {
        let mut w = self.0.lock().unwrap_or_else(|p| p.into_inner());
        ScalarSink::flush(&mut *w);
    }
}

/// The event files of `dir` (`events.out.tfevents.*`), in name order.
pub fn event_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| AgentError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("events.out.tfevents."))
        })
        .collect();
    files.sort();
    Ok(files)
}

/// The step of an encoded `Event` (0 when it has none, as the version record).
fn event_step(data: &[u8]) -> Option<u64> {
    let mut r = Reader { b: data, at: 0 };
    let mut step = 0;
    while !r.done() {
        if let (2, Field::Varint(v)) = r.field()? {
            step = v;
        }
    }
    Some(step)
}

/// Makes the event files of a run folder end at `step`, for a run resumed
/// from its checkpoint at `step`: records of later steps (written by the
/// session that was killed after that checkpoint, which the resumed
/// session writes again) are dropped, and so is a record cut short by the
/// kill. Files are rewritten atomically, untouched when nothing is dropped.
/// Returns how many records were dropped.
pub fn truncate_after(dir: &Path, step: u64) -> Result<usize> {
    let mut dropped = 0;
    if !dir.is_dir() {
        return Ok(0);
    }
    for path in event_files(dir)? {
        let bytes = std::fs::read(&path).map_err(|e| AgentError::io(&path, e))?;
        let mut kept = Vec::with_capacity(bytes.len());
        let mut at = 0usize;
        let mut cut = false;
        while at < bytes.len() {
            let Some(len) = bytes
                .get(at..at + 12)
                .filter(|h| masked_crc(&h[..8]) == u32::from_le_bytes([h[8], h[9], h[10], h[11]]))
                .map(|h| u64::from_le_bytes(h[..8].try_into().expect("8 bytes")) as usize)
            else {
                cut = true;
                break;
            };
            let end = at.checked_add(16).and_then(|e| e.checked_add(len));
            let Some(record) = end.and_then(|end| bytes.get(at..end)) else {
                cut = true;
                break;
            };
            let data = &record[12..12 + len];
            let crc = &record[12 + len..];
            if masked_crc(data) != u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) {
                cut = true;
                break;
            }
            match event_step(data) {
                Some(s) if s <= step => kept.extend_from_slice(record),
                _ => dropped += 1,
            }
            at += 16 + len;
        }
        if cut {
            dropped += 1;
        }
        if kept.len() != bytes.len() {
            robocraft_fsutil::write_atomic(&path, &kept)?;
        }
    }
    Ok(dropped)
}

/// One scalar read back from an event file.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarRecord {
    /// Wall-clock time (s since the epoch).
    pub wall_time: f64,
    /// Step.
    pub step: u64,
    /// Tag.
    pub tag: String,
    /// Value.
    pub value: f32,
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn done(&self) -> bool {
        self.at >= self.b.len()
    }
    fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.b.get(self.at..self.at.checked_add(n)?)?;
        self.at += n;
        Some(s)
    }
    fn varint(&mut self) -> Option<u64> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.b.get(self.at)?;
            self.at += 1;
            v |= ((byte & 0x7f) as u64) << shift;
            if byte & 0x80 == 0 {
                return Some(v);
            }
        }
        None
    }
    /// Reads a field key and its payload: (field, wire type, varint value or bytes).
    fn field(&mut self) -> Option<(u64, Field<'a>)> {
        let key = self.varint()?;
        let (num, wire) = (key >> 3, key & 7);
        let f = match wire {
            0 => Field::Varint(self.varint()?),
            1 => Field::Fixed64(u64::from_le_bytes(self.bytes(8)?.try_into().ok()?)),
            2 => {
                let n = self.varint()? as usize;
                Field::Bytes(self.bytes(n)?)
            }
            5 => Field::Fixed32(u32::from_le_bytes(self.bytes(4)?.try_into().ok()?)),
            _ => return None,
        };
        Some((num, f))
    }
}

enum Field<'a> {
    Varint(u64),
    Fixed64(u64),
    Bytes(&'a [u8]),
    Fixed32(u32),
}

fn decode_event(data: &[u8], out: &mut Vec<ScalarRecord>) -> Option<()> {
    let mut r = Reader { b: data, at: 0 };
    let (mut wall_time, mut step, mut summary) = (0.0, 0u64, None);
    while !r.done() {
        match r.field()? {
            (1, Field::Fixed64(v)) => wall_time = f64::from_bits(v),
            (2, Field::Varint(v)) => step = v,
            (5, Field::Bytes(b)) => summary = Some(b),
            _ => {}
        }
    }
    let Some(summary) = summary else {
        return Some(());
    };
    let mut s = Reader { b: summary, at: 0 };
    while !s.done() {
        if let (1, Field::Bytes(value)) = s.field()? {
            let mut v = Reader { b: value, at: 0 };
            let (mut tag, mut val) = (String::new(), None);
            while !v.done() {
                match v.field()? {
                    (1, Field::Bytes(t)) => tag = String::from_utf8_lossy(t).into_owned(),
                    (2, Field::Fixed32(x)) => val = Some(f32::from_bits(x)),
                    _ => {}
                }
            }
            if let Some(value) = val {
                out.push(ScalarRecord {
                    wall_time,
                    step,
                    tag,
                    value,
                });
            }
        }
    }
    Some(())
}

/// Reads every scalar of an event file, checking the record framing and CRCs.
pub fn read_scalars(path: &Path) -> Result<Vec<ScalarRecord>> {
    let bytes = std::fs::read(path).map_err(|e| AgentError::io(path, e))?;
    let bad = |at: usize, what: &str| {
        AgentError::Other(format!("{}: {what} at byte {at}", path.display()))
    };
    let mut out = Vec::new();
    let mut at = 0usize;
    while at < bytes.len() {
        let header = bytes
            .get(at..at + 12)
            .ok_or_else(|| bad(at, "truncated record header"))?;
        let len_bytes = &header[..8];
        if masked_crc(len_bytes) != u32::from_le_bytes(header[8..12].try_into().expect("4 bytes")) {
            return Err(bad(at, "length CRC mismatch"));
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
        let data = bytes
            .get(at + 12..at + 12 + len)
            .ok_or_else(|| bad(at, "truncated record data"))?;
        let crc = bytes
            .get(at + 12 + len..at + 16 + len)
            .ok_or_else(|| bad(at, "truncated record CRC"))?;
        if masked_crc(data) != u32::from_le_bytes(crc.try_into().expect("4 bytes")) {
            return Err(bad(at, "data CRC mismatch"));
        }
        decode_event(data, &mut out).ok_or_else(|| bad(at, "malformed Event protobuf"))?;
        at += 16 + len;
    }
    Ok(out)
}

/// Reads the scalars of every event file in `dir`, in file-name order.
pub fn read_dir_scalars(dir: &Path) -> Result<Vec<ScalarRecord>> {
    let mut out = Vec::new();
    for f in event_files(dir)? {
        out.extend(read_scalars(&f)?);
    }
    Ok(out)
}
