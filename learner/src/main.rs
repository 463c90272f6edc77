//! `learner`: the learner process of a navfleet run (started by the launcher). An ingest thread
//! moves transitions from iceoryx2 into the learner's staging; the main thread trains, publishes
//! weights, evaluates, checkpoints, writes metrics and publishes counters.

use anyhow::{Context, Result};
use clap::Parser;
use navfleet_core::config::RunConfig;
use navfleet_core::episode_log::{EpisodeLog, Episodes};
use navfleet_core::signals;
use navfleet_core::sim::{evaluate, EvalOptions, EvalReport};
use navfleet_learner::{IngestHandle, Learner, TransitionRef};
use navfleet_protocol::{self as proto, control, role, Counters, Ipc, Limits, RunInfo};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// The learner process. Normally started by `launcher`, which passes these arguments.
#[derive(Parser, Debug)]
#[command(name = "learner", version)]
struct Cli {
    /// Resolved run config (written by the launcher into the run directory).
    #[arg(long)]
    config: PathBuf,
    /// iceoryx2 run prefix.
    #[arg(long)]
    prefix: String,
    /// Run directory (metrics, checkpoints, evaluations).
    #[arg(long)]
    run_dir: PathBuf,
    /// Resume from the latest checkpoint in `<run-dir>/checkpoints` if there is one.
    #[arg(long)]
    resume: bool,
    /// Consume and count transitions without training (the `launcher bench` fleet measurement).
    #[arg(long)]
    consume_only: bool,
}

/// Counters the ingest thread shares with the main thread.
#[derive(Debug, Default)]
struct IngestStats {
    transitions: AtomicU64,
    batches: AtomicU64,
    refused: AtomicU64,
    missing_batches: AtomicU64,
    backpressure_waits: AtomicU64,
    /// Mean length and return of the last 100 training episodes over all actors (f32 bits),
    /// reconstructed from the transition stream: 001's saturation criterion (Fig. 3) is about
    /// the last 100 episodes of the run, not of one actor.
    episode_len_avg: AtomicU32,
    episode_return_avg: AtomicU32,
    /// Training episodes finished (this incarnation).
    episodes: AtomicU64,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("learner: error: {e:#}");
        std::process::exit(1);
    }
}

