//! The run's secret and the keyed MACs every message carries: who may steer a run.
//!
//! Threat model (ARCHITECTURE.md, "Trust boundary"): any process of the same user can open the
//! run's shared memory and read it, so nothing secret ever crosses it. The launcher draws a
//! 32-byte secret per run and hands it to its own children through an inherited pipe
//! ([`hand_secret`] on the launcher's side, [`read_secret_fd`] in the child): never in `run.json`,
//! `config.toml`, logs, argv or the environment. Each process installs it once ([`install`]);
//! every port of this crate signs what it sends and verifies what it receives with it, and
//! refuses (and counts, per channel: [`refusals`]) every message whose MAC does not verify, before
//! anything reaches the application.
//!
//! The MAC is blake3's keyed hash over a per-channel domain tag, every byte of the record after
//! its leading `mac` field and, for transitions and weights, the slice payload; truncated to
//! [`MAC_LEN`] bytes and compared in constant time.

use crate::payload::{
    Acks, Control, Counters, Pace, RunInfo, TransitionBatchHeader, WeightsHeader,
};
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::fs::FileTypeExt;
use std::os::unix::process::CommandExt;
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use thiserror::Error;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Bytes of the run's secret.
pub const SECRET_LEN: usize = 32;
/// Bytes of a message's MAC (blake3's 32-byte tag, truncated: 128 bits stay far out of reach of
/// guessing at any message rate this machine has).
pub const MAC_LEN: usize = 16;
/// A message's MAC.
pub type Mac = [u8; MAC_LEN];

/// The run's secret (the MAC key). Its `Debug` shows a fingerprint, never the key.
#[derive(Clone, PartialEq, Eq)]
pub struct RunKey([u8; SECRET_LEN]);

impl std::fmt::Debug for RunKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RunKey(fingerprint {})", self.fingerprint())
    }
}

impl RunKey {
    /// The key of these bytes (the launcher draws them from the OS; tests make their own).
    pub fn from_bytes(bytes: [u8; SECRET_LEN]) -> Self {
        Self(bytes)
    }

    /// A short public name of the key (16 hex digits of a hash of it) for logs: tells two keys
    /// apart without revealing either.
    pub fn fingerprint(&self) -> String {
        let h = blake3::keyed_hash(&self.0, b"navfleet run-key fingerprint");
        h.as_bytes()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// The MAC of `parts` (concatenated) in the domain of `channel`.
    pub fn mac(&self, channel: Channel, parts: &[&[u8]]) -> Mac {
        let mut h = blake3::Hasher::new_keyed(&self.0);
        h.update(channel.service().as_bytes());
        h.update(&[0]);
        for p in parts {
            h.update(p);
        }
        let mut out = Mac::default();
        out.copy_from_slice(&h.finalize().as_bytes()[..MAC_LEN]);
        out
    }

    /// Sets `record.mac` to the MAC of the record (and `payload`) under this key.
    pub fn sign<T: Signed>(&self, record: &mut T, payload: &[f32]) {
        let mac = self.mac(T::CHANNEL, &[body(record), f32_bytes(payload)]);
        *record.mac_mut() = mac;
    }

    /// Whether `record.mac` is the MAC of the record (and `payload`) under this key; compared in
    /// constant time.
    pub fn verify<T: Signed>(&self, record: &T, payload: &[f32]) -> bool {
        let want = self.mac(T::CHANNEL, &[body(record), f32_bytes(payload)]);
        constant_time_eq(&want, record.mac())
    }
}

fn constant_time_eq(a: &Mac, b: &Mac) -> bool {
    let diff = a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y));
    std::hint::black_box(diff) == 0
}

/// The channels (services) whose messages carry a MAC, each its own MAC domain and refusal
/// counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `navfleet/transitions`.
    Transitions,
    /// `navfleet/weights`.
    Weights,
    /// `navfleet/counters`.
    Counters,
    /// `navfleet/pace`.
    Pace,
    /// `navfleet/control`.
    Control,
    /// `navfleet/run_info`.
    RunInfo,
    /// `navfleet/acks`.
    Acks,
}

impl Channel {
    /// Every channel, in the order of [`MacRefusals`].
    pub const ALL: [Channel; 7] = [
        Channel::Transitions,
        Channel::Weights,
        Channel::Counters,
        Channel::Pace,
        Channel::Control,
        Channel::RunInfo,
        Channel::Acks,
    ];

