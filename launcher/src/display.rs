//! Live throughput counters: rates from two snapshots of every process's [`Counters`], rendered
//! as a refreshed block on a terminal (with an `indicatif` bar and ETA per configured stop
//! condition) or as one plain log line per interval otherwise.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressFinish, ProgressStyle};
use navfleet_core::config::RunSection;
use navfleet_protocol::{role, Counters};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Instant;

/// All counters seen at one moment.
#[derive(Debug, Clone)]
pub(crate) struct CountersSnapshot {
    /// When it was taken.
    pub(crate) at: Instant,
    /// Latest record per (role, id, incarnation).
    pub(crate) counters: Vec<Counters>,
}

impl CountersSnapshot {
    /// `counters`, as seen now.
    pub(crate) fn now(counters: Vec<Counters>) -> Self {
        Self {
            at: Instant::now(),
            counters,
        }
    }
}

/// Rates and levels derived from two snapshots.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// Env steps/s per actor id (all incarnations), sorted by id.
    pub actor_rates: Vec<(u32, f64)>,
    /// Total env steps/s over all actors.
    pub env_per_s: f64,
    /// Transitions received by the learner per second.
    pub recv_per_s: f64,
    /// Learner updates per second.
    pub updates_per_s: f64,
    /// Env steps counted by all actor incarnations.
    pub actor_env_steps: u64,
    /// Transitions dropped (counted by actors).
    pub drops: u64,
    /// Transitions received by the learner.
    pub received: u64,
    /// Batches the learner refused.
    pub refused: u64,
    /// Replay size.
    pub replay: u64,
    /// Learner's weight version.
    pub version: u64,
    /// Learner updates.
    pub updates: u64,
    /// Policy lag (mean) of recent transitions.
    pub lag_mean: f32,
    /// Max policy lag.
    pub lag_max: f32,
    /// Mean over actors of their last-100-episode mean return.
    pub ep_return: f32,
    /// Mean over actors of their last-100-episode mean length.
    pub ep_len: f32,
    /// Latest evaluation success rate (NaN: none yet).
    pub eval_success: f32,
    /// Latest loss.
    pub loss: f32,
    /// Env steps the learner has received (drives stop conditions).
    pub learner_env_steps: u64,
    /// Training episodes the learner has seen finish (drives `run.max_episodes`).
    pub learner_episodes: u64,
    /// Whether a learner record was seen.
    pub have_learner: bool,
    /// Live actor processes (records younger than 3 s).
    pub live_actors: usize,
    /// Records the learner refused in validation (out-of-range or non-finite fields).
    pub refused_invalid: u64,
    /// Updates the learner's loss guard skipped.
    pub skipped_updates: u64,
    /// The learner's rollbacks to its last good weights.
    pub rollbacks: u64,
    /// Weight publications the actors refused (all incarnations seen).
    pub weights_refused: u64,
    /// The learner's signs of learning going wrong (bits of `navfleet_protocol::learning`).
    pub learning_flags: u32,
    /// The learner's mean estimated value (mean Q or V) of its latest metrics window, or NaN.
    pub mean_value: f32,
    /// The largest value a return can have with the rewards seen (`max |r| / (1 - gamma)`), or
    /// NaN.
    pub value_bound: f32,
}

fn mean(v: impl Iterator<Item = f32>) -> f32 {
    let (s, n) = v
        .filter(|x| x.is_finite())
        .fold((0.0, 0), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f32::NAN
    } else {
        s / n as f32
    }
}

