//! navfleet's offline tools: everything that works from a run's files and checkpoints rather
//! than from its processes.
//!
//! It owns: opening and verifying checkpoints without libtorch ([`checkpoint`]), the run records
//! (`run.json`, `summary.json`; [`record`]), the LiDAR-spec study's evaluation and its report
//! file ([`eval`]), world frames and GIF animation ([`animate`]), world figures ([`render`]),
//! training and study plots ([`plot`]), the TensorBoard event writer and the mirror of a run's
//! JSON lines into it ([`tensorboard`]), and ONNX export ([`export`]).
//!
//! Three features, all on by default, leave out what a reader of runs may not need: `figures`
//! (plotters: [`render`], [`plot`], `eval --plot`), `tensorboard` (prost: [`tensorboard`]) and
//! `export` (prost and its code generator: [`export`]). The Python package turns them off, so
//! its wheel compiles none of them; checkpoints, evaluation, frames, GIFs and records need none.
//!
//! It never spawns a process and never touches iceoryx2 or any other IPC: it depends on
//! `navfleet-core` only, not on `navfleet-protocol` (`.ci/run` checks it). The launcher's CLI
//! and the Python package are its users; the supervisor that starts and watches a run lives in
//! the launcher.

pub mod animate;
pub mod checkpoint;
#[cfg(feature = "figures")]
pub(crate) mod draw;
pub mod eval;
#[cfg(feature = "export")]
pub mod export;
#[cfg(feature = "figures")]
pub mod plot;
pub mod record;
#[cfg(feature = "figures")]
pub mod render;
pub(crate) mod scene;
#[cfg(feature = "tensorboard")]
pub mod tensorboard;

/// Writes `bytes` to `path` atomically (`navfleet_core::fsutil::write_atomic`), as an `anyhow`
/// error naming the path.
pub(crate) fn write_atomic(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    Ok(navfleet_core::fsutil::write_atomic(path, bytes)?)
}
