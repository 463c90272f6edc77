//! The configuration of a whole run: the `[run]`, `[actor]`, `[eval]` and `[learner]` sections
//! (the `[env]` section's schema lives with the simulation, [`crate::sim::EnvConfig`]), TOML
//! layering, `--set` overrides, validation that names the offending key, and the config hash.
//!
//! It lives in `navfleet-core`, not in the learner, so that the launcher validates a whole run
//! without linking libtorch; every algorithm file of the learner names the settings it reads.

pub mod learner;
pub mod run;

pub use learner::*;
pub use run::*;
