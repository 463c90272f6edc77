//! The learner's numerical guards: the loss check an algorithm runs before
//! its backward pass, the check of weights before they are published or checkpointed, and the
//! counters of skipped updates, rollbacks and refused exports.
//!
//! The policy, with `[learner.guard]` (`navfleet_core::config::GuardConfig`):
//! - a loss that is non-finite or above `max_loss` skips its update: the algorithm computes the
//!   loss, checks it, and only then runs backward and the Adam step, so a skipped update changes
//!   no weight and no optimizer moment;
//! - `skips_before_rollback` skips in a row roll the networks and the optimizer back to the last
//!   good snapshot (taken every `snapshot_every_updates` applied updates, from a state whose loss
//!   passed the check, and only if its weights pass [`check_weights`]);
//! - weights that are non-finite or above `max_abs_weight` are never exported: the learner rolls
//!   back and exports the snapshot instead;
//! - after `max_rollbacks` rollbacks (0 = never) the learner gives up: training stops and the
//!   process ends with "training diverged".
//!
//! The weight version keeps counting applied updates across a rollback, so actors (which refuse
//! older versions) take the rolled-back weights as a new version.

use std::fmt;

/// Why an update was skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipReason {
    /// The loss was NaN or infinite.
    NonFinite,
    /// The loss was finite but above `learner.guard.max_loss`.
    Exploding,
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "non-finite loss",
            Self::Exploding => "exploding loss",
        })
    }
}

/// `Ok` if an update with `loss` may be applied.
pub fn check_loss(loss: f64, max_loss: f64) -> Result<(), SkipReason> {
    if !loss.is_finite() {
        Err(SkipReason::NonFinite)
    } else if loss.abs() > max_loss {
        Err(SkipReason::Exploding)
    } else {
        Ok(())
    }
}

/// The first weight that may not be published: non-finite or above the bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadWeight {
    /// Index in the flat parameter vector.
    pub index: usize,
    /// Its value.
    pub value: f32,
}

impl fmt::Display for BadWeight {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "weight {} is {}", self.index, self.value)
    }
}

/// `Ok` if every value of `flat` is finite and at most `max_abs` in magnitude. One pass over
/// the parameters: about 56 us for the default network's 136,197 (docs/benchmarks.md), beside
/// the export's copy.
pub fn check_weights(flat: &[f32], max_abs: f32) -> Result<(), BadWeight> {
    if all_within(flat, max_abs) {
        return Ok(());
    }
    // Something is wrong: find the first offender.
    let index = flat
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= max_abs))
        .unwrap_or(0);
    Err(BadWeight {
        index,
        value: flat.get(index).copied().unwrap_or(f32::NAN),
    })
}

/// The fast path of [`check_weights`], written so the compiler vectorises it: 16 independent
/// lanes, `v * 0.0` is 0 for every finite `v` and NaN for NaN and infinities, and the largest
/// |v| per lane (a NaN never wins `a > m`, the probe catches it).
fn all_within(flat: &[f32], max_abs: f32) -> bool {
    const LANES: usize = 16;
    let mut probe = [0.0f32; LANES];
    let mut largest = [0.0f32; LANES];
    let chunks = flat.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..LANES {
            probe[i] += c[i] * 0.0;
            let a = c[i].abs();
            largest[i] = if a > largest[i] { a } else { largest[i] };
        }
    }
    for &v in rest {
        probe[0] += v * 0.0;
        let a = v.abs();
        largest[0] = if a > largest[0] { a } else { largest[0] };
    }
    probe.iter().all(|p| *p == 0.0) && largest.iter().all(|m| *m <= max_abs)
}

/// Cumulative guard counters (this learner incarnation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GuardCounters {
    /// Updates skipped because their loss was non-finite.
    pub skipped_nonfinite: u64,
    /// Updates skipped because their loss was above `max_loss`.
    pub skipped_exploding: u64,
    /// Rollbacks to the last good snapshot (after skips in a row, or at a refused export).
    pub rollbacks: u64,
    /// Exports (weights publications or checkpoints) whose weights failed [`check_weights`].
    pub refused_exports: u64,
    /// Skips since the last applied update.
    pub skips_in_a_row: u64,
}

impl GuardCounters {
    /// All skipped updates.
    pub fn skipped(&self) -> u64 {
        self.skipped_nonfinite + self.skipped_exploding
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loss_check_skips_non_finite_and_exploding() {
        assert_eq!(check_loss(1.0, 1e10), Ok(()));
        assert_eq!(check_loss(1e10, 1e10), Ok(()));
        assert_eq!(check_loss(1.1e10, 1e10), Err(SkipReason::Exploding));
        assert_eq!(check_loss(f64::NAN, 1e10), Err(SkipReason::NonFinite));
        assert_eq!(check_loss(f64::INFINITY, 1e10), Err(SkipReason::NonFinite));
        assert_eq!(check_loss(-f64::INFINITY, 1e10), Err(SkipReason::NonFinite));
    }

    #[test]
    fn weights_check_finds_the_first_bad_value() {
        let mut w = vec![0.5f32; 1000];
        assert_eq!(check_weights(&w, 1e6), Ok(()));
        w[700] = f32::NAN;
        w[900] = f32::INFINITY;
        assert_eq!(check_weights(&w, 1e6).unwrap_err().index, 700);
        w[700] = 0.0;
        assert_eq!(check_weights(&w, 1e6).unwrap_err().index, 900);
        w[900] = -2e6;
        let e = check_weights(&w, 1e6).unwrap_err();
        assert_eq!((e.index, e.value), (900, -2e6));
        w[900] = f32::MAX;
        assert!(check_weights(&w, 1e6).is_err());
        assert_eq!(check_weights(&[], 1e6), Ok(()));
        // Every position (lanes and the remainder after the last full chunk of 16) is seen.
        for n in [1, 15, 16, 17, 1000] {
            for i in 0..n {
                for bad in [f32::NAN, f32::NEG_INFINITY, 1.5e6] {
                    let mut w = vec![-1e6f32; n];
                    w[i] = bad;
                    assert_eq!(
                        check_weights(&w, 1e6).map_err(|e| e.index),
                        Err(i),
                        "{n} {i} {bad}"
                    );
                }
            }
        }
    }
}
