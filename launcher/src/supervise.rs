//! Starting, supervising and stopping a run: the learner and N actors as child processes,
//! restarts of crashed actors with backoff, stop conditions, the ordered shutdown, and cleanup of
//! every shared-memory resource of the run.
//!
//! Lifecycle (see ARCHITECTURE.md): create run dir -> spawn learner -> spawn actors (they join
//! once the learner announces the run) -> supervise (1 s counters, 100 ms child checks) -> stop:
//! SIGTERM actors, wait (they flush and wait for the learner's receipt), then SIGTERM the learner
//! (final checkpoint), then remove the run's iceoryx2 files.
//!
//! [`run`] walks these phases in order: [`Launch::prepare`] (setup), [`Supervisor::spawn`]
//! (spawn/join), the supervise loop, [`Supervisor::stop_actors`] and
//! [`Supervisor::stop_learner`] (shutdown), and [`Supervisor::finish`] (cleanup and
//! `summary.json`).

use crate::display::{self, CountersSnapshot, Screen, Summary};
use crate::rundir::{self, write_atomic};
use crate::secret::RunSecret;
use crate::slot::{Role, Slot, Tended};
use crate::trusted::ChildCounters;
use anyhow::{Context, Result};
use navfleet_core::config::{RunConfig, RunSection};
use navfleet_core::signals;
use navfleet_protocol::{self as proto, Counters, CountersReader, Ipc};
use navfleet_runs::tensorboard::mirror::Mirror;
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How often the loop checks the children for exits and due restarts.
const CHILD_CHECK: Duration = Duration::from_millis(100);
/// How often the counters are sampled, shown and appended to `throughput.jsonl`.
const COUNTERS_INTERVAL: Duration = Duration::from_secs(1);
/// Samples taken before this many seconds (the warm-up) stay out of the run's mean rates.
const WARM_UP_S: f64 = 3.0;
/// How long a SIGTERMed actor may take to flush before it is killed.
const ACTOR_STOP_DEADLINE: Duration = Duration::from_secs(20);
/// How long a SIGTERMed learner may take to write its final checkpoint before it is killed.
const LEARNER_STOP_DEADLINE: Duration = Duration::from_secs(180);

/// What kind of run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Train: the learner trains, evaluates and checkpoints.
    Train,
    /// Bench: the learner only consumes and counts; measures the rollout fleet alone.
    Bench,
}

impl Mode {
    /// The mode's name in `run.json`, `summary.json` and the live display.
    fn name(self) -> &'static str {
        match self {
            Mode::Train => "train",
            Mode::Bench => "bench",
        }
    }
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
    /// Actors re-send their first step instead of stepping (`launcher bench --synthetic`).
    pub synthetic: bool,
    /// Accept actor hosts (`--listen`): this host's bridge listens there.
    pub listen: Option<Listen>,
}

