//! Action selection helpers for the actors: epsilon-greedy over Q-values (DQN) and sampling from
//! logits with the behaviour log-probability (A2C, needed by V-trace).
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
}
