//! What a bridge forwarded, refused and lost, per remote host: the counts that make the run's
//! accounting hold across hosts (produced = delivered + dropped + counted lost), written
//! atomically as JSON for the launcher and tests.

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Counts for one remote host (on the learner host) or for this host's link (on an actor host).
#[derive(Debug, Default, Clone, Serialize)]
pub struct HostStats {
    /// Frames received from the network (any kind), and their bytes.
    pub frames_in: u64,
    /// See `frames_in`.
    pub bytes_in: u64,
    /// Frames sent to the network (any kind).
    pub frames_out: u64,
    /// Transition batches / transitions taken from iceoryx2 and sent (actor host), or received
    /// and published into iceoryx2 (learner host).
    pub batches: u64,
    /// See `batches`.
    pub transitions: u64,
    /// Learner host: transitions of batches the local learner did not take within the relay
    /// timeout (counted dropped here; the remote actor sees them unacknowledged).
    pub dropped: u64,
    /// Frames refused (malformed, another run, out of range), by reason.
    pub refused: BTreeMap<String, u64>,
    /// Frames missing according to per-stream sequence numbers (lost while a link was down).
    pub seq_gaps: u64,
    /// Actor host: transitions whose send failed (the link was closed): lost in flight.
    pub lost: u64,
    /// Liveliness: times this host appeared and disappeared.
    pub joined: u64,
    /// See `joined`.
    pub gone: u64,
    /// Whether the host is present now.
    pub present: bool,
}

impl HostStats {
    /// Counts a refused frame under `reason`.
    pub fn refuse(&mut self, reason: &str) {
        *self.refused.entry(reason.to_string()).or_default() += 1;
    }
}

/// Per-stream sequence tracking: frames carry (host, kind) sequence numbers from 0.
#[derive(Debug, Default)]
pub struct SeqTrack {
    next: BTreeMap<(u32, u8), u64>,
}

impl SeqTrack {
    /// Records `seq` of (host, kind); returns how many frames were skipped before it (0 for the
    /// expected one; a sequence that restarts at 0 is a restarted sender, not a gap).
    pub fn see(&mut self, host: u32, kind: u8, seq: u64) -> u64 {
        let e = self.next.entry((host, kind)).or_insert(0);
        let gap = seq.saturating_sub(*e);
        *e = seq + 1;
        gap
    }
}

/// Writes `bytes` to `path` atomically (`navfleet_core::fsutil::write_atomic`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    navfleet_core::fsutil::write_atomic(path, bytes)
}

/// Writes `value` as pretty JSON to `path` atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    write_atomic(
        path,
        &serde_json::to_vec_pretty(value).map_err(std::io::Error::other)?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_per_stream_and_a_restart_is_not_a_gap() {
        let mut t = SeqTrack::default();
        assert_eq!(t.see(1, 1, 0), 0);
        assert_eq!(t.see(1, 1, 1), 0);
        assert_eq!(t.see(1, 1, 5), 3);
        assert_eq!(t.see(2, 1, 0), 0, "another host's stream");
        assert_eq!(t.see(1, 2, 0), 0, "another kind's stream");
        assert_eq!(t.see(1, 1, 0), 0, "a restarted sender starts again at 0");
        assert_eq!(t.see(1, 1, 2), 1);
    }
}
