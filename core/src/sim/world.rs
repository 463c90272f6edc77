//! The rapier2d world of one env: boundary and obstacles as rapier colliders, movers as rapier
//! bodies, exact robot-overlap queries, and LiDAR ray casts (by default against the same shapes
//! mirrored as primitives in `sim::caster`, or through rapier's `QueryPipeline`).
//!
//! Design (the step costs behind it are in docs/benchmarks.md, "Simulation"):
//! - The robot is **not** a rapier body. Its pose is integrated exactly (`sim::robot`) and tested
//!   with `QueryPipeline::intersect_shape` (an exact ball-vs-shape test), never with contact
//!   events: rapier's speculative contacts make those fire before the shapes touch.
//! - Worlds without movers never call `PhysicsPipeline::step`: nothing in them moves, so the
//!   query BVH built once at construction stays valid. That is what makes the static room cheap.
//! - Worlds with movers step rapier `world.movers.physics_steps_per_action` times per action
//!   (default once), and query only after a step: poses set by hand are invisible to queries
//!   until the next step updates the BVH.
//! - Per-episode content (the point-pairs paper's random obstacles, movers) is inserted into a
//!   clone of a pristine template of the fixed world, then refreshed with
//!   `CollisionPipeline::step`, never with a `dt = 0` physics step, which the rapier version in
//!   use does not treat as a no-op. Cloning keeps episodes history-independent even with dynamic
//!   bodies (undoing an episode by hand would leave handle allocation and contact caches
//!   depending on earlier episodes), so a seed fully determines an episode.

use rapier2d::prelude::*;

use std::sync::Arc;

use super::caster::{Fan, Scene};
use super::config::{BoundaryConfig, Caster, Footprint, ShapeConfig, WorldConfig};
use super::map::OccupancyGrid;
use crate::seed::SplitMix64;

impl Phys {
    /// The scene query pipeline over the current colliders, restricted by `filter`.
    fn query_pipeline<'a>(&'a self, filter: QueryFilter<'a>) -> QueryPipeline<'a> {
        self.broad_phase.as_query_pipeline(
            self.narrow_phase.query_dispatcher(),
            &self.bodies,
            &self.colliders,
            filter,
        )
    }
}

/// Everything rapier needs for one world; all of it is `Clone`, so a pristine template can be
/// cloned at every reset.
#[derive(Clone)]
struct Phys {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    islands: IslandManager,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
}

impl Phys {
    fn new() -> Self {
        Self {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            islands: IslandManager::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
        }
    }
}

/// A shape and pose, for renderers, tests and evaluation plots.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObstacleView {
    /// Shape.
    pub shape: ShapeConfig,
    /// Centre x, m.
    pub x: f32,
    /// Centre y, m.
    pub y: f32,
    /// Rotation, rad.
    pub angle: f32,
    /// True for movers.
    pub moving: bool,
}

#[derive(Debug, Clone)]
enum MoverKind {
    /// Dynamic body; speed re-normalised after each step.
    Bouncer { speed: f32 },
    /// Kinematic position-based body on a closed polyline.
    Path {
        points: Vec<[f64; 2]>,
        /// Cumulative arc length at each point; last = total length (closing segment included).
        cumulative: Vec<f64>,
        speed: f64,
        s0: f64,
    },
}

#[derive(Clone)]
struct Mover {
    body: RigidBodyHandle,
    shape: ShapeConfig,
    collider_shape: SharedShape,
    kind: MoverKind,
    /// Centre before the last physics step (for interpolated overlap tests).
    prev: Vector,
}

/// What a collision hit (for evaluation reports): something fixed (the boundary, a map cell or
/// a fixed obstacle), or a mover.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Hit {
    /// The boundary, a map cell or a fixed obstacle.
    Fixed,
    /// A moving obstacle.
    Mover {
        /// Direction of the mover's centre from the robot's, relative to the robot's heading,
        /// degrees in [-180, 180) (0 dead ahead, positive to the left): outside the LiDAR's
        /// field of view, the robot could not have seen it coming.
        bearing_deg: f32,
        /// The mover's velocity component towards the robot, m/s: positive when it closed in
        /// on the robot, zero or negative when the robot drove into it.
        closing_speed: f32,
    },
}

