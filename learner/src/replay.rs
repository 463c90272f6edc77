//! DQN replay buffer: flat preallocated storage, uniform sampling with a seeded RNG, batch
//! gather straight into reused tensors.
//!
//! Memory: per transition `2 * obs_dim` f32 (obs, next_obs) + action u32 + return f32 +
//! bootstrap discount f32 + behaviour version u64 = 8 * obs_dim + 20 bytes: 116 MB for 1,000,000
//! transitions at obs_dim 12 (well under the 1.5 GiB a 2-actor run may use, see docs/benchmarks.md, Memory). Storing next_obs instead of
//! indexing the following slot costs 48 MB at that size but keeps truncated episodes correct (the
//! true final observation is not the next slot's obs) and works with many interleaved streams.
//!
//! The batch tensors are ordinary CPU tensors allocated once: "pinned" memory is a CUDA
//! host-allocator concept and this learner runs on CPU only.

use navfleet_core::seed::SplitMix64;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Reused batch tensors: `obs`/`next_obs` `[B, obs_dim]` f32, `action` `[B, 1]` i64,
/// `reward` (n-step return) and `discount` (`gamma^k`, 0 if terminal) `[B]` f32.
#[derive(Debug)]
pub struct Batch {
    /// Observations.
    pub obs: Tensor,
    /// Successor observations (n steps later).
    pub next_obs: Tensor,
    /// Actions, `[B, 1]` for `gather`.
    pub action: Tensor,
    /// n-step discounted reward sums.
    pub reward: Tensor,
    /// Bootstrap discount.
    pub discount: Tensor,
    /// Behaviour versions of the sampled transitions (host side, for metrics).
    pub versions: Vec<u64>,
}

impl Batch {
    /// Allocates tensors for `batch` transitions of width `obs_dim`.
    pub fn new(batch: usize, obs_dim: usize) -> Self {
        let (b, d) = (batch as i64, obs_dim as i64);
        let f = (Kind::Float, tch::Device::Cpu);
        Self {
            obs: Tensor::zeros([b, d], f),
            next_obs: Tensor::zeros([b, d], f),
            action: Tensor::zeros([b, 1], (Kind::Int64, tch::Device::Cpu)),
            reward: Tensor::zeros([b], f),
            discount: Tensor::zeros([b], f),
            versions: vec![0; batch],
        }
    }
}

/// Mutable view of a contiguous CPU tensor's storage.
///
/// # Safety
/// `t` must be contiguous, on the CPU, of element type `T`, hold `len` elements, and no other
/// reference to its storage may be used while the returned slice lives.
unsafe fn tensor_slice_mut<T>(t: &mut Tensor, len: usize) -> &mut [T] {
    debug_assert!(t.is_contiguous() && t.numel() == len);
    // SAFETY: guaranteed by the caller (see above).
    unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut T, len) }
}

/// The replay buffer (a ring: the oldest transition is overwritten when full).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ReplayBuffer {
    obs_dim: usize,
    capacity: usize,
    len: usize,
    cursor: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<u32>,
    reward: Vec<f32>,
    discount: Vec<f32>,
    version: Vec<u64>,
    rng: SplitMix64,
}

