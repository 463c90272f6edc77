//! The learner's ingest thread: receives transition batches over iceoryx2, announces the run
//! (the join handshake) once its subscriber exists, validates every record against the run
//! (refusals counted per reason), rebuilds finished training episodes from the valid records for
//! the episode log and the episode-length stop condition, and stages them for the update thread,
//! leaving batches in iceoryx2's queues (backpressure) while staging is full.

use anyhow::{Context, Result};
use navfleet_core::episode_log::{EpisodeLog, Episodes};
use navfleet_protocol::{self as proto, Ipc, Limits, RunInfo};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use crate::ingest::{validate, IngestBounds, IngestHandle, RefusalReason, Refusals, TransitionRef};

/// Counters the ingest thread shares with the update thread.
#[derive(Debug)]
pub(crate) struct IngestStats {
    pub(crate) transitions: AtomicU64,
    pub(crate) batches: AtomicU64,
    pub(crate) refused: AtomicU64,
    pub(crate) missing_batches: AtomicU64,
    pub(crate) backpressure_waits: AtomicU64,
    /// Mean length and return of the last 100 training episodes over all actors (f32 bits),
    /// reconstructed from the transition stream: the LiDAR-spec study's saturation criterion
    /// (its Fig. 3) is about the last 100 episodes of the run, not of one actor.
    episode_len_avg: AtomicU32,
    episode_return_avg: AtomicU32,
    /// Training episodes finished (this incarnation).
    pub(crate) episodes: AtomicU64,
    /// The ingest thread's own CPU time, ns (updated every 20 ms; `phases.rs`).
    pub(crate) cpu_ns: AtomicU64,
}

impl Default for IngestStats {
    fn default() -> Self {
        Self {
            transitions: AtomicU64::new(0),
            batches: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            missing_batches: AtomicU64::new(0),
            backpressure_waits: AtomicU64::new(0),
            episode_len_avg: AtomicU32::new(f32::NAN.to_bits()),
            episode_return_avg: AtomicU32::new(f32::NAN.to_bits()),
            episodes: AtomicU64::new(0),
            cpu_ns: AtomicU64::new(0),
        }
    }
}

impl IngestStats {
    /// Transitions received so far.
    pub(crate) fn received(&self) -> u64 {
        self.transitions.load(Ordering::Relaxed)
    }

    /// Mean length and return of the run's last 100 training episodes (NaN before the first).
    pub(crate) fn episode_means(&self) -> (f32, f32) {
        (
            f32::from_bits(self.episode_len_avg.load(Ordering::Relaxed)),
            f32::from_bits(self.episode_return_avg.load(Ordering::Relaxed)),
        )
    }
}

/// What the ingest thread needs; [`IngestThread::spawn`] starts it and waits until its
/// subscriber exists and the run is announced.
#[derive(Debug)]
pub(crate) struct IngestThread {
    pub(crate) prefix: String,
    pub(crate) limits: Limits,
    pub(crate) info: RunInfo,
    /// Where records go; `None` counts only (`launcher bench`).
    pub(crate) handle: Option<IngestHandle>,
    pub(crate) max_staged: usize,
    pub(crate) stats: Arc<IngestStats>,
    pub(crate) stop: Arc<AtomicBool>,
    pub(crate) episode_log: EpisodeLog,
    /// What a record must satisfy (the run's actors, worlds, dimensions and magnitudes).
    pub(crate) bounds: IngestBounds,
    /// Where refusals are counted per reason (shared with the staging handle).
    pub(crate) refusals: Arc<Refusals>,
}

/// The latest validation refusal not yet printed, and how many refusals since the last line.
#[derive(Debug, Default)]
struct RefusalLog {
    latest: Option<String>,
    since: u64,
    last_line: Option<Instant>,
}

impl RefusalLog {
    fn note(&mut self, msg: impl FnOnce() -> String, n: u64) {
        if self.latest.is_none() {
            self.latest = Some(msg());
        }
        self.since += n;
    }

    /// At most one stderr line per second: a hostile or broken peer cannot flood the log.
    fn maybe_print(&mut self) {
        if self.since == 0
            || self
                .last_line
                .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        if let Some(msg) = self.latest.take() {
            navfleet_core::elog!("learner: {} record(s) refused, e.g. {msg}", self.since);
        }
        self.since = 0;
        self.last_line = Some(Instant::now());
    }
}

