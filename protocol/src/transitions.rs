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

use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, ProtocolError, PublishError, ShapeError};
use crate::payload::{AckEntry, Acks, TransitionBatchHeader, TransitionMeta, MAX_ACKS, MAX_BATCH};
use crate::ports::{drain_latest_valid, send_signed, subscriber};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Counters of a [`TransitionSender`]. Invariant: `produced == delivered + dropped + pending`.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SenderStats {
    /// Transitions handed to [`TransitionSender::push`].
    pub produced: u64,
    /// Transitions placed in the learner's queue.
    pub delivered: u64,
    /// Transitions given up after `send_timeout` (no subscriber had room), counted, never silent.
    pub dropped: u64,
    /// Batches delivered.
    pub batches: u64,
    /// Batches dropped.
    pub dropped_batches: u64,
    /// Send attempts that found the queue full (backpressure events).
    pub retries: u64,
    /// Time spent inside flush (copy, send, retries), ns.
    pub transport_ns: u64,
    /// Delivered transitions the learner had not acknowledged when [`TransitionSender::finish`]
    /// gave up waiting (possibly lost with the queue); part of `delivered`.
    pub unacknowledged: u64,
    /// Delivered transitions that a learner incarnation never acknowledged before it was
    /// replaced (it crashed or was restarted with their batches in its queue): lost with it,
    /// counted here, part of `delivered`. So `delivered = acknowledged + lost + in flight`.
    pub lost: u64,
    /// Delivered transitions acknowledged by any learner incarnation (as of the latest
    /// receipts; exact after [`TransitionSender::finish`]).
    pub acknowledged: u64,
    /// The part of `acknowledged` that the current learner incarnation acknowledged.
    pub acknowledged_by_current: u64,
}

/// Sends transitions in batches of up to [`MAX_BATCH`] and accounts for every one of them.
///
/// A batch that reaches no subscriber (the learner's queue is full, or the learner's subscriber
/// has not attached this publisher yet) is retried with a short backoff until `send_timeout`;
/// only then is it counted as dropped. This gives lossless delivery with bounded backpressure:
/// a slow learner slows the actors down, a dead one cannot hang them.
#[derive(Debug)]
pub struct TransitionSender<S: Service> {
    publisher: Publisher<S, [f32], TransitionBatchHeader>,
    notifier: Notifier<S>,
    header: TransitionBatchHeader,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    obs_dim: usize,
    batch_len: usize,
    send_timeout: Duration,
    stats: SenderStats,
    acks: Subscriber<S, Acks, ()>,
    /// Transitions delivered to the current learner incarnation (`header.learner_incarnation`).
    delivered_current: u64,
    /// The current learner's latest receipt for this sender.
    acked_current: u64,
    /// What earlier learner incarnations acknowledged.
    acked_before: u64,
    key: &'static RunKey,
}

