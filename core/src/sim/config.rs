//! Env configuration: the serde/TOML tree (`EnvConfig` and its parts), defaults, validation,
//! file merging, and the paper LiDAR presets (001 §2.5: A1..A5, B1..B5, C1..C5).
//!
//! Conventions used by every field below:
//! - lengths in metres, times in seconds, speeds in m/s, angular speeds in rad/s;
//! - angles written in configs are in **degrees** (`*_deg`), because the papers list them so;
//!   observations carry radians;
//! - the world frame has its origin at the centre of the boundary, x right, y up, angles
//!   counter-clockwise from +x; robot-frame angles are counter-clockwise from the heading.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::error::SimError;

/// Everything that defines one env. `Default` = 001's static training room (§2.1) with spec A1,
/// 001's reward (eqs. 4-7), the unicycle (Table 2), new target on reach, 500-step limit.
/// (`Default` is derived: each part's `Default` is hand-written with the paper's numbers.)
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Boundary, obstacles and movers. Default: 001's 7 x 7 m room with 12 fixed obstacles.
    pub world: WorldConfig,
    /// Robot model, size, action timing, start pose. Default: 001's unicycle.
    pub robot: RobotConfig,
    /// LiDAR rays and how they become observation values. Default: spec A1.
    pub lidar: LidarConfig,
    /// The goal part of the observation. Default: 001's (distance, heading error).
    pub observation: ObservationConfig,
    /// Reward function. Default: 001 eqs. (4)-(7).
    pub reward: RewardConfig,
    /// Episode limits, reach rule and target sampling. Default: 500 steps, new target on reach.
    pub episode: EpisodeConfig,
}

// ---------------------------------------------------------------------------------------------
// World

/// The arena. Every world of both papers is one of these (see `configs/worlds/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    /// Outer boundary (walls). Default: 7 x 7 m rectangle (001 §2.1).
    pub boundary: BoundaryConfig,
    /// Fixed obstacles, in the world frame. Default: this project's rendering of 001 Fig. 1
    /// (7 circles of 0.3 m diameter, 5 squares of 0.3 m edge). Write `obstacles = []` for none:
    /// the default is not empty.
    pub obstacles: Vec<ObstacleConfig>,
    /// Obstacles regenerated at random every episode (000's world, §3). Default: none.
    pub random_obstacles: Option<RandomObstaclesConfig>,
    /// Obstacles that move on their own (001 §3.3 dynamic world). Default: none.
    pub movers: MoversConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            boundary: BoundaryConfig::default(),
            obstacles: paper001_room_obstacles(),
            random_obstacles: None,
            movers: MoversConfig::default(),
        }
    }
}

/// 001's training room layout (§2.1, Fig. 1). The figure gives no coordinates, so this layout is
/// ours: 12 obstacles spread over the room with at least 0.85 m between their bounding circles
/// and 0.6 m to the walls (more than the robot's 0.3 m diameter, so free paths exist everywhere; a
/// test checks the gaps), and none within 0.8 m of the start at the room centre.
pub fn paper001_room_obstacles() -> Vec<ObstacleConfig> {
    let c = |x, y| ObstacleConfig::circle(x, y, 0.15);
    let s = |x, y| ObstacleConfig::square(x, y, 0.15, 0.0);
    vec![
        c(-2.2, 2.3),
        c(0.3, 2.4),
        c(2.4, 1.0),
        c(-2.6, -0.4),
        c(-0.9, -2.3),
        c(1.6, -1.2),
        c(-0.9, 0.9),
        s(1.2, 1.4),
        s(-1.6, -1.2),
        s(2.5, -2.5),
        s(0.3, -1.1),
        s(-2.3, 1.0),
    ]
}

/// The boundary enclosing the world, centred on the origin.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BoundaryConfig {
    /// Axis-aligned rectangle of walls (solid cuboids outside the free area).
    Rect {
        /// Inner width along x, m.
        width: f32,
        /// Inner height along y, m.
        height: f32,
        /// Wall thickness, m (default 0.5). Only affects how rays and movers see the walls'
        /// outside, which nothing reaches; kept so walls are solid shapes, not segments.
        #[serde(default = "default_wall_thickness")]
        wall_thickness: f32,
    },
    /// Circle (001 §3.3, Fig. 10), built as a closed rapier polyline of `segments` chords.
    Circle {
        /// Inner radius, m.
        radius: f32,
        /// Number of polyline segments (default 256: the chord sagitta at r = 3.5 m is 0.26 mm,
        /// below f32 ray precision at that range).
        #[serde(default = "default_circle_segments")]
        segments: u32,
    },
}

fn default_wall_thickness() -> f32 {
    0.5
}
fn default_circle_segments() -> u32 {
    256
}

impl Default for BoundaryConfig {
    fn default() -> Self {
        BoundaryConfig::Rect {
            width: 7.0,
            height: 7.0,
            wall_thickness: default_wall_thickness(),
        }
    }
}

impl BoundaryConfig {
    /// True when `(x, y)` is inside the free area with `margin` to spare.
    pub fn contains(&self, x: f64, y: f64, margin: f64) -> bool {
        match *self {
            BoundaryConfig::Rect { width, height, .. } => {
                x.abs() <= width as f64 / 2.0 - margin && y.abs() <= height as f64 / 2.0 - margin
            }
            BoundaryConfig::Circle { radius, .. } => {
                (x * x + y * y).sqrt() <= radius as f64 - margin
            }
        }
    }
}

