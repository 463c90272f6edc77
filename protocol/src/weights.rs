//! The weights broadcast, learner -> actors (lossy, latest wins, history 1): the learner's
//! [`WeightsPublisher`], an actor's [`WeightsSubscriber`], and [`check_weights`], which an actor
//! runs on every new version before loading it. The MAC covers the header and every parameter,
//! so an intruder can neither forge weights nor put its own parameters under a genuine header.
//!
//! ```text
//! // learner
//! let weights = WeightsPublisher::new(&node, &limits, n_params)?;
//! weights.publish(WeightsHeader { version, layout_hash, ..Default::default() }, &flat)?;
//! weights.tick(); // periodically, for late joiners
//! // actor
//! let weights = WeightsSubscriber::new(&node, &limits)?;
//! if let Some(sample) = weights.latest()? {
//!     check_weights(sample.user_header(), sample.payload().len(), layout_hash, n_params)?;
//! }
//! ```

use crate::auth::{self, RunKey};
use crate::error::{MismatchError, PollError, PortError, ProtocolError, PublishError, ShapeError};
use crate::payload::WeightsHeader;
use crate::ports::unix_ns;
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::time::Duration;

/// The learner's weights publisher (fixed parameter count, static allocation).
#[derive(Debug)]
pub struct WeightsPublisher<S: Service> {
    publisher: Publisher<S, [f32], WeightsHeader>,
    notifier: Notifier<S>,
    n_params: usize,
    key: &'static RunKey,
}

impl<S: Service> WeightsPublisher<S> {
    /// Creates the publisher for `n_params` parameters.
    pub fn new(node: &Node<S>, limits: &Limits, n_params: usize) -> Result<Self, PortError> {
        let key = auth::key()?;
        let publisher = services::open_weights(node, limits)?
            .publisher_builder()
            .initial_max_slice_len(n_params.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(PortError::publisher(names::WEIGHTS))?;
        let notifier = services::open_weights_event(node, limits)?
            .notifier_builder()
            .create()
            .map_err(PortError::notifier(names::WEIGHTS_EVENT))?;
        Ok(Self {
            publisher,
            notifier,
            n_params,
            key,
        })
    }

    /// Publishes `params` with `header` (its `protocol_version`, `n_params`,
    /// `published_unix_ns` and MAC are filled in here). Never blocks on subscribers (safe
    /// overflow).
    pub fn publish(&self, mut header: WeightsHeader, params: &[f32]) -> Result<(), ProtocolError> {
        // Stamped before the copy: latency figures include loan, copy and send.
        header.published_unix_ns = unix_ns();
        header.protocol_version = PROTOCOL_VERSION;
        header.n_params = params.len() as u64;
        self.send_signed(header, params)
    }

    /// Publishes weights another host's learner published (`header` as it wrote it, including
    /// its `published_unix_ns`, so latency figures span both hosts), re-signed with this host's
    /// key. For the bridge (`crate::relay`).
    pub fn relay(&self, header: WeightsHeader, params: &[f32]) -> Result<(), ProtocolError> {
        self.send_signed(header, params)
    }

    /// Signs `header` over `params` with this host's key and sends both (the shared tail of
    /// [`Self::publish`] and [`Self::relay`]).
    fn send_signed(&self, mut header: WeightsHeader, params: &[f32]) -> Result<(), ProtocolError> {
        if params.len() != self.n_params {
            return Err(ShapeError::ParamCount {
                got: params.len(),
                expected: self.n_params,
            }
            .into());
        }
        let mut sample = self
            .publisher
            .loan_slice_uninit(params.len())
            .map_err(PublishError::loan(names::WEIGHTS))?;
        self.key.sign(&mut header, params);
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(params);
        sample.send().map_err(PublishError::send(names::WEIGHTS))?;
        let _ = self.notifier.notify();
        Ok(())
    }

    /// Pushes the history sample (the latest weights) to subscribers that joined since the last
    /// call; call it periodically.
    pub fn tick(&self) {
        let _ = self.publisher.update_connections();
    }
}

/// An actor's (or inspector's) view of the weights broadcast.
#[derive(Debug)]
pub struct WeightsSubscriber<S: Service> {
    subscriber: Subscriber<S, [f32], WeightsHeader>,
    listener: Listener<S>,
    key: &'static RunKey,
}

impl<S: Service> WeightsSubscriber<S> {
    /// Subscribes to the weights broadcast.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let subscriber = services::open_weights(node, limits)?
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(PortError::subscriber(names::WEIGHTS))?;
        let listener = services::open_weights_event(node, limits)?
            .listener_builder()
            .create()
            .map_err(PortError::listener(names::WEIGHTS_EVENT))?;
        Ok(Self {
            subscriber,
            listener,
            key,
        })
    }

