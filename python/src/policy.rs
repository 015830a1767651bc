//! Policies for Python: a checkpoint's actor (a `robocraft train` or
//! `export` folder, e.g. the shipped `assets/policy`) or an ONNX actor
//! (`robocraft export --onnx`, the reference project's published file),
//! acting on a batch of observations; and [`evaluate`], the Rust evaluator
//! J(π, ψ) over a batch of designs.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use robocraft_agents::PolicyHandle;
use robocraft_agents::run::{checkpoint_observation, evaluate_on_robot, resolve_observation};
use robocraft_env::fall_recovery::ObservationConvention;
use robocraft_env::vector::VectorEnv;

use crate::errors::{agent_err, env_err, onnx_err, value_err};
use crate::options::{compile_robot, extract_morph, parse_config, resolve_morph};

/// A policy behind `robocraft.Policy`.
#[pyclass(module = "robocraft._robocraft")]
pub struct RustPolicy {
    handle: PolicyHandle,
    observation: ObservationConvention,
    /// The checkpoint folder it was loaded from (None for ONNX).
    checkpoint: Option<PathBuf>,
    source: PathBuf,
}

fn parse_observation(name: &str) -> PyResult<ObservationConvention> {
    serde_json::from_value(serde_json::Value::String(name.into())).map_err(|_| {
        value_err(format!(
            "observation '{name}': expected 'reference' or 'delayed'"
        ))
    })
}

#[pymethods]
impl RustPolicy {
    /// Loads the actor of a checkpoint folder (SAC/CrossQ's `agent.json` or
    /// PPO's `ppo.json`) or an
    /// `.onnx` file (its output times `action_scale` is the env's action;
    /// it expects observations of `observation`'s convention). `seed`
    /// seeds the stochastic actions' noise.
    #[new]
    #[pyo3(signature = (path, seed=0, action_scale=2.0 * std::f32::consts::PI, observation="reference"))]
    fn new(path: PathBuf, seed: u64, action_scale: f32, observation: &str) -> PyResult<Self> {
        if path.is_dir() {
            // Any algorithm's checkpoint, as eval loads it.
            let handle = robocraft_agents::run::load_policy(&path)
                .map_err(agent_err)?
                .with_seed(seed);
            return Ok(Self {
                handle,
                observation: checkpoint_observation(&path).map_err(agent_err)?,
                checkpoint: Some(path.clone()),
                source: path,
            });
        }
        if !path.is_file() {
            return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                "policy {}: no such file or folder (a checkpoint folder holding agent.json, or an .onnx file)",
                path.display()
            )));
        }
        if path.extension().and_then(|e| e.to_str()) != Some("onnx") {
            return Err(value_err(format!(
                "policy {}: expected a checkpoint folder (holding agent.json) or an .onnx file",
                path.display()
            )));
        }
        if !(action_scale.is_finite() && action_scale > 0.0) {
            return Err(value_err(format!(
                "action_scale {action_scale}: must be a positive number (2π for the fall-recovery task)"
            )));
        }
        let options = robocraft_onnx::ImportOptions {
            action_scale,
            observation: parse_observation(observation)?,
            ..Default::default()
        };
        let agent = robocraft_onnx::load_onnx_agent(&path, &options).map_err(onnx_err)?;
        Ok(Self {
            handle: PolicyHandle::from_agent(&agent, seed),
            observation: options.observation,
            checkpoint: None,
            source: path,
        })
    }

    /// The shipped pretrained policy's folder.
    #[staticmethod]
    fn shipped_path() -> PyResult<PathBuf> {
        robocraft_codesign::shipped_policy().map_err(|e| value_err(e.to_string()))
    }

    /// Observation width.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.handle.obs_dim()
    }

    /// Action width.
    #[getter]
    fn act_dim(&self) -> usize {
        self.handle.act_dim()
    }

    /// The observation convention it was trained with (`reference` or `delayed`).
    #[getter]
    fn observation(&self) -> String {
        self.observation.to_string()
    }

    /// Where it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.source.clone()
    }

    /// Writes the actor as ONNX (opset 17: `observations` N × obs_dim in,
    /// `actions` N × act_dim in [−1, 1] out; times the action scale for the
    /// env), as `robocraft export --onnx` does. Checkpoint policies only.
    fn export_onnx(&self, path: PathBuf) -> PyResult<()> {
        let dir = self.checkpoint.as_ref().ok_or_else(|| {
            value_err(
                "export_onnx: this policy was loaded from ONNX already; export a checkpoint's",
            )
        })?;
        robocraft_onnx::export_checkpoint(dir, &path).map_err(onnx_err)
    }

    /// Actions in env units for a `(n, obs_dim)` batch: the policy's mode
    /// when `deterministic`, else samples. One forward pass, GIL released.
    #[pyo3(signature = (obs, deterministic=true))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let [n, width] = [obs.shape()[0], obs.shape()[1]];
        if width != self.handle.obs_dim() {
            return Err(value_err(format!(
                "observations have {width} columns, the policy takes {}",
                self.handle.obs_dim()
            )));
        }
        if let Some(v) = obs.as_array().iter().find(|v| !v.is_finite()) {
            return Err(value_err(format!(
                "observations hold a non-finite value ({v})"
            )));
        }
        let flat: Vec<f32> = obs.as_array().iter().copied().collect();
        let handle = &self.handle;
        let actions = py
            .allow_threads(|| handle.actions(&flat, n, deterministic))
            .map_err(agent_err)?;
        PyArray1::from_vec(py, actions).reshape([n, self.handle.act_dim()])
    }
}