/// An obstacle shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeConfig {
    /// A disc.
    Circle {
        /// Radius, m (001: 0.15 for the 0.3 m diameter obstacles).
        radius: f32,
    },
    /// A rectangle (a square when both half-extents are equal).
    Rect {
        /// Half-extent along the body's x, m (001: 0.15 for the 0.3 m squares).
        half_width: f32,
        /// Half-extent along the body's y, m.
        half_height: f32,
    },
}

impl ShapeConfig {
    /// Radius of the smallest circle around the shape, m.
    pub fn bounding_radius(&self) -> f32 {
        match *self {
            ShapeConfig::Circle { radius } => radius,
            ShapeConfig::Rect {
                half_width,
                half_height,
            } => (half_width * half_width + half_height * half_height).sqrt(),
        }
    }

    /// Smallest half-size (circle radius, or the smaller half-extent), m.
    pub fn min_half_size(&self) -> f32 {
        match *self {
            ShapeConfig::Circle { radius } => radius,
            ShapeConfig::Rect {
                half_width,
                half_height,
            } => half_width.min(half_height),
        }
    }

    fn validate(&self, key: &str) -> Result<(), SimError> {
        let check = |k: &str, v: f32| {
            if v.is_finite() && v > 0.0 && v <= 10.0 {
                Ok(())
            } else {
                Err(SimError::invalid(
                    format!("{key}.{k}"),
                    v,
                    "must be in (0, 10] m",
                ))
            }
        };
        match *self {
            ShapeConfig::Circle { radius } => check("radius", radius),
            ShapeConfig::Rect {
                half_width,
                half_height,
            } => {
                check("half_width", half_width)?;
                check("half_height", half_height)
            }
        }
    }
}

/// One fixed obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleConfig {
    /// Centre x, m.
    pub x: f32,
    /// Centre y, m.
    pub y: f32,
    /// Rotation, degrees counter-clockwise (default 0).
    #[serde(default)]
    pub angle_deg: f32,
    /// Shape.
    pub shape: ShapeConfig,
}

impl ObstacleConfig {
    /// A disc obstacle.
    pub fn circle(x: f32, y: f32, radius: f32) -> Self {
        Self {
            x,
            y,
            angle_deg: 0.0,
            shape: ShapeConfig::Circle { radius },
        }
    }
    /// A square obstacle of half-edge `half`.
    pub fn square(x: f32, y: f32, half: f32, angle_deg: f32) -> Self {
        Self {
            x,
            y,
            angle_deg,
            shape: ShapeConfig::Rect {
                half_width: half,
                half_height: half,
            },
        }
    }
}

/// 000's per-episode random obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomObstaclesConfig {
    /// How many obstacles per episode (default 30).
    pub count: u32,
    /// Shapes to draw from uniformly (default one circle of radius 0.3 m, as in the 000 authors'
    /// simulator, github EmanuelSamir/simple-2d-robot-lidar). Rotations are uniform.
    pub shapes: Vec<ShapeConfig>,
    /// Minimum gap between obstacle bounding circles, m (default 0: they may touch, not overlap).
    pub min_gap: f32,
    /// Minimum gap between an obstacle and the boundary, m (default 0).
    pub wall_gap: f32,
}

impl Default for RandomObstaclesConfig {
    fn default() -> Self {
        Self {
            count: 30,
            shapes: vec![ShapeConfig::Circle { radius: 0.3 }],
            min_gap: 0.0,
            wall_gap: 0.0,
        }
    }
}

/// Obstacles that move by themselves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MoversConfig {
    /// Free bouncers placed at random each episode (default count 0).
    pub bouncers: BouncersConfig,
    /// Movers on fixed closed paths (default none).
    pub paths: Vec<PathMoverConfig>,
    /// Rapier steps per action (default 1: dt = 50 ms; must divide `robot.substeps`). The robot
    /// is still checked at every substep, against mover poses interpolated within the step (see
    /// `World::robot_collides_moving`). One step per action is what makes the dynamic world
    /// reach the 50k steps/s (measured 5 steps/action: ~45k, 1 step: see benchmarks.md);
    /// at 0.25 m/s a mover moves 12.5 mm per step, far below its 0.15 m radius.
    pub physics_steps_per_action: u32,
}

impl Default for MoversConfig {
    fn default() -> Self {
        Self {
            bouncers: BouncersConfig::default(),
            paths: Vec::new(),
            physics_steps_per_action: 1,
        }
    }
}

impl MoversConfig {
    /// Total number of movers.
    pub fn count(&self) -> usize {
        self.bouncers.count as usize + self.paths.len()
    }
}

