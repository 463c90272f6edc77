//! `evaluate`: the LiDAR-spec study's evaluation protocol (§3.2, `navfleet_core::sim::evaluate`)
//! driven by any Python callable, returning the report `launcher eval` writes.

use crate::spec::EnvSpec;
use navfleet_core::seed::{derive_seed, stream};
use navfleet_core::sim::{self, Action, EvalOptions};
use navfleet_offline::eval::EvalFile;
use numpy::PyArray1;
use pyo3::prelude::*;

/// Runs the protocol with `policy(obs) -> action` (obs a float32 array; any int-like action) in
/// a fresh env of `spec`. `seed` defaults to the one `launcher eval` derives from the run's seed.
/// Returns the report as JSON text (the fields of `launcher eval`'s eval-<world>.json, with
/// `checkpoint` null). An exception raised by `policy`, or a result that is not an action in
/// range, ends the evaluation and is raised from here.
#[pyfunction]
#[pyo3(signature = (spec, policy, targets=100, max_steps_per_target=600, max_attempts=10_000, seed=None, record_trajectory=false))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    py: Python<'_>,
    spec: &EnvSpec,
    policy: Bound<'_, PyAny>,
    targets: u32,
    max_steps_per_target: u32,
    max_attempts: u32,
    seed: Option<u64>,
    record_trajectory: bool,
) -> PyResult<String> {
    let opts = EvalOptions {
        targets,
        max_steps_per_target,
        record_trajectory,
        max_attempts,
    };
    for (name, v) in [
        ("targets", targets),
        ("max_steps_per_target", max_steps_per_target),
        ("max_attempts", max_attempts),
    ] {
        if v == 0 {
            return Err(crate::value_error(format!("{name} must be >= 1, got 0")));
        }
    }
    let seed = seed.unwrap_or_else(|| derive_seed(spec.cfg.run.seed, stream::OFFLINE_EVAL));
    let n = spec.env().num_actions();
    let mut err: Option<PyErr> = None;
    let mut steps = 0u64;
    // What stops the protocol at the next step: an action the env refuses.
    const STOP: Action = Action::Index(u32::MAX);
    let mut act = |obs: &[f32]| -> Action {
        if err.is_some() {
            return STOP;
        }
        // A native policy (`Policy.act`) runs no Python bytecode, so Ctrl-C would wait for the
        // whole protocol: check for signals now and then.
        steps += 1;
        if steps.is_multiple_of(1024) {
            if let Err(e) = py.check_signals() {
                err = Some(e);
                return STOP;
            }
        }
        let r = policy.call1((PyArray1::from_slice(py, obs),));
        // An int is a discrete action; a pair of numbers a (v m/s, w rad/s) command, as a
        // continuous `Policy.act` returns it.
        let r = r.and_then(|a| match a.extract::<i64>() {
            Ok(i) => Ok(Err(i)),
            Err(_) => a.extract::<Vec<f64>>().map(Ok),
        });
        match r {
            Ok(Err(a)) if a >= 0 && a < i64::from(n) => Action::Index(a as u32),
            Ok(Err(a)) => {
                err = Some(crate::value_error(format!(
                    "the policy returned action {a}: this env has actions 0..{n}"
                )));
                STOP
            }
            Ok(Ok(c)) if c.len() == 2 => Action::Command(c[0], c[1]),
            Ok(Ok(c)) => {
                err = Some(crate::value_error(format!(
                    "the policy returned {} numbers: a command is (v, w)",
                    c.len()
                )));
                STOP
            }
            Err(e) => {
                err = Some(e);
                STOP
            }
        }
    };
    let res = sim::evaluate(spec.env(), &mut act, &opts, seed);
    if let Some(e) = err {
        return Err(e);
    }
    let report = res.map_err(crate::value_error)?;
    let out = EvalFile::new(None, spec_label(spec), seed, opts, None, report);
    // Serialized directly (no `to_value` or text round trip, which would change f32 digits or
    // the last bit of f64 scores): the same layout and bytes `launcher eval` writes.
    serde_json::to_string(&out).map_err(crate::value_error)
}

fn spec_label(spec: &EnvSpec) -> String {
    let l = spec.label_str();
    if l.is_empty() {
        "train".into()
    } else {
        l.to_string()
    }
}
