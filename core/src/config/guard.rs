//! `[learner.guard]`: the learner's numerical guards: the magnitude bound on
//! ingested values, when a loss skips its update, when skips roll the networks back to the last
//! good snapshot, and which weights may never be published.

use serde::{Deserialize, Serialize};

use super::invalid::{count, ensure, InvalidValue};

/// Largest value any bound of this section accepts: far beyond anything a sane network or
/// environment produces, and well inside f32 (3.4e38), so "values near `f32::MAX`" stay refused.
pub const MAX_GUARD_BOUND: f64 = 1e30;

/// Largest `learner.guard.skips_before_rollback` and `snapshot_every_updates`.
pub const MAX_GUARD_COUNT: u64 = 1_000_000;

/// The learner's numerical guards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuardConfig {
    /// Largest |value| accepted in an ingested observation, successor observation or reward;
    /// a record beyond it (or non-finite) is refused and counted (`obs`, `next_obs`, `reward`).
    /// The worlds' observations are distances and angles of a few metres and radians and the
    /// rewards are at most a few hundred, so the default 1e6 only refuses garbage.
    /// In (0, [`MAX_GUARD_BOUND`]]. Default 1e6.
    pub max_abs_value: f64,
    /// A loss above this (or non-finite) skips its update: no backward pass, no optimizer step.
    /// The Huber loss of DQN grows linearly with the TD error and A2C's value loss with its
    /// square; with rewards of at most a few hundred and gamma 0.995 neither comes near 1e10
    /// unless training diverges (a run measured 1.8e8 at `lr = 10` and NaN at `lr = 1e12`).
    /// In (0, [`MAX_GUARD_BOUND`]]. Default 1e10.
    pub max_loss: f64,
    /// Skipped updates in a row after which the networks and the optimizer roll back to the
    /// last good snapshot, 1..=[`MAX_GUARD_COUNT`]. Default 3.
    pub skips_before_rollback: u64,
    /// A good snapshot (networks and optimizer state, in memory) is taken every this many
    /// applied updates, from a state whose loss passed the guard, 1..=[`MAX_GUARD_COUNT`].
    /// Default 100 (online, target and Adam's two moments: about 2 MB copied every 100 updates
    /// for the default network).
    pub snapshot_every_updates: u64,
    /// Largest |weight| the learner publishes or checkpoints; weights beyond it (or
    /// non-finite) are never published: the learner rolls back and publishes the snapshot.
    /// In (0, [`MAX_GUARD_BOUND`]]. Default 1e6.
    pub max_abs_weight: f64,
    /// Rollbacks after which the learner gives up: it writes a final checkpoint of the last good
    /// weights and exits with an error ("training diverged"), so a run that cannot train fails
    /// instead of looping. 0 = never give up. 0..=[`MAX_GUARD_COUNT`]. Default 100.
    pub max_rollbacks: u64,
}

impl Default for GuardConfig {
    fn default() -> Self {
        Self {
            max_abs_value: 1e6,
            max_loss: 1e10,
            skips_before_rollback: 3,
            snapshot_every_updates: 100,
            max_abs_weight: 1e6,
            max_rollbacks: 100,
        }
    }
}

impl GuardConfig {
    /// Checks every key; the first offending one wins.
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        for (key, v) in [
            ("learner.guard.max_abs_value", self.max_abs_value),
            ("learner.guard.max_loss", self.max_loss),
            ("learner.guard.max_abs_weight", self.max_abs_weight),
        ] {
            ensure(
                v.is_finite() && v > 0.0 && v <= MAX_GUARD_BOUND,
                key,
                v,
                format!("must be a finite number in (0, {MAX_GUARD_BOUND:e}]"),
            )?;
        }
        count(
            "learner.guard.skips_before_rollback",
            self.skips_before_rollback,
            1,
            MAX_GUARD_COUNT,
        )?;
        count(
            "learner.guard.snapshot_every_updates",
            self.snapshot_every_updates,
            1,
            MAX_GUARD_COUNT,
        )?;
        count(
            "learner.guard.max_rollbacks",
            self.max_rollbacks,
            0,
            MAX_GUARD_COUNT,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_the_key() {
        GuardConfig::default().validate().unwrap();
        type Edit = fn(&mut GuardConfig);
        let cases: [(Edit, &str); 6] = [
            (|g| g.max_loss = f64::NAN, "learner.guard.max_loss = NaN"),
            (|g| g.max_loss = 0.0, "learner.guard.max_loss = 0"),
            (|g| g.max_abs_value = 1e31, "learner.guard.max_abs_value"),
            (
                |g| g.max_abs_weight = -1.0,
                "learner.guard.max_abs_weight = -1",
            ),
            (
                |g| g.skips_before_rollback = 0,
                "learner.guard.skips_before_rollback = 0",
            ),
            (
                |g| g.max_rollbacks = MAX_GUARD_COUNT + 1,
                "learner.guard.max_rollbacks",
            ),
        ];
        for (set, want) in cases {
            let mut g = GuardConfig::default();
            set(&mut g);
            let msg = g.validate().unwrap_err().to_string();
            assert!(msg.starts_with(want), "{msg:?} should start with {want:?}");
        }
    }
}