/// One world. Created by `Env`; public for benchmarks and tests that need raw queries.
pub struct World {
    cfg: WorldConfig,
    phys: Phys,
    /// Pristine fixed world, present when episodes insert content (random obstacles, movers).
    template: Option<Phys>,
    pipeline: PhysicsPipeline,
    collision_pipeline: CollisionPipeline,
    params: IntegrationParameters,
    /// Fixed obstacles of this episode (configured + random), for accessors.
    obstacles: Vec<ObstacleView>,
    n_config_obstacles: usize,
    movers: Vec<Mover>,
    /// Time since the episode start, s (drives path movers exactly, without accumulated error).
    time: f64,
    /// Placements that exhausted their attempt budget (obstacles or movers left out).
    placement_failures: u64,
    /// The boundary and this episode's fixed obstacles as primitive shapes, for the default
    /// ray caster (`sim::caster`); rebuilt whenever the fixed colliders change.
    scene: Scene,
    /// The occupancy-grid map (`world.map`), shared by every env of the process. Its cells are
    /// tested and cast against directly; rapier holds them (as merged rectangles) only when
    /// bouncers need something to bounce off.
    map: Option<Arc<OccupancyGrid>>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("obstacles", &self.obstacles.len())
            .field("movers", &self.movers.len())
            .field("time", &self.time)
            .finish_non_exhaustive()
    }
}

fn shape_of(s: &ShapeConfig) -> SharedShape {
    match *s {
        ShapeConfig::Circle { radius } => SharedShape::ball(radius),
        ShapeConfig::Rect {
            half_width,
            half_height,
        } => SharedShape::cuboid(half_width, half_height),
    }
}

/// The rectangular boundary's four solid walls outside the free area: (x, y, half-width,
/// half-height) of each.
fn rect_walls(width: f32, height: f32, t: f32) -> [(f32, f32, f32, f32); 4] {
    let (hw, hh) = (width / 2.0, height / 2.0);
    [
        (0.0, hh + t / 2.0, hw + t, t / 2.0),
        (0.0, -hh - t / 2.0, hw + t, t / 2.0),
        (hw + t / 2.0, 0.0, t / 2.0, hh + t),
        (-hw - t / 2.0, 0.0, t / 2.0, hh + t),
    ]
}

/// Vertex `i` (mod `n`) of the circular boundary's inscribed polygon of `n` chords.
fn circle_vertex(radius: f32, n: usize, i: usize) -> Vector {
    let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
    Vector::new(
        (radius as f64 * a.cos()) as f32,
        (radius as f64 * a.sin()) as f32,
    )
}

fn pose(x: f64, y: f64, angle: f64) -> Pose {
    Pose::new(Vector::new(x as f32, y as f32), angle as f32)
}

