//! The ingest API: transitions as borrowed records, checked against the run's bounds
//! (`navfleet_core::ingest`), and a double-buffered staging queue so an ingest (IPC) thread can push while
//! the update loop trains without waiting on it (this file).
//!
//! Design: the producer appends each record into the *fill* buffer under a mutex held only for
//! the memcpy of one record (about 100 bytes at obs_dim 12). Between updates the learner swaps
//! the fill buffer with its own empty spare (the lock is held for a pointer swap), then moves the
//! drained records into replay without any lock. For A2C the fill side is a segment assembler
//! instead ([`IngestHandle::with_segments`]): producers cut the stream into T-step segments as
//! they stage it, and the update thread takes finished segments only. Buffers keep their capacity,
//! so steady state allocates nothing. When `max_staged` records wait (the learner is not
//! draining), new records are dropped and counted: backpressure is visible, never silent.

pub use navfleet_core::ingest::{
    validate, IngestBounds, IngestError, RefusalCounts, RefusalReason, Refusals, TransitionRef,
    LOG_PROB_TOLERANCE,
};

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::segments::{SegmentAssembler, SegmentQueue};

/// Metadata of one staged record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meta {
    /// See [`TransitionRef`].
    pub actor_id: u32,
    /// See [`TransitionRef`].
    pub env_index: u32,
    /// See [`TransitionRef`].
    pub seq: u64,
    /// See [`TransitionRef`].
    pub policy_version: u64,
    /// See [`TransitionRef`].
    pub action: u32,
    /// See [`TransitionRef`].
    pub command: [f32; 2],
    /// See [`TransitionRef`].
    pub reward: f32,
    /// See [`TransitionRef`].
    pub terminated: bool,
    /// See [`TransitionRef`].
    pub truncated: bool,
    /// See [`TransitionRef`].
    pub behaviour_log_prob: f32,
}

/// Records in struct-of-arrays form.
#[derive(Debug, Default, Clone)]
pub struct Staged {
    obs_dim: usize,
    meta: Vec<Meta>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
}

impl Staged {
    /// Empty buffer for `obs_dim`.
    pub fn new(obs_dim: usize) -> Self {
        Self {
            obs_dim,
            ..Default::default()
        }
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.meta.len()
    }

    /// True if empty.
    pub fn is_empty(&self) -> bool {
        self.meta.is_empty()
    }

    /// Removes all records, keeping capacity.
    pub fn clear(&mut self) {
        self.meta.clear();
        self.obs.clear();
        self.next_obs.clear();
    }

    fn push(&mut self, t: &TransitionRef<'_>) {
        self.meta.push(Meta {
            actor_id: t.actor_id,
            env_index: t.env_index,
            seq: t.seq,
            policy_version: t.policy_version,
            action: t.action,
            command: t.command,
            reward: t.reward,
            terminated: t.terminated,
            truncated: t.truncated,
            behaviour_log_prob: t.behaviour_log_prob,
        });
        self.obs.extend_from_slice(t.obs);
        self.next_obs.extend_from_slice(t.next_obs);
    }

    /// Record `i` as a borrowed transition.
    pub fn get(&self, i: usize) -> TransitionRef<'_> {
        let m = self.meta[i];
        let d = self.obs_dim;
        TransitionRef {
            actor_id: m.actor_id,
            env_index: m.env_index,
            seq: m.seq,
            policy_version: m.policy_version,
            obs: &self.obs[i * d..(i + 1) * d],
            action: m.action,
            command: m.command,
            reward: m.reward,
            terminated: m.terminated,
            truncated: m.truncated,
            next_obs: &self.next_obs[i * d..(i + 1) * d],
            behaviour_log_prob: m.behaviour_log_prob,
        }
    }
}

/// What producers fill: staged records (the update thread moves them into replay), or a
/// segment assembler with the number of records it took since the update thread last looked.
#[derive(Debug)]
enum Fill {
    Records(Staged),
    Segments {
        asm: SegmentAssembler,
        pending: usize,
        t: usize,
        max_ready: usize,
    },
}

impl Fill {
    /// Records waiting for the update thread.
    fn len(&self) -> usize {
        match self {
            Fill::Records(r) => r.len(),
            Fill::Segments { pending, .. } => *pending,
        }
    }

    fn push(&mut self, t: &TransitionRef<'_>) {
        match self {
            Fill::Records(r) => r.push(t),
            Fill::Segments { asm, pending, .. } => {
                asm.push(t);
                *pending += 1;
            }
        }
    }

