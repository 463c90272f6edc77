//! Per-process counters, every process -> inspectors (lossy, latest wins, history 1): each
//! process publishes its [`Counters`] about once a second with a [`CountersPublisher`]; the
//! launcher and `launcher stats` read the latest record of every live process with a
//! [`CountersReader`], which refuses (and counts) records without the run's MAC and replays of
//! an older heartbeat. Tools without the run's secret (`launcher stats`) read them unverified
//! ([`CountersReader::new_unverified`]), for display only.
//!
//! ```text
//! let mut counters = CountersPublisher::new(&node, &limits)?;
//! counters.publish(Counters { role: role::ACTOR, id, env_steps, ..Default::default() })?;
//! let mut reader = CountersReader::new(&node, &limits)?;
//! for c in reader.poll()? { /* one record per (role, id, incarnation) */ }
//! ```

use crate::auth::{self, RunKey};
use crate::error::{PollError, PortError, PublishError};
use crate::payload::Counters;
use crate::ports::{send_signed, subscriber, unix_ns};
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
    key: &'static RunKey,
}

impl<S: Service> CountersPublisher<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        Ok(Self {
            publisher: counters_publisher(node, limits)?,
            heartbeat: 0,
            key,
        })
    }

    /// Publishes `c` (heartbeat, time, protocol version, this process's MAC refusals and the MAC
    /// are filled in here).
    pub fn publish(&mut self, mut c: Counters) -> Result<(), PublishError> {
        self.heartbeat += 1;
        c.heartbeat = self.heartbeat;
        c.unix_ns = unix_ns();
        c.protocol_version = PROTOCOL_VERSION;
        c.mac_refused = auth::refusals().total();
        send_signed(&self.publisher, names::COUNTERS, self.key, c)
    }
}

/// The publisher of counters records (a process's own, the bridge's relay of remote ones).
pub(crate) fn counters_publisher<S: Service>(
    node: &Node<S>,
    limits: &Limits,
) -> Result<Publisher<S, Counters, ()>, PortError> {
    services::open_counters(node, limits)?
        .publisher_builder()
        .max_loaned_samples(1)
        .create()
        .map_err(PortError::publisher(names::COUNTERS))
}

/// Reads the latest [`Counters`] of every process of a run.
#[derive(Debug)]
pub struct CountersReader<S: Service> {
    subscriber: Subscriber<S, Counters, ()>,
    latest: HashMap<(u32, u32, u64), Counters>,
    /// None: unverified (a tool without the run's secret, display only).
    key: Option<&'static RunKey>,
}

impl<S: Service> CountersReader<S> {
    /// Subscribes to the counters service; only records with the run's MAC are kept.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        Self::open(node, limits, Some(auth::key()?))
    }

    /// Subscribes without verifying MACs: for a tool that was not started by the run's launcher
    /// and so has no secret (`launcher stats`). What it reads may be forged: display only, never
    /// a decision.
    pub fn new_unverified(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        Self::open(node, limits, None)
    }

    fn open(
        node: &Node<S>,
        limits: &Limits,
        key: Option<&'static RunKey>,
    ) -> Result<Self, PortError> {
        let subscriber = subscriber(&services::open_counters(node, limits)?, names::COUNTERS)?;
        Ok(Self {
            subscriber,
            latest: HashMap::new(),
            key,
        })
    }

    /// Receives all pending records and returns the latest per (role, id, incarnation), sorted.
    /// A verifying reader refuses (and counts) records without the run's MAC and replays (a
    /// heartbeat not above the last one of the same process).
    pub fn poll(&mut self) -> Result<Vec<Counters>, PollError> {
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(PollError::receive(names::COUNTERS))?
        {
            let c = *s;
            drop(s);
            let k = (c.role, c.id, c.incarnation);
            if let Some(key) = self.key {
                if !auth::accept(key, &c, &[]) {
                    continue;
                }
                if self
                    .latest
                    .get(&k)
                    .is_some_and(|l| c.heartbeat <= l.heartbeat)
                {
                    auth::count_refusal(auth::Channel::Counters);
                    continue;
                }
            }
            self.latest.insert(k, c);
        }
        let mut v: Vec<Counters> = self.latest.values().copied().collect();
        v.sort_by_key(|c| (c.role, c.id, c.incarnation));
        Ok(v)
    }
}