/// Derives the summary of `cur` (rates against `prev`, if any).
pub(crate) fn summarize(prev: Option<&CountersSnapshot>, cur: &CountersSnapshot) -> Summary {
    let dt = prev
        .map(|p| cur.at.duration_since(p.at).as_secs_f64())
        .unwrap_or(0.0);
    let key = |c: &Counters| (c.role, c.id, c.incarnation);
    let prev_map: BTreeMap<_, &Counters> = prev
        .map(|p| p.counters.iter().map(|c| (key(c), c)).collect())
        .unwrap_or_default();
    let rate = |c: &Counters, f: fn(&Counters) -> u64| -> f64 {
        match prev_map.get(&key(c)) {
            Some(p) if dt > 0.0 => f(c).saturating_sub(f(p)) as f64 / dt,
            None if dt > 0.0 => 0.0,
            _ => 0.0,
        }
    };
    let now_ns = navfleet_protocol::unix_ns();
    let mut s = Summary {
        lag_mean: f32::NAN,
        lag_max: f32::NAN,
        eval_success: f32::NAN,
        loss: f32::NAN,
        mean_value: f32::NAN,
        value_bound: f32::NAN,
        ..Default::default()
    };
    let mut per_actor: BTreeMap<u32, f64> = BTreeMap::new();
    let mut live_actor_records = Vec::new();
    for c in &cur.counters {
        match c.role {
            role::ACTOR => {
                let r = rate(c, |c| c.env_steps);
                *per_actor.entry(c.id).or_default() += r;
                s.env_per_s += r;
                s.actor_env_steps += c.env_steps;
                s.drops += c.drops;
                s.weights_refused += c.weights_refused;
                if now_ns.saturating_sub(c.unix_ns) < 3_000_000_000 {
                    live_actor_records.push(*c);
                }
            }
            role::LEARNER => {
                // The newest learner incarnation wins.
                s.have_learner = true;
                s.recv_per_s = rate(c, |c| c.transitions);
                s.updates_per_s = rate(c, |c| c.updates);
                s.received = c.transitions;
                s.refused = c.refused;
                s.replay = c.replay_size;
                s.version = c.weight_version;
                s.updates = c.updates;
                s.lag_mean = c.policy_lag_mean;
                s.lag_max = c.policy_lag_max;
                s.eval_success = c.eval_success;
                s.loss = c.loss;
                s.learner_env_steps = c.env_steps;
                s.learner_episodes = c.episodes;
                s.refused_invalid = c.refused_invalid;
                s.skipped_updates = c.skipped_updates;
                s.rollbacks = c.rollbacks;
                s.learning_flags = c.learning_flags;
                s.mean_value = c.mean_value;
                s.value_bound = c.value_bound;
            }
            _ => {}
        }
    }
    s.live_actors = live_actor_records.len();
    // The learner's figures cover the last 100 episodes of the whole run (the LiDAR-spec
    // study's criterion); the actors' (last 100 of each) are the fallback before the learner
    // has any.
    let learner = cur
        .counters
        .iter()
        .filter(|c| c.role == role::LEARNER)
        .max_by_key(|c| c.incarnation);
    s.ep_return = learner
        .map(|c| c.episode_return_avg)
        .filter(|x| x.is_finite())
        .unwrap_or_else(|| mean(live_actor_records.iter().map(|c| c.episode_return_avg)));
    s.ep_len = learner
        .map(|c| c.episode_len_avg)
        .filter(|x| x.is_finite())
        .unwrap_or_else(|| mean(live_actor_records.iter().map(|c| c.episode_len_avg)));
    s.actor_rates = per_actor.into_iter().collect();
    s
}

