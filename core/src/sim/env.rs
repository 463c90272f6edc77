//! One navigation env (`Env`): reset, step, observation and reward, on top of `sim::world`.

use std::f64::consts::PI;

use super::config::{
    EnvConfig, Footprint, GoalEncoding, HistoryKind, ObstacleReadings, OnReach,
    ProgressAcrossTargets, RewardConfig, RobotModel, StartConfig, TimeLimit,
};
use super::error::SimError;
use super::guide::Guide;
use super::lidar::Lidar;
use super::reward::{reward_000_terms, reward_001_terms, RewardInput, RewardTerms};
use super::robot::{holonomic, unicycle, wrap_angle, RobotPose};
use super::world::{Hit, ObstacleView, World};
use crate::config::InvalidValue;
use crate::seed::SplitMix64;

/// Result of one `Env::step`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StepInfo {
    /// Reward of this step.
    pub reward: f32,
    /// The episode ended in a terminal state (collision, or reach with `on_reach = "end"`).
    pub terminated: bool,
    /// The episode hit `episode.max_steps` (or was cut by a physics NaN); bootstrap from the
    /// final observation.
    pub truncated: bool,
    /// The target was reached this step.
    pub reached: bool,
    /// The robot overlapped an obstacle, a mover or the boundary this step.
    pub collided: bool,
    /// A non-finite pose or observation ended the episode (counted in `EnvStats::nan_resets`).
    pub nan_reset: bool,
}

/// Counters over the env's lifetime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct EnvStats {
    /// Episodes started (resets).
    pub episodes: u64,
    /// Steps taken.
    pub steps: u64,
    /// Targets reached.
    pub targets_reached: u64,
    /// Collisions.
    pub collisions: u64,
    /// Episodes ended by a non-finite value.
    pub nan_resets: u64,
    /// Starts or targets that exhausted the sampling budget (a best-effort pose was used), plus
    /// random obstacles or movers left out for lack of space.
    pub sampling_failures: u64,
    /// Targets with `episode.guide_lookahead` that had no planned path (steered at directly).
    #[serde(default)]
    pub unguided_targets: u64,
}

/// What a policy tells an env to do: a discrete action, or a continuous command of the
/// differential drive in unit coordinates (each axis in [-1, 1] spans the command box
/// `-max..=max`; values outside are clipped, see [`crate::policy::unit_to_box`]). The second is
/// what a Gaussian policy outputs, so the env, not the policy, knows the robot's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// A discrete action index.
    Index(u32),
    /// A unit-coordinate (v, omega) command.
    Unit([f32; 2]),
    /// A (v m/s, omega rad/s) command inside the box (`Env::step_command`: outside it is an
    /// error, not a clip), as a controller in the robot's own units gives it.
    Command(f64, f64),
}

impl From<u32> for Action {
    fn from(a: u32) -> Self {
        Action::Index(a)
    }
}

/// What one step does: a discrete action, or a continuous command of the differential drive.
#[derive(Debug, Clone, Copy)]
enum Act {
    Index(u32),
    Command(f64, f64),
}

impl Act {
    /// The discrete action (a command only reaches the differential drive's arm).
    fn index(self) -> u32 {
        match self {
            Act::Index(a) => a,
            Act::Command(..) => 0,
        }
    }
}

