//! A folder of morphologies: each MJCF kept once, named by its content.
//!
//! The file of a morphology is MuJoCo's own (canonical) XML of the compiled
//! model, and its name is the SHA-256 of that text: `<sha256>.xml`. The same
//! design point always gives the same text, hence the same name, so a
//! morphology is written at most once however often it is met; files are
//! written atomically (temporary file, then rename), so a killed run never
//! leaves a half-written one. The XML is self-contained (asset folders are
//! absolute) and loading it gives the same hash again.
//!
//! A [`Morphology`] is what the store keeps: a design point with its compiled
//! robot and that XML ([`DesignSpace::build`](super::DesignSpace::build)
//! makes one).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::error::{EnvError, Result};
use crate::profile::RobotProfile;
use crate::robot::CompiledRobot;
use crate::sim;
use robocraft_fsutil as fsutil;

/// A design point turned into a model: the compiled robot and the canonical
/// MJCF it was hashed from (`robot.hash` = SHA-256 of `xml`).
#[derive(Clone, Debug)]
pub struct Morphology {
    /// The point (parameter values, in [`DesignSpace::parameters`](super::DesignSpace::parameters) order).
    pub point: Vec<f64>,
    /// The compiled morphology.
    pub robot: Arc<CompiledRobot>,
    /// MuJoCo's own XML of it (self-contained: asset folders are absolute).
    pub xml: String,
}

/// Serialises this process's writes: [`fsutil::write_atomic`]'s temporary
/// file is named by process, so two threads must not write one file at once.
static WRITE_LOCK: Mutex<()> = Mutex::new(());

/// A folder holding `<sha256>.xml` files (see the module docs).
#[derive(Clone, Debug)]
pub struct MorphologyStore {
    dir: PathBuf,
}

impl MorphologyStore {
    /// Opens (creating it if needed) the store in `dir`.
    pub fn open(dir: impl Into<PathBuf>) -> Result<Self> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir).map_err(|e| EnvError::io(&dir, e))?;
        Ok(Self { dir })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file a hash names (whether or not it exists).
    pub fn path_of(&self, hash: &str) -> Result<PathBuf> {
        check_hash(hash)?;
        Ok(self.dir.join(format!("{hash}.xml")))
    }

    /// Whether the store holds the morphology `hash`.
    pub fn contains(&self, hash: &str) -> bool {
        self.path_of(hash).map(|p| p.is_file()).unwrap_or(false)
    }

    /// Stores an XML text under its SHA-256 (once: an existing file is kept).
    /// Returns the hash and the file.
    pub fn put_xml(&self, xml: &str) -> Result<(String, PathBuf)> {
        let hash = sim::content_hash(xml);
        let path = self.path_of(&hash)?;
        let _guard = WRITE_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        if !path.is_file() {
            fsutil::write_atomic(&path, xml.as_bytes())?;
        }
        Ok((hash, path))
    }

    /// Stores a morphology; its file is `<robot.hash>.xml`.
    pub fn put(&self, morphology: &Morphology) -> Result<PathBuf> {
        let (hash, path) = self.put_xml(&morphology.xml)?;
        if hash != morphology.robot.hash {
            return Err(EnvError::Other(format!(
                "morphology XML hashes to {hash} but the compiled robot's hash is {}",
                morphology.robot.hash
            )));
        }
        Ok(path)
    }

    /// The XML of morphology `hash`.
    pub fn read(&self, hash: &str) -> Result<String> {
        let path = self.path_of(hash)?;
        std::fs::read_to_string(&path).map_err(|e| EnvError::io(&path, e))
    }

    /// Compiles the stored morphology `hash` with the robot's profile (whose
    /// names the env resolves). The result has the same hash.
    pub fn load(&self, hash: &str, profile: Arc<RobotProfile>) -> Result<Arc<CompiledRobot>> {
        let path = self.path_of(hash)?;
        let mut spec = sim::load_spec(&path)?;
        let robot = CompiledRobot::from_spec(profile, &mut spec, &path.display().to_string())?;
        if robot.hash != hash {
            return Err(EnvError::Other(format!(
                "{}: the file's model hashes to {}, not to its name (edited by hand?)",
                path.display(),
                robot.hash
            )));
        }
        Ok(robot)
    }

    /// The hashes of every stored morphology, sorted.
    pub fn hashes(&self) -> Result<Vec<String>> {
        let mut out = Vec::new();
        for entry in std::fs::read_dir(&self.dir).map_err(|e| EnvError::io(&self.dir, e))? {
            let entry = entry.map_err(|e| EnvError::io(&self.dir, e))?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if let Some(hash) = name.strip_suffix(".xml")
                && check_hash(hash).is_ok()
            {
                out.push(hash.to_string());
            }
        }
        out.sort();
        Ok(out)
    }
}

/// A hash names a file only if it is 64 lowercase hex digits (no paths).
fn check_hash(hash: &str) -> Result<()> {
    if hash.len() == 64
        && hash
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    {
        Ok(())
    } else {
        Err(EnvError::InvalidSetting {
            name: "morphology hash".into(),
            value: hash.into(),
            allowed: "a SHA-256 in lowercase hex (64 characters)".into(),
        })
    }
}
