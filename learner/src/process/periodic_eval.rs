//! The learner's periodic greedy evaluation (the LiDAR-spec study's §3.2 protocol on the
//! pure-Rust policy the actors run), on a helper thread so the update loop never waits for it;
//! each finished evaluation is one line of `evals.jsonl`.

use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::policy::{NetworkLayout, Policy};
use navfleet_core::seed::{derive_seed, stream};
use navfleet_core::sim::{
    evaluate, greedy_act, greedy_episodes, Action, EpisodesReport, EvalOptions, EvalReport,
};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Instant;

/// Schedules evaluations and records their results.
#[derive(Debug)]
pub(crate) struct PeriodicEval {
    path: PathBuf,
    running: Option<JoinHandle<Result<EvalRun>>>,
    last_start: Instant,
    done: u64,
    /// Success rate of the latest finished evaluation (NaN before the first).
    pub(crate) success: f32,
    /// Best success rate so far in this learner incarnation (0 before the first, so an evaluation that reaches no target is no new best).
    best: f64,
    /// Success rates of the two latest finished evaluations, newest first (NaN before them).
    recent: [f64; 2],
    /// The weights version and env steps of the evaluation running now.
    running_at: (u64, u64),
    /// The latest finished evaluation: what was evaluated and its `evals.jsonl` line.
    pub(crate) latest: Option<Evaluated>,
}

/// A finished evaluation with the weights it evaluated, so the weights that met a target can
/// be kept exactly (the learner has trained on since the evaluation started).
#[derive(Debug)]
pub(crate) struct Evaluated {
    /// 1 for the incarnation's first evaluation, and so on.
    pub(crate) index: u64,
    /// Weights version evaluated.
    pub(crate) version: u64,
    /// Env steps the learner had received when the evaluation started.
    pub(crate) env_steps: u64,
    /// The evaluated weights.
    pub(crate) weights: Vec<f32>,
    /// Its `evals.jsonl` line.
    pub(crate) line: serde_json::Value,
}

/// Where the learner was when an evaluation finished (for its `evals.jsonl` line).
#[derive(Debug, Clone, Copy)]
pub(crate) struct EvalStamp {
    pub(crate) time_s: f64,
    pub(crate) env_steps: u64,
    pub(crate) version: u64,
}

impl PeriodicEval {
    pub(crate) fn new(run_dir: &Path) -> Self {
        Self {
            path: run_dir.join("evals.jsonl"),
            running: None,
            last_start: Instant::now(),
            done: 0,
            success: f32::NAN,
            best: 0.0,
            recent: [f64::NAN; 2],
            running_at: (0, 0),
            latest: None,
        }
    }

    /// Best success rate of this incarnation (0 before the first evaluation).
    pub(crate) fn best(&self) -> f64 {
        self.best
    }

    /// True when the latest two evaluations both scored below half the best one so far: a
    /// policy that was good has collapsed (the learning signal `eval_collapse`).
    pub(crate) fn collapsed(&self) -> bool {
        self.best > 0.0 && self.recent.iter().all(|&r| r < 0.5 * self.best)
    }

    /// Starts an evaluation of `weights` (version `version`) if none is running, the interval
    /// has passed and the run has trained on enough env steps.
    pub(crate) fn maybe_start(
        &mut self,
        cfg: &RunConfig,
        layout: &NetworkLayout,
        weights: &[f32],
        version: u64,
        env_steps: u64,
    ) -> Result<()> {
        let e = &cfg.eval;
        if self.running.is_some()
            || e.interval_s <= 0.0
            || self.last_start.elapsed().as_secs_f64() < e.interval_s
            || env_steps < e.min_env_steps
        {
            return Ok(());
        }
        let (c, l, w) = (cfg.clone(), layout.clone(), weights.to_vec());
        let seed = derive_seed(cfg.run.seed, stream::EVAL_BASE + self.done);
        self.running = Some(
            std::thread::Builder::new()
                .name("eval".into())
                .spawn(move || run_eval(&c, &l, w, seed))
                .context("spawning the evaluation thread")?,
        );
        self.last_start = Instant::now();
        self.running_at = (version, env_steps);
        Ok(())
    }

