//! Deterministic pseudo-random numbers for the simulation: SplitMix64 seeding and xoshiro256**.
//!
//! Why hand-written: the simulation must be bit-reproducible from one root seed (issue 3, item 7)
//! and must not pull a `rand` version whose stream could change under a semver-compatible update.
//! Both generators are the published reference algorithms (Vigna, <https://prng.di.unimi.it/>);
//! the tests pin their first outputs against the reference implementation's values.

/// SplitMix64: used only to expand seeds (it is what the xoshiro authors recommend for seeding).
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator starting from `seed` (any value, including 0, is fine).
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Derives the seed of env `index` from the run's root seed.
///
/// Each (root, index) pair goes through SplitMix64's finaliser twice, so neighbouring indices and
/// neighbouring root seeds give unrelated streams (cleanrl-style "one root seed" contract).
pub fn derive_seed(root: u64, index: u64) -> u64 {
    let mut sm =
        SplitMix64::new(root ^ 0xD1B5_4A32_D192_ED03u64.wrapping_mul(index.wrapping_add(1)));
    let a = sm.next_u64();
    SplitMix64::new(a ^ index).next_u64()
}

/// xoshiro256**: the simulation's only random source (start poses, targets, layouts, movers).
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// Seeds the 256-bit state from `seed` via SplitMix64 (never all-zero).
    pub fn new(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let s = [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()];
        Self { s }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }

    /// Uniform integer in 0..n (n > 0; returns 0 for n == 0). Lemire's multiply-shift, with the
    /// tiny bias accepted: n is at most a few thousand here.
    pub fn below(&mut self, n: u64) -> u64 {
        ((self.next_u64() as u128 * n as u128) >> 64) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_matches_reference() {
        // Reference values of splitmix64.c seeded with 1234567.
        let mut sm = SplitMix64::new(1_234_567);
        assert_eq!(sm.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(sm.next_u64(), 3_203_168_211_198_807_973);
        assert_eq!(sm.next_u64(), 9_817_491_932_198_370_423);
    }

    #[test]
    fn xoshiro_matches_reference() {
        // Reference xoshiro256starstar.c with state {1, 2, 3, 4}.
        let mut r = Rng { s: [1, 2, 3, 4] };
        let expect = [11520u64, 0, 1_509_978_240, 1_215_971_899_390_074_240];
        for e in expect {
            assert_eq!(r.next_u64(), e);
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
    }

    #[test]
    fn floats_in_range() {
        let mut r = Rng::new(3);
        for _ in 0..10_000 {
            let x = r.next_f64();
            assert!((0.0..1.0).contains(&x));
            let k = r.below(5);
            assert!(k < 5);
        }
    }
}