/// One world with one robot. See `sim` (mod.rs) for the API contract.
#[derive(Debug)]
pub struct Env {
    cfg: EnvConfig,
    world: World,
    rng: SplitMix64,
    lidar: Lidar,
    pose: RobotPose,
    target: [f64; 2],
    /// What the policy steers at: the target, or with `episode.guide_lookahead` the waypoint
    /// along the planned path to it (updated whenever the robot or the target moves).
    aim: [f64; 2],
    /// The planner behind `aim` (`episode.guide_lookahead`).
    guide: Option<Guide>,
    obs: Vec<f32>,
    readings: Vec<f32>,
    readings_prev: Vec<f32>,
    d_prev: f64,
    /// The last step's reward terms.
    last_terms: RewardTerms,
    /// What the last step's collision hit (none when it did not collide).
    last_hit: Option<Hit>,
    steps: u32,
    episode_return: f64,
    done: bool,
    readings_kind: ObstacleReadings,
    stats: EnvStats,
    sampling_failures: u64,
    /// `world.set`: the worlds episodes draw from, and which one `world` was built from.
    set: Option<(crate::sim::set::WorldSet, usize)>,
    /// rapier's step (one robot substep), for worlds built at a reset.
    physics_dt: f32,
    /// The differential-drive robot's actual (v m/s, omega rad/s); at rest at every reset.
    vel: (f64, f64),
    /// The last step's command in the model's units (`observation.last_command`); zeros after
    /// a reset.
    cmd: (f64, f64),
    /// The last `observation.history * history_stride` LiDAR parts, a ring of frames of
    /// `lidar.obs_len()` values; `ring_head` is the slot the next one goes to (the oldest).
    ring: Vec<f32>,
    ring_head: usize,
}

impl Env {
    /// Validates `cfg`, builds the world and runs the first reset. Fails if the config is
    /// invalid or its first episode cannot be laid out (e.g. a fixed start inside an obstacle).
    pub fn new(cfg: &EnvConfig, seed: u64) -> Result<Env, SimError> {
        cfg.validate()?;
        let map = cfg.open_map()?;
        let set = cfg.open_set()?.map(|s| (s, usize::MAX));
        let physics_dt = cfg.robot.action_dt / cfg.world.movers.physics_steps_per_action as f32;
        let readings_kind = match cfg.reward {
            RewardConfig::Paper001 { readings, .. } => readings,
            RewardConfig::Paper000 { .. } => ObstacleReadings::Observed,
        };
        let mut env = Env {
            cfg: cfg.clone(),
            world: World::new(&cfg.world, physics_dt, map),
            rng: SplitMix64::new(seed),
            lidar: Lidar::new(&cfg.lidar, seed),
            pose: RobotPose {
                x: 0.0,
                y: 0.0,
                theta: 0.0,
            },
            target: [0.0, 0.0],
            aim: [0.0, 0.0],
            guide: cfg
                .episode
                .guide_lookahead
                .map(|m| Guide::new(f64::from(m), f64::from(cfg.robot.radius))),
            obs: vec![0.0; cfg.obs_dim()],
            readings: Vec::new(),
            readings_prev: Vec::new(),
            d_prev: 0.0,
            last_terms: RewardTerms::default(),
            last_hit: None,
            steps: 0,
            episode_return: 0.0,
            done: true,
            readings_kind,
            stats: EnvStats::default(),
            sampling_failures: 0,
            set,
            physics_dt,
            vel: (0.0, 0.0),
            cmd: (0.0, 0.0),
            ring: vec![0.0; cfg.observation.ring_frames() * cfg.lidar.obs_len()],
            ring_head: 0,
        };
        env.try_reset()?;
        Ok(env)
    }

    /// Starts a new episode and returns its first observation.
    ///
    /// Layout, start, movers and target are drawn from the env's own RNG. If sampling fails (a
    /// crowded random world) the layout is redrawn a few times; after that a best-effort pose is
    /// used and `EnvStats::sampling_failures` counts it. `Env::new` turns a failure of the very
    /// first reset into an error, so systematic config problems surface there.
    pub fn reset(&mut self) -> &[f32] {
        if self.try_reset().is_err() {
            self.sampling_failures += 1;
        }
        &self.obs
    }

