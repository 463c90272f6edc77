//! Ports with navfleet semantics on top of the services: run isolation (prefix), the join
//! handshake, a transition sender that never loses a transition uncounted, a validating
//! transition receiver, the weights broadcast, and leftover-file inspection.

use crate::error::ProtocolError;
use crate::payload::{
    AckEntry, Acks, Counters, RunInfo, TransitionBatchHeader, TransitionMeta, WeightsHeader,
    MAX_ACKS, MAX_BATCH,
};
use crate::services::{self, names, Limits};
use crate::PROTOCOL_VERSION;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::LoanError;
use iceoryx2::port::SendError;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::collections::HashMap;
use std::path::{Path as StdPath, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Longest accepted run prefix: iceoryx2 file names are limited to 255 bytes and carry the
/// prefix plus a service hash and suffixes.
pub const MAX_PREFIX_LEN: usize = 40;

/// Wall-clock now in ns since the Unix epoch (0 if the clock is before 1970).
pub fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Checks a run prefix: 1..=40 chars of `[A-Za-z0-9_.-]`.
pub fn validate_prefix(prefix: &str) -> Result<(), ProtocolError> {
    let bad = |reason| ProtocolError::InvalidPrefix {
        prefix: prefix.to_string(),
        reason,
    };
    if prefix.is_empty() {
        return Err(bad("must not be empty"));
    }
    if prefix.len() > MAX_PREFIX_LEN {
        return Err(bad("must be at most 40 characters"));
    }
    if !prefix
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    {
        return Err(bad("only A-Z, a-z, 0-9, '_', '-' and '.' are allowed"));
    }
    Ok(())
}

/// The iceoryx2 configuration of a run: built-in defaults (never a config file from the working
/// directory or home, which would make behaviour depend on where a process starts) with the
/// run's prefix on every shared-memory and file resource.
pub fn iox_config(prefix: &str) -> Result<Config, ProtocolError> {
    validate_prefix(prefix)?;
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| ProtocolError::InvalidPrefix {
            prefix: prefix.to_string(),
            reason: if matches!(e, SemanticStringError::ExceedsMaximumLength) {
                "too long for iceoryx2"
            } else {
                "rejected by iceoryx2"
            },
        })?;
    Ok(config)
}

/// The `config/iceoryx2.toml` text that lets the official `iox2` CLI, started in the directory
/// holding `config/`, see this run's services (`iox2` has no `--prefix` flag).
pub fn iox2_cli_config_toml(prefix: &str) -> String {
    format!("# Written by navfleet: run `iox2 service list` from the directory above config/.\n[global]\nprefix = \"{prefix}\"\n")
}

/// Creates a node for this run. Signal handling is left to the process (iceoryx2 would otherwise
/// swallow SIGTERM/SIGINT after a wait), and creating a node also cleans up resources of dead
/// nodes of the same prefix, which is what makes a restart after SIGKILL work.
pub fn create_node<S: Service>(prefix: &str, name: &str) -> Result<Node<S>, ProtocolError> {
    let config = iox_config(prefix)?;
    let node_name = NodeName::new(name).map_err(|e| ProtocolError::Service {
        service: "node",
        detail: format!("invalid node name {name:?}: {e:?}"),
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|source| ProtocolError::Node {
            name: name.to_string(),
            source,
        })
}

/// Files that iceoryx2 resources of `prefix` occupy in `/dev/shm` and under the iceoryx2 root
/// (`/tmp/iceoryx2`). After a clean shutdown of a run (and after dead-node cleanup) this is empty
/// except for the 16-byte `*.global_mgmt` marker, which iceoryx2 keeps by design.
pub fn leftover_files(prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &StdPath, prefix: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if path.is_dir() {
                walk(&path, prefix, out);
            } else if name.starts_with(prefix) && !name.ends_with(".global_mgmt") {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(StdPath::new("/dev/shm"), prefix, &mut out);
    walk(StdPath::new("/tmp/iceoryx2"), prefix, &mut out);
    out.sort();
    out
}

/// Removes every leftover file of `prefix`, including the `global_mgmt` marker. Only safe when no
/// process of the run is alive (the launcher calls it after all children have exited).
pub fn remove_run_files(prefix: &str) -> usize {
    let mut removed = 0;
    let mut files = leftover_files(prefix);
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                files.push(e.path());
            }
        }
    }
    files.sort();
    files.dedup();
    for f in files {
        if std::fs::remove_file(&f).is_ok() {
            removed += 1;
        }
    }
    removed
}

