//! `Env` and `VecEnv`: navfleet's simulation stepped from Python with the GIL released.
//!
//! `Env` is one world (`navfleet_core::sim::Env`); `VecEnv` is K worlds stepped by one call
//! (`navfleet_core::sim::VecEnv`, auto-reset inside `step`: Gymnasium's SAME_STEP mode). Env i of
//! a `VecEnv` with root seed s is bit-identical to `Env(spec, derive_seed(s, i))`.
//!
//! Arrays: every call returns fresh numpy arrays (gymnasium's checker forbids returning one
//! buffer twice). `VecEnv.step` hands numpy the very buffers the simulation wrote for rewards,
//! flags and final observations (the `Vec`s move into the arrays, no copy; the simulation gets
//! new ones for the next step, which it overwrites whole) and copies only `obs`, which the
//! simulation keeps as the state `observation()` reads.

use crate::spec::EnvSpec;
use navfleet_core::seed::derive_seed;
use navfleet_core::sim;
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Checks one Python action against the action count.
fn action(a: i64, n: u32) -> PyResult<u32> {
    if a < 0 || a >= i64::from(n) {
        return Err(PyValueError::new_err(format!(
            "action {a} is out of range: this env has actions 0..{n}"
        )));
    }
    Ok(a as u32)
}

/// One navigation world.
#[pyclass(module = "navfleet._native")]
#[derive(Debug)]
pub struct Env {
    inner: sim::Env,
}

#[pymethods]
impl Env {
    /// A fresh env of `spec` seeded with `seed` (reset already: `observation()` is valid).
    #[new]
    fn new(spec: &EnvSpec, seed: u64) -> PyResult<Self> {
        let inner = sim::Env::new(spec.env(), seed).map_err(crate::value_error)?;
        Ok(Self { inner })
    }

    /// Starts a new episode (same RNG stream: a seed is given only at construction); returns
    /// the first observation.
    fn reset<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let obs = py.detach(|| self.inner.reset().to_vec());
        PyArray1::from_vec(py, obs)
    }

    /// The current observation (a copy).
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.observation())
    }

    /// One action: returns (obs, reward, terminated, truncated, info). `info` holds this step's
    /// `reached`, `collided` and `nan_reset` flags and the episode's step count and return.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f32,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let a = self::action(action, self.inner.num_actions())?;
        let inner = &mut self.inner;
        let (info, obs) = py
            .detach(|| inner.step(a).map(|i| (i, inner.observation().to_vec())))
            .map_err(crate::value_error)?;
        self.answer(py, info, obs)
    }

    /// One continuous command of a differential-drive robot, `v` m/s and `w` rad/s inside its
    /// box (`EnvSpec.command_box`): returns what `step` returns. Outside the box: ValueError.
    #[allow(clippy::type_complexity)]
    fn step_command<'py>(
        &mut self,
        py: Python<'py>,
        v: f64,
        w: f64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f32,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let inner = &mut self.inner;
        let (info, obs) = py
            .detach(|| {
                inner
                    .step_command(v, w)
                    .map(|i| (i, inner.observation().to_vec()))
            })
            .map_err(crate::value_error)?;
        self.answer(py, info, obs)
    }

    /// The world as an RGB frame, shape (height, width, 3), uint8: obstacles, movers, LiDAR
    /// rays and hits, the target and the robot with its heading, as `launcher eval --animate`
    /// draws them.
    #[pyo3(signature = (width=400, height=400))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        frame(py, &self.inner, width, height)
    }

    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Number of discrete actions.
    #[getter]
    fn num_actions(&self) -> u32 {
        self.inner.num_actions()
    }

    /// Robot pose (x m, y m, heading rad).
    #[getter]
    fn robot_pose(&self) -> (f64, f64, f64) {
        let p = self.inner.robot_pose();
        (p.x, p.y, p.theta)
    }

    /// Current target (x m, y m).
    #[getter]
    fn target(&self) -> (f64, f64) {
        let t = self.inner.target();
        (t[0], t[1])
    }

    /// The latest LiDAR ranges, m, one per cast ray.
    fn ranges<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, self.inner.ranges())
    }

    /// Counters over the env's lifetime (episodes, steps, targets_reached, collisions,
    /// nan_resets, sampling_failures, unguided_targets).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, self.inner.stats())
    }
}

/// `env` drawn as an (height, width, 3) uint8 array (`Env.render`, `VecEnv.render`).
fn frame<'py>(
    py: Python<'py>,
    env: &sim::Env,
    width: u32,
    height: u32,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let rgb =
        navfleet_offline::animate::frame_rgb(env, width, height).map_err(crate::anyhow_error)?;
    let a = numpy::ndarray::Array3::from_shape_vec((height as usize, width as usize, 3), rgb)
        .map_err(crate::value_error)?;
    Ok(a.into_pyarray(py))
}

fn stats_dict(py: Python<'_>, s: sim::EnvStats) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("episodes", s.episodes)?;
    d.set_item("steps", s.steps)?;
    d.set_item("targets_reached", s.targets_reached)?;
    d.set_item("collisions", s.collisions)?;
    d.set_item("nan_resets", s.nan_resets)?;
    d.set_item("sampling_failures", s.sampling_failures)?;
    d.set_item("unguided_targets", s.unguided_targets)?;
    Ok(d)
}

/// What `VecEnv.step` returns: obs, rewards, terminated, truncated, final_obs, reached,
/// final_return, final_length.
type VecStep<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f32>>,
    Bound<'py, PyArray1<u32>>,
);

