//! Live throughput counters: rates from two snapshots of every process's [`Counters`], rendered
//! as a refreshed block on a terminal or as one plain log line per interval otherwise.

use navfleet_protocol::{role, Counters};
use std::collections::BTreeMap;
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
    )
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
            "  learner       recv {}/s   updates {:.0}/s   replay {}   weights v{}",
            k(s.recv_per_s),
            s.updates_per_s,
            k(s.replay as f64),
            s.version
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
    ]
}

/// Whether stdout is a terminal (then the block is redrawn in place).
pub(crate) fn stdout_is_tty() -> bool {
    // SAFETY: isatty on a standard descriptor.
    unsafe { libc::isatty(1) == 1 }
}

/// Prints `lines`, replacing the previous block of `prev_len` lines on a terminal.
fn redraw(lines: &[String], prev_len: usize) {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    if prev_len > 0 {
        let _ = write!(out, "\x1b[{prev_len}A\x1b[J");
    }
    for l in lines {
        let _ = writeln!(out, "{l}");
    }
    let _ = out.flush();
}

/// Where the live counters go: a block redrawn in place on a terminal, or one [`line`] per
/// sample otherwise.
#[derive(Debug)]
pub(crate) struct Screen {
    tty: bool,
    /// Lines of the block drawn last (0: none yet).
    drawn: usize,
}

impl Screen {
    /// A screen that redraws a block when `tty`, and prints lines otherwise.
    pub(crate) fn new(tty: bool) -> Self {
        Self { tty, drawn: 0 }
    }

    /// Shows `s`, taken `elapsed_s` into the run, under `title`.
    pub(crate) fn show(&mut self, s: &Summary, elapsed_s: f64, title: &str) {
        if self.tty {
            let b = block(s, elapsed_s, title);
            redraw(&b, self.drawn);
            self.drawn = b.len();
        } else {
            println!("{}", line(s, elapsed_s));
        }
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
    }
}
