//! The learner process: setup (config, learner or resume, ports), join (the ingest thread
//! subscribes, then announces the run; initial weights), the training loop, and an orderly
//! shutdown (drain, final checkpoint and metrics, summary line). `main.rs` only parses flags.

mod ingest_thread;
mod periodic_eval;
mod phases;

use anyhow::{Context, Result};
use navfleet_core::config::{Algo, RunConfig};
use navfleet_core::policy::NetworkLayout;
use navfleet_core::signals;
use navfleet_protocol::{self as proto, role, Counters, Ipc, Limits, RunInfo};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::{Learner, MetricsWriter};
use ingest_thread::{IngestStats, IngestThread};
use periodic_eval::{EvalStamp, PeriodicEval};
use phases::{Phase, PhaseClock};

/// The learner process's command line. Normally started by `launcher`, which passes these.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "learner", version)]
pub struct LearnerArgs {
    /// Resolved run config (written by the launcher into the run directory).
    #[arg(long)]
    pub config: PathBuf,
    /// iceoryx2 run prefix.
    #[arg(long)]
    pub prefix: String,
    /// Run directory (metrics, checkpoints, evaluations).
    #[arg(long)]
    pub run_dir: PathBuf,
    /// Resume from the latest checkpoint in `<run-dir>/checkpoints` if there is one.
    #[arg(long)]
    pub resume: bool,
    /// Consume and count transitions without training (the `launcher bench` fleet measurement).
    #[arg(long)]
    pub consume_only: bool,
    /// Inherited pipe holding the run's secret (the launcher passes it; required).
    #[arg(long)]
    pub secret_fd: Option<i32>,
}

/// Runs the learner until a stop (signal or the launcher's stop command).
pub fn run(args: LearnerArgs) -> Result<()> {
    signals::install();
    proto::auth::install(proto::auth::read_secret_fd(args.secret_fd, "learner")?)?;
    let mut p = LearnerProcess::setup(args)?;
    p.join()?;
    let reason = p.train_loop()?;
    let diverged = p.learner.diverged().map(str::to_owned);
    p.shutdown(reason)?;
    match diverged {
        // The final checkpoint (of the last good weights) is written; the run still failed.
        Some(why) => Err(Diverged(why).into()),
        None => Ok(()),
    }
}

/// Training diverged: `main` exits with [`navfleet_core::EXIT_DIVERGED`] so the launcher does
/// not restart the learner into the same divergence.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Diverged(pub String);

/// Resumes from the newest checkpoint under `dir` that loads; a corrupt or unusable one is
/// reported and the next older one tried. No checkpoint at all is an error naming `dir`.
fn resume_newest_good(
    cfg: &RunConfig,
    obs_dim: usize,
    n_actions: usize,
    dir: &std::path::Path,
) -> Result<Learner> {
    let all = crate::checkpoint::list_checkpoints(dir)?;
    if all.is_empty() {
        anyhow::bail!(
            "--resume: no checkpoint in {} (nothing to resume from)",
            dir.display()
        );
    }
    let mut failures = Vec::new();
    for path in all.iter().rev() {
        match Learner::resume(cfg.learner.clone(), obs_dim, n_actions, path) {
            Ok(l) => {
                if failures.is_empty() {
                    navfleet_core::elog!("learner: resuming from {}", path.display());
                } else {
                    navfleet_core::elog!(
                        "learner: resuming from {}, the newest usable checkpoint ({} newer one(s) unusable)",
                        path.display(),
                        failures.len()
                    );
                }
                return Ok(l);
            }
            Err(e) => {
                navfleet_core::elog!(
                    "learner: checkpoint {} is unusable, falling back to the previous one: {:#}",
                    path.display(),
                    anyhow::Error::from(e)
                );
                failures.push(path.display().to_string());
            }
        }
    }
    anyhow::bail!(
        "--resume: none of the {} checkpoints in {} is usable (see the reasons above)",
        all.len(),
        dir.display()
    )
}

/// Ports of the learner's main thread.
struct Ports {
    _node: iceoryx2::node::Node<Ipc>,
    weights: proto::WeightsPublisher<Ipc>,
    counters: proto::CountersPublisher<Ipc>,
    pace: proto::PacePublisher<Ipc>,
    control: proto::ControlSubscriber<Ipc>,
}

