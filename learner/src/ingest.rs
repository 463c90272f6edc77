//! The ingest API: transitions as borrowed records, and a double-buffered staging queue so an
//! ingest (IPC) thread can push while the update loop trains without waiting on it.
//!
//! Design: the producer appends each record into the *fill* buffer under a mutex held only for
//! the memcpy of one record (about 100 bytes at obs_dim 12). Between updates the learner swaps
//! the fill buffer with its own empty spare (the lock is held for a pointer swap), then moves the
//! drained records into replay or A2C segments without any lock. Buffers keep their capacity, so
//! steady state allocates nothing. When the fill buffer holds `max_staged` records (the learner
//! is not draining), new records are dropped and counted: backpressure is visible, never silent.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use thiserror::Error;

/// One transition as it arrives from an actor (borrowed; nothing is copied until staged).
#[derive(Debug, Clone, Copy)]
pub struct TransitionRef<'a> {
    /// Actor process index.
    pub actor_id: u32,
    /// Env index within the actor's vectorised env.
    pub env_index: u32,
    /// Per-(actor, env) step sequence number, +1 per env step; a gap means lost transitions.
    pub seq: u64,
    /// Weight version the actor acted with.
    pub policy_version: u64,
    /// Observation before the action, `obs_dim` values.
    pub obs: &'a [f32],
    /// Action taken.
    pub action: u32,
    /// Reward received.
    pub reward: f32,
    /// The episode ended in a terminal state (collision, goal): no bootstrap.
    pub terminated: bool,
    /// The episode was cut by the time limit: bootstrap from `next_obs`.
    pub truncated: bool,
    /// The true successor observation (the final observation at episode end, not the reset one).
    pub next_obs: &'a [f32],
    /// log pi_behaviour(action | obs) under the acting policy (V-trace needs it).
    pub behaviour_log_prob: f32,
}

/// A record that cannot be ingested.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum IngestError {
    /// `obs` or `next_obs` has the wrong width.
    #[error("actor {actor_id} env {env_index}: {field} has {found} values, obs_dim is {expected}")]
    ObsDim {
        /// Actor.
        actor_id: u32,
        /// Env.
        env_index: u32,
        /// `obs` or `next_obs`.
        field: &'static str,
        /// Width given.
        found: usize,
        /// Width expected.
        expected: usize,
    },
    /// Action outside `0..n_actions`.
    #[error("actor {actor_id} env {env_index}: action {action} out of range 0..{n_actions}")]
    Action {
        /// Actor.
        actor_id: u32,
        /// Env.
        env_index: u32,
        /// Action given.
        action: u32,
        /// Number of actions.
        n_actions: usize,
    },
    /// NaN or infinity in the record.
    #[error("actor {actor_id} env {env_index} seq {seq}: non-finite {field}")]
    NonFinite {
        /// Actor.
        actor_id: u32,
        /// Env.
        env_index: u32,
        /// Sequence number.
        seq: u64,
        /// Which field.
        field: &'static str,
    },
    /// The staging buffer is full (the learner is not draining); the record was dropped.
    #[error("staging buffer full ({capacity} records): transition dropped")]
    Full {
        /// The limit.
        capacity: usize,
    },
}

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
            reward: m.reward,
            terminated: m.terminated,
            truncated: m.truncated,
            next_obs: &self.next_obs[i * d..(i + 1) * d],
            behaviour_log_prob: m.behaviour_log_prob,
        }
    }
}

#[derive(Debug)]
struct Shared {
    fill: Mutex<Staged>,
    obs_dim: usize,
    n_actions: usize,
    max_staged: usize,
    accepted: AtomicU64,
    dropped_full: AtomicU64,
    rejected_invalid: AtomicU64,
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
    /// Records rejected as invalid (wrong width, bad action, non-finite).
    pub rejected_invalid: u64,
}

/// Checks one record against the learner's dimensions.
pub fn validate(
    t: &TransitionRef<'_>,
    obs_dim: usize,
    n_actions: usize,
) -> Result<(), IngestError> {
    for (field, s) in [("obs", t.obs), ("next_obs", t.next_obs)] {
        if s.len() != obs_dim {
            return Err(IngestError::ObsDim {
                actor_id: t.actor_id,
                env_index: t.env_index,
                field,
                found: s.len(),
                expected: obs_dim,
            });
        }
        if !s.iter().all(|v| v.is_finite()) {
            return Err(IngestError::NonFinite {
                actor_id: t.actor_id,
                env_index: t.env_index,
                seq: t.seq,
                field,
            });
        }
    }
    if t.action as usize >= n_actions {
        return Err(IngestError::Action {
            actor_id: t.actor_id,
            env_index: t.env_index,
            action: t.action,
            n_actions,
        });
    }
    if !t.reward.is_finite() {
        return Err(IngestError::NonFinite {
            actor_id: t.actor_id,
            env_index: t.env_index,
            seq: t.seq,
            field: "reward",
        });
    }
    if t.behaviour_log_prob.is_nan() {
        return Err(IngestError::NonFinite {
            actor_id: t.actor_id,
            env_index: t.env_index,
            seq: t.seq,
            field: "behaviour_log_prob",
        });
    }
    Ok(())
}

