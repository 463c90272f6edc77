//! Ports for the host-to-host bridge (`bridge/`): it stands in for the processes of the other
//! host, so it reads records as they are (verified under this host's key) and publishes records
//! that other processes made (re-signed with this host's key), keeping their fields.
//!
//! - [`TransitionTap`]: an actor host's bridge reads its actors' batches (no receipts: those
//!   come from the real learner, through the bridge).
//! - [`TransitionRelay`]: the learner host's bridge publishes remote batches into the local
//!   transitions service, with the actors' retry-then-count semantics.
//! - [`AcksTap`] / [`AcksRelay`], [`CountersRelay`]: receipts learner -> actor hosts, counters
//!   actor hosts -> learner host.
//! - Weights, pace and the run announcement reuse [`crate::WeightsPublisher::relay`],
//!   [`crate::PacePublisher`] and [`crate::RunAnnouncer`].

use crate::auth::{self, RunKey};
use crate::counters::counters_publisher;
use crate::error::{PollError, PortError, PublishError};
use crate::payload::{Acks, Counters, TransitionBatchHeader};
use crate::ports::{drain_latest_valid, send_signed, subscriber};
use crate::services::{self, names, Limits};
use crate::transitions::{acks_publisher, batch_publisher, batch_subscriber, Backoff};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// An actor host bridge's view of its actors' transitions: every batch whose MAC verifies under
/// this host's key, as it is.
#[derive(Debug)]
pub struct TransitionTap<S: Service> {
    subscriber: Subscriber<S, [f32], TransitionBatchHeader>,
    listener: Listener<S>,
    key: &'static RunKey,
}

impl<S: Service> TransitionTap<S> {
    /// Subscribes to the transitions service (queue as deep as the learner's).
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let (subscriber, listener) = batch_subscriber(node, limits)?;
        Ok(Self {
            subscriber,
            listener,
            key,
        })
    }

    /// Hands at most `max` pending batches with a valid MAC to `f` (header, obs + next_obs);
    /// refuses (and counts, [`auth::refusals`]) the others. Returns how many were handed over.
    /// Batches left in the queue stay there: backpressure reaches the actors.
    pub fn drain(
        &mut self,
        max: usize,
        mut f: impl FnMut(&TransitionBatchHeader, &[f32]),
    ) -> Result<usize, PollError> {
        let mut n = 0;
        while n < max {
            let Some(sample) = self
                .subscriber
                .receive()
                .map_err(PollError::receive(names::TRANSITIONS))?
            else {
                break;
            };
            let header = *sample.user_header();
            if auth::accept(self.key, &header, sample.payload()) {
                f(&header, sample.payload());
                n += 1;
            }
        }
        Ok(n)
    }

    /// Waits up to `timeout` for an actor's notification.
    pub fn wait(&self, timeout: Duration) -> Result<(), PollError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(PollError::wait(names::TRANSITIONS_EVENT))
    }
}

/// The learner host bridge's publisher of remote actors' batches.
#[derive(Debug)]
pub struct TransitionRelay<S: Service> {
    publisher: Publisher<S, [f32], TransitionBatchHeader>,
    notifier: Notifier<S>,
    key: &'static RunKey,
}

impl<S: Service> TransitionRelay<S> {
    /// Creates the publisher for batches of observations of `obs_dim` values.
    pub fn new(node: &Node<S>, limits: &Limits, obs_dim: usize) -> Result<Self, PortError> {
        let key = auth::key()?;
        let (publisher, notifier) = batch_publisher(node, limits, obs_dim)?;
        Ok(Self {
            publisher,
            notifier,
            key,
        })
    }

    /// Publishes `header` (re-signed under this host's key, its other fields as the remote
    /// actor wrote them) with `payload` (obs then next_obs). Retries a batch that reached no
    /// subscriber until `timeout`, like an actor; returns whether it was delivered.
    pub fn send(
        &self,
        header: &TransitionBatchHeader,
        payload: &[f32],
        timeout: Duration,
    ) -> Result<bool, PublishError> {
        let mut header = *header;
        self.key.sign(&mut header, payload);
        let start = Instant::now();
        let mut backoff = Backoff::default();
        loop {
            let mut sample = match self.publisher.loan_slice_uninit(payload.len()) {
                Ok(s) => s,
                Err(LoanError::OutOfMemory) | Err(LoanError::ExceedsMaxLoans) => {
                    if start.elapsed() >= timeout {
                        return Ok(false);
                    }
                    backoff.wait();
                    continue;
                }
                Err(e) => return Err(PublishError::loan(names::TRANSITIONS)(e)),
            };
            *sample.user_header_mut() = header;
            let sample = sample.write_from_slice(payload);
            match sample.send() {
                Ok(n) if n > 0 => {
                    let _ = self.notifier.notify();
                    return Ok(true);
                }
                Ok(_) | Err(SendError::LoanError(_)) | Err(SendError::UnableToDeliver) => {}
                Err(e) => return Err(PublishError::send(names::TRANSITIONS)(e)),
            }
            if start.elapsed() >= timeout {
                return Ok(false);
            }
            backoff.wait();
        }
    }
}

