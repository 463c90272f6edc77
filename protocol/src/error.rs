//! The typed errors of the protocol crate: one enum per operation that fails in its own ways
//! (naming a run, creating a node, opening a service, creating a port, publishing, receiving,
//! joining, comparing with a peer, shaping a message), plus [`ProtocolError`] for calls that can
//! fail in more than one of them.
//!
//! Every message names the offending value (service, prefix, node, peer). An iceoryx2 cause is
//! kept as the typed `#[source]` and is never repeated in the message, so `{:#}` (anyhow) prints
//! each cause once.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::service::ServiceRemoveError;
use thiserror::Error;

pub use crate::auth::AuthError;

/// The run prefix is not usable as an iceoryx2 file-name prefix.
#[derive(Debug, Error)]
#[error("invalid run prefix {prefix:?}: {reason}")]
#[non_exhaustive]
pub struct PrefixError {
    /// The prefix given.
    pub prefix: String,
    /// Why it was rejected.
    pub reason: &'static str,
    /// iceoryx2's refusal, when iceoryx2 (not navfleet's own check) rejected it.
    #[source]
    pub source: Option<SemanticStringError>,
}

/// The per-user iceoryx2 root directory (`crate::root`) is unusable.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RootError {
    /// Creating or inspecting it failed.
    #[error("{action} the iceoryx2 root directory {}", path.display())]
    Io {
        /// The root.
        path: std::path::PathBuf,
        /// What was being done ("creating", "inspecting", ...).
        action: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// It exists but another user could steer it.
    #[error("refusing the iceoryx2 root directory {}: {reason}; remove it or fix its owner and mode (it must be this user's, mode 0700)", path.display())]
    Unsafe {
        /// The root.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

/// Creating the iceoryx2 node of a process failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum NodeError {
    /// The run prefix is invalid.
    #[error(transparent)]
    Prefix(#[from] PrefixError),
    /// The per-user iceoryx2 root is unusable.
    #[error(transparent)]
    Root(#[from] RootError),
    /// The node name is not a valid iceoryx2 node name.
    #[error("invalid iceoryx2 node name {name:?}")]
    Name {
        /// The name given.
        name: String,
        /// iceoryx2's refusal.
        #[source]
        source: SemanticStringError,
    },
    /// iceoryx2 could not create the node.
    #[error("creating iceoryx2 node {name:?} for run prefix {prefix:?}")]
    Create {
        /// Node name.
        name: String,
        /// Run prefix.
        prefix: String,
        /// iceoryx2's failure.
        #[source]
        source: NodeCreationFailure,
    },
}

/// Opening (or creating) a service failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum OpenError {
    /// The service name is not a valid iceoryx2 service name.
    #[error("invalid service name {service:?}")]
    Name {
        /// Service name.
        service: &'static str,
        /// iceoryx2's refusal.
        #[source]
        source: ServiceNameError,
    },
    /// The publish-subscribe service could not be opened or created (for example because a
    /// process of the run created it with other settings, or its limits are exhausted).
    #[error("opening service {service:?}")]
    PublishSubscribe {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("opening event service {service:?}")]
    Event {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// The service was left half-created by a process that died while creating it, and its
    /// remains could not be removed.
    #[error("removing the half-created remains of service {service:?}")]
    RemoveOrphan {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: ServiceRemoveError,
    },
    /// The lock that one recoverer of a half-created service holds could not be taken.
    #[error("taking the recovery lock {} of service {service:?}", path.display())]
    RecoveryLock {
        /// Service name.
        service: &'static str,
        /// The lock file.
        path: std::path::PathBuf,
        /// The failure.
        #[source]
        source: std::io::Error,
    },
    /// The unfinished static config file of a half-created service could not be removed.
    #[error("removing the unfinished static config {} of service {service:?}", path.display())]
    RemoveOrphanFile {
        /// Service name.
        service: &'static str,
        /// The file.
        path: std::path::PathBuf,
        /// The failure.
        #[source]
        source: std::io::Error,
    },
}

impl OpenError {
    /// Whether iceoryx2's `open_or_create` gave up because the service stayed half-created
    /// for its whole creation timeout. Its loop retries every transient state (does not exist,
    /// hangs in creation, already exists, being created, marked for destruction) until that
    /// timeout and then reports the oldest error it kept, so any of them means "stuck".
    pub fn stuck_in_creation(&self) -> bool {
        use iceoryx2::service::builder::event::{EventCreateError, EventOpenError};
        use iceoryx2::service::builder::publish_subscribe::{
            PublishSubscribeCreateError as PC, PublishSubscribeOpenError as PO,
        };
        match self {
            Self::PublishSubscribe { source, .. } => matches!(
                source,
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PO::HangsInCreation | PO::DoesNotExist | PO::IsMarkedForDestruction
                ) | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                    PC::HangsInCreation | PC::AlreadyExists | PC::IsBeingCreatedByAnotherInstance
                )
            ),
            Self::Event { source, .. } => matches!(
                source,
                EventOpenOrCreateError::EventOpenError(
                    EventOpenError::HangsInCreation
                        | EventOpenError::DoesNotExist
                        | EventOpenError::IsMarkedForDestruction
                ) | EventOpenOrCreateError::EventCreateError(
                    EventCreateError::AlreadyExists
                        | EventCreateError::IsBeingCreatedByAnotherInstance
                )
            ),
            _ => false,
        }
    }
}

/// Creating a port (publisher, subscriber, notifier, listener) failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PortError {
    /// The process has no run secret to sign or verify with.
    #[error(transparent)]
    Auth(#[from] AuthError),
    /// The port's service could not be opened.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Creating a publisher failed.
    #[error("creating a publisher on service {service:?}")]
    Publisher {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: PublisherCreateError,
    },
    /// Creating a subscriber failed.
    #[error("creating a subscriber on service {service:?}")]
    Subscriber {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: SubscriberCreateError,
    },
    /// Creating a notifier failed.
    #[error("creating a notifier on event service {service:?}")]
    Notifier {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: NotifierCreateError,
    },
    /// Creating a listener failed.
    #[error("creating a listener on event service {service:?}")]
    Listener {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: ListenerCreateError,
    },
}

impl PortError {
    pub(crate) fn publisher(service: &'static str) -> impl FnOnce(PublisherCreateError) -> Self {
        move |source| Self::Publisher { service, source }
    }
    pub(crate) fn subscriber(service: &'static str) -> impl FnOnce(SubscriberCreateError) -> Self {
        move |source| Self::Subscriber { service, source }
    }
    pub(crate) fn notifier(service: &'static str) -> impl FnOnce(NotifierCreateError) -> Self {
        move |source| Self::Notifier { service, source }
    }
    pub(crate) fn listener(service: &'static str) -> impl FnOnce(ListenerCreateError) -> Self {
        move |source| Self::Listener { service, source }
    }
}

/// Publishing a message failed at the iceoryx2 level (not backpressure, which the ports handle).
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PublishError {
    /// No sample could be loaned from the publisher.
    #[error("loaning a sample on service {service:?}")]
    Loan {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: LoanError,
    },
    /// The sample could not be sent.
    #[error("sending on service {service:?}")]
    Send {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: SendError,
    },
}

impl PublishError {
    pub(crate) fn loan(service: &'static str) -> impl FnOnce(LoanError) -> Self {
        move |source| Self::Loan { service, source }
    }
    pub(crate) fn send(service: &'static str) -> impl FnOnce(SendError) -> Self {
        move |source| Self::Send { service, source }
    }
}

/// Receiving from a subscriber or waiting on a listener failed at the iceoryx2 level.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PollError {
    /// Receiving a sample failed.
    #[error("receiving on service {service:?}")]
    Receive {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: ReceiveError,
    },
    /// Waiting for an event failed.
    #[error("waiting on event service {service:?}")]
    Wait {
        /// Service name.
        service: &'static str,
        /// iceoryx2's failure.
        #[source]
        source: ListenerWaitError,
    },
}

