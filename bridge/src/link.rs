//! The zenoh side of a bridge: the session config for each role (the learner host listens, actor
//! hosts connect: a star, since zenoh peers no longer relay for each other), TLS with the user's
//! certificates or plain TCP only when asked for by name, and the key expressions and per-stream
//! QoS of the channels.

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

/// The link's security: mutual TLS with the user's files, or plain TCP when the user asked for it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Security {
    /// Mutual TLS: both sides present a certificate signed by `ca`.
    Tls {
        /// The CA both sides trust (PEM).
        ca: PathBuf,
        /// This side's certificate (PEM).
        cert: PathBuf,
        /// This side's private key (PEM).
        key: PathBuf,
    },
    /// Plain TCP, no authentication (only with `--insecure-tcp`).
    InsecureTcp,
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
    /// Endpoint without a `tcp/` or `tls/` scheme.
    #[error("endpoint {0:?}: expected tls/HOST:PORT (or tcp/HOST:PORT with --insecure-tcp)")]
    Scheme(String),
    /// Plain TCP asked for without saying so.
    #[error("endpoint {0:?} is plain TCP: anyone who can reach it could join the run; use tls/ with --tls-ca, --tls-cert and --tls-key, or say --insecure-tcp")]
    PlainTcp(String),
    /// TLS endpoint without TLS files, or TCP with them.
    #[error("endpoint {endpoint:?}: {why}")]
    Mismatch {
        /// The endpoint.
        endpoint: String,
        /// What does not fit.
        why: &'static str,
    },
    /// A TLS file that cannot be read.
    #[error("{what} {path:?}: {why}")]
    File {
        /// Which option.
        what: &'static str,
        /// The path.
        path: PathBuf,
        /// The error.
        why: String,
    },
    /// zenoh refused a setting.
    #[error("zenoh config {key}: {why}")]
    Config {
        /// The config key.
        key: &'static str,
        /// zenoh's message.
        why: String,
    },
}

impl Security {
    /// The security the options ask for: all three TLS files, or `--insecure-tcp`, never
    /// neither (a `tcp/` endpoint without the flag is refused by name) and never both.
    pub fn from_options(
        endpoint: &str,
        ca: Option<PathBuf>,
        cert: Option<PathBuf>,
        key: Option<PathBuf>,
        insecure_tcp: bool,
    ) -> Result<Self, LinkError> {
        let s = match (ca, cert, key, insecure_tcp) {
            (Some(ca), Some(cert), Some(key), false) => Security::Tls { ca, cert, key },
            (None, None, None, true) => Security::InsecureTcp,
            (None, None, None, false) if endpoint.starts_with("tcp/") => {
                return Err(LinkError::PlainTcp(endpoint.into()))
            }
            (_, _, _, true) => {
                return Err(LinkError::Mismatch {
                    endpoint: endpoint.into(),
                    why: "--insecure-tcp and TLS files exclude each other",
                })
            }
            _ => {
                return Err(LinkError::Mismatch {
                    endpoint: endpoint.into(),
                    why: "TLS needs all three of --tls-ca, --tls-cert and --tls-key",
                })
            }
        };
        check_endpoint(endpoint, &s)?;
        Ok(s)
    }
}

/// Checks the endpoint against the security setting.
pub fn check_endpoint(endpoint: &str, security: &Security) -> Result<(), LinkError> {
    let tls = endpoint.starts_with("tls/");
    let tcp = endpoint.starts_with("tcp/");
    if !tls && !tcp {
        return Err(LinkError::Scheme(endpoint.into()));
    }
    match security {
        Security::InsecureTcp if tls => Err(LinkError::Mismatch {
            endpoint: endpoint.into(),
            why: "a tls/ endpoint needs --tls-ca, --tls-cert and --tls-key, not --insecure-tcp",
        }),
        Security::Tls { .. } if tcp => Err(LinkError::Mismatch {
            endpoint: endpoint.into(),
            why: "TLS files were given for a tcp/ endpoint; use tls/",
        }),
        _ => Ok(()),
    }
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
        for (what, p) in [("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)] {
            std::fs::metadata(p).map_err(|e| LinkError::File {
                what,
                path: p.clone(),
                why: e.to_string(),
            })?;
        }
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
    fn plain_tcp_needs_to_be_asked_for_and_schemes_must_match() {
        let tls = Security::Tls {
            ca: "ca".into(),
            cert: "c".into(),
            key: "k".into(),
        };
        assert!(matches!(
            check_endpoint("tcp/1.2.3.4:7447", &tls),
            Err(LinkError::Mismatch { .. })
        ));
        assert!(check_endpoint("tcp/1.2.3.4:7447", &Security::InsecureTcp).is_ok());
        assert!(matches!(
            check_endpoint("udp/1.2.3.4:7447", &Security::InsecureTcp),
            Err(LinkError::Scheme(_))
        ));
        assert!(matches!(
            check_endpoint("tls/1.2.3.4:7447", &Security::InsecureTcp),
            Err(LinkError::Mismatch { .. })
        ));
        // A missing certificate file is named.
        let e = config(Role::Connect, "tls/1.2.3.4:7447", &tls, 500).unwrap_err();
        assert!(e.to_string().contains("--tls-ca"), "{e}");
        assert!(config(Role::Listen, "tcp/127.0.0.1:0", &Security::InsecureTcp, 500).is_ok());
        // Options: plain TCP only by name.
        let e = Security::from_options("tcp/1.2.3.4:7447", None, None, None, false).unwrap_err();
        assert!(matches!(e, LinkError::PlainTcp(_)), "{e}");
        assert!(e.to_string().contains("--insecure-tcp"));
        let e = Security::from_options("tls/h:1", Some("ca".into()), None, None, false);
        assert!(e.unwrap_err().to_string().contains("all three"));
        assert_eq!(
            Security::from_options("tcp/h:1", None, None, None, true),
            Ok(Security::InsecureTcp)
        );
    }
}