impl World {
    /// Builds the fixed part of the world. `physics_dt` is the rapier step (one robot substep).
    pub(crate) fn new(cfg: &WorldConfig, physics_dt: f32, map: Option<Arc<OccupancyGrid>>) -> Self {
        let mut phys = Phys::new();
        if let Some(m) = map.as_ref().filter(|_| cfg.movers.bouncers.count > 0) {
            for &(x, y, hx, hy) in m.rectangles() {
                phys.colliders.insert(
                    ColliderBuilder::cuboid(hx as f32, hy as f32)
                        .translation(Vector::new(x as f32, y as f32)),
                );
            }
        }
        // Boundary: solid cuboid walls for the rectangle; a closed polyline for the circle
        // (a rapier ball would be solid and overlap the robot everywhere inside it).
        match cfg.boundary {
            BoundaryConfig::Rect {
                width,
                height,
                wall_thickness: t,
            } => {
                for (x, y, hx, hy) in rect_walls(width, height, t) {
                    phys.colliders
                        .insert(ColliderBuilder::cuboid(hx, hy).translation(Vector::new(x, y)));
                }
            }
            BoundaryConfig::Circle { radius, segments } => {
                // The circle is split into arcs of ARC_SEGMENTS chords, one polyline collider
                // each, so the top-level BVH culls: a ray then descends into the one or two
                // arcs it can hit instead of a single polyline whose AABB covers the whole
                // world (measured: rays were 27% of the unseen dynamic world's step).
                const ARC_SEGMENTS: usize = 8;
                let n = segments as usize;
                let vertex = |i: usize| circle_vertex(radius, n, i);
                let mut start = 0;
                while start < n {
                    let end = (start + ARC_SEGMENTS).min(n);
                    let verts: Vec<Vector> = (start..=end).map(vertex).collect();
                    phys.colliders
                        .insert(ColliderBuilder::polyline(verts, None));
                    start = end;
                }
            }
            BoundaryConfig::None => {}
        }
        let mut obstacles = Vec::with_capacity(cfg.obstacles.len());
        for o in &cfg.obstacles {
            let angle = (o.angle_deg as f64).to_radians();
            phys.colliders.insert(
                ColliderBuilder::new(shape_of(&o.shape))
                    .position(pose(o.x as f64, o.y as f64, angle)),
            );
            obstacles.push(ObstacleView {
                shape: o.shape,
                x: o.x,
                y: o.y,
                angle: angle as f32,
                moving: false,
            });
        }
        let params = IntegrationParameters {
            dt: physics_dt,
            ..IntegrationParameters::default()
        };
        let mut world = World {
            cfg: cfg.clone(),
            phys,
            template: None,
            pipeline: PhysicsPipeline::new(),
            collision_pipeline: CollisionPipeline::new(),
            params,
            n_config_obstacles: obstacles.len(),
            obstacles,
            movers: Vec::new(),
            time: 0.0,
            placement_failures: 0,
            scene: Scene::new(),
            map,
        };
        world.rebuild_scene();
        world.refresh();
        if world.per_episode() {
            world.template = Some(world.phys.clone());
        }
        world
    }

    /// Rebuilds the caster's scene from the boundary and `obstacles`, with the very f32 poses and
    /// vertices the rapier colliders were built from.
    fn rebuild_scene(&mut self) {
        let scene = &mut self.scene;
        scene.clear();
        match self.cfg.boundary {
            BoundaryConfig::Rect {
                width,
                height,
                wall_thickness: t,
            } => {
                for (x, y, hx, hy) in rect_walls(width, height, t) {
                    let shape = ShapeConfig::Rect {
                        half_width: hx,
                        half_height: hy,
                    };
                    scene.push(&shape, x, y, 0.0);
                }
            }
            BoundaryConfig::Circle { radius, segments } => {
                let n = segments as usize;
                let verts = (0..=n)
                    .map(|i| {
                        let v = circle_vertex(radius, n, i);
                        (v.x, v.y)
                    })
                    .collect();
                scene.set_polygon(verts, radius);
            }
            BoundaryConfig::None => {}
        }
        for o in &self.obstacles {
            scene.push(&o.shape, o.x, o.y, o.angle);
        }
    }

    /// True when episodes insert content (so reset clones the template).
    fn per_episode(&self) -> bool {
        self.cfg.random_obstacles.is_some() || self.cfg.movers.count() > 0
    }

    /// True when rapier is stepped (there are movers).
    pub(crate) fn has_movers(&self) -> bool {
        self.cfg.movers.count() > 0
    }

    /// Whether every episode lays this world out the same: no random obstacles, no movers.
    pub(crate) fn fixed_layout(&self) -> bool {
        !self.has_movers()
            && self
                .cfg
                .random_obstacles
                .as_ref()
                .is_none_or(|g| g.count == 0)
    }

    /// Updates the broad phase / query BVH after insertions without advancing time
    /// (`CollisionPipeline::step`, the note's verified way; never a `dt = 0` physics step).
    fn refresh(&mut self) {
        let p = &mut self.phys;
        self.collision_pipeline.step(
            self.params.prediction_distance(),
            &mut p.islands,
            &mut p.broad_phase,
            &mut p.narrow_phase,
            &mut p.bodies,
            &mut p.colliders,
            &(),
            &(),
        );
    }

