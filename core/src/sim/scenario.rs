//! Scenario evaluation: fixed tasks (a world, a start pose, a goal, a goal radius and a time
//! limit), each run by a controller (a policy, or the classical baseline here), scored as
//! navigation benchmarks score: success, collision and timeout rates with 95% intervals, time,
//! path length against the shortest footprint-feasible path, and SPL.
//!
//! A scenario file is TOML:
//!
//! ```toml
//! [[task]]
//! name = "office, door to door"      # optional
//! world = "worlds/office_map.toml"   # an env fragment file, relative to this file: its [world]
//! start = [-3.0, -2.0, 90.0]         # x m, y m, heading degrees
//! goal = [3.0, 2.0]                  # m
//! goal_radius = 0.3                  # m (default 0.3)
//! time_limit_s = 60.0                # s (default 60)
//! ```
//!
//! The classical baseline is **pure pursuit of the A\* path** (`sim::plan`): it knows the map
//! (the planner sees the whole world), so it is an upper-bound reference rather than a mapless
//! competitor. Its path keeps as much clearance beyond the robot's radius as the world leaves
//! room for (the first of 0.15, 0.10, 0.06 and 0.03 m that has a path, else none), and at every
//! action it aims at the point a look-ahead further along the path than the robot's nearest
//! point on it, and takes the action after which the robot heads most directly at it (the
//! unicycle's turn rate; the holonomic robot's direction). The look-ahead is 0.4 m in the open
//! and shrinks with the room around the robot (2.5 times its clearance beyond its radius, at
//! least 0.1 m): aiming 0.4 m ahead cuts a right-angle corner by about 0.12 m, more than a
//! cluttered world's gaps leave.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::config::world::prepare_world_layer;
use super::config::{EnvConfig, RobotModel, WorldConfig};
use super::plan::{clearance, FreeGrid, GridPath};
use super::{Action, Env, RobotPose, SimError};

/// Most tasks of one scenario file.
pub const MAX_TASKS: usize = 100_000;

/// One task as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// A label for reports (default: the task's index).
    #[serde(default)]
    pub name: Option<String>,
    /// An env fragment file whose `[world]` is the task's world, relative to the scenario file.
    pub world: String,
    /// Start: x m, y m, heading degrees.
    pub start: [f32; 3],
    /// Goal: x m, y m.
    pub goal: [f32; 2],
    /// The goal is reached within this distance of the robot's centre, m.
    #[serde(default = "default_goal_radius")]
    pub goal_radius: f32,
    /// Seconds before the task counts as timed out.
    #[serde(default = "default_time_limit")]
    pub time_limit_s: f32,
}

fn default_goal_radius() -> f32 {
    0.3
}
fn default_time_limit() -> f32 {
    60.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    task: Vec<Task>,
}

/// A task ready to run: its env config (the run's, with the task's world) and the shortest
/// feasible path from its start to its goal.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Index in the file.
    pub index: usize,
    /// The task as written.
    pub task: Task,
    /// The world file, resolved.
    pub world_file: PathBuf,
    /// The env to run it in.
    pub env: EnvConfig,
    /// The shortest footprint-feasible path (5 cm configuration-space grid).
    pub shortest: GridPath,
    /// The path the baseline follows: planned for the robot's radius plus the largest of
    /// [`PURSUIT_MARGINS_M`] that leaves a path (else the shortest), so that the corners a
    /// pursuit cuts are clear.
    pub pursuit: GridPath,
}

/// Extra clearance of the baseline's path, m (a pursuit 0.4 m ahead cuts a right-angle corner by
/// about 0.12 m): the largest of these that leaves a path is planned for.
pub const PURSUIT_MARGINS_M: [f64; 4] = [0.15, 0.10, 0.06, 0.03];