    /// The service name (also the MAC's domain tag).
    pub fn service(self) -> &'static str {
        use crate::services::names;
        match self {
            Channel::Transitions => names::TRANSITIONS,
            Channel::Weights => names::WEIGHTS,
            Channel::Counters => names::COUNTERS,
            Channel::Pace => names::PACE,
            Channel::Control => names::CONTROL,
            Channel::RunInfo => names::RUN_INFO,
            Channel::Acks => names::ACKS,
        }
    }

    /// The short name in summaries (`transitions`, `weights`, ...).
    pub fn short(self) -> &'static str {
        self.service().trim_start_matches("navfleet/")
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// A message kind with a leading MAC.
///
/// The zerocopy bounds are checked by the derives on every payload type: no padding and no
/// invalid bit patterns, so a record is its bytes. That `mac` is the first field, so that the
/// bytes after [`MAC_LEN`] are exactly the signed content, is checked by this file's tests.
pub trait Signed: Copy + IntoBytes + FromBytes + Immutable + KnownLayout {
    /// The channel the kind travels on.
    const CHANNEL: Channel;
    /// The MAC field.
    fn mac(&self) -> &Mac;
    /// The MAC field, mutable.
    fn mac_mut(&mut self) -> &mut Mac;
}

macro_rules! signed {
    ($t:ty, $c:expr) => {
        impl Signed for $t {
            const CHANNEL: Channel = $c;
            fn mac(&self) -> &Mac {
                &self.mac
            }
            fn mac_mut(&mut self) -> &mut Mac {
                &mut self.mac
            }
        }
    };
}

signed!(TransitionBatchHeader, Channel::Transitions);
signed!(WeightsHeader, Channel::Weights);
signed!(Counters, Channel::Counters);
signed!(Pace, Channel::Pace);
signed!(Control, Channel::Control);
signed!(RunInfo, Channel::RunInfo);
signed!(Acks, Channel::Acks);

/// The signed bytes of a record: everything after its leading MAC.
pub(crate) fn body<T: Signed>(record: &T) -> &[u8] {
    &record.as_bytes()[MAC_LEN..]
}

fn f32_bytes(v: &[f32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// Why the run's secret is not available.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AuthError {
    /// A learner or actor was started without `--secret-fd`.
    #[error("{who}: no --secret-fd: the run's secret comes from the launcher through an inherited pipe (start runs with `launcher`; tests use navfleet_tests::give_secret)")]
    NoSecretFd {
        /// The process ("learner", "actor 3").
        who: String,
    },
    /// The fd named by `--secret-fd` is not an open pipe.
    #[error("--secret-fd {fd}: {reason}")]
    BadFd {
        /// The fd number given.
        fd: RawFd,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// Reading the secret from its fd failed.
    #[error("--secret-fd {fd}: reading the run's secret")]
    Read {
        /// The fd number given.
        fd: RawFd,
        /// The I/O failure.
        #[source]
        source: std::io::Error,
    },
    /// The pipe held another number of bytes than a secret has.
    #[error("--secret-fd {fd}: the pipe held {got} bytes, a run's secret has {SECRET_LEN}")]
    Length {
        /// The fd number given.
        fd: RawFd,
        /// Bytes read (at most one more than a secret).
        got: usize,
    },
    /// A port was created before the process installed the run's secret.
    #[error("no run secret installed in this process (navfleet_protocol::auth::install)")]
    NotInstalled,
    /// A second, different secret was installed.
    #[error(
        "this process already holds another run's secret (fingerprint {installed}, not {offered})"
    )]
    Conflict {
        /// Fingerprint of the installed key.
        installed: String,
        /// Fingerprint of the key offered.
        offered: String,
    },
}

