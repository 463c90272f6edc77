//! `[env.observation]`: what the observation holds beyond the current LiDAR reading: the goal,
//! and optionally earlier readings and the robot's own motion, so a policy can see movement.

use serde::{Deserialize, Serialize};

use crate::config::InvalidValue;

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

/// How earlier LiDAR readings enter the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HistoryKind {
    /// The current LiDAR part minus each earlier one, element by element: zero wherever nothing
    /// moved, so a mover stands out against still walls without the network having to learn the
    /// subtraction. Default.
    #[default]
    Differences,
    /// The earlier LiDAR parts themselves (frame stacking, as in DQN's Atari agents).
    Frames,
}

/// Largest `env.observation.history`: 16 earlier readings of a 720-ray LiDAR already make an
/// 11,522-wide observation.
pub const MAX_HISTORY: usize = 16;

/// Largest `env.observation.history_stride`: 50 steps of 0.05 s reach 2.5 s into the past.
pub const MAX_HISTORY_STRIDE: usize = 50;

/// Observation layout beyond the LiDAR. Values are raw SI units (m, rad, m/s, rad/s),
/// unnormalised: both papers feed raw values, and every value is bounded (distances by the world
/// size, angles by pi, speeds by the robot's).
///
/// Order: the current LiDAR part, the goal (2 values), then `history` LiDAR blocks (lag
/// `history_stride`, `2 * history_stride`, ...: newest first), then the last command (2 values)
/// if `last_command`, then the velocity (2 values) if `velocity`. Everything past the goal is off
/// by default, so both papers' observations are unchanged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Goal encoding (default `distance_heading`, the LiDAR-spec study's).
    pub goal: GoalEncoding,
    /// Earlier LiDAR readings appended, 0..=[`MAX_HISTORY`]. At a reset every earlier reading is
    /// the first one (differences start at zero). Default 0.
    pub history: usize,
    /// Env steps between the appended readings, 1..=[`MAX_HISTORY_STRIDE`]: block k holds the
    /// reading of `k * history_stride` steps ago. A mover at 0.25 m/s moves 1.25 cm per 0.05 s
    /// step, so a stride of a few steps makes its motion larger than the LiDAR's noise. Default 1.
    pub history_stride: usize,
    /// Whether the blocks are differences or the readings themselves. Default `differences`.
    pub history_kind: HistoryKind,
    /// Append the command of the last step: `(v m/s, omega rad/s)` for the unicycle and the
    /// differential drive, `(vx, vy)` m/s in the world frame for the holonomic robot; zeros
    /// after a reset. Default false.
    pub last_command: bool,
    /// Append the robot's velocity at the end of the last step, in the command's units: the
    /// differential drive's actual (v, omega) within its acceleration limits; the unicycle and
    /// the holonomic robot move at their command, so it equals `last_command` there. Zeros
    /// after a reset. Default false.
    pub velocity: bool,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            goal: GoalEncoding::DistanceHeading,
            history: 0,
            history_stride: 1,
            history_kind: HistoryKind::Differences,
            last_command: false,
            velocity: false,
        }
    }
}

impl ObservationConfig {
    /// Checks every value (keys `observation.*`).
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        if self.history > MAX_HISTORY {
            return Err(InvalidValue::new(
                "observation.history",
                self.history.to_string(),
                format!("must be 0..={MAX_HISTORY}"),
            ));
        }
        if self.history_stride == 0 || self.history_stride > MAX_HISTORY_STRIDE {
            return Err(InvalidValue::new(
                "observation.history_stride",
                self.history_stride.to_string(),
                format!("must be 1..={MAX_HISTORY_STRIDE}"),
            ));
        }
        Ok(())
    }

    /// Values appended after the goal for a LiDAR part of `lidar_len` values.
    pub fn extra_len(&self, lidar_len: usize) -> usize {
        self.history * lidar_len
            + 2 * usize::from(self.last_command)
            + 2 * usize::from(self.velocity)
    }

    /// Past LiDAR parts the env keeps (the oldest lag it reports).
    pub(crate) fn ring_frames(&self) -> usize {
        self.history * self.history_stride
    }
}

/// What one element of the motion part (everything after the goal) is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionElement {
    /// The current LiDAR part's element `index` minus the same element `lag` steps ago
    /// (`history_kind = "differences"`).
    Difference {
        /// Index in the LiDAR part.
        index: usize,
        /// Steps back.
        lag: usize,
    },
    /// The LiDAR part's element `index` as it was `lag` steps ago (`history_kind = "frames"`).
    Frame {
        /// Index in the LiDAR part.
        index: usize,
        /// Steps back.
        lag: usize,
    },
    /// The last step's command, axis `axis` (named by [`motion_axis`]); at most `bound` in
    /// magnitude.
    Command {
        /// 0 or 1.
        axis: usize,
        /// Largest magnitude (m/s or rad/s).
        bound: f32,
    },
    /// The robot's velocity at the end of the last step, axis `axis`; at most `bound` in
    /// magnitude.
    Velocity {
        /// 0 or 1.
        axis: usize,
        /// Largest magnitude (m/s or rad/s).
        bound: f32,
    },
}

/// Name and unit of a command or velocity axis: `("v", "m/s")` and `("omega", "rad/s")` for
/// the robots with a heading, `("vx", "m/s")` and `("vy", "m/s")` (world frame) for the
/// holonomic one.
pub fn motion_axis(model: &super::RobotModel, axis: usize) -> (&'static str, &'static str) {
    match (model, axis) {
        (super::RobotModel::Holonomic { .. }, 0) => ("vx", "m/s"),
        (super::RobotModel::Holonomic { .. }, _) => ("vy", "m/s"),
        (_, 0) => ("v", "m/s"),
        (_, _) => ("omega", "rad/s"),
    }
}

impl super::EnvConfig {
    /// The motion part of the observation, element by element, in order (it starts at
    /// `lidar.obs_len() + 2`; empty by default). Consumers name the LiDAR elements their own
    /// way and these after them.
    pub fn motion_elements(&self) -> Vec<MotionElement> {
        use super::RobotModel;
        let o = &self.observation;
        let m = self.lidar.obs_len();
        let mut v = Vec::with_capacity(o.extra_len(m));
        for k in 1..=o.history {
            let lag = k * o.history_stride;
            v.extend((0..m).map(|index| match o.history_kind {
                HistoryKind::Differences => MotionElement::Difference { index, lag },
                HistoryKind::Frames => MotionElement::Frame { index, lag },
            }));
        }
        let bounds = match &self.robot.model {
            RobotModel::Unicycle {
                speed,
                angular_speeds,
            } => [
                *speed,
                angular_speeds.iter().fold(0.0f32, |a, w| a.max(w.abs())),
            ],
            RobotModel::Holonomic { speed } => [*speed, *speed],
            RobotModel::DiffDrive {
                max_linear,
                max_angular,
                ..
            } => [*max_linear, *max_angular],
        };
        if o.last_command {
            v.extend((0..2).map(|axis| MotionElement::Command {
                axis,
                bound: bounds[axis],
            }));
        }
        if o.velocity {
            v.extend((0..2).map(|axis| MotionElement::Velocity {
                axis,
                bound: bounds[axis],
            }));
        }
        v
    }
}
