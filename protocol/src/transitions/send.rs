//! The actor's side: [`TransitionSender`] batches transitions into loaned shared-memory
//! samples, signs them, sends with bounded backpressure (a full queue is retried, then counted as
//! dropped), and at the end waits for the learner's receipt of everything it delivered.

use super::{auth_body, batch_publisher, f32_bytes, next_batch_seq, Backoff};
use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, ProtocolError, PublishError, ShapeError};
use crate::payload::{Acks, TransitionBatchHeader, TransitionMeta, MAX_ACKS, MAX_BATCH};
use crate::ports::{drain_latest_valid, subscriber};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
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

pub(super) enum SendOutcome {
    Full,
    Fatal(PublishError),
}
