//! `Policy`: a checkpoint's network run by navfleet's pure-Rust forward pass (what actors and
//! `launcher eval` run), and its weights as numpy arrays.

use crate::spec::EnvSpec;
use navfleet_core::policy::{self, NetworkKind};
use navfleet_offline::checkpoint::{open_checkpoint, OpenedCheckpoint};
use numpy::ndarray::{Array2, ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// A trained policy loaded from a checkpoint, or from a run directory: the kept checkpoint its
/// `summary.json` names (the weights that met the run's target), else its newest checkpoint.
#[pyclass(frozen, module = "navfleet._native")]
#[derive(Debug)]
pub struct Policy {
    net: policy::Policy,
    ck: OpenedCheckpoint,
}

fn kind_name(k: NetworkKind) -> &'static str {
    match k {
        NetworkKind::MlpQ => "mlp_q",
        NetworkKind::DuelingQ => "dueling_q",
        NetworkKind::MlpActorCritic => "mlp_actor_critic",
        NetworkKind::LocalNotionActorCritic => "local_notion_actor_critic",
    }
}

#[pymethods]
impl Policy {
    /// Loads `checkpoint` (a checkpoint directory or a run directory) with its run's config
    /// (`config` overrides it), with the same checks as `launcher eval`.
    #[staticmethod]
    #[pyo3(signature = (checkpoint, config=None))]
    fn load(checkpoint: PathBuf, config: Option<PathBuf>) -> PyResult<Self> {
        let ck = open_checkpoint(&checkpoint, config.as_deref()).map_err(crate::anyhow_error)?;
        let net = policy::Policy::from_flat(&ck.layout, &ck.flat).map_err(crate::value_error)?;
        Ok(Self { net, ck })
    }

    /// Batched forward pass of `obs` (float32, shape (batch, obs_dim)). Returns
    /// `{"q_values": (batch, n_actions)}` for Q-networks, `{"logits": (batch, n_actions),
    /// "value": (batch, 1)}` for actor-critics, `{"mean": (batch, 2), "log_std": (2,),
    /// "value": (batch, 1)}` for a continuous (Gaussian) policy, in unit command coordinates.
    /// `keys` (uint64, one per row) are the per-sample shuffle keys of a Local Notion network
    /// with `shuffle = "per_sample"` (default: all 0).
    #[pyo3(signature = (obs, keys=None))]
    fn forward<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        keys: Option<PyReadonlyArray1<'py, u64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (b, d) = obs.as_array().dim();
        let l = self.net.layout();
        if d != l.obs_dim {
            return Err(PyValueError::new_err(format!(
                "obs has {d} columns, the network takes {}",
                l.obs_dim
            )));
        }
        let flat = obs.as_slice()?.to_vec();
        let keys = match keys {
            Some(k) => k.as_slice()?.to_vec(),
            None => vec![0; b],
        };
        if keys.len() != b {
            return Err(PyValueError::new_err(format!(
                "keys has {} entries, obs has {b} rows",
                keys.len()
            )));
        }
        let net = &self.net;
        let out = py
            .detach(|| net.forward_batch_keyed(&flat, b, &keys))
            .map_err(crate::value_error)?;
        let n = l.n_actions;
        let d = PyDict::new(py);
        let primary = Array2::from_shape_vec((b, n), out.primary).map_err(crate::value_error)?;
        if l.kind.is_q() {
            d.set_item("q_values", primary.into_pyarray(py))?;
            return Ok(d);
        }
        if let Some(log_std) = net.log_std() {
            d.set_item("mean", primary.into_pyarray(py))?;
            d.set_item("log_std", log_std.to_vec().into_pyarray(py))?;
        } else {
            d.set_item("logits", primary.into_pyarray(py))?;
        }
        let v = Array2::from_shape_vec((b, 1), out.value).map_err(crate::value_error)?;
        d.set_item("value", v.into_pyarray(py))?;
        Ok(d)
    }

    /// The greedy action for one observation (float32, obs_dim), as `launcher eval` acts: the
    /// argmax of the Q-values or logits (an int), or for a continuous policy its mean command
    /// clipped to the box, as a float64 array `[v m/s, w rad/s]` (what `env.step` of
    /// `navfleet.make(..., continuous=True)` takes).
    #[pyo3(signature = (obs, key=0))]
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray1<'py, f32>,
        key: u64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let obs = obs.as_slice()?;
        if !self.net.layout().is_gaussian() {
            let a = self
                .net
                .greedy_action(obs, key)
                .map_err(crate::value_error)?;
            return Ok(a.into_pyobject(py)?.into_any());
        }
        let m = self.net.mean_action(obs, key).map_err(crate::value_error)?;
        let (v, w) = self
            .ck
            .config
            .env
            .robot
            .model
            .unit_command([m[0], m[1]])
            .ok_or_else(|| {
                PyValueError::new_err("a continuous policy needs a diff_drive robot's command box")
            })?;
        let cmd = vec![v, w];
        Ok(cmd.into_pyarray(py).into_any())
    }

    /// True for a continuous (Gaussian) policy: `act` returns a command, not an index.
    #[getter]
    fn continuous(&self) -> bool {
        self.ck.layout.is_gaussian()
    }

    /// Every tensor of the network by name (`trunk.0.weight`, ...), float32 arrays in
    /// PyTorch's `nn.Linear` layout ([out, in]).
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for t in self.ck.layout.tensors() {
            let a: ArrayD<f32> = ArrayD::from_shape_vec(
                IxDyn(&t.shape),
                self.ck.flat[t.offset..t.offset + t.len].to_vec(),
            )
            .map_err(crate::value_error)?;
            let arr: Bound<'py, PyArrayDyn<f32>> = a.into_pyarray(py);
            d.set_item(&t.name, arr)?;
        }
        Ok(d)
    }

    /// The env the checkpoint's run trained in (for `navfleet.make(spec=...)`).
    fn spec(&self) -> EnvSpec {
        EnvSpec::new(self.ck.config.clone(), String::new())
    }

    /// Network kind: mlp_q, dueling_q, mlp_actor_critic or local_notion_actor_critic.
    #[getter]
    fn kind(&self) -> &'static str {
        kind_name(self.ck.layout.kind)
    }

    /// Observation length the network takes.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.ck.layout.obs_dim
    }

    /// Number of actions (of command axes, 2, for a continuous policy).
    #[getter]
    fn num_actions(&self) -> usize {
        self.ck.layout.n_actions
    }

    /// The checkpoint directory.
    #[getter]
    fn checkpoint(&self) -> String {
        self.ck.dir.display().to_string()
    }

    /// Env steps the checkpoint had trained on (None if its metadata does not say).
    #[getter]
    fn env_steps(&self) -> Option<u64> {
        self.ck.env_steps
    }

    /// The layout's hash (as in the checkpoint's metadata).
    #[getter]
    fn layout_hash(&self) -> u64 {
        self.ck.layout.layout_hash()
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(kind={}, obs_dim={}, num_actions={}, checkpoint={:?})",
            self.kind(),
            self.obs_dim(),
            self.num_actions(),
            self.checkpoint()
        )
    }
}