impl IngestHandle {
    /// A new queue.
    pub fn new(obs_dim: usize, n_actions: usize, max_staged: usize) -> Self {
        Self {
            shared: Arc::new(Shared {
                fill: Mutex::new(Staged::new(obs_dim)),
                obs_dim,
                n_actions,
                max_staged,
                accepted: AtomicU64::new(0),
                dropped_full: AtomicU64::new(0),
                rejected_invalid: AtomicU64::new(0),
            }),
        }
    }

    /// Validates and stages one record (lock held only for the copy).
    pub fn push(&self, t: &TransitionRef<'_>) -> Result<(), IngestError> {
        let s = &self.shared;
        if let Err(e) = validate(t, s.obs_dim, s.n_actions) {
            s.rejected_invalid.fetch_add(1, Ordering::Relaxed);
            return Err(e);
        }
        // A poisoned lock only means another pusher panicked mid-copy of a plain Vec push;
        // the data is still structurally valid, so keep going.
        let mut fill = s.fill.lock().unwrap_or_else(|p| p.into_inner());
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
    /// records are skipped and counted; records beyond `max_staged` are dropped and counted.
    /// Returns how many were staged.
    pub fn push_many<'a>(&self, records: impl IntoIterator<Item = TransitionRef<'a>>) -> usize {
        let s = &self.shared;
        let mut fill = s.fill.lock().unwrap_or_else(|p| p.into_inner());
        let (mut ok, mut bad, mut full) = (0u64, 0u64, 0u64);
        for t in records {
            if validate(&t, s.obs_dim, s.n_actions).is_err() {
                bad += 1;
            } else if fill.len() >= s.max_staged {
                full += 1;
            } else {
                fill.push(&t);
                ok += 1;
            }
        }
        drop(fill);
        s.accepted.fetch_add(ok, Ordering::Relaxed);
        s.rejected_invalid.fetch_add(bad, Ordering::Relaxed);
        s.dropped_full.fetch_add(full, Ordering::Relaxed);
        ok as usize
    }

    /// Swaps the fill buffer with `spare` (which must be empty): afterwards `spare` holds every
    /// record staged so far and producers fill the old spare.
    pub fn swap(&self, spare: &mut Staged) {
        spare.clear();
        let mut fill = self.shared.fill.lock().unwrap_or_else(|p| p.into_inner());
        std::mem::swap(&mut *fill, spare);
    }

    /// Records currently staged.
    pub fn staged(&self) -> usize {
        self.shared.fill.lock().map(|f| f.len()).unwrap_or(0)
    }

    /// Counters.
    pub fn counters(&self) -> IngestCounters {
        let s = &self.shared;
        IngestCounters {
            accepted: s.accepted.load(Ordering::Relaxed),
            dropped_full: s.dropped_full.load(Ordering::Relaxed),
            rejected_invalid: s.rejected_invalid.load(Ordering::Relaxed),
        }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.shared.obs_dim
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(actor: u32, seq: u64, obs: &[f32]) -> TransitionRef<'_> {
        TransitionRef {
            actor_id: actor,
            env_index: 0,
            seq,
            policy_version: 0,
            obs,
            action: 0,
            reward: seq as f32,
            terminated: false,
            truncated: false,
            next_obs: obs,
            behaviour_log_prob: 0.0,
        }
    }

    #[test]
    fn concurrent_pushes_arrive_once_and_in_order() {
        let h = IngestHandle::new(2, 3, 1 << 20);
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

    #[test]
    fn invalid_and_overflow_are_counted() {
        let h = IngestHandle::new(2, 3, 1);
        assert!(matches!(
            h.push(&rec(0, 0, &[1.0])),
            Err(IngestError::ObsDim { .. })
        ));
        assert!(matches!(
            h.push(&rec(0, 0, &[f32::NAN, 0.0])),
            Err(IngestError::NonFinite { .. })
        ));
        h.push(&rec(0, 0, &[0.0, 0.0])).unwrap();
        assert!(matches!(
            h.push(&rec(0, 1, &[0.0, 0.0])),
            Err(IngestError::Full { capacity: 1 })
        ));
        let c = h.counters();
        assert_eq!((c.accepted, c.dropped_full, c.rejected_invalid), (1, 1, 2));
        let h = IngestHandle::new(2, 3, 2);
        let recs = [
            rec(0, 0, &[0.0, 0.0]),
            rec(0, 1, &[1.0]),
            rec(0, 2, &[0.0, 0.0]),
            rec(0, 3, &[0.0, 0.0]),
        ];
        assert_eq!(h.push_many(recs), 2);
        let c = h.counters();
        assert_eq!((c.accepted, c.dropped_full, c.rejected_invalid), (2, 1, 1));
    }
}