/// Ports of the ingest thread.
struct Ports {
    _node: iceoryx2::node::Node<Ipc>,
    rx: proto::TransitionReceiver<Ipc>,
    announcer: proto::RunAnnouncer<Ipc>,
}

impl IngestThread {
    /// Starts the thread; returns once the run is announced (or with the setup error).
    pub(crate) fn spawn(self) -> Result<std::thread::JoinHandle<Result<()>>> {
        let (ready_tx, ready_rx) = mpsc::channel();
        let join = std::thread::Builder::new()
            .name("ingest".into())
            .spawn(move || self.run(ready_tx))
            .context("spawning the ingest thread")?;
        ready_rx
            .recv()
            .context("ingest thread died during setup")?
            .context("ingest setup")?;
        Ok(join)
    }

    fn setup(&self) -> Result<Ports> {
        let node = proto::create_node::<Ipc>(&self.prefix, "learner-ingest")?;
        let rx = proto::TransitionReceiver::new(
            &node,
            &self.limits,
            self.info.config_hash,
            self.info.obs_dim,
            self.info.incarnation,
        )
        .context("subscribing to transitions")?;
        // Announce only once the subscriber exists, so actors' first batches have a receiver.
        let announcer = proto::RunAnnouncer::new(&node, &self.limits, self.info)
            .context("announcing the run")?;
        Ok(Ports {
            _node: node,
            rx,
            announcer,
        })
    }

    fn run(mut self, ready: mpsc::Sender<Result<()>>) -> Result<()> {
        let mut ports = match self.setup() {
            Ok(p) => {
                let _ = ready.send(Ok(()));
                p
            }
            Err(e) => {
                // The setup error goes to the spawner, which reports it with its context.
                let _ = ready.send(Err(e));
                return Ok(());
            }
        };
        let mut last_tick = Instant::now();
        let mut draining_after_stop = 0;
        let mut episodes = Episodes::default();
        let mut finished = Vec::new();
        let mut refusal_log = RefusalLog::default();
        let mut valid = Vec::with_capacity(proto::MAX_BATCH);
        loop {
            if self.stop.load(Ordering::Relaxed) {
                // Keep receiving briefly after a stop so actors finishing in order are
                // acknowledged.
                draining_after_stop += 1;
                if draining_after_stop > 200 {
                    break;
                }
            }
            // Backpressure: while the update loop has not taken the staged records, leave the
            // batches in iceoryx2's queues; full queues slow the actors down instead of dropping.
            if let Some(h) = &self.handle {
                if h.staged() >= self.max_staged {
                    self.stats
                        .backpressure_waits
                        .fetch_add(1, Ordering::Relaxed);
                    std::thread::sleep(Duration::from_micros(200));
                    continue;
                }
            }
            let n = Receive {
                bounds: &self.bounds,
                refusals: &self.refusals,
                handle: self.handle.as_ref(),
                episodes: &mut episodes,
                finished: &mut finished,
                log: &mut refusal_log,
                valid: &mut valid,
                received: &self.stats.transitions,
            }
            .drain(&mut ports.rx)?;
            refusal_log.maybe_print();
            let s = ports.rx.stats();
            for (len, ret) in finished.drain(..) {
                self.episode_log.push(len, ret, s.transitions)?;
            }
            self.episode_log.maybe_flush()?;
            self.publish_stats(&s, &episodes);
            if let Some(r) = ports.rx.take_last_refusal() {
                navfleet_core::elog!("learner: {r}");
            }
            if last_tick.elapsed() >= Duration::from_millis(20) {
                ports.announcer.tick();
                self.stats
                    .cpu_ns
                    .store(super::phases::thread_cpu_ns(), Ordering::Relaxed);
                last_tick = Instant::now();
            }
            if n == 0 {
                ports.rx.wait(Duration::from_millis(5))?;
            }
        }
        self.episode_log.finish(ports.rx.stats().transitions)?;
        Ok(())
    }