/// `launcher train --listen`: where this host's bridge listens, and its link options.
#[derive(Debug, Clone)]
pub struct Listen {
    /// The endpoint (`tls/0.0.0.0:7447`).
    pub endpoint: String,
    /// The bridge's link options (`--tls-ca F ...` or `--insecure-tcp`).
    pub link_args: Vec<String>,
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

/// Runs a whole training (or bench) run and returns how it ended.
///
/// Errors never skip the cleanup: one in the supervise loop (e.g. a full disk while restarting
/// an actor) ends the run through the ordered stop as a failure, and one before or after it still
/// removes the run's iceoryx2 files.
pub fn run(cfg: RunConfig, opts: &Options) -> Result<Outcome> {
    let launch = Launch::prepare(cfg, opts)?;
    let prefix = launch.prefix.clone();
    let result = run_prepared(launch);
    if result.is_err() {
        // Every port of this process is dropped by now; the children are stopped.
        remove_run_files(&prefix);
    }
    result
}

/// [`run`] after the setup.
fn run_prepared(launch: Launch) -> Result<Outcome> {
    // The launcher's own ports live here rather than in the Supervisor: they must be dropped
    // before the run's files are removed, which `Supervisor::finish` does.
    let node = proto::create_node::<Ipc>(&launch.prefix, "launcher")
        .context("creating the launcher's iceoryx2 node")?;
    let mut reader =
        CountersReader::new(&node, &launch.limits).context("subscribing to the run's counters")?;
    let mut control = proto::ControlPublisher::new(&node, &launch.limits)
        .context("opening the control service")?;

    let mut sup = Supervisor::spawn(launch)?;
    // The bridge for actor hosts (`--listen`): restarted if it dies, like an actor.
    let mut bridge = match sup.launch.spawn_bridge() {
        Ok(b) => b,
        Err(e) => {
            sup.failed = true;
            sup.stop_actors();
            sup.stop_learner();
            return Err(e);
        }
    };
    if let Some(b) = &bridge {
        sup.children.bridge(b.id());
    }
    let mut bridge_restarts = 0u32;
    let mut hosts = HostWatch::default();
    let reason = loop {
        if let Some(reason) = sup.interruption() {
            break reason;
        }
        if bridge.is_some() {
            hosts.show_changes(&sup.launch.dir.join("bridge.json"));
        }
        if let Some(st) = bridge.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            if bridge_restarts >= sup.launch.cfg.supervise.learner_restarts {
                sup.failed = true;
                break format!(
                    "the bridge failed {} times ({})",
                    bridge_restarts + 1,
                    describe(&st)
                );
            }
            bridge_restarts += 1;
            navfleet_core::elog!(
                "launcher: the bridge exited ({}); restarting it:\n{}",
                describe(&st),
                sup.launch.log_tail("bridge.err", 10)
            );
            match sup.launch.spawn_bridge() {
                Ok(b) => {
                    if let Some(b) = &b {
                        sup.children.bridge(b.id());
                    }
                    bridge = b;
                }
                Err(e) => {
                    sup.failed = true;
                    break format!("error: restarting the bridge: {e:#}");
                }
            }
        }
        match sup.tend_children() {
            // Frees the dead process's ports at once (and unblocks anyone waiting on it).
            Ok(Ok(true)) => {
                let _ = node.try_cleanup_dead_nodes();
            }
            Ok(Ok(false)) => {}
            Ok(Err(why)) => {
                sup.failed = true;
                break why;
            }
            Err(e) => {
                sup.failed = true;
                break format!("error: {e:#}");
            }
        }
        match sup.sample_counters(&mut reader) {
            Ok(Some(reason)) => break reason,
            Ok(None) => {}
            Err(e) => {
                sup.failed = true;
                break format!("error: {e:#}");
            }
        }
        std::thread::sleep(CHILD_CHECK);
    };
    // The live block stays as last drawn; the shutdown's messages go below it.
    sup.meter.screen.close();
    navfleet_core::elog!(
        "launcher: stopping ({})",
        reason.lines().next().unwrap_or("")
    );

    // Ordered stop: actors first (they flush and wait for the learner's receipt), then the
    // learner (final checkpoint), each with a deadline after which it is killed.
    sup.stop_actors();
    // Best effort: a learner that misses it still gets SIGTERM next.
    let _ = control.send_stop();
    sup.stop_learner();
    // The bridge tells the actor hosts the run is over on the stop command; SIGTERM if not.
    if let Some(b) = bridge.as_mut() {
        if wait_until(b, Duration::from_secs(3)).is_none() {
            signal(b, libc::SIGTERM);
            if wait_until(b, Duration::from_secs(5)).is_none() {
                let _ = b.kill();
                let _ = b.wait();
            }
        }
    }

    let final_counters = reader.poll().unwrap_or_default();
    drop(reader);
    drop(control);
    drop(node);
    sup.finish(reason, final_counters)
}

/// Which actor hosts the bridge reports present (`--listen`): a change is shown under the live
/// block as it happens (a host is gone once its link's lease ran out, 10 s at most).
#[derive(Debug, Default)]
struct HostWatch {
    present: std::collections::BTreeMap<String, bool>,
    last: Option<Instant>,
}

impl HostWatch {
    /// Reads the bridge's counts (at most once a second) and shows hosts that came or went.
    fn show_changes(&mut self, path: &Path) {
        if self.last.is_some_and(|t| t.elapsed() < COUNTERS_INTERVAL) {
            return;
        }
        self.last = Some(Instant::now());
        let Some(v) = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        else {
            return;
        };
        let Some(hosts) = v["hosts"].as_object() else {
            return;
        };
        for (k, h) in hosts {
            let now = h["present"].as_bool().unwrap_or(false);
            if self.present.insert(k.clone(), now) != Some(now) {
                let what = if now {
                    "joined"
                } else {
                    "is gone (its in-flight data is counted lost)"
                };
                display::notice(&format!(
                    "launcher: actor host {k} {what}; relayed {} transitions so far",
                    h["transitions"].as_u64().unwrap_or(0)
                ));
            }
        }
    }
}

