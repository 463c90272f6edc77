//! The pacing signal, learner -> actors (lossy, latest wins, history 1): the learner publishes
//! how many env steps it has received and how many it wants at most ([`Pace`]); an actor pauses
//! (after flushing) while the first reaches the second, so the configured replay ratio holds.
//!
//! ```text
//! // learner, whenever the allowance changes and every ~20 ms
//! let pace = PacePublisher::new(&node, &limits)?;
//! pace.publish(Pace { env_steps_received, env_steps_allowed, ..Default::default() })?;
//! // actor, once per loop turn
//! let pace = PaceSubscriber::new(&node, &limits)?;
//! if let Some(p) = pace.latest()? { level = p; }
//! if level.env_steps_received >= level.env_steps_allowed { /* flush and wait */ }
//! ```

use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, PublishError};
use crate::payload::Pace;
use crate::ports::{drain_latest_valid, publisher, send_signed, subscriber, unix_ns};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The learner's publisher of the pacing signal.
#[derive(Debug)]
pub struct PacePublisher<S: Service> {
    publisher: Publisher<S, Pace, ()>,
    key: &'static RunKey,
}

impl<S: Service> PacePublisher<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let publisher = publisher(&services::open_pace(node, limits)?, names::PACE)?;
        Ok(Self { publisher, key })
    }

    /// Publishes `pace` (its `protocol_version`, `unix_ns` and MAC are filled in here). Never
    /// blocks on subscribers (safe overflow).
    pub fn publish(&self, mut pace: Pace) -> Result<(), PublishError> {
        pace.protocol_version = PROTOCOL_VERSION;
        pace.unix_ns = unix_ns();
        send_signed(&self.publisher, names::PACE, self.key, pace)
    }
}

/// An actor's view of the pacing signal.
#[derive(Debug)]
pub struct PaceSubscriber<S: Service> {
    subscriber: Subscriber<S, Pace, ()>,
    key: &'static RunKey,
}

impl<S: Service> PaceSubscriber<S> {
    /// Subscribes to the pacing signal.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let subscriber = subscriber(&services::open_pace(node, limits)?, names::PACE)?;
        Ok(Self { subscriber, key })
    }

    /// The newest signal published since the last call, or `None` when nothing new arrived
    /// (the previous level still holds). Signals without the run's MAC are refused and counted
    /// ([`auth::refusals`]). Never waits.
    pub fn latest(&self) -> Result<Option<Pace>, PollError> {
        drain_latest_valid(&self.subscriber, names::PACE, self.key)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::local::Service as Local;

    #[test]
    fn the_newest_signal_wins_and_is_stamped() {
        auth::install_test_key();
        let limits = Limits::default();
        let node = crate::create_node::<Local>("nfunit_pace", "t").unwrap();
        let sub = PaceSubscriber::new(&node, &limits).unwrap();
        let publisher = PacePublisher::new(&node, &limits).unwrap();
        assert_eq!(sub.latest().unwrap(), None);
        for allowed in [10, 20] {
            publisher
                .publish(Pace {
                    env_steps_received: 5,
                    env_steps_allowed: allowed,
                    ..Default::default()
                })
                .unwrap();
        }
        let p = sub.latest().unwrap().unwrap();
        assert_eq!((p.env_steps_received, p.env_steps_allowed), (5, 20));
        assert_eq!(p.protocol_version, PROTOCOL_VERSION);
        assert!(p.unix_ns > 0);
        assert_eq!(sub.latest().unwrap(), None);
    }

    #[test]
    fn a_forged_signal_is_refused_and_counted() {
        auth::install_test_key();
        let limits = Limits::default();
        let node = crate::create_node::<Local>("nfunit_pacef", "t").unwrap();
        let sub = PaceSubscriber::new(&node, &limits).unwrap();
        let raw = publisher(&services::open_pace(&node, &limits).unwrap(), names::PACE).unwrap();
        let before = auth::refusals().of(auth::Channel::Pace);
        let forged = Pace {
            protocol_version: PROTOCOL_VERSION,
            env_steps_received: 10,
            env_steps_allowed: 0,
            ..Default::default()
        };
        // Buffer 1, latest wins: each forgery is read before the next replaces it.
        raw.send_copy(forged).unwrap();
        assert_eq!(sub.latest().unwrap(), None, "no MAC");
        let mut wrong = forged;
        RunKey::from_bytes([1; 32]).sign(&mut wrong, &[]);
        raw.send_copy(wrong).unwrap();
        assert_eq!(sub.latest().unwrap(), None, "another key's MAC");
        assert_eq!(auth::refusals().of(auth::Channel::Pace), before + 2);
    }
}
