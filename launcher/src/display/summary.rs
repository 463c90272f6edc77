//! Rates and levels from two snapshots of every process's [`Counters`]: per-actor env steps/s,
//! the learner's received transitions and updates per second, and the latest values of every
//! level the display, the stop conditions and `summary.json` read.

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

pub(super) fn mean(v: impl Iterator<Item = f32>) -> f32 {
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