/// Setup, decided before the first child starts: the checked options and binaries, the run
/// directory, and what the children are told.
struct Launch {
    cfg: RunConfig,
    actors: u32,
    mode: Mode,
    resume: bool,
    synthetic: bool,
    learner_bin: PathBuf,
    actor_bin: PathBuf,
    dir: PathBuf,
    logs: PathBuf,
    prefix: String,
    limits: proto::Limits,
    /// The run directory's lock and the prefix's claim, held until the run is over.
    _guards: (rundir::DirLock, navfleet_protocol::leftovers::RunClaim),
    /// The run's secret, handed to each child through a pipe (never a file, argv or env).
    secret: RunSecret,
    /// Accepting actor hosts: the bridge's endpoint and link options.
    listen: Option<Listen>,
    bridge_bin: PathBuf,
}

impl Launch {
    /// Checks the options and the binaries, installs the signal handlers and creates the run
    /// directory (config.toml, run.json, the iceoryx2 config, logs/).
    fn prepare(mut cfg: RunConfig, opts: &Options) -> Result<Self> {
        // With --listen every actor may be on other hosts (`--actors 0`).
        let min = if opts.listen.is_some() { 0 } else { 1 };
        if opts.actors < min || opts.actors > cfg.run.max_actors {
            anyhow::bail!(
                "--actors {}: must be in {min}..=run.max_actors ({}){}",
                opts.actors,
                cfg.run.max_actors,
                if min == 1 {
                    " (0 only with --listen)"
                } else {
                    ""
                }
            );
        }
        if opts.mode == Mode::Bench {
            // The fleet alone: no evaluation competes for the cores.
            cfg.eval.interval_s = 0.0;
        }
        let learner_bin = opts.bin_dir.join("learner");
        let actor_bin = opts.bin_dir.join("actor");
        let bridge_bin = opts.bin_dir.join("bridge");
        let needed = [&learner_bin, &actor_bin, &bridge_bin];
        for b in &needed[..if opts.listen.is_some() { 3 } else { 2 }] {
            if !b.exists() {
                anyhow::bail!(
                    "{} not found (build with `cargo build --release --workspace --bins`)",
                    b.display()
                );
            }
        }
        signals::install();
        crate::clean::warn_about_leftovers();
        let rundir::OpenedRun {
            dir,
            record,
            guards,
        } = rundir::open(rundir::LaunchSpec {
            cfg: &cfg,
            runs_root: &opts.runs_root,
            explicit: opts.run_dir.as_deref(),
            actors: opts.actors,
            mode: opts.mode.name(),
            resume: opts.resume,
        })?;
        navfleet_core::elog!(
            "launcher: run {} ({} actors, mode {}), prefix {}; inspect with `launcher stats {}`",
            dir.display(),
            opts.actors,
            opts.mode.name(),
            record.prefix,
            dir.display()
        );
        Ok(Self {
            secret: RunSecret::generate()?,
            limits: proto::Limits::with_max_actors(cfg.run.max_actors as usize),
            cfg,
            actors: opts.actors,
            mode: opts.mode,
            resume: opts.resume,
            synthetic: opts.synthetic,
            learner_bin,
            actor_bin,
            logs: dir.join("logs"),
            dir,
            prefix: record.prefix,
            _guards: guards,
            listen: opts.listen.clone(),
            bridge_bin,
        })
    }

    /// Starts the bridge that accepts actor hosts (`--listen`); `None` without it.
    fn spawn_bridge(&self) -> Result<Option<Child>> {
        let Some(l) = &self.listen else {
            return Ok(None);
        };
        let mut args: Vec<String> = vec!["serve".into()];
        args.extend(self.common_args());
        args.extend([
            "--listen".into(),
            l.endpoint.clone(),
            "--local-actors".into(),
            self.actors.to_string(),
            "--stats".into(),
            self.dir.join("bridge.json").display().to_string(),
        ]);
        if self.mode == Mode::Bench {
            args.push("--bench".into());
        }
        args.extend(l.link_args.iter().cloned());
        spawn_child_with(
            &self.bridge_bin,
            &args,
            &self.logs,
            "bridge",
            Some(&self.secret),
        )
        .map(Some)
    }

    /// The arguments every child gets: the run's config file and iceoryx2 prefix.
    fn common_args(&self) -> Vec<String> {
        vec![
            "--config".into(),
            self.dir.join("config.toml").display().to_string(),
            "--prefix".into(),
            self.prefix.clone(),
        ]
    }