/// Why a scenario file cannot be run. Every message names the file, and the task by index.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read or parsed.
    #[error("scenarios {}: {reason}", file.display())]
    File {
        /// The scenario file.
        file: PathBuf,
        /// What went wrong (the parser names the key).
        reason: String,
    },
    /// One task is invalid.
    #[error("scenarios {}: task {index} ({key}): {reason}", file.display())]
    Task {
        /// The scenario file.
        file: PathBuf,
        /// The task's index.
        index: usize,
        /// The offending key.
        key: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// Reads `file` and prepares every task over `base` (the run's env config: its robot, LiDAR and
/// observation; the task's world replaces its world).
pub fn load(file: &Path, base: &EnvConfig) -> Result<Vec<Loaded>, ScenarioError> {
    let bad_file = |reason: String| ScenarioError::File {
        file: file.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(file).map_err(|e| bad_file(e.to_string()))?;
    let parsed: ScenarioFile = toml::from_str(&text).map_err(|e| bad_file(e.to_string()))?;
    if parsed.task.is_empty() || parsed.task.len() > MAX_TASKS {
        return Err(bad_file(format!(
            "{} tasks: must be 1..={MAX_TASKS} ([[task]] tables)",
            parsed.task.len()
        )));
    }
    let dir = file.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for (index, task) in parsed.task.into_iter().enumerate() {
        let bad = |key: &'static str, reason: String| ScenarioError::Task {
            file: file.to_path_buf(),
            index,
            key,
            reason,
        };
        if !(task.goal_radius.is_finite() && task.goal_radius > 0.0 && task.goal_radius <= 10.0) {
            return Err(bad(
                "goal_radius",
                format!("{}: must be in (0, 10] m", task.goal_radius),
            ));
        }
        if !(task.time_limit_s.is_finite()
            && task.time_limit_s > 0.0
            && task.time_limit_s <= 3600.0)
        {
            return Err(bad(
                "time_limit_s",
                format!("{}: must be in (0, 3600] s", task.time_limit_s),
            ));
        }
        if task.start.iter().chain(&task.goal).any(|v| !v.is_finite()) {
            return Err(bad("start", "start and goal must be finite".into()));
        }
        let world_file = dir.join(&task.world);
        let world = read_world(&world_file).map_err(|r| bad("world", r))?;
        let mut env = base.clone();
        env.world = WorldConfig {
            random_obstacles: base.world.random_obstacles.clone(),
            movers: base.world.movers.clone(),
            ..world
        };
        env.robot.start = super::StartConfig::Fixed {
            x: task.start[0],
            y: task.start[1],
            heading_deg: Some(task.start[2]),
        };
        env.episode.reach_distance = task.goal_radius;
        // A task has its own goal: the training's short-trip rule would only constrain the
        // throwaway first target `Env::new` draws, and could fail to place it.
        env.episode.target_max_distance = None;
        // A task's unguided agent is mapless; its guided one is `run_guided`'s (along the
        // baseline's path), so a policy trained with a guide is scored both ways.
        env.episode.guide_lookahead = None;
        let e = Env::new(&env, 0).map_err(|e| bad("start", e.to_string()))?;
        let radius = env.robot.radius as f64;
        let goal = [task.goal[0] as f64, task.goal[1] as f64];
        if !e.world().is_clear(goal[0], goal[1], radius) {
            return Err(bad(
                "goal",
                format!("{goal:?}: the robot does not fit there"),
            ));
        }
        let grid = FreeGrid::of(e.world(), radius, 0.05)
            .ok_or_else(|| bad("world", "too large to plan on a 5 cm grid".into()))?;
        let start = [task.start[0] as f64, task.start[1] as f64];
        let shortest = grid.shortest_path(start, goal).ok_or_else(|| {
            bad(
                "goal",
                format!("no path for the robot from {start:?} to {goal:?}"),
            )
        })?;
        let pursuit = PURSUIT_MARGINS_M
            .iter()
            .find_map(|m| {
                FreeGrid::of(e.world(), radius + m, 0.05).and_then(|g| g.shortest_path(start, goal))
            })
            .unwrap_or_else(|| shortest.clone());
        out.push(Loaded {
            index,
            task,
            world_file,
            env,
            shortest,
            pursuit,
        });
    }
    Ok(out)
}

/// The `[world]` of an env fragment file (map and set paths resolved from its folder).
fn read_world(path: &Path) -> Result<WorldConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = match table.remove("world") {
        Some(toml::Value::Table(w)) => w,
        _ => return Err(format!("{}: no [world] table", path.display())),
    };
    prepare_world_layer(&mut w, path.parent());
    if w.contains_key("set") {
        return Err(format!(
            "{}: a task's world is one world, not a set",
            path.display()
        ));
    }
    toml::Value::Table(w)
        .try_into()
        .map_err(|e: toml::de::Error| format!("{}: {}", path.display(), e.message()))
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Within the goal radius.
    Reached,
    /// Touched an obstacle, a mover or the boundary.
    Collided,
    /// The time limit passed (or the physics gave a non-finite state).
    TimedOut,
}