    fn try_reset(&mut self) -> Result<(), SimError> {
        const LAYOUT_TRIES: u32 = 8;
        let attempts = self.cfg.episode.max_sampling_attempts;
        let r = self.cfg.robot.radius as f64;
        // A set's episode draws its world first (only then: a config without a set keeps its
        // random stream as it was).
        if let Some((set, current)) = &mut self.set {
            let k = self.rng.below_usize(set.len());
            if k != *current {
                let m = &set[k];
                self.world = World::new(&m.world, self.physics_dt, m.map.clone());
                *current = k;
            }
        }
        let mut result = Ok(());
        for _ in 0..LAYOUT_TRIES {
            // A fixed start keeps random obstacles 0.1 m clear of the robot.
            let keep_out = match self.cfg.robot.start {
                StartConfig::Fixed { x, y, .. } => Some((x as f64, y as f64, r + 0.1)),
                StartConfig::Uniform { .. } => None,
            };
            self.world.begin_episode(&mut self.rng, keep_out, attempts);
            result = self.place_robot(attempts);
            if result.is_ok() {
                self.world
                    .add_movers(&mut self.rng, (self.pose.x, self.pose.y, r), attempts);
                result = self.new_target(attempts);
            }
            if result.is_ok() {
                break;
            }
        }
        if let Some(g) = &mut self.guide {
            // A world laid out the same in every episode keeps its planning grids.
            let fixed = self.world.fixed_layout();
            let member = self.set.as_ref().map_or(0, |(_, k)| *k);
            g.begin_episode(&self.world, fixed.then_some(member));
        }
        self.replan();
        self.steps = 0;
        self.vel = (0.0, 0.0);
        self.cmd = (0.0, 0.0);
        self.episode_return = 0.0;
        self.done = false;
        self.last_hit = None;
        self.stats.episodes += 1;
        self.lidar.scan(&self.world, &self.pose);
        self.lidar.readings(self.readings_kind, &mut self.readings);
        self.readings_prev.clone_from(&self.readings);
        self.d_prev = self.aim_distance();
        self.write_obs(true);
        result
    }

    /// Plans the guide's path to the current target (counted when there is none) and moves
    /// the aim; without a guide the aim is the target.
    fn replan(&mut self) {
        if let Some(g) = &mut self.guide {
            if !g.plan([self.pose.x, self.pose.y], self.target) {
                self.stats.unguided_targets += 1;
            }
        }
        self.update_aim();
    }

    /// The aim for the robot's current pose.
    fn update_aim(&mut self) {
        self.aim = match &self.guide {
            Some(g) => g.aim([self.pose.x, self.pose.y], self.target),
            None => self.target,
        };
    }

    fn place_robot(&mut self, attempts: u32) -> Result<(), SimError> {
        let r = self.cfg.robot.radius as f64;
        let holo = matches!(self.cfg.robot.model, RobotModel::Holonomic { .. });
        match self.cfg.robot.start {
            StartConfig::Fixed { x, y, heading_deg } => {
                let theta = match heading_deg {
                    Some(h) => wrap_angle((h as f64).to_radians()),
                    None => self.rng.uniform(-PI, PI),
                };
                self.pose = RobotPose {
                    x: x as f64,
                    y: y as f64,
                    theta: if holo { 0.0 } else { theta },
                };
                if self
                    .world
                    .robot_collides(self.pose.x, self.pose.y, r as f32)
                {
                    return Err(InvalidValue::new(
                        "robot.start",
                        format!("({x}, {y})"),
                        "the robot overlaps an obstacle at the fixed start",
                    )
                    .into());
                }
                Ok(())
            }
            StartConfig::Uniform { clearance } => {
                let c = clearance as f64;
                for _ in 0..attempts {
                    let (x, y) = self.world.sample_in_boundary(&mut self.rng, c);
                    let theta = self.rng.uniform(-PI, PI);
                    if self.world.is_clear(x, y, c) {
                        self.pose = RobotPose {
                            x,
                            y,
                            theta: if holo { 0.0 } else { theta },
                        };
                        return Ok(());
                    }
                }
                Err(SimError::Sampling {
                    what: "start".into(),
                    attempts,
                })
            }
        }
    }

