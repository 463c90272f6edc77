//! navfleet-core: what every navfleet process shares, with no IPC and no libtorch.
//!
//! - [`sim`]: the navigation worlds of both papers on rapier2d (`Env`, `VecEnv`, `evaluate`).
//! - [`policy`]: the weight layout shared with the learner and the pure-Rust forward pass.
//! - [`config`]: the configuration of a whole run (run, actor, learner and env sections),
//!   layering, `--set` overrides, validation and the config hash.
//! - [`checkpoint_format`]: the checkpoint format version, metadata keys and checksum.
//! - [`seed`]: the one generator, seed derivation and content hash.
//! - [`episode_log`]: episode bookkeeping and `episodes.jsonl`.
//! - [`ingest`]: the rules a transition record must pass before the learner stages it.
//! - [`signals`]: SIGINT/SIGTERM as a polled stop flag.
//! - [`cpu`]: the CPU's model and compute features (`run.json`, benchmarks, the learner's precision).
//! - [`log`]: [`out!`] and [`elog!`], `println!`/`eprintln!` that never panic on a failed write.
pub mod checkpoint_format;
pub mod config;
pub mod cpu;
pub mod episode_log;
pub mod fsutil;
pub mod ingest;
pub mod log;
pub mod policy;
pub mod seed;
pub mod signals;
pub mod sim;

/// Exit status of a learner whose training diverged (`learner.guard.max_rollbacks` used up):
/// the launcher fails the run instead of restarting it, since a learner resumed from its last
/// checkpoint would diverge the same way.
pub const EXIT_DIVERGED: i32 = 3;
