//! The zenoh side of a bridge: the session config for each role (the learner host listens, actor
//! hosts connect: a star, since zenoh peers no longer relay for each other), TLS with the user's
//! certificates or plain TCP only when asked for by name, and the key expressions and per-stream
//! QoS of the channels.

pub use navfleet_protocol::link_options::{check_endpoint, LinkOptionError, Security};
use std::path::PathBuf;
use thiserror::Error;
use zenoh::qos::{CongestionControl, Priority};

/// Root of every key: the wire format's version is part of it.
pub const ROOT: &str = "navfleet/v1";

/// Transitions of actor host `host` (learner host subscribes `up/*/transitions`).
pub fn up_transitions(host: u32) -> String {
    format!("{ROOT}/up/{host}/transitions")
}
/// Counters of actor host `host`.
pub fn up_counters(host: u32) -> String {
    format!("{ROOT}/up/{host}/counters")
}
/// What the learner host sends every actor host: `down/weights`, `down/pace`, ...
pub fn down(kind: &str) -> String {
    format!("{ROOT}/down/{kind}")
}
/// The join handshake (a queryable on the learner host).
pub fn join_key() -> String {
    format!("{ROOT}/join")
}
/// Presence of host `host` (a liveliness token; 0 = the learner host).
pub fn alive(host: u32) -> String {
    format!("{ROOT}/alive/{host}")
}

/// QoS of one stream: what happens when the link's queue is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// `Block` (lossless while the link lives) or `Drop` (newest wins).
    pub congestion: CongestionControl,
    /// zenoh priority (separate TX queues per priority).
    pub priority: Priority,
    /// Skip batching (small, latency-sensitive messages).
    pub express: bool,
}

/// Transitions: lossless while the link lives; a stuck peer closes the link after
/// `wait_before_close` instead of stalling the sender for ever.
pub const TRANSITIONS: Qos = Qos {
    congestion: CongestionControl::Block,
    priority: Priority::Data,
    express: false,
};
/// Counters: monitoring, newest wins.
pub const COUNTERS: Qos = Qos {
    congestion: CongestionControl::Drop,
    priority: Priority::DataLow,
    express: false,
};
/// Weights: newest wins, ahead of transitions.
pub const WEIGHTS: Qos = Qos {
    congestion: CongestionControl::Drop,
    priority: Priority::DataHigh,
    express: false,
};
/// Pace, receipts, run announcement: small levels re-sent often, at a control priority.
pub const CONTROL: Qos = Qos {
    congestion: CongestionControl::Drop,
    priority: Priority::InteractiveHigh,
    express: true,
};
/// The run's end: an event, not a level, so it waits for room in the link's queue instead of
/// being dropped behind a backlog of weights, and it goes out ahead of everything else.
pub const STOP: Qos = Qos {
    congestion: CongestionControl::Block,
    priority: Priority::RealTime,
    express: true,
};
/// Declares a publisher on `key` with the stream's QoS.
pub fn publisher(
    session: &zenoh::Session,
    key: String,
    q: Qos,
) -> zenoh::Result<zenoh::pubsub::Publisher<'static>> {
    use zenoh::Wait;
    session
        .declare_publisher(key)
        .congestion_control(q.congestion)
        .priority(q.priority)
        .express(q.express)
        .wait()
}

/// Which side of the star.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The learner host's bridge: listens.
    Listen,
    /// An actor host's bridge: connects.
    Connect,
}

/// A bad link setting, named.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum LinkError {
    /// The options (endpoint, TLS files, plain TCP) do not fit.
    #[error(transparent)]
    Options(#[from] LinkOptionError),
    /// zenoh refused a setting.
    #[error("zenoh config {key}: {why}")]
    Config {
        /// The config key.
        key: &'static str,
        /// zenoh's message.
        why: String,
    },
}

/// The zenoh config of a bridge: peer mode, one explicit endpoint, no scouting, a short close
/// time for a stuck peer (`close_after_ms`), reconnection every second at most.
pub fn config(
    role: Role,
    endpoint: &str,
    security: &Security,
    close_after_ms: u64,
) -> Result<zenoh::Config, LinkError> {
    check_endpoint(endpoint, security)?;
    let mut c = zenoh::Config::default();
    let mut set = |key: &'static str, value: String| {
        c.insert_json5(key, &value).map_err(|e| LinkError::Config {
            key,
            why: e.to_string(),
        })
    };
    set("mode", r#""peer""#.into())?;
    let list = serde_json::to_string(&[endpoint]).expect("a string list");
    match role {
        Role::Listen => set("listen/endpoints", list)?,
        Role::Connect => {
            set("connect/endpoints", list)?;
            set(
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }".into(),
            )?;
        }
    }
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set(
        "transport/link/tx/queue/congestion_control/block/wait_before_close",
        (close_after_ms * 1000).to_string(),
    )?;
    if let Security::Tls { ca, cert, key } = security {
        let s = |p: &PathBuf| serde_json::to_string(&p.display().to_string()).expect("a string");
        set("transport/link/tls/root_ca_certificate", s(ca))?;
        set("transport/link/tls/enable_mtls", "true".into())?;
        match role {
            Role::Listen => {
                set("transport/link/tls/listen_certificate", s(cert))?;
                set("transport/link/tls/listen_private_key", s(key))?;
            }
            Role::Connect => {
                set("transport/link/tls/connect_certificate", s(cert))?;
                set("transport/link/tls/connect_private_key", s(key))?;
            }
        }
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_config_takes_the_endpoint_only_with_a_fitting_security() {
        assert!(matches!(
            config(
                Role::Listen,
                "udp/1.2.3.4:7447",
                &Security::InsecureTcp,
                500
            ),
            Err(LinkError::Options(LinkOptionError::Scheme(_)))
        ));
        assert!(config(Role::Listen, "tcp/127.0.0.1:0", &Security::InsecureTcp, 500).is_ok());
        assert!(config(
            Role::Connect,
            "tcp/127.0.0.1:7447",
            &Security::InsecureTcp,
            500
        )
        .is_ok());
    }
}
