//! `launcher sweep`: a grid (`--grid KEY=V1,V2 ..`) times seeds (`--seeds N`) over any config,
//! each cell a child `launcher train` (own run directory and iceoryx2 prefix) under
//! `<out>/cells/<cell>`, optionally followed by `launcher eval` in some worlds; as many cells at
//! once as the cores allow; resumable; results in `<out>/sweep.json` and `<out>/sweep.md`.
//!
//! - [`grid`]: the `--grid` syntax, grid points and cell names.
//! - [`summary`]: final metrics per cell, mean and 95% interval per point, the table.
//!
//! Resuming: a cell is finished when `<cell>/sweep-cell.json` says its training succeeded with
//! the same resolved config (hash) and actor count, and every requested `eval/eval-<world>.json`
//! exists with the same protocol options. A finished cell is skipped; one whose training finished
//! but an evaluation is missing runs only the missing evaluations; any other cell directory is
//! deleted and the cell rerun from scratch.

mod grid;
mod summary;

pub use grid::GridError;

use crate::rundir::write_atomic;
use crate::supervise::{describe, signal, spawn_child, tail, wait_until};
use crate::{resolve_config, ConfigArgs};
use anyhow::{bail, Context, Result};
use grid::{Assign, Axis};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use navfleet_core::signals;
use navfleet_runs::eval::WorldChoice;
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};
use summary::{CellRecord, PointRecord};

/// How often running cells are polled and their bars refreshed.
const POLL: Duration = Duration::from_millis(200);
/// How often a plain progress line is printed when the bars are hidden (stderr not a TTY).
const PLAIN_PROGRESS: Duration = Duration::from_secs(30);
/// How long an interrupted cell's child may take to stop (a training's ordered stop has deadlines
/// of 20 s for the actors and 180 s for the learner).
const CHILD_STOP_DEADLINE: Duration = Duration::from_secs(240);

/// `launcher sweep`'s options.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The base configuration of every cell (as for `launcher train`).
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Sweep directory: cells/<cell>/ (run directories), sweep.json, sweep.md. Rerunning with the
    /// same directory skips the finished cells.
    #[arg(long)]
    pub out: PathBuf,
    /// A grid axis (repeatable; cells = product of the axes x seeds): KEY=V1,V2 with KEY a config
    /// key, env=FILE,.. (env fragments), config=FILE,.. (config files), actors=N,.., or
    /// NAME=LABEL{KEY=V;..},.. (named bundles). See `docs/results/README.md`.
    #[arg(long = "grid", value_name = "KEY=V1,V2,..")]
    pub grid: Vec<String>,
    /// Seeds per grid point: run.seed = seed-base, seed-base + 1, ...
    #[arg(long, default_value_t = 1)]
    pub seeds: u32,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub seed_base: u64,
    /// Actor processes per training (a grid's `actors` overrides it).
    #[arg(long, default_value_t = 2)]
    pub actors: u32,
    /// Trainings at once (default: max(1, cores / (actors + 1)), the largest actor count of the
    /// grid; one training is a learner and its actors).
    #[arg(long)]
    pub parallel: Option<usize>,
    /// Evaluate each trained cell in these worlds (`launcher eval --world`), e.g.
    /// `train,unseen-static`; `W1,W2@KEY=L1,L2` only in the cells whose grid KEY has one of those
    /// labels (repeatable).
    #[arg(long = "eval-world", value_name = "W1,W2[@KEY=L1,L2]")]
    pub eval_worlds: Vec<String>,
    /// Evaluation: targets to reach.
    #[arg(long, default_value_t = 100)]
    pub eval_targets: u32,
    /// Evaluation: steps without reaching before a restart.
    #[arg(long, default_value_t = 600)]
    pub eval_max_steps_per_target: u32,
    /// Evaluation: give up after this many attempts.
    #[arg(long, default_value_t = 10_000)]
    pub eval_max_attempts: u32,
}

/// One evaluation of a cell: the `--world` argument and its label (`eval-<label>.json`).
#[derive(Debug, Clone, PartialEq, Eq)]
struct EvalWorld {
    world: String,
    label: String,
}