    fn publish_stats(&self, s: &proto::ReceiverStats, episodes: &Episodes) {
        let st = &self.stats;
        st.episodes.store(episodes.total(), Ordering::Relaxed);
        let (len, ret) = episodes.means();
        st.episode_len_avg.store(len.to_bits(), Ordering::Relaxed);
        st.episode_return_avg
            .store(ret.to_bits(), Ordering::Relaxed);
        // `transitions` is counted per batch as it is staged (`Receive::drain`); it equals
        // `s.transitions` here.
        debug_assert_eq!(st.transitions.load(Ordering::Relaxed), s.transitions);
        st.batches.store(s.batches, Ordering::Relaxed);
        st.refused.store(s.refused, Ordering::Relaxed);
        st.missing_batches
            .store(s.missing_batches, Ordering::Relaxed);
    }
}

/// What one drain of the transition queue works with.
struct Receive<'a> {
    bounds: &'a IngestBounds,
    refusals: &'a Refusals,
    handle: Option<&'a IngestHandle>,
    episodes: &'a mut Episodes,
    finished: &'a mut Vec<(u32, f64)>,
    log: &'a mut RefusalLog,
    /// Indices of the valid records of the current batch (reused).
    valid: &'a mut Vec<usize>,
    /// Transitions of accepted batches (`IngestStats::transitions`), counted before staging.
    received: &'a AtomicU64,
}

/// Record `i` of a batch as the learner's borrowed transition.
fn record<'b>(b: &proto::BatchView<'b>, i: usize) -> TransitionRef<'b> {
    let (m, obs, next_obs) = b.get(i);
    TransitionRef {
        actor_id: b.header.actor_id,
        env_index: m.env_index,
        seq: m.seq,
        policy_version: m.policy_version,
        obs,
        action: m.action,
        command: m.command,
        reward: m.reward,
        terminated: m.terminated(),
        truncated: m.truncated(),
        next_obs,
        behaviour_log_prob: m.behaviour_log_prob,
    }
}

impl Receive<'_> {
    /// Drains what has arrived: every record validated (refusals counted per reason), episode
    /// bookkeeping for the valid ones only, keyed by their validated (actor, incarnation, env),
    /// then one staging lock per IPC batch.
    fn drain(self, rx: &mut proto::TransitionReceiver<Ipc>) -> Result<u64> {
        let Receive {
            bounds,
            refusals,
            handle,
            episodes,
            finished,
            log,
            valid,
            received,
        } = self;
        let n = rx.drain(|b| {
            let h = b.header;
            // Counted as received *before* anything of it is staged: the update thread may
            // take the staged records and update at once, and the pacing level it sends next
            // must not say fewer env steps were received than it trained on (a stale count
            // granted a lock-step actor a second step with the old weights: a policy lag of 1).
            received.fetch_add(b.len() as u64, Ordering::Relaxed);
            if h.actor_id >= bounds.max_actors {
                refusals.count(RefusalReason::ActorId, b.len() as u64);
                log.note(
                    || {
                        format!(
                            "batch of actor {} (incarnation {}): actor_id not below run.max_actors = {}",
                            h.actor_id, h.incarnation, bounds.max_actors
                        )
                    },
                    b.len() as u64,
                );
                return;
            }
            valid.clear();
            for i in 0..b.len() {
                let flags = b.header.meta[i].flags;
                if flags & !(proto::FLAG_TERMINATED | proto::FLAG_TRUNCATED) != 0 {
                    refusals.count(RefusalReason::Flags, 1);
                    log.note(
                        || format!("actor {} (incarnation {}): unknown flags {flags:#x}", h.actor_id, h.incarnation),
                        1,
                    );
                    continue;
                }
                let t = record(&b, i);
                if let Err(e) = validate(&t, bounds) {
                    if let Some(r) = e.reason() {
                        refusals.count(r, 1);
                    }
                    log.note(|| format!("{e} (incarnation {})", h.incarnation), 1);
                    continue;
                }
                let key = (h.actor_id, h.incarnation, t.env_index);
                if let Some(ep) = episodes.record(key, t.reward, t.terminated || t.truncated) {
                    finished.push(ep);
                }
                valid.push(i);
            }
            if let Some(handle) = handle {
                handle.stage_validated(valid.iter().map(|&i| record(&b, i)));
            }
        })?;
        Ok(n)
    }
}
