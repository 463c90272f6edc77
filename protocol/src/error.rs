//! The typed errors of the protocol crate; every message names the offending value or peer.

use thiserror::Error;

/// Failure to set up or use a navfleet iceoryx2 service.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ProtocolError {
    /// The run prefix is not usable as an iceoryx2 file-name prefix.
    #[error("invalid run prefix {prefix:?}: {reason}")]
    InvalidPrefix {
        /// The prefix given.
        prefix: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// Creating the iceoryx2 node failed.
    #[error("creating iceoryx2 node {name:?}: {source:?}")]
    Node {
        /// Node name.
        name: String,
        /// Underlying failure.
        source: iceoryx2::node::NodeCreationFailure,
    },
    /// Opening or creating a service failed.
    #[error("opening service {service:?}: {detail}")]
    Service {
        /// Service name.
        service: &'static str,
        /// Underlying failure, rendered.
        detail: String,
    },
    /// Creating a port (publisher, subscriber, notifier, listener) failed.
    #[error("creating {port} on service {service:?}: {detail}")]
    Port {
        /// Port kind.
        port: &'static str,
        /// Service name.
        service: &'static str,
        /// Underlying failure, rendered.
        detail: String,
    },
    /// Sending or receiving failed at the iceoryx2 level.
    #[error("{op} on service {service:?}: {detail}")]
    Io {
        /// What was attempted.
        op: &'static str,
        /// Service name.
        service: &'static str,
        /// Underlying failure, rendered.
        detail: String,
    },
    /// A peer runs another protocol version.
    #[error("protocol version mismatch: {peer} has {theirs}, this {me} has {ours}")]
    VersionMismatch {
        /// Who the peer is ("learner", "actor 3", ...).
        peer: String,
        /// What this process is.
        me: &'static str,
        /// The peer's version.
        theirs: u32,
        /// This process's version.
        ours: u32,
    },
    /// A peer runs with another configuration (or observation/action shape).
    #[error("{what} mismatch: {peer} has {theirs}, this {me} has {ours}")]
    ConfigMismatch {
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
    /// The learner did not announce the run in time.
    #[error("no learner announced run prefix {prefix:?} within {waited_ms} ms")]
    NoLearner {
        /// The run prefix.
        prefix: String,
        /// How long we waited.
        waited_ms: u64,
    },
    /// A batch handed to the sender is malformed.
    #[error("invalid transition batch: {0}")]
    InvalidBatch(String),
}