    /// Draws a target uniform over the free space, `target_clearance` from every collider
    /// (movers included, at their current poses) and `target_min_distance` from the robot; with
    /// `target_max_distance`, uniform over the free part of that annulus round the robot (drawn
    /// in the annulus itself, so a short trip in a large map costs no more attempts than in a
    /// room).
    fn new_target(&mut self, attempts: u32) -> Result<(), SimError> {
        let c = self.cfg.episode.target_clearance as f64;
        let dmin = self.cfg.episode.target_min_distance as f64;
        let dmax = self.cfg.episode.target_max_distance.map(f64::from);
        let [x0, y0, x1, y1] = self.world.bounds();
        for _ in 0..attempts {
            // Each branch yields a candidate at an allowed distance from the robot (up to the
            // rounding of its coordinates).
            let (x, y) = match dmax {
                None => {
                    let (x, y) = self.world.sample_in_boundary(&mut self.rng, c);
                    if (x - self.pose.x).hypot(y - self.pose.y) < dmin {
                        continue;
                    }
                    (x, y)
                }
                Some(dmax) => {
                    // Uniform over the annulus: r^2 uniform between dmin^2 and dmax^2 (the
                    // clamp only absorbs the square root's rounding).
                    let r = self
                        .rng
                        .uniform(dmin * dmin, dmax * dmax)
                        .sqrt()
                        .clamp(dmin, dmax);
                    let a = self
                        .rng
                        .uniform(-std::f64::consts::PI, std::f64::consts::PI);
                    let (x, y) = (self.pose.x + r * a.cos(), self.pose.y + r * a.sin());
                    // Inside the world's extent: a map world has no boundary for `is_clear`
                    // to test.
                    if !(x0 + c..=x1 - c).contains(&x) || !(y0 + c..=y1 - c).contains(&y) {
                        continue;
                    }
                    (x, y)
                }
            };
            if self.world.is_clear(x, y, c) {
                self.target = [x, y];
                return Ok(());
            }
        }
        Err(SimError::Sampling {
            what: match dmax {
                None => "target".into(),
                Some(dmax) => format!(
                    "target between episode.target_min_distance ({dmin} m) and \
                     episode.target_max_distance ({dmax} m) of the robot"
                ),
            },
            attempts,
        })
    }

    fn goal_distance(&self) -> f64 {
        (self.target[0] - self.pose.x).hypot(self.target[1] - self.pose.y)
    }

    /// Distance to the aim: what the progress reward and the observation's goal part measure
    /// (the target's own distance without a guide).
    fn aim_distance(&self) -> f64 {
        (self.aim[0] - self.pose.x).hypot(self.aim[1] - self.pose.y)
    }

    /// Writes the observation from the current scan, pose and target. `restart_history` (a
    /// reset, a teleport) makes every earlier reading the current one; otherwise the ring holds
    /// what [`Self::push_history`] kept.
    fn write_obs(&mut self, restart_history: bool) {
        let m = self.cfg.lidar.obs_len();
        self.lidar.encode(&mut self.obs[..m]);
        if restart_history && !self.ring.is_empty() {
            let (now, ring) = (&self.obs[..m], &mut self.ring);
            for frame in ring.chunks_exact_mut(m) {
                frame.copy_from_slice(now);
            }
            self.ring_head = 0;
        }
        let (dx, dy) = (self.aim[0] - self.pose.x, self.aim[1] - self.pose.y);
        match self.cfg.observation.goal {
            GoalEncoding::DistanceHeading => {
                self.obs[m] = dx.hypot(dy) as f32;
                self.obs[m + 1] = wrap_angle(dy.atan2(dx) - self.pose.theta) as f32;
            }
            GoalEncoding::RobotMinusGoal => {
                self.obs[m] = -dx as f32;
                self.obs[m + 1] = -dy as f32;
            }
        }
        self.write_motion(m + 2);
    }

    /// The motion part (`[env.observation]`): history blocks, last command, velocity, from
    /// `at` on.
    fn write_motion(&mut self, mut at: usize) {
        let o = &self.cfg.observation;
        let m = self.cfg.lidar.obs_len();
        let frames = o.ring_frames();
        for k in 1..=o.history {
            // The reading k * stride steps ago; the ring's newest is at head - 1.
            let slot = (self.ring_head + frames - k * o.history_stride) % frames;
            let past = &self.ring[slot * m..(slot + 1) * m];
            let (now, block) = self.obs[..at + m].split_at_mut(at);
            let block = &mut block[..m];
            match o.history_kind {
                HistoryKind::Differences => {
                    for ((b, &n), &p) in block.iter_mut().zip(&now[..m]).zip(past) {
                        *b = n - p;
                    }
                }
                HistoryKind::Frames => block.copy_from_slice(past),
            }
            at += m;
        }
        if o.last_command {
            self.obs[at] = self.cmd.0 as f32;
            self.obs[at + 1] = self.cmd.1 as f32;
            at += 2;
        }
        if o.velocity {
            let v = match self.cfg.robot.model {
                RobotModel::DiffDrive { .. } => self.vel,
                _ => self.cmd,
            };
            self.obs[at] = v.0 as f32;
            self.obs[at + 1] = v.1 as f32;
        }
    }

