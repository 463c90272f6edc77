//! Running the sweep: as many cells' children at once as the plan allows (a `launcher train`,
//! then a `launcher eval` per world), their progress bars, what an exit means for the cell, the
//! ordered stop on a signal, and the results files.

use super::grid::{self};
use super::plan::{Cell, Plan};
use super::resume::{marker, read_json, resume_state, Resume};
use super::summary::{self, CellRecord, PointRecord};
use super::{SweepArgs, CHILD_STOP_DEADLINE};
use crate::rundir::write_atomic;
use crate::supervise::{describe, signal, spawn_child, tail, wait_until};
use anyhow::{bail, Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::Instant;

/// What a running cell's child is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    Train,
    Eval(usize),
}

/// A cell with a running child.
pub(super) struct Active {
    pub(super) cell: usize,
    pub(super) phase: Phase,
    pub(super) child: Child,
    pub(super) pending_evals: VecDeque<usize>,
    pub(super) bar: ProgressBar,
    pub(super) started: Instant,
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
pub(super) fn last_line(path: &Path) -> Option<String> {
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
pub(super) fn train_progress(cell: &Cell) -> (f64, String) {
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
pub(super) fn say(multi: &MultiProgress, line: &str) {
    if multi.is_hidden() {
        navfleet_core::elog!("{line}");
    } else {
        let _ = multi.println(line);
    }
}

/// Holds an exclusive lock on `<out>/.sweep.lock` while the sweep runs.
#[derive(Debug)]
pub(super) struct DirLock {
    pub(super) _file: std::fs::File,
}

impl DirLock {
    pub(super) fn take(out: &Path) -> Result<Self> {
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
pub(super) struct Runner<'a> {
    pub(super) args: &'a SweepArgs,
    pub(super) plan: Plan,
    pub(super) exe: PathBuf,
    pub(super) records: Vec<Option<CellRecord>>,
    pub(super) multi: MultiProgress,
    pub(super) overall: ProgressBar,
    pub(super) ran: usize,
    pub(super) skipped: usize,
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("plan", &self.plan)
            .finish_non_exhaustive()
    }
}

impl Runner<'_> {
    pub(super) fn total(&self) -> usize {
        self.plan.cells.len()
    }

    pub(super) fn finished(&self) -> usize {
        self.records.iter().filter(|r| r.is_some()).count()
    }

    pub(super) fn failed(&self) -> usize {
        self.records
            .iter()
            .flatten()
            .filter(|r| r.status == "failed")
            .count()
    }

    pub(super) fn cell_bar(&self, cell: &Cell) -> ProgressBar {
        let bar = self.multi.add(ProgressBar::new(1000));
        if let Ok(st) = ProgressStyle::with_template("  {prefix:28} [{bar:24}] {percent:>3}% {msg}")
        {
            bar.set_style(st.progress_chars("=> "));
        }
        bar.set_prefix(cell.name.clone());
        bar
    }

    /// Starts a cell's child: its training (from scratch) or its first missing evaluation.
    pub(super) fn start(&mut self, ci: usize) -> Result<Option<Active>> {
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
    pub(super) fn spawn_train(&self, ci: usize) -> Result<Child> {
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

    pub(super) fn spawn_eval(&self, ci: usize, e: usize) -> Result<Child> {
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
    pub(super) fn train_failure(
        &self,
        ci: usize,
        status: std::process::ExitStatus,
    ) -> Option<String> {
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
    pub(super) fn on_exit(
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
    pub(super) fn finish_cell(&mut self, ci: usize, failure: Option<(String, f64)>) {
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
    pub(super) fn point_records(&self) -> Vec<PointRecord> {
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
    pub(super) fn write_results(&self, complete: bool) -> Result<String> {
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
    pub(super) fn show(&self, active: &[Active], plain: bool) {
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
    pub(super) fn stop_all(&self, active: &mut [Active]) {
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