/// Most envs of one `VecEnv` (the actors' `actor.num_envs` allows far fewer): a bound, so a
/// typo cannot build envs until memory runs out.
const MAX_ENVS: usize = 65_536;

impl Env {
    /// A step's (obs, reward, terminated, truncated, info) for Python.
    #[allow(clippy::type_complexity)]
    fn answer<'py>(
        &self,
        py: Python<'py>,
        info: sim::StepInfo,
        obs: Vec<f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f32,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let d = PyDict::new(py);
        d.set_item("reached", info.reached)?;
        d.set_item("collided", info.collided)?;
        d.set_item("nan_reset", info.nan_reset)?;
        d.set_item("episode_steps", self.inner.episode_steps())?;
        d.set_item("episode_return", self.inner.episode_return())?;
        Ok((
            PyArray1::from_vec(py, obs),
            info.reward,
            info.terminated,
            info.truncated,
            d,
        ))
    }
}

/// K worlds stepped by one call, auto-resetting ended episodes.
#[pyclass(module = "navfleet._native")]
#[derive(Debug)]
pub struct VecEnv {
    inner: sim::VecEnv,
    actions: Vec<u32>,
}

/// Moves `v` out, leaving a buffer of the same length for the next step.
fn take<T: Clone + Default>(v: &mut Vec<T>) -> Vec<T> {
    std::mem::replace(v, vec![T::default(); v.len()])
}

#[pymethods]
impl VecEnv {
    /// `num_envs` worlds of `spec`; env i is seeded with `derive_seed(seed, i)`.
    #[new]
    fn new(spec: &EnvSpec, num_envs: usize, seed: u64) -> PyResult<Self> {
        if num_envs > MAX_ENVS {
            return Err(PyValueError::new_err(format!(
                "num_envs={num_envs}: at most {MAX_ENVS} envs in one VecEnv"
            )));
        }
        let inner = sim::VecEnv::new(spec.env(), num_envs, seed).map_err(crate::value_error)?;
        Ok(Self {
            inner,
            actions: vec![0; num_envs],
        })
    }

    /// New episodes in every env; returns the observations, shape (num_envs, obs_dim).
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (k, d) = (self.inner.len(), self.inner.obs_dim());
        let obs = py.detach(|| self.inner.reset().to_vec());
        Ok(Array2::from_shape_vec((k, d), obs)
            .map_err(crate::value_error)?
            .into_pyarray(py))
    }

    /// The current observations (a copy), shape (num_envs, obs_dim).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let (k, d) = (self.inner.len(), self.inner.obs_dim());
        Ok(Array2::from_shape_vec((k, d), self.inner.obs.clone())
            .map_err(crate::value_error)?
            .into_pyarray(py))
    }

    /// Steps env i with `actions[i]` (int64 array, one per env). Returns (obs, rewards,
    /// terminated, truncated, final_obs, reached, final_return, final_length): `obs` is what to
    /// act on next (a fresh episode's first observation where one ended), `final_obs` is every
    /// env's true successor observation (the last observation of an ended episode),
    /// `final_return`/`final_length` are valid where an episode ended (NaN / 0 elsewhere).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<VecStep<'py>> {
        let a = actions.as_slice()?;
        let k = self.inner.len();
        if a.len() != k {
            return Err(PyValueError::new_err(format!(
                "actions has {} entries, this VecEnv has {k} envs",
                a.len()
            )));
        }
        let n = self.inner.num_actions();
        for (dst, &src) in self.actions.iter_mut().zip(a) {
            *dst = action(src, n)?;
        }
        let (inner, acts) = (&mut self.inner, &self.actions);
        py.detach(|| inner.step(acts)).map_err(crate::value_error)?;
        let d = self.inner.obs_dim();
        let e = &mut self.inner;
        // `obs` stays with the simulation (`observation()` reads it); the rest is handed over.
        let obs = Array2::from_shape_vec((k, d), e.obs.clone()).map_err(crate::value_error)?;
        let fin =
            Array2::from_shape_vec((k, d), take(&mut e.next_obs)).map_err(crate::value_error)?;
        Ok((
            obs.into_pyarray(py),
            take(&mut e.rewards).into_pyarray(py),
            take(&mut e.terminated).into_pyarray(py),
            take(&mut e.truncated).into_pyarray(py),
            fin.into_pyarray(py),
            take(&mut e.reached).into_pyarray(py),
            take(&mut e.final_return).into_pyarray(py),
            take(&mut e.final_length).into_pyarray(py),
        ))
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.len()
    }

    /// Observation length per env.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }

    /// Number of discrete actions.
    #[getter]
    fn num_actions(&self) -> u32 {
        self.inner.num_actions()
    }

    /// Env i as an RGB frame (see `Env.render`).
    #[pyo3(signature = (index=0, width=400, height=400))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        index: usize,
        width: u32,
        height: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let env = self.inner.envs().get(index).ok_or_else(|| {
            PyValueError::new_err(format!(
                "env index {index} is out of range: this VecEnv has {} envs",
                self.inner.len()
            ))
        })?;
        frame(py, env, width, height)
    }

    /// Counters summed over all envs (see `Env.stats`).
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        stats_dict(py, self.inner.stats())
    }
}

/// `derive_seed(root, index)`: the seed of env `index` of a `VecEnv` with root seed `root`
/// (`navfleet_core::seed::derive_seed`).
#[pyfunction]
#[pyo3(name = "derive_seed")]
pub fn derive_seed_py(root: u64, index: u64) -> u64 {
    derive_seed(root, index)
}