/// One cell: a grid point and a seed, with everything its child processes are given.
#[derive(Debug, Clone)]
struct Cell {
    name: String,
    point: usize,
    seed: u64,
    actors: u32,
    config: ConfigArgs,
    config_hash: String,
    /// run.max_env_steps, run.max_episodes, run.max_seconds (for the progress bar).
    stops: (u64, u64, f64),
    evals: Vec<EvalWorld>,
    dir: PathBuf,
}

/// The whole sweep, checked before any child starts.
#[derive(Debug)]
struct Plan {
    axes: Vec<Axis>,
    points: Vec<Vec<usize>>,
    point_names: Vec<String>,
    seeds: Vec<u64>,
    cells: Vec<Cell>,
    parallel: usize,
    eval_labels: Vec<String>,
}

/// A `--eval-world` spec: worlds, and the condition (axis key, labels) if any.
type EvalSpec = (Vec<EvalWorld>, Option<(String, Vec<String>)>);

fn parse_eval_spec(spec: &str, axes: &[Axis]) -> Result<EvalSpec> {
    let (worlds, cond) = match spec.rsplit_once('@') {
        Some((w, c)) => (w, Some(c)),
        None => (spec, None),
    };
    let worlds: Vec<EvalWorld> = worlds
        .split(',')
        .map(str::trim)
        .filter(|w| !w.is_empty())
        .map(|w| EvalWorld {
            world: w.to_string(),
            label: WorldChoice::parse(w).label(),
        })
        .collect();
    if worlds.is_empty() {
        bail!("--eval-world {spec:?}: no world given");
    }
    let cond = match cond {
        None => None,
        Some(c) => {
            let (key, labels) = c.split_once('=').with_context(|| {
                format!("--eval-world {spec:?}: expected W1,W2@KEY=L1,L2 after '@'")
            })?;
            let axis = axes
                .iter()
                .find(|a| a.key == key)
                .with_context(|| format!("--eval-world {spec:?}: {key:?} is not a --grid key"))?;
            let labels: Vec<String> = labels.split(',').map(|l| l.trim().to_string()).collect();
            for l in &labels {
                if !axis.choices.iter().any(|c| &c.label == l) {
                    bail!(
                        "--eval-world {spec:?}: {l:?} is not a label of --grid {} (labels: {})",
                        axis.key,
                        axis.choices
                            .iter()
                            .map(|c| c.label.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
            }
            Some((key.to_string(), labels))
        }
    };
    Ok((worlds, cond))
}

/// The base config args plus what a point's choices assign, and the cell's actor count.
fn cell_config(base: &ConfigArgs, actors: u32, assigns: &[&Assign]) -> (ConfigArgs, u32) {
    let mut c = base.clone();
    let mut n = actors;
    for a in assigns {
        match a {
            Assign::Set(s) => c.sets.push(s.clone()),
            Assign::Env(p) => c.envs.push(p.clone()),
            Assign::Config(p) => c.configs.push(p.clone()),
            Assign::Actors(k) => n = *k,
        }
    }
    (c, n)
}

impl Plan {
    /// Parses the grid and the eval specs and resolves every cell's config, so a bad spec, key
    /// or value stops the sweep before any training.
    fn new(a: &SweepArgs) -> Result<Self> {
        if a.seeds == 0 {
            bail!("--seeds 0: must be >= 1");
        }
        if a.parallel == Some(0) {
            bail!("--parallel 0: must be >= 1");
        }
        if a.eval_targets == 0 || a.eval_max_steps_per_target == 0 || a.eval_max_attempts == 0 {
            bail!(
                "--eval-targets, --eval-max-steps-per-target and --eval-max-attempts must be > 0"
            );
        }
        if a.config
            .sets
            .iter()
            .any(|s| s.trim_start().starts_with("run.seed="))
        {
            bail!("--set run.seed=..: a sweep sets run.seed per cell; use --seed-base and --seeds");
        }
        let axes = grid::parse_grid(&a.grid)?;
        // Each value alone over the base: a bad key or value is named with its --grid spec.
        for axis in &axes {
            for ch in &axis.choices {
                let (c, n) =
                    cell_config(&a.config, a.actors, &ch.assigns.iter().collect::<Vec<_>>());
                let cfg = resolve_config(&c)
                    .with_context(|| format!("--grid {}: value {}", axis.spec, ch.raw))?;
                if n > cfg.run.max_actors {
                    bail!(
                        "--grid {}: value {}: actors {n} > run.max_actors ({})",
                        axis.spec,
                        ch.raw,
                        cfg.run.max_actors
                    );
                }
            }
        }
        let evals: Vec<EvalSpec> = a
            .eval_worlds
            .iter()
            .map(|s| parse_eval_spec(s, &axes))
            .collect::<Result<_>>()?;
        let points = grid::points(&axes);
        let point_names: Vec<String> = points.iter().map(|p| grid::point_name(&axes, p)).collect();
        let seeds: Vec<u64> = (0..a.seeds as u64).map(|i| a.seed_base + i).collect();
        let mut cells = Vec::new();
        let mut eval_labels: Vec<String> = Vec::new();
        // Seed-major: every point's first seed comes before any second seed.
        for &seed in &seeds {
            for (pi, p) in points.iter().enumerate() {
                let assigns: Vec<&Assign> = axes
                    .iter()
                    .zip(p)
                    .flat_map(|(ax, &i)| ax.choices[i].assigns.iter())
                    .collect();
                let (mut config, actors) = cell_config(&a.config, a.actors, &assigns);
                config.sets.push(format!("run.seed={seed}"));
                let name = grid::cell_name(&point_names[pi], seed);
                let cfg = resolve_config(&config).with_context(|| format!("cell {name}"))?;
                if actors == 0 || actors > cfg.run.max_actors {
                    bail!(
                        "cell {name}: actors {actors} must be in 1..=run.max_actors ({})",
                        cfg.run.max_actors
                    );
                }
                let mut cell_evals: Vec<EvalWorld> = Vec::new();
                for (worlds, cond) in &evals {
                    let applies = cond.as_ref().is_none_or(|(key, labels)| {
                        axes.iter()
                            .zip(p)
                            .any(|(ax, &i)| &ax.key == key && labels.contains(&ax.choices[i].label))
                    });
                    for w in worlds.iter().filter(|_| applies) {
                        if !cell_evals.iter().any(|e| e.label == w.label) {
                            cell_evals.push(w.clone());
                        }
                    }
                }
                for w in &cell_evals {
                    let env = WorldChoice::parse(&w.world)
                        .env_config(&cfg)
                        .with_context(|| format!("cell {name}: --eval-world {}", w.world))?;
                    if env.obs_dim() != cfg.env.obs_dim()
                        || env.num_actions() != cfg.env.num_actions()
                    {
                        bail!(
                            "cell {name}: --eval-world {}: changes the observation or action sizes; an eval world may change the world only",
                            w.world
                        );
                    }
                    if !eval_labels.contains(&w.label) {
                        eval_labels.push(w.label.clone());
                    }
                }
                if name.len() > 200 {
                    bail!("cell {name}: the name is longer than 200 characters; use shorter labels (file stems or NAME=LABEL{{..}} bundles)");
                }
                cells.push(Cell {
                    dir: a.out.join("cells").join(&name),
                    name,
                    point: pi,
                    seed,
                    actors,
                    config_hash: format!("{:016x}", cfg.config_hash()),
                    stops: (
                        cfg.run.max_env_steps,
                        cfg.run.max_episodes,
                        cfg.run.max_seconds,
                    ),
                    config,
                    evals: cell_evals,
                });
            }
        }
        let mut names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            bail!(
                "two cells are named {:?} (labels that differ only in characters outside [A-Za-z0-9._+-]); use NAME=LABEL{{..}} bundles",
                w[0]
            );
        }
        let max_actors = cells.iter().map(|c| c.actors).max().unwrap_or(a.actors) as usize;
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let parallel = a.parallel.unwrap_or((cores / (max_actors + 1)).max(1));
        Ok(Self {
            axes,
            points,
            point_names,
            seeds,
            cells,
            parallel,
            eval_labels,
        })
    }
}

/// Where a cell stands on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Resume {
    /// Trained and every evaluation present: nothing to do.
    Finished,
    /// Trained; these evaluations (indices into `Cell::evals`) are missing.
    Evals(Vec<usize>),
    /// Not trained (or trained with another config): from scratch.
    Fresh,
}

/// The record a cell's successful training leaves: what it was trained with.
fn marker(cell: &Cell) -> serde_json::Value {
    serde_json::json!({
        "name": cell.name, "seed": cell.seed, "actors": cell.actors,
        "config_hash": cell.config_hash, "status": "trained",
    })
}

fn read_json(path: &Path) -> Option<serde_json::Value> {
    summary::read_json(path).ok()
}

fn resume_state(cell: &Cell, a: &SweepArgs) -> Resume {
    if read_json(&cell.dir.join("sweep-cell.json")) != Some(marker(cell)) {
        return Resume::Fresh;
    }
    let want = (
        a.eval_targets,
        a.eval_max_steps_per_target,
        a.eval_max_attempts,
    );
    let missing: Vec<usize> = (0..cell.evals.len())
        .filter(|&i| {
            let got = read_json(&summary::eval_file(&cell.dir, &cell.evals[i].label)).map(|e| {
                let o = &e["options"];
                let u = |k: &str| o[k].as_u64().unwrap_or(0) as u32;
                (u("targets"), u("max_steps_per_target"), u("max_attempts"))
            });
            got != Some(want)
        })
        .collect();
    if missing.is_empty() {
        Resume::Finished
    } else {
        Resume::Evals(missing)
    }
}

/// What a running cell's child is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Train,
    Eval(usize),
}

