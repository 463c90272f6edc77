//! `[env.observation]`: the goal part of the observation.

use serde::{Deserialize, Serialize};

/// The goal part of the observation (appended after the LiDAR part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalEncoding {
    /// LiDAR-spec study §2.2: `(d, alpha)`: distance robot→target (m) and the target's bearing
    /// relative to the heading (rad, wrapped to (-pi, pi], positive = target to the left).
    DistanceHeading,
    /// Point-pairs paper §2.1: `p_robot - p_goal` (m), world frame (the holonomic robot has no
    /// heading, so its frame is world-aligned).
    RobotMinusGoal,
}

/// Observation layout beyond the LiDAR. Values are raw SI units (m, rad), unnormalised: both
/// papers feed raw values, and every value is bounded (distances by the world size, angles by pi).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Goal encoding (default `distance_heading`, the LiDAR-spec study's).
    pub goal: GoalEncoding,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            goal: GoalEncoding::DistanceHeading,
        }
    }
}