/// Reads the run's secret from the inherited pipe `fd` (`--secret-fd`) and closes it. `who`
/// names the process in the error when `fd` is `None`.
pub fn read_secret_fd(fd: Option<RawFd>, who: &str) -> Result<RunKey, AuthError> {
    let fd = fd.ok_or_else(|| AuthError::NoSecretFd {
        who: who.to_string(),
    })?;
    let bad = |reason| AuthError::BadFd { fd, reason };
    if fd < 0 {
        return Err(bad("not a file descriptor"));
    }
    // SAFETY: F_GETFD only queries the descriptor table.
    if unsafe { libc::fcntl(fd, libc::F_GETFD) } == -1 {
        return Err(bad("not an open file descriptor of this process"));
    }
    // SAFETY: the fd is open, and by the contract of `--secret-fd` it was handed to this process
    // for this one read: nothing else in the process uses it, so taking ownership (and closing
    // it on drop) is sound.
    let mut file = File::from(unsafe { OwnedFd::from_raw_fd(fd) });
    let is_pipe = file
        .metadata()
        .map(|m| m.file_type().is_fifo())
        .unwrap_or(false);
    if !is_pipe {
        // Not ours to keep: leave the descriptor open as we found it.
        std::mem::forget(file);
        return Err(bad("not a pipe"));
    }
    let mut buf = [0u8; SECRET_LEN + 1];
    let mut got = 0;
    while got < buf.len() {
        match file.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(source) => return Err(AuthError::Read { fd, source }),
        }
    }
    if got != SECRET_LEN {
        return Err(AuthError::Length { fd, got });
    }
    let mut key = [0u8; SECRET_LEN];
    key.copy_from_slice(&buf[..SECRET_LEN]);
    Ok(RunKey(key))
}

/// Hands `key` to the child `cmd` will start: writes it into a fresh pipe whose read end only
/// that child inherits, and adds `--secret-fd N` to its arguments. The parent's copy of the read
/// end lives (close-on-exec) inside `cmd` and closes with it; the write end is closed at once,
/// so the child reads exactly the secret and then end-of-file.
pub fn hand_secret(cmd: &mut Command, key: &RunKey) -> std::io::Result<()> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: pipe2 writes two new descriptors into the array.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: both descriptors were just created and are owned by nobody else.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    // A parent started with stdio closed could get 0..=2, which the child's stdio setup would
    // overwrite: move the read end above them.
    let read = if read.as_raw_fd() <= 2 {
        // SAFETY: F_DUPFD_CLOEXEC returns a new descriptor (>= 3) or -1.
        let dup = unsafe { libc::fcntl(read.as_raw_fd(), libc::F_DUPFD_CLOEXEC, 3) };
        if dup == -1 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `dup` was just created.
        unsafe { OwnedFd::from_raw_fd(dup) }
    } else {
        read
    };
    // 32 bytes are far below PIPE_BUF: the write completes at once, with no reader yet.
    File::from(write).write_all(&key.0)?;
    let n = read.as_raw_fd();
    cmd.arg("--secret-fd").arg(n.to_string());
    // SAFETY: fcntl is async-signal-safe; between fork and exec it clears close-on-exec on the
    // child's copy of the read end only.
    unsafe {
        cmd.pre_exec(move || {
            if libc::fcntl(read.as_raw_fd(), libc::F_SETFD, 0) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Ok(())
}

static KEY: OnceLock<RunKey> = OnceLock::new();

/// Installs the run's secret for every port this process creates from now on. Installing the
/// same key again is a no-op; another key is refused (one process serves one run).
pub fn install(key: RunKey) -> Result<(), AuthError> {
    let installed = KEY.get_or_init(|| key.clone());
    if *installed == key {
        Ok(())
    } else {
        Err(AuthError::Conflict {
            installed: installed.fingerprint(),
            offered: key.fingerprint(),
        })
    }
}

/// The installed secret.
pub(crate) fn key() -> Result<&'static RunKey, AuthError> {
    KEY.get().ok_or(AuthError::NotInstalled)
}

static REFUSED: [AtomicU64; 7] = [const { AtomicU64::new(0) }; 7];

/// Counts one message of `channel` refused for its MAC.
pub(crate) fn count_refusal(channel: Channel) {
    REFUSED[channel.index()].fetch_add(1, Ordering::Relaxed);
}

/// Verifies `record` (and `payload`) with `key`, counting a refusal.
pub(crate) fn accept<T: Signed>(key: &RunKey, record: &T, payload: &[f32]) -> bool {
    let ok = key.verify(record, payload);
    if !ok {
        count_refusal(T::CHANNEL);
    }
    ok
}

/// Messages this process refused for their MAC, per channel (cumulative since start).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct MacRefusals {
    /// Per channel, in the order of [`Channel::ALL`].
    pub per_channel: [u64; 7],
}