    /// Collects a finished evaluation, if any, and appends its line to `evals.jsonl`. True when
    /// it set a new best success rate (the learner then checkpoints).
    pub(crate) fn poll(&mut self, at: EvalStamp) -> Result<bool> {
        if !self.running.as_ref().is_some_and(|t| t.is_finished()) {
            return Ok(false);
        }
        let mut new_best = false;
        match self.running.take().map(|t| t.join()) {
            Some(Ok(Ok(run))) => {
                let r = &run.report;
                self.success = r.success_rate as f32;
                self.done += 1;
                if r.success_rate > self.best {
                    self.best = r.success_rate;
                    new_best = true;
                }
                self.recent = [r.success_rate, self.recent[0]];
                let (weights_version, weights_env_steps) = self.running_at;
                let mut line = serde_json::json!({
                    "time_s": at.time_s,
                    "env_steps": at.env_steps,
                    "version": at.version,
                    "weights_version": weights_version,
                    "success_rate": r.success_rate,
                    "total_score": r.total_score,
                    "targets_reached": r.targets_reached,
                    "attempts": r.attempts,
                    "collisions": r.collisions,
                    "timeouts": r.timeouts,
                    "steps_per_target": r.steps_per_target,
                    "steps": run.steps,
                    "cpu_s": run.cpu_s,
                    "wall_s": run.wall_s,
                });
                if let Some(g) = &run.episodes {
                    line["greedy_episodes"] = g.episodes.into();
                    line["greedy_ep_len"] = g.mean_len.into();
                    line["greedy_return"] = g.mean_return.into();
                    line["greedy_collisions"] = g.collisions.into();
                }
                append_line(&self.path, &line.to_string())?;
                self.latest = Some(Evaluated {
                    index: self.done,
                    version: weights_version,
                    env_steps: weights_env_steps,
                    weights: run.weights,
                    line,
                });
            }
            Some(Ok(Err(e))) => {
                navfleet_core::elog!("learner: evaluation failed: {e:#}");
            }
            _ => {
                navfleet_core::elog!("learner: evaluation thread panicked");
            }
        }
        Ok(new_best)
    }
}

/// Greedy evaluation with the LiDAR-spec study's §3.2 protocol on the pure-Rust policy.
fn run_eval(
    cfg: &RunConfig,
    layout: &NetworkLayout,
    weights: Vec<f32>,
    seed: u64,
) -> Result<EvalRun> {
    lower_this_threads_priority();
    let policy = Policy::from_flat(layout, &weights)?;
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
        match greedy_act(&policy, obs, step) {
            Ok(a) => a,
            Err(e) => {
                failure.get_or_insert(e);
                Action::Index(0)
            }
        }
    };
    let (cpu0, t0) = (super::phases::thread_cpu_ns(), Instant::now());
    let report = evaluate(&cfg.env, &mut act, &opts, seed)?;
    // Episodes as the actors run them (the env's own rules), greedily, from their own seed.
    let episodes = match cfg.eval.greedy_episodes {
        0 => None,
        n => Some(greedy_episodes(
            &cfg.env,
            &mut act,
            n,
            seed ^ GREEDY_EPISODES_SALT,
        )?),
    };
    if let Some(e) = failure {
        return Err(e.into());
    }
    Ok(EvalRun {
        report,
        episodes,
        weights,
        cpu_s: super::phases::thread_cpu_ns().saturating_sub(cpu0) as f64 / 1e9,
        wall_s: t0.elapsed().as_secs_f64(),
        steps: step,
    })
}

/// Seeds the greedy episodes apart from the evaluation (same run seed, another world sequence).
const GREEDY_EPISODES_SALT: u64 = 0x6772_6565_6479_6570;

/// Nice value of the evaluation thread. On a two-core machine the update thread has one core
/// and the actors, the ingest thread and the evaluation share the other; an evaluation is the
/// one job whose lateness costs nothing but a later stop check, so it yields to the others.
const EVAL_NICE: libc::c_int = 10;

/// Lowers the calling thread's scheduling priority to [`EVAL_NICE`] (on Linux `setpriority` with
/// a thread id affects only that thread). Failure is harmless: the evaluation runs at the normal
/// priority, which is what it did before; it is said once per process.
fn lower_this_threads_priority() {
    // SAFETY: gettid and setpriority take plain integers and touch no memory of ours.
    let rc = unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, EVAL_NICE)
    };
    static WARNED: std::sync::Once = std::sync::Once::new();
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        WARNED.call_once(|| {
            navfleet_core::elog!(
                "learner: could not lower the evaluation thread's priority (it runs at the normal one): {e}"
            );
        });
    }
}

/// A finished evaluation and what it cost its thread.
#[derive(Debug)]
struct EvalRun {
    report: EvalReport,
    /// The greedy training-rule episodes (`eval.greedy_episodes > 0`).
    episodes: Option<EpisodesReport>,
    /// The weights evaluated (handed back for the kept checkpoint).
    weights: Vec<f32>,
    /// CPU seconds of the evaluation thread.
    cpu_s: f64,
    /// Wall seconds from start to finish.
    wall_s: f64,
    /// Env steps (policy forward passes) taken.
    steps: u64,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_evaluations_below_half_the_best_are_a_collapse_and_one_is_not() {
        let mut e = PeriodicEval::new(Path::new("/nonexistent"));
        assert!(!e.collapsed(), "no evaluation yet");
        let see = |e: &mut PeriodicEval, r: f64| {
            e.best = e.best.max(r);
            e.recent = [r, e.recent[0]];
        };
        see(&mut e, 0.0);
        see(&mut e, 0.0);
        assert!(!e.collapsed(), "never good, so nothing collapsed");
        see(&mut e, 1.0);
        see(&mut e, 0.4);
        assert!(!e.collapsed(), "one bad evaluation is noise");
        see(&mut e, 0.3);
        assert!(e.collapsed(), "two below half the best");
        see(&mut e, 0.9);
        assert!(!e.collapsed(), "recovered");
    }
}
