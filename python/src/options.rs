//! What the Python side passes in: env settings, robots, morphologies and
//! falls, turned into the Rust types, with errors that name the argument.
//!
//! Morphologies of one robot are compiled through one process-wide
//! [`MorphologyCache`] per (robot, store folder), so that an env, a vector
//! env, a `DesignSpace` and `evaluate` share what any of them compiled, and
//! every morphology is written once into its store as `<sha256>.xml`. The
//! MJCF file of every robot handed out is remembered by hash, for the
//! renderer.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};
use robocraft_env::fall_recovery::{FallId, FallRecoveryConfig};
use robocraft_env::morphology::{MorphologyCache, MorphologyStore};
use robocraft_env::{CompiledRobot, robots};

use crate::errors::{env_err, value_err};

/// The env settings from a JSON text (a Python dict, dumped) or a TOML
/// file (its `[env]` table, or the whole file when it has none), defaults
/// where neither is given. Unknown or bad fields are a `ValueError` naming them.
pub fn parse_config(json: Option<&str>, path: Option<&Path>) -> PyResult<FallRecoveryConfig> {
    let config: FallRecoveryConfig = match (json, path) {
        (Some(_), Some(_)) => return Err(value_err("give config as a dict or a file, not both")),
        (Some(text), None) => serde_json::from_str(text).map_err(|e| json_config_err(text, e))?,
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path).map_err(|e| {
                pyo3::exceptions::PyOSError::new_err(format!("config {}: {e}", path.display()))
            })?;
            let mut table: toml::Table = toml::from_str(&text).map_err(|e| {
                value_err(format!(
                    "config {}: {}",
                    path.display(),
                    robocraft_env::error::toml_message(&text, &e)
                ))
            })?;
            let env = match table.remove("env") {
                Some(toml::Value::Table(t)) => t,
                _ => table,
            };
            env.try_into().map_err(|e: toml::de::Error| {
                value_err(format!("config {}: {e}", path.display()))
            })?
        }
        (None, None) => FallRecoveryConfig::default(),
    };
    config.validate().map_err(env_err)?;
    Ok(config)
}

/// The error of a config dict: serde_json's message gives only a column of
/// the dumped text, so the dict is read again as TOML, whose message shows
/// the offending `key = value` line.
fn json_config_err(text: &str, e: serde_json::Error) -> PyErr {
    let as_toml = serde_json::from_str::<serde_json::Value>(text)
        .ok()
        .and_then(|v| toml::Value::try_from(v).ok())
        .and_then(|v| toml::to_string(&v).ok());
    if let Some(toml_text) = as_toml
        && let Err(te) = toml::from_str::<FallRecoveryConfig>(&toml_text)
    {
        return value_err(format!(
            "config: {}",
            robocraft_env::error::toml_message(&toml_text, &te)
        ));
    }
    value_err(format!("config: {e}"))
}

/// A robot given by name (bundled, `uhg:<name>` or a profile TOML),
/// compiled once per process, and its MJCF remembered for the renderer.
pub fn compile_robot(name: &str) -> PyResult<Arc<CompiledRobot>> {
    if let Some(r) = lock(bases()).get(name) {
        return Ok(r.clone());
    }
    let robot = robots::compile(name).map_err(env_err)?;
    remember(
        &robot,
        robot.profile.mjcf_path(),
        robot.profile.standing_head_height,
    );
    lock(bases()).insert(name.to_string(), robot.clone());
    Ok(robot)
}

type CacheKey = (String, PathBuf);

fn caches() -> &'static Mutex<HashMap<CacheKey, Arc<MorphologyCache>>> {
    static CACHES: OnceLock<Mutex<HashMap<CacheKey, Arc<MorphologyCache>>>> = OnceLock::new();
    CACHES.get_or_init(Default::default)
}

fn bases() -> &'static Mutex<HashMap<String, Arc<CompiledRobot>>> {
    static BASES: OnceLock<Mutex<HashMap<String, Arc<CompiledRobot>>>> = OnceLock::new();
    BASES.get_or_init(Default::default)
}

/// Where each robot handed out was read from, by hash: its MJCF file and
/// the height its pictures are scaled by (the initial design's standing
/// head height, the same for all its morphologies).
fn mjcf_files() -> &'static Mutex<HashMap<String, (PathBuf, f64)>> {
    static FILES: OnceLock<Mutex<HashMap<String, (PathBuf, f64)>>> = OnceLock::new();
    FILES.get_or_init(Default::default)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The MJCF file and picture scale of the robot with content hash `hash`.
pub fn mjcf_of(hash: &str) -> Option<(PathBuf, f64)> {
    lock(mjcf_files()).get(hash).cloned()
}

fn remember(robot: &CompiledRobot, path: PathBuf, reference_height: f64) {
    lock(mjcf_files())
        .entry(robot.hash.clone())
        .or_insert((path, reference_height));
}

/// The shared morphology cache of robot `name` writing into `store`.
pub fn morphology_cache(name: &str, store: &Path) -> PyResult<Arc<MorphologyCache>> {
    let key = (name.to_string(), store.to_path_buf());
    if let Some(c) = lock(caches()).get(&key) {
        return Ok(c.clone());
    }
    let robot = compile_robot(name)?;
    let store = MorphologyStore::open(store).map_err(env_err)?;
    let cache = Arc::new(
        MorphologyCache::for_robot(robot)
            .map_err(env_err)?
            .with_store(store),
    );
    Ok(lock(caches()).entry(key).or_insert(cache).clone())
}

