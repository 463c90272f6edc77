//! LiDAR-spec study §3.2's evaluation protocol as a library function (`evaluate`).
//!
//! The protocol: a (greedy) policy drives the robot; each reached target is replaced by a new
//! random one; on a collision, or `max_steps_per_target` steps without reaching the current target,
//! the robot restarts from the origin (the configured start) with a new target; stop at `targets`
//! reached targets. An "attempt" is one target the robot went for: reached, collided or timed out,
//! so success rate = targets / attempts (LiDAR-spec study, Fig. 5a), total score = sum of all
//! rewards (Fig. 5b, Table 5).
//!
//! `evaluate_observed` runs the same protocol and shows every state change to an observer
//! (`launcher eval --animate` draws frames from it); `evaluate` is it with a no-op observer.

use serde::{Deserialize, Serialize};

use super::config::{EnvConfig, OnReach};
use super::env::{Action, Env, StepInfo};
use super::error::SimError;
use super::reward::RewardTerms;
use super::world::Hit;
use crate::policy::{Policy, PolicyError};

/// Options of `evaluate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalOptions {
    /// Reached targets to stop at (default 100, LiDAR-spec study §3.2).
    pub targets: u32,
    /// Steps without reaching the current target before a restart (default 600, LiDAR-spec study
    /// §3.2).
    pub max_steps_per_target: u32,
    /// Record the robot's path and events (default true).
    pub record_trajectory: bool,
    /// Safety stop for policies that never reach: give up after this many attempts
    /// (default 10000); `EvalReport::completed` is then false.
    pub max_attempts: u32,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            targets: 100,
            max_steps_per_target: 600,
            record_trajectory: true,
            max_attempts: 10_000,
        }
    }
}

/// How an attempt ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AttemptEnd {
    /// Target reached.
    Reached,
    /// Collision (restart from the origin).
    Collision,
    /// `max_steps_per_target` without reaching (restart from the origin).
    Timeout,
    /// Physics NaN (restart from the origin; should never happen).
    NanReset,
}

/// One attempt at one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// Target position, m.
    pub target: [f32; 2],
    /// Index of the first trajectory point of this attempt (0 without a trajectory).
    pub first_point: usize,
    /// Steps taken.
    pub steps: u32,
    /// Sum of rewards.
    pub score: f64,
    /// Outcome.
    pub end: AttemptEnd,
    /// What the collision hit, for attempts that ended in one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hit: Option<Hit>,
}

/// Result of `evaluate` (serde-serialisable for plots and run records).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Targets reached.
    pub targets_reached: u32,
    /// Attempts (reached + collisions + time-outs + NaN resets).
    pub attempts: u32,
    /// targets_reached / attempts (0 when no attempt).
    pub success_rate: f64,
    /// Sum of all rewards over the evaluation.
    pub total_score: f64,
    /// `total_score` split into the reward's terms (progress, goal, obstacle, collision).
    #[serde(default)]
    pub score_terms: RewardTerms,
    /// Collisions.
    pub collisions: u32,
    /// The collisions with movers (the rest hit something fixed); which movers, from where:
    /// `attempt_log`'s `hit`.
    #[serde(default)]
    pub mover_collisions: u32,
    /// Time-outs.
    pub timeouts: u32,
    /// Physics NaN resets.
    pub nan_resets: u32,
    /// Steps taken in total.
    pub total_steps: u64,
    /// Mean steps of the reached attempts (0 when none).
    pub steps_per_target: f64,
    /// False when `max_attempts` stopped the run before `targets` were reached.
    pub completed: bool,
    /// Robot poses [x, y, heading] (m, rad): the start of each attempt after a restart, then one
    /// point after every step. Empty unless `record_trajectory`.
    pub trajectory: Vec<[f32; 3]>,
    /// Every attempt in order (always recorded; small).
    pub attempt_log: Vec<Attempt>,
}