/// A cell with a running child.
struct Active {
    cell: usize,
    phase: Phase,
    child: Child,
    pending_evals: VecDeque<usize>,
    bar: ProgressBar,
    started: Instant,
}

impl std::fmt::Debug for Active {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Active")
            .field("cell", &self.cell)
            .field("phase", &self.phase)
            .finish_non_exhaustive()
    }
}

/// The last line of a file, reading at most its last 8 KiB.
fn last_line(path: &Path) -> Option<String> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(8192))).ok()?;
    let mut s = String::new();
    f.read_to_string(&mut s).ok()?;
    s.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(str::to_string)
}

/// A training's progress in [0, 1] toward its nearest configured stop condition, and a message,
/// from the last line of its `throughput.jsonl`.
fn train_progress(cell: &Cell) -> (f64, String) {
    let Some(v) = last_line(&cell.dir.join("throughput.jsonl"))
        .and_then(|l| serde_json::from_str::<serde_json::Value>(&l).ok())
    else {
        return (0.0, "train: starting".into());
    };
    let f = |k: &str| v[k].as_f64().unwrap_or(0.0);
    let (steps, episodes, t) = (f("received"), f("episodes"), f("time_s"));
    let (max_steps, max_episodes, max_s) = cell.stops;
    let mut frac: f64 = 0.0;
    if max_steps > 0 {
        frac = frac.max(steps / max_steps as f64);
    }
    if max_episodes > 0 {
        frac = frac.max(episodes / max_episodes as f64);
    }
    if max_s > 0.0 {
        frac = frac.max(t / max_s);
    }
    (
        frac.clamp(0.0, 1.0),
        format!("train: {steps:.0} env steps, {episodes:.0} episodes, {t:.0} s"),
    )
}

