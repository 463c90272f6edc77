//! `[env.robot]`: the robot's size, kinematic model, action timing and start pose.

use serde::{Deserialize, Serialize};

/// The robot. It is not a rapier body: its motion is integrated exactly and tested for overlap
/// with exact shape queries (see `sim::world`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Robot disc radius, m (default 0.15; neither paper states one: 0.15 m makes the robot the
    /// size of the LiDAR-spec study's obstacles and still leaves >= 0.6 m free paths in the room).
    pub radius: f32,
    /// Kinematic model and its action set. Default: the LiDAR-spec study's unicycle.
    pub model: RobotModel,
    /// How long each action is held, s (default 0.05: LiDAR-spec study §2.2).
    pub action_dt: f32,
    /// Integration / collision-check substeps per action (default 5: 10 ms, i.e. 5 mm of travel
    /// for the unicycle; in worlds with movers rapier is stepped
    /// `world.movers.physics_steps_per_action` times per action, which must divide this). The
    /// robot pose is exact at every substep, so substeps only set how finely overlap is checked.
    pub substeps: u32,
    /// Where episodes start; also the "origin" of LiDAR-spec study §3.2's evaluation restarts.
    /// Default: fixed at the world origin with a random heading.
    pub start: StartConfig,
    /// The shape that collides (default `disc`: the disc of `radius`). A `rect` footprint is
    /// tested exactly, rotated with the robot; `radius` is then its bounding disc (it must
    /// contain the rectangle), which places starts and targets and bounds a substep's travel.
    #[serde(skip_serializing_if = "Footprint::is_disc")]
    pub footprint: Footprint,
}

/// The robot's collision shape.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Footprint {
    /// The disc of `robot.radius`.
    #[default]
    Disc,
    /// A rectangle centred on the rotation centre.
    Rect {
        /// Extent along the heading, m.
        length: f32,
        /// Extent across it, m.
        width: f32,
    },
}

impl Footprint {
    /// True for the disc (the default, not written out).
    pub fn is_disc(&self) -> bool {
        matches!(self, Footprint::Disc)
    }
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius: 0.15,
            model: RobotModel::default(),
            action_dt: 0.05,
            substeps: 5,
            start: StartConfig::default(),
            footprint: Footprint::Disc,
        }
    }
}

/// Kinematic model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotModel {
    /// LiDAR-spec study §2.1-2.2: constant forward speed, action = angular velocity (Table 2).
    /// Integrated as an exact circular arc per substep; the LiDAR-spec study's 1 ms Euler steps
    /// (eqs. 1-3) converge to this arc.
    Unicycle {
        /// Forward speed, m/s (default 0.5).
        #[serde(default = "default_unicycle_speed")]
        speed: f32,
        /// Angular velocity of each action, rad/s (default Table 2: -4, -2, 0, 2, 4).
        #[serde(default = "default_angular_speeds")]
        angular_speeds: Vec<f32>,
    },
    /// Point-pairs paper §2.1: no orientation; actions 0..4 = up (+y), down (-y), left (-x), right
    /// (+x).
    Holonomic {
        /// Speed, m/s (default 2.0).
        #[serde(default = "default_holonomic_speed")]
        speed: f32,
    },
    /// A differential-drive robot commanded in (v, omega): action `i * angular.len() + j` asks
    /// for `linear[i]` m/s and `angular[j]` rad/s, and the robot's actual velocities move toward
    /// the command by at most the acceleration limits per substep (they start at rest each
    /// episode). Motion is the exact arc of each substep's velocities.
    DiffDrive {
        /// Commanded linear speeds, m/s, each within `max_linear` (default [0, 0.5, 1.0]).
        #[serde(default = "default_diff_linear")]
        linear: Vec<f32>,
        /// Commanded angular speeds, rad/s, each within `max_angular` (default [-1.5, -0.75, 0,
        /// 0.75, 1.5]).
        #[serde(default = "default_diff_angular")]
        angular: Vec<f32>,
        /// Largest |v|, m/s (default 2.0).
        #[serde(default = "default_diff_max_linear")]
        max_linear: f32,
        /// Largest |omega|, rad/s (default 3.0).
        #[serde(default = "default_diff_max_angular")]
        max_angular: f32,
        /// Largest |dv/dt|, m/s^2 (default 2.0).
        #[serde(default = "default_diff_linear_accel")]
        max_linear_accel: f32,
        /// Largest |domega/dt|, rad/s^2 (default 6.0).
        #[serde(default = "default_diff_angular_accel")]
        max_angular_accel: f32,
    },
}