impl ReplayBuffer {
    /// Preallocates `capacity` transitions of width `obs_dim`; sampling uses `SplitMix64(seed)`.
    pub fn new(capacity: usize, obs_dim: usize, seed: u64) -> Self {
        Self {
            obs_dim,
            capacity,
            len: 0,
            cursor: 0,
            obs: vec![0.0; capacity * obs_dim],
            next_obs: vec![0.0; capacity * obs_dim],
            action: vec![0; capacity],
            reward: vec![0.0; capacity],
            discount: vec![0.0; capacity],
            version: vec![0; capacity],
            rng: SplitMix64::new(seed),
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Bytes of the preallocated storage.
    pub fn bytes(&self) -> usize {
        self.capacity * (8 * self.obs_dim + 20)
    }

    /// Checks internal consistency (used after deserialising a checkpoint).
    pub fn check(&self) -> Result<(), String> {
        let (c, d) = (self.capacity, self.obs_dim);
        if self.obs.len() != c * d
            || self.next_obs.len() != c * d
            || self.action.len() != c
            || self.reward.len() != c
            || self.discount.len() != c
            || self.version.len() != c
            || self.len > c
            || (c > 0 && self.cursor >= c)
        {
            return Err(format!(
                "replay arrays inconsistent with capacity {c}, obs_dim {d}, len {}, cursor {}",
                self.len, self.cursor
            ));
        }
        Ok(())
    }

    /// Checks the stored transitions (the first `len`) the way ingest checks arriving ones:
    /// actions below `n_actions`, finite observations and rewards, discounts in [0, 1]. A replay
    /// file that passes its checksum can still come from another run or a hand-made file.
    pub fn check_values(&self, n_actions: usize) -> Result<(), String> {
        let n = self.len;
        if let Some(i) = self.action[..n]
            .iter()
            .position(|&a| a as usize >= n_actions)
        {
            return Err(format!(
                "entry {i} has action {}, the network has {n_actions}",
                self.action[i]
            ));
        }
        let d = self.obs_dim;
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !finite(&self.obs[..n * d]) || !finite(&self.next_obs[..n * d]) {
            return Err("non-finite observation values".into());
        }
        if !finite(&self.reward[..n]) {
            return Err("non-finite rewards".into());
        }
        if let Some(i) = self.discount[..n]
            .iter()
            .position(|x| !(0.0..=1.0).contains(x))
        {
            return Err(format!(
                "entry {i} has discount {} outside [0, 1]",
                self.discount[i]
            ));
        }
        Ok(())
    }

    /// Sets the first stored action to `a` (tests of the resume checks build a bad replay file
    /// with a valid checksum this way).
    #[cfg(test)]
    pub(crate) fn corrupt_first_action_for_tests(&mut self, a: u32) {
        self.action[0] = a;
    }

    /// Appends one (n-step) transition.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: u32,
        reward: f32,
        discount: f32,
        next_obs: &[f32],
        version: u64,
    ) {
        let d = self.obs_dim;
        let i = self.cursor;
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        self.action[i] = action;
        self.reward[i] = reward;
        self.discount[i] = discount;
        self.version[i] = version;
        self.cursor = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Draws `batch.versions.len()` indices uniformly (with replacement, as SB3) and gathers
    /// them into `batch`'s tensors. Requires `len() > 0`.
    pub fn sample_into(&mut self, batch: &mut Batch) {
        let b = batch.versions.len();
        let d = self.obs_dim;
        debug_assert!(self.len > 0);
        // SAFETY: the batch tensors were allocated by `Batch::new` as contiguous CPU tensors of
        // exactly these sizes and kinds, are owned by `batch` (borrowed mutably here), and are
        // not read by libtorch while we write (the update runs after this returns).
        let (obs, next, act, rew, disc) = unsafe {
            (
                tensor_slice_mut::<f32>(&mut batch.obs, b * d),
                tensor_slice_mut::<f32>(&mut batch.next_obs, b * d),
                tensor_slice_mut::<i64>(&mut batch.action, b),
                tensor_slice_mut::<f32>(&mut batch.reward, b),
                tensor_slice_mut::<f32>(&mut batch.discount, b),
            )
        };
        for k in 0..b {
            let i = self.rng.below_usize(self.len);
            obs[k * d..(k + 1) * d].copy_from_slice(&self.obs[i * d..(i + 1) * d]);
            next[k * d..(k + 1) * d].copy_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            act[k] = i64::from(self.action[i]);
            rew[k] = self.reward[i];
            disc[k] = self.discount[i];
            batch.versions[k] = self.version[i];
        }
    }

    /// Sampling RNG state (for checkpoints without the buffer).
    pub fn rng_state(&self) -> u64 {
        self.rng.state()
    }

    /// Restores the sampling RNG state.
    pub fn set_rng_state(&mut self, s: u64) {
        self.rng = SplitMix64::new(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_overwrites_oldest_and_gathers_rows() {
        let mut r = ReplayBuffer::new(3, 2, 1);
        for k in 0..5u32 {
            let o = [k as f32, -(k as f32)];
            r.push(&o, k, k as f32 * 10.0, 0.5, &o, u64::from(k));
        }
        assert_eq!(r.len(), 3);
        let mut b = Batch::new(64, 2);
        r.sample_into(&mut b);
        let obs = crate::net::to_vec_f32(&b.obs);
        let rew = crate::net::to_vec_f32(&b.reward);
        let act: Vec<i64> = Vec::<i64>::try_from(b.action.view([-1])).unwrap();
        for k in 0..64 {
            // Only transitions 2, 3, 4 remain, and each row is internally consistent.
            assert!((2..5).contains(&act[k]), "{act:?}");
            assert_eq!(obs[2 * k], act[k] as f32);
            assert_eq!(obs[2 * k + 1], -(act[k] as f32));
            assert_eq!(rew[k], act[k] as f32 * 10.0);
        }
    }

    #[test]
    fn million_transitions_fit_the_budget() {
        let r = ReplayBuffer::new(1, 12, 0);
        assert!(1_000_000 * (r.bytes()) < (3 << 29));
    }
}