impl MacRefusals {
    /// Refusals of one channel.
    pub fn of(&self, channel: Channel) -> u64 {
        self.per_channel[channel.index()]
    }
    /// Refusals over every channel.
    pub fn total(&self) -> u64 {
        self.per_channel.iter().sum()
    }
    /// `mac_refused_transitions=N mac_refused_weights=N ...` for the summary lines.
    pub fn key_values(&self) -> String {
        Channel::ALL
            .iter()
            .map(|c| format!("mac_refused_{}={}", c.short(), self.of(*c)))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// This process's MAC refusals so far.
pub fn refusals() -> MacRefusals {
    let mut r = MacRefusals::default();
    for (dst, src) in r.per_channel.iter_mut().zip(&REFUSED) {
        *dst = src.load(Ordering::Relaxed);
    }
    r
}

/// The key the unit tests of this crate install (every test of one binary shares it).
#[cfg(test)]
pub(crate) fn install_test_key() {
    install(RunKey::from_bytes([0x5a; SECRET_LEN])).expect("one test key per process");
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    fn key(b: u8) -> RunKey {
        RunKey::from_bytes([b; SECRET_LEN])
    }

    #[test]
    fn the_mac_is_the_first_field_of_every_kind() {
        assert_eq!(offset_of!(TransitionBatchHeader, mac), 0);
        assert_eq!(offset_of!(WeightsHeader, mac), 0);
        assert_eq!(offset_of!(Counters, mac), 0);
        assert_eq!(offset_of!(Pace, mac), 0);
        assert_eq!(offset_of!(Control, mac), 0);
        assert_eq!(offset_of!(RunInfo, mac), 0);
        assert_eq!(offset_of!(Acks, mac), 0);
    }

    #[test]
    fn a_signed_record_verifies_and_another_key_or_payload_does_not() {
        let mut c = Control {
            kind: 1,
            seq: 9,
            ..Default::default()
        };
        key(1).sign(&mut c, &[]);
        assert_ne!(c.mac, Mac::default());
        assert!(key(1).verify(&c, &[]));
        assert!(!key(2).verify(&c, &[]), "another run's key");
        let unsigned = Control { mac: [0; 16], ..c };
        assert!(!key(1).verify(&unsigned, &[]), "no MAC");

        let mut w = WeightsHeader {
            version: 3,
            ..Default::default()
        };
        let params = [0.5f32, -1.0, 2.0];
        key(1).sign(&mut w, &params);
        assert!(key(1).verify(&w, &params));
        assert!(!key(1).verify(&w, &[0.5, -1.0, 2.5]), "payload is covered");
    }

    #[test]
    fn flipping_any_header_bit_fails_the_mac() {
        let mut h = TransitionBatchHeader {
            protocol_version: crate::PROTOCOL_VERSION,
            actor_id: 2,
            config_hash: 77,
            batch_seq: 5,
            incarnation: 11,
            obs_dim: 4,
            len: 3,
            ..Default::default()
        };
        let obs = [1.0f32; 24];
        let k = key(3);
        k.sign(&mut h, &obs);
        assert!(k.verify(&h, &obs));
        let n = std::mem::size_of::<TransitionBatchHeader>();
        for byte in 0..n {
            for bit in [0u8, 7] {
                let mut t = h;
                t.as_mut_bytes()[byte] ^= 1 << bit;
                assert!(
                    !k.verify(&t, &obs),
                    "flipping bit {bit} of byte {byte} went unnoticed"
                );
            }
        }
        // The same content on another channel is another MAC (domain separation).
        assert_ne!(
            k.mac(Channel::Transitions, &[b"x"]),
            k.mac(Channel::Weights, &[b"x"])
        );
    }

    #[test]
    fn the_debug_form_shows_a_fingerprint_not_the_key() {
        let k = key(0xab);
        let d = format!("{k:?}");
        assert!(
            !d.contains("ab, ab") && !d.contains("abab") && !d.contains("171"),
            "{d}"
        );
        assert_eq!(k.fingerprint().len(), 16);
        assert_ne!(k.fingerprint(), key(0xac).fingerprint());
    }

    #[test]
    fn the_secret_pipe_round_trips_and_is_closed_after_reading() {
        // The child side in this process: hand_secret's pipe, read back as a child would.
        let k = key(0x42);
        let mut cmd = Command::new("true");
        hand_secret(&mut cmd, &k).unwrap();
        let args: Vec<String> = cmd
            .get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        assert_eq!(args[0], "--secret-fd");
        let fd: RawFd = args[1].parse().unwrap();
        // Spawning runs the pre_exec hook in the child only; the parent's copy stays in `cmd`.
        let status = cmd.status().unwrap();
        assert!(status.success());
        let got = read_secret_fd(Some(fd), "test").unwrap();
        assert_eq!(got, k);
        // SAFETY: F_GETFD only queries the table: the fd is closed now.
        assert_eq!(unsafe { libc::fcntl(fd, libc::F_GETFD) }, -1);
        std::mem::forget(cmd); // its copy of the fd is already closed by read_secret_fd
    }

    #[test]
    fn a_missing_or_wrong_secret_fd_is_a_clear_error() {
        let e = read_secret_fd(None, "actor 3").unwrap_err().to_string();
        assert!(e.starts_with("actor 3: no --secret-fd"), "{e}");
        let e = read_secret_fd(Some(987), "x").unwrap_err().to_string();
        assert_eq!(
            e,
            "--secret-fd 987: not an open file descriptor of this process"
        );
        let f = File::open("/dev/null").unwrap();
        let e = read_secret_fd(Some(f.as_raw_fd()), "x")
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("not a pipe"), "{e}");
        drop(f);
        // A pipe with too few bytes.
        let mut fds = [0; 2];
        // SAFETY: pipe writes two new descriptors.
        assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
        // SAFETY: the write end was just created.
        let mut w = File::from(unsafe { OwnedFd::from_raw_fd(fds[1]) });
        w.write_all(b"short").unwrap();
        drop(w);
        let e = read_secret_fd(Some(fds[0]), "x").unwrap_err().to_string();
        assert!(
            e.ends_with("the pipe held 5 bytes, a run's secret has 32"),
            "{e}"
        );
    }

    #[test]
    fn one_process_holds_one_key() {
        install_test_key();
        install_test_key();
        let e = install(key(1)).unwrap_err().to_string();
        assert!(e.contains("already holds another run's secret"), "{e}");
    }
}

/// Property tests: every record kind's bytes survive a view and a read back unchanged, a signed
/// record verifies, and any one changed bit (header, payload or MAC) or another key fails.
#[cfg(test)]
mod props {
    use super::*;
    use proptest::prelude::*;