    /// Keeps the current LiDAR part as the newest earlier reading (before a step's new scan).
    fn push_history(&mut self) {
        if self.ring.is_empty() {
            return;
        }
        let m = self.cfg.lidar.obs_len();
        let h = self.ring_head;
        self.ring[h * m..(h + 1) * m].copy_from_slice(&self.obs[..m]);
        self.ring_head = (h + 1) % (self.ring.len() / m);
    }

    /// The command `act` gives, in the model's units (see `observation.last_command`).
    fn command_of(&self, act: Act) -> (f64, f64) {
        match (&self.cfg.robot.model, act) {
            (
                RobotModel::Unicycle {
                    speed,
                    angular_speeds,
                },
                a,
            ) => (*speed as f64, angular_speeds[a.index() as usize] as f64),
            (RobotModel::Holonomic { speed }, a) => {
                let p = holonomic(
                    RobotPose {
                        x: 0.0,
                        y: 0.0,
                        theta: 0.0,
                    },
                    a.index(),
                    1.0,
                    1.0,
                );
                (*speed as f64 * p.x, *speed as f64 * p.y)
            }
            (RobotModel::DiffDrive { .. }, Act::Command(v, w)) => (v, w),
            (
                RobotModel::DiffDrive {
                    linear, angular, ..
                },
                Act::Index(a),
            ) => (
                linear[a as usize / angular.len()] as f64,
                angular[a as usize % angular.len()] as f64,
            ),
        }
    }

    /// Applies `action` for `robot.action_dt` and returns the step's outcome.
    ///
    /// Order within the action, per substep: advance the robot exactly; with movers, step rapier
    /// at the start of each physics interval; exact overlap test (movers at their pose at the
    /// substep's instant). The first overlapping substep ends the motion (the robot stays
    /// at that pose) and the step is terminal. Then the LiDAR scans once, the target check uses
    /// the end pose (`d_t <= reach_distance`, never on a collision step), and the reward is
    /// computed. On reach with `on_reach = "new_target"`, a new target is drawn and the
    /// observation already shows it (R_d of the next step measures progress toward it).
    pub fn step(&mut self, action: u32) -> Result<StepInfo, SimError> {
        let num_actions = self.cfg.num_actions();
        if action >= num_actions {
            return Err(SimError::InvalidAction {
                action,
                num_actions,
            });
        }
        self.step_with(Act::Index(action))
    }

    /// One step of the differential-drive robot under a continuous command: `v` m/s and `w`
    /// rad/s, inside the box `|v| <= max_linear`, `|w| <= max_angular` (the continuous action
    /// space; the discrete grid is `step`'s). The velocities approach it within the
    /// acceleration limits, as for a grid command. A command outside the box, or a robot
    /// without continuous commands, is an error, never a clamp.
    pub fn step_command(&mut self, v: f64, w: f64) -> Result<StepInfo, SimError> {
        self.check_command(v, w)?;
        self.step_with(Act::Command(v, w))
    }

    /// One step under a policy's [`Action`]: `step` for an index, `step_command` for a
    /// command; for a unit command, the command clipped to the box and scaled to m/s and rad/s,
    /// then `step_command`.
    pub fn act(&mut self, action: Action) -> Result<StepInfo, SimError> {
        match action {
            Action::Index(a) => self.step(a),
            Action::Command(v, w) => self.step_command(v, w),
            Action::Unit(u) => {
                let (v, w) = self.unit_command(u)?;
                self.step_command(v, w)
            }
        }
    }