impl<S: Service> TransitionSender<S> {
    /// Creates the publisher for actor `actor_id`. `batch_len` transitions (1..=MAX_BATCH) make
    /// one message.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        node: &Node<S>,
        limits: &Limits,
        actor_id: u32,
        incarnation: u64,
        config_hash: u64,
        obs_dim: usize,
        batch_len: usize,
        send_timeout: Duration,
    ) -> Result<Self, ProtocolError> {
        if batch_len == 0 || batch_len > MAX_BATCH {
            return Err(ShapeError::BatchLen {
                len: batch_len,
                max: MAX_BATCH,
            }
            .into());
        }
        if obs_dim == 0 {
            return Err(ShapeError::ZeroObsDim.into());
        }
        let key = auth::key().map_err(PortError::from)?;
        let (publisher, notifier) = batch_publisher(node, limits, obs_dim)?;
        let acks = subscriber(&services::open_acks(node, limits)?, names::ACKS)?;
        let header = TransitionBatchHeader {
            protocol_version: PROTOCOL_VERSION,
            actor_id,
            config_hash,
            incarnation,
            obs_dim: obs_dim as u32,
            ..Default::default()
        };
        Ok(Self {
            publisher,
            notifier,
            header,
            obs: Vec::with_capacity(MAX_BATCH * obs_dim),
            next_obs: Vec::with_capacity(MAX_BATCH * obs_dim),
            obs_dim,
            batch_len,
            send_timeout,
            stats: SenderStats::default(),
            acks,
            delivered_current: 0,
            acked_current: 0,
            acked_before: 0,
            key,
        })
    }

    /// Addresses every later batch to learner incarnation `learner_incarnation` (from its
    /// [`crate::RunInfo`]). Call once after joining, and again when a restarted learner
    /// announces itself: what the previous learner was delivered but never acknowledged is
    /// counted in [`SenderStats::lost`]; the return value is that amount.
    pub fn address_learner(&mut self, learner_incarnation: u64) -> Result<u64, PollError> {
        if learner_incarnation == self.header.learner_incarnation {
            return Ok(0);
        }
        self.acknowledged()?;
        let lost = self.delivered_current.saturating_sub(self.acked_current);
        self.stats.lost += lost;
        self.acked_before += self.acked_current;
        self.delivered_current = 0;
        self.acked_current = 0;
        self.header.learner_incarnation = learner_incarnation;
        Ok(lost)
    }

    /// The learner incarnation batches are addressed to (0 before [`Self::address_learner`]).
    pub fn learner_incarnation(&self) -> u64 {
        self.header.learner_incarnation
    }

    /// Reads the newest receipts and returns how many of this sender's transitions the current
    /// learner incarnation has acknowledged. Receipts of other learner incarnations are ignored.
    pub fn acknowledged(&mut self) -> Result<u64, PollError> {
        let (id, inc) = (self.header.actor_id, self.header.incarnation);
        let learner = self.header.learner_incarnation;
        let latest = drain_latest_valid(&self.acks, names::ACKS, self.key)?.map(|a| {
            (a.learner_incarnation == learner).then(|| {
                a.entries[..(a.len as usize).min(MAX_ACKS)]
                    .iter()
                    .find(|e| e.actor_id == id && e.incarnation == inc)
                    .map(|e| e.transitions)
                    .unwrap_or(0)
            })
        });
        if let Some(Some(n)) = latest {
            self.acked_current = self.acked_current.max(n);
        }
        self.stats.acknowledged = self.acked_before + self.acked_current;
        self.stats.acknowledged_by_current = self.acked_current;
        Ok(self.acked_current)
    }

    /// Flushes, then waits up to `timeout` until the learner has acknowledged every delivered
    /// transition. Call before a clean exit. What stays unacknowledged is reported in
    /// [`SenderStats::unacknowledged`].
    pub fn finish(&mut self, timeout: Duration) -> Result<SenderStats, ProtocolError> {
        self.flush()?;
        let start = Instant::now();
        loop {
            let acked = self.acknowledged()?;
            if acked >= self.delivered_current || start.elapsed() >= timeout {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.stats.unacknowledged = self.delivered_current.saturating_sub(self.acked_current);
        Ok(self.stats)
    }

    /// Current counters.
    pub fn stats(&self) -> SenderStats {
        self.stats
    }

    /// Puts another protocol version into every batch header. Only for tests of the learner's
    /// refusal path; a real actor never calls it.
    #[doc(hidden)]
    pub fn override_protocol_version(&mut self, version: u32) {
        self.header.protocol_version = version;
    }

    /// Transitions buffered but not yet flushed.
    pub fn pending(&self) -> usize {
        self.header.len as usize
    }

    /// Adds one transition; flushes when the batch is full.
    pub fn push(
        &mut self,
        meta: TransitionMeta,
        obs: &[f32],
        next_obs: &[f32],
    ) -> Result<(), ProtocolError> {
        if obs.len() != self.obs_dim || next_obs.len() != self.obs_dim {
            return Err(ShapeError::ObsLen {
                obs: obs.len(),
                next_obs: next_obs.len(),
                obs_dim: self.obs_dim,
            }
            .into());
        }
        let i = self.header.len as usize;
        self.header.meta[i] = meta;
        self.header.len += 1;
        self.obs.extend_from_slice(obs);
        self.next_obs.extend_from_slice(next_obs);
        self.stats.produced += 1;
        if self.header.len as usize >= self.batch_len {
            self.flush()?;
        }
        Ok(())
    }

    /// Sends the pending batch (if any). Returns whether it was delivered (`true` also when
    /// nothing was pending).
    pub fn flush(&mut self) -> Result<bool, PublishError> {
        let len = self.header.len as usize;
        if len == 0 {
            return Ok(true);
        }
        let start = Instant::now();
        // Signed once per batch, from the local copies (retries resend the same bytes).
        let n = len * self.obs_dim;
        self.header.mac = self.key.mac(
            auth::Channel::Transitions,
            &[
                auth_body(&self.header),
                f32_bytes(&self.obs[..n]),
                f32_bytes(&self.next_obs[..n]),
            ],
        );
        let mut backoff = Backoff::default();
        let delivered = loop {
            match self.try_send() {
                Ok(n) if n > 0 => break true,
                Ok(_) | Err(SendOutcome::Full) => {}
                Err(SendOutcome::Fatal(e)) => return Err(e),
            }
            if start.elapsed() >= self.send_timeout {
                break false;
            }
            self.stats.retries += 1;
            backoff.wait();
        };
        if delivered {
            self.stats.delivered += len as u64;
            self.delivered_current += len as u64;
            self.stats.batches += 1;
            // A lost wake-up only delays the learner until its wait times out.
            let _ = self.notifier.notify();
        } else {
            self.stats.dropped += len as u64;
            self.stats.dropped_batches += 1;
        }
        self.header.batch_seq = next_batch_seq(self.header.batch_seq);
        self.header.len = 0;
        self.obs.clear();
        self.next_obs.clear();
        self.stats.transport_ns += start.elapsed().as_nanos() as u64;
        Ok(delivered)
    }

    fn try_send(&mut self) -> Result<usize, SendOutcome> {
        let len = self.header.len as usize;
        let n = len * self.obs_dim;
        let mut sample = match self.publisher.loan_slice_uninit(2 * n) {
            Ok(s) => s,
            // All chunks are in flight (the learner holds them): that is backpressure too.
            Err(LoanError::OutOfMemory) | Err(LoanError::ExceedsMaxLoans) => {
                return Err(SendOutcome::Full)
            }
            Err(e) => {
                return Err(SendOutcome::Fatal(PublishError::loan(names::TRANSITIONS)(
                    e,
                )))
            }
        };
        *sample.user_header_mut() = self.header;
        let payload = sample.payload_mut();
        for (dst, src) in payload[..n].iter_mut().zip(&self.obs) {
            dst.write(*src);
        }
        for (dst, src) in payload[n..].iter_mut().zip(&self.next_obs) {
            dst.write(*src);
        }
        // SAFETY: all 2n elements were written just above.
        let sample = unsafe { sample.assume_init() };
        match sample.send() {
            Ok(n) => Ok(n),
            Err(SendError::LoanError(_)) | Err(SendError::UnableToDeliver) => {
                Err(SendOutcome::Full)
            }
            Err(e) => Err(SendOutcome::Fatal(PublishError::send(names::TRANSITIONS)(
                e,
            ))),
        }
    }
}

enum SendOutcome {
    Full,
    Fatal(PublishError),
}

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
    // SAFETY: TransitionBatchHeader is repr(C) without padding and starts with its MAC (the
    // layout tests of payload.rs and auth.rs).
    unsafe {
        std::slice::from_raw_parts(
            (h as *const TransitionBatchHeader as *const u8).add(auth::MAC_LEN),
            std::mem::size_of::<TransitionBatchHeader>() - auth::MAC_LEN,
        )
    }
}

fn f32_bytes(v: &[f32]) -> &[u8] {
    // SAFETY: f32 values are plain bytes; same length in bytes.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, std::mem::size_of_val(v)) }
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
        let who = format!("actor {} (incarnation {})", h.actor_id, h.incarnation);
        if h.protocol_version != PROTOCOL_VERSION {
            return Err(format!(
                "refused batch from {who}: protocol version mismatch: actor has {}, learner has {}",
                h.protocol_version, PROTOCOL_VERSION
            ));
        }
        if h.config_hash != self.config_hash {
            return Err(format!(
                "refused batch from {who}: config hash mismatch: actor has {:016x}, learner has {:016x}",
                h.config_hash, self.config_hash
            ));
        }
        if h.obs_dim != self.obs_dim {
            return Err(format!(
                "refused batch from {who}: observation size mismatch: actor has {}, learner has {}",
                h.obs_dim, self.obs_dim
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
