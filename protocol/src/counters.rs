//! Per-process counters, every process -> inspectors (lossy, latest wins, history 1): each
//! process publishes its [`Counters`] about once a second with a [`CountersPublisher`]; the
//! launcher and `launcher stats` read the latest record of every live process with a
//! [`CountersReader`].
//!
//! ```text
//! let mut counters = CountersPublisher::new(&node, &limits)?;
//! counters.publish(Counters { role: role::ACTOR, id, env_steps, ..Default::default() })?;
//! let mut reader = CountersReader::new(&node, &limits)?;
//! for c in reader.poll()? { /* one record per (role, id, incarnation) */ }
//! ```

use crate::error::{PollError, PortError, PublishError};
use crate::payload::Counters;
use crate::ports::{subscriber, unix_ns};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::collections::HashMap;

/// Publishes one process's [`Counters`] (latest wins).
#[derive(Debug)]
pub struct CountersPublisher<S: Service> {
    publisher: Publisher<S, Counters, ()>,
    heartbeat: u64,
}

impl<S: Service> CountersPublisher<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let publisher = services::open_counters(node, limits)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(PortError::publisher(names::COUNTERS))?;
        Ok(Self {
            publisher,
            heartbeat: 0,
        })
    }

    /// Publishes `c` (heartbeat, time and protocol version are filled in here).
    pub fn publish(&mut self, mut c: Counters) -> Result<(), PublishError> {
        self.heartbeat += 1;
        c.heartbeat = self.heartbeat;
        c.unix_ns = unix_ns();
        c.protocol_version = PROTOCOL_VERSION;
        self.publisher
            .send_copy(c)
            .map(|_| ())
            .map_err(PublishError::send(names::COUNTERS))
    }
}

/// Reads the latest [`Counters`] of every process of a run.
#[derive(Debug)]
pub struct CountersReader<S: Service> {
    subscriber: Subscriber<S, Counters, ()>,
    latest: HashMap<(u32, u32, u64), Counters>,
}

impl<S: Service> CountersReader<S> {
    /// Subscribes to the counters service.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let subscriber = subscriber(&services::open_counters(node, limits)?, names::COUNTERS)?;
        Ok(Self {
            subscriber,
            latest: HashMap::new(),
        })
    }

    /// Receives all pending records and returns the latest per (role, id, incarnation), sorted.
    pub fn poll(&mut self) -> Result<Vec<Counters>, PollError> {
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(PollError::receive(names::COUNTERS))?
        {
            let c = *s;
            self.latest.insert((c.role, c.id, c.incarnation), c);
        }
        let mut v: Vec<Counters> = self.latest.values().copied().collect();
        v.sort_by_key(|c| (c.role, c.id, c.incarnation));
        Ok(v)
    }
}
