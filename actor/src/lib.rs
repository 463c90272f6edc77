//! navfleet's libtorch-free library: the simulation (`sim`), the pure-Rust policy (`policy`), and
//! the run configuration shared by the launcher, the actors and the learner.
pub mod learner_config;
pub mod policy;
pub mod sim;
pub mod run_config;
