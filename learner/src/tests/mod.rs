//! In-crate tests of the learner library (they need crate-private access to set weights).

mod checkpoint;
mod dqn_loss;
mod forward_equality;
mod guard;
mod precision;
mod returns;
mod toy;

use navfleet_core::seed::SplitMix64;

/// `n` values uniform in [-scale, scale].
pub(crate) fn uniform(rng: &mut SplitMix64, n: usize, scale: f32) -> Vec<f32> {
    (0..n)
        .map(|_| (2.0 * rng.next_f32() - 1.0) * scale)
        .collect()
}
