//! `[env.world]`: the arena: boundary, fixed and random obstacles, moving obstacles.

use serde::{Deserialize, Serialize};

use super::presets::paper001_room_obstacles;

/// The arena. Every world of both papers is one of these (see `configs/worlds/`).
/// Most obstacles of `world.obstacles` and of `world.random_obstacles.count`: 10,000 colliders
/// already make every LiDAR cast and every reset's placement slow, and a random placement of more
/// rarely succeeds in a room of at most 1000 m.
pub const MAX_OBSTACLES: usize = 10_000;

/// Most bouncers (`world.movers.bouncers.count`) and most path movers (`world.movers.paths`):
/// every mover is a rapier body stepped and swept against the robot at every substep.
pub const MAX_MOVERS: usize = 256;

/// Most waypoints of one path mover: 10,000 points is a finer polyline than any room needs.
pub const MAX_WAYPOINTS: usize = 10_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "WorldToml")]
pub struct WorldConfig {
    /// An occupancy-grid map (`FILE.yaml`, the format of 2D navigation stacks: `sim::map`)
    /// whose blocked cells are static obstacles; unknown cells and everything outside the image
    /// count as blocked. A relative path written in a config file is taken from that file's
    /// folder (as the YAML names its image), one given with `--set` from the working directory;
    /// the resolved config holds it absolute. Default: none. A config file that names a map
    /// and no `boundary` or `obstacles` gets none of them (the map's edge bounds the world).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub map: Option<String>,
    /// A folder of world files (`launcher worlds generate` writes them); each episode draws one
    /// of them uniformly, whose `map`, `boundary` and `obstacles` replace this table's (this
    /// table's `random_obstacles` and `movers` apply in every one; see `sim::set`). A relative
    /// path is resolved as `map`'s. Default: none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub set: Option<String>,
    /// Outer boundary (walls). Default: 7 x 7 m rectangle (LiDAR-spec study §2.1); with a map,
    /// `none`.
    pub boundary: BoundaryConfig,
    /// Fixed obstacles, in the world frame. Default: this project's rendering of the LiDAR-spec
    /// study's Fig. 1 (7 circles of 0.3 m diameter, 5 squares of 0.3 m edge); with a map, none.
    /// Write `obstacles = []` for none. At most [`MAX_OBSTACLES`].
    pub obstacles: Vec<ObstacleConfig>,
    /// Obstacles regenerated at random every episode (the point-pairs paper's world, §3). Default:
    /// none.
    pub random_obstacles: Option<RandomObstaclesConfig>,
    /// Obstacles that move on their own (LiDAR-spec study §3.3 dynamic world). Default: none.
    pub movers: MoversConfig,
}

/// Prepares the `[world]` table of one config layer before it is laid over the others: a map
/// path relative to `dir` (the layer file's folder, as a map YAML names its image) becomes
/// absolute (a set's folder too), and a layer that names a map or a set but no `boundary` or
/// `obstacles` sets them to none,
/// so that the layers below (the default room) do not leave their walls and obstacles on the
/// map.
pub fn prepare_world_layer(world: &mut toml::Table, dir: Option<&std::path::Path>) {
    let mut named = false;
    for key in ["map", "set"] {
        let Some(toml::Value::String(path)) = world.get(key) else {
            continue;
        };
        named = true;
        if let Some(d) = dir.filter(|_| std::path::Path::new(path).is_relative()) {
            let joined = d.join(path);
            let abs = std::fs::canonicalize(&joined)
                .or_else(|_| std::path::absolute(&joined))
                .unwrap_or(joined);
            world.insert(key.into(), abs.display().to_string().into());
        }
    }
    if !named {
        return;
    }
    if !world.contains_key("boundary") {
        let mut none = toml::Table::new();
        none.insert("kind".into(), "none".into());
        world.insert("boundary".into(), none.into());
    }
    if !world.contains_key("obstacles") {
        world.insert("obstacles".into(), toml::Value::Array(Vec::new()));
    }
}

