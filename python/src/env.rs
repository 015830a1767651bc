//! One fall-recovery env for `robocraft.FallRecoveryEnv` (a `gymnasium.Env`
//! in Python): reset and step run with the GIL released, observations come
//! back as `float32` NumPy arrays, infos as dicts of Python scalars.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use robocraft_env::fall_recovery::{FallRecoveryEnv, FallResetOptions};
use robocraft_env::{Env, Info};

use crate::errors::{env_err, render_err, value_err};
use crate::options::{Morph, extract_fall, extract_morph, mjcf_of, parse_config, robot_pool};

/// Info keys whose values are flags (1 or 0 in Rust): `bool` in Python.
pub const FLAG_KEYS: [&str; 2] = ["success", "standing_start"];
/// Info keys whose values are indices: `int` in Python.
pub const INDEX_KEYS: [&str; 2] = ["fall_index", "robot_index"];

/// An [`Info`] as a dict: the reward terms (`reward/up`, ...), `head_height`,
/// `trunk_pitch`, and at an episode's end `success` (bool) and `head_ratio`;
/// `unstable` (True) where the physics diverged.
pub fn info_dict<'py>(py: Python<'py>, info: &Info) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (&k, &v) in &info.scalars {
        if FLAG_KEYS.contains(&k) {
            d.set_item(k, v != 0.0)?;
        } else if INDEX_KEYS.contains(&k) {
            d.set_item(k, v as i64)?;
        } else {
            d.set_item(k, v)?;
        }
    }
    if info.unstable {
        d.set_item("unstable", true)?;
    }
    Ok(d)
}

/// A box space's `(low, high)` as two `float32` arrays.
pub type Bounds<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// Box bounds as two `float32` arrays.
pub fn bounds<'py>(py: Python<'py>, space: &robocraft_env::BoxSpace) -> Bounds<'py> {
    (
        PyArray1::from_slice(py, &space.low),
        PyArray1::from_slice(py, &space.high),
    )
}

/// The fall-recovery env behind `robocraft.FallRecoveryEnv`.
#[pyclass(module = "robocraft._robocraft")]
pub struct RustEnv {
    env: FallRecoveryEnv,
    robots: Vec<String>,
    store: PathBuf,
}

impl RustEnv {
    fn reset_options(
        &self,
        morphology: Option<&Bound<'_, PyAny>>,
        fall: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<FallResetOptions> {
        reset_options(
            &self.robots,
            &self.store,
            extract_morph(morphology)?.as_ref(),
            extract_fall(fall, self.env.config().falls.seed)?,
        )
    }
}

/// Reset options from a morphology (of the one robot named) and a fall.
pub fn reset_options(
    robots: &[String],
    store: &std::path::Path,
    morph: Option<&Morph>,
    fall: Option<robocraft_env::fall_recovery::FallId>,
) -> PyResult<FallResetOptions> {
    let robot = match morph {
        None => None,
        Some(m) => Some(robot_pool(robots, Some(m), store)?.remove(0)),
    };
    Ok(FallResetOptions {
        robot,
        fall,
        ..Default::default()
    })
}

#[pymethods]
impl RustEnv {
    /// An env over `robots` (names), with settings from `config_json` (a
    /// dict dumped as JSON) or `config_path` (a TOML file), optionally on a
    /// morphology of the one robot; morphologies' files go to `store`.
    #[new]
    #[pyo3(signature = (robots, store, config_json=None, config_path=None, morphology=None))]
    fn new(
        robots: Vec<String>,
        store: PathBuf,
        config_json: Option<&str>,
        config_path: Option<PathBuf>,
        morphology: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let config = parse_config(config_json, config_path.as_deref())?;
        let morph = extract_morph(morphology)?;
        let pool = robot_pool(&robots, morph.as_ref(), &store)?;
        let env = FallRecoveryEnv::new(pool, config).map_err(env_err)?;
        Ok(Self { env, robots, store })
    }

    /// `(low, high)` of the observation space.
    fn observation_bounds<'py>(&self, py: Python<'py>) -> Bounds<'py> {
        bounds(py, self.env.observation_space())
    }

    /// `(low, high)` of the action space.
    fn action_bounds<'py>(&self, py: Python<'py>) -> Bounds<'py> {
        bounds(py, self.env.action_space())
    }

    /// Control steps until truncation.
    #[getter]
    fn max_episode_steps(&self) -> usize {
        self.env.config().max_steps()
    }

    /// Control period (s).
    #[getter]
    fn control_dt(&self) -> f64 {
        self.env.config().control_dt
    }

    /// The settings in force, as JSON.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.env.config()).map_err(|e| value_err(e.to_string()))
    }

    /// Names of the robot pool.
    #[getter]
    fn robots(&self) -> Vec<String> {
        self.robots.clone()
    }

    /// Content hash of the current episode's robot (None before a reset).
    #[getter]
    fn robot_hash(&self) -> Option<String> {
        self.env.current_robot().map(|r| r.hash.clone())
    }

    /// Starts an episode: `(obs, info)`.
    #[pyo3(signature = (seed=None, morphology=None, fall=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        morphology: Option<&Bound<'py, PyAny>>,
        fall: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let options = self.reset_options(morphology, fall)?;
        let env = &mut self.env;
        let (obs, info) = py
            .allow_threads(|| env.reset(seed, Some(&options)))
            .map_err(env_err)?;
        Ok((PyArray1::from_vec(py, obs), info_dict(py, &info)?))
    }

    /// One control step: `(obs, reward, terminated, truncated, info)`.
    #[allow(
        clippy::type_complexity,
        reason = "the Gymnasium step tuple (obs, reward, terminated, truncated, info) as pyo3 returns it"
    )]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let action = action.as_slice()?.to_vec();
        let env = &mut self.env;
        let step = py.allow_threads(|| env.step(&action)).map_err(env_err)?;
        Ok((
            PyArray1::from_vec(py, step.obs),
            step.reward,
            step.terminated,
            step.truncated,
            info_dict(py, &step.info)?,
        ))
    }

    /// What the renderer needs for the current state: the robot's MJCF
    /// file, the height pictures are scaled by, and `qpos` (None before a reset).
    fn render_state<'py>(
        &self,
        py: Python<'py>,
    ) -> Option<(PathBuf, f64, Bound<'py, PyArray1<f64>>)> {
        let robot = self.env.current_robot()?;
        let (path, height) = mjcf_of(&robot.hash)?;
        let qpos = self.env.data()?.qpos().to_vec();
        Some((path, height, PyArray1::from_vec(py, qpos)))
    }
}