impl PollError {
    pub(crate) fn receive(service: &'static str) -> impl FnOnce(ReceiveError) -> Self {
        move |source| Self::Receive { service, source }
    }
    pub(crate) fn wait(service: &'static str) -> impl FnOnce(ListenerWaitError) -> Self {
        move |source| Self::Wait { service, source }
    }
}

/// A peer's announcement (or weights) does not fit this process.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MismatchError {
    /// The peer runs another protocol version.
    #[error("protocol version mismatch: {peer} has {theirs}, this {me} has {ours}")]
    Version {
        /// Who the peer is ("learner (pid 12)", ...).
        peer: String,
        /// What this process is.
        me: &'static str,
        /// The peer's version.
        theirs: u32,
        /// This process's version.
        ours: u32,
    },
    /// The peer runs with another configuration (or observation/action shape, network layout).
    #[error("{what} mismatch: {peer} has {theirs}, this {me} has {ours}")]
    Value {
        /// Which value differs ("config hash", "observation size", ...).
        what: &'static str,
        /// Who the peer is.
        peer: String,
        /// What this process is.
        me: &'static str,
        /// The peer's value.
        theirs: String,
        /// This process's value.
        ours: String,
    },
    /// The peer sent a value outside the range this process accepts.
    #[error("{what} out of range: {peer} sent {value}, must be {range}")]
    OutOfRange {
        /// Which value ("epsilon", ...).
        what: &'static str,
        /// Who the peer is.
        peer: String,
        /// The value sent.
        value: String,
        /// The accepted range.
        range: &'static str,
    },
}

