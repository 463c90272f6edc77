//! navfleet's libtorch-free library: the simulation (`sim`), the pure-Rust policy (`policy`), and
//! the run configuration shared by the launcher, the actors and the learner, and the actor
//! process (`process`, the only module here that speaks IPC; `sim` and `policy` never do).
pub mod episode_log;
pub mod learner_config;
pub mod policy;
pub mod process;
pub mod run_config;
pub mod signals;
pub mod sim;