/// Prints a line beside the bars, or plainly to stderr when they are hidden.
fn say(multi: &MultiProgress, line: &str) {
    if multi.is_hidden() {
        navfleet_core::elog!("{line}");
    } else {
        let _ = multi.println(line);
    }
}

/// Holds an exclusive lock on `<out>/.sweep.lock` while the sweep runs.
#[derive(Debug)]
struct DirLock {
    _file: std::fs::File,
}

impl DirLock {
    fn take(out: &Path) -> Result<Self> {
        use std::os::fd::AsRawFd;
        let p = out.join(".sweep.lock");
        let f = std::fs::File::create(&p).with_context(|| format!("creating {}", p.display()))?;
        // SAFETY: flock(2) on a descriptor we own; released when the file is closed.
        if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            bail!("another `launcher sweep` is running in {}", out.display());
        }
        Ok(Self { _file: f })
    }
}

/// The sweep being run: the plan, the results so far, and the bars.
struct Runner<'a> {
    args: &'a SweepArgs,
    plan: Plan,
    exe: PathBuf,
    records: Vec<Option<CellRecord>>,
    multi: MultiProgress,
    overall: ProgressBar,
    ran: usize,
    skipped: usize,
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("plan", &self.plan)
            .finish_non_exhaustive()
    }
}

