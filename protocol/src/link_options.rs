//! The options of the host-to-host link that both the launcher (before it starts anything)
//! and the bridge check: mutual TLS with the user's certificate files, or plain TCP only when
//! asked for by name, and an endpoint whose scheme fits. Pure string and file checks: the
//! network engine itself lives in the bridge (`bridge/src/link.rs`).

use std::path::PathBuf;
use thiserror::Error;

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

/// A bad link option, named.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum LinkOptionError {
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
    ) -> Result<Self, LinkOptionError> {
        let s = match (ca, cert, key, insecure_tcp) {
            (Some(ca), Some(cert), Some(key), false) => Security::Tls { ca, cert, key },
            (None, None, None, true) => Security::InsecureTcp,
            (None, None, None, false) if endpoint.starts_with("tcp/") => {
                return Err(LinkOptionError::PlainTcp(endpoint.into()))
            }
            (_, _, _, true) => {
                return Err(LinkOptionError::Mismatch {
                    endpoint: endpoint.into(),
                    why: "--insecure-tcp and TLS files exclude each other",
                })
            }
            _ => {
                return Err(LinkOptionError::Mismatch {
                    endpoint: endpoint.into(),
                    why: "TLS needs all three of --tls-ca, --tls-cert and --tls-key",
                })
            }
        };
        check_endpoint(endpoint, &s)?;
        if let Security::Tls { ca, cert, key } = &s {
            for (what, p) in [("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)] {
                std::fs::metadata(p).map_err(|e| LinkOptionError::File {
                    what,
                    path: p.clone(),
                    why: e.to_string(),
                })?;
            }
        }
        Ok(s)
    }
}

/// Checks the endpoint against the security setting.
pub fn check_endpoint(endpoint: &str, security: &Security) -> Result<(), LinkOptionError> {
    let tls = endpoint.starts_with("tls/");
    let tcp = endpoint.starts_with("tcp/");
    if !tls && !tcp {
        return Err(LinkOptionError::Scheme(endpoint.into()));
    }
    match security {
        Security::InsecureTcp if tls => Err(LinkOptionError::Mismatch {
            endpoint: endpoint.into(),
            why: "a tls/ endpoint needs --tls-ca, --tls-cert and --tls-key, not --insecure-tcp",
        }),
        Security::Tls { .. } if tcp => Err(LinkOptionError::Mismatch {
            endpoint: endpoint.into(),
            why: "TLS files were given for a tcp/ endpoint; use tls/",
        }),
        _ => Ok(()),
    }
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
            Err(LinkOptionError::Mismatch { .. })
        ));
        assert!(check_endpoint("tcp/1.2.3.4:7447", &Security::InsecureTcp).is_ok());
        assert!(matches!(
            check_endpoint("udp/1.2.3.4:7447", &Security::InsecureTcp),
            Err(LinkOptionError::Scheme(_))
        ));
        assert!(matches!(
            check_endpoint("tls/1.2.3.4:7447", &Security::InsecureTcp),
            Err(LinkOptionError::Mismatch { .. })
        ));
        // A missing certificate file is named.
        let e = Security::from_options(
            "tls/1.2.3.4:7447",
            Some("ca".into()),
            Some("c".into()),
            Some("k".into()),
            false,
        )
        .unwrap_err();
        assert!(e.to_string().contains("--tls-ca"), "{e}");
        // Options: plain TCP only by name.
        let e = Security::from_options("tcp/1.2.3.4:7447", None, None, None, false).unwrap_err();
        assert!(matches!(e, LinkOptionError::PlainTcp(_)), "{e}");
        assert!(e.to_string().contains("--insecure-tcp"));
        let e = Security::from_options("tls/h:1", Some("ca".into()), None, None, false);
        assert!(e.unwrap_err().to_string().contains("all three"));
        assert_eq!(
            Security::from_options("tcp/h:1", None, None, None, true),
            Ok(Security::InsecureTcp)
        );
    }
}
