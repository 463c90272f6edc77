//! `RunCounters`: the latest `Counters` record of every live process of a run, read over
//! iceoryx2 through `navfleet-protocol` (the same reader `launcher stats` uses).
//!
//! Like `launcher stats`, Python is not started by the run's launcher and so has no secret: the
//! records are read unverified (display only, never a decision; ARCHITECTURE.md, "Trust
//! boundary"). Fork safety: an iceoryx2 node inherited by a forked child must never be used or
//! dropped there (a child's drop deletes the parent's resources: they are the same files), so the
//! object remembers the pid that created it, refuses to work in any other, and leaks its ports
//! there instead of dropping them.

use iceoryx2::prelude::*;
use navfleet_protocol::{self as proto, role, Counters, CountersReader};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::mem::ManuallyDrop;
use std::path::PathBuf;

/// The thread-safe flavour of iceoryx2's IPC service: the reader's ports may then be used and
/// dropped from any Python thread (a plain `ipc::Service` port is `Rc`-based and would need
/// `unsendable`, whose wrong-thread check panics).
type Ipc = ipc_threadsafe::Service;

/// A run's counters reader (see the module docs).
#[pyclass(module = "navfleet._native")]
pub struct RunCounters {
    // Field order: the reader's ports go before the node that owns them.
    reader: Option<ManuallyDrop<CountersReader<Ipc>>>,
    node: Option<ManuallyDrop<Node<Ipc>>>,
    pid: u32,
    prefix: String,
}

impl std::fmt::Debug for RunCounters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunCounters")
            .field("prefix", &self.prefix)
            .field("pid", &self.pid)
            .field("open", &self.reader.is_some())
            .finish()
    }
}

fn role_name(r: u32) -> &'static str {
    match r {
        role::LEARNER => "learner",
        role::ACTOR => "actor",
        role::LAUNCHER => "launcher",
        role::PEER => "peer",
        _ => "unknown",
    }
}

fn counters_dict<'py>(py: Python<'py>, c: &Counters) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("role", role_name(c.role))?;
    d.set_item("id", c.id)?;
    d.set_item("pid", c.pid)?;
    d.set_item("incarnation", c.incarnation)?;
    d.set_item("heartbeat", c.heartbeat)?;
    d.set_item("unix_s", c.unix_ns as f64 / 1e9)?;
    d.set_item("protocol_version", c.protocol_version)?;
    d.set_item("env_steps", c.env_steps)?;
    d.set_item("transitions", c.transitions)?;
    d.set_item("messages", c.messages)?;
    d.set_item("drops", c.drops)?;
    d.set_item("refused", c.refused)?;
    d.set_item("refused_invalid", c.refused_invalid)?;
    d.set_item("episodes", c.episodes)?;
    d.set_item("updates", c.updates)?;
    d.set_item("skipped_updates", c.skipped_updates)?;
    d.set_item("rollbacks", c.rollbacks)?;
    d.set_item("replay_size", c.replay_size)?;
    d.set_item("weight_version", c.weight_version)?;
    d.set_item("weights_refused", c.weights_refused)?;
    d.set_item("busy_s", c.busy_ns as f64 / 1e9)?;
    d.set_item("transport_s", c.transport_ns as f64 / 1e9)?;
    let f = |v: f32| if v.is_finite() { Some(v) } else { None };
    d.set_item("episode_return_avg", f(c.episode_return_avg))?;
    d.set_item("episode_len_avg", f(c.episode_len_avg))?;
    d.set_item("policy_lag_min", f(c.policy_lag_min))?;
    d.set_item("policy_lag_mean", f(c.policy_lag_mean))?;
    d.set_item("policy_lag_max", f(c.policy_lag_max))?;
    d.set_item("eval_success", f(c.eval_success))?;
    d.set_item("loss", f(c.loss))?;
    d.set_item("mean_value", f(c.mean_value))?;
    d.set_item("value_bound", f(c.value_bound))?;
    d.set_item(
        "learning_warnings",
        proto::learning::names(c.learning_flags),
    )?;
    d.set_item("mac_refused", c.mac_refused)?;
    Ok(d)
}

impl RunCounters {
    fn check_pid(&self) -> PyResult<()> {
        if std::process::id() != self.pid {
            return Err(PyRuntimeError::new_err(format!(
                "this run reader was opened by process {} and cannot be used in process {} (a fork child): open a new navfleet.Run there",
                self.pid,
                std::process::id()
            )));
        }
        Ok(())
    }
}

#[pymethods]
impl RunCounters {
    /// Attaches to the run of `run_dir` (its run.json names the iceoryx2 prefix).
    #[new]
    fn new(run_dir: PathBuf) -> PyResult<Self> {
        let (prefix, cfg) =
            navfleet_offline::record::attach_info(&run_dir).map_err(crate::anyhow_error)?;
        let limits = proto::Limits::with_max_actors(cfg.run.max_actors as usize);
        let name = format!("python-{}", std::process::id());
        let node = proto::create_node::<Ipc>(&prefix, &name).map_err(|e| {
            PyRuntimeError::new_err(format!(
                "creating an iceoryx2 node for prefix {prefix}: {e}"
            ))
        })?;
        let reader = CountersReader::new_unverified(&node, &limits).map_err(|e| {
            PyRuntimeError::new_err(format!("subscribing to the counters of {prefix}: {e}"))
        })?;
        Ok(Self {
            reader: Some(ManuallyDrop::new(reader)),
            node: Some(ManuallyDrop::new(node)),
            pid: std::process::id(),
            prefix,
        })
    }

    /// The latest record of every process seen so far, as dicts sorted by (role, id,
    /// incarnation). Processes that exited before this reader attached are not seen.
    fn poll<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.check_pid()?;
        let reader = self
            .reader
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("this run reader is closed"))?;
        let recs = reader
            .poll()
            .map_err(|e| PyRuntimeError::new_err(format!("reading counters: {e}")))?;
        recs.iter().map(|c| counters_dict(py, c)).collect()
    }

    /// The run's iceoryx2 prefix.
    #[getter]
    fn prefix(&self) -> String {
        self.prefix.clone()
    }

    /// Releases the iceoryx2 ports and node (idempotent; in a fork child they are leaked, never
    /// dropped).
    fn close(&mut self) {
        let mine = std::process::id() == self.pid;
        if let Some(r) = self.reader.take() {
            if mine {
                drop(ManuallyDrop::into_inner(r));
            }
        }
        if let Some(n) = self.node.take() {
            if mine {
                drop(ManuallyDrop::into_inner(n));
                // Attaching created the run's iceoryx2 management file; a run that is over
                // (no live node, no launcher holding its claim) would keep it for ever, so its
                // files go as `launcher clean` would remove them. A live run refuses and keeps
                // all of them.
                let _ = proto::leftovers::remove_dead(&self.prefix);
            }
        }
    }
}

impl Drop for RunCounters {
    fn drop(&mut self) {
        self.close();
    }
}
