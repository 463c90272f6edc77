//! Starting, supervising and stopping a run: the learner and N actors as child processes,
//! restarts of crashed actors with backoff, stop conditions, the ordered shutdown, and cleanup of
//! every shared-memory resource of the run.
//!
//! Lifecycle (see ARCHITECTURE.md): create run dir -> spawn learner -> spawn actors (they join
//! once the learner announces the run) -> supervise (1 s counters, 100 ms child checks) -> stop:
//! SIGTERM actors, wait (they flush and wait for the learner's receipt), then SIGTERM the learner
//! (final checkpoint), then remove the run's iceoryx2 files.
//!
//! [`run`] walks these phases in order, one file each: `prepare.rs` (setup: the checked options,
//! the run directory), `spawn.rs` (the children: learner, actors, bridge), `supervisor.rs` (the
//! loop: tending children, sampling counters, the stop conditions), `stop.rs` (the ordered stop)
//! and `finish.rs` (cleanup and `summary.json`). `meter.rs` samples the counters for the display
//! and `throughput.jsonl`, `child.rs` holds the child-process helpers the launcher's other
//! commands share, and `stats.rs` is `launcher stats`, which attaches to a run from outside.

mod child;
mod finish;
mod meter;
mod prepare;
mod spawn;
mod stats;
mod stop;
mod supervisor;

pub(crate) use child::{
    append_line, describe, signal, spawn_child, spawn_child_secret, tail, wait_until,
};
pub(crate) use finish::collect_tagged;
pub use stats::stats;

use crate::display::Summary;
use crate::rundir;
use crate::secret::RunSecret;
use crate::slot::Slot;
use crate::trusted::ChildCounters;
use anyhow::Result;
use meter::Meter;
use navfleet_core::config::RunConfig;
use navfleet_offline::tensorboard::mirror::Mirror;
use navfleet_protocol as proto;
use std::path::PathBuf;
use std::time::Duration;

/// How often the loop checks the children for exits and due restarts.
const CHILD_CHECK: Duration = Duration::from_millis(100);
/// How often the counters are sampled, shown and appended to `throughput.jsonl`.
const COUNTERS_INTERVAL: Duration = Duration::from_secs(1);
/// Samples taken before this many seconds (the warm-up) stay out of the run's mean rates.
const WARM_UP_S: f64 = 3.0;
/// How long a SIGTERMed actor may take to flush before it is killed.
const ACTOR_STOP_DEADLINE: Duration = Duration::from_secs(20);
/// How long a SIGTERMed learner may take to write its final checkpoint before it is killed.
const LEARNER_STOP_DEADLINE: Duration = Duration::from_secs(180);

/// What kind of run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Train: the learner trains, evaluates and checkpoints.
    Train,
    /// Bench: the learner only consumes and counts; measures the rollout fleet alone.
    Bench,
}

impl Mode {
    /// The mode's name in `run.json`, `summary.json` and the live display.
    fn name(self) -> &'static str {
        match self {
            Mode::Train => "train",
            Mode::Bench => "bench",
        }
    }
}

/// Launch options.
#[derive(Debug, Clone)]
pub struct Options {
    /// Number of actor processes.
    pub actors: u32,
    /// Train or bench.
    pub mode: Mode,
    /// Where run directories are created.
    pub runs_root: PathBuf,
    /// Use exactly this run directory.
    pub run_dir: Option<PathBuf>,
    /// Directory holding the `learner` and `actor` binaries.
    pub bin_dir: PathBuf,
    /// Resume the learner from the run directory's latest checkpoint.
    pub resume: bool,
    /// Actors re-send their first step instead of stepping (`launcher bench --synthetic`).
    pub synthetic: bool,
    /// Accept actor hosts (`--listen`): this host's bridge listens there.
    pub listen: Option<Listen>,
}

/// `launcher train --listen`: where this host's bridge listens, and its link options.
#[derive(Debug, Clone)]
pub struct Listen {
    /// The endpoint (`tls/0.0.0.0:7447`).
    pub endpoint: String,
    /// The bridge's link options (`--tls-ca F ...` or `--insecure-tcp`).
    pub link_args: Vec<String>,
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run directory.
    pub run_dir: PathBuf,
    /// Why it stopped.
    pub reason: String,
    /// Whether it failed (non-zero exit).
    pub failed: bool,
    /// Counters summary at the end.
    pub last: Summary,
    /// Mean env steps/s over the measured window (after warm-up).
    pub env_steps_per_s: f64,
    /// Mean learner updates/s over the measured window.
    pub updates_per_s: f64,
}

/// Runs a whole training (or bench) run and returns how it ended.
///
/// Errors never skip the cleanup: one in the supervise loop (e.g. a full disk while restarting
/// an actor) ends the run through the ordered stop as a failure, and one before or after it still
/// removes the run's iceoryx2 files.
pub fn run(cfg: RunConfig, opts: &Options) -> Result<Outcome> {
    let launch = Launch::prepare(cfg, opts)?;
    let prefix = launch.prefix.clone();
    let result = supervisor::run_prepared(launch);
    if result.is_err() {
        // Every port of this process is dropped by now; the children are stopped.
        finish::remove_run_files(&prefix);
    }
    result
}

/// Setup, decided before the first child starts: the checked options and binaries, the run
/// directory, and what the children are told.
struct Launch {
    cfg: RunConfig,
    actors: u32,
    mode: Mode,
    resume: bool,
    synthetic: bool,
    learner_bin: PathBuf,
    actor_bin: PathBuf,
    dir: PathBuf,
    logs: PathBuf,
    prefix: String,
    limits: proto::Limits,
    /// The run directory's lock and the prefix's claim, held until the run is over.
    _guards: (rundir::DirLock, navfleet_protocol::leftovers::RunClaim),
    /// The run's secret, handed to each child through a pipe (never a file, argv or env).
    secret: RunSecret,
    /// Accepting actor hosts: the bridge's endpoint and link options.
    listen: Option<Listen>,
    bridge_bin: PathBuf,
}

/// The running launch: its children, the sampled counters, and whether it has failed.
struct Supervisor {
    launch: Launch,
    learner: Slot,
    actors: Vec<Slot>,
    meter: Meter,
    /// Mirrors the run's JSON lines into `tb/` (TensorBoard).
    tb: Mirror,
    failed: bool,
    /// Only the counters of these children count (display, logs, stop conditions).
    children: ChildCounters,
}
