//! `[env.episode]`: episode limits, the reach rule and target sampling.

use serde::{Deserialize, Serialize};

/// What happens when the robot reaches the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnReach {
    /// A new random target appears and the episode goes on (the LiDAR-spec study's training, §2.4:
    /// episodes end only on collision or time-out).
    NewTarget,
    /// The episode ends (terminated), as in the point-pairs paper.
    End,
}

/// What reaching `episode.max_steps` means to the learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeLimit {
    /// The episode is truncated: the learner bootstraps from the last state (the time limit
    /// is not part of the task; both papers' tasks, navfleet's default).
    Truncate,
    /// The episode terminates: no bootstrap, as the point-pairs author's simulator treats its
    /// 300-step limit (its `done` flag; `configs/worlds/pointpairs_author.toml`).
    Terminate,
}

/// Largest `episode.max_sampling_attempts`: 10,000,000 rejection samples per placement already
/// take seconds; a larger budget would hide an infeasible room behind a reset that never ends.
pub const MAX_SAMPLING_ATTEMPTS: u32 = 10_000_000;

/// Episode rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Truncation limit, steps, 1..=u32::MAX (the type is the bound: evaluation itself runs with
    /// u32::MAX as "no limit"; default 500, LiDAR-spec study §2.4).
    pub max_steps: u32,
    /// On reaching the target (default `new_target`).
    pub on_reach: OnReach,
    /// Reached when the robot centre is within this distance of the target, m (default 0.2,
    /// LiDAR-spec study eq. 6; the point-pairs paper uses 0.4).
    pub reach_distance: f32,
    /// Minimum distance from a target to any obstacle or wall, m (default 0.3 = robot radius +
    /// 0.15, so the robot can stand on every target).
    pub target_clearance: f32,
    /// Minimum distance from the robot to a new target, m (default 1.0; keeps R_g from being
    /// collected for free by a target spawned at the robot).
    pub target_min_distance: f32,
    /// Largest distance from the robot to a new target, m (default: none, anywhere in the
    /// world); must be at least `target_min_distance`. Short trips are the job of a local
    /// planner that follows a global planner's nearby waypoints (`launcher eval
    /// --guide-lookahead`); in the generated cluttered worlds, though, a policy trained on
    /// them followed waypoints worse than one trained on uniform targets (docs/benchmarks.md).
    /// `launcher eval --world` draws its targets by the same rule; scenario tasks have their
    /// own goals and ignore it.
    pub target_max_distance: Option<f32>,
    /// Guidance along a planned path, m (default: none). With it, the target the policy sees
    /// (the observation's goal part) and is paid for approaching is the waypoint this far along
    /// the shortest footprint-feasible path (A* on a 5 cm grid of the world) from the robot to
    /// the target, moved on at every step; only the target itself counts as reached. This trains
    /// the local planner of a map-aware stack, the job `launcher eval --guide-lookahead` scores
    /// (see `sim::guide`); the reward's `progress_across_targets` then has no effect (each step's
    /// progress is measured to the waypoint it was taken towards). Longer than
    /// `reach_distance`, at most 10 m. Scenario tasks ignore it:
    /// their guided agent is `launcher eval --guide-lookahead`'s. In the generated cluttered
    /// worlds a policy trained this way followed the waypoints worse than one trained on
    /// uniform targets (docs/benchmarks.md, "The hard worlds, fourth pass").
    pub guide_lookahead: Option<f32>,
    /// Rejection-sampling budget per placement, 1..=[`MAX_SAMPLING_ATTEMPTS`] (default 10000).
    pub max_sampling_attempts: u32,
    /// What reaching `max_steps` is (default `truncate`).
    pub time_limit: TimeLimit,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            max_steps: 500,
            on_reach: OnReach::NewTarget,
            reach_distance: 0.2,
            target_clearance: 0.3,
            target_min_distance: 1.0,
            target_max_distance: None,
            guide_lookahead: None,
            max_sampling_attempts: 10_000,
            time_limit: TimeLimit::Truncate,
        }
    }
}