/// What an `evaluate_observed` observer is shown, each time with the env in the state it
/// describes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EvalEvent {
    /// The env was built and reset: the robot at the origin with the first target.
    Start,
    /// One step of attempt `attempt` (0-based, in order) was taken; `end` is set on the step
    /// that ended the attempt (a reached target has already been replaced by the next one).
    Step {
        /// Index of the attempt the step belongs to.
        attempt: u32,
        /// The env's step result.
        info: StepInfo,
        /// How the attempt ended, on its last step.
        end: Option<AttemptEnd>,
    },
    /// After a collision, time-out or NaN reset: the robot is back at the origin with a new target.
    Restart,
}

/// The greedy action of `policy` on `obs` as an env [`Action`]: the discrete argmax
/// ([`Policy::greedy_action`]), or a Gaussian policy's mean command ([`Policy::mean_action`];
/// the env clips it to the box). `key` is the shuffle key (per-sample shuffling only).
pub fn greedy_act(policy: &Policy, obs: &[f32], key: u64) -> Result<Action, PolicyError> {
    if policy.layout().is_gaussian() {
        let m = policy.mean_action(obs, key)?;
        Ok(Action::Unit([
            m.first().copied().unwrap_or(0.0),
            m.get(1).copied().unwrap_or(0.0),
        ]))
    } else {
        policy.greedy_action(obs, key).map(Action::Index)
    }
}

/// Runs LiDAR-spec study §3.2's protocol with `policy` (called with the current observation,
/// returns an action) in a fresh env seeded with `seed`. The env config's episode rules are
/// overridden for the protocol: new target on reach, and no `max_steps` truncation (the per-target
/// time-out replaces it). An out-of-range action from the policy is an error.
pub fn evaluate(
    cfg: &EnvConfig,
    policy: &mut dyn FnMut(&[f32]) -> Action,
    opts: &EvalOptions,
    seed: u64,
) -> Result<EvalReport, SimError> {
    evaluate_observed(cfg, policy, opts, seed, &mut |_, _| {})
}

/// `evaluate`, calling `observer` with the env after its creation, after every step and after
/// every restart (see [`EvalEvent`]). The observer only reads: the report is the one `evaluate`
/// returns for the same arguments.
pub fn evaluate_observed(
    cfg: &EnvConfig,
    policy: &mut dyn FnMut(&[f32]) -> Action,
    opts: &EvalOptions,
    seed: u64,
    observer: &mut dyn FnMut(&Env, EvalEvent),
) -> Result<EvalReport, SimError> {
    let mut cfg = cfg.clone();
    cfg.episode.on_reach = OnReach::NewTarget;
    cfg.episode.max_steps = u32::MAX;
    let mut env = Env::new(&cfg, seed)?;
    let mut rep = EvalReport {
        targets_reached: 0,
        attempts: 0,
        success_rate: 0.0,
        total_score: 0.0,
        score_terms: RewardTerms::default(),
        collisions: 0,
        mover_collisions: 0,
        timeouts: 0,
        nan_resets: 0,
        total_steps: 0,
        steps_per_target: 0.0,
        completed: false,
        trajectory: Vec::new(),
        attempt_log: Vec::new(),
    };
    let push_pose = |rep: &mut EvalReport, env: &Env| {
        if opts.record_trajectory {
            let p = env.robot_pose();
            rep.trajectory
                .push([p.x as f32, p.y as f32, p.theta as f32]);
        }
    };
    push_pose(&mut rep, &env);
    observer(&env, EvalEvent::Start);
    let mut reached_steps: u64 = 0;
    while rep.targets_reached < opts.targets && rep.attempts < opts.max_attempts {
        let target = env.target();
        let first_point = rep.trajectory.len().saturating_sub(1);
        let mut steps = 0u32;
        let mut score = 0.0f64;
        let mut hit = None;
        let end = loop {
            let action = policy(env.observation());
            let info = env.act(action)?;
            steps += 1;
            score += info.reward as f64;
            rep.score_terms.add(&env.last_reward_terms());
            push_pose(&mut rep, &env);
            let end = if info.nan_reset {
                Some(AttemptEnd::NanReset)
            } else if info.collided {
                hit = env.last_hit();
                Some(AttemptEnd::Collision)
            } else if info.reached {
                Some(AttemptEnd::Reached)
            } else if steps >= opts.max_steps_per_target {
                Some(AttemptEnd::Timeout)
            } else {
                None
            };
            observer(
                &env,
                EvalEvent::Step {
                    attempt: rep.attempts,
                    info,
                    end,
                },
            );
            if let Some(end) = end {
                break end;
            }
        };
        rep.attempts += 1;
        rep.total_steps += steps as u64;
        rep.total_score += score;
        match end {
            AttemptEnd::Reached => {
                rep.targets_reached += 1;
                reached_steps += steps as u64;
            }
            AttemptEnd::Collision => {
                rep.collisions += 1;
                rep.mover_collisions += matches!(hit, Some(Hit::Mover { .. })) as u32;
            }
            AttemptEnd::Timeout => rep.timeouts += 1,
            AttemptEnd::NanReset => rep.nan_resets += 1,
        }
        rep.attempt_log.push(Attempt {
            target: [target[0] as f32, target[1] as f32],
            first_point,
            steps,
            score,
            end,
            hit,
        });
        if end != AttemptEnd::Reached {
            // Restart from the origin with a new target (a reached target was already replaced
            // by the env, and the robot carries on from where it is).
            env.reset();
            push_pose(&mut rep, &env);
            observer(&env, EvalEvent::Restart);
        }
    }
    rep.completed = rep.targets_reached >= opts.targets;
    if rep.attempts > 0 {
        rep.success_rate = rep.targets_reached as f64 / rep.attempts as f64;
    }
    if rep.targets_reached > 0 {
        rep.steps_per_target = reached_steps as f64 / rep.targets_reached as f64;
    }
    Ok(rep)
}