fn port_err(port: &'static str, service: &'static str) -> impl FnOnce(String) -> ProtocolError {
    move |detail| ProtocolError::Port {
        port,
        service,
        detail,
    }
}

fn io_err(op: &'static str, service: &'static str) -> impl FnOnce(String) -> ProtocolError {
    move |detail| ProtocolError::Io {
        op,
        service,
        detail,
    }
}

// ---------------------------------------------------------------------------------------------
// Join handshake
// ---------------------------------------------------------------------------------------------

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
) -> Result<(), ProtocolError> {
    if info.protocol_version != PROTOCOL_VERSION {
        return Err(ProtocolError::VersionMismatch {
            peer: format!("learner (pid {})", info.learner_pid),
            me,
            theirs: info.protocol_version,
            ours: PROTOCOL_VERSION,
        });
    }
    let mismatch = |what, theirs: String, ours: String| ProtocolError::ConfigMismatch {
        what,
        peer: format!("learner (pid {})", info.learner_pid),
        me,
        theirs,
        ours,
    };
    if info.obs_dim != expect.obs_dim {
        return Err(mismatch(
            "observation size",
            info.obs_dim.to_string(),
            expect.obs_dim.to_string(),
        ));
    }
    if info.n_actions != expect.n_actions {
        return Err(mismatch(
            "action count",
            info.n_actions.to_string(),
            expect.n_actions.to_string(),
        ));
    }
    if info.config_hash != expect.config_hash {
        return Err(mismatch(
            "config hash",
            format!("{:016x}", info.config_hash),
            format!("{:016x}", expect.config_hash),
        ));
    }
    Ok(())
}