    /// An empty fill of the same kind.
    fn empty_like(&self, obs_dim: usize) -> Fill {
        match self {
            Fill::Records(_) => Fill::Records(Staged::new(obs_dim)),
            &Fill::Segments { t, max_ready, .. } => Fill::Segments {
                asm: SegmentAssembler::new(t, max_ready),
                pending: 0,
                t,
                max_ready,
            },
        }
    }
}

#[derive(Debug)]
struct Shared {
    fill: Mutex<Fill>,
    bounds: IngestBounds,
    max_staged: usize,
    accepted: AtomicU64,
    dropped_full: AtomicU64,
    refused: Arc<Refusals>,
}

/// Cloneable, `Send` handle for ingest threads.
#[derive(Debug, Clone)]
pub struct IngestHandle {
    shared: Arc<Shared>,
}

/// Counters of the staging queue.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IngestCounters {
    /// Records accepted.
    pub accepted: u64,
    /// Records dropped because the staging buffer was full.
    pub dropped_full: u64,
    /// Records refused, per reason (see [`validate`]).
    pub refused: RefusalCounts,
}

impl IngestHandle {
    /// A new queue for records within `bounds`.
    pub fn new(bounds: IngestBounds, max_staged: usize) -> Self {
        Self::with_fill(
            bounds,
            max_staged,
            Fill::Records(Staged::new(bounds.obs_dim)),
        )
    }

    /// A queue that cuts the records into `t`-step segments as they are staged (A2C), keeping at
    /// most `max_ready` complete ones between two [`Self::take_segments`] (oldest dropped and
    /// counted). [`Self::swap`] then hands out no records.
    pub fn with_segments(
        bounds: IngestBounds,
        max_staged: usize,
        t: usize,
        max_ready: usize,
    ) -> Self {
        let fill = Fill::Segments {
            asm: SegmentAssembler::new(t, max_ready),
            pending: 0,
            t,
            max_ready,
        };
        Self::with_fill(bounds, max_staged, fill)
    }

    /// A new, empty queue of the same kind with other bounds.
    pub fn rebound(&self, bounds: IngestBounds) -> Self {
        let fill = self.lock().empty_like(bounds.obs_dim);
        Self::with_fill(bounds, self.shared.max_staged, fill)
    }

    fn with_fill(bounds: IngestBounds, max_staged: usize, fill: Fill) -> Self {
        Self {
            shared: Arc::new(Shared {
                fill: Mutex::new(fill),
                bounds,
                max_staged,
                accepted: AtomicU64::new(0),
                dropped_full: AtomicU64::new(0),
                refused: Arc::new(Refusals::default()),
            }),
        }
    }

    /// The fill side. A poisoned lock only means another pusher panicked mid-copy of a plain
    /// Vec push; the data is still structurally valid, so keep going.
    fn lock(&self) -> std::sync::MutexGuard<'_, Fill> {
        self.shared.fill.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// True if records are cut into segments as they are staged ([`Self::with_segments`]).
    pub fn assembles_segments(&self) -> bool {
        matches!(*self.lock(), Fill::Segments { .. })
    }

    /// The bounds records are validated against.
    pub fn bounds(&self) -> IngestBounds {
        self.shared.bounds
    }

    /// The refusal counters (the ingest thread counts header-level refusals into them too).
    pub fn refusals(&self) -> Arc<Refusals> {
        self.shared.refused.clone()
    }

    /// Validates and stages one record (lock held only for the copy).
    pub fn push(&self, t: &TransitionRef<'_>) -> Result<(), IngestError> {
        let s = &self.shared;
        if let Err(e) = validate(t, &s.bounds) {
            if let Some(r) = e.reason() {
                s.refused.count(r, 1);
            }
            return Err(e);
        }
        let mut fill = self.lock();
        if fill.len() >= s.max_staged {
            drop(fill);
            s.dropped_full.fetch_add(1, Ordering::Relaxed);
            return Err(IngestError::Full {
                capacity: s.max_staged,
            });
        }
        fill.push(t);
        drop(fill);
        s.accepted.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    /// Validates and stages many records under one lock acquisition (an IPC batch). Invalid
    /// records are skipped and counted per reason; records beyond `max_staged` are dropped and
    /// counted. Returns how many were staged.
    pub fn push_many<'a>(&self, records: impl IntoIterator<Item = TransitionRef<'a>>) -> usize {
        let s = &self.shared;
        let valid = records
            .into_iter()
            .filter(|t| match validate(t, &s.bounds) {
                Ok(()) => true,
                Err(e) => {
                    if let Some(r) = e.reason() {
                        s.refused.count(r, 1);
                    }
                    false
                }
            });
        self.stage_validated(valid)
    }