/// Bouncing movers: rapier dynamic bodies with elastic, frictionless contacts (they bounce off
/// walls, fixed obstacles and each other; they pass through the robot, which is not a rapier body,
/// and a robot overlap ends the episode anyway). Their speed is re-normalised to `speed` after
/// every physics step, so the configured speed holds exactly and only directions come from
/// physics (rapier's restitution is not perfectly energy-preserving).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BouncersConfig {
    /// Number of bouncers (default 0).
    pub count: u32,
    /// Speed, m/s (default 0.25 = half the 001 robot's speed; 001 gives no value).
    pub speed: f32,
    /// Shape (default a circle of radius 0.15 m, the size of 001's obstacles).
    pub shape: ShapeConfig,
    /// Minimum distance between a bouncer's surface and the robot's surface at reset, m
    /// (default 0.5).
    pub start_clearance: f32,
}

impl Default for BouncersConfig {
    fn default() -> Self {
        Self {
            count: 0,
            speed: 0.25,
            shape: ShapeConfig::Circle { radius: 0.15 },
            start_clearance: 0.5,
        }
    }
}

/// A mover on a closed polyline path (kinematic position-based rapier body): it goes through
/// `waypoints` in order at constant `speed` and loops back to the first one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathMoverConfig {
    /// Shape.
    pub shape: ShapeConfig,
    /// Waypoints `[x, y]`, m, at least 2; the path is closed.
    pub waypoints: Vec<[f32; 2]>,
    /// Speed along the path, m/s.
    pub speed: f32,
    /// Where on the path each episode starts, as a fraction of its length (default 0).
    #[serde(default)]
    pub phase: f32,
}

// ---------------------------------------------------------------------------------------------
// Robot

/// The robot. It is not a rapier body: its motion is integrated exactly and tested for overlap
/// with exact shape queries (see `sim::world`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Robot disc radius, m (default 0.15; neither paper states one: 0.15 m makes the robot the
    /// size of 001's obstacles and still leaves >= 0.6 m free paths in the room).
    pub radius: f32,
    /// Kinematic model and its action set. Default: 001's unicycle.
    pub model: RobotModel,
    /// How long each action is held, s (default 0.05: 001 §2.2).
    pub action_dt: f32,
    /// Integration / collision-check substeps per action (default 5: 10 ms, i.e. 5 mm of travel
    /// for the unicycle; in worlds with movers rapier is stepped once per substep). The robot
    /// pose is exact at every substep, so substeps only set how finely overlap is checked.
    pub substeps: u32,
    /// Where episodes start; also the "origin" of 001 §3.2's evaluation restarts.
    /// Default: fixed at the world origin with a random heading.
    pub start: StartConfig,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            radius: 0.15,
            model: RobotModel::default(),
            action_dt: 0.05,
            substeps: 5,
            start: StartConfig::default(),
        }
    }
}

/// Kinematic model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RobotModel {
    /// 001 §2.1-2.2: constant forward speed, action = angular velocity (Table 2). Integrated as an
    /// exact circular arc per substep; 001's 1 ms Euler steps (eqs. 1-3) converge to this arc.
    Unicycle {
        /// Forward speed, m/s (default 0.5).
        #[serde(default = "default_unicycle_speed")]
        speed: f32,
        /// Angular velocity of each action, rad/s (default Table 2: -4, -2, 0, 2, 4).
        #[serde(default = "default_angular_speeds")]
        angular_speeds: Vec<f32>,
    },
    /// 000 §2.1: no orientation; actions 0..4 = up (+y), down (-y), left (-x), right (+x).
    Holonomic {
        /// Speed, m/s (default 2.0).
        #[serde(default = "default_holonomic_speed")]
        speed: f32,
    },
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
        }
    }
    /// Linear speed, m/s.
    pub fn speed(&self) -> f32 {
        match *self {
            RobotModel::Unicycle { speed, .. } | RobotModel::Holonomic { speed } => speed,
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

// ---------------------------------------------------------------------------------------------
// LiDAR and observation

/// How ray distances become the LiDAR part of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LidarOutput {
    /// 001 approach A (§2.5.1): the `n_nearest` smallest distances with their ray angles, as
    /// pairs `(d_1, phi_1, d_2, phi_2, ...)`, nearest first, ties broken by ray index; m = 2n.
    Nearest,
    /// 001 approaches B/C (§2.5.2-3): one distance per ray, in ray order; m = rays.
    Distances,
    /// 000 (§2.1): one robot-frame point `(x_i, y_i) = d_i (cos phi_i, sin phi_i)` per ray;
    /// a ray without return gives the point at maximum range, so m stays constant; m = 2 rays.
    Points,
}

/// The LiDAR: ray angles and output encoding. Rays start at the robot centre, so distances are
/// centre-to-surface, metres, capped at `max_range`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    /// Output encoding (default `nearest`, approach A).
    pub output: LidarOutput,
    /// Explicit ray angles, degrees in the robot frame (001 B/C lists). When empty (default) the
    /// rays are a fan of `num_rays` over `fov_deg`.
    pub angles_deg: Vec<f32>,
    /// Number of rays of the fan (default 23, approach A).
    pub num_rays: u32,
    /// Fan width, degrees (default 180: -90..+90 with both ends, spacing fov/(n-1) = 8.18 deg for
    /// approach A). At 360 the rays are spaced 360/n starting at -180 (no duplicate end ray).
    pub fov_deg: f32,
    /// For `nearest`: how many nearest readings (n = 1..5 for A1..A5; default 1).
    pub n_nearest: u32,
    /// Maximum range, m (default 3.5; neither paper states it. It must exceed 001's d_col = 2 m
    /// so the potential-field terms see every obstacle they penalise).
    pub max_range: f32,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            output: LidarOutput::Nearest,
            angles_deg: Vec::new(),
            num_rays: 23,
            fov_deg: 180.0,
            n_nearest: 1,
            max_range: 3.5,
        }
    }
}

