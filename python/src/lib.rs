//! `navfleet._native`: the pyo3 extension module behind the `navfleet` Python package.
//!
//! Everything here wraps the workspace's own crates (no copy of the simulation or the policy):
//! `navfleet-core`, `navfleet-offline` (checkpoints, evaluation files, frames, run records) and
//! `navfleet-protocol` (attaching to a live run). It never depends on the launcher or the learner,
//! so the wheel carries neither the supervisor nor libtorch (`.ci/run` checks it).
//! - [`spec`]: resolving a run config, world preset and LiDAR spec into an [`spec::EnvSpec`]
//!   (the same layering as `launcher train --env`), with observation bounds and layout.
//! - [`env`]: `Env` and `VecEnv` over `navfleet_core::sim`, stepped with the GIL released;
//!   `VecEnv` hands the buffers the simulation wrote to numpy without copying them.
//! - [`eval`]: the LiDAR-spec study's 100-target protocol with any Python callable.
//! - [`policy`]: a checkpoint's policy run by the pure-Rust forward pass, and its weights.
//! - [`run`]: a run's live counters read over iceoryx2 through `navfleet-protocol`.
//!
//! The gymnasium classes and `navfleet.Run` are Python (`pysrc/navfleet/`); this module only
//! exposes the Rust objects they are built on. Errors are Python exceptions naming the offending
//! key, value or file; nothing here panics on user input.

use pyo3::prelude::*;

mod env;
mod eval;
mod policy;
mod run;
mod spec;

/// The error of a Rust `anyhow`/`thiserror` failure as a Python `ValueError`, with its whole
/// cause chain (`{:#}`) so the message names the key, value or file.
pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    pyo3::exceptions::PyValueError::new_err(format!("{e:#}"))
}

/// Like [`value_error`] for an `anyhow::Error` (keeps its context chain).
pub(crate) fn anyhow_error(e: anyhow::Error) -> PyErr {
    pyo3::exceptions::PyValueError::new_err(format!("{e:#}"))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<spec::EnvSpec>()?;
    m.add_class::<env::Env>()?;
    m.add_class::<env::VecEnv>()?;
    m.add_class::<policy::Policy>()?;
    m.add_class::<run::RunCounters>()?;
    m.add_function(wrap_pyfunction!(spec::resolve, m)?)?;
    m.add_function(wrap_pyfunction!(spec::world_presets, m)?)?;
    m.add_function(wrap_pyfunction!(spec::lidar_presets, m)?)?;
    m.add_function(wrap_pyfunction!(spec::toml_to_json, m)?)?;
    m.add_function(wrap_pyfunction!(eval::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(env::derive_seed_py, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
