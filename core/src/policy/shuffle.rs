//! The Local Notion shuffle layer's permutations (point-pairs paper §2.2), defined so that actors
//! and learner compute bit-identical permutations.
//!
//! Definition: `permutation(seed, key)` seeds `SplitMix64` with `derive_seed(seed, key)` and runs
//! Fisher-Yates from the last index down: for `i = n-1 ..= 1`, `j = rng.below(i + 1)`, swap
//! `p[i], p[j]`, starting from the identity. Pair slot `j` of the network then reads sensor pair
//! `p[j]`. `fixed` mode uses key 0; `per_sample` mode uses [`sample_key`] of the transition
//! (actor id, env index, per-env step sequence number) whose observation is being evaluated, so
//! the learner, which receives those three numbers with every transition, recomputes the exact
//! permutation the actor used. For `next_obs` the key is that of the transition `seq + 1`.

use crate::seed::{derive_seed, mix64, SplitMix64};

/// The per-sample shuffle key of the observation that an actor's env `env_index` saw at its step
/// `seq`.
pub fn sample_key(actor_id: u32, env_index: u32, seq: u64) -> u64 {
    mix64((u64::from(actor_id) << 32) | u64::from(env_index)) ^ seq
}

/// Writes the permutation for `(seed, key)` into `out` (its length is the number of pairs).
pub fn permutation(seed: u64, key: u64, out: &mut [usize]) {
    for (i, p) in out.iter_mut().enumerate() {
        *p = i;
    }
    let mut rng = SplitMix64::new(derive_seed(seed, key));
    for i in (1..out.len()).rev() {
        let j = rng.below_usize(i + 1);
        out.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn is_a_permutation_and_depends_on_key() {
        let mut a = vec![0; 12];
        let mut b = vec![0; 12];
        permutation(5, sample_key(1, 2, 3), &mut a);
        permutation(5, sample_key(1, 2, 4), &mut b);
        let mut s = a.clone();
        s.sort_unstable();
        assert_eq!(s, (0..12).collect::<Vec<_>>());
        assert_ne!(a, b);
        let mut c = vec![0; 12];
        permutation(5, sample_key(1, 2, 3), &mut c);
        assert_eq!(a, c);
    }
}