    /// Starts an episode's layout: restores the fixed world and draws the point-pairs paper's
    /// random obstacles. `keep_out` = (x, y, radius): a disc random obstacles must not touch (a
    /// fixed robot start).
    pub(crate) fn begin_episode(
        &mut self,
        rng: &mut SplitMix64,
        keep_out: Option<(f64, f64, f64)>,
        attempts: u32,
    ) {
        self.time = 0.0;
        self.movers.clear();
        let Some(template) = &self.template else {
            return;
        };
        self.phys = template.clone();
        if self.obstacles.len() != self.n_config_obstacles {
            self.obstacles.truncate(self.n_config_obstacles);
            self.rebuild_scene();
        }
        let Some(gen) = self.cfg.random_obstacles.clone() else {
            return;
        };
        // Bounding circles of everything placed so far (configured obstacles included).
        let mut placed: Vec<(f64, f64, f64)> = self
            .obstacles
            .iter()
            .map(|o| (o.x as f64, o.y as f64, o.shape.bounding_radius() as f64))
            .collect();
        for _ in 0..gen.count {
            let shape = gen.shapes[rng.below(gen.shapes.len() as u64) as usize];
            let rb = shape.bounding_radius() as f64;
            let margin = rb + gen.wall_gap as f64;
            let found = self.place(rng, attempts, margin, 0.0, std::f64::consts::TAU, |x, y| {
                let clear_of_others = placed
                    .iter()
                    .all(|&(px, py, pr)| (x - px).hypot(y - py) >= pr + rb + gen.min_gap as f64);
                let clear_of_start =
                    keep_out.is_none_or(|(kx, ky, kr)| (x - kx).hypot(y - ky) >= kr + rb);
                clear_of_others && clear_of_start
            });
            let Some((x, y, angle)) = found else {
                self.placement_failures += 1;
                continue;
            };
            placed.push((x, y, rb));
            self.phys
                .colliders
                .insert(ColliderBuilder::new(shape_of(&shape)).position(pose(x, y, angle)));
            self.obstacles.push(ObstacleView {
                shape,
                x: x as f32,
                y: y as f32,
                angle: angle as f32,
                moving: false,
            });
        }
        self.rebuild_scene();
        self.refresh();
    }

    /// Rejection sampling of one placement: up to `attempts` times, a point uniform over the
    /// free area with `margin` to the boundary, then an angle uniform in `[lo, hi)` (drawn in that
    /// order, which fixes the random stream), until `clear(x, y)` accepts the point.
    fn place(
        &self,
        rng: &mut SplitMix64,
        attempts: u32,
        margin: f64,
        lo: f64,
        hi: f64,
        clear: impl Fn(f64, f64) -> bool,
    ) -> Option<(f64, f64, f64)> {
        for _ in 0..attempts {
            let (x, y) = self.sample_in_boundary(rng, margin);
            let angle = rng.uniform(lo, hi);
            if clear(x, y) {
                return Some((x, y, angle));
            }
        }
        None
    }