/// One episode of one task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// The task's index in the file.
    pub task: usize,
    /// The task's name (or its index).
    pub name: String,
    /// Which controller drove ("policy", "pure_pursuit" or "policy_guided").
    pub agent: String,
    /// Repeat number (0-based).
    pub repeat: u32,
    /// How it ended.
    pub outcome: Outcome,
    /// Time until the end, s.
    pub time_s: f64,
    /// Distance the robot travelled, m.
    pub path_length: f64,
    /// The shortest footprint-feasible path's length, m.
    pub shortest_path_length: f64,
}

/// Runs one task once: `controller` picks an action from the env at every step.
pub fn run(
    t: &Loaded,
    agent: &str,
    repeat: u32,
    seed: u64,
    controller: &mut dyn FnMut(&Env) -> Action,
) -> Result<Episode, SimError> {
    run_with(t, agent, repeat, seed, None, controller)
}

/// Runs one task once with the robot's target moved, before every action, to the waypoint
/// `lookahead_m` metres along the task's planned path (the baseline's, [`Loaded::pursuit`])
/// beyond the robot's nearest point on it; the task's goal once the path ends sooner. This is
/// the usual split of a navigation stack: a global planner that knows the map, and a local
/// planner (here the policy, with its own observation and no map, the waypoint as its target)
/// that drives to it. Only the task's goal counts as reached; reaching a waypoint does not end
/// the episode. The look-ahead must be longer than the task's goal radius (a shorter one puts
/// every waypoint within reach) and at most [`MAX_GUIDE_LOOKAHEAD_M`].
pub fn run_guided(
    t: &Loaded,
    agent: &str,
    repeat: u32,
    seed: u64,
    lookahead_m: f64,
    controller: &mut dyn FnMut(&Env) -> Action,
) -> Result<Episode, SimError> {
    check_lookahead(lookahead_m, t.task.goal_radius)?;
    run_with(t, agent, repeat, seed, Some(lookahead_m), controller)
}

/// `run_guided`'s look-ahead rule: finite, longer than the goal radius, at most
/// [`MAX_GUIDE_LOOKAHEAD_M`].
pub fn check_lookahead(lookahead_m: f64, goal_radius: f32) -> Result<(), SimError> {
    let r = f64::from(goal_radius);
    if lookahead_m.is_finite() && lookahead_m > r && lookahead_m <= MAX_GUIDE_LOOKAHEAD_M {
        return Ok(());
    }
    Err(crate::config::InvalidValue::new(
        "guide look-ahead",
        format!("{lookahead_m} m"),
        format!(
            "must be longer than the goal radius ({r} m) and at most {MAX_GUIDE_LOOKAHEAD_M} m"
        ),
    )
    .into())
}

use super::guide::waypoint;
/// The longest waypoint look-ahead `run_guided` takes, m (the training guide's).
pub use super::guide::MAX_GUIDE_LOOKAHEAD_M;

fn run_with(
    t: &Loaded,
    agent: &str,
    repeat: u32,
    seed: u64,
    guide: Option<f64>,
    controller: &mut dyn FnMut(&Env) -> Action,
) -> Result<Episode, SimError> {
    let mut env_cfg = t.env.clone();
    if guide.is_some() {
        // A reached waypoint must not end the episode (the point-pairs worlds end on a reach).
        // With a look-ahead longer than the goal radius this takes a bend sharp enough to bring
        // the waypoint within reach, so it is a guard rather than the rule.
        env_cfg.episode.on_reach = super::config::OnReach::NewTarget;
    }
    let steps = (t.task.time_limit_s / env_cfg.robot.action_dt)
        .ceil()
        .max(1.0) as u32;
    env_cfg.episode.max_steps = steps.saturating_add(1);
    let mut env = Env::new(&env_cfg, seed)?;
    env.set_robot_pose(RobotPose {
        x: t.task.start[0] as f64,
        y: t.task.start[1] as f64,
        theta: (t.task.start[2] as f64).to_radians(),
    });
    let goal = [t.task.goal[0] as f64, t.task.goal[1] as f64];
    env.set_target(goal);
    let r = t.task.goal_radius as f64;
    let (mut travelled, mut outcome, mut taken) = (0.0, Outcome::TimedOut, 0);
    for step in 1..=steps {
        let before = env.robot_pose();
        if let Some(ahead) = guide {
            env.set_target(waypoint(&t.pursuit.points, [before.x, before.y], ahead));
        }
        let action = controller(&env);
        let info = env.act(action)?;
        let p = env.robot_pose();
        travelled += (p.x - before.x).hypot(p.y - before.y);
        taken = step;
        if info.collided {
            outcome = Outcome::Collided;
            break;
        }
        if (info.reached && guide.is_none()) || (p.x - goal[0]).hypot(p.y - goal[1]) <= r {
            outcome = Outcome::Reached;
            break;
        }
        if info.terminated || info.truncated {
            break;
        }
    }
    Ok(Episode {
        task: t.index,
        name: t.task.name.clone().unwrap_or_else(|| t.index.to_string()),
        agent: agent.to_string(),
        repeat,
        outcome,
        time_s: taken as f64 * env_cfg.robot.action_dt as f64,
        path_length: travelled,
        shortest_path_length: t.shortest.length,
    })
}

