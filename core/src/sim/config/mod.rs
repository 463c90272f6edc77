//! The env configuration (`[env]` of a run config): the serde/TOML tree ([`EnvConfig`] and one
//! file per section), the papers' presets, loading and validation.
//!
//! - [`world`], [`robot`], [`lidar`], [`observation`], [`reward`], [`episode`]: one file per
//!   section of the schema, each struct with its hand-written `Default`;
//! - [`presets`]: the LiDAR-spec study's room layout and its 15 LiDAR specifications;
//! - [`load`]: TOML in and out, several files layered with [`crate::config::layer`];
//! - [`validate`]: range checks that name the key and the value.
//!
//! Conventions used by every field:
//! - lengths in metres, times in seconds, speeds in m/s, angular speeds in rad/s;
//! - angles written in configs are in **degrees** (`*_deg`), because the papers list them so;
//!   observations carry radians;
//! - the world frame has its origin at the centre of the boundary, x right, y up, angles
//!   counter-clockwise from +x; robot-frame angles are counter-clockwise from the heading.

use serde::{Deserialize, Serialize};

pub mod episode;
pub mod lidar;
pub mod load;
pub mod observation;
pub mod presets;
pub mod reward;
pub mod robot;
pub mod validate;
pub mod world;

#[cfg(test)]
mod tests;

pub use episode::{EpisodeConfig, OnReach, TimeLimit};
pub use lidar::{Caster, LidarConfig, LidarOutput};
pub use observation::{
    motion_axis, GoalEncoding, HistoryKind, MotionElement, ObservationConfig, MAX_HISTORY,
    MAX_HISTORY_STRIDE,
};
pub use presets::paper001_room_obstacles;
pub use reward::{ObstacleReadings, ProgressAcrossTargets, RewardConfig};
pub use robot::{Footprint, RobotConfig, RobotModel, StartConfig};
pub use world::{
    BouncersConfig, BoundaryConfig, MoversConfig, ObstacleConfig, PathMoverConfig,
    RandomObstaclesConfig, ShapeConfig, WorldConfig,
};

/// Everything that defines one env. `Default` = the LiDAR-spec study's static training room
/// (§2.1) with spec A1, its reward (eqs. 4-7), the unicycle (Table 2), new target on reach,
/// 500-step limit. (`Default` is derived: each part's `Default` is hand-written with the
/// paper's numbers.)
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Boundary, obstacles and movers. Default: the LiDAR-spec study's 7 x 7 m room with 12
    /// fixed obstacles.
    pub world: WorldConfig,
    /// Robot model, size, action timing, start pose. Default: the LiDAR-spec study's unicycle.
    pub robot: RobotConfig,
    /// LiDAR rays and how they become observation values. Default: spec A1.
    pub lidar: LidarConfig,
    /// The goal part of the observation. Default: the LiDAR-spec study's (distance, heading
    /// error).
    pub observation: ObservationConfig,
    /// Reward function. Default: the LiDAR-spec study's eqs. (4)-(7).
    pub reward: RewardConfig,
    /// Episode limits, reach rule and target sampling. Default: 500 steps, new target on reach.
    pub episode: EpisodeConfig,
}