    /// Starts the learner; `restart` counts its earlier processes. The first one resumes only
    /// with `--resume`; a restarted one resumes from the run's latest usable checkpoint if there
    /// is one (a learner that died before its first checkpoint starts afresh, and says so).
    fn spawn_learner(&self, restart: u32) -> Result<Child> {
        let mut args = self.common_args();
        args.extend(["--run-dir".into(), self.dir.display().to_string()]);
        if self.mode == Mode::Bench {
            args.push("--consume-only".into());
        }
        let resume = if restart == 0 {
            self.resume
        } else {
            let has = has_checkpoint(&self.dir.join("checkpoints"));
            if !has && self.mode == Mode::Train {
                display::notice(
                    "launcher: the learner had written no checkpoint yet; its replacement starts afresh",
                );
            }
            has
        };
        if resume {
            args.push("--resume".into());
        }
        spawn_child_with(
            &self.learner_bin,
            &args,
            &self.logs,
            "learner",
            Some(&self.secret),
        )
    }

    /// Starts actor `id`; `restart` counts its earlier incarnations.
    fn spawn_actor(&self, id: u32, restart: u32) -> Result<Child> {
        let mut args = self.common_args();
        args.extend([
            "--actor-id".into(),
            id.to_string(),
            "--restart".into(),
            restart.to_string(),
        ]);
        if self.synthetic {
            args.push("--synthetic".into());
        }
        let name = format!("actor-{id}");
        spawn_child_with(
            &self.actor_bin,
            &args,
            &self.logs,
            &name,
            Some(&self.secret),
        )
    }

    /// The last `n` lines of a child's log file (e.g. `learner.err`).
    fn log_tail(&self, name: &str, n: usize) -> String {
        tail(&self.logs.join(name), n)
    }
}

/// [`spawn_child`] with the run's secret (for the bridge and `launcher join`'s children).
pub(crate) fn spawn_child_secret(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
    secret: &RunSecret,
) -> Result<Child> {
    spawn_child_with(bin, args, log_dir, log_name, Some(secret))
}

pub(crate) fn spawn_child(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
) -> Result<Child> {
    spawn_child_with(bin, args, log_dir, log_name, None)
}

/// [`spawn_child`], handing the child the run's `secret` (`--secret-fd`) when given.
fn spawn_child_with(
    bin: &Path,
    args: &[String],
    log_dir: &Path,
    log_name: &str,
    secret: Option<&RunSecret>,
) -> Result<Child> {
    let open_log = |ext: &str| {
        File::options()
            .create(true)
            .append(true)
            .open(log_dir.join(format!("{log_name}.{ext}")))
            .with_context(|| format!("opening log {log_name}.{ext}"))
    };
    let out = open_log("out")?;
    let err = open_log("err")?;
    let mut cmd = Command::new(bin);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        // Own process group: a terminal's Ctrl-C reaches only the launcher, which then stops
        // the children in order.
        .process_group(0);
    if let Some(secret) = secret {
        secret.hand_to(&mut cmd)?;
    }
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

/// Appends one line to a JSON-lines file.
pub(crate) fn append_line(path: &Path, line: &str) -> Result<()> {
    use std::io::Write;
    let mut f = File::options()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    writeln!(f, "{line}").with_context(|| format!("writing {}", path.display()))
}

/// Whether `dir` holds a checkpoint directory (`ckpt-*`).
fn has_checkpoint(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|d| {
        d.flatten()
            .any(|e| e.file_name().to_string_lossy().starts_with("ckpt-") && e.path().is_dir())
    })
}

/// The last `n` lines of a log file.
pub(crate) fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

pub(crate) fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