impl LidarConfig {
    /// The ray angles in degrees, robot frame, in the order the observation uses.
    pub fn ray_angles_deg(&self) -> Vec<f32> {
        if !self.angles_deg.is_empty() {
            return self.angles_deg.clone();
        }
        let n = self.num_rays.max(1);
        if n == 1 {
            return vec![0.0];
        }
        let fov = self.fov_deg as f64;
        if fov >= 360.0 {
            (0..n)
                .map(|i| (-180.0 + 360.0 * i as f64 / n as f64) as f32)
                .collect()
        } else {
            (0..n)
                .map(|i| (-fov / 2.0 + fov * i as f64 / (n - 1) as f64) as f32)
                .collect()
        }
    }

    /// Number of rays cast per step.
    pub fn num_cast_rays(&self) -> usize {
        if self.angles_deg.is_empty() {
            self.num_rays as usize
        } else {
            self.angles_deg.len()
        }
    }

    /// Length of the LiDAR part of the observation (001's m).
    pub fn obs_len(&self) -> usize {
        match self.output {
            LidarOutput::Nearest => 2 * self.n_nearest as usize,
            LidarOutput::Distances => self.num_cast_rays(),
            LidarOutput::Points => 2 * self.num_cast_rays(),
        }
    }

    /// 001's specs by label (Table 4): "A1".."A5", "B1".."B5", "C1".."C5", angle lists verbatim
    /// from §2.5.2-3 (B4's angles are the paper's rounded 180/7 multiples).
    pub fn paper_spec(label: &str) -> Result<LidarConfig, SimError> {
        let unknown = || SimError::UnknownSpec {
            label: label.to_string(),
        };
        let mut chars = label.chars();
        let (Some(approach), Some(digit), None) = (chars.next(), chars.next(), chars.next()) else {
            return Err(unknown());
        };
        let k = digit
            .to_digit(10)
            .filter(|k| (1..=5).contains(k))
            .ok_or_else(unknown)?;
        let base = LidarConfig::default();
        let list = |v: &[f32]| LidarConfig {
            output: LidarOutput::Distances,
            angles_deg: v.to_vec(),
            num_rays: v.len() as u32,
            ..base.clone()
        };
        let b: [&[f32]; 5] = [
            &[0.0],
            &[-60.0, 0.0, 60.0],
            &[-72.0, -36.0, 0.0, 36.0, 72.0],
            &[-77.14, -51.43, -25.71, 0.0, 25.71, 51.43, 77.14],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        let c: [&[f32]; 5] = [
            &[0.0],
            &[-20.0, 0.0, 20.0],
            &[-40.0, -20.0, 0.0, 20.0, 40.0],
            &[-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        match approach {
            'A' => Ok(LidarConfig {
                n_nearest: k,
                ..base
            }),
            'B' => Ok(list(b[k as usize - 1])),
            'C' => Ok(list(c[k as usize - 1])),
            _ => Err(unknown()),
        }
    }
}

/// The goal part of the observation (appended after the LiDAR part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalEncoding {
    /// 001 §2.2: `(d, alpha)`: distance robot→target (m) and the target's bearing relative to the
    /// heading (rad, wrapped to (-pi, pi], positive = target to the left).
    DistanceHeading,
    /// 000 §2.1: `p_robot - p_goal` (m), world frame (the holonomic robot has no heading, so its
    /// frame is world-aligned).
    RobotMinusGoal,
}

/// Observation layout beyond the LiDAR. Values are raw SI units (m, rad), unnormalised: both
/// papers feed raw values, and every value is bounded (distances by the world size, angles by pi).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObservationConfig {
    /// Goal encoding (default `distance_heading`, 001).
    pub goal: GoalEncoding,
}

impl Default for ObservationConfig {
    fn default() -> Self {
        Self {
            goal: GoalEncoding::DistanceHeading,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Reward and episode

/// Which distances enter 001's obstacle sum (eq. 4, i = 1..m).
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

/// Reward function.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum RewardConfig {
    /// 001 eqs. (4)-(7): `R = R_d + R_g - sum_i R_o,i`.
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
        /// Extra reward added on a collision step (default 0: 001 has no collision term; a
        /// collision only ends the episode, eq. 7 having penalised the approach).
        #[serde(default)]
        collision_reward: f32,
    },
    /// 000 §2.1 (cases as in issue 3, the paper swaps them by a typo): reach -> +10; collision
    /// -> -10; otherwise K * distance with K = -0.1.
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
        }
    }
}

/// What happens when the robot reaches the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnReach {
    /// A new random target appears and the episode goes on (001's training, §2.4: episodes end
    /// only on collision or time-out).
    NewTarget,
    /// The episode ends (terminated), as in 000.
    End,
}