impl RustPolicy {
    /// `config` made to run this policy: its convention where `config`
    /// sets none; another one is an error naming both.
    fn settle_observation(
        &self,
        config: &mut robocraft_env::fall_recovery::FallRecoveryConfig,
    ) -> PyResult<()> {
        match &self.checkpoint {
            Some(dir) => resolve_observation(config, dir, false)
                .map(|_| ())
                .map_err(agent_err),
            None => match config.observation {
                None => {
                    config.observation = Some(self.observation);
                    Ok(())
                }
                Some(asked) if asked != self.observation => Err(value_err(format!(
                    "policy {}: it expects observation = \"{}\", but the config asks for \"{asked}\"",
                    self.source.display(),
                    self.observation
                ))),
                Some(_) => Ok(()),
            },
        }
    }
}

/// J(π, ψ) of `policy` (deterministic) on each of `designs` (morphologies
/// of `robot`: design vectors, `{parameter: value}` dicts or MJCF paths;
/// None for the initial design) over `episodes` seeded falls (the falls of
/// `robocraft eval --seed seed`), on `num_envs` envs in parallel. Returns a
/// dict of lists, one entry per design.
#[pyfunction]
#[pyo3(signature = (policy, robot, designs, store, episodes=10, seed=0, num_envs=0, config_json=None))]
#[allow(
    clippy::too_many_arguments,
    reason = "the Python function's keyword arguments, one per setting"
)]
pub fn evaluate<'py>(
    py: Python<'py>,
    policy: &RustPolicy,
    robot: &str,
    designs: &Bound<'py, PyList>,
    store: PathBuf,
    episodes: usize,
    seed: u64,
    num_envs: usize,
    config_json: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    if episodes == 0 {
        return Err(value_err("episodes must be at least 1"));
    }
    let mut config = parse_config(config_json, None)?;
    policy.settle_observation(&mut config)?;
    let base = compile_robot(robot)?;
    let robots = designs
        .iter()
        .enumerate()
        .map(|(i, d)| match extract_morph(Some(&d)) {
            Ok(None) => Ok(base.clone()),
            Ok(Some(m)) => resolve_morph(robot, &store, &m),
            Err(e) => Err(value_err(format!("design {i}: {e}"))),
        })
        .collect::<PyResult<Vec<_>>>()?;
    let n = if num_envs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        num_envs
    }
    .clamp(1, episodes);
    let mut envs = VectorEnv::fall_recovery(&[base], &config, n, 0).map_err(env_err)?;
    let handle = policy.handle.clone();
    let summaries = py
        .allow_threads(|| {
            robots
                .iter()
                .map(|r| evaluate_on_robot(&handle, r.clone(), episodes, seed, &mut envs, &config))
                .collect::<robocraft_agents::Result<Vec<_>>>()
        })
        .map_err(agent_err)?;
    let out = PyDict::new(py);
    let column = |f: &dyn Fn(&robocraft_env::fall_recovery::EvalSummary) -> f64| {
        summaries.iter().map(f).collect::<Vec<f64>>()
    };
    out.set_item("mean_return", column(&|s| s.mean_return))?;
    out.set_item("std_return", column(&|s| s.std_return))?;
    out.set_item("success_rate", column(&|s| s.success_rate))?;
    out.set_item("mean_length", column(&|s| s.mean_length))?;
    out.set_item("terminated_rate", column(&|s| s.terminated_rate))?;
    out.set_item(
        "mean_final_head_ratio",
        column(&|s| s.mean_final_head_ratio),
    )?;
    out.set_item(
        "unstable",
        summaries.iter().map(|s| s.unstable).collect::<Vec<_>>(),
    )?;
    out.set_item(
        "hash",
        robots.iter().map(|r| r.hash.clone()).collect::<Vec<_>>(),
    )?;
    for (k, key) in robocraft_env::fall_recovery::RewardTerms::KEYS
        .iter()
        .enumerate()
    {
        out.set_item(*key, column(&|s| s.term_means[k]))?;
    }
    out.set_item("episodes", episodes)?;
    out.set_item("episode_seconds", config.episode_seconds)?;
    out.set_item("observation", config.observation_convention().to_string())?;
    Ok(out)
}
