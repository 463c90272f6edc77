//! The configuration of a whole run: the `[run]`, `[actor]`, `[eval]` and `[learner]` sections
//! (the `[env]` section's schema lives with the simulation, [`crate::sim::EnvConfig`]), TOML
//! layering, `--set` overrides, validation that names the offending key, and the config hash.
//!
//! It lives in `navfleet-core`, not in the learner, so that the launcher validates a whole run
//! without linking libtorch; every algorithm file of the learner names the settings it reads.
//!
//! - [`run`]: [`RunConfig`], loading, overrides, validation, the hash;
//! - [`sections`]: the `[run]`, `[actor]`, `[eval]` and `[supervise]` sections;
//! - [`learner`]: [`LearnerConfig`] (checkpoint, metrics) and [`ConfigError`];
//! - [`network`], [`dqn`], [`a2c`], [`ppo`]: the learner's network and per-algorithm sections;
//! - [`guard`]: [`GuardConfig`], the learner's numerical guards;
//! - [`layering`]: the one TOML layering rule every layered config uses;
//! - [`invalid`]: [`InvalidValue`], the one "key = value: reason" error;
//! - [`reference`]: the configuration reference (`docs/config.md`), generated from these types.

pub mod a2c;
pub mod dqn;
pub mod guard;
pub mod invalid;
pub mod layering;
pub mod learner;
pub mod network;
pub mod ppo;
pub mod reference;
pub mod run;
pub mod sections;

pub use a2c::*;
pub use dqn::*;
pub use guard::*;
pub use invalid::{mem_available, InvalidValue, MAX_MS, MAX_SECONDS};
pub use layering::layer;
pub use learner::*;
pub use network::*;
pub use ppo::*;
pub use run::*;
pub use sections::*;
