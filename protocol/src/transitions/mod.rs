//! Transition transport, actors -> learner: [`TransitionSender`] batches transitions and never
//! loses one uncounted (lossless with bounded backpressure, see [`crate::services`]);
//! [`TransitionReceiver`] validates batches, counts refusals and gaps, and publishes the receipts
//! (acks) that let a sender know before exiting that everything it delivered was taken.
//!
//! Every batch carries the MAC of its header and observations, receipts the MAC of the whole
//! record ([`crate::auth`]); the receiver refuses a batch without the run's MAC before reading any
//! of its fields, and an authentic batch whose `batch_seq` is behind its sender's (a replay).
//!
//! ```text
//! // actor
//! let mut tx = TransitionSender::new(&node, &limits, id, incarnation, hash, obs_dim, 64, timeout)?;
//! tx.address_learner(run_info.incarnation)?; // again when a restarted learner announces itself
//! tx.push(meta, &obs, &next_obs)?;            // flushes on its own when a batch is full
//! let stats = tx.finish(Duration::from_secs(10))?; // flush, then wait for the receipt
//! // learner
//! let mut rx = TransitionReceiver::new(&node, &limits, hash, obs_dim, my_incarnation)?;
//! rx.wait(Duration::from_millis(10))?;
//! rx.drain(|batch| replay.extend(batch))?;
//! ```

mod receive;
mod send;

pub use receive::{check_batch, ReceiverStats, TransitionReceiver};
pub use send::{SenderStats, TransitionSender};

use crate::auth::{self};
use crate::error::PortError;
use crate::payload::{Acks, TransitionBatchHeader, TransitionMeta, MAX_BATCH};
use crate::services::{self, names, Limits};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::Duration;

/// A publisher of transition batches.
pub(crate) type BatchPublisher<S> = Publisher<S, [f32], TransitionBatchHeader>;
/// A subscriber of transition batches.
pub(crate) type BatchSubscriber<S> = Subscriber<S, [f32], TransitionBatchHeader>;

/// The publisher (and its notifier) of transition batches of `obs_dim`-value observations, with
/// the settings every batch publisher of a run uses (an actor's sender, the bridge's relay):
/// static chunks for a full batch, discard-and-retry backpressure, two loans.
pub(crate) fn batch_publisher<S: Service>(
    node: &Node<S>,
    limits: &Limits,
    obs_dim: usize,
) -> Result<(BatchPublisher<S>, Notifier<S>), PortError> {
    let publisher = services::open_transitions(node, limits)?
        .publisher_builder()
        .initial_max_slice_len(2 * MAX_BATCH * obs_dim.max(1))
        .allocation_strategy(AllocationStrategy::Static)
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .max_loaned_samples(2)
        .create()
        .map_err(PortError::publisher(names::TRANSITIONS))?;
    let notifier = services::open_transitions_event(node, limits)?
        .notifier_builder()
        .create()
        .map_err(PortError::notifier(names::TRANSITIONS_EVENT))?;
    Ok((publisher, notifier))
}

/// The subscriber (queue as deep as `limits.transition_queue`) and listener of transition
/// batches, attached to the publishers that already exist so their first batches are not
/// discarded (the learner's receiver, the bridge's tap).
pub(crate) fn batch_subscriber<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<(BatchSubscriber<S>, Listener<S>), PortError> {
    let subscriber = services::open_transitions(node, limits)?
        .subscriber_builder()
        .buffer_size(limits.transition_queue)
        .create()
        .map_err(PortError::subscriber(names::TRANSITIONS))?;
    let listener = services::open_transitions_event(node, limits)?
        .listener_builder()
        .create()
        .map_err(PortError::listener(names::TRANSITIONS_EVENT))?;
    let _ = subscriber.update_connections();
    Ok((subscriber, listener))
}

/// The publisher of receipts (the learner's receiver, the bridge's relay of them).
pub(crate) fn acks_publisher<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<Publisher<S, Acks, ()>, PortError> {
    services::open_acks(node, limits)?
        .publisher_builder()
        .max_loaned_samples(1)
        .create()
        .map_err(PortError::publisher(names::ACKS))
}

