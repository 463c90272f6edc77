//! `[env.reward]`: the reward function of either paper and its coefficients.

use serde::{Deserialize, Serialize};

/// Which distances enter the LiDAR-spec study's obstacle sum (eq. 4, i = 1..m).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleReadings {
    /// The distances the observation carries (the n nearest for approach A, the m rays for B/C,
    /// every ray for `points`). Default, because eq. (4) sums over "the m LiDAR data" of the
    /// spec and §2.3 says the reward must take the spec's data into account.
    Observed,
    /// All cast rays (all 23 for approach A): every obstacle within d_col is penalised, the reading
    /// of §2.5.1's detection argument ("the reward value is certainly affected by all the
    /// surrounding obstacles").
    AllRays,
}

/// What R_d's previous distance is on the step after a target is reached and a new one drawn
/// (`episode.on_reach = "new_target"`). The LiDAR-spec study does not say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProgressAcrossTargets {
    /// d_{t-1} restarts at the new target's distance, so R_d only ever measures progress toward
    /// the current target and each reach nets about R_g + gain x (new target's distance - reach
    /// distance) over its approach. Default (navfleet's reading of eq. 5).
    #[default]
    Reset,
    /// d_{t-1} stays the old target's distance at the reach: the step after a reach pays back
    /// gain x the new target's distance, so over an episode R_d telescopes to gain x (first
    /// distance - last distance) and each target nets about R_g (the reading that would explain
    /// Table 5's ~200 points per target).
    Carry,
}

/// Reward function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RewardConfig {
    /// LiDAR-spec study eqs. (4)-(7): `R = R_d + R_g - sum_i R_o,i`.
    Paper001 {
        /// Gain of R_d = gain (d_{t-1} - d_t) (default 20, eq. 5).
        #[serde(default = "default_progress_gain")]
        progress_gain: f32,
        /// R_g when d_t <= reach distance (default 200, eq. 6).
        #[serde(default = "default_reach_bonus")]
        reach_bonus: f32,
        /// d_col of eq. (7), m (default 2).
        #[serde(default = "default_d_col")]
        d_col: f32,
        /// Which readings the obstacle sum runs over (default `observed`).
        #[serde(default = "default_readings")]
        readings: ObstacleReadings,
        /// Extra reward added on a collision step (default 0: the LiDAR-spec study has no collision
        /// term; a collision only ends the episode, eq. 7 having penalised the approach).
        #[serde(default)]
        collision_reward: f32,
        /// R_d across a change of target (default `reset`).
        #[serde(default)]
        progress_across_targets: ProgressAcrossTargets,
    },
    /// Point-pairs paper §2.1, with its reach and navigation cases the right way round (the text
    /// swaps them by a typo, see `sim::reward::reward_000`): reach -> +10; collision -> -10;
    /// otherwise K * distance with K = -0.1.
    Paper000 {
        /// Reward on reaching (default 10).
        #[serde(default = "default_reach_reward_000")]
        reach_reward: f32,
        /// K, per metre of remaining distance (default -0.1).
        #[serde(default = "default_distance_gain_000")]
        distance_gain: f32,
        /// Reward on collision (default -10).
        #[serde(default = "default_collision_reward_000")]
        collision_reward: f32,
    },
}

fn default_progress_gain() -> f32 {
    20.0
}
fn default_reach_bonus() -> f32 {
    200.0
}
fn default_d_col() -> f32 {
    2.0
}
fn default_readings() -> ObstacleReadings {
    ObstacleReadings::Observed
}
fn default_reach_reward_000() -> f32 {
    10.0
}
fn default_distance_gain_000() -> f32 {
    -0.1
}
fn default_collision_reward_000() -> f32 {
    -10.0
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig::Paper001 {
            progress_gain: default_progress_gain(),
            reach_bonus: default_reach_bonus(),
            d_col: default_d_col(),
            readings: default_readings(),
            collision_reward: 0.0,
            progress_across_targets: ProgressAcrossTargets::Reset,
        }
    }
}
