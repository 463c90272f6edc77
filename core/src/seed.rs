//! The one seeding module of navfleet: one generator ([`SplitMix64`]), one seed derivation
//! ([`derive_seed`]) with the named streams of a run ([`stream`]), and one content hash
//! ([`fnv1a64`]).
//!
//! Why hand-written: a run must be bit-reproducible from one root seed (`run.seed`), the same
//! generator has to give identical streams in the actors and in the learner (Local Notion
//! per-sample shuffles are recomputed on both sides), and no `rand` version may change a stream
//! under a semver-compatible update. SplitMix64 (Steele, Lea and Flood, 2014) passes BigCrush and
//! its whole state is one `u64`, so checkpoints store it and resume the exact stream.
//!
//! Which stream feeds what is documented in ARCHITECTURE.md ("Seeding") and pinned by
//! [`stream`]: every consumer derives its seed from the root with its own stream id, so adding a
//! consumer never shifts another's numbers.

use serde::{Deserialize, Serialize};

/// Golden-ratio increment of SplitMix64.
const GAMMA: u64 = 0x9E37_79B9_7F4A_7C15;

/// Stream ids passed to [`derive_seed`]. Each names one consumer of randomness; the values are
/// part of the reproducibility contract (changing one changes that consumer's numbers).
pub mod stream {
    /// Learner: parameter initialisation (`derive_seed(learner.seed, INIT)`).
    pub const INIT: u64 = 1;
    /// Learner: replay sampling (`derive_seed(learner.seed, REPLAY)`), and PPO's minibatch
    /// shuffles, the same stream (a run has one algorithm).
    pub const REPLAY: u64 = 2;
    /// Actor incarnations: `derive_seed(derive_seed(run.seed, ACTOR_BASE + id), restart)`.
    pub const ACTOR_BASE: u64 = 1;
    /// Inside an actor incarnation: exploration (epsilon-greedy draws, A2C action sampling).
    pub const EXPLORATION: u64 = 0xac70;
    /// Learner's periodic greedy evaluations: `derive_seed(run.seed, EVAL_BASE + n)` for the
    /// n-th evaluation of a run.
    pub const EVAL_BASE: u64 = 0xe7a1;
    /// `launcher eval` on a checkpoint, when no `--seed` is given.
    pub const OFFLINE_EVAL: u64 = 0xe7a1_0000;
    /// Inside an env: the LiDAR's noise and dropout (`derive_seed(env seed, SENSOR)`), apart from
    /// the env's own stream so that a noisy sensor leaves the worlds' draws as they were.
    pub const SENSOR: u64 = 0x5e45_0000;
}

/// SplitMix64, navfleet's only random number generator. `Clone` copies the stream position.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator whose first output is `mix64(seed + GAMMA)` (any seed, including 0, is fine).
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The raw state (for checkpoints); `SplitMix64::new(rng.state())` continues the stream.
    pub fn state(&self) -> u64 {
        self.state
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GAMMA);
        mix64(self.state)
    }

    /// Uniform in [0, 1) with 24 bits of precision (every value is an exact f32).
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in [0, 1) with 53 bits of precision.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Uniform integer in `0..n` (`n == 0` returns 0).
    ///
    /// Lemire's multiply-shift on all 64 bits: branch-free and deterministic; the bias is at most
    /// n / 2^64, irrelevant for replay indices, layouts and permutations.
    pub fn below(&mut self, n: u64) -> u64 {
        ((u128::from(self.next_u64()) * u128::from(n)) >> 64) as u64
    }

    /// Uniform index in `0..n`.
    pub fn below_usize(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }
}

/// The SplitMix64 output function (also a good 64-bit hash finaliser).
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives an independent child seed from a parent seed and a stream id (cleanrl-style: one root
/// seed, everything else derived). Neighbouring stream ids and neighbouring roots give unrelated
/// seeds: the stream id is mixed before it meets the root, and the result is mixed again.
pub fn derive_seed(root: u64, stream: u64) -> u64 {
    mix64(root ^ mix64(stream.wrapping_add(GAMMA)))
}

/// Seed of actor `actor_id` after `restart` restarts: derived from the run's root seed only, so
/// a restarted actor gets fresh worlds and exploration, and a rerun of the same run the same ones.
pub fn actor_seed(root: u64, actor_id: u32, restart: u32) -> u64 {
    derive_seed(
        derive_seed(root, stream::ACTOR_BASE + u64::from(actor_id)),
        u64::from(restart),
    )
}

/// FNV-1a, 64 bit: the content hash of layouts, configs and checkpoint bodies (stable across
/// platforms and Rust versions, unlike `std`'s hasher).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_reference_splitmix64_stream() {
        // Reference values of splitmix64.c seeded with 1234567.
        let mut r = SplitMix64::new(1_234_567);
        assert_eq!(r.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(r.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(r.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn state_resumes_the_stream() {
        let mut a = SplitMix64::new(5);
        a.next_u64();
        let mut b = SplitMix64::new(a.state());
        assert_eq!(a.next_u64(), b.next_u64());
    }

    #[test]
    fn below_stays_in_range_and_covers_it() {
        let mut r = SplitMix64::new(7);
        let mut seen = [0u32; 5];
        for _ in 0..1000 {
            seen[r.below(5) as usize] += 1;
        }
        assert!(seen.iter().all(|&c| c > 100), "{seen:?}");
        assert_eq!(r.below(0), 0);
    }

    #[test]
    fn floats_in_unit_interval() {
        let mut r = SplitMix64::new(3);
        for _ in 0..10_000 {
            assert!((0.0..1.0).contains(&r.next_f32()));
            assert!((0.0..1.0).contains(&r.next_f64()));
            assert!((2.0..3.0).contains(&r.uniform(2.0, 3.0)));
        }
    }

    #[test]
    fn derived_seeds_differ_and_repeat() {
        let a: Vec<u64> = (0..64).map(|i| derive_seed(7, i)).collect();
        let b: Vec<u64> = (0..64).map(|i| derive_seed(7, i)).collect();
        assert_eq!(a, b);
        let mut sorted = a.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 64);
        assert_ne!(derive_seed(7, 0), derive_seed(8, 0));
        assert_ne!(actor_seed(7, 0, 0), actor_seed(7, 0, 1));
        assert_ne!(actor_seed(7, 0, 0), actor_seed(7, 1, 0));
    }

    #[test]
    fn fnv1a64_matches_reference() {
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }
}