/// Longest episode [`greedy_episodes`] runs (1,000,000 steps: 200 times the longest training
/// episode of the papers' worlds).
pub const MAX_GREEDY_EPISODE_STEPS: u64 = 1_000_000;

/// Result of [`greedy_episodes`]: episodes under the env's own training rules, so their mean
/// length is the saturation criterion's (LiDAR-spec study Fig. 3) measured without exploration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodesReport {
    /// Episodes run.
    pub episodes: u32,
    /// Mean episode length, steps.
    pub mean_len: f64,
    /// Mean episode return.
    pub mean_return: f64,
    /// Episodes that ended in a collision.
    pub collisions: u32,
    /// Episodes cut by `episode.max_steps` (or a physics NaN).
    pub truncated: u32,
}

/// Runs `episodes` episodes with `policy` in a fresh env seeded with `seed`, under the env
/// config's own episode rules (`episode.max_steps`, `on_reach`, the time-limit kind): what a
/// training episode is, without the behaviour policy's exploration. `episodes == 0` runs none.
/// An episode is cut after [`MAX_GREEDY_EPISODE_STEPS`] steps even if the config allows more
/// (counted as truncated), so a policy that never ends an episode cannot stall the caller.
pub fn greedy_episodes(
    cfg: &EnvConfig,
    policy: &mut dyn FnMut(&[f32]) -> Action,
    episodes: u32,
    seed: u64,
) -> Result<EpisodesReport, SimError> {
    let mut env = Env::new(cfg, seed)?;
    let mut rep = EpisodesReport {
        episodes: 0,
        mean_len: 0.0,
        mean_return: 0.0,
        collisions: 0,
        truncated: 0,
    };
    let (mut len_sum, mut ret_sum) = (0u64, 0.0f64);
    while rep.episodes < episodes {
        let (mut len, mut ret) = (0u64, 0.0f64);
        loop {
            let info = env.act(policy(env.observation()))?;
            len += 1;
            ret += info.reward as f64;
            if info.terminated || info.truncated || len >= MAX_GREEDY_EPISODE_STEPS {
                rep.collisions += info.collided as u32;
                rep.truncated += (!info.terminated) as u32;
                break;
            }
        }
        rep.episodes += 1;
        len_sum += len;
        ret_sum += ret;
        env.reset();
    }
    if rep.episodes > 0 {
        rep.mean_len = len_sum as f64 / rep.episodes as f64;
        rep.mean_return = ret_sum / rep.episodes as f64;
    }
    Ok(rep)
}