impl Runner<'_> {
    fn total(&self) -> usize {
        self.plan.cells.len()
    }

    fn finished(&self) -> usize {
        self.records.iter().filter(|r| r.is_some()).count()
    }

    fn failed(&self) -> usize {
        self.records
            .iter()
            .flatten()
            .filter(|r| r.status == "failed")
            .count()
    }

    fn cell_bar(&self, cell: &Cell) -> ProgressBar {
        let bar = self.multi.add(ProgressBar::new(1000));
        if let Ok(st) = ProgressStyle::with_template("  {prefix:28} [{bar:24}] {percent:>3}% {msg}")
        {
            bar.set_style(st.progress_chars("=> "));
        }
        bar.set_prefix(cell.name.clone());
        bar
    }

    /// Starts a cell's child: its training (from scratch) or its first missing evaluation.
    fn start(&mut self, ci: usize) -> Result<Option<Active>> {
        let cell = &self.plan.cells[ci];
        let state = resume_state(cell, self.args);
        let trained = state != Resume::Fresh;
        let pending: VecDeque<usize> = match state {
            Resume::Finished => {
                self.skipped += 1;
                let line = format!(
                    "sweep: [{}/{}] {} already done, skipped",
                    self.finished() + 1,
                    self.total(),
                    cell.name
                );
                say(&self.multi, &line);
                self.finish_cell(ci, None);
                return Ok(None);
            }
            Resume::Evals(v) => v.into(),
            Resume::Fresh => {
                if cell.dir.exists() {
                    std::fs::remove_dir_all(&cell.dir).with_context(|| {
                        format!("removing the unfinished cell {}", cell.dir.display())
                    })?;
                }
                VecDeque::new()
            }
        };
        self.ran += 1;
        let bar = self.cell_bar(cell);
        let started = Instant::now();
        say(
            &self.multi,
            &format!(
                "sweep: start {}{}",
                cell.name,
                if trained {
                    " (trained; evaluating)"
                } else {
                    ""
                }
            ),
        );
        let mut pending = pending;
        let (phase, child) = match pending.pop_front() {
            Some(e) if trained => (Phase::Eval(e), self.spawn_eval(ci, e)?),
            _ => (Phase::Train, self.spawn_train(ci)?),
        };
        Ok(Some(Active {
            cell: ci,
            phase,
            child,
            pending_evals: pending,
            bar,
            started,
        }))
    }
}