    /// A unit-coordinate command in the robot's units (m/s, rad/s), clipped to the box; an
    /// error for a robot without continuous commands.
    pub fn unit_command(&self, u: [f32; 2]) -> Result<(f64, f64), SimError> {
        self.cfg
            .robot
            .model
            .unit_command(u)
            .ok_or_else(|| no_command_box(f64::from(u[0]), f64::from(u[1])))
    }

    /// `step_command`'s check of a command, without stepping.
    pub fn check_command(&self, v: f64, w: f64) -> Result<(), SimError> {
        let [max_linear, max_angular] = self.command_box(v, w)?;
        if !(v.is_finite() && w.is_finite())
            || v.abs() > max_linear as f64
            || w.abs() > max_angular as f64
        {
            return Err(SimError::InvalidCommand {
                v,
                w,
                reason: format!(
                    "outside the box |v| <= {max_linear} m/s, |w| <= {max_angular} rad/s"
                ),
            });
        }
        Ok(())
    }

    /// The robot's command box, or the error for the command (v, w) that a robot without
    /// continuous commands was given.
    fn command_box(&self, v: f64, w: f64) -> Result<[f32; 2], SimError> {
        self.cfg
            .robot
            .model
            .command_box()
            .ok_or_else(|| no_command_box(v, w))
    }