    /// Inserts this episode's movers, clear of the fixed obstacles, of each other and of the robot
    /// at `robot` = (x, y, radius). Bouncers get uniform positions and directions.
    pub(crate) fn add_movers(
        &mut self,
        rng: &mut SplitMix64,
        robot: (f64, f64, f64),
        attempts: u32,
    ) {
        if !self.has_movers() {
            return;
        }
        let b = self.cfg.movers.bouncers.clone();
        let rb = b.shape.bounding_radius() as f64;
        let mut placed: Vec<(f64, f64, f64)> = Vec::new();
        for _ in 0..b.count {
            let pi = std::f64::consts::PI;
            let found = self.place(rng, attempts, rb, -pi, pi, |x, y| {
                (x - robot.0).hypot(y - robot.1) >= rb + robot.2 + b.start_clearance as f64
                    && placed
                        .iter()
                        .all(|&(px, py, pr)| (x - px).hypot(y - py) >= pr + rb)
                    && self.is_clear(x, y, rb)
            });
            let Some((x, y, dir)) = found else {
                self.placement_failures += 1;
                continue;
            };
            placed.push((x, y, rb));
            let v = Vector::new(
                (b.speed as f64 * dir.cos()) as f32,
                (b.speed as f64 * dir.sin()) as f32,
            );
            let body = self.phys.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(x as f32, y as f32))
                    .linvel(v)
                    .lock_rotations()
                    .can_sleep(false),
            );
            // Elastic and frictionless whatever the other collider says (Max/Min combine rules):
            // bounces are mirror reflections, and the speed re-normalisation only corrects drift.
            let collider = ColliderBuilder::new(shape_of(&b.shape))
                .restitution(1.0)
                .restitution_combine_rule(CoefficientCombineRule::Max)
                .friction(0.0)
                .friction_combine_rule(CoefficientCombineRule::Min);
            let p = &mut self.phys;
            p.colliders
                .insert_with_parent(collider, body, &mut p.bodies);
            self.movers.push(Mover {
                body,
                shape: b.shape,
                collider_shape: shape_of(&b.shape),
                kind: MoverKind::Bouncer { speed: b.speed },
                prev: Vector::new(x as f32, y as f32),
            });
        }
        for pm in self.cfg.movers.paths.clone() {
            let points: Vec<[f64; 2]> = pm
                .waypoints
                .iter()
                .map(|w| [w[0] as f64, w[1] as f64])
                .collect();
            let mut cumulative = vec![0.0];
            for i in 0..points.len() {
                let (a, c) = (points[i], points[(i + 1) % points.len()]);
                let last = cumulative[cumulative.len() - 1];
                cumulative.push(last + (c[0] - a[0]).hypot(c[1] - a[1]));
            }
            let total = cumulative[cumulative.len() - 1];
            let kind = MoverKind::Path {
                points,
                cumulative,
                speed: pm.speed as f64,
                s0: pm.phase as f64 * total,
            };
            let (x, y) = path_point(&kind, 0.0);
            let body = self.phys.bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .translation(Vector::new(x as f32, y as f32)),
            );
            let p = &mut self.phys;
            p.colliders.insert_with_parent(
                ColliderBuilder::new(shape_of(&pm.shape)),
                body,
                &mut p.bodies,
            );
            self.movers.push(Mover {
                body,
                shape: pm.shape,
                collider_shape: shape_of(&pm.shape),
                kind,
                prev: Vector::new(x as f32, y as f32),
            });
        }
        self.refresh();
    }

    /// Advances the movers by one physics step (`params.dt`).
    pub(crate) fn step_physics(&mut self) {
        self.time += self.params.dt as f64;
        for m in &mut self.movers {
            if let Some(rb) = self.phys.bodies.get(m.body) {
                m.prev = rb.translation();
            }
        }
        for m in &self.movers {
            if let MoverKind::Path { .. } = m.kind {
                let (x, y) = path_point(&m.kind, self.time);
                if let Some(rb) = self.phys.bodies.get_mut(m.body) {
                    rb.set_next_kinematic_translation(Vector::new(x as f32, y as f32));
                }
            }
        }
        let p = &mut self.phys;
        self.pipeline.step(
            Vector::ZERO,
            &self.params,
            &mut p.islands,
            &mut p.broad_phase,
            &mut p.narrow_phase,
            &mut p.bodies,
            &mut p.colliders,
            &mut p.impulse_joints,
            &mut p.multibody_joints,
            &mut p.soft_bodies,
            &mut p.ccd,
            &(),
            &(),
        );
        for m in &self.movers {
            if let MoverKind::Bouncer { speed } = m.kind {
                if let Some(rb) = p.bodies.get_mut(m.body) {
                    let v = rb.linvel();
                    let n = v.length();
                    // A bouncer stopped dead (squeezed head-on between two others) has no
                    // direction left to keep; restart it along +x rather than leave it parked.
                    let dir = if n > 1e-6 {
                        v / n
                    } else {
                        Vector::new(1.0, 0.0)
                    };
                    rb.set_linvel(dir * speed, false);
                }
            }
        }
    }

    /// Uniform point of the free area with `margin` to the boundary (without a boundary: of
    /// the map's free cells; callers reject points without clearance).
    pub(crate) fn sample_in_boundary(&self, rng: &mut SplitMix64, margin: f64) -> (f64, f64) {
        match self.cfg.boundary {
            BoundaryConfig::None => match &self.map {
                Some(m) => m.sample_free(rng),
                None => (0.0, 0.0),
            },
            BoundaryConfig::Rect { width, height, .. } => {
                let hx = (width as f64 / 2.0 - margin).max(0.0);
                let hy = (height as f64 / 2.0 - margin).max(0.0);
                (rng.uniform(-hx, hx), rng.uniform(-hy, hy))
            }
            BoundaryConfig::Circle { radius, .. } => {
                // Uniform over the disc: r = R sqrt(u).
                let r = (radius as f64 - margin).max(0.0) * rng.next_f64().sqrt();
                let a = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI);
                (r * a.cos(), r * a.sin())
            }
        }
    }

    /// True when a disc of `radius` at (x, y) is inside the boundary and touches no collider
    /// (walls, obstacles, movers). Exact (parry's ball-vs-shape intersection test).
    pub fn is_clear(&self, x: f64, y: f64, radius: f64) -> bool {
        self.cfg.boundary.contains(x, y, radius)
            && !self.map_overlaps(x, y, radius)
            && !self.overlaps_colliders(x, y, radius as f32)
    }

    /// Exact overlap of a disc with the map's blocked cells (false without a map).
    fn map_overlaps(&self, x: f64, y: f64, radius: f64) -> bool {
        self.map
            .as_ref()
            .is_some_and(|m| m.overlaps_disc(x, y, radius))
    }

    /// The world's extent `[x0, y0, x1, y1]`, m: the boundary's, or without one the map's.
    pub fn bounds(&self) -> [f64; 4] {
        match self.cfg.boundary {
            BoundaryConfig::Rect { width, height, .. } => {
                let (hw, hh) = (width as f64 / 2.0, height as f64 / 2.0);
                [-hw, -hh, hw, hh]
            }
            BoundaryConfig::Circle { radius, .. } => {
                let r = radius as f64;
                [-r, -r, r, r]
            }
            BoundaryConfig::None => self.map.as_ref().map_or([0.0; 4], |m| m.bounds()),
        }
    }

    /// The occupancy-grid map, if the world has one.
    pub fn map(&self) -> Option<&OccupancyGrid> {
        self.map.as_deref()
    }

    /// Exact overlap of a disc with any collider (a shape query, not contact events).
    pub(crate) fn overlaps_colliders(&self, x: f64, y: f64, radius: f32) -> bool {
        let p = &self.phys;
        let qp = p.query_pipeline(QueryFilter::default());
        let ball = Ball::new(radius);
        let hit = qp.intersect_shape(pose(x, y, 0.0), &ball).next().is_some();
        hit
    }

    /// The collision test of a rectangular robot (half-extents `hx` along its heading `theta`,
    /// `hy` across) at (x, y): a corner outside the boundary, or an exact overlap with the map's
    /// cells, a collider, or (at fraction `frac` of the last physics step, as
    /// [`World::robot_collides_moving`]) a mover. `bound` is its bounding disc's radius, for the
    /// quick rejections.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn rect_robot_collides(
        &self,
        x: f64,
        y: f64,
        theta: f64,
        hx: f32,
        hy: f32,
        bound: f32,
        frac: Option<f32>,
    ) -> bool {
        let (s, c) = theta.sin_cos();
        let corners = [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)].map(|(a, b)| {
            let (lx, ly) = (a * hx as f64, b * hy as f64);
            (x + c * lx - s * ly, y + s * lx + c * ly)
        });
        if corners
            .iter()
            .any(|&(cx, cy)| !self.cfg.boundary.contains(cx, cy, 0.0))
        {
            return true;
        }
        if let Some(m) = &self.map {
            if m.overlaps_disc(x, y, bound as f64)
                && m.overlaps_rect(x, y, theta, hx as f64, hy as f64)
            {
                return true;
            }
        }
        let p = &self.phys;
        let filter = match frac {
            Some(_) => QueryFilter::from(
                QueryFilterFlags::EXCLUDE_DYNAMIC | QueryFilterFlags::EXCLUDE_KINEMATIC,
            ),
            None => QueryFilter::default(),
        };
        let qp = p.query_pipeline(filter);
        let cuboid = Cuboid::new(Vector::new(hx, hy));
        let robot = pose(x, y, theta);
        if qp.intersect_shape(robot, &cuboid).next().is_some() {
            return true;
        }
        let Some(frac) = frac else {
            return false;
        };
        self.mover_overlapping(&robot, &cuboid, frac).is_some()
    }

    /// The first mover that overlaps `shape` at `robot`, at its pose a fraction `frac` (0..=1]
    /// through the last physics step (see [`World::robot_collides_moving`]): its body and that
    /// centre.
    fn mover_overlapping(
        &self,
        robot: &Pose,
        shape: &dyn Shape,
        frac: f32,
    ) -> Option<(&RigidBody, Vector)> {
        self.movers.iter().find_map(|m| {
            let rb = self.phys.bodies.get(m.body)?;
            let now = rb.translation();
            let at = m.prev + (now - m.prev) * frac;
            let mover = Pose::new(at, rb.rotation().angle());
            rapier2d::parry::query::intersection_test(robot, shape, &mover, &*m.collider_shape)
                .is_ok_and(|hit| hit.intersecting)
                .then_some((rb, at))
        })
    }

    /// What a robot found colliding at (`x`, `y`, `theta`) hit: a mover when one overlaps it
    /// (at fraction `frac` of the last physics step; a mover that touches the robot is what
    /// ended the attempt even when a wall is touched too), else something fixed. Only for
    /// reports, so it runs once per collision, after the collision test.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn hit_by(
        &self,
        x: f64,
        y: f64,
        theta: f64,
        footprint: Footprint,
        radius: f32,
        frac: Option<f32>,
    ) -> Hit {
        let Some(frac) = frac else {
            return Hit::Fixed;
        };
        let robot = pose(x, y, theta);
        let found = match footprint {
            Footprint::Disc => self.mover_overlapping(&robot, &Ball::new(radius), frac),
            Footprint::Rect { length, width } => self.mover_overlapping(
                &robot,
                &Cuboid::new(Vector::new(0.5 * length, 0.5 * width)),
                frac,
            ),
        };
        let Some((rb, at)) = found else {
            return Hit::Fixed;
        };
        let (dx, dy) = (at.x as f64 - x, at.y as f64 - y);
        let dist = dx.hypot(dy).max(1e-9);
        let bearing = (dy.atan2(dx) - theta + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let v = rb.linvel();
        // The mover's speed towards the robot: positive when it closes in (it ran into the
        // robot at least partly), negative or zero when the robot drove into it.
        let closing = -(v.x as f64 * dx + v.y as f64 * dy) / dist;
        Hit::Mover {
            bearing_deg: bearing.to_degrees() as f32,
            closing_speed: closing as f32,
        }
    }

    /// The robot's collision test: outside the boundary, or overlapping any collider.
    pub(crate) fn robot_collides(&self, x: f64, y: f64, radius: f32) -> bool {
        !self.cfg.boundary.contains(x, y, radius as f64)
            || self.map_overlaps(x, y, radius as f64)
            || self.overlaps_colliders(x, y, radius)
    }

    /// The robot's collision test in a world with movers, at fraction `frac` (0..=1] of the last
    /// physics step: fixed colliders through the query pipeline (movers filtered out), movers by
    /// an exact parry test at their pose linearly interpolated between the step's start and end.
    ///
    /// Why interpolate: rapier moves each body along a straight line within one step (contacts
    /// are resolved at the step's start), so the interpolated pose is rapier's own trajectory at
    /// that instant, and the robot can be checked every 5 mm while rapier steps once per action
    /// (`world.movers.physics_steps_per_action`). At `frac = 1` this is exactly the post-step
    /// rapier state, so the check after every physics step still holds.
    pub(crate) fn robot_collides_moving(&self, x: f64, y: f64, radius: f32, frac: f32) -> bool {
        if !self.cfg.boundary.contains(x, y, radius as f64)
            || self.map_overlaps(x, y, radius as f64)
        {
            return true;
        }
        let p = &self.phys;
        let filter = QueryFilter::from(
            QueryFilterFlags::EXCLUDE_DYNAMIC | QueryFilterFlags::EXCLUDE_KINEMATIC,
        );
        let qp = p.query_pipeline(filter);
        let ball = Ball::new(radius);
        let robot = pose(x, y, 0.0);
        if qp.intersect_shape(robot, &ball).next().is_some() {
            return true;
        }
        self.mover_overlapping(&robot, &ball, frac).is_some()
    }

    /// Casts one ray per unit direction (`dx[i]`, `dy[i]`) from `origin`, writing distances (m,
    /// capped at `max_range`; no return = `max_range`) into `out`, with the chosen caster. Solid
    /// casts: a ray starting inside a shape reads 0. `fan` describes evenly spaced rays (the
    /// shapes caster then tests each shape against the rays that can reach it only).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn cast_rays(
        &self,
        caster: Caster,
        origin: (f32, f32),
        dx: &[f32],
        dy: &[f32],
        max_range: f32,
        fan: Option<Fan>,
        out: &mut [f32],
    ) {
        match caster {
            Caster::Shapes => {
                let movers = self.movers.iter().filter_map(|m| {
                    let rb = self.phys.bodies.get(m.body)?;
                    let (t, r) = (rb.translation(), rb.rotation());
                    Some((m.shape, t.x, t.y, r.re, r.im))
                });
                self.scene.cast(origin, dx, dy, max_range, fan, movers, out);
            }
            Caster::Rapier => {
                let p = &self.phys;
                let qp = p.query_pipeline(QueryFilter::default());
                let o = Vector::new(origin.0, origin.1);
                for ((x, y), slot) in dx.iter().zip(dy).zip(out.iter_mut()) {
                    let ray = Ray::new(o, Vector::new(*x, *y));
                    *slot = qp
                        .cast_ray(&ray, max_range, true)
                        .map(|(_, toi)| toi.min(max_range))
                        .unwrap_or(max_range);
                }
            }
        }
        if let Some(m) = &self.map {
            m.cast(origin, dx, dy, out);
        }
    }

    /// Fixed obstacles of this episode (configured, then random).
    pub(crate) fn obstacles(&self) -> &[ObstacleView] {
        &self.obstacles
    }

    /// Movers at their current poses.
    pub(crate) fn movers(&self) -> Vec<ObstacleView> {
        self.movers
            .iter()
            .filter_map(|m| {
                let rb = self.phys.bodies.get(m.body)?;
                let t = rb.translation();
                Some(ObstacleView {
                    shape: m.shape,
                    x: t.x,
                    y: t.y,
                    angle: rb.rotation().angle(),
                    moving: true,
                })
            })
            .collect()
    }

    /// Mover centres and velocities (x, y, vx, vy), for NaN checks and tests.
    pub(crate) fn mover_states(&self) -> impl Iterator<Item = [f32; 4]> + '_ {
        self.movers.iter().filter_map(|m| {
            let rb = self.phys.bodies.get(m.body)?;
            let (t, v) = (rb.translation(), rb.linvel());
            Some([t.x, t.y, v.x, v.y])
        })
    }

    /// The boundary.
    pub fn boundary(&self) -> &BoundaryConfig {
        &self.cfg.boundary
    }

    /// Placements (random obstacles, bouncers) that were left out because no clear spot was found.
    pub(crate) fn placement_failures(&self) -> u64 {
        self.placement_failures
    }
}

/// Position on a closed path at time `t` since the episode start.
fn path_point(kind: &MoverKind, t: f64) -> (f64, f64) {
    let MoverKind::Path {
        points,
        cumulative,
        speed,
        s0,
    } = kind
    else {
        return (0.0, 0.0);
    };
    let total = cumulative[cumulative.len() - 1];
    if total <= 0.0 {
        return (points[0][0], points[0][1]);
    }
    let s = (s0 + speed * t).rem_euclid(total);
    // Few waypoints: a linear scan beats a binary search.
    let i = cumulative
        .iter()
        .rposition(|&c| c <= s)
        .unwrap_or(0)
        .min(points.len() - 1);
    let (a, b) = (points[i], points[(i + 1) % points.len()]);
    let seg = cumulative[i + 1] - cumulative[i];
    let f = if seg > 0.0 {
        (s - cumulative[i]) / seg
    } else {
        0.0
    };
    (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
}