    /// A record of `T` from `bytes` (cycled to its size) and back to bytes.
    fn round_trip<T: Signed>(bytes: &[u8]) -> (Vec<u8>, T) {
        let b: Vec<u8> = bytes.iter().copied().cycle().take(size_of::<T>()).collect();
        let r = T::read_from_bytes(&b).expect("exact size");
        assert_eq!(r.as_bytes(), b.as_slice(), "{}", std::any::type_name::<T>());
        (b, r)
    }

    /// Signs a record made from `bytes`, checks it verifies, then flips bit `bit` of the
    /// record (after the MAC, in the MAC, or in the payload) and checks it no longer does.
    fn tamper<T: Signed>(bytes: &[u8], payload: &[f32], bit: usize) -> Result<(), TestCaseError> {
        let (_, mut r) = round_trip::<T>(bytes);
        let k = RunKey::from_bytes([3; SECRET_LEN]);
        k.sign(&mut r, payload);
        prop_assert!(k.verify(&r, payload));
        prop_assert!(
            !RunKey::from_bytes([4; SECRET_LEN]).verify(&r, payload),
            "another key"
        );
        let record_bits = size_of::<T>() * 8;
        let mut p = payload.to_vec();
        let at = bit % (record_bits + 32 * p.len());
        if at < record_bits {
            let mut b = r.as_bytes().to_vec();
            b[at / 8] ^= 1 << (at % 8);
            r = T::read_from_bytes(&b).expect("exact size");
        } else {
            let i = (at - record_bits) / 32;
            p[i] = f32::from_bits(p[i].to_bits() ^ (1 << ((at - record_bits) % 32)));
        }
        prop_assert!(
            !k.verify(&r, &p),
            "bit {} of {} changed",
            at,
            std::any::type_name::<T>()
        );
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, ..ProptestConfig::default() })]

        #[test]
        fn every_record_kind_round_trips_and_any_changed_bit_breaks_its_mac(
            bytes in proptest::collection::vec(any::<u8>(), 1..96),
            payload in proptest::collection::vec(any::<u32>().prop_map(f32::from_bits), 0..24),
            bit: usize,
        ) {
            tamper::<TransitionBatchHeader>(&bytes, &payload, bit)?;
            tamper::<WeightsHeader>(&bytes, &payload, bit)?;
            tamper::<Counters>(&bytes, &[], bit)?;
            tamper::<Pace>(&bytes, &[], bit)?;
            tamper::<Control>(&bytes, &[], bit)?;
            tamper::<RunInfo>(&bytes, &[], bit)?;
            tamper::<Acks>(&bytes, &[], bit)?;
        }
    }
}