    fn step_with(&mut self, act: Act) -> Result<StepInfo, SimError> {
        if self.done {
            return Err(SimError::EpisodeOver);
        }
        let n = self.cfg.robot.substeps;
        let dt = self.cfg.robot.action_dt as f64 / n as f64;
        let radius = self.cfg.robot.radius;
        let moving_world = self.world.has_movers();
        // Robot substeps per physics step (validated to divide `n`).
        let per = n / self.cfg.world.movers.physics_steps_per_action;
        let mut collided = false;
        self.last_hit = None;
        self.cmd = self.command_of(act);
        for k in 0..n {
            self.pose = match &self.cfg.robot.model {
                RobotModel::Unicycle {
                    speed,
                    angular_speeds,
                } => unicycle(
                    self.pose,
                    *speed as f64,
                    angular_speeds[act.index() as usize] as f64,
                    dt,
                ),
                RobotModel::Holonomic { speed } => {
                    holonomic(self.pose, act.index(), *speed as f64, dt)
                }
                RobotModel::DiffDrive {
                    linear,
                    angular,
                    max_linear_accel,
                    max_angular_accel,
                    ..
                } => {
                    // The velocities move toward the command within the acceleration limits,
                    // then the substep is the exact arc of the new velocities.
                    let cmd = match act {
                        Act::Index(a) => (
                            linear[a as usize / angular.len()] as f64,
                            angular[a as usize % angular.len()] as f64,
                        ),
                        Act::Command(v, w) => (v, w),
                    };
                    let (dv, dw) = (
                        *max_linear_accel as f64 * dt,
                        *max_angular_accel as f64 * dt,
                    );
                    self.vel = (
                        self.vel.0 + (cmd.0 - self.vel.0).clamp(-dv, dv),
                        self.vel.1 + (cmd.1 - self.vel.1).clamp(-dw, dw),
                    );
                    unicycle(self.pose, self.vel.0, self.vel.1, dt)
                }
            };
            let frac = if moving_world {
                if k % per == 0 {
                    self.world.step_physics();
                }
                Some(((k % per) + 1) as f32 / per as f32)
            } else {
                None
            };
            let hit = match (self.cfg.robot.footprint, frac) {
                (Footprint::Rect { length, width }, _) => self.world.rect_robot_collides(
                    self.pose.x,
                    self.pose.y,
                    self.pose.theta,
                    0.5 * length,
                    0.5 * width,
                    radius,
                    frac,
                ),
                (Footprint::Disc, Some(frac)) => {
                    self.world
                        .robot_collides_moving(self.pose.x, self.pose.y, radius, frac)
                }
                (Footprint::Disc, None) => {
                    self.world.robot_collides(self.pose.x, self.pose.y, radius)
                }
            };
            if hit {
                collided = true;
                self.last_hit = Some(self.world.hit_by(
                    self.pose.x,
                    self.pose.y,
                    self.pose.theta,
                    self.cfg.robot.footprint,
                    radius,
                    frac,
                ));
                break;
            }
        }
        self.push_history();
        self.lidar.scan(&self.world, &self.pose);
        std::mem::swap(&mut self.readings, &mut self.readings_prev);
        self.lidar.readings(self.readings_kind, &mut self.readings);
        // Progress is measured to the aim the step was taken towards (the target without a
        // guide); only the target itself is reached.
        let d_now = self.aim_distance();
        let mut reached =
            !collided && self.goal_distance() <= self.cfg.episode.reach_distance as f64;
        let inp = RewardInput {
            d_goal_prev: self.d_prev,
            d_goal_now: d_now,
            reached,
            collided,
            readings_prev: &self.readings_prev,
            readings: &self.readings,
        };
        let terms = match self.cfg.reward {
            RewardConfig::Paper001 {
                progress_gain,
                reach_bonus,
                d_col,
                collision_reward,
                ..
            } => reward_001_terms(
                &inp,
                progress_gain as f64,
                reach_bonus as f64,
                d_col as f64,
                collision_reward as f64,
            ),
            RewardConfig::Paper000 {
                reach_reward,
                distance_gain,
                collision_reward,
            } => reward_000_terms(
                &inp,
                reach_reward as f64,
                distance_gain as f64,
                collision_reward as f64,
            ),
        };
        let reward = terms.total();
        self.last_terms = terms;
        self.steps += 1;
        self.stats.steps += 1;
        let end_on_reach = reached && self.cfg.episode.on_reach == OnReach::End;
        let timed_out = self.steps >= self.cfg.episode.max_steps;
        let time_limit_ends = timed_out && self.cfg.episode.time_limit == TimeLimit::Terminate;
        let mut terminated = collided || end_on_reach || time_limit_ends;
        let mut truncated = !terminated && timed_out;
        if reached {
            self.stats.targets_reached += 1;
        }
        if collided {
            self.stats.collisions += 1;
        }
        if reached && !end_on_reach {
            if self
                .new_target(self.cfg.episode.max_sampling_attempts)
                .is_err()
            {
                self.sampling_failures += 1;
            }
            // R_d's previous distance: the new target's (`reset`) or the old one's at the reach
            // (`carry`, so the next step pays back the new target's distance). A new episode
            // always restarts it (`reset()`).
            self.replan();
            self.d_prev = match self.cfg.reward {
                RewardConfig::Paper001 {
                    progress_across_targets: ProgressAcrossTargets::Carry,
                    ..
                } if self.guide.is_none() => d_now,
                _ => self.aim_distance(),
            };
        } else if self.guide.is_some() {
            // The aim moves on along the path: the next step's progress is measured to it.
            self.update_aim();
            self.d_prev = self.aim_distance();
        } else {
            self.d_prev = d_now;
        }
        self.write_obs(false);
        let mut reward = reward as f32;
        let mut nan_reset = false;
        if !(reward.is_finite() && self.pose.is_finite() && self.obs.iter().all(|v| v.is_finite()))
            || self
                .world
                .mover_states()
                .any(|s| s.iter().any(|v| !v.is_finite()))
        {
            // A physics NaN: end the episode as truncated (not terminal: nothing the policy did
            // caused it) with a zero reward and a finite final observation (non-finite entries
            // zeroed), so nothing non-finite reaches the learner; counted.
            nan_reset = true;
            truncated = true;
            terminated = false;
            collided = false;
            self.last_hit = None;
            reached = false;
            reward = 0.0;
            self.last_terms = RewardTerms::default();
            self.obs.iter_mut().for_each(|v| {
                if !v.is_finite() {
                    *v = 0.0
                }
            });
            self.stats.nan_resets += 1;
        }
        self.episode_return += reward as f64;
        self.done = terminated || truncated;
        Ok(StepInfo {
            reward,
            terminated,
            truncated,
            reached,
            collided,
            nan_reset,
        })
    }

