//! The learner's side: [`TransitionReceiver`] verifies each batch's MAC before reading it,
//! refuses forged, foreign, malformed and replayed batches (counting each), counts sequence
//! gaps per sender, and publishes the receipts senders wait for.

use super::{
    acks_publisher, batch_seq_gap, batch_subscriber, is_replay, next_batch_seq, BatchView,
};
use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, ProtocolError, PublishError};
use crate::payload::{AckEntry, Acks, TransitionBatchHeader, MAX_ACKS, MAX_BATCH};
use crate::ports::send_signed;
use crate::services::{names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Counters of a [`TransitionReceiver`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ReceiverStats {
    /// Batches accepted.
    pub batches: u64,
    /// Transitions accepted.
    pub transitions: u64,
    /// Batches refused (wrong version, config hash, or malformed).
    pub refused_batches: u64,
    /// Transitions in refused batches.
    pub refused: u64,
    /// Batches among `refused_batches` without the run's MAC (forged, or from another run).
    pub refused_mac: u64,
    /// Batches among `refused_batches` that were authentic but replayed (a `batch_seq` behind
    /// their sender's).
    pub refused_replay: u64,
    /// Batches missing according to per-actor `batch_seq` gaps (dropped by the actor, which
    /// counts their transitions).
    pub missing_batches: u64,
    /// Transitions in batches addressed to an earlier learner incarnation (sent just before an
    /// actor noticed the restart): refused, not acknowledged, so their actor counts them lost.
    pub stale: u64,
}

/// Receives and validates transition batches from all actors.
#[derive(Debug)]
pub struct TransitionReceiver<S: Service> {
    subscriber: Subscriber<S, [f32], TransitionBatchHeader>,
    listener: Listener<S>,
    config_hash: u64,
    obs_dim: u32,
    learner_incarnation: u64,
    next_seq: HashMap<(u32, u64), u64>,
    stats: ReceiverStats,
    last_refusal: Option<String>,
    /// Refusals since the last reported one, and when that was reported.
    unreported: u64,
    last_report: Option<Instant>,
    acks_publisher: Publisher<S, Acks, ()>,
    /// (actor, incarnation) -> (transitions received, last activity tick).
    received: HashMap<(u32, u64), (u64, u64)>,
    activity: u64,
    acks_dirty: bool,
    last_ack: Instant,
    key: &'static RunKey,
}

impl<S: Service> TransitionReceiver<S> {
    /// Subscribes to the transitions of a run with `config_hash` and `obs_dim`, for the learner
    /// incarnation `learner_incarnation` (the one it announces in its [`crate::RunInfo`]).
    pub fn new(
        node: &Node<S>,
        limits: &Limits,
        config_hash: u64,
        obs_dim: u32,
        learner_incarnation: u64,
    ) -> Result<Self, PortError> {
        let key = auth::key()?;
        let acks_publisher = acks_publisher(node, limits)?;
        let (subscriber, listener) = batch_subscriber(node, limits)?;
        Ok(Self {
            acks_publisher,
            received: HashMap::new(),
            activity: 0,
            acks_dirty: false,
            last_ack: Instant::now(),
            subscriber,
            listener,
            config_hash,
            obs_dim,
            learner_incarnation,
            next_seq: HashMap::new(),
            stats: ReceiverStats::default(),
            last_refusal: None,
            unreported: 0,
            last_report: None,
            key,
        })
    }

    /// Current counters.
    pub fn stats(&self) -> ReceiverStats {
        self.stats
    }

    /// The reason for the most recent refusal (names the actor and both values), taken.
    ///
    /// At most one per second is handed out (a flood of forged batches must not flood the log
    /// and fill the disk); it says how many more were refused since the previous one.
    pub fn take_last_refusal(&mut self) -> Option<String> {
        if self
            .last_report
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return None;
        }
        let reason = self.last_refusal.take()?;
        self.last_report = Some(Instant::now());
        let more = std::mem::take(&mut self.unreported);
        Some(if more > 0 {
            format!("{reason} (and {more} more refused since the last report)")
        } else {
            reason
        })
    }

    /// Blocks until an actor signals a new batch or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), PollError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(PollError::wait(names::TRANSITIONS_EVENT))
    }

    /// Drains every queued batch, calling `f` for each valid one. Returns the number of
    /// transitions accepted in this call.
    pub fn drain(&mut self, mut f: impl FnMut(BatchView<'_>)) -> Result<u64, ProtocolError> {
        let mut accepted = 0;
        loop {
            let sample: Option<Sample<S, [f32], TransitionBatchHeader>> = self
                .subscriber
                .receive()
                .map_err(PollError::receive(names::TRANSITIONS))?;
            let Some(sample) = sample else { break };
            let header = sample.user_header();
            if !auth::accept(self.key, header, sample.payload()) {
                // Nothing of a forged header is trusted: no receipt, no sequence state.
                self.stats.refused_batches += 1;
                self.stats.refused_mac += 1;
                self.stats.refused += header.len.min(MAX_BATCH as u32) as u64;
                self.unreported += self.last_refusal.is_some() as u64;
                self.last_refusal = Some(format!(
                    "refused a batch claiming to be from actor {} (incarnation {}): no valid MAC (not signed with this run's secret)",
                    header.actor_id, header.incarnation
                ));
                continue;
            }
            if header.learner_incarnation != self.learner_incarnation {
                let n = header.len.min(MAX_BATCH as u32) as u64;
                self.stats.stale += n;
                self.stats.refused_batches += 1;
                self.stats.refused += n;
                self.last_refusal = Some(format!(
                    "refused batch from actor {} (incarnation {}): addressed to learner incarnation {}, this learner is {}",
                    header.actor_id, header.incarnation, header.learner_incarnation, self.learner_incarnation
                ));
                continue;
            }
            self.activity += 1;
            let entry = self
                .received
                .entry((header.actor_id, header.incarnation))
                .or_insert((0, 0));
            entry.0 += (header.len as u64).min(MAX_BATCH as u64);
            entry.1 = self.activity;
            self.acks_dirty = true;
            let key = (header.actor_id, header.incarnation);
            let expected = self.next_seq.get(&key).copied();
            let checked = self
                .validate(header, sample.payload().len())
                .and_then(|()| match expected {
                    Some(e) if is_replay(e, header.batch_seq) => {
                        self.stats.refused_replay += 1;
                        Err(format!(
                            "refused batch {} from actor {} (incarnation {}): a replay (expected batch {e} or later)",
                            header.batch_seq, header.actor_id, header.incarnation
                        ))
                    }
                    _ => Ok(()),
                });
            match checked {
                Ok(()) => {
                    let expected = expected.unwrap_or(0);
                    self.stats.missing_batches += batch_seq_gap(expected, header.batch_seq);
                    self.next_seq.insert(key, next_batch_seq(header.batch_seq));
                    let n = header.len as usize * header.obs_dim as usize;
                    let payload = sample.payload();
                    f(BatchView {
                        header,
                        obs: &payload[..n],
                        next_obs: &payload[n..2 * n],
                    });
                    self.stats.batches += 1;
                    self.stats.transitions += header.len as u64;
                    accepted += header.len as u64;
                }
                Err(reason) => {
                    self.stats.refused_batches += 1;
                    self.stats.refused += header.len.min(MAX_BATCH as u32) as u64;
                    self.unreported += self.last_refusal.is_some() as u64;
                    self.last_refusal = Some(reason);
                }
            }
        }
        if (self.acks_dirty && self.last_ack.elapsed() >= Duration::from_millis(2))
            || self.last_ack.elapsed() >= Duration::from_millis(50)
        {
            self.publish_acks()?;
        }
        Ok(accepted)
    }

    /// Publishes the receipt of every actor incarnation heard from (the most recently active
    /// [`MAX_ACKS`] of them). [`Self::drain`] does this every few ms on its own.
    pub fn publish_acks(&mut self) -> Result<(), PublishError> {
        type Entry<'a> = (&'a (u32, u64), &'a (u64, u64));
        let mut entries: Vec<Entry<'_>> = self.received.iter().collect();
        entries.sort_by_key(|(_, (_, tick))| std::cmp::Reverse(*tick));
        let mut acks = Acks {
            protocol_version: PROTOCOL_VERSION,
            learner_incarnation: self.learner_incarnation,
            ..Default::default()
        };
        let key = self.key;
        for (slot, ((actor_id, incarnation), (transitions, _))) in
            acks.entries.iter_mut().zip(entries.iter())
        {
            *slot = AckEntry {
                actor_id: *actor_id,
                _reserved: 0,
                incarnation: *incarnation,
                transitions: *transitions,
            };
        }
        acks.len = entries.len().min(MAX_ACKS) as u32;
        if self.received.len() > 4 * MAX_ACKS {
            // Forget long-gone incarnations (restarted actors) so the map stays bounded.
            let keep: std::collections::HashSet<(u32, u64)> =
                entries.iter().take(MAX_ACKS).map(|(k, _)| **k).collect();
            self.received.retain(|k, _| keep.contains(k));
            self.next_seq.retain(|k, _| keep.contains(k));
        }
        send_signed(&self.acks_publisher, names::ACKS, key, acks)?;
        self.acks_dirty = false;
        self.last_ack = Instant::now();
        Ok(())
    }

    fn validate(&self, h: &TransitionBatchHeader, payload_len: usize) -> Result<(), String> {
        check_batch(h, payload_len, self.config_hash, self.obs_dim)
    }
}

/// Checks a batch whose MAC was accepted against the learner's run: protocol version, config
/// hash, observation size, a length in `1..=MAX_BATCH`, and a payload of exactly
/// `2 * len * obs_dim` values. The reason names the actor and both values.
pub fn check_batch(
    h: &TransitionBatchHeader,
    payload_len: usize,
    config_hash: u64,
    obs_dim: u32,
) -> Result<(), String> {
    let who = format!("actor {} (incarnation {})", h.actor_id, h.incarnation);
    if h.protocol_version != PROTOCOL_VERSION {
        return Err(format!(
            "refused batch from {who}: protocol version mismatch: actor has {}, learner has {}",
            h.protocol_version, PROTOCOL_VERSION
        ));
    }
    if h.config_hash != config_hash {
        return Err(format!(
            "refused batch from {who}: config hash mismatch: actor has {:016x}, learner has {:016x}",
            h.config_hash, config_hash
        ));
    }
    if h.obs_dim != obs_dim {
        return Err(format!(
            "refused batch from {who}: observation size mismatch: actor has {}, learner has {}",
            h.obs_dim, obs_dim
        ));
    }
    if h.len == 0 || h.len as usize > MAX_BATCH {
        return Err(format!(
            "refused batch from {who}: length {} not in 1..={MAX_BATCH}",
            h.len
        ));
    }
    let want = 2 * h.len as usize * h.obs_dim as usize;
    if payload_len != want {
        return Err(format!(
            "refused batch from {who}: payload has {payload_len} values, header implies {want}"
        ));
    }
    Ok(())
}
