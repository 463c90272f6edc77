//! The one "key = value: reason" error of every configuration section (run, actor, eval,
//! learner and env), the range checks several sections share, the shared upper bounds of
//! durations, and the check of a run's memory needs against the machine's available memory.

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

/// Longest duration any key accepts, seconds: one year. Far beyond any run, and small enough that
/// `Duration::from_secs_f64` cannot panic and `Instant::now() + d` cannot overflow.
pub const MAX_SECONDS: f64 = 31_536_000.0;

/// Longest duration any millisecond key accepts: [`MAX_SECONDS`] in ms (fits `u64` and
/// `Duration::from_millis` with room to spare, and `Instant::now() + d` cannot overflow).
pub const MAX_MS: u64 = 31_536_000_000;

/// A duration in seconds: finite and in `(0, MAX_SECONDS]`.
pub(crate) fn seconds(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure(
        v.is_finite() && v > 0.0 && v <= MAX_SECONDS,
        key,
        v,
        format!("must be a finite number of seconds in (0, {MAX_SECONDS}] (one year)"),
    )
}

/// A duration in seconds where 0 means "off": finite and in `[0, MAX_SECONDS]`.
pub(crate) fn seconds_or_off(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure(
        v.is_finite() && (0.0..=MAX_SECONDS).contains(&v),
        key,
        v,
        format!("must be a finite number of seconds in [0, {MAX_SECONDS}] (0 = off, max one year)"),
    )
}

/// A duration in ms in `min..=MAX_MS`.
pub(crate) fn millis(key: &str, v: u64, min: u64) -> Result<(), InvalidValue> {
    ensure(
        (min..=MAX_MS).contains(&v),
        key,
        v,
        format!("must be in {min}..={MAX_MS} ms (max one year)"),
    )
}

/// A count in `min..=max`.
pub(crate) fn count(key: &str, v: u64, min: u64, max: u64) -> Result<(), InvalidValue> {
    ensure(
        (min..=max).contains(&v),
        key,
        v,
        format!("must be in {min}..={max}"),
    )
}

/// The machine's available memory, bytes: `MemAvailable` of `/proc/meminfo`, or `None` where
/// that file or line does not exist (then memory is not checked).
pub fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    parse_mem_available(&text)
}

/// `MemAvailable:  123 kB` of a `/proc/meminfo` text, in bytes.
pub(crate) fn parse_mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut it = line["MemAvailable:".len()..].split_whitespace();
    let n: u64 = it.next()?.parse().ok()?;
    let scale = match it.next() {
        Some("kB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    n.checked_mul(scale)
}

/// `Ok` when `needed` bytes fit in `available` bytes (`None`: unknown, not checked); else the
/// error for `key = value` naming both figures and `what` needs the memory.
pub(crate) fn fits_memory(
    key: &str,
    value: impl Display,
    needed: u128,
    available: Option<u64>,
    what: &str,
) -> Result<(), InvalidValue> {
    match available {
        Some(avail) if needed > u128::from(avail) => Err(InvalidValue::new(
            key,
            value,
            format!(
                "{what} needs {needed} bytes but only {avail} bytes are available \
                 (MemAvailable of /proc/meminfo)"
            ),
        )),
        _ => Ok(()),
    }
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

    #[test]
    fn durations_are_finite_and_at_most_a_year() {
        for bad in [
            0.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            1e20,
            MAX_SECONDS * 1.001,
        ] {
            let e = seconds("learner.checkpoint.interval_secs", bad).unwrap_err();
            assert_eq!(e.key, "learner.checkpoint.interval_secs");
            assert_eq!(e.value, bad.to_string());
        }
        assert!(seconds("k", MAX_SECONDS).is_ok() && seconds("k", 1e-3).is_ok());
        // The bound really fits what the processes do with it.
        let _ = std::time::Instant::now() + std::time::Duration::from_secs_f64(MAX_SECONDS);
        let _ = std::time::Instant::now() + std::time::Duration::from_millis(MAX_MS);
        assert_eq!(MAX_MS as f64, MAX_SECONDS * 1000.0);
        assert!(seconds_or_off("k", 0.0).is_ok() && seconds_or_off("k", f64::NAN).is_err());
        assert!(seconds_or_off("k", 1e20).is_err());
        assert!(millis("actor.join_timeout_ms", 0, 1).is_err());
        assert!(millis("k", 0, 0).is_ok() && millis("k", MAX_MS + 1, 0).is_err());
        assert!(count("k", 5, 1, 4).is_err() && count("k", 4, 1, 4).is_ok());
    }

    #[test]
    fn mem_available_parses_and_the_check_names_needed_and_available_bytes() {
        let m = "MemTotal:  8000 kB\nMemFree: 10 kB\nMemAvailable:    2048 kB\n";
        assert_eq!(parse_mem_available(m), Some(2 << 20));
        assert_eq!(parse_mem_available("MemFree: 1 kB\n"), None);
        assert_eq!(parse_mem_available("MemAvailable: x kB\n"), None);
        let e = fits_memory(
            "learner.dqn.replay_capacity",
            7,
            1001,
            Some(1000),
            "the replay",
        )
        .unwrap_err();
        assert_eq!(e.key, "learner.dqn.replay_capacity");
        assert!(
            e.reason.contains("1001 bytes") && e.reason.contains("1000 bytes"),
            "{e}"
        );
        assert!(fits_memory("k", 1, 1000, Some(1000), "x").is_ok());
        assert!(fits_memory("k", 1, u128::MAX, None, "x").is_ok());
    }
}