/// `[env.world]` as written: the defaults of `boundary` and `obstacles` depend on `map`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct WorldToml {
    map: Option<String>,
    set: Option<String>,
    boundary: Option<BoundaryConfig>,
    obstacles: Option<Vec<ObstacleConfig>>,
    random_obstacles: Option<RandomObstaclesConfig>,
    movers: MoversConfig,
}

impl From<WorldToml> for WorldConfig {
    fn from(w: WorldToml) -> Self {
        let with_map = w.map.is_some() || w.set.is_some();
        Self {
            boundary: w.boundary.unwrap_or(if with_map {
                BoundaryConfig::None
            } else {
                BoundaryConfig::default()
            }),
            obstacles: w.obstacles.unwrap_or_else(|| {
                if with_map {
                    Vec::new()
                } else {
                    paper001_room_obstacles()
                }
            }),
            map: w.map,
            set: w.set,
            random_obstacles: w.random_obstacles,
            movers: w.movers,
        }
    }
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            map: None,
            set: None,
            boundary: BoundaryConfig::default(),
            obstacles: paper001_room_obstacles(),
            random_obstacles: None,
            movers: MoversConfig::default(),
        }
    }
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
    /// Circle (LiDAR-spec study §3.3, Fig. 10), built as a closed rapier polyline of `segments`
    /// chords.
    Circle {
        /// Inner radius, m.
        radius: f32,
        /// Number of polyline segments (default 256: the chord sagitta at r = 3.5 m is 0.26 mm,
        /// below f32 ray precision at that range).
        #[serde(default = "default_circle_segments")]
        segments: u32,
    },
    /// No boundary of its own: the map's edge (`world.map`, which this requires) bounds the
    /// world.
    None,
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
            // The map holds the world in: its own overlap test covers its edge.
            BoundaryConfig::None => true,
        }
    }
}

/// An obstacle shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeConfig {
    /// A disc.
    Circle {
        /// Radius, m (LiDAR-spec study: 0.15 for the 0.3 m diameter obstacles).
        radius: f32,
    },
    /// A rectangle (a square when both half-extents are equal).
    Rect {
        /// Half-extent along the body's x, m (LiDAR-spec study: 0.15 for the 0.3 m squares).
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

/// The point-pairs paper's per-episode random obstacles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RandomObstaclesConfig {
    /// How many obstacles per episode, at most [`MAX_OBSTACLES`] (default 30).
    pub count: u32,
    /// Shapes to draw from uniformly (default one circle of radius 0.3 m, as in the point-pairs
    /// paper's authors' simulator, github EmanuelSamir/simple-2d-robot-lidar). Rotations are
    /// uniform.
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
    /// Movers on fixed closed paths, at most [`MAX_MOVERS`] (default none).
    pub paths: Vec<PathMoverConfig>,
    /// Rapier steps per action (default 1: dt = 50 ms; must divide `robot.substeps`). The robot
    /// is still checked at every substep, against mover poses interpolated within the step (see
    /// `World::robot_collides_moving`). One step per action is what lifts the dynamic worlds above
    /// 50k steps/s on one core (5 steps per action measured 35-41k: docs/benchmarks.md,
    /// "Simulation"); at 0.25 m/s a mover moves 12.5 mm per step, far below its 0.15 m radius.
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
    /// Number of bouncers, at most [`MAX_MOVERS`] (default 0).
    pub count: u32,
    /// Speed, m/s (default 0.25 = half the LiDAR-spec study's robot speed; the study gives no
    /// value).
    pub speed: f32,
    /// Shape (default a circle of radius 0.15 m, the size of the LiDAR-spec study's obstacles).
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
    /// Waypoints `[x, y]`, m, 2..=[`MAX_WAYPOINTS`]; the path is closed.
    pub waypoints: Vec<[f32; 2]>,
    /// Speed along the path, m/s.
    pub speed: f32,
    /// Where on the path each episode starts, as a fraction of its length (default 0).
    #[serde(default)]
    pub phase: f32,
}
