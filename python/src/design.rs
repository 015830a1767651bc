//! A robot's design space for Python optimisers (Optuna, Nevergrad, CMA):
//! its parameters and bounds, the normalised `[0, 1]^d` view searchers use,
//! and morphologies written as MJCF files named by their hash.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::{Rng, SeedableRng};
use robocraft_env::morphology::MorphologyCache;

use crate::errors::env_err;
use crate::options::{Morph, extract_morph, morphology_cache, point_of, resolve_morph};

/// The design space behind `robocraft.DesignSpace`.
#[pyclass(module = "robocraft._robocraft")]
pub struct RustDesignSpace {
    robot: String,
    store: PathBuf,
    cache: Arc<MorphologyCache>,
}

impl RustDesignSpace {
    fn morph(&self, x: &Bound<'_, PyAny>) -> PyResult<Morph> {
        extract_morph(Some(x))?
            .ok_or_else(|| crate::errors::value_err("a design is needed, got None"))
    }
}

#[pymethods]
impl RustDesignSpace {
    /// The design space of robot `robot`; morphologies go to `store`.
    #[new]
    fn new(robot: String, store: PathBuf) -> PyResult<Self> {
        let cache = morphology_cache(&robot, &store)?;
        Ok(Self {
            robot,
            store,
            cache,
        })
    }

    /// The robot's name.
    #[getter]
    fn robot(&self) -> String {
        self.robot.clone()
    }

    /// The folder morphologies are written to.
    #[getter]
    fn store(&self) -> PathBuf {
        self.store.clone()
    }

    /// Number of parameters.
    #[getter]
    fn dim(&self) -> usize {
        self.cache.space().dim()
    }

    /// Parameter names, in design-vector order.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.cache
            .space()
            .parameters()
            .iter()
            .map(|p| p.name.clone())
            .collect()
    }

    /// Lower bounds (scale factors).
    #[getter]
    fn low<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self
            .cache
            .space()
            .parameters()
            .iter()
            .map(|p| p.low)
            .collect();
        PyArray1::from_vec(py, v)
    }

    /// Upper bounds (scale factors).
    #[getter]
    fn high<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self
            .cache
            .space()
            .parameters()
            .iter()
            .map(|p| p.high)
            .collect();
        PyArray1::from_vec(py, v)
    }

    /// The initial design (every factor 1, the centre of the normalised box).
    #[getter]
    fn initial<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.cache.space().initial())
    }

    /// One dict per parameter: name, group, kind, low, high, what it edits.
    fn parameters<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.cache
            .space()
            .parameters()
            .iter()
            .map(|p| {
                let d = PyDict::new(py);
                d.set_item("name", &p.name)?;
                d.set_item("group", &p.group)?;
                d.set_item("kind", p.kind.suffix())?;
                d.set_item("low", p.low)?;
                d.set_item("high", p.high)?;
                d.set_item("edits", &p.edits)?;
                Ok(d)
            })
            .collect()
    }

    /// The table `robocraft space` prints.
    fn describe(&self) -> String {
        self.cache.space().describe()
    }

    /// The design vector of `x` (a vector or a `{parameter: value}` dict),
    /// checked against the bounds.
    fn point<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = point_of(&self.cache, &self.morph(x)?)?;
        Ok(PyArray1::from_vec(py, p))
    }

    /// `x` as `{parameter: value}`.
    fn named(&self, x: &Bound<'_, PyAny>) -> PyResult<std::collections::BTreeMap<String, f64>> {
        let p = point_of(&self.cache, &self.morph(x)?)?;
        Ok(self.cache.space().named(&p))
    }

    /// `x` in the normalised box `[0, 1]^d` (the initial design at 0.5).
    fn to_unit<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = point_of(&self.cache, &self.morph(x)?)?;
        let u = self.cache.space().to_unit(&p).map_err(env_err)?;
        Ok(PyArray1::from_vec(py, u))
    }

    /// The design vector of a normalised `u ∈ [0, 1]^d`.
    #[pyo3(name = "from_unit")]
    fn point_from_unit<'py>(
        &self,
        py: Python<'py>,
        u: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let p = self.cache.space().from_unit(&u).map_err(env_err)?;
        Ok(PyArray1::from_vec(py, p))
    }

    /// `n` designs drawn uniformly in the normalised box (seeded), as an
    /// `(n, dim)` array of design vectors.
    #[pyo3(signature = (n, seed=None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n: usize,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let mut rng = match seed {
            Some(s) => rand_chacha::ChaCha8Rng::seed_from_u64(s),
            None => rand_chacha::ChaCha8Rng::from_os_rng(),
        };
        let space = self.cache.space();
        let d = space.dim();
        let mut out = Vec::with_capacity(n * d);
        for _ in 0..n {
            let u: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
            out.extend(space.from_unit(&u).map_err(env_err)?);
        }
        PyArray1::from_vec(py, out).reshape([n, d])
    }

    /// Compiles the morphology `x` (checked: every point compiles to a
    /// physically valid model, or the error says why) and writes its MJCF
    /// into the store once: `(path, hash)`.
    fn apply(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<(PathBuf, String)> {
        let morph = self.morph(x)?;
        let point = point_of(&self.cache, &morph)?;
        let (robot_name, store) = (self.robot.clone(), self.store.clone());
        let robot =
            py.allow_threads(|| resolve_morph(&robot_name, &store, &Morph::Point(point)))?;
        let path = self
            .cache
            .store()
            .expect("the cache writes to a store")
            .path_of(&robot.hash)
            .map_err(env_err)?;
        Ok((path, robot.hash.clone()))
    }
}
