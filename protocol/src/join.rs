//! The join handshake: the learner announces its run ([`RunAnnouncer`]), a joining process waits
//! for the announcement ([`wait_for_run_info`]) and refuses to run on any mismatch
//! ([`check_join`]), naming both values.
//!
//! ```text
//! // learner
//! let announcer = RunAnnouncer::new(&node, &limits, info)?;
//! loop { /* ... */ announcer.tick(); }
//! // actor
//! let info = wait_for_run_info(&node, prefix, &limits, Duration::from_secs(10))?;
//! check_join(&info, "actor", &JoinExpectation { config_hash, obs_dim, n_actions })?;
//! ```

use crate::auth::{self, Channel};
use crate::error::{JoinError, MismatchError, PortError, ProtocolError};
use crate::payload::RunInfo;
use crate::ports::{publisher, send_signed, subscriber};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// What a joining process expects of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JoinExpectation {
    /// Hash of the joiner's resolved run configuration.
    pub config_hash: u64,
    /// Observation size the joiner produces.
    pub obs_dim: u32,
    /// Number of actions the joiner's env has.
    pub n_actions: u32,
}

/// Compares the learner's announcement with what the joiner (`me`) expects. Checks the protocol
/// version first, so a peer of another version gets that (most useful) message.
pub fn check_join(
    info: &RunInfo,
    me: &'static str,
    expect: &JoinExpectation,
) -> Result<(), MismatchError> {
    let peer = || format!("learner (pid {})", info.learner_pid);
    if info.protocol_version != PROTOCOL_VERSION {
        return Err(MismatchError::Version {
            peer: peer(),
            me,
            theirs: info.protocol_version,
            ours: PROTOCOL_VERSION,
        });
    }
    let checks = [
        (
            "observation size",
            info.obs_dim != expect.obs_dim,
            info.obs_dim.to_string(),
            expect.obs_dim.to_string(),
        ),
        (
            "action count",
            info.n_actions != expect.n_actions,
            info.n_actions.to_string(),
            expect.n_actions.to_string(),
        ),
        (
            "config hash",
            info.config_hash != expect.config_hash,
            format!("{:016x}", info.config_hash),
            format!("{:016x}", expect.config_hash),
        ),
    ];
    match checks.into_iter().find(|(_, differs, _, _)| *differs) {
        Some((what, _, theirs, ours)) => Err(MismatchError::Value {
            what,
            peer: peer(),
            me,
            theirs,
            ours,
        }),
        None => Ok(()),
    }
}