    /// Stages records that already passed [`validate`] against [`Self::bounds`] (the ingest
    /// thread validates before its episode bookkeeping), under one lock acquisition; records
    /// beyond `max_staged` are dropped and counted. Returns how many were staged.
    pub fn stage_validated<'a>(
        &self,
        records: impl IntoIterator<Item = TransitionRef<'a>>,
    ) -> usize {
        let s = &self.shared;
        let mut fill = self.lock();
        let (mut ok, mut full) = (0u64, 0u64);
        for t in records {
            if fill.len() >= s.max_staged {
                full += 1;
            } else {
                fill.push(&t);
                ok += 1;
            }
        }
        drop(fill);
        s.accepted.fetch_add(ok, Ordering::Relaxed);
        s.dropped_full.fetch_add(full, Ordering::Relaxed);
        ok as usize
    }

    /// Swaps the fill buffer with `spare` (which must be empty): afterwards `spare` holds every
    /// record staged so far and producers fill the old spare. A segment queue hands out no
    /// records here (see [`Self::take_segments`]).
    pub fn swap(&self, spare: &mut Staged) {
        spare.clear();
        if let Fill::Records(fill) = &mut *self.lock() {
            std::mem::swap(fill, spare);
        }
    }

    /// Segment queue only: moves the complete segments (with the gap and drop counts) into `q`,
    /// takes back the ones `q` consumed, and returns how many records were staged since the
    /// last call (they count as drained, including those still in open segments). 0 for a
    /// record queue.
    pub fn take_segments(&self, q: &mut SegmentQueue) -> usize {
        match &mut *self.lock() {
            Fill::Records(_) => 0,
            Fill::Segments { asm, pending, .. } => {
                asm.hand_over(q);
                std::mem::take(pending)
            }
        }
    }

    /// Records currently staged (for a segment queue: staged since the last
    /// [`Self::take_segments`]).
    pub fn staged(&self) -> usize {
        self.lock().len()
    }

    /// Counters.
    pub fn counters(&self) -> IngestCounters {
        let s = &self.shared;
        IngestCounters {
            accepted: s.accepted.load(Ordering::Relaxed),
            dropped_full: s.dropped_full.load(Ordering::Relaxed),
            refused: s.refused.snapshot(),
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.shared.bounds.obs_dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bounds(obs_dim: usize) -> IngestBounds {
        IngestBounds {
            obs_dim,
            n_actions: 3,
            max_actors: 4,
            num_envs: 8,
            max_abs_value: 1e6,
            continuous: false,
        }
    }

    fn rec(actor: u32, seq: u64, obs: &[f32]) -> TransitionRef<'_> {
        TransitionRef {
            actor_id: actor,
            env_index: 0,
            seq,
            policy_version: 0,
            obs,
            action: 0,
            command: [0.0; 2],
            reward: seq as f32,
            terminated: false,
            truncated: false,
            next_obs: obs,
            behaviour_log_prob: 0.0,
        }
    }

    #[test]
    fn concurrent_pushes_arrive_once_and_in_order() {
        let h = IngestHandle::new(bounds(2), 1 << 20);
        let producers: Vec<_> = (0..2u32)
            .map(|a| {
                let h = h.clone();
                std::thread::spawn(move || {
                    for s in 0..5_000u64 {
                        h.push(&rec(a, s, &[a as f32, s as f32])).unwrap();
                    }
                })
            })
            .collect();
        let mut spare = Staged::new(2);
        let mut next = [0u64; 2];
        let mut drain = |spare: &mut Staged| {
            h.swap(spare);
            for i in 0..spare.len() {
                let t = spare.get(i);
                assert_eq!(t.seq, next[t.actor_id as usize]);
                assert_eq!(t.obs, &[t.actor_id as f32, t.seq as f32]);
                next[t.actor_id as usize] += 1;
            }
        };
        while producers.iter().any(|p| !p.is_finished()) {
            drain(&mut spare);
        }
        for p in producers {
            p.join().unwrap();
        }
        drain(&mut spare);
        assert_eq!(next, [5_000, 5_000]);
        assert_eq!(h.counters().accepted, 10_000);
    }

    /// Every refusal reason, one record each, refused by `push` and counted under its reason
    /// (and only there); values at the bound pass.
    #[test]
    fn each_refusal_reason_is_refused_and_counted() {
        type Edit = fn(&mut TransitionRef<'static>);
        const OK: [f32; 2] = [0.5, -0.5];
        const NAN: [f32; 2] = [0.5, f32::NAN];
        const NEAR_MAX: [f32; 2] = [f32::MAX, 0.0];
        const TOO_BIG: [f32; 2] = [0.0, -1.5e6];
        const NARROW: [f32; 1] = [0.0];
        let cases: [(Edit, RefusalReason); 16] = [
            (|t| t.actor_id = 4, RefusalReason::ActorId),
            (|t| t.actor_id = u32::MAX, RefusalReason::ActorId),
            (|t| t.env_index = 8, RefusalReason::EnvIndex),
            (|t| t.obs = &NARROW, RefusalReason::ObsWidth),
            (|t| t.next_obs = &NARROW, RefusalReason::ObsWidth),
            (|t| t.obs = &NAN, RefusalReason::Obs),
            (|t| t.obs = &NEAR_MAX, RefusalReason::Obs),
            (|t| t.next_obs = &TOO_BIG, RefusalReason::NextObs),
            (|t| t.reward = f32::INFINITY, RefusalReason::Reward),
            (|t| t.reward = -3.0e38, RefusalReason::Reward),
            (|t| t.action = 3, RefusalReason::Action),
            (
                |t| t.behaviour_log_prob = f32::NEG_INFINITY,
                RefusalReason::LogProb,
            ),
            (|t| t.behaviour_log_prob = f32::NAN, RefusalReason::LogProb),
            (|t| t.behaviour_log_prob = 0.5, RefusalReason::LogProb),
            (|t| t.behaviour_log_prob = -f32::MAX, RefusalReason::LogProb),
            (
                |t| {
                    t.terminated = true;
                    t.truncated = true
                },
                RefusalReason::Flags,
            ),
        ];
        let h = IngestHandle::new(bounds(2), 1 << 10);
        let mut want = RefusalCounts::default();
        for (i, (edit, reason)) in cases.iter().enumerate() {
            let mut t = rec(0, i as u64, &OK);
            edit(&mut t);
            let e = h.push(&t).unwrap_err();
            assert_eq!(e.reason(), Some(*reason), "case {i}: {e}");
            assert!(e.to_string().contains(reason.name()), "case {i}: {e}");
            want.0[reason.index()] += 1;
            assert_eq!(h.counters().refused, want, "case {i}");
        }
        assert_eq!(h.counters().accepted, 0);
        // At the bounds: accepted.
        const AT_BOUND: [f32; 2] = [1e6, -1e6];
        let mut t = rec(3, 0, &AT_BOUND);
        t.env_index = 7;
        t.action = 2;
        t.reward = -1e6;
        t.behaviour_log_prob = 1e-5;
        t.truncated = true;
        h.push(&t).unwrap();
        assert_eq!(h.counters().accepted, 1);
        assert_eq!(h.counters().refused.total(), cases.len() as u64);
        assert!(h
            .counters()
            .refused
            .breakdown()
            .starts_with("actor_id=2,env_index=1,"));
        // push_many counts the same way.
        let h = IngestHandle::new(bounds(2), 1 << 10);
        let mut bad = rec(0, 1, &OK);
        bad.action = 9;
        assert_eq!(h.push_many([rec(0, 0, &OK), bad, rec(0, 2, &OK)]), 2);
        assert_eq!(h.counters().refused.get(RefusalReason::Action), 1);
    }

    #[test]
    fn overflow_is_counted_apart_from_refusals() {
        let h = IngestHandle::new(bounds(2), 1);
        h.push(&rec(0, 0, &[0.0, 0.0])).unwrap();
        assert!(matches!(
            h.push(&rec(0, 1, &[0.0, 0.0])),
            Err(IngestError::Full { capacity: 1 })
        ));
        let c = h.counters();
        assert_eq!((c.accepted, c.dropped_full, c.refused.total()), (1, 1, 0));
        let h = IngestHandle::new(bounds(2), 2);
        let recs = [
            rec(0, 0, &[0.0, 0.0]),
            rec(0, 1, &[1.0]),
            rec(0, 2, &[0.0, 0.0]),
            rec(0, 3, &[0.0, 0.0]),
        ];
        assert_eq!(h.push_many(recs), 2);
        let c = h.counters();
        assert_eq!((c.accepted, c.dropped_full, c.refused.total()), (2, 1, 1));
    }
}