impl Ports {
    fn open(prefix: &str, limits: &Limits, n_params: usize) -> Result<Self> {
        let node =
            proto::create_node::<Ipc>(prefix, "learner").context("creating iceoryx2 node")?;
        Ok(Self {
            weights: proto::WeightsPublisher::new(&node, limits, n_params)?,
            counters: proto::CountersPublisher::new(&node, limits)?,
            pace: proto::PacePublisher::new(&node, limits)?,
            control: proto::ControlSubscriber::new(&node, limits)?,
            _node: node,
        })
    }

    fn send_pace(&self, received: u64, allowed: u64, min_weights_version: u64) -> Result<()> {
        self.pace.publish(proto::Pace {
            env_steps_received: received,
            env_steps_allowed: allowed,
            min_weights_version,
            ..Default::default()
        })?;
        Ok(())
    }
}

/// Timers of the periodic duties of the training loop.
#[derive(Debug)]
struct Timers {
    start: Instant,
    checkpoint: Instant,
    counters: Instant,
    weights_tick: Instant,
    /// When a guard event was last printed.
    guard_line: Instant,
    /// When the pace level was last sent, the level and its `min_weights_version`.
    pace: (Instant, u64, u64),
}

/// Values the live counters report between metrics windows.
#[derive(Debug)]
struct LiveStats {
    last_loss: f32,
    lag: (f32, f32, f32),
    busy: Duration,
    /// The learning signals of the latest metrics window (see `proto::learning`).
    learning_flags: u32,
    mean_value: f32,
    value_bound: f32,
}

struct LearnerProcess {
    args: LearnerArgs,
    cfg: RunConfig,
    limits: Limits,
    learner: Learner,
    layout: NetworkLayout,
    info: RunInfo,
    ports: Ports,
    stats: Arc<IngestStats>,
    stop_ingest: Arc<AtomicBool>,
    ingest: Option<JoinHandle<Result<()>>>,
    metrics: MetricsWriter,
    eval: PeriodicEval,
    /// The checkpoint being written on a helper thread, if any.
    writing: Option<std::thread::JoinHandle<Result<PathBuf, crate::checkpoint::CheckpointError>>>,
    weights: Vec<f32>,
    version: u64,
    timers: Timers,
    live: LiveStats,
    phases: PhaseClock,
    /// Index of the evaluation whose weights were kept for meeting the target, if any.
    kept_eval: Option<u64>,
}

impl LearnerProcess {
    /// Setup: config, a fresh or resumed learner, the main thread's ports, metrics.
    fn setup(args: LearnerArgs) -> Result<Self> {
        let cfg = RunConfig::load(&args.config)?;
        let limits = Limits::with_max_actors(cfg.run.max_actors as usize);
        let obs_dim = cfg.env.obs_dim();
        let n_actions = cfg.env.num_actions() as usize;
        let ckpt_dir = args.run_dir.join("checkpoints");
        std::fs::create_dir_all(&ckpt_dir)
            .with_context(|| format!("creating {}", ckpt_dir.display()))?;
        for stale in crate::checkpoint::remove_stale_temps(&ckpt_dir)? {
            navfleet_core::elog!(
                "learner: removed {} (left by an interrupted checkpoint write)",
                stale.display()
            );
        }
        let mut learner = if args.resume {
            resume_newest_good(&cfg, obs_dim, n_actions, &ckpt_dir)?
        } else {
            Learner::new(cfg.learner.clone(), obs_dim, n_actions).context("building the learner")?
        };
        learner.restrict_ingest(cfg.run.max_actors, cfg.actor.num_envs as u32);
        let layout = learner.layout().clone();
        let cpu = navfleet_core::cpu::Cpu::detect();
        let (precision, kept) =
            crate::precision::load_or_choose(&args.run_dir, &cfg.learner, &layout, &cpu)
                .context("choosing the matmul precision")?;
        learner.set_precision(precision.chosen);
        navfleet_core::elog!(
            "learner: matmul precision {} ({}{})",
            precision.chosen.name(),
            precision.reason,
            if kept {
                "; kept from this run's first learner"
            } else {
                ""
            }
        );
        let info = RunInfo {
            protocol_version: proto::PROTOCOL_VERSION,
            obs_dim: obs_dim as u32,
            config_hash: cfg.config_hash(),
            n_actions: n_actions as u32,
            learner_pid: std::process::id(),
            layout_hash: layout.layout_hash(),
            n_params: layout.n_params() as u64,
            incarnation: proto::unix_ns(),
            ..Default::default()
        };
        let ports = Ports::open(&args.prefix, &limits, layout.n_params())?;
        let metrics = MetricsWriter::open(&args.run_dir, cfg.learner.metrics.interval_secs)
            .with_context(|| format!("opening metrics in {}", args.run_dir.display()))?;
        let now = Instant::now();
        Ok(Self {
            eval: PeriodicEval::new(&args.run_dir),
            writing: None,
            weights: Vec::with_capacity(layout.n_params()),
            version: 0,
            timers: Timers {
                start: now,
                checkpoint: now,
                counters: now - Duration::from_secs(10),
                weights_tick: now,
                guard_line: now - Duration::from_secs(10),
                pace: (now, u64::MAX - 1, 0),
            },
            live: LiveStats {
                last_loss: f32::NAN,
                lag: (f32::NAN, f32::NAN, f32::NAN),
                busy: Duration::ZERO,
                learning_flags: 0,
                mean_value: f32::NAN,
                value_bound: f32::NAN,
            },
            kept_eval: None,
            phases: PhaseClock::new(&AtomicU64::new(0)),
            stats: Arc::new(IngestStats::default()),
            stop_ingest: Arc::new(AtomicBool::new(false)),
            ingest: None,
            args,
            cfg,
            limits,
            learner,
            layout,
            info,
            ports,
            metrics,
        })
    }