impl Runner<'_> {
    fn spawn_train(&self, ci: usize) -> Result<Child> {
        let cell = &self.plan.cells[ci];
        let logs = cell.dir.join("sweep-logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
        let mut args: Vec<String> = vec![
            "train".into(),
            "--actors".into(),
            cell.actors.to_string(),
            "--run-dir".into(),
            cell.dir.display().to_string(),
        ];
        for c in &cell.config.configs {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        for e in &cell.config.envs {
            args.extend(["--env".into(), e.display().to_string()]);
        }
        for s in &cell.config.sets {
            args.extend(["--set".into(), s.clone()]);
        }
        spawn_child(&self.exe, &args, &logs, "train")
    }

    fn spawn_eval(&self, ci: usize, e: usize) -> Result<Child> {
        let cell = &self.plan.cells[ci];
        let w = &cell.evals[e];
        let a = self.args;
        let logs = cell.dir.join("sweep-logs");
        std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
        let args: Vec<String> = vec![
            "eval".into(),
            "--checkpoint".into(),
            cell.dir.display().to_string(),
            "--world".into(),
            w.world.clone(),
            "--no-trajectory".into(),
            "--out".into(),
            cell.dir.join("eval").display().to_string(),
            "--targets".into(),
            a.eval_targets.to_string(),
            "--max-steps-per-target".into(),
            a.eval_max_steps_per_target.to_string(),
            "--max-attempts".into(),
            a.eval_max_attempts.to_string(),
        ];
        spawn_child(&self.exe, &args, &logs, &format!("eval-{}", w.label))
    }

    /// Why a finished training is not a usable cell, if it is not.
    fn train_failure(&self, ci: usize, status: std::process::ExitStatus) -> Option<String> {
        let cell = &self.plan.cells[ci];
        let err_tail = || tail(&cell.dir.join("sweep-logs").join("train.err"), 8);
        if !status.success() {
            return Some(format!(
                "training exited with {}; last lines of {}:\n{}",
                describe(&status),
                cell.dir.join("sweep-logs/train.err").display(),
                err_tail()
            ));
        }
        let Some(s) = read_json(&cell.dir.join("summary.json")) else {
            return Some("training exited 0 but wrote no readable summary.json".into());
        };
        let reason = s["reason"].as_str().unwrap_or_default();
        if s["failed"].as_bool() != Some(false) || reason.starts_with("signal") {
            return Some(format!("training ended without finishing: {reason}"));
        }
        None
    }

    /// Handles an exited child: the next evaluation, or the cell's end.
    fn on_exit(
        &mut self,
        mut act: Active,
        status: std::process::ExitStatus,
    ) -> Result<Option<Active>> {
        let ci = act.cell;
        let failure = match act.phase {
            Phase::Train => self.train_failure(ci, status).or_else(|| {
                let cell = &self.plan.cells[ci];
                let bytes = serde_json::to_vec_pretty(&marker(cell)).unwrap_or_default();
                act.pending_evals = (0..cell.evals.len()).collect();
                write_atomic(&cell.dir.join("sweep-cell.json"), &bytes)
                    .err()
                    .map(|e| format!("{e:#}"))
            }),
            Phase::Eval(e) => {
                let cell = &self.plan.cells[ci];
                let w = &cell.evals[e];
                (!status.success() || !summary::eval_file(&cell.dir, &w.label).exists()).then(
                    || {
                        format!(
                            "evaluation in {} exited with {}; last lines of its stderr:\n{}",
                            w.world,
                            describe(&status),
                            tail(
                                &cell
                                    .dir
                                    .join("sweep-logs")
                                    .join(format!("eval-{}.err", w.label)),
                                8
                            )
                        )
                    },
                )
            }
        };
        if failure.is_none() {
            if let Some(e) = act.pending_evals.pop_front() {
                act.phase = Phase::Eval(e);
                act.child = self.spawn_eval(ci, e)?;
                return Ok(Some(act));
            }
        }
        act.bar.finish_and_clear();
        self.multi.remove(&act.bar);
        let took = act.started.elapsed().as_secs_f64();
        self.finish_cell(ci, failure.map(|f| (f, took)));
        let rec = self.records[ci]
            .as_ref()
            .map(|r| (r.status.clone(), r.error.clone(), r.metrics.clone()));
        if let Some((status, error, metrics)) = rec {
            let name = &self.plan.cells[ci].name;
            let head = format!(
                "sweep: [{}/{}] {name} {status} after {took:.0} s",
                self.finished(),
                self.total()
            );
            let line = match error {
                Some(e) => format!("{head}: {e}"),
                None => {
                    let shown: Vec<String> = metrics
                        .iter()
                        .filter(|(k, _)| {
                            k.ends_with("success_rate")
                                || k.ends_with("total_score")
                                || *k == "eval_success"
                                || *k == "ep_len"
                        })
                        .map(|(k, v)| format!("{k}={v:.3}"))
                        .collect();
                    format!("{head}: {}", shown.join(" "))
                }
            };
            say(&self.multi, &line);
        }
        Ok(None)
    }

    /// Records a finished cell (done, or failed with a reason) and rewrites sweep.json.
    fn finish_cell(&mut self, ci: usize, failure: Option<(String, f64)>) {
        let cell = &self.plan.cells[ci];
        let labels: Vec<String> = cell.evals.iter().map(|w| w.label.clone()).collect();
        let (status, error, metrics) = match failure {
            Some((f, _)) => ("failed", Some(f), BTreeMap::new()),
            None => match summary::cell_metrics(&cell.dir, &labels) {
                Ok(m) => ("done", None, m),
                Err(e) => (
                    "failed",
                    Some(format!("reading its results: {e:#}")),
                    BTreeMap::new(),
                ),
            },
        };
        self.records[ci] = Some(CellRecord {
            name: cell.name.clone(),
            point: self.plan.point_names[cell.point].clone(),
            seed: cell.seed,
            status: status.into(),
            run_dir: format!("cells/{}", cell.name),
            error,
            metrics,
        });
        self.overall.set_position(self.finished() as u64);
        self.overall
            .set_message(format!("{} failed", self.failed()));
        if let Err(e) = self.write_results(false) {
            say(&self.multi, &format!("sweep: warning: {e:#}"));
        }
    }

    /// The grid points with their statistics.
    fn point_records(&self) -> Vec<PointRecord> {
        let cells: Vec<CellRecord> = self.records.iter().flatten().cloned().collect();
        self.plan
            .points
            .iter()
            .zip(&self.plan.point_names)
            .map(|(p, name)| {
                let (n, metrics) = summary::point_stats(&cells, name);
                PointRecord {
                    name: name.clone(),
                    label: grid::point_label(&self.plan.axes, p),
                    values: self
                        .plan
                        .axes
                        .iter()
                        .zip(p)
                        .map(|(a, &i)| (a.key.clone(), a.choices[i].label.clone()))
                        .collect(),
                    n,
                    metrics,
                }
            })
            .collect()
    }

    /// Writes sweep.json and sweep.md (atomically); returns the table.
    fn write_results(&self, complete: bool) -> Result<String> {
        let a = self.args;
        let points = self.point_records();
        let cells: Vec<CellRecord> = self
            .plan
            .cells
            .iter()
            .zip(&self.records)
            .map(|(c, r)| {
                r.clone().unwrap_or_else(|| CellRecord {
                    name: c.name.clone(),
                    point: self.plan.point_names[c.point].clone(),
                    seed: c.seed,
                    status: "not run".into(),
                    run_dir: format!("cells/{}", c.name),
                    error: None,
                    metrics: BTreeMap::new(),
                })
            })
            .collect();
        let doc = serde_json::json!({
            "format": "navfleet-sweep/1",
            "complete": complete,
            "grid": self.plan.axes.iter().map(|ax| serde_json::json!({
                "key": ax.key, "spec": ax.spec,
                "labels": ax.choices.iter().map(|c| c.label.clone()).collect::<Vec<_>>(),
                "values": ax.choices.iter().map(|c| c.raw.clone()).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "seeds": self.plan.seeds,
            "actors": a.actors,
            "parallel": self.plan.parallel,
            "base": {
                "configs": a.config.configs, "envs": a.config.envs, "sets": a.config.sets,
            },
            "eval_worlds": self.plan.eval_labels,
            "eval_options": {
                "targets": a.eval_targets, "max_steps_per_target": a.eval_max_steps_per_target,
                "max_attempts": a.eval_max_attempts,
            },
            "points": points,
            "cells": cells,
        });
        write_atomic(
            &a.out.join("sweep.json"),
            serde_json::to_string_pretty(&doc)?.as_bytes(),
        )?;
        let table = summary::table(&points, &self.plan.eval_labels);
        write_atomic(&a.out.join("sweep.md"), table.as_bytes())?;
        Ok(table)
    }

    /// Refreshes the bars; with hidden bars, prints a plain progress line.
    fn show(&self, active: &[Active], plain: bool) {
        for act in active {
            let cell = &self.plan.cells[act.cell];
            match act.phase {
                Phase::Train => {
                    let (f, msg) = train_progress(cell);
                    act.bar.set_position((f * 1000.0) as u64);
                    act.bar.set_message(msg);
                }
                Phase::Eval(e) => {
                    act.bar.set_position(1000);
                    act.bar.set_message(format!(
                        "eval {} ({}/{})",
                        cell.evals[e].world,
                        e + 1,
                        cell.evals.len()
                    ));
                }
            }
        }
        if plain && self.multi.is_hidden() {
            let running: Vec<String> = active
                .iter()
                .map(|act| {
                    let cell = &self.plan.cells[act.cell];
                    match act.phase {
                        Phase::Train => {
                            format!("{} train {:.0}%", cell.name, 100.0 * train_progress(cell).0)
                        }
                        Phase::Eval(e) => format!("{} eval {}", cell.name, cell.evals[e].world),
                    }
                })
                .collect();
            navfleet_core::elog!(
                "sweep: {}/{} cells finished ({} failed); running: {}",
                self.finished(),
                self.total(),
                self.failed(),
                running.join(", ")
            );
        }
    }

    /// Stops every running child (SIGTERM, then a kill after the deadline).
    fn stop_all(&self, active: &mut [Active]) {
        for act in active.iter() {
            signal(&act.child, libc::SIGTERM);
        }
        for act in active.iter_mut() {
            if wait_until(&mut act.child, CHILD_STOP_DEADLINE).is_none() {
                let _ = act.child.kill();
                let _ = act.child.wait();
            }
        }
    }
}

/// Runs `launcher sweep`; returns the exit code (0 all done, 1 some cell failed, 130
/// interrupted).
pub fn run(args: &SweepArgs) -> Result<i32> {
    let plan = Plan::new(args)?;
    std::fs::create_dir_all(args.out.join("cells"))
        .with_context(|| format!("creating {}", args.out.display()))?;
    let _lock = DirLock::take(&args.out)?;
    let exe = std::env::current_exe().context("locating the launcher's executable")?;
    signals::install();
    let multi = MultiProgress::new();
    let overall = multi.add(ProgressBar::new(plan.cells.len() as u64));
    if let Ok(st) = ProgressStyle::with_template(
        "sweep [{elapsed_precise}] [{bar:32}] {pos}/{len} cells, {msg}",
    ) {
        overall.set_style(st.progress_chars("=> "));
    }
    overall.set_message("0 failed");
    navfleet_core::elog!(
        "sweep: {} cells ({} grid points x {} seeds), {} at once, in {}",
        plan.cells.len(),
        plan.points.len(),
        plan.seeds.len(),
        plan.parallel,
        args.out.display()
    );
    let n = plan.cells.len();
    let mut r = Runner {
        args,
        plan,
        exe,
        records: vec![None; n],
        multi,
        overall,
        ran: 0,
        skipped: 0,
    };
    let mut queue: VecDeque<usize> = (0..n).collect();
    let mut active: Vec<Active> = Vec::new();
    let mut last_plain = Instant::now();
    let mut interrupted = false;
    while !queue.is_empty() || !active.is_empty() {
        if signals::stop_requested() {
            say(
                &r.multi,
                "sweep: interrupted; stopping the running cells (they rerun next time)",
            );
            r.stop_all(&mut active);
            interrupted = true;
            break;
        }
        while active.len() < r.plan.parallel {
            let Some(ci) = queue.pop_front() else { break };
            if let Some(act) = r.start(ci)? {
                active.push(act);
            }
        }
        let mut still = Vec::with_capacity(active.len());
        for mut act in active.drain(..) {
            match act.child.try_wait() {
                Ok(Some(status)) => {
                    if let Some(next) = r.on_exit(act, status)? {
                        still.push(next);
                    }
                }
                _ => still.push(act),
            }
        }
        active = still;
        let plain = last_plain.elapsed() >= PLAIN_PROGRESS;
        if plain {
            last_plain = Instant::now();
        }
        r.show(&active, plain);
        std::thread::sleep(POLL);
    }
    r.overall.finish_and_clear();
    let table = r.write_results(!interrupted && r.finished() == n)?;
    navfleet_core::out!("{table}");
    navfleet_core::out!(
        "SWEEP dir={} cells={} done={} failed={} ran={} skipped={} parallel={}",
        args.out.display(),
        n,
        r.finished() - r.failed(),
        r.failed(),
        r.ran,
        r.skipped,
        r.plan.parallel
    );
    Ok(if interrupted {
        130
    } else if r.failed() > 0 {
        1
    } else {
        0
    })
}