    /// Returns the newest weights with the run's MAC if any arrived since the last call, without
    /// waiting; others are refused and counted ([`auth::refusals`]).
    pub fn latest(&self) -> Result<Option<Sample<S, [f32], WeightsHeader>>, PollError> {
        let mut latest = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(PollError::receive(names::WEIGHTS))?
        {
            // The service lets a subscriber borrow two samples: the newest valid one and this.
            if auth::accept(self.key, s.user_header(), s.payload()) {
                latest = Some(s);
            }
        }
        Ok(latest)
    }

    /// Blocks until the learner signals a publication or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), PollError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(PollError::wait(names::WEIGHTS_EVENT))
    }
}

/// Checks received weights against the layout an actor was built for: protocol version, layout
/// hash, parameter count, and the exploration settings (`epsilon` in [0, 1], `apex_alpha`
/// finite and >= 0). The values themselves are checked where they are loaded (non-finite
/// weights are refused by the actor's policy).
pub fn check_weights(
    header: &WeightsHeader,
    n_values: usize,
    layout_hash: u64,
    n_params: usize,
) -> Result<(), MismatchError> {
    if header.protocol_version != PROTOCOL_VERSION {
        return Err(MismatchError::Version {
            peer: "learner (weights)".into(),
            me: "actor",
            theirs: header.protocol_version,
            ours: PROTOCOL_VERSION,
        });
    }
    let mismatch = |what, theirs: String, ours: String| MismatchError::Value {
        what,
        peer: "learner (weights)".into(),
        me: "actor",
        theirs,
        ours,
    };
    if header.layout_hash != layout_hash {
        return Err(mismatch(
            "network layout hash",
            format!("{:016x}", header.layout_hash),
            format!("{layout_hash:016x}"),
        ));
    }
    if header.n_params as usize != n_params || n_values != n_params {
        return Err(mismatch(
            "parameter count",
            format!("{} (payload {n_values})", header.n_params),
            n_params.to_string(),
        ));
    }
    let out_of_range = |what, value: f32, range| MismatchError::OutOfRange {
        what,
        peer: "learner (weights)".into(),
        value: value.to_string(),
        range,
    };
    if !(0.0..=1.0).contains(&header.epsilon) {
        return Err(out_of_range("epsilon", header.epsilon, "in [0, 1]"));
    }
    if !(header.apex_alpha.is_finite() && header.apex_alpha >= 0.0) {
        return Err(out_of_range(
            "apex_alpha",
            header.apex_alpha,
            "finite and >= 0",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_headers_outside_the_run_are_refused_by_name() {
        let ok = WeightsHeader {
            protocol_version: PROTOCOL_VERSION,
            layout_hash: 7,
            n_params: 3,
            epsilon: 0.5,
            ..Default::default()
        };
        check_weights(&ok, 3, 7, 3).unwrap();
        let cases: [(WeightsHeader, usize, &str); 7] = [
            (
                WeightsHeader {
                    protocol_version: 0,
                    ..ok
                },
                3,
                "protocol version",
            ),
            (
                WeightsHeader {
                    layout_hash: 8,
                    ..ok
                },
                3,
                "network layout hash",
            ),
            (WeightsHeader { n_params: 4, ..ok }, 3, "parameter count"),
            (ok, 2, "parameter count"),
            (
                WeightsHeader { epsilon: 1.5, ..ok },
                3,
                "epsilon out of range",
            ),
            (
                WeightsHeader {
                    epsilon: f32::NAN,
                    ..ok
                },
                3,
                "epsilon out of range",
            ),
            (
                WeightsHeader {
                    apex_alpha: f32::INFINITY,
                    ..ok
                },
                3,
                "apex_alpha",
            ),
        ];
        for (h, n, want) in cases {
            let e = check_weights(&h, n, 7, 3).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} should name {want:?}");
        }
    }
}
