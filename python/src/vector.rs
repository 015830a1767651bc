//! N fall-recovery envs on Rust threads for `robocraft.FallRecoveryVectorEnv`
//! (a `gymnasium.vector.VectorEnv`): one call steps all of them with the GIL
//! released; actions come in and observations, rewards and flags go out as
//! NumPy arrays, infos as Gymnasium's dict of arrays with `_key` masks, so
//! no Python object is made per env.

use std::collections::BTreeSet;
use std::path::PathBuf;

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robocraft_env::Info;
use robocraft_env::fall_recovery::FallRecoveryEnv;
use robocraft_env::vector::{AutoReset, VectorEnv};

use crate::env::{Bounds, FLAG_KEYS, INDEX_KEYS, bounds, reset_options};
use crate::errors::{env_err, value_err};
use crate::options::{extract_fall, extract_morph, parse_config, robot_pool};

/// Gymnasium's dict of arrays for `infos` (one per env, `None` where an env
/// has none): each key's values (flags `bool`, indices `int64`, the rest
/// `float64`; 0 where absent) and a `_key` mask of the envs that have it.
pub fn infos_dict<'py>(py: Python<'py>, infos: &[Option<&Info>]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = infos.len();
    let keys: BTreeSet<&'static str> = infos
        .iter()
        .flatten()
        .flat_map(|i| i.scalars.keys().copied())
        .collect();
    for key in keys {
        let mut mask = vec![false; n];
        let mut values = vec![0f64; n];
        for (k, info) in infos.iter().enumerate() {
            if let Some(v) = info.and_then(|i| i.get(key)) {
                mask[k] = true;
                values[k] = v;
            }
        }
        if FLAG_KEYS.contains(&key) {
            let flags: Vec<bool> = values.iter().map(|&v| v != 0.0).collect();
            d.set_item(key, PyArray1::from_vec(py, flags))?;
        } else if INDEX_KEYS.contains(&key) {
            let ints: Vec<i64> = values.iter().map(|&v| v as i64).collect();
            d.set_item(key, PyArray1::from_vec(py, ints))?;
        } else {
            d.set_item(key, PyArray1::from_vec(py, values))?;
        }
        d.set_item(format!("_{key}"), PyArray1::from_vec(py, mask))?;
    }
    let unstable: Vec<bool> = infos
        .iter()
        .map(|i| i.is_some_and(|i| i.unstable))
        .collect();
    if unstable.iter().any(|&u| u) {
        d.set_item("unstable", PyArray1::from_vec(py, unstable.clone()))?;
        d.set_item("_unstable", PyArray1::from_vec(py, unstable))?;
    }
    Ok(d)
}

/// Parses an autoreset mode by Gymnasium's names.
fn parse_mode(mode: &str) -> PyResult<AutoReset> {
    match mode {
        "next_step" | "NextStep" => Ok(AutoReset::NextStep),
        "same_step" | "SameStep" => Ok(AutoReset::SameStep),
        "disabled" | "Disabled" => Ok(AutoReset::Off),
        other => Err(value_err(format!(
            "autoreset_mode '{other}': expected 'next_step' (Gymnasium's default), 'same_step' or 'disabled'"
        ))),
    }
}

/// The vector env behind `robocraft.FallRecoveryVectorEnv`.
#[pyclass(module = "robocraft._robocraft")]
pub struct RustVectorEnv {
    venv: VectorEnv<FallRecoveryEnv>,
    robots: Vec<String>,
    store: PathBuf,
    pool_seed: u64,
    /// The latest observation of every env (a partial reset returns the
    /// others' unchanged, as Gymnasium's vector envs do).
    obs: Vec<f32>,
}

