//! Starting, supervising and stopping a run: the learner and N actors as child processes,
//! restarts of crashed actors with backoff, stop conditions, the ordered shutdown, and cleanup of
//! every shared-memory resource of the run.
//!
//! Lifecycle (see ARCHITECTURE.md): create run dir -> spawn learner -> spawn actors (they join
//! once the learner announces the run) -> supervise (1 s counters, 100 ms child checks) -> stop:
//! SIGTERM actors, wait (they flush and wait for the learner's receipt), then SIGTERM the learner
//! (final checkpoint), then remove the run's iceoryx2 files.

use crate::display::{self, Snapshot, Summary};
use crate::rundir::{self, write_atomic};
use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::signals;
use navfleet_protocol::{self as proto, Ipc};
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What kind of run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Train: the learner trains, evaluates and checkpoints.
    Train,
    /// Bench: the learner only consumes and counts; measures the rollout fleet alone.
    Bench,
}

/// Launch options.
#[derive(Debug, Clone)]
pub struct Options {
    /// Number of actor processes.
    pub actors: u32,
    /// Train or bench.
    pub mode: Mode,
    /// Where run directories are created.
    pub runs_root: PathBuf,
    /// Use exactly this run directory.
    pub run_dir: Option<PathBuf>,
    /// Directory holding the `learner` and `actor` binaries.
    pub bin_dir: PathBuf,
    /// Resume the learner from the run directory's latest checkpoint.
    pub resume: bool,
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run directory.
    pub run_dir: PathBuf,
    /// Why it stopped.
    pub reason: String,
    /// Whether it failed (non-zero exit).
    pub failed: bool,
    /// Counters summary at the end.
    pub last: Summary,
    /// Mean env steps/s over the measured window (after warm-up).
    pub env_steps_per_s: f64,
    /// Mean learner updates/s over the measured window.
    pub updates_per_s: f64,
}

fn spawn_child(bin: &Path, args: &[String], log_dir: &Path, log_name: &str) -> Result<Child> {
    let out = File::options()
        .create(true)
        .append(true)
        .open(log_dir.join(format!("{log_name}.out")))
        .with_context(|| format!("opening log {log_name}.out"))?;
    let err = File::options()
        .create(true)
        .append(true)
        .open(log_dir.join(format!("{log_name}.err")))
        .with_context(|| format!("opening log {log_name}.err"))?;
    let mut cmd = Command::new(bin);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        // Own process group: a terminal's Ctrl-C reaches only the launcher, which then stops
        // the children in order.
        .process_group(0);
    // SAFETY: prctl is async-signal-safe; it makes the kernel SIGTERM the child if the launcher
    // dies, so no orphaned actor or learner outlives a killed launcher.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("starting {}", bin.display()))
}

/// The last `n` lines of a log file.
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