/// Waiting for the learner's run announcement failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum JoinError {
    /// The run-info subscriber could not be created.
    #[error(transparent)]
    Port(#[from] PortError),
    /// Receiving the announcement failed.
    #[error(transparent)]
    Poll(#[from] PollError),
    /// The learner did not announce the run in time.
    #[error("no learner announced run prefix {prefix:?} within {waited_ms} ms")]
    NoLearner {
        /// The run prefix.
        prefix: String,
        /// How long we waited.
        waited_ms: u64,
    },
    /// Announcements arrived, but none carried a MAC made with this process's secret.
    #[error("run prefix {prefix:?}: refused {refused} run announcement(s) in {waited_ms} ms: bad MAC (this process does not hold the run's secret, or the announcer does not)")]
    Unauthenticated {
        /// The run prefix.
        prefix: String,
        /// Announcements refused.
        refused: u64,
        /// How long we waited.
        waited_ms: u64,
    },
}

/// A message handed to a port does not have the shape the port was created for.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ShapeError {
    /// A transition sender's batch length is out of range.
    #[error("invalid transition batch: batch length {len} must be in 1..={max}")]
    BatchLen {
        /// The length asked for.
        len: usize,
        /// The largest allowed ([`crate::MAX_BATCH`]).
        max: usize,
    },
    /// A transition sender was asked for observations of size 0.
    #[error("invalid transition batch: observation size 0 is not allowed")]
    ZeroObsDim,
    /// A transition's observations do not have the run's observation size.
    #[error("invalid transition batch: observation lengths {obs} and {next_obs} differ from the run's observation size {obs_dim}")]
    ObsLen {
        /// Length of the observation.
        obs: usize,
        /// Length of the successor observation.
        next_obs: usize,
        /// The run's observation size.
        obs_dim: usize,
    },
    /// Weights handed to the publisher have another parameter count than it was created for.
    #[error("invalid weights: {got} parameters, the publisher was created for {expected}")]
    ParamCount {
        /// Parameters given.
        got: usize,
        /// Parameters the publisher was created for.
        expected: usize,
    },
}

/// Any failure of the protocol crate, for calls that can fail in more than one way.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// See [`PrefixError`].
    #[error(transparent)]
    Prefix(#[from] PrefixError),
    /// See [`NodeError`].
    #[error(transparent)]
    Node(#[from] NodeError),
    /// See [`OpenError`].
    #[error(transparent)]
    Open(#[from] OpenError),
    /// See [`PortError`].
    #[error(transparent)]
    Port(#[from] PortError),
    /// See [`PublishError`].
    #[error(transparent)]
    Publish(#[from] PublishError),
    /// See [`PollError`].
    #[error(transparent)]
    Poll(#[from] PollError),
    /// See [`MismatchError`].
    #[error(transparent)]
    Mismatch(#[from] MismatchError),
    /// See [`JoinError`].
    #[error(transparent)]
    Join(#[from] JoinError),
    /// See [`ShapeError`].
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// See [`AuthError`].
    #[error(transparent)]
    Auth(#[from] AuthError),
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn the_cause_is_the_source_and_not_repeated_in_the_message() {
        let e = ProtocolError::from(PortError::publisher("navfleet/pace")(
            PublisherCreateError::ExceedsMaxSupportedPublishers,
        ));
        let cause = e.source().expect("a source").to_string();
        assert_eq!(
            e.to_string(),
            "creating a publisher on service \"navfleet/pace\""
        );
        assert!(!e.to_string().contains(&cause));
    }
}
