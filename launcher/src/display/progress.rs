//! Progress toward the run's stop conditions: one goal per configured condition (seconds, env
//! steps, episodes, the evaluation target), its fraction, and an ETA from the rate of the last
//! 10 s.

use super::summary::Summary;
use super::text::k;
use navfleet_core::config::RunSection;

/// What a stop condition counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum GoalKind {
    /// `run.max_seconds`: wall-clock seconds.
    Seconds,
    /// `run.max_env_steps`: env steps the learner received.
    EnvSteps,
    /// `run.max_episodes`: training episodes the learner saw finish.
    Episodes,
    /// `run.target_success`: the latest evaluation's success rate.
    EvalSuccess,
    /// `run.target_episode_len`: mean length of the last 100 training episodes.
    EpisodeLen,
}

impl GoalKind {
    pub(super) fn label(self) -> &'static str {
        match self {
            GoalKind::Seconds => "seconds",
            GoalKind::EnvSteps => "env steps",
            GoalKind::Episodes => "episodes",
            GoalKind::EvalSuccess => "eval success",
            GoalKind::EpisodeLen => "episode len",
        }
    }

    /// A budget to use up (shown with an ETA), not a target to reach.
    pub(super) fn is_budget(self) -> bool {
        matches!(
            self,
            GoalKind::Seconds | GoalKind::EnvSteps | GoalKind::Episodes
        )
    }

    pub(super) fn fmt(self, x: f64) -> String {
        if !x.is_finite() {
            return "-".into();
        }
        match self {
            GoalKind::Seconds => format!("{x:.0} s"),
            GoalKind::EnvSteps | GoalKind::Episodes => k(x),
            GoalKind::EvalSuccess => format!("{x:.3}"),
            GoalKind::EpisodeLen => format!("{x:.0}"),
        }
    }
}

/// Progress toward one configured stop condition.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Goal {
    pub(crate) kind: GoalKind,
    /// Where it stands (NaN: not known yet, e.g. before the first evaluation).
    pub(crate) value: f64,
    /// The value that stops the run.
    pub(crate) limit: f64,
    /// Seconds until the limit at the recent rate (budgets only; None: no rate yet).
    pub(crate) eta_s: Option<f64>,
}

impl Goal {
    /// How far along, in [0, 1] (0 while unknown).
    pub(crate) fn fraction(&self) -> f64 {
        if self.value.is_finite() && self.limit > 0.0 {
            (self.value / self.limit).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }

    /// `value / limit  pct%` and, for a budget, its ETA; for a target, value against target.
    pub(crate) fn text(&self) -> String {
        let head = format!(
            "{} / {}  {:>3.0}%",
            self.kind.fmt(self.value),
            self.kind.fmt(self.limit),
            100.0 * self.fraction()
        );
        if self.kind.is_budget() {
            let eta = self.eta_s.map_or_else(|| "-".into(), duration);
            format!("{head}  ETA {eta}")
        } else if self.value.is_finite() {
            let cmp = if self.value >= self.limit { ">=" } else { "<" };
            format!("{head}  (now {cmp} target)")
        } else if self.kind == GoalKind::EvalSuccess {
            format!("{head}  (no evaluation yet)")
        } else {
            format!("{head}  (no finished episode yet)")
        }
    }
}

/// `s` seconds as `42 s`, `3 min 05 s` or `2 h 07 min`.
pub(super) fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, s % 3600 / 60),
    }
}

/// The rates the ETAs use: over about this many recent seconds.
pub(super) const RATE_WINDOW_S: f64 = 10.0;

/// The rate of a cumulative count over the last [`RATE_WINDOW_S`] seconds.
#[derive(Debug, Clone, Default)]
pub(super) struct RecentRate {
    /// (seconds into the run, count), oldest first.
    samples: std::collections::VecDeque<(f64, f64)>,
}

impl RecentRate {
    /// Adds the count `v` at `t`; returns the rate per second (None until two samples span time).
    pub(super) fn push(&mut self, t: f64, v: f64) -> Option<f64> {
        if self
            .samples
            .back()
            .is_some_and(|&(lt, lv)| v < lv || t < lt)
        {
            // A new learner incarnation counts afresh: the old samples say nothing.
            self.samples.clear();
        }
        self.samples.push_back((t, v));
        while self.samples.len() > 2 && t - self.samples[1].0 >= RATE_WINDOW_S {
            self.samples.pop_front();
        }
        let &(t0, v0) = self.samples.front()?;
        (t > t0).then(|| (v - v0) / (t - t0))
    }
}

/// Seconds until `value` reaches `limit` at `rate` per second.
pub(super) fn eta(value: f64, limit: f64, rate: Option<f64>) -> Option<f64> {
    if value >= limit {
        return Some(0.0);
    }
    rate.filter(|r| *r > 0.0).map(|r| (limit - value) / r)
}

/// Progress toward the run's stop conditions (those `supervise::stop_condition` checks).
#[derive(Debug, Clone)]
pub(crate) struct StopProgress {
    run: RunSection,
    env_steps: RecentRate,
    episodes: RecentRate,
}

impl StopProgress {
    pub(crate) fn new(run: &RunSection) -> Self {
        Self {
            run: run.clone(),
            env_steps: RecentRate::default(),
            episodes: RecentRate::default(),
        }
    }

    /// One [`Goal`] per configured stop condition for summary `s`, taken `t` seconds into the
    /// run, in the order they are checked.
    pub(crate) fn update(&mut self, s: &Summary, t: f64) -> Vec<Goal> {
        let r = &self.run;
        let steps = s.learner_env_steps as f64;
        let episodes = s.learner_episodes as f64;
        let steps_rate = self.env_steps.push(t, steps);
        let episodes_rate = self.episodes.push(t, episodes);
        let count = |kind, value: f64, limit: u64, rate| Goal {
            kind,
            value,
            limit: limit as f64,
            eta_s: eta(value, limit as f64, rate),
        };
        let mut goals = Vec::new();
        if r.max_seconds > 0.0 {
            goals.push(Goal {
                kind: GoalKind::Seconds,
                value: t,
                limit: r.max_seconds,
                eta_s: Some((r.max_seconds - t).max(0.0)),
            });
        }
        if r.max_env_steps > 0 {
            goals.push(count(
                GoalKind::EnvSteps,
                steps,
                r.max_env_steps,
                steps_rate,
            ));
        }
        if r.max_episodes > 0 {
            goals.push(count(
                GoalKind::Episodes,
                episodes,
                r.max_episodes,
                episodes_rate,
            ));
        }
        if r.target_success > 0.0 {
            goals.push(Goal {
                kind: GoalKind::EvalSuccess,
                value: s.eval_success as f64,
                limit: r.target_success,
                eta_s: None,
            });
            if r.target_episode_len > 0.0 {
                goals.push(Goal {
                    kind: GoalKind::EpisodeLen,
                    value: s.ep_len as f64,
                    limit: r.target_episode_len,
                    eta_s: None,
                });
            }
        }
        goals
    }
}