/// The learner host bridge's view of the learner's receipts.
#[derive(Debug)]
pub struct AcksTap<S: Service> {
    subscriber: Subscriber<S, Acks, ()>,
    key: &'static RunKey,
}

impl<S: Service> AcksTap<S> {
    /// Subscribes to the receipts.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let subscriber = subscriber(&services::open_acks(node, limits)?, names::ACKS)?;
        Ok(Self { subscriber, key })
    }

    /// The newest receipt with a valid MAC since the last call.
    pub fn latest(&self) -> Result<Option<Acks>, PollError> {
        drain_latest_valid(&self.subscriber, names::ACKS, self.key)
    }
}

/// An actor host bridge's publisher of the learner's receipts.
#[derive(Debug)]
pub struct AcksRelay<S: Service> {
    publisher: Publisher<S, Acks, ()>,
    key: &'static RunKey,
}

impl<S: Service> AcksRelay<S> {
    /// Creates the publisher (one of the learner-side publisher slots).
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let publisher = acks_publisher(node, limits)?;
        Ok(Self { publisher, key })
    }

    /// Publishes `acks` as the learner wrote them, re-signed.
    pub fn publish(&self, acks: Acks) -> Result<(), PublishError> {
        send_signed(&self.publisher, names::ACKS, self.key, acks)
    }
}

/// The learner host bridge's publisher of remote processes' counters.
#[derive(Debug)]
pub struct CountersRelay<S: Service> {
    publisher: Publisher<S, Counters, ()>,
    key: &'static RunKey,
}

impl<S: Service> CountersRelay<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let publisher = counters_publisher(node, limits)?;
        Ok(Self { publisher, key })
    }

    /// Publishes a remote process's record as it is (heartbeat, times), re-signed.
    pub fn publish(&self, c: Counters) -> Result<(), PublishError> {
        send_signed(&self.publisher, names::COUNTERS, self.key, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::TransitionMeta;
    use crate::TransitionSender;
    use iceoryx2::service::local::Service as Local;

    /// An actor's batch read by a tap, relayed by a relay, arrives at a learner's receiver with
    /// the actor's fields, and the receiver's receipt can be tapped and relayed back.
    #[test]
    fn a_batch_goes_through_tap_and_relay_with_its_fields() {
        auth::install_test_key();
        let limits = Limits::default();
        // "Actor host" and "learner host" as two prefixes of this process.
        let a = crate::create_node::<Local>("nfunit_relay_a", "t").unwrap();
        let l = crate::create_node::<Local>("nfunit_relay_l", "t").unwrap();
        let mut tap = TransitionTap::new(&a, &limits).unwrap();
        let mut tx =
            TransitionSender::new(&a, &limits, 3, 11, 99, 2, 2, Duration::from_millis(200))
                .unwrap();
        let mut rx = crate::TransitionReceiver::new(&l, &limits, 99, 2, 0).unwrap();
        let relay = TransitionRelay::new(&l, &limits, 2).unwrap();
        let meta = TransitionMeta {
            seq: 1,
            action: 4,
            reward: 0.5,
            ..Default::default()
        };
        tx.push(meta, &[1.0, 2.0], &[3.0, 4.0]).unwrap();
        tx.push(meta, &[5.0, 6.0], &[7.0, 8.0]).unwrap();
        let mut got = Vec::new();
        assert_eq!(tap.drain(8, |h, p| got.push((*h, p.to_vec()))).unwrap(), 1);
        let (h, p) = &got[0];
        assert_eq!((h.actor_id, h.incarnation, h.len), (3, 11, 2));
        assert_eq!(p, &[1.0, 2.0, 5.0, 6.0, 3.0, 4.0, 7.0, 8.0]);
        assert!(relay.send(h, p, Duration::from_millis(200)).unwrap());
        let mut seen = Vec::new();
        rx.drain(|b| seen.push((b.header.actor_id, b.len(), b.get(1).1.to_vec())))
            .unwrap();
        assert_eq!(seen, vec![(3, 2, vec![5.0, 6.0])]);
        // A forged batch (wrong key) is refused by the tap and counted.
        let before = auth::refusals().of(auth::Channel::Transitions);
        let raw = services::open_transitions(&a, &limits)
            .unwrap()
            .publisher_builder()
            .initial_max_slice_len(8)
            .create()
            .unwrap();
        let mut forged = *h;
        RunKey::from_bytes([9; 32]).sign(&mut forged, p);
        let s = raw.loan_slice_uninit(p.len()).unwrap();
        let mut s = s.write_from_slice(p);
        *s.user_header_mut() = forged;
        s.send().unwrap();
        assert_eq!(
            tap.drain(8, |_, _| panic!("forgery handed over")).unwrap(),
            0
        );
        assert_eq!(auth::refusals().of(auth::Channel::Transitions), before + 1);
    }
}