fn wait_until(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
    let start = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        if start.elapsed() >= timeout {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

struct ActorSlot {
    id: u32,
    child: Option<Child>,
    restarts: u32,
    started: Instant,
    restart_at: Option<Instant>,
    consecutive_failures: u32,
}

/// Runs a whole training (or bench) run and returns how it ended.
pub fn run(mut cfg: RunConfig, opts: &Options) -> Result<Outcome> {
    if opts.actors == 0 || opts.actors > cfg.run.max_actors {
        anyhow::bail!(
            "--actors {}: must be in 1..=run.max_actors ({})",
            opts.actors,
            cfg.run.max_actors
        );
    }
    if opts.mode == Mode::Bench {
        // The fleet alone: no evaluation competes for the cores.
        cfg.eval.interval_s = 0.0;
    }
    let learner_bin = opts.bin_dir.join("learner");
    let actor_bin = opts.bin_dir.join("actor");
    for b in [&learner_bin, &actor_bin] {
        if !b.exists() {
            anyhow::bail!(
                "{} not found (build with `cargo build --release --workspace --bins`)",
                b.display()
            );
        }
    }
    signals::install();
    let mode = if opts.mode == Mode::Bench {
        "bench"
    } else {
        "train"
    };
    let (dir, record) = rundir::create(
        &cfg,
        &opts.runs_root,
        opts.run_dir.as_deref(),
        opts.actors,
        mode,
    )?;
    let logs = dir.join("logs");
    let prefix = record.prefix.clone();
    let config_path = dir.join("config.toml");
    let limits = proto::Limits::with_max_actors(cfg.run.max_actors as usize);
    eprintln!(
        "launcher: run {} ({} actors, mode {mode}), prefix {prefix}; inspect with `launcher stats {}`",
        dir.display(),
        opts.actors,
        dir.display()
    );

    let node = proto::create_node::<Ipc>(&prefix, "launcher")
        .context("creating the launcher's iceoryx2 node")?;
    let mut reader = proto::CountersReader::new(&node, &limits)?;
    let control = proto::services::open_control(&node, &limits)?
        .publisher_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("control publisher: {e:?}"))?;

    let mut learner_args = vec![
        "--config".to_string(),
        config_path.display().to_string(),
        "--prefix".into(),
        prefix.clone(),
        "--run-dir".into(),
        dir.display().to_string(),
    ];
    if opts.mode == Mode::Bench {
        learner_args.push("--consume-only".into());
    }
    if opts.resume {
        learner_args.push("--resume".into());
    }
    let mut learner = spawn_child(&learner_bin, &learner_args, &logs, "learner")?;
    let actor_args = |id: u32, restart: u32| -> Vec<String> {
        vec![
            "--config".into(),
            config_path.display().to_string(),
            "--prefix".into(),
            prefix.clone(),
            "--actor-id".into(),
            id.to_string(),
            "--restart".into(),
            restart.to_string(),
        ]
    };
    let mut slots: Vec<ActorSlot> = Vec::new();
    for id in 0..opts.actors {
        let child = spawn_child(
            &actor_bin,
            &actor_args(id, 0),
            &logs,
            &format!("actor-{id}"),
        )?;
        slots.push(ActorSlot {
            id,
            child: Some(child),
            restarts: 0,
            started: Instant::now(),
            restart_at: None,
            consecutive_failures: 0,
        });
    }

    let tty = display::stdout_is_tty();
    let start = Instant::now();
    let mut prev: Option<Snapshot> = None;
    let mut last_summary = Summary::default();
    let mut last_display = Instant::now();
    let mut drawn = 0usize;
    let mut window: Vec<(f64, f64, f64)> = Vec::new(); // (t, env/s, updates/s)
    let mut throughput_log = File::options()
        .create(true)
        .append(true)
        .open(dir.join("throughput.jsonl"))
        .context("opening throughput.jsonl")?;
    let mut failed = false;
    let reason: String;
    loop {
        if signals::stop_requested() {
            reason = format!("signal {}", signals::last_signal());
            break;
        }
        if let Ok(Some(status)) = learner.try_wait() {
            failed = true;
            reason = format!(
                "the learner exited unexpectedly with {}; last lines of {}:\n{}",
                describe(&status),
                logs.join("learner.err").display(),
                tail(&logs.join("learner.err"), 20)
            );
            break;
        }
        let mut someone_died = false;
        for s in &mut slots {
            if let Some(c) = &mut s.child {
                if let Ok(Some(status)) = c.try_wait() {
                    someone_died = true;
                    s.child = None;
                    if s.started.elapsed() > Duration::from_secs(60) {
                        s.consecutive_failures = 0;
                    }
                    s.consecutive_failures += 1;
                    let backoff = Duration::from_millis(
                        (500u64 << (s.consecutive_failures - 1).min(6)).min(30_000),
                    );
                    eprintln!(
                        "launcher: actor {} exited with {}; restarting in {:.1} s (restart #{}). Last lines of its stderr:\n{}",
                        s.id,
                        describe(&status),
                        backoff.as_secs_f64(),
                        s.restarts + 1,
                        tail(&logs.join(format!("actor-{}.err", s.id)), 5)
                    );
                    s.restart_at = Some(Instant::now() + backoff);
                }
            } else if s.restart_at.is_some_and(|t| Instant::now() >= t) {
                s.restarts += 1;
                s.child = Some(spawn_child(
                    &actor_bin,
                    &actor_args(s.id, s.restarts),
                    &logs,
                    &format!("actor-{}", s.id),
                )?);
                s.started = Instant::now();
                s.restart_at = None;
            }
        }
        if someone_died {
            // Frees the dead process's ports at once (and unblocks anyone waiting on it).
            let _ = node.try_cleanup_dead_nodes();
        }
        if last_display.elapsed() >= Duration::from_secs(1) {
            let cur = Snapshot {
                at: Instant::now(),
                counters: reader.poll()?,
            };
            let s = display::summarize(prev.as_ref(), &cur);
            let t = start.elapsed().as_secs_f64();
            if prev.is_some() {
                window.push((t, s.env_per_s, s.updates_per_s));
            }
            let line = display::line(&s, t);
            use std::io::Write;
            let _ = writeln!(
                throughput_log,
                "{}",
                serde_json::json!({
                    "time_s": t, "env_steps_per_s": s.env_per_s, "recv_per_s": s.recv_per_s,
                    "updates_per_s": s.updates_per_s, "actor_env_steps": s.actor_env_steps,
                    "received": s.received, "episodes": s.learner_episodes, "drops": s.drops, "replay": s.replay, "version": s.version,
                    "ep_return": finite(s.ep_return), "ep_len": finite(s.ep_len),
                    "eval_success": finite(s.eval_success), "actors": s.actor_rates,
                })
            );
            if tty {
                let b = display::block(&s, t, mode);
                display::redraw(&b, drawn);
                drawn = b.len();
            } else {
                println!("{line}");
            }
            last_summary = s.clone();
            prev = Some(cur);
            last_display = Instant::now();
            let r = &cfg.run;
            if r.max_seconds > 0.0 && t >= r.max_seconds {
                reason = format!("run.max_seconds = {} reached", r.max_seconds);
                break;
            }
            if r.max_env_steps > 0 && s.learner_env_steps >= r.max_env_steps {
                reason = format!("run.max_env_steps = {} reached", r.max_env_steps);
                break;
            }
            if r.max_episodes > 0 && s.learner_episodes >= r.max_episodes {
                reason = format!("run.max_episodes = {} reached", r.max_episodes);
                break;
            }
            if r.target_success > 0.0
                && s.eval_success.is_finite()
                && s.eval_success as f64 >= r.target_success
                && (r.target_episode_len <= 0.0
                    || (s.ep_len.is_finite() && s.ep_len as f64 >= r.target_episode_len))
            {
                reason = format!(
                    "target reached: eval success {:.3} >= {} and mean episode length {:.1} >= {} after {t:.1} s",
                    s.eval_success, r.target_success, s.ep_len, r.target_episode_len
                );
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!(
        "launcher: stopping ({})",
        reason.lines().next().unwrap_or("")
    );

    // Ordered stop: actors first (they flush and wait for the learner's receipt), then the
    // learner (final checkpoint), each with a deadline after which it is killed.
    for s in &slots {
        if let Some(c) = &s.child {
            signal(c, libc::SIGTERM);
        }
    }
    for s in &mut slots {
        if let Some(c) = &mut s.child {
            if wait_until(c, Duration::from_secs(20)).is_none() {
                eprintln!(
                    "launcher: actor {} did not stop within 20 s; killing it",
                    s.id
                );
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
    let _ = control.send_copy(proto::Control {
        protocol_version: proto::PROTOCOL_VERSION,
        kind: proto::control::STOP,
        seq: 1,
        unix_ns: proto::unix_ns(),
    });
    if !failed {
        signal(&learner, libc::SIGTERM);
        match wait_until(&mut learner, Duration::from_secs(180)) {
            Some(st) if !st.success() => {
                failed = true;
                eprintln!(
                    "launcher: the learner failed while stopping ({}):\n{}",
                    describe(&st),
                    tail(&logs.join("learner.err"), 20)
                );
            }
            Some(_) => {}
            None => {
                failed = true;
                eprintln!("launcher: the learner did not stop within 180 s; killing it");
                let _ = learner.kill();
                let _ = learner.wait();
            }
        }
    }
    let final_snapshot = Snapshot {
        at: Instant::now(),
        counters: reader.poll().unwrap_or_default(),
    };
    let final_summary = display::summarize(prev.as_ref(), &final_snapshot);
    drop(reader);
    drop(control);
    drop(node);
    let removed = proto::remove_run_files(&prefix);
    let left = proto::leftover_files(&prefix);
    if !left.is_empty() {
        eprintln!("launcher: warning: iceoryx2 files of the run left behind: {left:?}");
    }

    let measured: Vec<&(f64, f64, f64)> = window.iter().filter(|(t, _, _)| *t >= 3.0).collect();
    let mean_of = |f: fn(&(f64, f64, f64)) -> f64| {
        if measured.is_empty() {
            0.0
        } else {
            measured.iter().map(|x| f(x)).sum::<f64>() / measured.len() as f64
        }
    };
    let env_steps_per_s = mean_of(|x| x.1);
    let updates_per_s = mean_of(|x| x.2);
    let summary = serde_json::json!({
        "reason": reason,
        "failed": failed,
        "elapsed_s": start.elapsed().as_secs_f64(),
        "actors": opts.actors,
        "mode": mode,
        "actor_restarts": slots.iter().map(|s| s.restarts).collect::<Vec<_>>(),
        "env_steps_per_s_mean": env_steps_per_s,
        "updates_per_s_mean": updates_per_s,
        "actor_summaries": collect_tagged(&logs, "ACTOR_SUMMARY"),
        "learner_summary": collect_tagged(&logs, "LEARNER_SUMMARY"),
        "last_counters": {
            "learner_received": last_summary.received.max(final_summary.received),
            "eval_success": finite(last_summary.eval_success),
            "ep_len": finite(last_summary.ep_len),
            "ep_return": finite(last_summary.ep_return),
            "version": last_summary.version.max(final_summary.version),
        },
        "iceoryx2_files_removed": removed,
    });
    write_atomic(
        &dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    Ok(Outcome {
        run_dir: dir,
        reason,
        failed,
        last: last_summary,
        env_steps_per_s,
        updates_per_s,
    })
}

fn finite(x: f32) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// Collects `TAG key=value ...` lines from the children's stdout logs as JSON objects.
pub fn collect_tagged(logs: &Path, tag: &str) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(logs)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "out"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    for f in files {
        for l in std::fs::read_to_string(&f).unwrap_or_default().lines() {
            if let Some(rest) = l.strip_prefix(tag) {
                let mut m = serde_json::Map::new();
                for kv in rest.split_whitespace() {
                    if let Some((k, v)) = kv.split_once('=') {
                        let v = v.trim_matches('"');
                        let val = v
                            .parse::<f64>()
                            .map(serde_json::Value::from)
                            .unwrap_or_else(|_| v.into());
                        m.insert(k.into(), val);
                    }
                }
                out.push(serde_json::Value::Object(m));
            }
        }
    }
    out
}

/// `launcher stats`: attach to a running system and print its counters.
pub fn stats(dir: &Path, once: bool, interval: Duration) -> Result<()> {
    let (rec, cfg) = rundir::load(dir)?;
    let limits = proto::Limits::with_max_actors(cfg.run.max_actors as usize);
    let node =
        proto::create_node::<Ipc>(&rec.prefix, "stats").context("creating an iceoryx2 node")?;
    let mut reader = proto::CountersReader::new(&node, &limits)?;
    signals::install();
    let started = Instant::now();
    let mut prev: Option<Snapshot> = None;
    let tty = display::stdout_is_tty() && !once;
    let mut drawn = 0;
    loop {
        std::thread::sleep(interval);
        let cur = Snapshot {
            at: Instant::now(),
            counters: reader.poll()?,
        };
        if cur.counters.is_empty() {
            if started.elapsed() > Duration::from_secs(5) {
                anyhow::bail!(
                    "no process of run {} (prefix {}) is publishing counters",
                    dir.display(),
                    rec.prefix
                );
            }
            continue;
        }
        if prev.is_some() {
            let s = display::summarize(prev.as_ref(), &cur);
            let t = navfleet_protocol::unix_ns() as f64 / 1e9 - rec.started_unix_s;
            if tty {
                let b = display::block(&s, t, &format!("stats {}", rec.name));
                display::redraw(&b, drawn);
                drawn = b.len();
            } else {
                println!("{}", display::line(&s, t));
            }
            if once {
                return Ok(());
            }
        }
        prev = Some(cur);
        if signals::stop_requested() {
            return Ok(());
        }
    }
}
