//! The navigation worlds of both papers on rapier2d: config, envs, vectorised envs and the
//! LiDAR-spec study's evaluation protocol. Imports no IPC and no tch, so the launcher and tools
//! use it without the transport or libtorch.
//!
//! # API
//! - [`EnvConfig`] (serde/TOML, `deny_unknown_fields`): `world`, `robot`, `lidar`,
//!   `observation`, `reward`, `episode`. `Default` = the LiDAR-spec study's static training
//!   room, spec A1, its reward, unicycle, new target on reach, 500 steps.
//!   [`EnvConfig::from_toml_str`], [`EnvConfig::from_toml_files`] (layers e.g.
//!   `configs/worlds/x.toml` + `configs/lidar/A3.toml` with [`crate::config::layer`]),
//!   [`EnvConfig::validate`] (errors name key and value), [`LidarConfig::paper_spec`]`("B4")`.
//! - [`Env`]: `Env::new(&cfg, seed) -> Result<Env, SimError>`, `reset() -> &[f32]`,
//!   `step(action) -> Result<StepInfo, SimError>` (an out-of-range action is an error, not a
//!   panic or a silent clamp), `observation()`, accessors `robot_pose()`, `target()`,
//!   `obstacles()`, `movers()`, `ranges()`, `ray_angles()`, `ray_endpoints()`, `stats()`.
//! - [`VecEnv`]: `VecEnv::new(&cfg, k, root_seed)`, `step(&[u32])` filling the public flat
//!   buffers `obs`, `next_obs`, `rewards`, `terminated`, `truncated`, `reached`,
//!   `final_return`, `final_length`; auto-reset; `obs_dim()`, `num_actions()`.
//! - [`evaluate`]`(&cfg, &mut policy, &EvalOptions, seed) -> Result<EvalReport, SimError>`;
//!   [`evaluate_observed`] also shows the env to an observer after every step ([`EvalEvent`]).
//!
//! # Observation (raw SI units, no normalisation)
//! `[lidar part (m values)] ++ [goal part (2 values)] ++ [motion part]`:
//! - approach A (`output = "nearest"`): `(d_1, phi_1, ..., d_n, phi_n)`, distances m from the robot
//!   centre, angles rad in the robot frame (CCW positive, 0 = ahead), nearest first;
//! - approaches B/C (`"distances"`): one distance per listed angle, in list order;
//! - The point-pairs paper (`"points"`): `(x_1, y_1, ...)` robot-frame points, m; no return =
//!   max-range point;
//! - goal: the LiDAR-spec study's `(distance m, bearing rad in (-pi, pi])`, or the point-pairs
//!   paper's `p_robot - p_goal` (m);
//! - motion part, empty by default (`[env.observation]`, [`ObservationConfig`]): `history`
//!   blocks of m values (the current LiDAR part minus the one `k * history_stride` steps ago,
//!   or that earlier part itself), then the last command (2 values), then the velocity (2
//!   values). [`EnvConfig::motion_elements`] describes every element.
//!
//! # Defaults chosen here (neither paper states them)
//! Robot radius 0.15 m; LiDAR max range 3.5 m; start (= the evaluation "origin") at the world
//! centre with a random heading; targets uniform over the free space with 0.3 m clearance and at
//! least 1 m from the robot; bouncer speed 0.25 m/s; the point-pairs paper's robot holds each
//! action 0.05 s (0.1 m at 2 m/s) with 10 collision-check substeps. Each choice is argued at its
//! field.
//!
//! # Physics and collisions
//! The robot is not a rapier body: its motion is exact (arc / straight line) and it is tested for
//! overlap at every substep (5 per action for the unicycle: every 5 mm) with exact shape queries,
//! never with contact events. Static worlds never step rapier (queries only). Worlds with movers
//! step rapier once per action by default (`world.movers.physics_steps_per_action`) and check
//! the robot against mover poses interpolated within the step; see `World::robot_collides_moving`
//! and `docs/benchmarks.md` for why (2x throughput, same check after every physics step).
//!
//! # Determinism
//! All randomness comes from [`crate::seed::SplitMix64`], seeded per env by
//! [`crate::seed::derive_seed`]`(root, index)`. Rapier is deterministic for identical inputs
//! and per-episode content is inserted into a clone of a pristine template, so a seed and an
//! action sequence determine a bit-identical trajectory (tested by hash).

pub mod caster;
pub mod config;
pub mod env;
pub mod error;
pub mod eval;
pub mod generate;
pub mod guide;
pub(crate) mod lidar;
pub mod map;
pub mod plan;
pub(crate) mod reward;
pub(crate) mod robot;
pub mod scenario;
pub mod set;
pub mod vec_env;
pub mod world;

#[cfg(test)]
mod observation_tests;
#[cfg(test)]
mod tests;

pub use config::{
    motion_axis, paper001_room_obstacles, BouncersConfig, BoundaryConfig, EnvConfig, EpisodeConfig,
    Footprint, GoalEncoding, HistoryKind, LidarConfig, LidarOutput, MotionElement, MoversConfig,
    ObservationConfig, ObstacleConfig, ObstacleReadings, OnReach, PathMoverConfig,
    RandomObstaclesConfig, RewardConfig, RobotConfig, RobotModel, ShapeConfig, StartConfig,
    TimeLimit, WorldConfig,
};
pub use env::{Action, Env, EnvStats, StepInfo};
pub use error::SimError;
pub use eval::{
    evaluate, evaluate_observed, greedy_act, greedy_episodes, Attempt, AttemptEnd, EpisodesReport,
    EvalEvent, EvalOptions, EvalReport, MAX_GREEDY_EPISODE_STEPS,
};
pub use reward::RewardTerms;
pub use robot::RobotPose;
pub use vec_env::VecEnv;
pub use world::{Hit, ObstacleView};