    /// The last step's reward split into its terms (summing to its reward before the f32
    /// rounding; all zero after a physics NaN, whose reward is 0).
    pub fn last_reward_terms(&self) -> RewardTerms {
        self.last_terms
    }

    /// What the last step's collision hit: the boundary, a map cell or a fixed obstacle, or a
    /// mover (with where it was and how fast it closed in); none when the step did not collide.
    pub fn last_hit(&self) -> Option<Hit> {
        self.last_hit
    }

    /// The current observation: LiDAR part (see `LidarOutput`), goal part (see
    /// `GoalEncoding`), then the motion part `[env.observation]` asks for (none by default);
    /// `obs_dim()` values, SI units.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs.len()
    }

    /// Number of discrete actions.
    pub fn num_actions(&self) -> u32 {
        self.cfg.num_actions()
    }

    /// The resolved config.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Robot pose (m, rad).
    pub fn robot_pose(&self) -> RobotPose {
        self.pose
    }

    /// Current target (m).
    pub fn target(&self) -> [f64; 2] {
        self.target
    }

    /// Fixed obstacles of this episode (configured, then random).
    pub fn obstacles(&self) -> &[ObstacleView] {
        self.world.obstacles()
    }

    /// Movers at their current poses.
    pub fn movers(&self) -> Vec<ObstacleView> {
        self.world.movers()
    }

    /// The differential-drive robot's actual (linear m/s, angular rad/s) velocities (zeros for
    /// the other models, whose actions set the velocity outright).
    pub fn velocity(&self) -> (f64, f64) {
        self.vel
    }

    /// Which member of `world.set` this episode's world is (its file), if the env has a set.
    pub fn set_member(&self) -> Option<&std::path::Path> {
        self.set
            .as_ref()
            .and_then(|(s, k)| s.get(*k))
            .map(|m| m.file.as_path())
    }

    /// The world (boundary, raw queries).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Last scan's distances, one per ray (m).
    pub fn ranges(&self) -> &[f32] {
        self.lidar.ranges()
    }

    /// Ray angles, robot frame (rad).
    pub fn ray_angles(&self) -> &[f32] {
        self.lidar.angles()
    }

    /// World-frame end points of the last scan's rays.
    pub fn ray_endpoints(&self) -> Vec<[f32; 2]> {
        self.lidar.endpoints()
    }

    /// Steps in the current episode.
    pub fn episode_steps(&self) -> u32 {
        self.steps
    }

    /// Sum of rewards in the current episode.
    pub fn episode_return(&self) -> f64 {
        self.episode_return
    }

    /// True after a terminal or truncated step, until `reset`.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Lifetime counters.
    pub fn stats(&self) -> EnvStats {
        EnvStats {
            sampling_failures: self.sampling_failures + self.world.placement_failures(),
            ..self.stats
        }
    }

    /// Puts the robot at `pose` without touching the world or target (scripted tests, renderers).
    /// The observation is recomputed; the reward's "previous" values restart from here.
    pub fn set_robot_pose(&mut self, pose: RobotPose) {
        self.pose = pose;
        self.lidar.scan(&self.world, &self.pose);
        self.lidar.readings(self.readings_kind, &mut self.readings);
        self.readings_prev.clone_from(&self.readings);
        // A teleport leaves the path to the target behind: plan again from the new pose.
        self.replan();
        self.d_prev = self.aim_distance();
        self.write_obs(true);
    }

    /// Sets the target (scripted tests, evaluation replays); with a guide, plans the path to it
    /// from where the robot is; recomputes the observation.
    pub fn set_target(&mut self, target: [f64; 2]) {
        self.target = target;
        self.replan();
        self.d_prev = self.aim_distance();
        self.write_obs(false);
    }

    /// What the policy steers at now: [`Self::target`], or with `episode.guide_lookahead` the
    /// waypoint along the planned path to it.
    pub fn aim(&self) -> [f64; 2] {
        self.aim
    }
}

/// The error for a continuous command (v, w) given to a robot without continuous commands.
fn no_command_box(v: f64, w: f64) -> SimError {
    SimError::InvalidCommand {
        v,
        w,
        reason: "only a diff_drive robot takes continuous commands".into(),
    }
}