/// Waits until the learner's [`RunInfo`] is visible (it is published with history 1), up to
/// `timeout`. Polls every 2 ms: joining happens once per process start. Announcements without the
/// run's MAC are refused and counted; if only such arrived, the error says so.
pub fn wait_for_run_info<S: Service>(
    node: &Node<S>,
    prefix: &str,
    limits: &Limits,
    timeout: Duration,
) -> Result<RunInfo, JoinError> {
    let key = auth::key().map_err(PortError::from)?;
    let service = services::open_run_info(node, limits).map_err(PortError::from)?;
    let subscriber = subscriber(&service, names::RUN_INFO)?;
    let refused_before = auth::refusals().of(Channel::RunInfo);
    let start = Instant::now();
    loop {
        if let Some(info) = newest_live(&subscriber, key)? {
            return Ok(info);
        }
        if start.elapsed() >= timeout {
            let waited_ms = timeout.as_millis() as u64;
            let prefix = prefix.to_string();
            let refused = auth::refusals().of(Channel::RunInfo) - refused_before;
            return Err(if refused > 0 {
                JoinError::Unauthenticated {
                    prefix,
                    refused,
                    waited_ms,
                }
            } else {
                JoinError::NoLearner { prefix, waited_ms }
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The announcement of the newest live learner among those received (valid MAC, learner pid
/// alive, highest incarnation). A learner that was killed can leave its announcement behind
/// for a moment (until iceoryx2's dead-node cleanup has removed its port): without this rule a
/// process that joins then would address a dead learner.
fn newest_live<S: Service>(
    subscriber: &iceoryx2::port::subscriber::Subscriber<S, RunInfo, ()>,
    key: &crate::auth::RunKey,
) -> Result<Option<RunInfo>, crate::error::PollError> {
    let mut newest: Option<RunInfo> = None;
    while let Some(sample) = subscriber
        .receive()
        .map_err(crate::error::PollError::receive(names::RUN_INFO))?
    {
        let info: RunInfo = *sample;
        drop(sample);
        if auth::accept(key, &info, &[])
            && process_alive(info.learner_pid)
            && newest.is_none_or(|n| info.incarnation > n.incarnation)
        {
            newest = Some(info);
        }
    }
    Ok(newest)
}

/// Whether process `pid` exists (a zombie does, until its parent reaps it). Pid 0 (a test peer
/// that does not say) counts as alive.
pub fn process_alive(pid: u32) -> bool {
    if pid == 0 {
        return true;
    }
    // SAFETY: kill(2) with signal 0 only checks for the process; it sends nothing.
    let r = unsafe { libc::kill(pid as i32, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Watches the run's announcement after joining: a learner restarted by the launcher announces
/// a new [`RunInfo::incarnation`], and the actors readdress their batches to it.
#[derive(Debug)]
pub struct RunInfoWatcher<S: Service> {
    subscriber: iceoryx2::port::subscriber::Subscriber<S, RunInfo, ()>,
    key: &'static crate::auth::RunKey,
}

impl<S: Service> RunInfoWatcher<S> {
    /// Subscribes to the run's announcements (the newest one arrives as history).
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, PortError> {
        let key = auth::key()?;
        let subscriber = subscriber(&services::open_run_info(node, limits)?, names::RUN_INFO)?;
        Ok(Self { subscriber, key })
    }

    /// A live learner's announcement newer than `current` (its incarnation) received since the
    /// last call, if any: announcements without the run's MAC are refused and counted, and
    /// older or dead learners' ones ignored (see [`newest_live`]).
    pub fn newer_than(&self, current: u64) -> Result<Option<RunInfo>, crate::error::PollError> {
        Ok(newest_live(&self.subscriber, self.key)?.filter(|i| i.incarnation > current))
    }
}

/// The learner's side of the handshake: publishes its [`RunInfo`] and keeps it visible to
/// processes that join later.
#[derive(Debug)]
pub struct RunAnnouncer<S: Service> {
    publisher: Publisher<S, RunInfo, ()>,
    info: RunInfo,
}

/// The run announcement's publisher, for [`RunAnnouncer`].
fn announce<S: Service>(
    node: &Node<S>,
    limits: &Limits,
    info: RunInfo,
) -> Result<Publisher<S, RunInfo, ()>, ProtocolError> {
    let key = auth::key().map_err(PortError::from)?;
    let publisher = publisher(&services::open_run_info(node, limits)?, names::RUN_INFO)?;
    send_signed(&publisher, names::RUN_INFO, key, info)?;
    Ok(publisher)
}

impl<S: Service> RunAnnouncer<S> {
    /// Publishes `info` (history 1), signed with the run's secret.
    pub fn new(node: &Node<S>, limits: &Limits, info: RunInfo) -> Result<Self, ProtocolError> {
        let publisher = announce(node, limits, info)?;
        Ok(Self { publisher, info })
    }
    /// The announced info.
    pub fn info(&self) -> &RunInfo {
        &self.info
    }
    /// Delivers the history sample to subscribers that joined since the last call. iceoryx2 pushes
    /// history only when the publisher sends or updates its connections, so call this
    /// periodically (every ~10-100 ms).
    pub fn tick(&self) {
        // A failure here only delays a late joiner until the next tick.
        let _ = self.publisher.update_connections();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info() -> RunInfo {
        RunInfo {
            protocol_version: PROTOCOL_VERSION,
            obs_dim: 20,
            config_hash: 7,
            n_actions: 5,
            learner_pid: 42,
            ..Default::default()
        }
    }

    const EXPECT: JoinExpectation = JoinExpectation {
        config_hash: 7,
        obs_dim: 20,
        n_actions: 5,
    };

    #[test]
    fn a_matching_announcement_is_accepted() {
        check_join(&info(), "actor", &EXPECT).unwrap();
    }

    #[test]
    fn the_version_is_reported_before_any_other_mismatch() {
        let theirs = RunInfo {
            protocol_version: 999,
            obs_dim: 3,
            ..info()
        };
        let e = check_join(&theirs, "actor", &EXPECT).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("protocol version mismatch: learner (pid 42) has 999, this actor has {PROTOCOL_VERSION}")
        );
    }

    #[test]
    fn each_mismatch_names_both_values() {
        let cases = [
            (
                RunInfo {
                    obs_dim: 12,
                    n_actions: 9,
                    ..info()
                },
                "observation size mismatch: learner (pid 42) has 12, this actor has 20",
            ),
            (
                RunInfo {
                    n_actions: 9,
                    ..info()
                },
                "action count mismatch: learner (pid 42) has 9, this actor has 5",
            ),
            (
                RunInfo {
                    config_hash: 0xab,
                    ..info()
                },
                "config hash mismatch: learner (pid 42) has 00000000000000ab, this actor has 0000000000000007",
            ),
        ];
        for (theirs, want) in cases {
            let e = check_join(&theirs, "actor", &EXPECT).unwrap_err();
            assert_eq!(e.to_string(), want);
        }
    }
}