/// Waits until the learner's [`RunInfo`] is visible (it is published with history 1), up to
/// `timeout`. Polls every 2 ms: joining happens once per process start.
pub fn wait_for_run_info<S: Service>(
    node: &Node<S>,
    prefix: &str,
    limits: &Limits,
    timeout: Duration,
) -> Result<RunInfo, ProtocolError> {
    let service = services::open_run_info(node, limits)?;
    let subscriber = service
        .subscriber_builder()
        .create()
        .map_err(|e| port_err("subscriber", names::RUN_INFO)(format!("{e:?}")))?;
    let start = Instant::now();
    loop {
        let mut latest = None;
        while let Some(sample) = subscriber
            .receive()
            .map_err(|e| io_err("receive", names::RUN_INFO)(format!("{e:?}")))?
        {
            latest = Some(*sample);
        }
        if let Some(info) = latest {
            return Ok(info);
        }
        if start.elapsed() >= timeout {
            return Err(ProtocolError::NoLearner {
                prefix: prefix.to_string(),
                waited_ms: timeout.as_millis() as u64,
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// The learner's side of the handshake: publishes its [`RunInfo`] and keeps it visible to
/// processes that join later.
#[derive(Debug)]
pub struct RunAnnouncer<S: Service> {
    publisher: Publisher<S, RunInfo, ()>,
    info: RunInfo,
}

impl<S: Service> RunAnnouncer<S> {
    /// Publishes `info` (history 1).
    pub fn new(node: &Node<S>, limits: &Limits, info: RunInfo) -> Result<Self, ProtocolError> {
        let service = services::open_run_info(node, limits)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| port_err("publisher", names::RUN_INFO)(format!("{e:?}")))?;
        publisher
            .send_copy(info)
            .map_err(|e| io_err("send", names::RUN_INFO)(format!("{e:?}")))?;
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

// ---------------------------------------------------------------------------------------------
// Transitions, actor side
// ---------------------------------------------------------------------------------------------

/// Counters of a [`TransitionSender`]. Invariant: `produced == delivered + dropped + pending`.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SenderStats {
    /// Transitions handed to [`TransitionSender::push`].
    pub produced: u64,
    /// Transitions placed in the learner's queue.
    pub delivered: u64,
    /// Transitions given up after `send_timeout` (no subscriber had room), counted, never silent.
    pub dropped: u64,
    /// Batches delivered.
    pub batches: u64,
    /// Batches dropped.
    pub dropped_batches: u64,
    /// Send attempts that found the queue full (backpressure events).
    pub retries: u64,
    /// Time spent inside flush (copy, send, retries), ns.
    pub transport_ns: u64,
    /// Delivered transitions the learner had not acknowledged when [`TransitionSender::finish`]
    /// gave up waiting (possibly lost with the queue); part of `delivered`.
    pub unacknowledged: u64,
}

/// Sends transitions in batches of up to [`MAX_BATCH`] and accounts for every one of them.
///
/// A batch that reaches no subscriber (the learner's queue is full, or the learner's subscriber
/// has not attached this publisher yet) is retried with a short backoff until `send_timeout`;
/// only then is it counted as dropped. This gives lossless delivery with bounded backpressure:
/// a slow learner slows the actors down, a dead one cannot hang them.
#[derive(Debug)]
pub struct TransitionSender<S: Service> {
    publisher: Publisher<S, [f32], TransitionBatchHeader>,
    notifier: Notifier<S>,
    header: TransitionBatchHeader,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    obs_dim: usize,
    batch_len: usize,
    send_timeout: Duration,
    stats: SenderStats,
    acks: Subscriber<S, Acks, ()>,
}

impl<S: Service> TransitionSender<S> {
    /// Creates the publisher for actor `actor_id`. `batch_len` transitions (1..=MAX_BATCH) make
    /// one message.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        node: &Node<S>,
        limits: &Limits,
        actor_id: u32,
        incarnation: u64,
        config_hash: u64,
        obs_dim: usize,
        batch_len: usize,
        send_timeout: Duration,
    ) -> Result<Self, ProtocolError> {
        if batch_len == 0 || batch_len > MAX_BATCH {
            return Err(ProtocolError::InvalidBatch(format!(
                "batch length {batch_len} must be in 1..={MAX_BATCH}"
            )));
        }
        if obs_dim == 0 {
            return Err(ProtocolError::InvalidBatch(
                "observation size 0 is not allowed".into(),
            ));
        }
        let service = services::open_transitions(node, limits)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(2 * MAX_BATCH * obs_dim)
            .allocation_strategy(AllocationStrategy::Static)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| port_err("publisher", names::TRANSITIONS)(format!("{e:?}")))?;
        let notifier = services::open_transitions_event(node, limits)?
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", names::TRANSITIONS_EVENT)(format!("{e:?}")))?;
        let acks = services::open_acks(node, limits)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("subscriber", names::ACKS)(format!("{e:?}")))?;
        let header = TransitionBatchHeader {
            protocol_version: PROTOCOL_VERSION,
            actor_id,
            config_hash,
            incarnation,
            obs_dim: obs_dim as u32,
            ..Default::default()
        };
        Ok(Self {
            publisher,
            notifier,
            header,
            obs: Vec::with_capacity(MAX_BATCH * obs_dim),
            next_obs: Vec::with_capacity(MAX_BATCH * obs_dim),
            obs_dim,
            batch_len,
            send_timeout,
            stats: SenderStats::default(),
            acks,
        })
    }

    /// How many of this sender's transitions the learner has acknowledged (latest receipt).
    pub fn acknowledged(&self) -> Result<Option<u64>, ProtocolError> {
        let mut latest = None;
        while let Some(s) = self
            .acks
            .receive()
            .map_err(|e| io_err("receive", names::ACKS)(format!("{e:?}")))?
        {
            let a: &Acks = &s;
            let (id, inc) = (self.header.actor_id, self.header.incarnation);
            latest = Some(
                a.entries[..(a.len as usize).min(MAX_ACKS)]
                    .iter()
                    .find(|e| e.actor_id == id && e.incarnation == inc)
                    .map(|e| e.transitions)
                    .unwrap_or(0),
            );
        }
        Ok(latest)
    }

    /// Flushes, then waits up to `timeout` until the learner has acknowledged every delivered
    /// transition. Call before a clean exit. What stays unacknowledged is reported in
    /// [`SenderStats::unacknowledged`].
    pub fn finish(&mut self, timeout: Duration) -> Result<SenderStats, ProtocolError> {
        self.flush()?;
        let start = Instant::now();
        let mut acked = 0;
        loop {
            if let Some(a) = self.acknowledged()? {
                acked = a;
            }
            if acked >= self.stats.delivered || start.elapsed() >= timeout {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        self.stats.unacknowledged = self.stats.delivered.saturating_sub(acked);
        Ok(self.stats)
    }

    /// Current counters.
    pub fn stats(&self) -> SenderStats {
        self.stats
    }

    /// Puts another protocol version into every batch header. Only for tests of the learner's
    /// refusal path; a real actor never calls it.
    #[doc(hidden)]
    pub fn override_protocol_version(&mut self, version: u32) {
        self.header.protocol_version = version;
    }

    /// Transitions buffered but not yet flushed.
    pub fn pending(&self) -> usize {
        self.header.len as usize
    }

    /// Adds one transition; flushes when the batch is full.
    pub fn push(
        &mut self,
        meta: TransitionMeta,
        obs: &[f32],
        next_obs: &[f32],
    ) -> Result<(), ProtocolError> {
        if obs.len() != self.obs_dim || next_obs.len() != self.obs_dim {
            return Err(ProtocolError::InvalidBatch(format!(
                "observation lengths {} and {} differ from the run's observation size {}",
                obs.len(),
                next_obs.len(),
                self.obs_dim
            )));
        }
        let i = self.header.len as usize;
        self.header.meta[i] = meta;
        self.header.len += 1;
        self.obs.extend_from_slice(obs);
        self.next_obs.extend_from_slice(next_obs);
        self.stats.produced += 1;
        if self.header.len as usize >= self.batch_len {
            self.flush()?;
        }
        Ok(())
    }

    /// Sends the pending batch (if any). Returns whether it was delivered (`true` also when
    /// nothing was pending).
    pub fn flush(&mut self) -> Result<bool, ProtocolError> {
        let len = self.header.len as usize;
        if len == 0 {
            return Ok(true);
        }
        let start = Instant::now();
        let mut backoff = Backoff::default();
        let delivered = loop {
            match self.try_send() {
                Ok(n) if n > 0 => break true,
                Ok(_) | Err(SendOutcome::Full) => {}
                Err(SendOutcome::Fatal(e)) => return Err(e),
            }
            if start.elapsed() >= self.send_timeout {
                break false;
            }
            self.stats.retries += 1;
            backoff.wait();
        };
        if delivered {
            self.stats.delivered += len as u64;
            self.stats.batches += 1;
            // A lost wake-up only delays the learner until its wait times out.
            let _ = self.notifier.notify();
        } else {
            self.stats.dropped += len as u64;
            self.stats.dropped_batches += 1;
        }
        self.header.batch_seq += 1;
        self.header.len = 0;
        self.obs.clear();
        self.next_obs.clear();
        self.stats.transport_ns += start.elapsed().as_nanos() as u64;
        Ok(delivered)
    }

    fn try_send(&mut self) -> Result<usize, SendOutcome> {
        let len = self.header.len as usize;
        let n = len * self.obs_dim;
        let mut sample = match self.publisher.loan_slice_uninit(2 * n) {
            Ok(s) => s,
            // All chunks are in flight (the learner holds them): that is backpressure too.
            Err(LoanError::OutOfMemory) | Err(LoanError::ExceedsMaxLoans) => {
                return Err(SendOutcome::Full)
            }
            Err(e) => {
                return Err(SendOutcome::Fatal(io_err("loan", names::TRANSITIONS)(
                    format!("{e:?}"),
                )))
            }
        };
        *sample.user_header_mut() = self.header;
        let payload = sample.payload_mut();
        for (dst, src) in payload[..n].iter_mut().zip(&self.obs) {
            dst.write(*src);
        }
        for (dst, src) in payload[n..].iter_mut().zip(&self.next_obs) {
            dst.write(*src);
        }
        // SAFETY: all 2n elements were written just above.
        let sample = unsafe { sample.assume_init() };
        match sample.send() {
            Ok(n) => Ok(n),
            Err(SendError::LoanError(_)) | Err(SendError::UnableToDeliver) => {
                Err(SendOutcome::Full)
            }
            Err(e) => Err(SendOutcome::Fatal(io_err("send", names::TRANSITIONS)(
                format!("{e:?}"),
            ))),
        }
    }
}

enum SendOutcome {
    Full,
    Fatal(ProtocolError),
}

/// Spin briefly, then yield, then sleep with growing steps up to 1 ms: cheap when the queue
/// frees quickly, and no busy loop stealing one of two cores when the learner is slow.
#[derive(Debug, Default)]
struct Backoff {
    n: u32,
}

impl Backoff {
    fn wait(&mut self) {
        self.n += 1;
        if self.n <= 16 {
            std::thread::yield_now();
        } else {
            let us = (20u64 << (self.n - 16).min(6)).min(1000);
            std::thread::sleep(Duration::from_micros(us));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Transitions, learner side
// ---------------------------------------------------------------------------------------------

/// One validated batch: its header and its two observation blocks.
#[derive(Debug, Clone, Copy)]
pub struct BatchView<'a> {
    /// The batch header (metadata of every transition).
    pub header: &'a TransitionBatchHeader,
    /// `len * obs_dim` observations.
    pub obs: &'a [f32],
    /// `len * obs_dim` successor observations.
    pub next_obs: &'a [f32],
}

impl<'a> BatchView<'a> {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.header.len as usize
    }
    /// Whether the batch is empty (never true for a validated batch).
    pub fn is_empty(&self) -> bool {
        self.header.len == 0
    }
    /// The i-th transition: metadata, observation, successor observation.
    pub fn get(&self, i: usize) -> (&'a TransitionMeta, &'a [f32], &'a [f32]) {
        let d = self.header.obs_dim as usize;
        (
            &self.header.meta[i],
            &self.obs[i * d..(i + 1) * d],
            &self.next_obs[i * d..(i + 1) * d],
        )
    }
}

/// Counters of a [`TransitionReceiver`].
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ReceiverStats {
    /// Batches accepted.
    pub batches: u64,
    /// Transitions accepted.
    pub transitions: u64,
    /// Batches refused (wrong version, config hash, or malformed).
    pub refused_batches: u64,
    /// Transitions in refused batches.
    pub refused: u64,
    /// Batches missing according to per-actor `batch_seq` gaps (dropped by the actor, which
    /// counts their transitions).
    pub missing_batches: u64,
}

/// Receives and validates transition batches from all actors.
#[derive(Debug)]
pub struct TransitionReceiver<S: Service> {
    subscriber: Subscriber<S, [f32], TransitionBatchHeader>,
    listener: Listener<S>,
    config_hash: u64,
    obs_dim: u32,
    next_seq: HashMap<(u32, u64), u64>,
    stats: ReceiverStats,
    last_refusal: Option<String>,
    acks_publisher: Publisher<S, Acks, ()>,
    /// (actor, incarnation) -> (transitions received, last activity tick).
    received: HashMap<(u32, u64), (u64, u64)>,
    activity: u64,
    acks_dirty: bool,
    last_ack: Instant,
}

impl<S: Service> TransitionReceiver<S> {
    /// Subscribes to the transitions of a run with `config_hash` and `obs_dim`.
    pub fn new(
        node: &Node<S>,
        limits: &Limits,
        config_hash: u64,
        obs_dim: u32,
    ) -> Result<Self, ProtocolError> {
        let service = services::open_transitions(node, limits)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(limits.transition_queue)
            .create()
            .map_err(|e| port_err("subscriber", names::TRANSITIONS)(format!("{e:?}")))?;
        let listener = services::open_transitions_event(node, limits)?
            .listener_builder()
            .create()
            .map_err(|e| port_err("listener", names::TRANSITIONS_EVENT)(format!("{e:?}")))?;
        let acks_publisher = services::open_acks(node, limits)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err("publisher", names::ACKS)(format!("{e:?}")))?;
        // Attach to publishers that already exist, so their first batches are not discarded.
        let _ = subscriber.update_connections();
        Ok(Self {
            acks_publisher,
            received: HashMap::new(),
            activity: 0,
            acks_dirty: false,
            last_ack: Instant::now(),
            subscriber,
            listener,
            config_hash,
            obs_dim,
            next_seq: HashMap::new(),
            stats: ReceiverStats::default(),
            last_refusal: None,
        })
    }

    /// Current counters.
    pub fn stats(&self) -> ReceiverStats {
        self.stats
    }

    /// The reason for the most recent refusal (names the actor and both values), taken.
    pub fn take_last_refusal(&mut self) -> Option<String> {
        self.last_refusal.take()
    }

    /// Blocks until an actor signals a new batch or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), ProtocolError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|e| io_err("wait", names::TRANSITIONS_EVENT)(format!("{e:?}")))
    }

    /// Drains every queued batch, calling `f` for each valid one. Returns the number of
    /// transitions accepted in this call.
    pub fn drain(&mut self, mut f: impl FnMut(BatchView<'_>)) -> Result<u64, ProtocolError> {
        let mut accepted = 0;
        loop {
            let sample: Option<Sample<S, [f32], TransitionBatchHeader>> = self
                .subscriber
                .receive()
                .map_err(|e| io_err("receive", names::TRANSITIONS)(format!("{e:?}")))?;
            let Some(sample) = sample else { break };
            let header = sample.user_header();
            self.activity += 1;
            let entry = self
                .received
                .entry((header.actor_id, header.incarnation))
                .or_insert((0, 0));
            entry.0 += (header.len as u64).min(MAX_BATCH as u64);
            entry.1 = self.activity;
            self.acks_dirty = true;
            match self.validate(header, sample.payload().len()) {
                Ok(()) => {
                    let key = (header.actor_id, header.incarnation);
                    let expected = self.next_seq.get(&key).copied().unwrap_or(0);
                    if header.batch_seq > expected {
                        self.stats.missing_batches += header.batch_seq - expected;
                    }
                    self.next_seq.insert(key, header.batch_seq + 1);
                    let n = header.len as usize * header.obs_dim as usize;
                    let payload = sample.payload();
                    f(BatchView {
                        header,
                        obs: &payload[..n],
                        next_obs: &payload[n..2 * n],
                    });
                    self.stats.batches += 1;
                    self.stats.transitions += header.len as u64;
                    accepted += header.len as u64;
                }
                Err(reason) => {
                    self.stats.refused_batches += 1;
                    self.stats.refused += header.len.min(MAX_BATCH as u32) as u64;
                    self.last_refusal = Some(reason);
                }
            }
        }
        if (self.acks_dirty && self.last_ack.elapsed() >= Duration::from_millis(2))
            || self.last_ack.elapsed() >= Duration::from_millis(50)
        {
            self.publish_acks()?;
        }
        Ok(accepted)
    }

    /// Publishes the receipt of every actor incarnation heard from (the most recently active
    /// [`MAX_ACKS`] of them). [`Self::drain`] does this every few ms on its own.
    pub fn publish_acks(&mut self) -> Result<(), ProtocolError> {
        type Entry<'a> = (&'a (u32, u64), &'a (u64, u64));
        let mut entries: Vec<Entry<'_>> = self.received.iter().collect();
        entries.sort_by_key(|(_, (_, tick))| std::cmp::Reverse(*tick));
        let mut acks = Acks {
            protocol_version: PROTOCOL_VERSION,
            ..Default::default()
        };
        for (slot, ((actor_id, incarnation), (transitions, _))) in
            acks.entries.iter_mut().zip(entries.iter())
        {
            *slot = AckEntry {
                actor_id: *actor_id,
                _reserved: 0,
                incarnation: *incarnation,
                transitions: *transitions,
            };
        }
        acks.len = entries.len().min(MAX_ACKS) as u32;
        if self.received.len() > 4 * MAX_ACKS {
            // Forget long-gone incarnations (restarted actors) so the map stays bounded.
            let keep: std::collections::HashSet<(u32, u64)> =
                entries.iter().take(MAX_ACKS).map(|(k, _)| **k).collect();
            self.received.retain(|k, _| keep.contains(k));
        }
        self.acks_publisher
            .send_copy(acks)
            .map_err(|e| io_err("send", names::ACKS)(format!("{e:?}")))?;
        self.acks_dirty = false;
        self.last_ack = Instant::now();
        Ok(())
    }

    fn validate(&self, h: &TransitionBatchHeader, payload_len: usize) -> Result<(), String> {
        let who = format!("actor {} (incarnation {})", h.actor_id, h.incarnation);
        if h.protocol_version != PROTOCOL_VERSION {
            return Err(format!(
                "refused batch from {who}: protocol version mismatch: actor has {}, learner has {}",
                h.protocol_version, PROTOCOL_VERSION
            ));
        }
        if h.config_hash != self.config_hash {
            return Err(format!(
                "refused batch from {who}: config hash mismatch: actor has {:016x}, learner has {:016x}",
                h.config_hash, self.config_hash
            ));
        }
        if h.obs_dim != self.obs_dim {
            return Err(format!(
                "refused batch from {who}: observation size mismatch: actor has {}, learner has {}",
                h.obs_dim, self.obs_dim
            ));
        }
        if h.len == 0 || h.len as usize > MAX_BATCH {
            return Err(format!(
                "refused batch from {who}: length {} not in 1..={MAX_BATCH}",
                h.len
            ));
        }
        let want = 2 * h.len as usize * h.obs_dim as usize;
        if payload_len != want {
            return Err(format!(
                "refused batch from {who}: payload has {payload_len} values, header implies {want}"
            ));
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// Weights broadcast
// ---------------------------------------------------------------------------------------------

/// The learner's weights publisher (fixed parameter count, static allocation).
#[derive(Debug)]
pub struct WeightsPublisher<S: Service> {
    publisher: Publisher<S, [f32], WeightsHeader>,
    notifier: Notifier<S>,
    n_params: usize,
}

impl<S: Service> WeightsPublisher<S> {
    /// Creates the publisher for `n_params` parameters.
    pub fn new(node: &Node<S>, limits: &Limits, n_params: usize) -> Result<Self, ProtocolError> {
        let service = services::open_weights(node, limits)?;
        let publisher = service
            .publisher_builder()
            .initial_max_slice_len(n_params.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err("publisher", names::WEIGHTS)(format!("{e:?}")))?;
        let notifier = services::open_weights_event(node, limits)?
            .notifier_builder()
            .create()
            .map_err(|e| port_err("notifier", names::WEIGHTS_EVENT)(format!("{e:?}")))?;
        Ok(Self {
            publisher,
            notifier,
            n_params,
        })
    }

    /// Publishes `params` with `header` (its `protocol_version`, `n_params` and
    /// `published_unix_ns` are filled in here). Never blocks on subscribers (safe overflow).
    pub fn publish(&self, mut header: WeightsHeader, params: &[f32]) -> Result<(), ProtocolError> {
        if params.len() != self.n_params {
            return Err(ProtocolError::InvalidBatch(format!(
                "weights have {} parameters, the publisher was created for {}",
                params.len(),
                self.n_params
            )));
        }
        // Stamped before the copy: latency figures include loan, copy and send.
        header.published_unix_ns = unix_ns();
        let mut sample = self
            .publisher
            .loan_slice_uninit(params.len())
            .map_err(|e| io_err("loan", names::WEIGHTS)(format!("{e:?}")))?;
        header.protocol_version = PROTOCOL_VERSION;
        header.n_params = params.len() as u64;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_slice(params);
        sample
            .send()
            .map_err(|e| io_err("send", names::WEIGHTS)(format!("{e:?}")))?;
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
}

impl<S: Service> WeightsSubscriber<S> {
    /// Subscribes to the weights broadcast.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, ProtocolError> {
        let service = services::open_weights(node, limits)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| port_err("subscriber", names::WEIGHTS)(format!("{e:?}")))?;
        let listener = services::open_weights_event(node, limits)?
            .listener_builder()
            .create()
            .map_err(|e| port_err("listener", names::WEIGHTS_EVENT)(format!("{e:?}")))?;
        Ok(Self {
            subscriber,
            listener,
        })
    }

    /// Returns the newest weights if any arrived since the last call, without waiting.
    pub fn latest(&self) -> Result<Option<Sample<S, [f32], WeightsHeader>>, ProtocolError> {
        let mut latest = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| io_err("receive", names::WEIGHTS)(format!("{e:?}")))?
        {
            latest = Some(s);
        }
        Ok(latest)
    }

    /// Blocks until the learner signals a publication or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), ProtocolError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|e| io_err("wait", names::WEIGHTS_EVENT)(format!("{e:?}")))
    }
}

/// Checks received weights against the layout an actor was built for.
pub fn check_weights(
    header: &WeightsHeader,
    n_values: usize,
    layout_hash: u64,
    n_params: usize,
) -> Result<(), ProtocolError> {
    if header.protocol_version != PROTOCOL_VERSION {
        return Err(ProtocolError::VersionMismatch {
            peer: "learner (weights)".into(),
            me: "actor",
            theirs: header.protocol_version,
            ours: PROTOCOL_VERSION,
        });
    }
    let mismatch = |what, theirs: String, ours: String| ProtocolError::ConfigMismatch {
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
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Counters
// ---------------------------------------------------------------------------------------------

/// Publishes one process's [`Counters`] (latest wins).
#[derive(Debug)]
pub struct CountersPublisher<S: Service> {
    publisher: Publisher<S, Counters, ()>,
    heartbeat: u64,
}

impl<S: Service> CountersPublisher<S> {
    /// Creates the publisher.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, ProtocolError> {
        let service = services::open_counters(node, limits)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| port_err("publisher", names::COUNTERS)(format!("{e:?}")))?;
        Ok(Self {
            publisher,
            heartbeat: 0,
        })
    }

    /// Publishes `c` (heartbeat, time and protocol version are filled in here).
    pub fn publish(&mut self, mut c: Counters) -> Result<(), ProtocolError> {
        self.heartbeat += 1;
        c.heartbeat = self.heartbeat;
        c.unix_ns = unix_ns();
        c.protocol_version = PROTOCOL_VERSION;
        self.publisher
            .send_copy(c)
            .map(|_| ())
            .map_err(|e| io_err("send", names::COUNTERS)(format!("{e:?}")))
    }
}

/// Reads the latest [`Counters`] of every process of a run.
#[derive(Debug)]
pub struct CountersReader<S: Service> {
    subscriber: Subscriber<S, Counters, ()>,
    latest: HashMap<(u32, u32, u64), Counters>,
}

impl<S: Service> CountersReader<S> {
    /// Subscribes to the counters service.
    pub fn new(node: &Node<S>, limits: &Limits) -> Result<Self, ProtocolError> {
        let service = services::open_counters(node, limits)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .map_err(|e| port_err("subscriber", names::COUNTERS)(format!("{e:?}")))?;
        Ok(Self {
            subscriber,
            latest: HashMap::new(),
        })
    }

    /// Receives all pending records and returns the latest per (role, id, incarnation), sorted.
    pub fn poll(&mut self) -> Result<Vec<Counters>, ProtocolError> {
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(|e| io_err("receive", names::COUNTERS)(format!("{e:?}")))?
        {
            let c = *s;
            self.latest.insert((c.role, c.id, c.incarnation), c);
        }
        let mut v: Vec<Counters> = self.latest.values().copied().collect();
        v.sort_by_key(|c| (c.role, c.id, c.incarnation));
        Ok(v)
    }
}