/// Episode rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Truncation limit, steps (default 500, 001 §2.4).
    pub max_steps: u32,
    /// On reaching the target (default `new_target`).
    pub on_reach: OnReach,
    /// Reached when the robot centre is within this distance of the target, m (default 0.2,
    /// 001 eq. 6; 000 uses 0.4).
    pub reach_distance: f32,
    /// Minimum distance from a target to any obstacle or wall, m (default 0.3 = robot radius +
    /// 0.15, so the robot can stand on every target).
    pub target_clearance: f32,
    /// Minimum distance from the robot to a new target, m (default 1.0; keeps R_g from being
    /// collected for free by a target spawned at the robot).
    pub target_min_distance: f32,
    /// Rejection-sampling budget per placement (default 10000).
    pub max_sampling_attempts: u32,
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            max_steps: 500,
            on_reach: OnReach::NewTarget,
            reach_distance: 0.2,
            target_clearance: 0.3,
            target_min_distance: 1.0,
            max_sampling_attempts: 10_000,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Loading and validation

impl EnvConfig {
    /// Parses one TOML document (missing keys take their defaults; unknown keys are errors).
    pub fn from_toml_str(s: &str) -> Result<EnvConfig, SimError> {
        toml::from_str(s).map_err(|source| SimError::Toml {
            origin: None,
            source,
        })
    }

