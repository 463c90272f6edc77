//! The one "key = value: reason" error of every configuration section (run, actor, eval,
//! learner and env), and the range checks several sections share.

use std::fmt::Display;

/// A configuration value outside its domain. Displays as `{key} = {value}: {reason}`, e.g.
/// `learner.dqn.batch_size = 0: must be > 0` or `lidar.n_nearest = 24: must be 1..=23`.
///
/// [`crate::config::RunConfigError`], [`crate::config::ConfigError`] and
/// [`crate::sim::SimError`] each carry it as their `Invalid` variant.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key} = {value}: {reason}")]
pub struct InvalidValue {
    /// Full dotted key as written in a run config's `[env]` section or a run config, e.g.
    /// `learner.dqn.lr` or `world.obstacles[3].(x, y)`.
    pub key: String,
    /// The offending value, formatted.
    pub value: String,
    /// The rule it breaks ("must be > 0").
    pub reason: String,
}

impl InvalidValue {
    /// The error for `key = value` breaking `reason`.
    pub fn new(key: impl Into<String>, value: impl Display, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// `Ok` when `ok` holds, else the error for `key = value` breaking `reason`.
pub(crate) fn ensure(
    ok: bool,
    key: impl Into<String>,
    value: impl Display,
    reason: impl Into<String>,
) -> Result<(), InvalidValue> {
    if ok {
        Ok(())
    } else {
        Err(InvalidValue::new(key, value, reason))
    }
}

/// A finite number > 0 ("must be a finite number > 0").
pub(crate) fn positive(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure(
        v.is_finite() && v > 0.0,
        key,
        v,
        "must be a finite number > 0",
    )
}

/// A finite number >= 0 ("must be finite and >= 0").
pub(crate) fn non_negative(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure(v.is_finite() && v >= 0.0, key, v, "must be finite and >= 0")
}

/// A count > 0 ("must be > 0").
pub(crate) fn nonzero(key: &str, v: u64) -> Result<(), InvalidValue> {
    ensure(v > 0, key, v, "must be > 0")
}

/// A fraction in [0, 1] ("must be in [0, 1]").
pub(crate) fn unit(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure((0.0..=1.0).contains(&v), key, v, "must be in [0, 1]")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displays_key_value_reason_and_has_no_source() {
        let e = InvalidValue::new("learner.dqn.batch_size", 0, "must be > 0");
        assert_eq!(e.to_string(), "learner.dqn.batch_size = 0: must be > 0");
        assert!(std::error::Error::source(&e).is_none());
        assert_eq!(nonzero("learner.dqn.batch_size", 0), Err(e));
        assert!(positive("k", f64::NAN).is_err() && positive("k", 1.0).is_ok());
        assert!(unit("k", 1.5).is_err() && unit("k", 1.0).is_ok());
        assert!(non_negative("k", -1.0).is_err() && non_negative("k", 0.0).is_ok());
    }
}
