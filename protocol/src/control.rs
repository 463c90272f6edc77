//! Launcher commands, launcher -> every process (lossy, history 1, buffer 8): the kinds of
//! [`Control`] message (re-exported from [`crate::payload::control`], so `control::STOP` is
//! here too), the launcher's [`ControlPublisher`] and the [`ControlSubscriber`] that learner and
//! actors poll once per loop turn.
//!
//! ```text
//! // launcher, when the run should end
//! let mut control = ControlPublisher::new(&node, &limits)?;
//! control.send_stop()?;
//! // learner or actor, once per loop turn
//! let control = ControlSubscriber::new(&node, &limits)?;
//! if control.stop_requested()? { signals::request_stop(); }
//! ```

pub use crate::payload::control::*;

use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, PublishError};
use crate::payload::Control;
use crate::ports::{publisher, send_signed, subscriber, unix_ns};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The launcher's publisher of commands. Numbers its commands 1, 2, ... (receivers act once per
/// sequence number).
#[derive(Debug)]
pub struct ControlPublisher<S: Service> {
    publisher: Publisher<S, Control, ()>,
    seq: u64,
    key: &'static RunKey,
}

impl<S: Service> ControlPublisher<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let publisher = publisher(&services::open_control(node, limits)?, names::CONTROL)?;
        Ok(Self {
            publisher,
            seq: 0,
            key,
        })
    }

    /// Sends a command of `kind` (one of [`crate::payload::control`]) with the next sequence
    /// number, which it returns. Never blocks on subscribers (safe overflow).
    pub fn send(&mut self, kind: u32) -> Result<u64, PublishError> {
        self.seq += 1;
        let c = Control {
            protocol_version: PROTOCOL_VERSION,
            kind,
            seq: self.seq,
            unix_ns: unix_ns(),
            ..Default::default()
        };
        send_signed(&self.publisher, names::CONTROL, self.key, c)?;
        Ok(self.seq)
    }

    /// Sends [`STOP`]: every process finishes its current step, flushes, and exits in order.
    pub fn send_stop(&mut self) -> Result<u64, PublishError> {
        self.send(STOP)
    }
}

/// A learner's or actor's view of the launcher's commands. Commands without the run's MAC are
/// refused and counted ([`auth::refusals`]); so is a replay of a sequence number already seen.
#[derive(Debug)]
pub struct ControlSubscriber<S: Service> {
    subscriber: Subscriber<S, Control, ()>,
    key: &'static RunKey,
    last_seq: std::cell::Cell<u64>,
}

impl<S: Service> ControlSubscriber<S> {
    /// Subscribes to the launcher's commands.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let subscriber = subscriber(&services::open_control(node, limits)?, names::CONTROL)?;
        Ok(Self {
            subscriber,
            key,
            last_seq: std::cell::Cell::new(0),
        })
    }

    /// The next pending authentic command, or `None` when none is pending. Never waits.
    pub fn receive(&self) -> Result<Option<Control>, PollError> {
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(PollError::receive(names::CONTROL))?
        {
            let c = *s;
            drop(s);
            if !auth::accept(self.key, &c, &[]) {
                continue;
            }
            if c.seq <= self.last_seq.get() {
                // A replayed (authentic, old) command: acted on once already.
                auth::count_refusal(auth::Channel::Control);
                continue;
            }
            self.last_seq.set(c.seq);
            return Ok(Some(c));
        }
        Ok(None)
    }

    /// Takes every pending command and returns whether one of them was [`STOP`]. Never waits.
    pub fn stop_requested(&self) -> Result<bool, PollError> {
        let mut stop = false;
        while let Some(c) = self.receive()? {
            stop |= c.kind == STOP;
        }
        Ok(stop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::local::Service as Local;

    #[test]
    fn commands_are_numbered_and_a_stop_is_seen_once() {
        auth::install_test_key();
        let limits = Limits::default();
        let node = crate::create_node::<Local>("nfunit_control", "t").unwrap();
        let sub = ControlSubscriber::new(&node, &limits).unwrap();
        let mut publisher = ControlPublisher::new(&node, &limits).unwrap();
        assert!(!sub.stop_requested().unwrap());
        assert_eq!(publisher.send(0).unwrap(), 1);
        assert_eq!(publisher.send_stop().unwrap(), 2);
        let first = sub.receive().unwrap().unwrap();
        assert_eq!((first.kind, first.seq), (0, 1));
        assert_eq!(first.protocol_version, PROTOCOL_VERSION);
        assert!(sub.stop_requested().unwrap());
        assert!(!sub.stop_requested().unwrap());
    }

    #[test]
    fn a_forged_or_replayed_stop_is_refused_and_counted() {
        auth::install_test_key();
        let limits = Limits::default();
        let node = crate::create_node::<Local>("nfunit_controlf", "t").unwrap();
        let sub = ControlSubscriber::new(&node, &limits).unwrap();
        let mut genuine = ControlPublisher::new(&node, &limits).unwrap();
        genuine.send(0).unwrap();
        assert_eq!(sub.receive().unwrap().map(|c| c.seq), Some(1));
        drop(genuine);
        let raw = publisher(
            &services::open_control(&node, &limits).unwrap(),
            names::CONTROL,
        )
        .unwrap();
        let before = auth::refusals().of(auth::Channel::Control);
        let mut stop = Control {
            protocol_version: PROTOCOL_VERSION,
            kind: STOP,
            seq: 1,
            ..Default::default()
        };
        raw.send_copy(stop).unwrap(); // no MAC
        auth::key().unwrap().sign(&mut stop, &[]);
        raw.send_copy(stop).unwrap(); // authentic, but sequence 1 was seen: a replay
        assert!(!sub.stop_requested().unwrap());
        assert_eq!(auth::refusals().of(auth::Channel::Control), before + 2);
    }
}