    /// Reads and deep-merges several TOML files, later files overriding earlier ones table by
    /// table (arrays are replaced whole), then parses and validates the result. This is how a
    /// world file and a LiDAR spec file combine: `[world.toml, lidar/A3.toml]`.
    pub fn from_toml_files<P: AsRef<Path>>(paths: &[P]) -> Result<EnvConfig, SimError> {
        let mut merged = toml::Table::new();
        for p in paths {
            let path = p.as_ref();
            let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            let table: toml::Table = toml::from_str(&text).map_err(|source| SimError::Toml {
                origin: Some(path.to_path_buf()),
                source,
            })?;
            merge_tables(&mut merged, table);
        }
        let cfg: EnvConfig = merged.try_into().map_err(|source| SimError::Toml {
            origin: paths.last().map(|p| p.as_ref().to_path_buf()),
            source,
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config as TOML (for writing the resolved config into a run directory).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Observation length: LiDAR part (001's m) + 2 goal values.
    pub fn obs_dim(&self) -> usize {
        self.lidar.obs_len() + 2
    }

    /// Number of discrete actions.
    pub fn num_actions(&self) -> u32 {
        self.robot.model.num_actions()
    }

    /// Checks every value; the error names the key and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        self.validate_world()?;
        self.validate_robot()?;
        self.validate_lidar()?;
        self.validate_reward_episode()
    }

    fn validate_world(&self) -> Result<(), SimError> {
        let w = &self.world;
        match w.boundary {
            BoundaryConfig::Rect {
                width,
                height,
                wall_thickness,
            } => {
                for (k, v) in [
                    ("width", width),
                    ("height", height),
                    ("wall_thickness", wall_thickness),
                ] {
                    if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
                        return Err(SimError::invalid(
                            format!("world.boundary.{k}"),
                            v,
                            "must be in (0, 1000] m",
                        ));
                    }
                }
            }
            BoundaryConfig::Circle { radius, segments } => {
                if !(radius.is_finite() && radius > 0.0 && radius <= 500.0) {
                    return Err(SimError::invalid(
                        "world.boundary.radius",
                        radius,
                        "must be in (0, 500] m",
                    ));
                }
                if !(16..=65_536).contains(&segments) {
                    return Err(SimError::invalid(
                        "world.boundary.segments",
                        segments,
                        "must be 16..=65536",
                    ));
                }
            }
        }
        for (i, o) in w.obstacles.iter().enumerate() {
            let key = format!("world.obstacles[{i}]");
            o.shape.validate(&format!("{key}.shape"))?;
            if !(o.angle_deg.is_finite()) {
                return Err(SimError::invalid(
                    format!("{key}.angle_deg"),
                    o.angle_deg,
                    "must be finite",
                ));
            }
            let inside = w.boundary.contains(o.x as f64, o.y as f64, 0.0);
            if !(o.x.is_finite() && o.y.is_finite() && inside) {
                return Err(SimError::invalid(
                    format!("{key}.(x, y)"),
                    format!("({}, {})", o.x, o.y),
                    "must lie inside the boundary",
                ));
            }
        }
        if let Some(r) = &w.random_obstacles {
            if r.count > 10_000 {
                return Err(SimError::invalid(
                    "world.random_obstacles.count",
                    r.count,
                    "must be <= 10000",
                ));
            }
            if r.shapes.is_empty() {
                return Err(SimError::invalid(
                    "world.random_obstacles.shapes",
                    "[]",
                    "needs at least one shape",
                ));
            }
            for (i, s) in r.shapes.iter().enumerate() {
                s.validate(&format!("world.random_obstacles.shapes[{i}]"))?;
            }
            for (k, v) in [("min_gap", r.min_gap), ("wall_gap", r.wall_gap)] {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(SimError::invalid(
                        format!("world.random_obstacles.{k}"),
                        v,
                        "must be >= 0 m",
                    ));
                }
            }
        }
        let psteps = w.movers.physics_steps_per_action;
        if psteps == 0 || !self.robot.substeps.is_multiple_of(psteps) {
            return Err(SimError::invalid(
                "world.movers.physics_steps_per_action",
                psteps,
                format!(
                    "must be >= 1 and divide robot.substeps = {}",
                    self.robot.substeps
                ),
            ));
        }
        let sub_dt = self.robot.action_dt / psteps as f32;
        let b = &w.movers.bouncers;
        if b.count > 256 {
            return Err(SimError::invalid(
                "world.movers.bouncers.count",
                b.count,
                "must be <= 256",
            ));
        }
        b.shape.validate("world.movers.bouncers.shape")?;
        if !(b.start_clearance.is_finite() && b.start_clearance >= 0.0) {
            return Err(SimError::invalid(
                "world.movers.bouncers.start_clearance",
                b.start_clearance,
                "must be >= 0 m",
            ));
        }
        // No tunnelling: per physics step a mover must move less than half its smallest size.
        let check_speed = |key: String, speed: f32, shape: &ShapeConfig| {
            if !(speed.is_finite() && speed >= 0.0 && speed * sub_dt < shape.min_half_size()) {
                Err(SimError::invalid(
                    key,
                    speed,
                    format!(
                        "must be >= 0 and move less than {} m per physics step of {} s",
                        shape.min_half_size(),
                        sub_dt
                    ),
                ))
            } else {
                Ok(())
            }
        };
        check_speed("world.movers.bouncers.speed".into(), b.speed, &b.shape)?;
        for (i, p) in w.movers.paths.iter().enumerate() {
            let key = format!("world.movers.paths[{i}]");
            p.shape.validate(&format!("{key}.shape"))?;
            check_speed(format!("{key}.speed"), p.speed, &p.shape)?;
            if p.waypoints.len() < 2 {
                return Err(SimError::invalid(
                    format!("{key}.waypoints"),
                    p.waypoints.len(),
                    "needs at least 2 waypoints",
                ));
            }
            for (j, wp) in p.waypoints.iter().enumerate() {
                if !(wp[0].is_finite()
                    && wp[1].is_finite()
                    && w.boundary.contains(wp[0] as f64, wp[1] as f64, 0.0))
                {
                    return Err(SimError::invalid(
                        format!("{key}.waypoints[{j}]"),
                        format!("[{}, {}]", wp[0], wp[1]),
                        "must lie inside the boundary",
                    ));
                }
            }
            if !(p.phase.is_finite() && (0.0..=1.0).contains(&p.phase)) {
                return Err(SimError::invalid(
                    format!("{key}.phase"),
                    p.phase,
                    "must be in [0, 1]",
                ));
            }
        }
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), SimError> {
        let r = &self.robot;
        if !(r.radius.is_finite() && r.radius > 0.0 && r.radius <= 5.0) {
            return Err(SimError::invalid(
                "robot.radius",
                r.radius,
                "must be in (0, 5] m",
            ));
        }
        if !(r.action_dt.is_finite() && r.action_dt > 0.0 && r.action_dt <= 10.0) {
            return Err(SimError::invalid(
                "robot.action_dt",
                r.action_dt,
                "must be in (0, 10] s",
            ));
        }
        if !(1..=1000).contains(&r.substeps) {
            return Err(SimError::invalid(
                "robot.substeps",
                r.substeps,
                "must be 1..=1000",
            ));
        }
        let speed = r.model.speed();
        // No tunnelling: the robot moves less than its radius between two overlap checks.
        let per_sub = speed * r.action_dt / r.substeps as f32;
        if !(speed.is_finite() && speed >= 0.0 && per_sub < r.radius) {
            return Err(SimError::invalid(
                "robot.model.speed",
                speed,
                format!("must be >= 0 and move less than robot.radius = {} m per substep (now {per_sub} m)", r.radius),
            ));
        }
        if let RobotModel::Unicycle { angular_speeds, .. } = &r.model {
            if angular_speeds.is_empty() || angular_speeds.len() > 256 {
                return Err(SimError::invalid(
                    "robot.model.angular_speeds",
                    angular_speeds.len(),
                    "needs 1..=256 actions",
                ));
            }
            if let Some(w) = angular_speeds
                .iter()
                .find(|w| !w.is_finite() || w.abs() > 1000.0)
            {
                return Err(SimError::invalid(
                    "robot.model.angular_speeds",
                    w,
                    "must be finite, |w| <= 1000 rad/s",
                ));
            }
        }
        match r.start {
            StartConfig::Fixed { x, y, heading_deg } => {
                let inside = self
                    .world
                    .boundary
                    .contains(x as f64, y as f64, r.radius as f64);
                if !(x.is_finite() && y.is_finite() && inside) {
                    return Err(SimError::invalid(
                        "robot.start.(x, y)",
                        format!("({x}, {y})"),
                        "must lie inside the boundary with the robot radius to spare",
                    ));
                }
                if let Some(h) = heading_deg.filter(|h| !h.is_finite()) {
                    return Err(SimError::invalid(
                        "robot.start.heading_deg",
                        h,
                        "must be finite",
                    ));
                }
            }
            StartConfig::Uniform { clearance } => {
                if !(clearance.is_finite() && clearance > r.radius) {
                    return Err(SimError::invalid(
                        "robot.start.clearance",
                        clearance,
                        format!("must exceed robot.radius = {}", r.radius),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_lidar(&self) -> Result<(), SimError> {
        let l = &self.lidar;
        if !(l.max_range.is_finite() && l.max_range > 0.0 && l.max_range <= 1000.0) {
            return Err(SimError::invalid(
                "lidar.max_range",
                l.max_range,
                "must be in (0, 1000] m",
            ));
        }
        if l.angles_deg.is_empty() {
            if !(1..=4096).contains(&l.num_rays) {
                return Err(SimError::invalid(
                    "lidar.num_rays",
                    l.num_rays,
                    "must be 1..=4096",
                ));
            }
            if !(l.fov_deg.is_finite() && l.fov_deg > 0.0 && l.fov_deg <= 360.0) {
                return Err(SimError::invalid(
                    "lidar.fov_deg",
                    l.fov_deg,
                    "must be in (0, 360] degrees",
                ));
            }
        } else {
            if l.angles_deg.len() > 4096 {
                return Err(SimError::invalid(
                    "lidar.angles_deg",
                    l.angles_deg.len(),
                    "at most 4096 rays",
                ));
            }
            if let Some(a) = l
                .angles_deg
                .iter()
                .find(|a| !(a.is_finite() && a.abs() <= 180.0))
            {
                return Err(SimError::invalid(
                    "lidar.angles_deg",
                    a,
                    "each angle must be in [-180, 180] degrees",
                ));
            }
        }
        let rays = l.num_cast_rays() as u32;
        if l.output == LidarOutput::Nearest && !(1..=rays).contains(&l.n_nearest) {
            return Err(SimError::invalid(
                "lidar.n_nearest",
                l.n_nearest,
                format!("must be 1..={rays}"),
            ));
        }
        Ok(())
    }

    fn validate_reward_episode(&self) -> Result<(), SimError> {
        match self.reward {
            RewardConfig::Paper001 {
                progress_gain,
                reach_bonus,
                d_col,
                collision_reward,
                ..
            } => {
                for (k, v) in [
                    ("progress_gain", progress_gain),
                    ("reach_bonus", reach_bonus),
                    ("collision_reward", collision_reward),
                ] {
                    if !v.is_finite() {
                        return Err(SimError::invalid(
                            format!("reward.{k}"),
                            v,
                            "must be finite",
                        ));
                    }
                }
                if !(d_col.is_finite() && d_col > 0.0) {
                    return Err(SimError::invalid("reward.d_col", d_col, "must be > 0 m"));
                }
            }
            RewardConfig::Paper000 {
                reach_reward,
                distance_gain,
                collision_reward,
            } => {
                for (k, v) in [
                    ("reach_reward", reach_reward),
                    ("distance_gain", distance_gain),
                    ("collision_reward", collision_reward),
                ] {
                    if !v.is_finite() {
                        return Err(SimError::invalid(
                            format!("reward.{k}"),
                            v,
                            "must be finite",
                        ));
                    }
                }
            }
        }
        let e = &self.episode;
        if e.max_steps == 0 {
            return Err(SimError::invalid(
                "episode.max_steps",
                e.max_steps,
                "must be >= 1",
            ));
        }
        if !(e.reach_distance.is_finite() && e.reach_distance > 0.0) {
            return Err(SimError::invalid(
                "episode.reach_distance",
                e.reach_distance,
                "must be > 0 m",
            ));
        }
        if !(e.target_clearance.is_finite() && e.target_clearance >= 0.0) {
            return Err(SimError::invalid(
                "episode.target_clearance",
                e.target_clearance,
                "must be >= 0 m",
            ));
        }
        if !(e.target_min_distance.is_finite() && e.target_min_distance >= 0.0) {
            return Err(SimError::invalid(
                "episode.target_min_distance",
                e.target_min_distance,
                "must be >= 0 m",
            ));
        }
        if e.max_sampling_attempts == 0 {
            return Err(SimError::invalid(
                "episode.max_sampling_attempts",
                0,
                "must be >= 1",
            ));
        }
        Ok(())
    }
}

/// Deep merge: tables merge key by key, everything else (arrays included) is replaced.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file under `configs/` parses, validates, and (for LiDAR specs) equals the preset.
    #[test]
    fn every_config_file_parses() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut seen = 0;
        for sub in ["worlds", "lidar"] {
            let dir = root.join(sub);
            let mut entries: Vec<_> = std::fs::read_dir(&dir)
                .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
                .map(|e| e.expect("dir entry").path())
                .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                .collect();
            entries.sort();
            for p in entries {
                let cfg = EnvConfig::from_toml_files(&[&p])
                    .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                let text = cfg.to_toml_string().expect("serialise");
                let back = EnvConfig::from_toml_str(&text)
                    .unwrap_or_else(|e| panic!("{}: {e}\n{text}", p.display()));
                assert_eq!(back, cfg, "{}: TOML roundtrip", p.display());
                if sub == "lidar" {
                    let label = p.file_stem().and_then(|s| s.to_str()).expect("utf-8 name");
                    let preset = LidarConfig::paper_spec(label).expect("file name is a spec label");
                    assert_eq!(cfg.lidar, preset, "{label}");
                }
                seen += 1;
            }
        }
        assert!(seen >= 6 + 15, "only {seen} config files");
    }

    #[test]
    fn default_is_valid_and_roundtrips() {
        let cfg = EnvConfig::default();
        cfg.validate().expect("default valid");
        let back =
            EnvConfig::from_toml_str(&cfg.to_toml_string().expect("ser")).expect("roundtrip");
        assert_eq!(back, cfg);
        assert_eq!(cfg.obs_dim(), 4);
        assert_eq!(cfg.num_actions(), 5);
    }

    #[test]
    fn unknown_key_rejected() {
        let err = EnvConfig::from_toml_str("[lidar]\nn_neares = 2\n").expect_err("typo must fail");
        assert!(err.to_string().contains("n_neares"), "{err}");
        let err = EnvConfig::from_toml_str("[reward]\nkind = \"paper001\"\nd_coll = 2.0\n")
            .expect_err("typo");
        assert!(err.to_string().contains("d_coll"), "{err}");
    }

    #[test]
    fn validation_names_key_and_value() {
        let mut cfg = EnvConfig::default();
        cfg.lidar.n_nearest = 24;
        let msg = cfg.validate().expect_err("24 > 23").to_string();
        assert_eq!(msg, "lidar.n_nearest = 24: must be 1..=23");
        let mut cfg = EnvConfig::default();
        cfg.robot.substeps = 0;
        assert!(cfg
            .validate()
            .expect_err("0 substeps")
            .to_string()
            .starts_with("robot.substeps = 0"));
        let mut cfg = EnvConfig::default();
        cfg.world.obstacles[3].x = 9.0;
        assert!(cfg
            .validate()
            .expect_err("outside")
            .to_string()
            .starts_with("world.obstacles[3].(x, y) = (9, "));
    }

    #[test]
    fn merge_overrides_tables_not_siblings() {
        let mut a: toml::Table =
            toml::from_str("[lidar]\nmax_range = 5.0\nn_nearest = 2\n").expect("toml");
        let b: toml::Table = toml::from_str("[lidar]\nn_nearest = 3\n").expect("toml");
        merge_tables(&mut a, b);
        let cfg: EnvConfig = a.try_into().expect("schema");
        assert_eq!(cfg.lidar.max_range, 5.0);
        assert_eq!(cfg.lidar.n_nearest, 3);
    }

    /// Angle lists of every spec, typed from 001 §2.5.1-2.5.3 and Table 4.
    #[test]
    fn spec_angles_match_paper() {
        let step = 180.0f64 / 22.0;
        for n in 1..=5u32 {
            let s = LidarConfig::paper_spec(&format!("A{n}")).expect("spec");
            let a = s.ray_angles_deg();
            assert_eq!(a.len(), 23);
            for (i, v) in a.iter().enumerate() {
                assert!(
                    (*v as f64 - (-90.0 + step * i as f64)).abs() < 1e-4,
                    "A{n} ray {i}: {v}"
                );
            }
            assert!((a[1] - a[0] - 8.18).abs() < 0.01);
            assert_eq!(s.obs_len(), 2 * n as usize, "A{n}: m = 2n");
        }
        let paper_b: [&[f32]; 5] = [
            &[0.0],
            &[-60.0, 0.0, 60.0],
            &[-72.0, -36.0, 0.0, 36.0, 72.0],
            &[-77.14, -51.43, -25.71, 0.0, 25.71, 51.43, 77.14],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        let paper_c: [&[f32]; 5] = [
            &[0.0],
            &[-20.0, 0.0, 20.0],
            &[-40.0, -20.0, 0.0, 20.0, 40.0],
            &[-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        for k in 0..5 {
            let b = LidarConfig::paper_spec(&format!("B{}", k + 1)).expect("spec");
            assert_eq!(b.ray_angles_deg(), paper_b[k].to_vec());
            assert_eq!(b.obs_len(), 2 * k + 1);
            let c = LidarConfig::paper_spec(&format!("C{}", k + 1)).expect("spec");
            assert_eq!(c.ray_angles_deg(), paper_c[k].to_vec());
            // Table 4: B1 = C1 and B5 = C5.
            if k == 0 || k == 4 {
                assert_eq!(b, c);
            }
        }
        // B's lists are the centres of m equal sectors of 180 degrees (to the paper's rounding).
        for (k, list) in paper_b.iter().enumerate() {
            let m = 2 * k + 1;
            for (i, v) in list.iter().enumerate() {
                let centre = -90.0 + 180.0 * (i as f64 + 0.5) / m as f64;
                assert!(
                    (*v as f64 - centre).abs() < 0.006,
                    "B{} {v} vs {centre}",
                    k + 1
                );
            }
        }
        assert!(LidarConfig::paper_spec("A6").is_err());
        assert!(LidarConfig::paper_spec("D1").is_err());
        assert!(LidarConfig::paper_spec("A10").is_err());
    }

    #[test]
    fn fan_360_has_no_duplicate_ray() {
        let l = LidarConfig {
            num_rays: 36,
            fov_deg: 360.0,
            ..LidarConfig::default()
        };
        let a = l.ray_angles_deg();
        assert_eq!(a.len(), 36);
        assert_eq!(a[0], -180.0);
        assert!((a[35] - 170.0).abs() < 1e-4);
    }
}
