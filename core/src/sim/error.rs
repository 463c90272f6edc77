//! The simulation's typed errors (`SimError`): bad configs, bad actions, failed sampling.

use std::path::PathBuf;

use crate::config::InvalidValue;

/// Everything that can go wrong in `sim`. Messages carry the offending key and value.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// A config value is out of range; the key is the dotted TOML path (e.g.
    /// `lidar.n_nearest = 24: must be 1..=23`).
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// A TOML document did not parse or did not match the schema.
    // The parser's message is part of this one (it names the unknown or mistyped key, and
    // callers match on it), so the parser error is a plain field, not the `source()`: a source
    // would print it a second time under `{:#}`.
    #[error("parsing env config{}: {error}", origin.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    Toml {
        /// The file it came from, if any.
        origin: Option<PathBuf>,
        /// The parser's error (names the unknown or mistyped key).
        error: toml::de::Error,
    },
    /// A config file could not be read.
    #[error("reading env config {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// `world.map` could not be used (the message names the file and the reason).
    #[error(transparent)]
    Map(#[from] crate::sim::map::MapError),
    /// `world.set` could not be used (the message names the folder or the member file).
    #[error(transparent)]
    Set(#[from] crate::sim::set::SetError),
    /// An unknown LiDAR spec label was asked for.
    #[error("unknown LiDAR spec {label:?}: expected one of A1..A5, B1..B5, C1..C5")]
    UnknownSpec {
        /// The label given.
        label: String,
    },
    /// Rejection sampling found no valid pose (the world is too crowded for the clearances).
    #[error("could not place {what} after {attempts} attempts: the world is too crowded for the configured clearance")]
    Sampling {
        /// What was being placed ("target", "start", "mover 2", ...).
        what: String,
        /// How many candidates were rejected.
        attempts: u32,
    },
    /// An action index outside 0..num_actions.
    #[error("action {action} out of range: this robot has {num_actions} actions")]
    InvalidAction {
        /// The action given.
        action: u32,
        /// The number of discrete actions.
        num_actions: u32,
    },
    /// A continuous command outside the robot's box, or for a robot without one.
    #[error("command (v = {v} m/s, w = {w} rad/s): {reason}")]
    InvalidCommand {
        /// Linear speed asked for, m/s.
        v: f64,
        /// Angular speed asked for, rad/s.
        w: f64,
        /// What is wrong.
        reason: String,
    },
    /// `VecEnv::step` got the wrong number of actions.
    #[error("got {got} actions for {expected} envs")]
    ActionCount {
        /// Actions given.
        got: usize,
        /// Envs in the vector.
        expected: usize,
    },
    /// `Env::step` was called after the episode ended without a `reset`.
    #[error("step after the episode ended: call reset() first")]
    EpisodeOver,
}