fn k(x: f64) -> String {
    if x >= 1e6 {
        format!("{:.2}M", x / 1e6)
    } else if x >= 1e3 {
        format!("{:.1}k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

fn f(x: f32, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

/// The numerical guards' counts that are non-zero (` invalid=3 skipped=12 ...`), or nothing:
/// a healthy run's line stays as it was.
fn guard_suffix(s: &Summary) -> String {
    [
        ("invalid", s.refused_invalid),
        ("skipped", s.skipped_updates),
        ("rollbacks", s.rollbacks),
        ("weights_refused", s.weights_refused),
    ]
    .iter()
    .filter(|(_, n)| *n > 0)
    .map(|(name, n)| format!(" {name}={n}"))
    .collect()
}

/// The learning signals that hold (` warning: value_above_bound (mean value 3.5e6 > bound
/// 4.0e4)`), or nothing: a run that learns well keeps its line as it was.
pub(crate) fn learning_suffix(s: &Summary) -> String {
    if s.learning_flags == 0 {
        return String::new();
    }
    let names = navfleet_protocol::learning::names(s.learning_flags).join(",");
    let e = |x: f32| {
        if x.is_finite() {
            format!("{x:.3e}")
        } else {
            "-".into()
        }
    };
    format!(
        " warning={names} (mean value {} bound {})",
        e(s.mean_value),
        e(s.value_bound)
    )
}

/// One plain log line (for logs and non-terminal stdout).
fn line(s: &Summary, elapsed_s: f64) -> String {
    let per: Vec<String> = s
        .actor_rates
        .iter()
        .map(|(i, r)| format!("a{i}={}", k(*r)))
        .collect();
    format!(
        "t={elapsed_s:.1}s env_steps/s={} [{}] recv/s={} drops={} refused={} updates/s={:.0} replay={} version={} lag={}/{} ep_return={} ep_len={} eval_success={} loss={}",
        k(s.env_per_s),
        per.join(" "),
        k(s.recv_per_s),
        s.drops,
        s.refused,
        s.updates_per_s,
        k(s.replay as f64),
        s.version,
        f(s.lag_mean, 1),
        f(s.lag_max, 0),
        f(s.ep_return, 1),
        f(s.ep_len, 0),
        f(s.eval_success, 3),
        f(s.loss, 4),
    ) + &guard_suffix(s)
        + &learning_suffix(s)
}

/// A multi-line block for a terminal.
fn block(s: &Summary, elapsed_s: f64, title: &str) -> Vec<String> {
    let per: Vec<String> = s
        .actor_rates
        .iter()
        .map(|(i, r)| format!("actor {i}: {}/s", k(*r)))
        .collect();
    vec![
        format!(
            "navfleet {title}   t = {elapsed_s:.0} s   live actors: {}",
            s.live_actors
        ),
        format!(
            "  env steps/s   {:>9}   ({})",
            k(s.env_per_s),
            per.join(", ")
        ),
        format!(
            "  learner       recv {}/s   updates {:.0}/s   replay {}   weights v{}{}",
            k(s.recv_per_s),
            s.updates_per_s,
            k(s.replay as f64),
            s.version,
            match guard_suffix(s) {
                g if g.is_empty() => g,
                g => format!("   guard:{g}"),
            }
        ),
        format!(
            "  transport     received {}   drops {}   refused {}   policy lag mean {} max {}",
            s.received,
            s.drops,
            s.refused,
            f(s.lag_mean, 1),
            f(s.lag_max, 0)
        ),
        format!(
            "  episodes      return {} (mean of last 100)   length {}   eval success {}   loss {}",
            f(s.ep_return, 1),
            f(s.ep_len, 0),
            f(s.eval_success, 3),
            f(s.loss, 4)
        ),
        format!(
            "  values        mean {}   bound {}{}",
            f(s.mean_value, 1),
            f(s.value_bound, 0),
            match learning_suffix(s) {
                w if w.is_empty() => w,
                w => format!("   LEARNING{w}"),
            }
        ),
    ]
}

/// Whether the live block is drawn: stdout and stderr are both terminals (the bars go to stderr,
/// and with stdout redirected the plain lines go there, as before).
pub(crate) fn live_block() -> bool {
    use std::io::IsTerminal;
    std::io::stdout().is_terminal() && std::io::stderr().is_terminal()
}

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
    fn label(self) -> &'static str {
        match self {
            GoalKind::Seconds => "seconds",
            GoalKind::EnvSteps => "env steps",
            GoalKind::Episodes => "episodes",
            GoalKind::EvalSuccess => "eval success",
            GoalKind::EpisodeLen => "episode len",
        }
    }

    /// A budget to use up (shown with an ETA), not a target to reach.
    fn is_budget(self) -> bool {
        matches!(
            self,
            GoalKind::Seconds | GoalKind::EnvSteps | GoalKind::Episodes
        )
    }

    fn fmt(self, x: f64) -> String {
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
fn duration(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, s % 3600 / 60),
    }
}

/// The rates the ETAs use: over about this many recent seconds.
const RATE_WINDOW_S: f64 = 10.0;

/// The rate of a cumulative count over the last [`RATE_WINDOW_S`] seconds.
#[derive(Debug, Clone, Default)]
struct RecentRate {
    /// (seconds into the run, count), oldest first.
    samples: std::collections::VecDeque<(f64, f64)>,
}

impl RecentRate {
    /// Adds the count `v` at `t`; returns the rate per second (None until two samples span time).
    fn push(&mut self, t: f64, v: f64) -> Option<f64> {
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
fn eta(value: f64, limit: f64, rate: Option<f64>) -> Option<f64> {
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

/// Positions of a goal's bar: its fraction in thousandths.
const BAR_LEN: u64 = 1000;

/// The live block on a terminal: one text line per [`block`] line, a heading, and one
/// `indicatif` bar per stop condition, redrawn in place on stderr.
#[derive(Debug)]
struct Live {
    multi: MultiProgress,
    lines: Vec<ProgressBar>,
    goals: Vec<ProgressBar>,
}

/// The multi-progress of the live screen, if one is drawn: [`notice`] prints above it.
static LIVE: Mutex<Option<MultiProgress>> = Mutex::new(None);

/// Prints `msg` on stderr; while a live block is drawn, above it (so neither garbles the
/// other). Messages printed while the block is up must go through here.
pub(crate) fn notice(msg: &str) {
    let live = LIVE.lock().ok().and_then(|l| l.clone());
    match live {
        Some(m) => m.suspend(|| navfleet_core::elog!("{msg}")),
        None => navfleet_core::elog!("{msg}"),
    };
}

impl Live {
    fn new(target: ProgressDrawTarget) -> Self {
        let multi = MultiProgress::with_draw_target(target);
        if let Ok(mut l) = LIVE.lock() {
            *l = Some(multi.clone());
        }
        Self {
            multi,
            lines: Vec::new(),
            goals: Vec::new(),
        }
    }

    fn bar(&self, template: &str) -> ProgressBar {
        let style = ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("#>-");
        // Abandon: a dropped bar stays as last drawn instead of jumping to 100%.
        self.multi.add(
            ProgressBar::new(BAR_LEN)
                .with_style(style)
                .with_finish(ProgressFinish::Abandon),
        )
    }

    fn show(&mut self, lines: &[String], goals: &[Goal]) {
        while self.lines.len() < lines.len() {
            let b = self.bar("{msg}");
            self.lines.push(b);
        }
        for (b, l) in self.lines.iter().zip(lines) {
            b.set_message(l.clone());
        }
        while self.goals.len() < goals.len() {
            let b = self.bar("    {prefix:<13} [{bar:30}] {msg}");
            self.goals.push(b);
        }
        for (b, g) in self.goals.iter().zip(goals) {
            b.set_prefix(g.kind.label());
            b.set_position((g.fraction() * BAR_LEN as f64).round() as u64);
            b.set_message(g.text());
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        for b in self.lines.iter().chain(&self.goals) {
            b.abandon();
        }
        if let Ok(mut l) = LIVE.lock() {
            *l = None;
        }
    }
}

/// Where the live counters go: a block with one progress bar per stop condition, redrawn in
/// place on a terminal (stderr), or one [`line`] per sample on stdout otherwise.
#[derive(Debug)]
pub(crate) struct Screen {
    live: Option<Live>,
    progress: StopProgress,
}

impl Screen {
    /// A screen that draws the live block when `live`, and prints lines otherwise; `run` holds
    /// the stop conditions whose progress the block shows.
    pub(crate) fn new(live: bool, run: &RunSection) -> Self {
        Self::with_target(live.then(ProgressDrawTarget::stderr), run)
    }

    /// A screen drawing the live block on `target` (None: plain lines on stdout).
    fn with_target(target: Option<ProgressDrawTarget>, run: &RunSection) -> Self {
        Self {
            live: target.map(Live::new),
            progress: StopProgress::new(run),
        }
    }

    /// Shows `s`, taken `elapsed_s` into the run, under `title`.
    pub(crate) fn show(&mut self, s: &Summary, elapsed_s: f64, title: &str) {
        let goals = self.progress.update(s, elapsed_s);
        match &mut self.live {
            Some(live) => {
                let mut lines = block(s, elapsed_s, title);
                lines.push(if goals.is_empty() {
                    "  stop          no stop condition configured: Ctrl-C or SIGTERM stops the run"
                        .into()
                } else {
                    "  stop at the first of:".into()
                });
                live.show(&lines, &goals);
            }
            // Stdout gone (e.g. `| head` exited): the line is dropped and the run goes on.
            None => {
                navfleet_core::out!("{}", line(s, elapsed_s));
            }
        }
    }

    /// Leaves the block as last drawn and stops drawing it, so what is printed next stays.
    pub(crate) fn close(&mut self) {
        self.live = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn actor(id: u32, steps: u64) -> Counters {
        Counters {
            role: role::ACTOR,
            id,
            incarnation: 1,
            env_steps: steps,
            unix_ns: navfleet_protocol::unix_ns(),
            episode_return_avg: 10.0 * (id + 1) as f32,
            episode_len_avg: f32::NAN,
            ..Default::default()
        }
    }

    #[test]
    fn learning_signals_show_in_the_line_and_the_block_only_when_raised() {
        let mut s = Summary {
            mean_value: 450.0,
            value_bound: 40_000.0,
            ..Default::default()
        };
        assert_eq!(learning_suffix(&s), "");
        assert!(!line(&s, 1.0).contains("warning"));
        s.learning_flags = navfleet_protocol::learning::VALUE_ABOVE_BOUND
            | navfleet_protocol::learning::EVAL_COLLAPSE;
        s.mean_value = 3.5e6;
        let w = learning_suffix(&s);
        assert!(w.contains("value_above_bound,eval_collapse"), "{w}");
        assert!(w.contains("3.500e6") && w.contains("4.000e4"), "{w}");
        assert!(line(&s, 1.0).ends_with(&w));
        let b = block(&s, 1.0, "train").join("\n");
        assert!(b.contains("LEARNING warning=value_above_bound"), "{b}");
    }

    #[test]
    fn rates_come_from_deltas_per_actor() {
        let t0 = Instant::now();
        let a = CountersSnapshot {
            at: t0,
            counters: vec![actor(0, 1000), actor(1, 0)],
        };
        let b = CountersSnapshot {
            at: t0 + Duration::from_secs(2),
            counters: vec![actor(0, 5000), actor(1, 2000)],
        };
        let s = summarize(Some(&a), &b);
        assert_eq!(s.actor_rates, vec![(0, 2000.0), (1, 1000.0)]);
        assert_eq!(s.env_per_s, 3000.0);
        assert_eq!(s.actor_env_steps, 7000);
        assert_eq!(s.ep_return, 15.0);
        assert!(
            s.ep_len.is_nan(),
            "NaN averages stay unknown instead of becoming 0"
        );
        assert!(line(&s, 2.0).contains("env_steps/s=3.0k"));
        assert!(
            !line(&s, 2.0).contains("skipped"),
            "no guard counts when all are 0"
        );
    }

    #[test]
    fn guard_counts_show_only_when_non_zero() {
        let learner = Counters {
            role: role::LEARNER,
            incarnation: 1,
            skipped_updates: 12,
            rollbacks: 4,
            ..Default::default()
        };
        let a = Counters {
            weights_refused: 2,
            ..actor(0, 10)
        };
        let s = summarize(None, &CountersSnapshot::now(vec![learner, a]));
        let l = line(&s, 1.0);
        assert!(
            l.ends_with(" skipped=12 rollbacks=4 weights_refused=2"),
            "{l}"
        );
        assert!(!l.contains("invalid="), "{l}");
        assert!(block(&s, 1.0, "train")[2]
            .ends_with("   guard: skipped=12 rollbacks=4 weights_refused=2"));
    }

    fn run_with(f: impl FnOnce(&mut RunSection)) -> RunSection {
        let mut r = RunSection::default();
        f(&mut r);
        r
    }

    #[test]
    fn one_goal_per_configured_stop_condition_with_etas_from_the_recent_rate() {
        let run = run_with(|r| {
            r.max_seconds = 100.0;
            r.max_env_steps = 10_000;
            r.max_episodes = 50;
            r.target_success = 0.9;
            r.target_episode_len = 400.0;
        });
        let mut p = StopProgress::new(&run);
        let mut s = Summary {
            eval_success: f32::NAN,
            ep_len: f32::NAN,
            ..Default::default()
        };
        let first = p.update(&s, 1.0);
        let kinds: Vec<GoalKind> = first.iter().map(|g| g.kind).collect();
        use GoalKind::*;
        assert_eq!(
            kinds,
            vec![Seconds, EnvSteps, Episodes, EvalSuccess, EpisodeLen]
        );
        assert_eq!(first[0].eta_s, Some(99.0));
        assert_eq!(first[1].eta_s, None, "no rate from one sample");
        assert!(
            first[3].text().contains("no evaluation yet"),
            "{}",
            first[3].text()
        );

        // 2000 env steps and 10 episodes in 2 s: 1000 steps/s and 5 episodes/s.
        s.learner_env_steps = 2000;
        s.learner_episodes = 10;
        s.eval_success = 0.5;
        s.ep_len = 450.0;
        let g = p.update(&s, 3.0);
        assert_eq!(g[1].value, 2000.0);
        assert_eq!(g[1].eta_s, Some(8.0));
        assert_eq!(g[2].eta_s, Some(8.0));
        assert!((g[1].fraction() - 0.2).abs() < 1e-12);
        assert_eq!(g[1].text(), "2.0k / 10.0k   20%  ETA 8 s");
        assert_eq!(g[0].text(), "3 s / 100 s    3%  ETA 1 min 37 s");
        assert_eq!(g[3].eta_s, None, "targets have no ETA");
        assert_eq!(g[3].text(), "0.500 / 0.900   56%  (now < target)");
        assert_eq!(g[4].text(), "450 / 400  100%  (now >= target)");

        let none = StopProgress::new(&RunSection::default()).update(&s, 3.0);
        assert!(none.is_empty());
        let ep_len_alone = run_with(|r| r.target_episode_len = 400.0);
        assert!(
            StopProgress::new(&ep_len_alone).update(&s, 3.0).is_empty(),
            "target_episode_len only qualifies target_success"
        );
    }

    #[test]
    fn the_recent_rate_forgets_old_samples_and_a_reset_count() {
        let mut r = RecentRate::default();
        assert_eq!(r.push(0.0, 0.0), None);
        assert_eq!(r.push(1.0, 100.0), Some(100.0));
        // 100/s for 20 s, then 10/s: after 10 s more, the window holds only the slow part.
        for t in 2..=20 {
            r.push(t as f64, 100.0 * t as f64);
        }
        let mut last = None;
        for t in 21..=40 {
            last = r.push(t as f64, 2000.0 + 10.0 * (t - 20) as f64);
        }
        assert_eq!(last, Some(10.0));
        // A new learner incarnation counts from 0 again.
        assert_eq!(r.push(41.0, 5.0), None);
        assert_eq!(r.push(42.0, 25.0), Some(20.0));
        assert_eq!(eta(100.0, 100.0, None), Some(0.0));
        assert_eq!(eta(0.0, 100.0, Some(0.0)), None);
        assert_eq!(duration(7322.0), "2 h 02 min");
    }

    #[test]
    fn the_live_block_draws_a_bar_per_stop_condition_on_a_terminal() {
        let term = indicatif::InMemoryTerm::new(20, 120);
        let run = run_with(|r| {
            r.max_env_steps = 4000;
            r.max_seconds = 60.0;
        });
        let mut screen = Screen::with_target(
            Some(ProgressDrawTarget::term_like(Box::new(term.clone()))),
            &run,
        );
        let mut s = Summary::default();
        screen.show(&s, 1.0, "train");
        s.learner_env_steps = 1000;
        screen.show(&s, 2.0, "train");
        let text = term.contents();
        assert!(text.contains("navfleet train   t = 2 s"), "{text}");
        assert!(text.contains("stop at the first of:"), "{text}");
        let bar = |label: &str| {
            text.lines()
                .find(|l| l.trim_start().starts_with(label))
                .unwrap_or_else(|| panic!("no {label:?} bar in:\n{text}"))
                .to_string()
        };
        let steps = bar("env steps ");
        assert!(
            steps.contains("[#######>") && steps.contains("1.0k / 4.0k   25%  ETA 3 s"),
            "{steps}"
        );
        assert!(
            bar("seconds").contains("2 s / 60 s    3%  ETA 58 s"),
            "{text}"
        );
        // Redrawn in place: one block, not one per sample.
        assert_eq!(text.matches("navfleet train").count(), 1, "{text}");
        screen.close();
        assert!(
            LIVE.lock().unwrap().is_none(),
            "notice() prints plainly again"
        );
    }
}