fn default_diff_linear() -> Vec<f32> {
    vec![0.0, 0.5, 1.0]
}
fn default_diff_angular() -> Vec<f32> {
    vec![-1.5, -0.75, 0.0, 0.75, 1.5]
}
fn default_diff_max_linear() -> f32 {
    2.0
}
fn default_diff_max_angular() -> f32 {
    3.0
}
fn default_diff_linear_accel() -> f32 {
    2.0
}
fn default_diff_angular_accel() -> f32 {
    6.0
}

fn default_unicycle_speed() -> f32 {
    0.5
}
fn default_angular_speeds() -> Vec<f32> {
    vec![-4.0, -2.0, 0.0, 2.0, 4.0]
}
fn default_holonomic_speed() -> f32 {
    2.0
}

impl Default for RobotModel {
    fn default() -> Self {
        RobotModel::Unicycle {
            speed: default_unicycle_speed(),
            angular_speeds: default_angular_speeds(),
        }
    }
}

impl RobotModel {
    /// Number of discrete actions.
    pub fn num_actions(&self) -> u32 {
        match self {
            RobotModel::Unicycle { angular_speeds, .. } => angular_speeds.len() as u32,
            RobotModel::Holonomic { .. } => 4,
            RobotModel::DiffDrive {
                linear, angular, ..
            } => (linear.len() * angular.len()) as u32,
        }
    }
    /// The continuous command box (largest |v| m/s, largest |omega| rad/s) of the differential
    /// drive, the only model with continuous commands; `None` for the others.
    pub fn command_box(&self) -> Option<[f32; 2]> {
        match self {
            RobotModel::DiffDrive {
                max_linear,
                max_angular,
                ..
            } => Some([*max_linear, *max_angular]),
            _ => None,
        }
    }
    /// A unit-coordinate command (each axis in -1..=1, the continuous policy's output) in the
    /// robot's units (m/s, rad/s), clipped to the command box; `None` for a robot without
    /// continuous commands. The simulator and the Python `Policy` both call this, so they
    /// cannot disagree; the ONNX export writes the same clip and scale as graph nodes (where a
    /// NaN stays NaN, while this maps it to 0).
    pub fn unit_command(&self, u: [f32; 2]) -> Option<(f64, f64)> {
        let [max_v, max_w] = self.command_box()?;
        Some((
            crate::policy::unit_to_box(u[0], max_v),
            crate::policy::unit_to_box(u[1], max_w),
        ))
    }
    /// Largest linear speed, m/s.
    pub fn speed(&self) -> f32 {
        match self {
            RobotModel::Unicycle { speed, .. } | RobotModel::Holonomic { speed } => *speed,
            RobotModel::DiffDrive { max_linear, .. } => *max_linear,
        }
    }
}

/// Start pose of each episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum StartConfig {
    /// Always the same position.
    Fixed {
        /// x, m (default 0).
        #[serde(default)]
        x: f32,
        /// y, m (default 0).
        #[serde(default)]
        y: f32,
        /// Heading, degrees; omit for a uniformly random heading each episode (default).
        #[serde(default)]
        heading_deg: Option<f32>,
    },
    /// Uniform over the free space with `clearance` to every obstacle; random heading.
    Uniform {
        /// Minimum distance from the start point to any obstacle or wall, m (default 0.3; must
        /// exceed the robot radius).
        #[serde(default = "default_clearance")]
        clearance: f32,
    },
}

fn default_clearance() -> f32 {
    0.3
}

impl Default for StartConfig {
    fn default() -> Self {
        StartConfig::Fixed {
            x: 0.0,
            y: 0.0,
            heading_deg: None,
        }
    }
}