/// Spin briefly, then yield, then sleep with growing steps up to 1 ms: cheap when the queue
/// frees quickly, and no busy loop stealing one of two cores when the learner is slow.
#[derive(Debug, Default)]
pub(crate) struct Backoff {
    n: u32,
}

impl Backoff {
    pub(crate) fn wait(&mut self) {
        self.n += 1;
        if self.n <= 16 {
            std::thread::yield_now();
        } else {
            let us = (20u64 << (self.n - 16).min(6)).min(1000);
            std::thread::sleep(Duration::from_micros(us));
        }
    }
}

/// The signed bytes of a batch header (after its MAC), as [`RunKey::sign`] hashes them.
fn auth_body(h: &TransitionBatchHeader) -> &[u8] {
    auth::body(h)
}

fn f32_bytes(v: &[f32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// One validated batch: its header and its two observation blocks.
#[derive(Debug, Clone, Copy)]
pub struct BatchView<'a> {
    /// The batch header (metadata of every transition).
    pub header: &'a TransitionBatchHeader,
    /// `len * obs_dim` observations.
    pub obs: &'a [f32],
    /// `len * obs_dim` successor observations.
    pub next_obs: &'a [f32],
}

impl<'a> BatchView<'a> {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.header.len as usize
    }
    /// Whether the batch is empty (never true for a validated batch).
    pub fn is_empty(&self) -> bool {
        self.header.len == 0
    }
    /// The i-th transition: metadata, observation, successor observation.
    pub fn get(&self, i: usize) -> (&'a TransitionMeta, &'a [f32], &'a [f32]) {
        let d = self.header.obs_dim as usize;
        (
            &self.header.meta[i],
            &self.obs[i * d..(i + 1) * d],
            &self.next_obs[i * d..(i + 1) * d],
        )
    }
}

/// The `batch_seq` after `seq`: wraps from `u64::MAX` to 0 (sender and receiver agree on it).
fn next_batch_seq(seq: u64) -> u64 {
    seq.wrapping_add(1)
}

/// Whether `got` is behind `expected` (modulo 2^64, as [`batch_seq_gap`] reads it): a batch of
/// this sender that was already received, sent again.
fn is_replay(expected: u64, got: u64) -> bool {
    got.wrapping_sub(expected) >= 1 << 63
}

/// Batches missing between the `expected` sequence number and the `got` one, modulo 2^64: a
/// forward jump of less than 2^63 is a gap of that many batches (across the wrap at `u64::MAX`
/// too); anything else is an old or repeated batch, no gap.
fn batch_seq_gap(expected: u64, got: u64) -> u64 {
    let ahead = got.wrapping_sub(expected);
    if ahead < 1 << 63 {
        ahead
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_seq_wraps_at_u64_max_without_a_gap_or_a_panic() {
        // The sender's sequence across the wrap, received in order: no gap anywhere.
        let mut seq = u64::MAX - 2;
        let mut expected = seq;
        for _ in 0..6 {
            assert_eq!(batch_seq_gap(expected, seq), 0, "at {seq}");
            expected = next_batch_seq(seq);
            seq = next_batch_seq(seq);
        }
        assert_eq!(seq, 3);
    }

    #[test]
    fn a_gap_across_the_wrap_counts_the_missing_batches() {
        // Expected MAX - 1, got 1: MAX - 1, MAX and 0 are missing.
        assert_eq!(batch_seq_gap(u64::MAX - 1, 1), 3);
        assert_eq!(batch_seq_gap(5, 9), 4);
        // Old or repeated batches are no gap, on either side of the wrap.
        assert_eq!(batch_seq_gap(9, 5), 0);
        assert_eq!(batch_seq_gap(1, u64::MAX), 0);
        assert_eq!(batch_seq_gap(7, 7), 0);
    }

    #[test]
    fn an_older_batch_seq_is_a_replay_on_either_side_of_the_wrap() {
        assert!(is_replay(9, 5));
        assert!(is_replay(1, u64::MAX));
        assert!(!is_replay(7, 7));
        assert!(!is_replay(u64::MAX, 0));
        assert!(!is_replay(5, 9));
    }
}