pub(crate) fn wait_until(child: &mut Child, timeout: Duration) -> Option<ExitStatus> {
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

pub(crate) fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

/// The running launch: its children, the sampled counters, and whether it has failed.
struct Supervisor {
    launch: Launch,
    learner: Slot,
    actors: Vec<Slot>,
    meter: Meter,
    /// Mirrors the run's JSON lines into `tb/` (TensorBoard).
    tb: Mirror,
    failed: bool,
    /// Only the counters of these children count (display, logs, stop conditions).
    children: ChildCounters,
}

impl Supervisor {
    /// Spawn/join: the learner first, then the actors (they join once it announces the run).
    /// On an error, the children already started are killed and reaped before it is returned.
    fn spawn(launch: Launch) -> Result<Self> {
        let tb = Mirror::start(&launch.dir)?;
        let mut learner = Slot::new(Role::Learner, launch.spawn_learner(0)?);
        let mut actors = Vec::new();
        let started = (0..launch.actors)
            .try_for_each(|id| {
                actors.push(Slot::new(Role::Actor(id), launch.spawn_actor(id, 0)?));
                Ok(())
            })
            .and_then(|()| Meter::new(&launch.dir, launch.mode.name(), &launch.cfg.run));
        let meter = match started {
            Ok(m) => m,
            Err(e) => {
                for c in actors
                    .iter_mut()
                    .chain([&mut learner])
                    .filter_map(|s| s.child.as_mut())
                {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                return Err(e);
            }
        };
        Ok(Self {
            launch,
            learner,
            actors,
            meter,
            tb,
            failed: false,
            children: ChildCounters::default(),
        })
    }

    /// Why the run must end regardless of its counters, if it must: a stop signal.
    fn interruption(&mut self) -> Option<String> {
        signals::stop_requested().then(|| format!("signal {}", signals::last_signal()))
    }

    /// Reaps exited children, kills hung ones (no new counters record within
    /// `supervise.heartbeat_timeout_s`), and restarts those whose backoff is over: the learner
    /// from its latest checkpoint, actors with the next restart number. Returns whether one
    /// died, or why the run must fail (a budget used up).
    fn tend_children(&mut self) -> Result<Result<bool, String>> {
        let sv = &self.launch.cfg.supervise;
        let launch = &self.launch;
        let log_tail = |name: &str| launch.log_tail(name, 20);
        let mut someone_died = false;
        let slots = std::iter::once(&mut self.learner).chain(self.actors.iter_mut());
        for s in slots {
            let role = s.role;
            let tended = s.tend(sv, log_tail, |restart| match role {
                Role::Learner => launch.spawn_learner(restart),
                Role::Actor(id) => launch.spawn_actor(id, restart),
            })?;
            if let Some(line) = s.obituary.take() {
                append_line(&launch.dir.join("incarnations.jsonl"), &line.to_string())
                    .context("writing incarnations.jsonl")?;
            }
            match tended {
                Tended::Quiet | Tended::Restarted => {}
                Tended::Died => someone_died = true,
                Tended::GiveUp(why) => return Ok(Err(why)),
            }
        }
        Ok(Ok(someone_died))
    }

    /// Once per [`COUNTERS_INTERVAL`]: samples, shows and logs the counters (and mirrors the
    /// logs into tb/); returns the stop condition they meet, if any. Between samples, every
    /// loop turn ([`CHILD_CHECK`]) still checks the stop conditions on fresh counters, so a run
    /// stops within about 0.35 s (the learner publishes every 250 ms) of meeting its target
    /// instead of up to a second later (a solved run's time to solve counts it).
    fn sample_counters(&mut self, reader: &mut CountersReader<Ipc>) -> Result<Option<String>> {
        let counters = reader.poll().context("reading the run's counters")?;
        let counters = self.trusted(counters);
        if !self.meter.due() {
            let s = self.meter.summarize_final(counters.clone());
            let t = self.meter.start.elapsed().as_secs_f64();
            if stop_condition(&self.launch.cfg.run, &s, t).is_none() {
                return Ok(None);
            }
            // A stop between samples takes a full sample first, so the summary, the TRAIN line,
            // throughput.jsonl and tb/ all show the counters that met the condition.
        }
        for slot in std::iter::once(&mut self.learner).chain(self.actors.iter_mut()) {
            slot.observe(&counters);
        }
        let (s, t) = self.meter.sample(counters);
        self.tb.tick();
        Ok(stop_condition(&self.launch.cfg.run, &s, t))
    }

    /// The records of `counters` from this launcher's children (learner and current actors).
    fn trusted(&mut self, counters: Vec<Counters>) -> Vec<Counters> {
        for s in std::iter::once(&self.learner).chain(&self.actors) {
            if let Some(pid) = s.pid() {
                match s.role {
                    Role::Learner => self.children.spawned(pid, proto::role::LEARNER, 0),
                    Role::Actor(id) => self.children.spawned(pid, proto::role::ACTOR, id),
                }
            }
        }
        self.children.filter(counters)
    }

    /// SIGTERMs every running actor, then waits for each (killing it after the deadline).
    fn stop_actors(&mut self) {
        for c in self.actors.iter().filter_map(|s| s.child.as_ref()) {
            signal(c, libc::SIGTERM);
        }
        for s in &mut self.actors {
            let Some(c) = &mut s.child else { continue };
            if wait_until(c, ACTOR_STOP_DEADLINE).is_none() {
                navfleet_core::elog!(
                    "launcher: {} did not stop within {} s; killing it",
                    s.role.name(),
                    ACTOR_STOP_DEADLINE.as_secs()
                );
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }

    /// SIGTERMs a learner that is still running and waits for its final checkpoint; a failure
    /// or a kill after the deadline marks the run failed.
    fn stop_learner(&mut self) {
        // A learner that waits for its restart has nothing to write.
        let Some(learner) = self.learner.child.as_mut() else {
            return;
        };
        if self.failed {
            let _ = learner.kill();
            let _ = learner.wait();
            return;
        }
        signal(learner, libc::SIGTERM);
        match wait_until(learner, LEARNER_STOP_DEADLINE) {
            Some(st) if !st.success() => {
                self.failed = true;
                navfleet_core::elog!(
                    "launcher: the learner failed while stopping ({}):\n{}",
                    describe(&st),
                    self.launch.log_tail("learner.err", 20)
                );
            }
            Some(_) => {}
            None => {
                self.failed = true;
                navfleet_core::elog!(
                    "launcher: the learner did not stop within {} s; killing it",
                    LEARNER_STOP_DEADLINE.as_secs()
                );
                let _ = learner.kill();
                let _ = learner.wait();
            }
        }
    }

    /// Cleanup, once every iceoryx2 port of the launcher is dropped: removes the run's files,
    /// writes `summary.json` and returns the outcome. `final_counters` is the last poll, taken
    /// after the children stopped.
    fn finish(mut self, reason: String, final_counters: Vec<Counters>) -> Result<Outcome> {
        let final_counters = self.children.filter(final_counters);
        let final_summary = self.meter.summarize_final(final_counters);
        self.tb.finish(self.failed);
        let removed = remove_run_files(&self.launch.prefix);
        let (env_steps_per_s, updates_per_s) = self.meter.mean_rates();
        let last = &self.meter.last;
        let logs = &self.launch.logs;
        let summary = serde_json::json!({
            "reason": reason,
            "failed": self.failed,
            "elapsed_s": self.meter.start.elapsed().as_secs_f64(),
            "actors": self.launch.actors,
            "mode": self.launch.mode.name(),
            "actor_restarts": self.actors.iter().map(|s| s.restarts).collect::<Vec<_>>(),
            "learner_restarts": self.learner.restarts,
            "hung_kills": {
                "learner": self.learner.hung_kills,
                "actors": self.actors.iter().map(|s| s.hung_kills).collect::<Vec<_>>(),
            },
            "env_steps_per_s_mean": env_steps_per_s,
            "updates_per_s_mean": updates_per_s,
            "actor_summaries": collect_tagged(logs, "ACTOR_SUMMARY"),
            "learner_summary": collect_tagged(logs, "LEARNER_SUMMARY"),
            "last_counters": {
                "learner_received": last.received.max(final_summary.received),
                "eval_success": finite(last.eval_success),
                "ep_len": finite(last.ep_len),
                "ep_return": finite(last.ep_return),
                "version": last.version.max(final_summary.version),
            },
            // The learning signals (docs/metrics.md, "Learning signals"): those that held at the
            // end, every one raised during the run with when it was first seen, and the values.
            "learning": {
                "flags_at_end": proto::learning::names(last.learning_flags),
                "raised": self.meter.learning_seen.iter().map(|(name, t)| serde_json::json!({
                    "signal": name,
                    "first_seen_s": t,
                })).collect::<Vec<_>>(),
                "mean_value": finite(last.mean_value),
                "value_bound": finite(last.value_bound),
            },
            // The weights that met the target (the learner's target.json) when the run stopped
            // on it: what `launcher eval --checkpoint RUN`, `launcher export` and Python's
            // `Policy.load(RUN)` take.
            "kept": kept_record(&self.launch.dir, &reason),
            "iceoryx2_files_removed": removed,
            // `--listen`: what the bridge relayed, refused and dropped per actor host.
            "bridge": std::fs::read_to_string(self.launch.dir.join("bridge.json")).ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()),
            // Forgeries the launcher itself refused (ARCHITECTURE.md, "Trust boundary"); the
            // children's refusals are in their summaries (mac_refused_*).
            "launcher_refused": {
                "mac": proto::auth::refusals().per_channel.iter().zip(proto::Channel::ALL)
                    .map(|(n, c)| (c.short().to_string(), serde_json::json!(n)))
                    .collect::<serde_json::Map<_, _>>(),
                "counters_not_from_children": self.children.refused(),
            },
        });
        let summary_path = self.launch.dir.join("summary.json");
        write_atomic(
            &summary_path,
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )
        .with_context(|| {
            format!(
                "writing {} (the run ended: {reason})",
                summary_path.display()
            )
        })?;
        Ok(Outcome {
            run_dir: self.launch.dir,
            reason,
            failed: self.failed,
            last: self.meter.last,
            env_steps_per_s,
            updates_per_s,
        })
    }
}

/// Removes the run's iceoryx2 files and warns about any left behind; returns how many were
/// removed.
fn remove_run_files(prefix: &str) -> usize {
    let removed = proto::remove_run_files(prefix);
    let left = proto::leftover_files(prefix);
    if !left.is_empty() {
        navfleet_core::elog!("launcher: warning: iceoryx2 files of the run left behind: {left:?}");
    }
    removed
}

/// The learner's record of the weights that met the target (`target.json`, with the path of the
/// kept checkpoint), for a run that stopped on its target and whose kept checkpoint exists;
/// `null` otherwise.
fn kept_record(dir: &Path, reason: &str) -> serde_json::Value {
    if !reason.starts_with("target reached") {
        return serde_json::Value::Null;
    }
    let Some(v) = std::fs::read_to_string(dir.join("target.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    else {
        return serde_json::Value::Null;
    };
    match v["checkpoint"].as_str() {
        Some(c) if dir.join(c).join("model.safetensors").is_file() => v,
        _ => serde_json::Value::Null,
    }
}

/// The configured stop condition that summary `s`, taken `t` seconds into the run, meets.
fn stop_condition(r: &RunSection, s: &Summary, t: f64) -> Option<String> {
    if r.max_seconds > 0.0 && t >= r.max_seconds {
        return Some(format!("run.max_seconds = {} reached", r.max_seconds));
    }
    if r.max_env_steps > 0 && s.learner_env_steps >= r.max_env_steps {
        return Some(format!("run.max_env_steps = {} reached", r.max_env_steps));
    }
    if r.max_episodes > 0 && s.learner_episodes >= r.max_episodes {
        return Some(format!("run.max_episodes = {} reached", r.max_episodes));
    }
    if r.target_met(s.eval_success as f64, s.ep_len as f64) {
        return Some(format!(
            "target reached: eval success {:.3} >= {} and mean episode length {:.1} >= {} after {t:.1} s",
            s.eval_success, r.target_success, s.ep_len, r.target_episode_len
        ));
    }
    None
}

/// One sample of the measured window: seconds into the run, env steps/s, learner updates/s.
#[derive(Debug, Clone, Copy)]
struct Rates {
    t: f64,
    env_per_s: f64,
    updates_per_s: f64,
}

/// The counters as the supervise loop samples them: rates against the previous sample, the live
/// display, one line of `throughput.jsonl` per sample, and the window of rates the run's means
/// come from.
struct Meter {
    start: Instant,
    last_sample: Instant,
    prev: Option<CountersSnapshot>,
    last: Summary,
    screen: Screen,
    title: &'static str,
    window: Vec<Rates>,
    throughput_log: File,
    /// Every learning signal the learner raised during the run (`proto::learning::ALL` names),
    /// with the first time each was seen.
    learning_seen: Vec<(&'static str, f64)>,
}

impl Meter {
    fn new(dir: &Path, title: &'static str, run: &RunSection) -> Result<Self> {
        let screen = Screen::new(display::live_block(), run);
        let start = Instant::now();
        let throughput_log = File::options()
            .create(true)
            .append(true)
            .open(dir.join("throughput.jsonl"))
            .context("opening throughput.jsonl")?;
        Ok(Self {
            start,
            last_sample: Instant::now(),
            prev: None,
            last: Summary::default(),
            screen,
            title,
            window: Vec::new(),
            throughput_log,
            learning_seen: Vec::new(),
        })
    }

    fn due(&self) -> bool {
        self.last_sample.elapsed() >= COUNTERS_INTERVAL
    }

    /// Takes a sample; returns its summary and the seconds since the start.
    fn sample(&mut self, counters: Vec<Counters>) -> (Summary, f64) {
        use std::io::Write;
        let cur = CountersSnapshot::now(counters);
        let s = display::summarize(self.prev.as_ref(), &cur);
        let t = self.start.elapsed().as_secs_f64();
        if self.prev.is_some() {
            self.window.push(Rates {
                t,
                env_per_s: s.env_per_s,
                updates_per_s: s.updates_per_s,
            });
        }
        let _ = writeln!(self.throughput_log, "{}", throughput_record(&s, t));
        self.screen.show(&s, t, self.title);
        for (bit, name) in proto::learning::ALL {
            if s.learning_flags & bit != 0 && !self.learning_seen.iter().any(|(n, _)| *n == name) {
                self.learning_seen.push((name, t));
            }
        }
        self.last = s.clone();
        self.prev = Some(cur);
        self.last_sample = Instant::now();
        (s, t)
    }

    /// The summary of `counters`, with rates against the last sample (the final summary, and
    /// the stop checks between samples).
    fn summarize_final(&self, counters: Vec<Counters>) -> Summary {
        display::summarize(self.prev.as_ref(), &CountersSnapshot::now(counters))
    }

    /// Mean env steps/s and updates/s over the samples after the warm-up (0 without any).
    fn mean_rates(&self) -> (f64, f64) {
        let measured: Vec<&Rates> = self.window.iter().filter(|r| r.t >= WARM_UP_S).collect();
        let mean_of = |f: fn(&Rates) -> f64| {
            if measured.is_empty() {
                0.0
            } else {
                measured.iter().map(|r| f(r)).sum::<f64>() / measured.len() as f64
            }
        };
        (mean_of(|r| r.env_per_s), mean_of(|r| r.updates_per_s))
    }
}

/// One line of `throughput.jsonl` (docs/metrics.md describes the fields).
fn throughput_record(s: &Summary, t: f64) -> serde_json::Value {
    serde_json::json!({
        "time_s": t, "env_steps_per_s": s.env_per_s, "recv_per_s": s.recv_per_s,
        "updates_per_s": s.updates_per_s, "actor_env_steps": s.actor_env_steps,
        "received": s.received, "episodes": s.learner_episodes, "drops": s.drops, "replay": s.replay, "version": s.version,
        "ep_return": finite(s.ep_return), "ep_len": finite(s.ep_len),
        "eval_success": finite(s.eval_success), "actors": s.actor_rates,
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
pub(crate) fn collect_tagged(logs: &Path, tag: &str) -> Vec<serde_json::Value> {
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
                out.push(serde_json::Value::Object(parse_key_values(rest)));
            }
        }
    }
    out
}

/// `key=value key2="text"` as a JSON object; numbers become JSON numbers.
fn parse_key_values(text: &str) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    for kv in text.split_whitespace() {
        if let Some((k, v)) = kv.split_once('=') {
            let v = v.trim_matches('"');
            let val = v
                .parse::<f64>()
                .map(serde_json::Value::from)
                .unwrap_or_else(|_| v.into());
            m.insert(k.into(), val);
        }
    }
    m
}

/// `launcher stats`: attach to a running system and print its counters.
pub fn stats(dir: &Path, once: bool, interval: Duration) -> Result<()> {
    let (rec, cfg) = navfleet_runs::record::load(dir)?;
    let result = show_stats(dir, &rec, &cfg, once, interval);
    // Its node is dropped by now. Attaching created the run's iceoryx2 management file; a run
    // that is over (no live node, no launcher holding its claim) would keep it for ever, so
    // its files go as `launcher clean` would remove them. A live run refuses and keeps all.
    let _ = proto::leftovers::remove_dead(&rec.prefix);
    result
}

/// [`stats`] while attached to the run.
fn show_stats(
    dir: &Path,
    rec: &navfleet_runs::record::RunRecord,
    cfg: &RunConfig,
    once: bool,
    interval: Duration,
) -> Result<()> {
    let limits = proto::Limits::with_max_actors(cfg.run.max_actors as usize);
    let node =
        proto::create_node::<Ipc>(&rec.prefix, "stats").context("creating an iceoryx2 node")?;
    // `stats` was not started by the run's launcher, so it has no secret: it reads the counters
    // unverified, for display only (it decides nothing).
    let mut reader = CountersReader::new_unverified(&node, &limits)
        .context("subscribing to the run's counters")?;
    signals::install();
    let started = Instant::now();
    let mut prev: Option<CountersSnapshot> = None;
    let mut screen = Screen::new(display::live_block() && !once, &cfg.run);
    let title = format!("stats {}", rec.name);
    loop {
        std::thread::sleep(interval);
        let cur = CountersSnapshot::now(reader.poll().context("reading the run's counters")?);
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
            let t = proto::unix_ns() as f64 / 1e9 - rec.started_unix_s;
            screen.show(&s, t, &title);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tagged_lines_become_objects_with_numbers() {
        let m = parse_key_values(r#" actor=3 steps=1200 world="room" rate=1.5e3 stray"#);
        assert_eq!(m.len(), 4);
        assert_eq!(m["actor"], serde_json::json!(3.0));
        assert_eq!(m["steps"], serde_json::json!(1200.0));
        assert_eq!(m["world"], serde_json::json!("room"));
        assert_eq!(m["rate"], serde_json::json!(1500.0));
    }
}