/// MuJoCo's renderer for `render()`: the render twin of the robot drawn
/// (rebuilt when the robot changes), opened on the first picture. Not
/// shared between threads (an EGL context belongs to its thread).
#[pyclass(module = "robocraft._robocraft", unsendable)]
pub struct RustRenderer {
    width: u32,
    height: u32,
    scene: Option<(PathBuf, robocraft_render::Scene)>,
}

#[pymethods]
impl RustRenderer {
    /// A renderer of `width` × `height` pictures.
    #[new]
    #[pyo3(signature = (width=480, height=480))]
    fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            scene: None,
        }
    }

    /// The robot of `mjcf` in pose `qpos`, from the side camera, as an
    /// `(height, width, 3)` `uint8` array.
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        mjcf: PathBuf,
        reference_height: f64,
        qpos: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        use robocraft_render::{Quality, Scene, SceneOptions, View};
        if self.scene.as_ref().is_none_or(|(p, _)| *p != mjcf) {
            let mut options = SceneOptions::new(reference_height);
            options.width = self.width;
            options.height = self.height;
            options.quality = Quality::Video;
            let scene = Scene::from_file(&mjcf, options).map_err(render_err)?;
            self.scene = Some((mjcf, scene));
        }
        let scene = &mut self.scene.as_mut().expect("set above").1;
        scene.set_qpos(qpos.as_slice()?).map_err(render_err)?;
        let camera = scene.camera(View::Side);
        let img = scene.render(&camera).map_err(render_err)?;
        let (w, h) = (img.width as usize, img.height as usize);
        let flat = PyArray1::from_vec(py, img.data);
        flat.reshape([h, w, 3])
    }
}

/// Runs robot `robot`'s env in Rust alone (no Python between steps): reset
/// with `seed`, then the rows of `actions` until the episode ends. Returns
/// the observations (reset's first), rewards, terminated and truncated
/// flags. The seeding tests compare the Python env against it.
#[pyfunction]
#[pyo3(signature = (robots, store, seed, actions, config_json=None, morphology=None))]
#[allow(
    clippy::type_complexity,
    reason = "the rollout's arrays as one Python tuple"
)]
pub fn rust_rollout<'py>(
    py: Python<'py>,
    robots: Vec<String>,
    store: PathBuf,
    seed: u64,
    actions: PyReadonlyArray2<'py, f32>,
    config_json: Option<&str>,
    morphology: Option<&Bound<'py, PyAny>>,
) -> PyResult<(
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
)> {
    let config = parse_config(config_json, None)?;
    let pool = robot_pool(&robots, extract_morph(morphology)?.as_ref(), &store)?;
    let mut env = FallRecoveryEnv::new(pool, config).map_err(env_err)?;
    let dim = env.action_space().dim();
    let actions = actions.as_array();
    if actions.ncols() != dim {
        return Err(value_err(format!("actions: {dim} columns expected")));
    }
    let rows: Vec<Vec<f32>> = actions.rows().into_iter().map(|r| r.to_vec()).collect();
    let (obs, rewards, terminated, truncated) = py
        .allow_threads(|| -> robocraft_env::Result<_> {
            let (o, _) = env.reset(Some(seed), None)?;
            let mut obs = o;
            let (mut rewards, mut terminated, mut truncated) = (vec![], vec![], vec![]);
            for a in &rows {
                let s = env.step(a)?;
                obs.extend_from_slice(&s.obs);
                rewards.push(s.reward);
                terminated.push(s.terminated);
                truncated.push(s.truncated);
                if s.done() {
                    break;
                }
            }
            Ok((obs, rewards, terminated, truncated))
        })
        .map_err(env_err)?;
    let n = rewards.len() + 1;
    let obs_dim = obs.len() / n;
    Ok((
        PyArray1::from_vec(py, obs).reshape([n, obs_dim])?,
        PyArray1::from_vec(py, rewards),
        PyArray1::from_vec(py, terminated),
        PyArray1::from_vec(py, truncated),
    ))
}
