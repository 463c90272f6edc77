//! `launcher sweep`: a grid (`--grid KEY=V1,V2 ..`) times seeds (`--seeds N`) over any config,
//! each cell a child `launcher train` (own run directory and iceoryx2 prefix) under
//! `<out>/cells/<cell>`, optionally followed by `launcher eval` in some worlds; as many cells at
//! once as the cores allow; resumable; results in `<out>/sweep.json` and `<out>/sweep.md`.
//!
//! - [`grid`]: the `--grid` syntax, grid points and cell names.
//! - `plan.rs`: the cells (grid point x seed) with their resolved configs and evaluations,
//!   checked before any child starts.
//! - `resume.rs`: where a cell stands on disk (finished, evaluations missing, or fresh).
//! - `runner.rs`: starting, polling and finishing the cells' children, the bars, the results.
//! - [`summary`]: final metrics per cell, mean and 95% interval per point, the table.
//!
//! Resuming: a cell is finished when `<cell>/sweep-cell.json` says its training succeeded with
//! the same resolved config (hash) and actor count, and every requested `eval/eval-<world>.json`
//! exists with the same protocol options. A finished cell is skipped; one whose training finished
//! but an evaluation is missing runs only the missing evaluations; any other cell directory is
//! deleted and the cell rerun from scratch.

mod grid;
mod plan;
mod resume;
mod runner;
mod summary;

pub use grid::GridError;

use crate::ConfigArgs;
use anyhow::{Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use navfleet_core::signals;
use plan::Plan;
use runner::{say, Active, DirLock, Runner};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How often running cells are polled and their bars refreshed.
pub(super) const POLL: Duration = Duration::from_millis(200);
/// How often a plain progress line is printed when the bars are hidden (stderr not a TTY).
pub(super) const PLAIN_PROGRESS: Duration = Duration::from_secs(30);
/// How long an interrupted cell's child may take to stop (a training's ordered stop has deadlines
/// of 20 s for the actors and 180 s for the learner).
pub(super) const CHILD_STOP_DEADLINE: Duration = Duration::from_secs(240);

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