/// A morphology as Python gives it.
#[derive(Clone, Debug)]
pub enum Morph {
    /// A design point (one factor per parameter, in the space's order).
    Point(Vec<f64>),
    /// `{parameter: factor}`; the others stay at 1.
    Named(Vec<(String, f64)>),
    /// An MJCF file of a morphology of the robot.
    Mjcf(PathBuf),
}

/// Reads a morphology argument: `None`, a path (`str` or `os.PathLike`), a
/// `{name: value}` dict, or a sequence of numbers (a list, a NumPy array).
pub fn extract_morph(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Morph>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if let Ok(d) = obj.downcast::<PyDict>() {
        let mut named = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| value_err("morphology dict keys must be parameter names (str)"))?;
            let v: f64 = v.extract().map_err(|_| {
                value_err(format!(
                    "morphology parameter '{k}': the value must be a number"
                ))
            })?;
            named.push((k, v));
        }
        return Ok(Some(Morph::Named(named)));
    }
    if obj.is_instance_of::<PyString>() || obj.hasattr("__fspath__")? {
        let p: PathBuf = obj.extract()?;
        return Ok(Some(Morph::Mjcf(p)));
    }
    let point: Vec<f64> = obj.extract().map_err(|_| {
        value_err(format!(
            "morphology: expected a design vector (a sequence of numbers), a {{parameter: value}} \
             dict or an MJCF path, got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))
    })?;
    Ok(Some(Morph::Point(point)))
}

/// The design point of a `Point` or `Named` morphology of the cache's robot.
pub fn point_of(cache: &MorphologyCache, morph: &Morph) -> PyResult<Vec<f64>> {
    let space = cache.space();
    match morph {
        Morph::Point(p) => {
            space.validate(p).map_err(env_err)?;
            Ok(p.clone())
        }
        Morph::Named(named) => space.point_from(named).map_err(env_err),
        Morph::Mjcf(p) => Err(value_err(format!(
            "{}: an MJCF file has no design point",
            p.display()
        ))),
    }
}

/// The compiled robot of a morphology of robot `name` (its file written to
/// `store` for design points), remembered for the renderer.
pub fn resolve_morph(name: &str, store: &Path, morph: &Morph) -> PyResult<Arc<CompiledRobot>> {
    let cache = morphology_cache(name, store)?;
    let reference = cache.space().profile().standing_head_height;
    match morph {
        Morph::Mjcf(path) => {
            if !path.is_file() {
                return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                    "morphology {}: no such file",
                    path.display()
                )));
            }
            let robot = cache.space().load_mjcf(path).map_err(env_err)?;
            remember(&robot, path.clone(), reference);
            Ok(robot)
        }
        _ => {
            let point = point_of(&cache, morph)?;
            let robot = cache.get_or_compile(&point).map_err(env_err)?;
            if let Some(s) = cache.store() {
                remember(&robot, s.path_of(&robot.hash).map_err(env_err)?, reference);
            }
            Ok(robot)
        }
    }
}

/// The robot pool of an env: the named robots, or, with a morphology, that
/// morphology of the one named robot.
pub fn robot_pool(
    names: &[String],
    morph: Option<&Morph>,
    store: &Path,
) -> PyResult<Vec<Arc<CompiledRobot>>> {
    if names.is_empty() {
        return Err(value_err("robot: name at least one robot"));
    }
    match morph {
        None => names.iter().map(|n| compile_robot(n)).collect(),
        Some(m) => {
            if names.len() != 1 {
                return Err(value_err(format!(
                    "a morphology belongs to one robot, but {} robots were named ({})",
                    names.len(),
                    names.join(", ")
                )));
            }
            Ok(vec![resolve_morph(&names[0], store, m)?])
        }
    }
}

/// A fall option: an index into the env's seeded pool of falls
/// (`config.falls.seed`), or a `(seed, index)` pair.
pub fn extract_fall(obj: Option<&Bound<'_, PyAny>>, pool_seed: u64) -> PyResult<Option<FallId>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if let Ok(index) = obj.extract::<u64>() {
        return Ok(Some(FallId {
            seed: pool_seed,
            index,
        }));
    }
    if let Ok(t) = obj.downcast::<PyTuple>()
        && let Ok((seed, index)) = t.extract::<(u64, u64)>()
    {
        return Ok(Some(FallId { seed, index }));
    }
    if let Ok((seed, index)) = obj.extract::<(u64, u64)>() {
        return Ok(Some(FallId { seed, index }));
    }
    Err(value_err(
        "fall: expected a non-negative fall index (int) or a (seed, index) pair",
    ))
}

/// The robots that resolve here: bundled ones first, then `uhg:<name>`
/// where the reference folder is present.
#[pyfunction]
pub fn available_robots() -> Vec<String> {
    robots::available()
}

/// The folder the bundled robots and the shipped policy are read from
/// (`$ROBOCRAFT_ASSETS`, which the package sets to its own data).
#[pyfunction]
pub fn assets_dir() -> PathBuf {
    robots::assets_dir()
}