    /// Join: the ingest thread subscribes to transitions and then announces the run; the
    /// initial weights go out at once, so actors act with the configured network from the start.
    fn join(&mut self) -> Result<()> {
        let episode_log = navfleet_core::episode_log::EpisodeLog::open(&self.args.run_dir)?;
        let thread = IngestThread {
            prefix: self.args.prefix.clone(),
            limits: self.limits,
            info: self.info,
            handle: (!self.args.consume_only).then(|| self.learner.ingest_handle()),
            max_staged: self.cfg.learner.max_staged,
            stats: self.stats.clone(),
            stop: self.stop_ingest.clone(),
            episode_log,
            bounds: self.learner.ingest_handle().bounds(),
            refusals: self.learner.ingest_handle().refusals(),
        };
        self.ingest = Some(thread.spawn()?);
        self.publish_weights()
    }

    /// The training loop; returns why it stopped.
    fn train_loop(&mut self) -> Result<&'static str> {
        let training = !self.args.consume_only;
        self.phases = PhaseClock::new(&self.stats.cpu_ns);
        loop {
            let t = Instant::now();
            if signals::stop_requested() {
                return Ok("signal");
            }
            if self.ports.control.stop_requested()? {
                signals::request_stop();
                return Ok("stop command");
            }
            self.phases.add(Phase::Ipc, t);
            let did_work = training && self.train_step()?;
            if self.learner.diverged().is_some() {
                return Ok("diverged");
            }
            let t = Instant::now();
            self.publish_pace()?;
            if self.timers.weights_tick.elapsed() >= Duration::from_millis(50) {
                self.ports.weights.tick();
                self.timers.weights_tick = Instant::now();
            }
            let mut t = self.phases.add(Phase::Ipc, t);
            if training {
                self.evaluate()?;
                t = self.phases.add(Phase::Eval, t);
                self.write_metrics()?;
                t = self.phases.add(Phase::Metrics, t);
                self.reap_checkpoint()?;
                self.checkpoint_if_due()?;
                t = self.phases.add(Phase::Checkpoint, t);
            }
            self.publish_counters()?;
            let t = self.phases.add(Phase::Ipc, t);
            if !did_work {
                std::thread::sleep(Duration::from_micros(200));
                self.phases.add(Phase::Idle, t);
            }
        }
    }

    /// At most one update, and the new weights when they are due. True if it updated.
    fn train_step(&mut self) -> Result<bool> {
        // `Learner::step`, in its two parts, each timed.
        let t0 = Instant::now();
        self.learner.drain();
        let t1 = self.phases.add(Phase::Drain, t0);
        let update = if self.learner.updates_due() > 0 {
            self.learner.update_now()
        } else {
            None
        };
        let t2 = self.phases.add(Phase::Update, t1);
        self.live.busy += t2 - t0;
        if let Some(s) = update.filter(|s| s.skipped.is_none()) {
            self.live.last_loss = s.loss as f32;
        }
        if self.learner.publish_due() {
            self.publish_weights()?;
            self.phases.add(Phase::Weights, t2);
        }
        self.report_guard_events();
        Ok(update.is_some())
    }

    /// The guard's latest event (skip, rollback, refused export) on stderr, at most once a
    /// second with the number of events it stands for.
    fn report_guard_events(&mut self) {
        if self.timers.guard_line.elapsed() < Duration::from_secs(1) {
            return;
        }
        if let Some((msg, n)) = self.learner.take_guard_event() {
            if n > 1 {
                navfleet_core::elog!("{msg} (and {} more guard events)", n - 1);
            } else {
                navfleet_core::elog!("{msg}");
            }
            self.timers.guard_line = Instant::now();
        }
    }

    fn publish_weights(&mut self) -> Result<()> {
        let h = self
            .learner
            .export_weights(&mut self.weights)
            .context("exporting weights")?;
        let apex = self.cfg.learner.dqn.epsilon.apex_alpha;
        self.ports.weights.publish(
            proto::WeightsHeader {
                version: h.version,
                layout_hash: h.layout_hash,
                env_steps: self.learner.progress().env_steps,
                epsilon: h.epsilon,
                apex_alpha: apex.unwrap_or(0.0) as f32,
                apex_actors: if apex.is_some() {
                    self.cfg.run.max_actors
                } else {
                    0
                },
                ..Default::default()
            },
            &self.weights,
        )?;
        self.version = h.version;
        Ok(())
    }

    /// Sends the pacing level when it changes, and at least every 20 ms.
    fn publish_pace(&mut self) -> Result<()> {
        let received = self.stats.received();
        let allowed = if self.args.consume_only {
            u64::MAX
        } else {
            // Slack: every actor may have a full vector step plus a batch in flight.
            let a = &self.cfg.actor;
            let slack =
                4 * (a.num_envs.max(a.batch_len) as u64) * self.cfg.run.max_actors.min(8) as u64;
            self.learner.env_steps_wanted(received, slack)
        };
        // Strict on-policy lock-step: the actors step only with the newest published weights.
        let lock_step = self.cfg.learner.lock_step();
        let min_version = if lock_step { self.version } else { 0 };
        let (last, level, sent_min) = self.timers.pace;
        if allowed != level
            || min_version != sent_min
            || last.elapsed() >= Duration::from_millis(20)
        {
            self.ports.send_pace(received, allowed, min_version)?;
            self.timers.pace = (Instant::now(), allowed, min_version);
        }
        Ok(())
    }

    /// Collects a finished evaluation and starts the next one when due.
    fn evaluate(&mut self) -> Result<()> {
        let p = self.learner.progress();
        let new_best = self.eval.poll(EvalStamp {
            time_s: self.timers.start.elapsed().as_secs_f64(),
            env_steps: p.env_steps,
            version: self.version,
        })?;
        if new_best {
            // A restart should not lose the best policy found so far.
            self.save_checkpoint()?;
        }
        self.eval.maybe_start(
            &self.cfg,
            &self.layout,
            &self.weights,
            self.version,
            p.env_steps,
        )
    }

    fn write_metrics(&mut self) -> Result<()> {
        if !self.metrics.due() {
            return Ok(());
        }
        let mut m = self.learner.metrics();
        m.time = self.phases.take(&self.stats.cpu_ns);
        if self.eval.collapsed() {
            m.learning_flags |= proto::learning::EVAL_COLLAPSE;
        }
        let value = m.mean_q.or(m.mean_value);
        if m.learning_flags != self.live.learning_flags && m.learning_flags != 0 {
            navfleet_core::elog!(
                "learner: warning: learning is going wrong ({}): mean value {}, bound {}, latest evaluation {:.2} against a best of {:.2}",
                proto::learning::names(m.learning_flags).join(", "),
                value.map_or("-".into(), |v| format!("{v:.4e}")),
                m.value_bound.map_or("-".into(), |v| format!("{v:.4e}")),
                self.eval.success,
                self.eval.best()
            );
        }
        self.live.learning_flags = m.learning_flags;
        self.live.mean_value = value.map_or(f32::NAN, |v| v as f32);
        self.live.value_bound = m.value_bound.map_or(f32::NAN, |v| v as f32);
        let nan_if_none = |v: Option<f64>| v.map_or(f32::NAN, |v| v as f32);
        self.live.lag = (
            nan_if_none(m.policy_lag_min.map(|v| v as f64)),
            nan_if_none(m.policy_lag_mean),
            nan_if_none(m.policy_lag_max.map(|v| v as f64)),
        );
        self.metrics.write(&m).context("writing metrics")
    }

    fn checkpoint_if_due(&mut self) -> Result<()> {
        let every =
            navfleet_core::log::saturating_secs(self.cfg.learner.checkpoint.interval_secs.max(1.0));
        if self.timers.checkpoint.elapsed() < every {
            return Ok(());
        }
        self.save_checkpoint()
    }

    /// Takes a checkpoint: the state is copied (and checked by the guard) here, the files are
    /// written on a helper thread so the update loop and the actors' pacing do not wait for the
    /// disk (a 1M-transition replay file is ~42 MB: ~0.3 s here, during which a synchronous
    /// write paused the whole run). One write at a time: a checkpoint due while the previous one
    /// is still being written waits for it. A failed write fails the learner as before, at the
    /// next loop turn ([`Self::reap_checkpoint`]).
    fn save_checkpoint(&mut self) -> Result<()> {
        self.finish_checkpoint()?;
        let data = self
            .learner
            .checkpoint_snapshot()
            .context("writing a checkpoint")?;
        let dir = self.args.run_dir.join("checkpoints");
        let keep = self.learner.checkpoint_keep_last();
        self.writing = Some(
            std::thread::Builder::new()
                .name("checkpoint".into())
                .spawn(move || crate::checkpoint::write_checkpoint(&dir, &data, keep))
                .context("spawning the checkpoint writer")?,
        );
        self.timers.checkpoint = Instant::now();
        Ok(())
    }

    /// Collects a finished checkpoint write, if any (its error fails the learner).
    fn reap_checkpoint(&mut self) -> Result<()> {
        if self.writing.as_ref().is_some_and(|t| t.is_finished()) {
            self.finish_checkpoint()?;
        }
        Ok(())
    }

    /// Waits for the checkpoint being written, if any.
    fn finish_checkpoint(&mut self) -> Result<()> {
        match self.writing.take().map(|t| t.join()) {
            None => Ok(()),
            Some(Ok(r)) => r.map(drop).context("writing a checkpoint"),
            Some(Err(_)) => anyhow::bail!("the checkpoint writer panicked"),
        }
    }

    /// The learner's live counters, about four times a second.
    fn publish_counters(&mut self) -> Result<()> {
        if self.timers.counters.elapsed() < Duration::from_millis(250) {
            return Ok(());
        }
        let (len_avg, return_avg) = self.stats.episode_means();
        // Before the counters that show it go out: the launcher stops on the values published
        // here, so the weights that met the target are on disk by the time it sees them.
        self.keep_if_target_met(len_avg)?;
        let p = self.learner.progress();
        let g = self.learner.guard_counters();
        let st = &self.stats;
        self.ports.counters.publish(Counters {
            role: role::LEARNER,
            pid: std::process::id(),
            incarnation: self.info.incarnation,
            env_steps: if self.args.consume_only {
                st.received()
            } else {
                p.env_steps
            },
            transitions: st.received(),
            messages: st.batches.load(Ordering::Relaxed),
            drops: st.missing_batches.load(Ordering::Relaxed),
            refused: st.refused.load(Ordering::Relaxed),
            updates: p.updates,
            episodes: st.episodes.load(Ordering::Relaxed),
            // Replay fill is a DQN quantity; A2C's ready segments are in metrics.jsonl.
            replay_size: match self.cfg.learner.algo {
                Algo::Dqn if !self.args.consume_only => self.learner.buffered(),
                _ => 0,
            },
            weight_version: self.version,
            busy_ns: self.live.busy.as_nanos() as u64,
            episode_return_avg: return_avg,
            episode_len_avg: len_avg,
            policy_lag_min: self.live.lag.0,
            policy_lag_mean: self.live.lag.1,
            policy_lag_max: self.live.lag.2,
            eval_success: self.eval.success,
            loss: self.live.last_loss,
            refused_invalid: self.learner.ingest_handle().counters().refused.total(),
            skipped_updates: g.skipped(),
            rollbacks: g.rollbacks,
            learning_flags: self.live.learning_flags,
            mean_value: self.live.mean_value,
            value_bound: self.live.value_bound,
            ..Default::default()
        })?;
        self.timers.counters = Instant::now();
        Ok(())
    }

    /// Keeps the weights of the latest evaluation when they meet the run's target with the
    /// training episodes' mean length `ep_len` (the launcher's rule, `RunSection::target_met`,
    /// on the very values the next counters carry: the evaluation's success as published, an
    /// f32): written once per evaluation as `checkpoints/target-*` with `target.json` naming it
    /// and the evaluation.
    fn keep_if_target_met(&mut self, ep_len: f32) -> Result<()> {
        let Some(e) = &self.eval.latest else {
            return Ok(());
        };
        let success = self.eval.success;
        let met = self.cfg.run.target_met(success as f64, ep_len as f64);
        if !met || self.kept_eval == Some(e.index) {
            return Ok(());
        }
        let data = self
            .learner
            .policy_checkpoint_data(&e.weights, e.version, e.env_steps)
            .context("keeping the weights that met the target")?;
        let dir = self.args.run_dir.join("checkpoints");
        let path = crate::checkpoint::write_kept_checkpoint(&dir, &data)
            .context("writing the kept checkpoint")?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
        let record = serde_json::json!({
            "checkpoint": format!("checkpoints/{}", name.unwrap_or_default()),
            "version": e.version,
            "env_steps": e.env_steps,
            "ep_len": ep_len,
            "evaluation": e.line,
        });
        navfleet_core::fsutil::write_atomic(
            &self.args.run_dir.join("target.json"),
            format!("{record:#}\n").as_bytes(),
        )
        .context("writing target.json")?;
        navfleet_core::elog!(
            "learner: evaluation of version {} met the target (success {success:.3}, mean episode length {ep_len:.1}): kept as {}",
            e.version,
            path.display()
        );
        self.kept_eval = Some(e.index);
        Ok(())
    }

    /// Orderly stop: let the ingest thread acknowledge what actors flush, stop it, then write
    /// the final checkpoint and metrics and the summary line the launcher reads.
    fn shutdown(mut self, reason: &str) -> Result<()> {
        self.stop_ingest.store(true, Ordering::Relaxed);
        if let Some(t) = self.ingest.take() {
            match t.join() {
                Ok(r) => r.context("ingest thread")?,
                Err(_) => anyhow::bail!("ingest thread panicked"),
            }
        }
        if !self.args.consume_only {
            self.finish_checkpoint()?;
            self.learner.drain();
            let path = self
                .learner
                .save_checkpoint(&self.args.run_dir.join("checkpoints"))
                .context("writing the final checkpoint")?;
            self.metrics
                .write(&self.learner.metrics())
                .context("writing final metrics")?;
            navfleet_core::elog!("learner: final checkpoint {}", path.display());
        }
        self.report_guard_events();
        let p = self.learner.progress();
        let st = &self.stats;
        let g = self.learner.guard_counters();
        let invalid = self.learner.ingest_handle().counters().refused;
        navfleet_core::out!(
            "LEARNER_SUMMARY reason={reason:?} received={} refused={} missing_batches={} env_steps={} updates={} version={} eval_success={} refused_invalid={} refused_by_reason={} skipped_updates={} skipped_nonfinite={} skipped_exploding={} rollbacks={} refused_exports={} {}",
            st.received(),
            st.refused.load(Ordering::Relaxed),
            st.missing_batches.load(Ordering::Relaxed),
            p.env_steps,
            p.updates,
            self.version,
            self.eval.success,
            invalid.total(),
            invalid.breakdown(),
            g.skipped(),
            g.skipped_nonfinite,
            g.skipped_exploding,
            g.rollbacks,
            g.refused_exports,
            proto::auth::refusals().key_values(),
        );
        Ok(())
    }
}