/// Pure pursuit of `path` (see the module's doc): the action for `env`'s robot now.
pub fn pure_pursuit(env: &Env, path: &GridPath) -> u32 {
    let p = env.robot_pose();
    let cfg = env.config();
    let room = clearance(env.world(), p.x, p.y, LOOKAHEAD_M) - cfg.robot.radius as f64;
    let ahead = (LOOKAHEAD_ROOM_FACTOR * room).clamp(MIN_LOOKAHEAD_M, LOOKAHEAD_M);
    let target = waypoint(&path.points, [p.x, p.y], ahead);
    let dt = cfg.robot.action_dt as f64;
    match &cfg.robot.model {
        // The turn rate after whose action the robot heads most directly at the look-ahead
        // point (the pursuit arc, quantised to the robot's discrete turn rates: rounding the
        // arc's curvature to the nearest rate would drive straight on gentle curves for ever).
        RobotModel::Unicycle {
            speed,
            angular_speeds,
        } => {
            let v = *speed as f64;
            let err = |w: f64| {
                let th = p.theta + w * dt;
                let mid = p.theta + 0.5 * w * dt;
                let (x, y) = (p.x + v * dt * mid.cos(), p.y + v * dt * mid.sin());
                let a = (target[1] - y).atan2(target[0] - x) - th;
                (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            };
            (0..angular_speeds.len())
                .min_by(|&a, &b| {
                    err(angular_speeds[a] as f64)
                        .abs()
                        .total_cmp(&err(angular_speeds[b] as f64).abs())
                })
                .unwrap_or(0) as u32
        }
        // The command after which the robot heads most directly at the look-ahead point,
        // from its current velocities; among equally good ones the fastest.
        RobotModel::DiffDrive {
            linear,
            angular,
            max_linear_accel,
            max_angular_accel,
            ..
        } => {
            let (v0, w0) = env.velocity();
            let score = |a: usize| {
                let (cv, cw) = (
                    linear[a / angular.len()] as f64,
                    angular[a % angular.len()] as f64,
                );
                let dv = *max_linear_accel as f64 * dt;
                let dw = *max_angular_accel as f64 * dt;
                let v = v0 + (cv - v0).clamp(-dv, dv);
                let w = w0 + (cw - w0).clamp(-dw, dw);
                let th = p.theta + w * dt;
                let mid = p.theta + 0.5 * w * dt;
                let (x, y) = (p.x + v * dt * mid.cos(), p.y + v * dt * mid.sin());
                let e = (target[1] - y).atan2(target[0] - x) - th;
                let e = (e + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                // Heading error first; far off course, slow down to turn.
                let slow = if e.abs() > std::f64::consts::FRAC_PI_3 {
                    v
                } else {
                    -v
                };
                (e.abs() * 100.0).round() + 1e-3 * slow
            };
            (0..linear.len() * angular.len())
                .min_by(|&a, &b| score(a).total_cmp(&score(b)))
                .unwrap_or(0) as u32
        }
        // Up, down, left, right: the one most along the look-ahead direction.
        RobotModel::Holonomic { .. } => {
            let (dx, dy) = (target[0] - p.x, target[1] - p.y);
            [(0.0, 1.0), (0.0, -1.0), (-1.0, 0.0), (1.0, 0.0)]
                .iter()
                .enumerate()
                .max_by(|a, b| (a.1 .0 * dx + a.1 .1 * dy).total_cmp(&(b.1 .0 * dx + b.1 .1 * dy)))
                .map_or(0, |(i, _)| i as u32)
        }
    }
}

/// How far ahead along the path the baseline aims in the open, m.
const LOOKAHEAD_M: f64 = 0.4;
/// The shortest look-ahead, m (four unicycle steps at 0.5 m/s and 0.05 s).
const MIN_LOOKAHEAD_M: f64 = 0.1;
/// The look-ahead per metre of clearance beyond the robot's radius: a corner is cut by about
/// 0.3 times the look-ahead, so this keeps the cut inside the room there is.
const LOOKAHEAD_ROOM_FACTOR: f64 = 2.5;

/// A rate with its Wilson 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// k / n.
    pub rate: f64,
    /// Lower end of the 95% interval.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

/// The Wilson score interval of k successes in n trials, 95%.
pub fn wilson(k: usize, n: usize) -> Rate {
    if n == 0 {
        return Rate {
            rate: 0.0,
            low: 0.0,
            high: 1.0,
        };
    }
    let (k, n, z) = (k as f64, n as f64, 1.959_964);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / d;
    Rate {
        rate: p,
        low: (c - h).max(0.0),
        high: (c + h).min(1.0),
    }
}

/// One agent's results over every episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Which controller.
    pub agent: String,
    /// Episodes.
    pub episodes: usize,
    /// Reached.
    pub success: Rate,
    /// Collided.
    pub collision: Rate,
    /// Timed out.
    pub timeout: Rate,
    /// Mean time of the successful episodes, s (null without any).
    pub mean_success_time_s: Option<f64>,
    /// Success weighted by path length (Anderson et al. 2018): mean of S_i l_i / max(p_i, l_i).
    pub spl: f64,
}

/// The summary of `episodes` of `agent`.
pub fn summarize(agent: &str, episodes: &[Episode]) -> Summary {
    let mine: Vec<&Episode> = episodes.iter().filter(|e| e.agent == agent).collect();
    let n = mine.len();
    let count = |o: Outcome| mine.iter().filter(|e| e.outcome == o).count();
    let ok: Vec<&&Episode> = mine
        .iter()
        .filter(|e| e.outcome == Outcome::Reached)
        .collect();
    let spl = if n == 0 {
        0.0
    } else {
        ok.iter()
            .map(|e| e.shortest_path_length / e.path_length.max(e.shortest_path_length).max(1e-9))
            // From +0.0: an empty float `sum` is -0.0, which prints as "-0.000".
            .fold(0.0, |a, b| a + b)
            / n as f64
    };
    Summary {
        agent: agent.to_string(),
        episodes: n,
        success: wilson(ok.len(), n),
        collision: wilson(count(Outcome::Collided), n),
        timeout: wilson(count(Outcome::TimedOut), n),
        mean_success_time_s: (!ok.is_empty())
            .then(|| ok.iter().map(|e| e.time_s).sum::<f64>() / ok.len() as f64),
        spl,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("navfleet-scen-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const ROOM: &str = "[world]\nboundary = { kind = \"rect\", width = 6.0, height = 4.0 }\nobstacles = [ { x = 0.0, y = -0.5, shape = { kind = \"rect\", half_width = 0.1, half_height = 1.5 } } ]\n";

    /// One task from the left of [`ROOM`]'s wall to its right.
    const ACROSS: &str =
        "[[task]]\nworld = \"room.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\n";

    /// Writes [`ROOM`] and the scenario file `tasks` into a fresh directory and loads it over
    /// `base`; returns the directory (for the test to remove) and the tasks.
    fn room_tasks(tag: &str, tasks: &str, base: &EnvConfig) -> (PathBuf, Vec<Loaded>) {
        let d = tmp(tag);
        std::fs::write(d.join("room.toml"), ROOM).unwrap();
        std::fs::write(d.join("s.toml"), tasks).unwrap();
        let loaded = load(&d.join("s.toml"), base).unwrap();
        (d, loaded)
    }

    #[test]
    fn wilson_intervals_are_the_textbook_ones() {
        let r = wilson(8, 10);
        assert!(
            (r.low - 0.4902).abs() < 1e-3 && (r.high - 0.9433).abs() < 1e-3,
            "{r:?}"
        );
        let r = wilson(0, 20);
        assert_eq!(r.low, 0.0);
        assert!((r.high - 0.1611).abs() < 1e-3, "{r:?}");
    }

    /// A gap 6 cm wider than the robot, reached and left by right-angle turns: a pursuit that
    /// aims 0.4 m ahead cuts those corners into the wall; the baseline must not.
    #[test]
    fn the_baseline_threads_a_gap_barely_wider_than_the_robot() {
        let d = tmp("gap");
        std::fs::write(
            d.join("gap.toml"),
            "[world]\nboundary = { kind = \"rect\", width = 6.0, height = 4.0 }\nobstacles = [ { x = 0.0, y = -0.18, shape = { kind = \"rect\", half_width = 0.1, half_height = 1.82 } } ]\n",
        )
        .unwrap();
        std::fs::write(
            d.join("s.toml"),
            "[[task]]\nworld = \"gap.toml\"\nstart = [-1.0, 0.0, 90.0]\ngoal = [1.0, 0.0]\n",
        )
        .unwrap();
        let tasks = load(&d.join("s.toml"), &EnvConfig::default()).unwrap();
        let path = tasks[0].pursuit.clone();
        let e = run(&tasks[0], "pure_pursuit", 0, 1, &mut |e| {
            pure_pursuit(e, &path).into()
        })
        .unwrap();
        assert_eq!(e.outcome, Outcome::Reached, "{e:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_baseline_reaches_around_a_wall_and_the_scores_add_up() {
        let short = "[[task]]\nname = \"short\"\nworld = \"room.toml\"\nstart = [-2.0, 1.0, 90.0]\ngoal = [-2.0, -1.0]\ntime_limit_s = 1.0\n";
        let (d, tasks) = room_tasks(
            "pursuit",
            &format!("{ACROSS}\n{short}"),
            &EnvConfig::default(),
        );
        assert_eq!(tasks.len(), 2);
        // Around the wall's top: longer than the straight 4 m.
        assert!(
            tasks[0].shortest.length > 4.5,
            "{}",
            tasks[0].shortest.length
        );
        let mut eps = Vec::new();
        for t in &tasks {
            let path = t.pursuit.clone();
            eps.push(
                run(t, "pure_pursuit", 0, 1, &mut |e| {
                    pure_pursuit(e, &path).into()
                })
                .unwrap(),
            );
        }
        assert_eq!(eps[0].outcome, Outcome::Reached, "{:?}", eps[0]);
        // It stops within the goal radius (0.3 m), so it can be that much shorter than the
        // shortest path to the goal itself, never more.
        assert!(
            eps[0].path_length >= eps[0].shortest_path_length - 0.35,
            "{:?}",
            eps[0]
        );
        // 1 s at 0.5 m/s cannot cover 2 m.
        assert_eq!(eps[1].outcome, Outcome::TimedOut, "{:?}", eps[1]);
        assert_eq!(eps[1].name, "short");
        let s = summarize("pure_pursuit", &eps);
        assert_eq!(s.episodes, 2);
        assert_eq!(s.success.rate, 0.5);
        assert_eq!(s.timeout.rate, 0.5);
        let spl =
            0.5 * eps[0].shortest_path_length / eps[0].path_length.max(eps[0].shortest_path_length);
        assert!((s.spl - spl).abs() < 1e-12);
        // A controller that drives straight into the wall collides.
        let e = run(&tasks[0], "policy", 0, 1, &mut |_| 2.into()).unwrap();
        assert_eq!(e.outcome, Outcome::Collided, "{e:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// The unicycle action that turns the robot most directly at the env's target: a local
    /// planner that sees no obstacle at all.
    fn head_at_target(e: &Env) -> Action {
        let p = e.robot_pose();
        let t = e.target();
        let RobotModel::Unicycle { angular_speeds, .. } = &e.config().robot.model else {
            unreachable!("the tests' robot is the default unicycle")
        };
        let want = crate::sim::robot::wrap_angle((t[1] - p.y).atan2(t[0] - p.x) - p.theta);
        let dt = e.config().robot.action_dt as f64;
        let best = (0..angular_speeds.len())
            .min_by(|&a, &b| {
                let err = |i: usize| (want - angular_speeds[i] as f64 * dt).abs();
                err(a).total_cmp(&err(b))
            })
            .unwrap();
        (best as u32).into()
    }

    /// Guided along the A* path, a controller that only heads at its target gets round the
    /// wall it drives straight into when its target is the goal; a waypoint it passes is not
    /// the goal, and the path it drove is scored against the task's shortest path as before.
    #[test]
    fn a_guided_controller_reaches_the_goal_round_the_wall_it_hits_unguided() {
        // Trained with a guide of its own or not, a task's unguided agent is mapless.
        let mut base = EnvConfig::default();
        base.episode.guide_lookahead = Some(0.5);
        let (d, tasks) = room_tasks("guided", ACROSS, &base);
        assert_eq!(tasks[0].env.episode.guide_lookahead, None);
        let plain = run(&tasks[0], "policy", 0, 1, &mut head_at_target).unwrap();
        assert_eq!(plain.outcome, Outcome::Collided, "{plain:?}");
        let mut targets = Vec::new();
        let guided = run_guided(&tasks[0], "policy_guided", 0, 1, 0.5, &mut |e| {
            targets.push(e.target());
            head_at_target(e)
        })
        .unwrap();
        assert_eq!(guided.outcome, Outcome::Reached, "{guided:?}");
        assert_eq!(guided.agent, "policy_guided");
        assert!(
            guided.path_length >= guided.shortest_path_length - 0.35,
            "{guided:?}"
        );
        // The first waypoint is 0.5 m along the path (so at most that far in a straight line,
        // less where the grid path bends), not the goal 4 m away; the last, the goal.
        let first = targets[0];
        let d0 = (first[0] + 2.0).hypot(first[1]);
        assert!((0.3..=0.501).contains(&d0), "{first:?} at {d0} m");
        assert_eq!(*targets.last().unwrap(), [2.0, 0.0]);
        // A look-ahead within the goal radius (0.3 m) would put every waypoint within reach;
        // it is refused, as are one past the largest and a NaN, each naming the rule.
        for bad in [0.3, 0.1, -1.0, MAX_GUIDE_LOOKAHEAD_M + 0.1, f64::NAN] {
            let e = run_guided(&tasks[0], "policy_guided", 0, 1, bad, &mut head_at_target)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("guide look-ahead") && e.contains("goal radius"),
                "{bad}: {e}"
            );
        }
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_baseline_drives_a_differential_drive_robot_around_the_wall_too() {
        let mut base = EnvConfig::default();
        base.robot.model = toml::from_str("kind = \"diff_drive\"").unwrap();
        let (d, tasks) = room_tasks("diff", ACROSS, &base);
        let path = tasks[0].pursuit.clone();
        let e = run(&tasks[0], "pure_pursuit", 0, 1, &mut |e| {
            pure_pursuit(e, &path).into()
        })
        .unwrap();
        assert_eq!(e.outcome, Outcome::Reached, "{e:?}");
        // Up to 1 m/s: faster than the unicycle's 0.5 m/s over the same path.
        assert!(e.time_s < e.shortest_path_length / 0.5, "{e:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_tasks_are_errors_naming_the_file_the_task_and_the_key() {
        let d = tmp("bad");
        std::fs::write(d.join("room.toml"), ROOM).unwrap();
        let f = d.join("s.toml");
        for (body, expect) in [
            ("[[task]]\nworld = \"room.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\ngoal_radius = 0.0\n", "task 0 (goal_radius)"),
            ("[[task]]\nworld = \"room.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\ntime_limit_s = -1.0\n", "task 0 (time_limit_s)"),
            ("[[task]]\nworld = \"nope.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\n", "task 0 (world)"),
            ("[[task]]\nworld = \"room.toml\"\nstart = [0.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\n", "task 0 (start)"),
            ("[[task]]\nworld = \"room.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [0.0, -1.0]\n", "task 0 (goal)"),
            ("[[task]]\nworld = \"room.toml\"\nstart = [-2.0, 0.0, 0.0]\ngoal = [2.0, 0.0]\nspeed = 3\n", "unknown field `speed`"),
            ("", "missing field `task`"),
        ] {
            std::fs::write(&f, body).unwrap();
            let e = load(&f, &EnvConfig::default()).unwrap_err().to_string();
            assert!(e.contains("s.toml") && e.contains(expect), "{expect}: {e}");
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
