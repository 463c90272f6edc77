//! Action selection helpers for the actors: epsilon-greedy over Q-values (DQN), sampling from
//! logits with the behaviour log-probability (A2C, needed by V-trace; discrete PPO), and sampling
//! a diagonal Gaussian over unit command coordinates (continuous PPO).
//!
//! They take uniform random numbers as arguments instead of an RNG, so the caller owns the
//! (seeded) randomness and the functions are pure.

use super::forward::argmax;

/// Numerically stable log-softmax of `logits` into `out`.
pub fn log_softmax(logits: &[f32], out: &mut [f32]) {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let lse = max + logits.iter().map(|&l| (l - max).exp()).sum::<f32>().ln();
    for (o, &l) in out.iter_mut().zip(logits) {
        *o = l - lse;
    }
}

/// Samples an action from `softmax(logits)` by inverting the CDF at `u` in [0, 1); returns the
/// action and its log-probability. Deterministic in `u`; never returns an index with zero
/// probability unless every other one also has it.
pub fn sample_from_logits(logits: &[f32], u: f32) -> (u32, f32) {
    let mut lp = vec![0.0; logits.len()];
    log_softmax(logits, &mut lp);
    let mut cum = 0.0f32;
    let mut chosen = logits.len().saturating_sub(1);
    for (i, &l) in lp.iter().enumerate() {
        cum += l.exp();
        if u < cum {
            chosen = i;
            break;
        }
    }
    (chosen as u32, lp.get(chosen).copied().unwrap_or(0.0))
}

/// Log-probability of `action` under `softmax(logits)`.
pub fn log_prob(logits: &[f32], action: u32) -> f32 {
    let mut lp = vec![0.0; logits.len()];
    log_softmax(logits, &mut lp);
    lp.get(action as usize)
        .copied()
        .unwrap_or(f32::NEG_INFINITY)
}

/// Epsilon-greedy: with probability `epsilon` (when `u_explore < epsilon`) the action is uniform
/// from `u_action`, else greedy. Returns the action and its behaviour log-probability
/// `log(eps / n + (1 - eps) [a = greedy])`, so DQN transitions carry a meaningful value too.
pub fn epsilon_greedy(q: &[f32], epsilon: f32, u_explore: f32, u_action: f32) -> (u32, f32) {
    let n = q.len().max(1);
    let greedy = argmax(q);
    let a = if u_explore < epsilon {
        ((u_action * n as f32) as usize).min(n - 1)
    } else {
        greedy
    };
    let p = epsilon / n as f32 + if a == greedy { 1.0 - epsilon } else { 0.0 };
    (a as u32, p.ln())
}

/// ln(2 pi) / 2, the Gaussian density's constant per axis (the learner's PPO loss uses it too).
pub const HALF_LN_2PI: f32 = 0.918_938_5;

/// One standard normal variate from two uniforms in [0, 1) (Box-Muller; `u1 = 0` is moved
/// inside the interval so the logarithm stays finite).
pub fn standard_normal(u1: f32, u2: f32) -> f32 {
    let u1 = u1.max(f32::MIN_POSITIVE) as f64;
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2 as f64).cos()) as f32
}

/// log N(x | mean, exp(log_std)^2), summed over the axes (a diagonal Gaussian's log-density).
pub fn gaussian_log_prob(x: &[f32], mean: &[f32], log_std: &[f32]) -> f32 {
    x.iter()
        .zip(mean)
        .zip(log_std)
        .map(|((&x, &m), &ls)| {
            let z = (x - m) / ls.exp();
            -0.5 * z * z - ls - HALF_LN_2PI
        })
        .sum()
}

/// Samples `out = mean + exp(log_std) * z` for the standard normals `z`, and returns its
/// log-density. The sample is not clipped: the behaviour log-probability must be the density of
/// what was drawn; [`unit_to_box`] clips when the command is applied.
pub fn sample_gaussian(mean: &[f32], log_std: &[f32], z: &[f32], out: &mut [f32]) -> f32 {
    for (((o, &m), &ls), &z) in out.iter_mut().zip(mean).zip(log_std).zip(z) {
        *o = m + ls.exp() * z;
    }
    gaussian_log_prob(out, mean, log_std)
}

/// A unit-coordinate command (each axis in [-1, 1] spans `-high..=high`) clipped to the box and
/// scaled to the robot's units. Non-finite values become 0 (a stop), so a broken policy cannot
/// send NaN to the world.
pub fn unit_to_box(unit: f32, high: f32) -> f64 {
    if unit.is_finite() {
        f64::from(unit.clamp(-1.0, 1.0)) * f64::from(high)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_matches_probabilities() {
        let logits = [0.0f32, (3.0f32).ln()];
        // p = [0.25, 0.75]
        assert_eq!(sample_from_logits(&logits, 0.2).0, 0);
        assert_eq!(sample_from_logits(&logits, 0.3).0, 1);
        let (a, lp) = sample_from_logits(&logits, 0.9);
        assert_eq!(a, 1);
        assert!((lp - 0.75f32.ln()).abs() < 1e-6);
        assert!((log_prob(&logits, 0) - 0.25f32.ln()).abs() < 1e-6);
    }

    #[test]
    fn epsilon_greedy_prob() {
        let q = [0.0, 2.0, 1.0];
        assert_eq!(
            epsilon_greedy(&q, 0.1, 0.5, 0.0),
            (1, (0.1f32 / 3.0 + 0.9).ln())
        );
        assert_eq!(epsilon_greedy(&q, 0.1, 0.05, 0.0).0, 0);
        assert_eq!(epsilon_greedy(&q, 0.1, 0.05, 0.99).0, 2);
    }

    #[test]
    fn gaussian_sampling_and_density_agree() {
        let (mean, log_std) = ([0.5f32, -0.25], [0.0f32, (0.5f32).ln()]);
        let mut a = [0.0f32; 2];
        let lp = sample_gaussian(&mean, &log_std, &[1.0, -2.0], &mut a);
        assert!((a[0] - 1.5).abs() < 1e-6 && (a[1] + 1.25).abs() < 1e-6);
        // Two independent normals: (-0.5 z0^2 - ln s0 - c) + (-0.5 z1^2 - ln s1 - c).
        let want = -0.5 - 0.0 - HALF_LN_2PI + (-2.0 - 0.5f32.ln() - HALF_LN_2PI);
        assert!((lp - want).abs() < 1e-5, "{lp} vs {want}");
        assert!((gaussian_log_prob(&a, &mean, &log_std) - lp).abs() < 1e-6);
        // A narrow Gaussian has a density above 1 at its mean: log-density > 0 is legitimate.
        assert!(gaussian_log_prob(&[0.0], &[0.0], &[-3.0]) > 0.0);
    }

    #[test]
    fn standard_normals_have_unit_moments_and_commands_are_clipped() {
        let mut rng = crate::seed::SplitMix64::new(3);
        let n = 20_000;
        let z: Vec<f32> = (0..n)
            .map(|_| standard_normal(rng.next_f32(), rng.next_f32()))
            .collect();
        let mean = z.iter().sum::<f32>() / n as f32;
        let var = z.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n as f32;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        assert!(standard_normal(0.0, 0.0).is_finite());
        assert_eq!(unit_to_box(2.0, 0.5), 0.5);
        assert_eq!(unit_to_box(-0.5, 2.0), -1.0);
        assert_eq!(unit_to_box(f32::NAN, 2.0), 0.0);
    }
}