#[allow(clippy::too_many_arguments)]
fn ingest_thread(
    prefix: String,
    limits: Limits,
    info: RunInfo,
    handle: Option<IngestHandle>,
    max_staged: usize,
    stats: Arc<IngestStats>,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<Result<()>>,
    mut episode_log: EpisodeLog,
) -> Result<()> {
    let setup = || -> Result<_> {
        let node = proto::create_node::<Ipc>(&prefix, "learner-ingest")?;
        let rx = proto::TransitionReceiver::new(&node, &limits, info.config_hash, info.obs_dim)
            .context("subscribing to transitions")?;
        // Announce only once the subscriber exists, so actors' first batches have a receiver.
        let announcer =
            proto::RunAnnouncer::new(&node, &limits, info).context("announcing the run")?;
        Ok((node, rx, announcer))
    };
    let (_node, mut rx, announcer) = match setup() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let msg = format!("{e:#}");
            let _ = ready.send(Err(e));
            anyhow::bail!(msg);
        }
    };
    let mut last_tick = Instant::now();
    let mut draining_after_stop = 0;
    let mut episodes = Episodes::default();
    let mut finished = Vec::new();
    loop {
        if stop.load(Ordering::Relaxed) {
            // Keep receiving briefly after a stop so actors finishing in order are acknowledged.
            draining_after_stop += 1;
            if draining_after_stop > 200 {
                break;
            }
        }
        // Backpressure: while the update loop has not taken the staged records, leave the
        // batches in iceoryx2's queues; full queues slow the actors down instead of dropping.
        if let Some(h) = &handle {
            if h.staged() >= max_staged {
                stats.backpressure_waits.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_micros(200));
                continue;
            }
        }
        let n = rx.drain(|b| {
            for i in 0..b.len() {
                let (m, _, _) = b.get(i);
                let key = (b.header.actor_id, b.header.incarnation, m.env_index);
                if let Some(ep) = episodes.record(key, m.reward, m.terminated() || m.truncated()) {
                    finished.push(ep);
                }
            }
            if let Some(h) = &handle {
                // One lock per IPC batch; invalid records are counted by the handle.
                h.push_many((0..b.len()).map(|i| {
                    let (m, obs, next_obs) = b.get(i);
                    TransitionRef {
                        actor_id: b.header.actor_id,
                        env_index: m.env_index,
                        seq: m.seq,
                        policy_version: m.policy_version,
                        obs,
                        action: m.action,
                        reward: m.reward,
                        terminated: m.terminated(),
                        truncated: m.truncated(),
                        next_obs,
                        behaviour_log_prob: m.behaviour_log_prob,
                    }
                }));
            }
        })?;
        let s = rx.stats();
        for (len, ret) in finished.drain(..) {
            episode_log.push(len, ret, s.transitions)?;
        }
        episode_log.maybe_flush()?;
        stats.episodes.store(episodes.total(), Ordering::Relaxed);
        let (len, ret) = episodes.means();
        stats
            .episode_len_avg
            .store(len.to_bits(), Ordering::Relaxed);
        stats
            .episode_return_avg
            .store(ret.to_bits(), Ordering::Relaxed);
        stats.transitions.store(s.transitions, Ordering::Relaxed);
        stats.batches.store(s.batches, Ordering::Relaxed);
        stats.refused.store(s.refused, Ordering::Relaxed);
        stats
            .missing_batches
            .store(s.missing_batches, Ordering::Relaxed);
        if let Some(r) = rx.take_last_refusal() {
            eprintln!("learner: {r}");
        }
        if last_tick.elapsed() >= Duration::from_millis(20) {
            announcer.tick();
            last_tick = Instant::now();
        }
        if n == 0 {
            rx.wait(Duration::from_millis(5))?;
        }
    }
    episode_log.finish(rx.stats().transitions)?;
    Ok(())
}

/// Greedy evaluation with 001 §3.2's protocol on the pure-Rust policy (what the actors run).
fn run_eval(
    cfg: &RunConfig,
    layout: &navfleet_core::policy::NetworkLayout,
    weights: &[f32],
    seed: u64,
) -> Result<EvalReport> {
    let policy = navfleet_core::policy::Policy::from_flat(layout, weights)?;
    let opts = EvalOptions {
        targets: cfg.eval.targets,
        max_steps_per_target: cfg.eval.max_steps_per_target,
        record_trajectory: false,
        max_attempts: cfg.eval.max_attempts.max(cfg.eval.targets),
    };
    // The first policy error is kept and reported; evaluate() needs an action meanwhile.
    let mut failure = None;
    let mut step = 0u64;
    let mut act = |obs: &[f32]| {
        step += 1;
        match policy.greedy_action(obs, step) {
            Ok(a) => a,
            Err(e) => {
                failure.get_or_insert(e);
                0
            }
        }
    };
    let report = evaluate(&cfg.env, &mut act, &opts, seed)?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    Ok(report)
}

/// Env steps the learner wants at most right now. DQN: enough for its next update at the
/// configured replay ratio, plus slack for batches in flight. A2C: more only while no batch of
/// segments is waiting, which keeps the policy lag small. Either way a learner with nothing to do
/// is never left waiting for paused actors: then the limit is what it has received plus slack.
fn pace_allowed(cfg: &RunConfig, learner: &Learner, received: u64) -> u64 {
    use navfleet_core::config::{Algo, ReplayRatio};
    let c = learner.counters();
    // Slack: every actor may have a full vector step plus a batch in flight.
    let slack =
        4 * (cfg.actor.num_envs.max(cfg.actor.batch_len) as u64) * cfg.run.max_actors.min(8) as u64;
    let starving = learner.updates_due() == 0;
    let by_ratio = match cfg.learner.algo {
        Algo::Dqn => match cfg.learner.dqn.replay_ratio {
            ReplayRatio::Ratio(r) if r > 0.0 => {
                let start = cfg
                    .learner
                    .dqn
                    .learning_starts
                    .max(cfg.learner.dqn.batch_size as u64);
                start + ((c.updates + 1) as f64 / r).ceil() as u64 + slack
            }
            _ => u64::MAX,
        },
        Algo::A2c => received,
    };
    if starving {
        by_ratio.max(received + slack)
    } else {
        by_ratio
    }
}