#[pymethods]
impl RustVectorEnv {
    /// `num_envs` envs (see `RustEnv`) on `threads` Rust threads (0: one
    /// per core, at most one per env), sharing one cache of falls.
    #[new]
    #[pyo3(signature = (num_envs, robots, store, config_json=None, config_path=None, morphology=None, threads=0, autoreset_mode="next_step"))]
    #[allow(
        clippy::too_many_arguments,
        reason = "the Python constructor's keyword arguments, one per setting"
    )]
    fn new(
        num_envs: usize,
        robots: Vec<String>,
        store: PathBuf,
        config_json: Option<&str>,
        config_path: Option<PathBuf>,
        morphology: Option<&Bound<'_, PyAny>>,
        threads: usize,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(value_err("num_envs must be at least 1"));
        }
        let mode = parse_mode(autoreset_mode)?;
        let config = parse_config(config_json, config_path.as_deref())?;
        let pool = robot_pool(&robots, extract_morph(morphology)?.as_ref(), &store)?;
        let mut venv =
            VectorEnv::fall_recovery(&pool, &config, num_envs, threads).map_err(env_err)?;
        venv.set_auto_reset_mode(mode);
        let dim = venv.observation_space().dim();
        Ok(Self {
            venv,
            robots,
            store,
            pool_seed: config.falls.seed,
            obs: vec![0.0; num_envs * dim],
        })
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.venv.num_envs()
    }

    /// Number of Rust worker threads.
    #[getter]
    fn num_threads(&self) -> usize {
        self.venv.num_threads()
    }

    /// The autoreset mode, by Gymnasium's name.
    #[getter]
    fn autoreset_mode(&self) -> &'static str {
        match self.venv.auto_reset_mode() {
            AutoReset::NextStep => "next_step",
            AutoReset::SameStep => "same_step",
            AutoReset::Off => "disabled",
        }
    }

    /// `(low, high)` of one env's observation space.
    fn observation_bounds<'py>(&self, py: Python<'py>) -> Bounds<'py> {
        bounds(py, self.venv.observation_space())
    }

    /// `(low, high)` of one env's action space.
    fn action_bounds<'py>(&self, py: Python<'py>) -> Bounds<'py> {
        bounds(py, self.venv.action_space())
    }

    /// Resets the envs whose `mask` entry is true (all without a mask):
    /// env `i` with `seeds[i]` where given. Returns every env's latest
    /// observation `(num_envs, obs_dim)` and the resets' infos.
    #[pyo3(signature = (seeds=None, mask=None, morphology=None, fall=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
        morphology: Option<&Bound<'py, PyAny>>,
        fall: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyDict>)> {
        let n = self.venv.num_envs();
        let mask: Vec<bool> = match mask {
            Some(m) => m.as_slice()?.to_vec(),
            None => vec![true; n],
        };
        if mask.len() != n {
            return Err(value_err(format!(
                "reset_mask has {} entries for {n} envs",
                mask.len()
            )));
        }
        let seeds = seeds.unwrap_or_else(|| vec![None; n]);
        if seeds.len() != n {
            return Err(value_err(format!(
                "seed: {} seeds for {n} envs",
                seeds.len()
            )));
        }
        let options = reset_options(
            &self.robots,
            &self.store,
            extract_morph(morphology)?.as_ref(),
            extract_fall(fall, self.pool_seed)?,
        )?;
        let requests = (0..n)
            .filter(|&i| mask[i])
            .map(|i| (i, seeds[i], Some(options.clone())))
            .collect();
        let venv = &mut self.venv;
        let results = py
            .allow_threads(|| venv.reset_envs(requests))
            .map_err(env_err)?;
        let dim = self.venv.observation_space().dim();
        let mut infos: Vec<Option<Info>> = vec![None; n];
        for (i, o, info) in results {
            self.obs[i * dim..(i + 1) * dim].copy_from_slice(&o);
            infos[i] = Some(info);
        }
        let refs: Vec<Option<&Info>> = infos.iter().map(Option::as_ref).collect();
        Ok((
            PyArray1::from_slice(py, &self.obs).reshape([n, dim])?,
            infos_dict(py, &refs)?,
        ))
    }

    /// Control steps per second of this Rust [`VectorEnv`] alone: reset
    /// with `seed` (env `i` seeded `seed + i`, as `reset(seed=seed)`), then
    /// stepped with each `(num_envs, act_dim)` slice of `actions`
    /// (`(steps, num_envs, act_dim)`) with no Python in between. The
    /// reference of `python/examples/bench_vector.py`, which times `step`
    /// on the same envs with the same actions: the same work.
    fn rust_steps_per_second(
        &mut self,
        py: Python<'_>,
        actions: PyReadonlyArray3<'_, f32>,
        seed: u64,
    ) -> PyResult<f64> {
        let shape = actions.shape().to_vec();
        let (n, act_dim) = (self.venv.num_envs(), self.venv.action_space().dim());
        if shape[1..] != [n, act_dim] {
            return Err(value_err(format!(
                "actions have shape {shape:?}, expected (steps, {n}, {act_dim})"
            )));
        }
        let actions = actions.as_slice()?.to_vec();
        let venv = &mut self.venv;
        py.allow_threads(|| -> robocraft_env::Result<f64> {
            venv.reset(Some(seed))?;
            let t = std::time::Instant::now();
            for a in actions.chunks_exact(n * act_dim) {
                venv.step(a)?;
            }
            Ok((shape[0] * n) as f64 / t.elapsed().as_secs_f64())
        })
        .map_err(env_err)
    }

    /// Steps every env with its row of `actions` (`(num_envs, act_dim)`
    /// `float32`): `(obs, rewards, terminated, truncated, infos)`.
    #[allow(
        clippy::type_complexity,
        reason = "the Gymnasium step tuple (obs, reward, terminated, truncated, info) as pyo3 returns it"
    )]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyDict>,
    )> {
        let n = self.venv.num_envs();
        let (dim, act_dim) = (
            self.venv.observation_space().dim(),
            self.venv.action_space().dim(),
        );
        let shape = actions.shape();
        if shape != [n, act_dim] {
            return Err(value_err(format!(
                "actions have shape {shape:?}, expected ({n}, {act_dim}): one row per env"
            )));
        }
        let venv = &mut self.venv;
        let step = match actions.as_slice() {
            Ok(a) => py.allow_threads(|| venv.step(a)),
            Err(_) => {
                let a: Vec<f32> = actions.as_array().iter().copied().collect();
                py.allow_threads(|| venv.step(&a))
            }
        }
        .map_err(env_err)?;
        for (i, active) in step.active.iter().enumerate() {
            if *active {
                self.obs[i * dim..(i + 1) * dim].copy_from_slice(&step.obs[i * dim..(i + 1) * dim]);
            }
        }
        let refs: Vec<Option<&Info>> = step.infos.iter().map(Some).collect();
        let infos = infos_dict(py, &refs)?;
        if self.venv.auto_reset_mode() == AutoReset::SameStep
            && step.infos.iter().any(|i| i.final_observation.is_some())
        {
            // Gymnasium's same-step keys: the finished episodes' last
            // observations and infos, masked.
            let mut final_obs = vec![0f32; n * dim];
            let mut mask = vec![false; n];
            let mut finals: Vec<Option<&Info>> = vec![None; n];
            for (i, info) in step.infos.iter().enumerate() {
                if let Some(o) = &info.final_observation {
                    final_obs[i * dim..(i + 1) * dim].copy_from_slice(o);
                    mask[i] = true;
                    finals[i] = info.final_info.as_deref();
                }
            }
            infos.set_item(
                "final_obs",
                PyArray1::from_vec(py, final_obs).reshape([n, dim])?,
            )?;
            infos.set_item("_final_obs", PyArray1::from_vec(py, mask.clone()))?;
            infos.set_item("final_info", infos_dict(py, &finals)?)?;
            infos.set_item("_final_info", PyArray1::from_vec(py, mask))?;
        }
        // Every env's latest observation: an env that sat the step out
        // (autoreset disabled) repeats its last one.
        Ok((
            PyArray1::from_slice(py, &self.obs).reshape([n, dim])?,
            PyArray1::from_vec(py, step.rewards),
            PyArray1::from_vec(py, step.terminated),
            PyArray1::from_vec(py, step.truncated),
            infos,
        ))
    }
}