fn append_line(path: &Path, line: &str) -> Result<()> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{line}").with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    signals::install();
    let cfg = RunConfig::load(&cli.config)?;
    let limits = Limits::with_max_actors(cfg.run.max_actors as usize);
    let obs_dim = cfg.env.obs_dim();
    let n_actions = cfg.env.num_actions() as usize;
    let ckpt_dir = cli.run_dir.join("checkpoints");
    std::fs::create_dir_all(&ckpt_dir)
        .with_context(|| format!("creating {}", ckpt_dir.display()))?;
    let mut learner = match navfleet_learner::latest_checkpoint(&ckpt_dir) {
        Ok(path) if cli.resume => {
            eprintln!("learner: resuming from {}", path.display());
            Learner::resume(cfg.learner.clone(), obs_dim, n_actions, &path)
                .with_context(|| format!("resuming from {}", path.display()))?
        }
        _ => {
            Learner::new(cfg.learner.clone(), obs_dim, n_actions).context("building the learner")?
        }
    };
    let layout = learner.layout().clone();
    let incarnation = proto::unix_ns();
    let info = RunInfo {
        protocol_version: proto::PROTOCOL_VERSION,
        obs_dim: obs_dim as u32,
        config_hash: cfg.config_hash(),
        n_actions: n_actions as u32,
        learner_pid: std::process::id(),
        layout_hash: layout.layout_hash(),
        n_params: layout.n_params() as u64,
        incarnation,
    };

    let node =
        proto::create_node::<Ipc>(&cli.prefix, "learner").context("creating iceoryx2 node")?;
    let weights_pub = proto::WeightsPublisher::new(&node, &limits, layout.n_params())?;
    let mut counters_pub = proto::CountersPublisher::new(&node, &limits)?;
    let pace_pub = proto::services::open_pace(&node, &limits)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("pace publisher: {e:?}"))?;
    let mut last_pace = (Instant::now(), u64::MAX - 1);
    let control_sub = proto::services::open_control(&node, &limits)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("control subscriber: {e:?}"))?;

    let stats = Arc::new(IngestStats::default());
    stats
        .episode_len_avg
        .store(f32::NAN.to_bits(), Ordering::Relaxed);
    stats
        .episode_return_avg
        .store(f32::NAN.to_bits(), Ordering::Relaxed);
    let stop_ingest = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel();
    let episode_log = EpisodeLog::open(&cli.run_dir)?;
    let ingest = {
        let (prefix, stats, stop) = (cli.prefix.clone(), stats.clone(), stop_ingest.clone());
        let handle = (!cli.consume_only).then(|| learner.ingest_handle());
        let max_staged = cfg.learner.max_staged;
        std::thread::Builder::new()
            .name("ingest".into())
            .spawn(move || {
                ingest_thread(
                    prefix,
                    limits,
                    info,
                    handle,
                    max_staged,
                    stats,
                    stop,
                    ready_tx,
                    episode_log,
                )
            })
            .context("spawning the ingest thread")?
    };
    ready_rx
        .recv()
        .context("ingest thread died during setup")?
        .context("ingest setup")?;

    let mut metrics =
        navfleet_learner::MetricsWriter::open(&cli.run_dir, cfg.learner.metrics.interval_secs)
            .with_context(|| format!("opening metrics in {}", cli.run_dir.display()))?;
    let evals_path = cli.run_dir.join("evals.jsonl");
    let mut weights = Vec::with_capacity(layout.n_params());
    let publish = |learner: &mut Learner, weights: &mut Vec<f32>| -> Result<u64> {
        let h = learner.export_weights(weights);
        let apex = cfg.learner.dqn.epsilon.apex_alpha;
        weights_pub.publish(
            proto::WeightsHeader {
                version: h.version,
                layout_hash: h.layout_hash,
                env_steps: learner.counters().env_steps,
                epsilon: h.epsilon,
                apex_alpha: apex.unwrap_or(0.0) as f32,
                apex_actors: if apex.is_some() {
                    cfg.run.max_actors
                } else {
                    0
                },
                ..Default::default()
            },
            weights,
        )?;
        Ok(h.version)
    };
    // Initial weights at once, so actors act with the configured network from the start.
    let mut version = publish(&mut learner, &mut weights)?;

    let start = Instant::now();
    let mut last_ckpt = Instant::now();
    let mut last_counters = Instant::now() - Duration::from_secs(10);
    let mut last_tick = Instant::now();
    let mut last_eval = Instant::now();
    let mut eval_thread: Option<std::thread::JoinHandle<Result<EvalReport>>> = None;
    let mut eval_success = f32::NAN;
    let mut evals_done = 0u64;
    let mut last_loss = f32::NAN;
    let mut lag = (f32::NAN, f32::NAN, f32::NAN);
    let mut busy = Duration::ZERO;
    let mut reason = "signal";
    let ckpt_every = Duration::from_secs_f64(cfg.learner.checkpoint.interval_secs.max(1.0));

    loop {
        if signals::stop_requested() {
            break;
        }
        while let Some(c) = control_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("control receive: {e:?}"))?
        {
            if c.kind == control::STOP {
                signals::request_stop();
                reason = "stop command";
            }
        }
        let mut did_work = false;
        if !cli.consume_only {
            let t0 = Instant::now();
            if let Some(s) = learner.step() {
                did_work = true;
                last_loss = match s {
                    navfleet_learner::UpdateStats::Dqn(d) => d.loss as f32,
                    navfleet_learner::UpdateStats::A2c(a) => a.loss as f32,
                };
            }
            busy += t0.elapsed();
            if learner.publish_due() {
                version = publish(&mut learner, &mut weights)?;
            }
        }
        let allowed = if cli.consume_only {
            u64::MAX
        } else {
            pace_allowed(&cfg, &learner, stats.transitions.load(Ordering::Relaxed))
        };
        if allowed != last_pace.1 || last_pace.0.elapsed() >= Duration::from_millis(20) {
            pace_pub
                .send_copy(proto::Pace {
                    protocol_version: proto::PROTOCOL_VERSION,
                    _reserved: 0,
                    env_steps_received: stats.transitions.load(Ordering::Relaxed),
                    env_steps_allowed: allowed,
                    unix_ns: proto::unix_ns(),
                })
                .map_err(|e| anyhow::anyhow!("pace send: {e:?}"))?;
            last_pace = (Instant::now(), allowed);
        }
        if last_tick.elapsed() >= Duration::from_millis(50) {
            weights_pub.tick();
            last_tick = Instant::now();
        }
        // Periodic evaluation on a helper thread, so the update loop never waits for it.
        if let Some(t) = &eval_thread {
            if t.is_finished() {
                let rep = eval_thread.take().map(|t| t.join());
                match rep {
                    Some(Ok(Ok(r))) => {
                        eval_success = r.success_rate as f32;
                        evals_done += 1;
                        let line = serde_json::json!({
                            "time_s": start.elapsed().as_secs_f64(),
                            "env_steps": learner.counters().env_steps,
                            "version": version,
                            "success_rate": r.success_rate,
                            "total_score": r.total_score,
                            "targets_reached": r.targets_reached,
                            "attempts": r.attempts,
                            "collisions": r.collisions,
                            "timeouts": r.timeouts,
                            "steps_per_target": r.steps_per_target,
                        });
                        append_line(&evals_path, &line.to_string())?;
                    }
                    Some(Ok(Err(e))) => eprintln!("learner: evaluation failed: {e:#}"),
                    _ => eprintln!("learner: evaluation thread panicked"),
                }
            }
        }
        let e = &cfg.eval;
        if !cli.consume_only
            && eval_thread.is_none()
            && e.interval_s > 0.0
            && last_eval.elapsed().as_secs_f64() >= e.interval_s
            && learner.counters().env_steps >= e.min_env_steps
        {
            let (c, l, w) = (cfg.clone(), layout.clone(), weights.clone());
            let seed = navfleet_core::seed::derive_seed(
                cfg.run.seed,
                navfleet_core::seed::stream::EVAL_BASE + evals_done,
            );
            eval_thread = Some(
                std::thread::Builder::new()
                    .name("eval".into())
                    .spawn(move || run_eval(&c, &l, &w, seed))
                    .context("spawning the evaluation thread")?,
            );
            last_eval = Instant::now();
        }
        if !cli.consume_only && metrics.due() {
            let m = learner.metrics();
            lag = (
                m.policy_lag_min.map(|v| v as f32).unwrap_or(f32::NAN),
                m.policy_lag_mean.map(|v| v as f32).unwrap_or(f32::NAN),
                m.policy_lag_max.map(|v| v as f32).unwrap_or(f32::NAN),
            );
            metrics.write(&m).context("writing metrics")?;
        }
        if !cli.consume_only && last_ckpt.elapsed() >= ckpt_every {
            learner
                .save_checkpoint(&ckpt_dir)
                .context("writing a checkpoint")?;
            last_ckpt = Instant::now();
        }
        if last_counters.elapsed() >= Duration::from_millis(250) {
            let c = learner.counters();
            counters_pub.publish(Counters {
                role: role::LEARNER,
                pid: std::process::id(),
                incarnation,
                env_steps: if cli.consume_only {
                    stats.transitions.load(Ordering::Relaxed)
                } else {
                    c.env_steps
                },
                transitions: stats.transitions.load(Ordering::Relaxed),
                messages: stats.batches.load(Ordering::Relaxed),
                drops: stats.missing_batches.load(Ordering::Relaxed),
                refused: stats.refused.load(Ordering::Relaxed),
                updates: c.updates,
                episodes: stats.episodes.load(Ordering::Relaxed),
                replay_size: learner.dqn().map(|d| d.replay().len() as u64).unwrap_or(0),
                weight_version: version,
                busy_ns: busy.as_nanos() as u64,
                episode_return_avg: f32::from_bits(
                    stats.episode_return_avg.load(Ordering::Relaxed),
                ),
                episode_len_avg: f32::from_bits(stats.episode_len_avg.load(Ordering::Relaxed)),
                policy_lag_min: lag.0,
                policy_lag_mean: lag.1,
                policy_lag_max: lag.2,
                eval_success,
                loss: last_loss,
                ..Default::default()
            })?;
            last_counters = Instant::now();
        }
        if !did_work {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    // Orderly stop: let the ingest thread acknowledge what actors flush, then stop it.
    stop_ingest.store(true, Ordering::Relaxed);
    match ingest.join() {
        Ok(r) => r.context("ingest thread")?,
        Err(_) => anyhow::bail!("ingest thread panicked"),
    }
    if !cli.consume_only {
        learner.drain();
        let path = learner
            .save_checkpoint(&ckpt_dir)
            .context("writing the final checkpoint")?;
        metrics
            .write(&learner.metrics())
            .context("writing final metrics")?;
        eprintln!("learner: final checkpoint {}", path.display());
    }
    let c = learner.counters();
    println!(
        "LEARNER_SUMMARY reason={reason:?} received={} refused={} missing_batches={} env_steps={} updates={} version={version} eval_success={eval_success}",
        stats.transitions.load(Ordering::Relaxed),
        stats.refused.load(Ordering::Relaxed),
        stats.missing_batches.load(Ordering::Relaxed),
        c.env_steps,
        c.updates,
    );
    Ok(())
}
