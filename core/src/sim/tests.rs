//! Cross-module tests of the simulation: ray geometry, scripted collisions, truncation,
//! rewards through the env, determinism, movers, sampling, VecEnv buffers and evaluation.

use std::path::{Path, PathBuf};

use super::caster::Fan;
use super::config::*;
use super::env::{Action, Env};
use super::eval::{
    evaluate, evaluate_observed, greedy_episodes, AttemptEnd, EvalEvent, EvalOptions,
};
use super::robot::RobotPose;
use super::vec_env::VecEnv;
use super::world::{Hit, ObstacleView, World};
use crate::seed::{derive_seed, SplitMix64};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

fn world_cfg(name: &str) -> EnvConfig {
    let p = configs_dir().join("worlds").join(format!("{name}.toml"));
    EnvConfig::from_toml_files(&[p]).unwrap_or_else(|e| panic!("{name}: {e}"))
}

const WORLDS: [&str; 7] = [
    "train_room",
    "dynamic_room",
    "path_movers_room",
    "unseen_static",
    "unseen_dynamic",
    "random_000",
    "office_map",
];

/// The blocked cells of the env's map as exact rectangles (merged cells), plus four thick
/// walls around the map's edge (outside counts as blocked): the map as the reference geometry
/// of these tests sees it. Empty without a map.
fn map_views(env: &Env) -> Vec<ObstacleView> {
    let Some(m) = env.world().map() else {
        return Vec::new();
    };
    let rect = |x: f64, y: f64, hx: f64, hy: f64| ObstacleView {
        shape: ShapeConfig::Rect {
            half_width: hx as f32,
            half_height: hy as f32,
        },
        x: x as f32,
        y: y as f32,
        angle: 0.0,
        moving: false,
    };
    let [x0, y0, x1, y1] = m.bounds();
    let (cx, cy, t) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0, 50.0);
    let (hw, hh) = ((x1 - x0) / 2.0, (y1 - y0) / 2.0);
    let mut v: Vec<ObstacleView> = m
        .rectangles()
        .iter()
        .map(|&(x, y, hx, hy)| rect(x, y, hx, hy))
        .collect();
    v.push(rect(x0 - t, cy, t, hh + 2.0 * t));
    v.push(rect(x1 + t, cy, t, hh + 2.0 * t));
    v.push(rect(cx, y0 - t, hw + 2.0 * t, t));
    v.push(rect(cx, y1 + t, hw + 2.0 * t, t));
    v
}

/// An empty rectangular room with a fixed start, heading 0.
fn empty_room(w: f32, h: f32) -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.world.boundary = BoundaryConfig::Rect {
        width: w,
        height: h,
        wall_thickness: 0.5,
    };
    cfg.world.obstacles = vec![];
    cfg.robot.start = StartConfig::Fixed {
        x: 0.0012,
        y: 0.0,
        heading_deg: Some(0.0),
    };
    cfg
}

fn pose(x: f64, y: f64, theta: f64) -> RobotPose {
    RobotPose { x, y, theta }
}

/// Exact distance from a point to an obstacle's surface (negative inside), own geometry.
fn point_obstacle_distance(px: f64, py: f64, o: &ObstacleView) -> f64 {
    let (dx, dy) = (px - o.x as f64, py - o.y as f64);
    match o.shape {
        ShapeConfig::Circle { radius } => dx.hypot(dy) - radius as f64,
        ShapeConfig::Rect {
            half_width,
            half_height,
        } => {
            let (s, c) = (o.angle as f64).sin_cos();
            let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
            let qx = lx.abs() - half_width as f64;
            let qy = ly.abs() - half_height as f64;
            let outside = qx.max(0.0).hypot(qy.max(0.0));
            outside + qx.max(qy).min(0.0)
        }
    }
}

fn boundary_distance(b: &BoundaryConfig, x: f64, y: f64) -> f64 {
    match *b {
        BoundaryConfig::Rect { width, height, .. } => {
            (width as f64 / 2.0 - x.abs()).min(height as f64 / 2.0 - y.abs())
        }
        BoundaryConfig::Circle { radius, .. } => radius as f64 - x.hypot(y),
        // A map's edge is in `map_views`.
        BoundaryConfig::None => f64::INFINITY,
    }
}

// ---------------------------------------------------------------------------------------------
// LiDAR geometry

#[test]
fn rays_match_analytic_walls_and_obstacles() {
    let mut cfg = empty_room(7.0, 5.0);
    cfg.lidar = LidarConfig {
        output: LidarOutput::Distances,
        angles_deg: vec![0.0, 90.0, 180.0, -90.0, 45.0, 30.0],
        num_rays: 6,
        max_range: 10.0,
        ..LidarConfig::default()
    };
    cfg.world.obstacles = vec![
        ObstacleConfig::circle(2.0, 1.0, 0.15),
        ObstacleConfig::square(-2.0, -1.0, 0.15, 45.0),
    ];
    let mut env = Env::new(&cfg, 1).expect("env");
    // From (0.5, 0), heading 0.
    env.set_robot_pose(pose(0.5, 0.0, 0.0));
    let r = env.ranges().to_vec();
    assert!((r[0] - 3.0).abs() < 1e-5, "east wall {}", r[0]);
    assert!((r[1] - 2.5).abs() < 1e-5, "north wall {}", r[1]);
    assert!((r[2] - 4.0).abs() < 1e-5, "west wall {}", r[2]);
    assert!((r[3] - 2.5).abs() < 1e-5, "south wall {}", r[3]);
    // 45 deg: the ray y = x - 0.5 meets the top wall y = 2.5 at x = 3.0 (inside): d = 2.5 sqrt 2.
    assert!(
        (r[4] as f64 - 2.5 * 2f64.sqrt()).abs() < 1e-4,
        "diagonal {}",
        r[4]
    );
    // Ray toward the circle centre (2, 1) from (0.5, 0) hits it at |c - p| - r.
    let bearing = (1.0f64).atan2(1.5);
    env.set_robot_pose(pose(0.5, 0.0, bearing - 30f64.to_radians()));
    let d = env.ranges()[5] as f64;
    assert!((d - (1.5f64.hypot(1.0) - 0.15)).abs() < 1e-4, "circle {d}");
    // The 45-deg square at (-2, -1) seen along -x from (0, -1): its corner is at x = -2 + 0.15 sqrt
    // 2.
    env.set_robot_pose(pose(0.0, -1.0, std::f64::consts::PI));
    let d = env.ranges()[0] as f64;
    assert!(
        (d - (2.0 - 0.15 * 2f64.sqrt())).abs() < 1e-4,
        "rotated square {d}"
    );
    // Off-axis ray (heading pi + 5 deg) hitting the square's face: solve analytically in the
    // square's frame.
    let th = std::f64::consts::PI + 5f64.to_radians();
    env.set_robot_pose(pose(0.0, -1.0, th));
    let d = env.ranges()[0] as f64;
    let expect = {
        // Ray p + t u against the rotated square: sample t finely, first t with distance <= 0.
        let (ux, uy) = (th.cos(), th.sin());
        let sq = &env.obstacles()[1];
        let mut t = 0.0;
        while point_obstacle_distance(ux * t, -1.0 + uy * t, sq) > 0.0 {
            t += 1e-5;
        }
        t
    };
    assert!((d - expect).abs() < 1e-4, "face {d} vs {expect}");
}

#[test]
fn rays_match_analytic_circle_boundary() {
    let mut cfg = world_cfg("unseen_static");
    cfg.world.obstacles = vec![];
    cfg.lidar = LidarConfig {
        output: LidarOutput::Distances,
        num_rays: 72,
        fov_deg: 360.0,
        max_range: 10.0,
        ..LidarConfig::default()
    };
    let mut env = Env::new(&cfg, 2).expect("env");
    let (px, py, th) = (1.2, -0.7, 0.4);
    env.set_robot_pose(pose(px, py, th));
    let rr = 3.5f64;
    // The polyline is inscribed: its chords lie within R (1 - cos(pi / 256)) = 0.26 mm of the
    // circle.
    let sagitta = rr * (1.0 - (std::f64::consts::PI / 256.0).cos());
    for (d, a) in env.ranges().iter().zip(env.ray_angles()) {
        let (ux, uy) = ((th + *a as f64).cos(), (th + *a as f64).sin());
        // |p + t u| = R  ->  t = -p.u + sqrt((p.u)^2 - |p|^2 + R^2)
        let pu = px * ux + py * uy;
        let t = -pu + (pu * pu - (px * px + py * py) + rr * rr).sqrt();
        assert!(
            (*d as f64) <= t + 1e-4 && (*d as f64) >= t - 2.0 * sagitta - 1e-4,
            "angle {a}: {d} vs {t}"
        );
    }
}

/// Exact reading of one ray (f64 arithmetic from the same f32 inputs) against the env's current
/// shapes: boundary, fixed obstacles, movers. Returns the distance capped at `max_range` and
/// whether the ray passes within `eps` m of a point where the reading jumps (tangent to a disc, a
/// rectangle's or the boundary polygon's corner): there either side is a correct reading.
fn exact_ray(env: &Env, o: (f32, f32), u: (f32, f32), max_range: f32, eps: f64) -> (f64, bool) {
    let (ox, oy) = (o.0 as f64, o.1 as f64);
    let (ux, uy) = (u.0 as f64, u.1 as f64);
    let uu = ux * ux + uy * uy;
    let un = uu.sqrt();
    let mut best = max_range as f64;
    let mut jumpy = false;
    // Distance from point p to the ray's line, and whether p lies ahead of the origin.
    let line_dist = |px: f64, py: f64| {
        let (wx, wy) = (px - ox, py - oy);
        ((wx * uy - wy * ux).abs() / un, wx * ux + wy * uy > 0.0)
    };
    let disc = |cx: f64, cy: f64, r: f64, best: &mut f64, jumpy: &mut bool| {
        let (wx, wy) = (cx - ox, cy - oy);
        let c = wx * wx + wy * wy - r * r;
        if c <= 0.0 {
            *best = 0.0;
            return;
        }
        let (d, ahead) = line_dist(cx, cy);
        *jumpy |= ahead && (d - r).abs() < eps;
        let b = wx * ux + wy * uy;
        let dd = b * b - uu * c;
        if dd >= 0.0 && b > 0.0 {
            *best = best.min((b - dd.sqrt()) / uu);
        }
    };
    let rect =
        |cx: f64, cy: f64, angle: f64, hx: f64, hy: f64, best: &mut f64, jumpy: &mut bool| {
            let (s, c) = (angle as f32).sin_cos();
            let (s, c) = (s as f64, c as f64);
            for (kx, ky) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let (lx, ly) = (kx * hx, ky * hy);
                let (d, ahead) = line_dist(cx + c * lx - s * ly, cy + s * lx + c * ly);
                *jumpy |= ahead && d < eps;
            }
            let (px, py) = (ox - cx, oy - cy);
            let (lx, ly) = (c * px + s * py, -s * px + c * py);
            if lx.abs() <= hx && ly.abs() <= hy {
                *best = 0.0;
                return;
            }
            let (vx, vy) = (c * ux + s * uy, -s * ux + c * uy);
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for (p, v, h) in [(lx, vx, hx), (ly, vy, hy)] {
                if v == 0.0 {
                    if p.abs() > h {
                        return;
                    }
                } else {
                    let (a, b) = ((-h - p) / v, (h - p) / v);
                    lo = lo.max(a.min(b));
                    hi = hi.min(a.max(b));
                }
            }
            if lo <= hi && lo >= 0.0 {
                *best = best.min(lo);
            }
        };
    for ob in env
        .obstacles()
        .iter()
        .chain(&env.movers())
        .chain(&map_views(env))
    {
        match ob.shape {
            ShapeConfig::Circle { radius } => disc(
                ob.x as f64,
                ob.y as f64,
                radius as f64,
                &mut best,
                &mut jumpy,
            ),
            ShapeConfig::Rect {
                half_width,
                half_height,
            } => rect(
                ob.x as f64,
                ob.y as f64,
                ob.angle as f64,
                half_width as f64,
                half_height as f64,
                &mut best,
                &mut jumpy,
            ),
        }
    }
    match *env.world().boundary() {
        BoundaryConfig::Rect {
            width,
            height,
            wall_thickness: t,
        } => {
            let (hw, hh) = (width / 2.0, height / 2.0);
            for (x, y, hx, hy) in [
                (0.0, hh + t / 2.0, hw + t, t / 2.0),
                (0.0, -hh - t / 2.0, hw + t, t / 2.0),
                (hw + t / 2.0, 0.0, t / 2.0, hh + t),
                (-hw - t / 2.0, 0.0, t / 2.0, hh + t),
            ] {
                let f = |v: f32| v as f64;
                rect(f(x), f(y), 0.0, f(hx), f(hy), &mut best, &mut jumpy);
            }
        }
        BoundaryConfig::None => {}
        BoundaryConfig::Circle { radius, segments } => {
            let n = segments as usize;
            let vertex = |i: usize| {
                let a = std::f64::consts::TAU * (i % n) as f64 / n as f64;
                (
                    (radius as f64 * a.cos()) as f32 as f64,
                    (radius as f64 * a.sin()) as f32 as f64,
                )
            };
            for i in 0..n {
                let (a, b) = (vertex(i), vertex(i + 1));
                let (d, ahead) = line_dist(a.0, a.1);
                jumpy |= ahead && d < eps;
                let e = (b.0 - a.0, b.1 - a.1);
                let den = ux * e.1 - uy * e.0;
                if den == 0.0 {
                    continue;
                }
                let w = (a.0 - ox, a.1 - oy);
                let t = (w.0 * e.1 - w.1 * e.0) / den;
                let sg = (w.0 * uy - w.1 * ux) / den;
                if t >= 0.0 && (0.0..=1.0).contains(&sg) {
                    best = best.min(t);
                }
            }
        }
    }
    (best.min(max_range as f64), jumpy)
}

/// The default caster (`sim::caster`) against exact f64 geometry and against rapier's
/// `QueryPipeline`, on every configured world: from the robot's poses along random-action
/// episodes (movers moving, random obstacles redrawn every episode) and from random points of the
/// world's bounding square (some inside obstacles, some beyond the boundary), 360 rays each, at
/// the worlds' range and at a range that reaches every wall.
///
/// Asserted: every reading of the default caster is within `caster::TOLERANCE_M` of the exact
/// one (rays within 1 um of a tangent or corner, where the exact reading itself jumps, excepted
/// and counted), the special readings (solid 0 inside a shape, `max_range` without a return) are
/// covered, and rapier agrees with the exact reading on 99.9% of rays (so the reference itself is
/// checked). rapier's f32 error on grazing rays is reported, not asserted.
#[test]
fn caster_matches_exact_geometry_and_rapier() {
    use super::caster::TOLERANCE_M;
    let tol = TOLERANCE_M as f64;
    let (mut worst_shapes, mut worst_rapier, mut worst_vs) = (0.0f64, 0.0f64, 0.0f64);
    let (mut compared, mut zeros, mut misses, mut jumps) = (0u64, 0u64, 0u64, 0u64);
    let (mut rapier_off, mut vs_off) = (0u64, 0u64);
    for name in WORLDS {
        let cfg = world_cfg(name);
        let mut env = Env::new(&cfg, 11).expect("env");
        let mut rng = SplitMix64::new(0xCA57);
        let n_rays = 360;
        let (mut dx, mut dy) = (vec![0.0f32; n_rays], vec![0.0f32; n_rays]);
        let (mut a, mut b) = (vec![0.0f32; n_rays], vec![0.0f32; n_rays]);
        let mut c = vec![0.0f32; n_rays];
        for _ in 0..200 {
            let action = rng.below(u64::from(env.num_actions())) as u32;
            let info = env.step(action).expect("step");
            if info.terminated || info.truncated {
                env.reset();
            }
            let p = env.robot_pose();
            let origins = [
                (p.x as f32, p.y as f32),
                (rng.uniform(-4.0, 4.0) as f32, rng.uniform(-4.0, 4.0) as f32),
            ];
            for origin in origins {
                let turn = rng.uniform(0.0, std::f64::consts::TAU);
                for (i, (x, y)) in dx.iter_mut().zip(dy.iter_mut()).enumerate() {
                    let ang = turn + std::f64::consts::TAU * i as f64 / n_rays as f64;
                    (*x, *y) = (ang.cos() as f32, ang.sin() as f32);
                }
                for max_range in [cfg.lidar.max_range, 20.0] {
                    let w = env.world();
                    w.cast_rays(Caster::Shapes, origin, &dx, &dy, max_range, None, &mut a);
                    w.cast_rays(Caster::Rapier, origin, &dx, &dy, max_range, None, &mut b);
                    // The same rays as an even fan: each shape meets only the rays inside its
                    // angle, and the readings are the full pass's, bit for bit.
                    let fan = Fan {
                        first: turn as f32,
                        step: std::f32::consts::TAU / n_rays as f32,
                        n: n_rays,
                    };
                    w.cast_rays(
                        Caster::Shapes,
                        origin,
                        &dx,
                        &dy,
                        max_range,
                        Some(fan),
                        &mut c,
                    );
                    for i in 0..n_rays {
                        assert_eq!(
                            a[i].to_bits(),
                            c[i].to_bits(),
                            "{name}: ray {i} from {origin:?}: full pass {} vs fan {}",
                            a[i],
                            c[i]
                        );
                    }
                    for i in 0..n_rays {
                        let (exact, jumpy) =
                            exact_ray(&env, origin, (dx[i], dy[i]), max_range, 1e-6);
                        let ds = (a[i] as f64 - exact).abs();
                        let dr = (b[i] as f64 - exact).abs();
                        let dv = (a[i] as f64 - b[i] as f64).abs();
                        compared += 1;
                        if jumpy {
                            jumps += 1;
                            continue;
                        }
                        assert!(
                            ds <= tol,
                            "{name}: origin {origin:?}, direction ({}, {}), range {max_range}: \
                             shapes {} vs exact {exact} (rapier {})",
                            dx[i],
                            dy[i],
                            a[i],
                            b[i]
                        );
                        worst_shapes = worst_shapes.max(ds);
                        worst_rapier = worst_rapier.max(dr);
                        worst_vs = worst_vs.max(dv);
                        rapier_off += u64::from(dr > tol);
                        vs_off += u64::from(dv > tol);
                        zeros += u64::from(exact == 0.0);
                        misses += u64::from(exact == max_range as f64);
                    }
                }
            }
        }
    }
    eprintln!(
        "caster: {compared} rays; largest difference from exact: shapes {worst_shapes:.2e} m, \
         rapier {worst_rapier:.2e} m; shapes vs rapier {worst_vs:.2e} m; rays beyond \
         {tol:e} m: rapier {rapier_off}, shapes vs rapier {vs_off}; {jumps} within 1 um of a \
         jump; {zeros} solid zeros, {misses} without return"
    );
    assert!(zeros > 0, "no ray started inside a shape");
    assert!(misses > 0, "no ray without a return");
    assert!(
        rapier_off * 1000 <= compared,
        "the exact reference disagrees with rapier on {rapier_off} of {compared} rays"
    );
}

#[test]
fn nearest_pairs_are_the_n_smallest() {
    let mut cfg = world_cfg("train_room");
    cfg.lidar = LidarConfig::paper_spec("A5").expect("A5");
    let mut env = Env::new(&cfg, 3).expect("env");
    let mut rng = SplitMix64::new(9);
    for _ in 0..200 {
        let p = pose(
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
            rng.uniform(-3.0, 3.0),
        );
        env.set_robot_pose(p);
        let ranges = env.ranges().to_vec();
        let angles = env.ray_angles().to_vec();
        let mut idx: Vec<usize> = (0..ranges.len()).collect();
        idx.sort_by(|&a, &b| ranges[a].total_cmp(&ranges[b]).then(a.cmp(&b)));
        let obs = env.observation();
        assert_eq!(obs.len(), 12);
        for k in 0..5 {
            assert_eq!(obs[2 * k], ranges[idx[k]]);
            assert_eq!(obs[2 * k + 1], angles[idx[k]]);
        }
        // Goal part: distance and bearing.
        let t = env.target();
        let d = (t[0] - p.x).hypot(t[1] - p.y);
        assert!((obs[10] as f64 - d).abs() < 1e-5);
        let bearing = super::robot::wrap_angle((t[1] - p.y).atan2(t[0] - p.x) - p.theta);
        assert!((obs[11] as f64 - bearing).abs() < 1e-5);
    }
}

#[test]
fn points_use_max_range_without_return() {
    let mut cfg = world_cfg("random_000");
    cfg.world.random_obstacles = None;
    let mut env = Env::new(&cfg, 4).expect("env");
    env.set_robot_pose(pose(0.0, 0.0, 0.0));
    env.set_target([1.0, 2.0]);
    let obs = env.observation().to_vec();
    assert_eq!(obs.len(), 2 * 36 + 2);
    // 10 x 10 room, range 2 m, robot at the centre: every ray is a max-range point.
    for k in 0..36 {
        let a = (-180.0 + 10.0 * k as f64).to_radians();
        assert!((obs[2 * k] as f64 - 2.0 * a.cos()).abs() < 1e-5);
        assert!((obs[2 * k + 1] as f64 - 2.0 * a.sin()).abs() < 1e-5);
    }
    // The point-pairs paper's goal part: p_robot - p_goal.
    assert_eq!(&obs[72..], &[-1.0, -2.0]);
    // Near a wall the point is the hit, in the (world-aligned) robot frame.
    env.set_robot_pose(pose(4.0, 0.0, 0.0));
    let obs = env.observation();
    let east = 18; // angle 0
    assert!((obs[2 * east] - 1.0).abs() < 1e-5 && obs[2 * east + 1].abs() < 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Episodes

#[test]
fn scripted_drive_hits_wall_at_known_step() {
    let cfg = empty_room(7.0, 7.0);
    let mut env = Env::new(&cfg, 5).expect("env");
    env.set_target([-3.0, -3.0]);
    // Straight (action 2, w = 0) from x = 0.0012: 5 mm per substep; the robot (r = 0.15) first
    // overlaps the wall at x = 3.5 when 0.0012 + 0.005 k > 3.35, i.e. substep k = 670 = step 134.
    for step in 1..=134 {
        let info = env.step(2).expect("step");
        assert_eq!(info.collided, step == 134, "step {step}");
        assert_eq!(info.terminated, step == 134);
        assert!(!info.truncated);
    }
    // (1e-6: action_dt is the f32 0.05, i.e. 0.05 + 7e-10 s.)
    assert!(
        (env.robot_pose().x - (0.0012 + 0.005 * 670.0)).abs() < 1e-6,
        "{:?}",
        env.robot_pose()
    );
    assert!(
        env.step(2).is_err(),
        "stepping a finished episode is an error"
    );
}

#[test]
fn scripted_drive_hits_obstacle_at_known_step() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.world.obstacles = vec![ObstacleConfig::circle(2.0, 0.0, 0.15)];
    let mut env = Env::new(&cfg, 6).expect("env");
    env.set_target([-3.0, -3.0]);
    // Contact when x > 2.0 - 0.3 = 1.7: 0.0012 + 0.005 k > 1.7 -> k = 340 = step 68.
    for step in 1..=68 {
        let info = env.step(2).expect("step");
        assert_eq!(info.collided, step == 68, "step {step}");
    }
    // Same for a square (face at x = 1.85): 0.0012 + 0.005 k > 1.7 as well -> step 68.
    cfg.world.obstacles = vec![ObstacleConfig::square(2.0, 0.0, 0.15, 0.0)];
    let mut env = Env::new(&cfg, 6).expect("env");
    env.set_target([-3.0, -3.0]);
    let first = (1..=100).find(|_| env.step(2).expect("step").collided);
    assert_eq!(first, Some(68));
}

/// The empty room with one path mover going from `from` to `to` at `speed`.
fn room_with_mover(from: [f32; 2], to: [f32; 2], speed: f32) -> EnvConfig {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.world.movers.paths = vec![PathMoverConfig {
        shape: ShapeConfig::Circle { radius: 0.15 },
        waypoints: vec![from, to],
        speed,
        phase: 0.0,
    }];
    cfg
}

/// Drives straight (action 2) until the first collision; returns what it hit.
fn straight_until_hit(env: &mut Env) -> Hit {
    env.set_target([-3.0, -3.0]);
    for _ in 0..400 {
        let info = env.step(2).expect("step");
        if info.collided {
            return env.last_hit().expect("a collision says what it hit");
        }
        assert_eq!(env.last_hit(), None, "no collision, nothing hit");
    }
    panic!("no collision within 400 steps");
}

#[test]
fn a_collision_says_whether_a_mover_hit_the_robot_and_from_where() {
    // A wall and a fixed obstacle are fixed hits.
    let mut env = Env::new(&empty_room(7.0, 7.0), 5).expect("env");
    assert_eq!(straight_until_hit(&mut env), Hit::Fixed);
    let mut cfg = empty_room(7.0, 7.0);
    cfg.world.obstacles = vec![ObstacleConfig::circle(2.0, 0.0, 0.15)];
    let mut env = Env::new(&cfg, 6).expect("env");
    assert_eq!(straight_until_hit(&mut env), Hit::Fixed);
    // A mover crossing the robot's track from its left at 1 m/s runs into it ahead-left
    // (robot at (0.5 t, 0), mover at (1, 2 - t): contact near t = 1.8 s).
    let mut env = Env::new(&room_with_mover([1.0, 2.0], [1.0, -3.0], 1.0), 7).expect("env");
    match straight_until_hit(&mut env) {
        Hit::Mover {
            bearing_deg,
            closing_speed,
        } => {
            assert!((0.0..90.0).contains(&bearing_deg), "{bearing_deg}");
            assert!(closing_speed > 0.5, "it closed in: {closing_speed}");
        }
        h => panic!("expected a mover, got {h:?}"),
    }
    // A slow mover ahead going the same way is run into from behind: dead ahead, and it moves
    // away from the robot (a negative closing speed).
    let mut env = Env::new(&room_with_mover([1.0, 0.0], [3.0, 0.0], 0.1), 7).expect("env");
    match straight_until_hit(&mut env) {
        Hit::Mover {
            bearing_deg,
            closing_speed,
        } => {
            assert!(bearing_deg.abs() < 1.0, "{bearing_deg}");
            assert!((closing_speed + 0.1).abs() < 1e-3, "{closing_speed}");
        }
        h => panic!("expected a mover, got {h:?}"),
    }
    // The evaluation counts it and logs it with the attempt (one target, one attempt).
    let cfg = room_with_mover([1.0, 0.0], [3.0, 0.0], 0.1);
    let opts = EvalOptions {
        targets: 1,
        max_attempts: 1,
        ..EvalOptions::default()
    };
    let rep = evaluate(&cfg, &mut |_: &[f32]| Action::Index(2), &opts, 7).expect("eval");
    assert_eq!((rep.collisions, rep.mover_collisions), (1, 1), "{rep:?}");
    assert!(matches!(rep.attempt_log[0].hit, Some(Hit::Mover { .. })));
}

#[test]
fn truncates_at_step_limit() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.episode.max_steps = 37;
    let mut env = Env::new(&cfg, 7).expect("env");
    env.set_target([-3.0, -3.0]);
    // Action 4 (w = 4 rad/s) circles with radius 0.125 m near the centre: no collision, no reach.
    for step in 1..=37 {
        let info = env.step(4).expect("step");
        assert!(!info.terminated && !info.collided && !info.reached);
        assert_eq!(info.truncated, step == 37, "step {step}");
    }
    assert!(env.is_done());
    env.reset();
    assert_eq!(env.episode_steps(), 0);
    assert!(env.step(4).is_ok());
}

/// `episode.time_limit = "terminate"` ends the same episode at the same step, as terminated
/// (no bootstrap) instead of truncated, with the same reward.
#[test]
fn a_terminal_time_limit_terminates_instead_of_truncating() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.episode.max_steps = 37;
    let run = |cfg: &EnvConfig| {
        let mut env = Env::new(cfg, 7).expect("env");
        env.set_target([-3.0, -3.0]);
        (1..=37)
            .map(|_| env.step(4).expect("step"))
            .collect::<Vec<_>>()
    };
    let truncating = run(&cfg);
    cfg.episode.time_limit = crate::sim::TimeLimit::Terminate;
    let terminating = run(&cfg);
    for (i, (a, b)) in truncating.iter().zip(&terminating).enumerate() {
        assert_eq!(a.reward, b.reward, "step {}", i + 1);
        assert!(!b.collided && !b.reached);
        let last = i == 36;
        assert_eq!((b.terminated, b.truncated), (last, false), "step {}", i + 1);
        assert_eq!((a.terminated, a.truncated), (false, last), "step {}", i + 1);
    }
}

#[test]
fn env_rewards_match_hand_computation() {
    // 20 x 20 room, no obstacles, LiDAR range 3.5 < wall distance: no obstacle term.
    let mut cfg = empty_room(20.0, 20.0);
    cfg.episode.target_min_distance = 0.0;
    let mut env = Env::new(&cfg, 8).expect("env");
    env.set_target([0.0012, 2.0]);
    let before = env.robot_pose();
    let info = env.step(2).expect("step");
    let after = env.robot_pose();
    let d0 = (0.0012 - before.x).hypot(2.0 - before.y);
    let d1 = (0.0012 - after.x).hypot(2.0 - after.y);
    assert!(
        (info.reward as f64 - 20.0 * (d0 - d1)).abs() < 1e-5,
        "{}",
        info.reward
    );
    // Reach: target 0.21 m ahead, one 25 mm step leaves 0.185 <= 0.2: 20 * 0.025 + 200.
    let p = env.robot_pose();
    env.set_target([p.x + 0.21, p.y]);
    let info = env.step(2).expect("step");
    assert!(info.reached && !info.terminated);
    assert!((info.reward - 200.5).abs() < 1e-3, "{}", info.reward);
    // A new target was drawn and the observation shows it.
    let t = env.target();
    assert!((t[0] - (p.x + 0.21)).abs() > 1e-9 || (t[1] - p.y).abs() > 1e-9);
    assert!(
        (env.observation()[2] as f64
            - (t[0] - env.robot_pose().x).hypot(t[1] - env.robot_pose().y))
        .abs()
            < 1e-5
    );

    // Obstacle term through the env: one ray straight ahead (B1), wall at 1.0 m -> 0.975 m.
    let mut cfg = empty_room(7.0, 7.0);
    cfg.lidar = LidarConfig::paper_spec("B1").expect("B1");
    let mut env = Env::new(&cfg, 8).expect("env");
    env.set_robot_pose(pose(2.5, 0.0, 0.0));
    env.set_target([2.5, 3.0]);
    let d_before = env.ranges()[0] as f64;
    assert!((d_before - 1.0).abs() < 1e-5);
    let info = env.step(2).expect("step");
    let d_after = env.ranges()[0] as f64;
    let term = 0.5 * ((1.0 / d_after - 0.5).powi(2) - (1.0 / d_before - 0.5).powi(2));
    let g0 = 3.0;
    let g1 = (2.5 - env.robot_pose().x).hypot(3.0);
    assert!(
        (info.reward as f64 - (20.0 * (g0 - g1) - term)).abs() < 1e-4,
        "{}",
        info.reward
    );
}

/// `reward.progress_across_targets`: after a reach, `reset` measures the next step's progress from
/// the new target's distance, `carry` from the old target's distance at the reach (so that step
/// pays back 20 x the new target's distance). The reach step itself pays the same in both.
#[test]
fn progress_across_targets_reset_and_carry() {
    for mode in [ProgressAcrossTargets::Reset, ProgressAcrossTargets::Carry] {
        let mut cfg = empty_room(20.0, 20.0);
        cfg.episode.target_min_distance = 0.0;
        if let RewardConfig::Paper001 {
            progress_across_targets,
            ..
        } = &mut cfg.reward
        {
            *progress_across_targets = mode;
        }
        let mut env = Env::new(&cfg, 8).expect("env");
        let p = env.robot_pose();
        env.set_target([p.x + 0.21, p.y]);
        let info = env.step(2).expect("step");
        assert!(info.reached && !info.terminated, "{mode:?}");
        assert!(
            (info.reward - 200.5).abs() < 1e-3,
            "{mode:?}: {}",
            info.reward
        );
        let at_reach = env.robot_pose();
        let d_reach = (p.x + 0.21 - at_reach.x).hypot(p.y - at_reach.y);
        let t = env.target();
        let d_new = (t[0] - at_reach.x).hypot(t[1] - at_reach.y);
        assert!(
            d_new > 0.5,
            "{mode:?}: new target too close for the test ({d_new} m)"
        );
        let info = env.step(2).expect("step");
        let after = env.robot_pose();
        let d1 = (t[0] - after.x).hypot(t[1] - after.y);
        let expect = match mode {
            ProgressAcrossTargets::Reset => 20.0 * (d_new - d1),
            ProgressAcrossTargets::Carry => 20.0 * (d_reach - d1),
        };
        assert!(
            (info.reward as f64 - expect).abs() < 1e-3,
            "{mode:?}: reward {} vs {expect}",
            info.reward
        );
        // The step after that is ordinary progress toward the new target in both modes.
        let info = env.step(2).expect("step");
        let d2 = (t[0] - env.robot_pose().x).hypot(t[1] - env.robot_pose().y);
        assert!(
            (info.reward as f64 - 20.0 * (d1 - d2)).abs() < 1e-3,
            "{mode:?}"
        );
    }
}

#[test]
fn reward_000_through_env() {
    let mut cfg = world_cfg("random_000");
    cfg.world.random_obstacles = None;
    let mut env = Env::new(&cfg, 9).expect("env");
    env.set_robot_pose(pose(0.0, 0.0, 0.0));
    env.set_target([0.0, 3.0]);
    // Up (action 0): 0.1 m per step; reward -0.1 * remaining distance.
    let info = env.step(0).expect("step");
    assert!(
        (info.reward as f64 + 0.1 * 2.9).abs() < 1e-5,
        "{}",
        info.reward
    );
    // Reach within 0.4 m ends the episode (the point-pairs paper) with +10.
    env.set_target([0.0, 0.55]);
    let info = env.step(0).expect("step");
    assert!(info.reached && info.terminated);
    assert_eq!(info.reward, 10.0);
    // Collision with the wall: -10, terminal.
    env.reset();
    env.set_robot_pose(pose(0.0, 4.8, 0.0));
    env.set_target([0.0, -3.0]);
    let info = env.step(0).expect("step");
    assert!(info.collided && info.terminated);
    assert_eq!(info.reward, -10.0);
}

#[test]
fn invalid_action_is_an_error() {
    let mut env = Env::new(&EnvConfig::default(), 1).expect("env");
    let err = env.step(5).expect_err("5 actions only");
    assert_eq!(
        err.to_string(),
        "action 5 out of range: this robot has 5 actions"
    );
    let mut v = VecEnv::new(&EnvConfig::default(), 2, 1).expect("vec");
    assert!(v.step(&[0]).is_err());
    assert!(v.step(&[0, 9]).is_err());
}

#[test]
fn nan_pose_resets_and_is_counted() {
    let mut env = Env::new(&empty_room(7.0, 7.0), 1).expect("env");
    env.set_robot_pose(pose(f64::NAN, 0.0, 0.0));
    let info = env.step(2).expect("step");
    assert!(info.nan_reset && info.truncated && !info.terminated);
    assert!(env.observation().iter().all(|v| v.is_finite()));
    assert_eq!(env.stats().nan_resets, 1);
    env.reset();
    assert!(env.robot_pose().is_finite());
}

// ---------------------------------------------------------------------------------------------
// Determinism

fn trajectory_hash(cfg: &EnvConfig, seed: u64, steps: usize) -> u64 {
    let mut env = Env::new(cfg, seed).expect("env");
    let mut actions = SplitMix64::new(seed ^ 0xA5A5);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bits: u64| {
        for b in bits.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    for _ in 0..steps {
        let a = actions.below(env.num_actions() as u64) as u32;
        let info = env.step(a).expect("step");
        eat(info.reward.to_bits() as u64);
        for v in env.observation() {
            eat(v.to_bits() as u64);
        }
        let p = env.robot_pose();
        eat(p.x.to_bits());
        eat(p.y.to_bits());
        for m in env.world().mover_states() {
            m.iter().for_each(|v| eat(v.to_bits() as u64));
        }
        if info.terminated || info.truncated {
            env.reset();
        }
    }
    h
}

#[test]
fn same_seed_same_trajectory_hash() {
    for name in WORLDS {
        let cfg = world_cfg(name);
        let a = trajectory_hash(&cfg, 11, 1500);
        let b = trajectory_hash(&cfg, 11, 1500);
        assert_eq!(a, b, "{name}");
        assert_ne!(
            a,
            trajectory_hash(&cfg, 12, 1500),
            "{name}: seed must matter"
        );
    }
}

#[test]
fn vec_env_matches_single_envs() {
    let cfg = world_cfg("dynamic_room");
    let k = 3;
    let mut v = VecEnv::new(&cfg, k, 42).expect("vec");
    let mut singles: Vec<Env> = (0..k)
        .map(|i| Env::new(&cfg, derive_seed(42, i as u64)).expect("env"))
        .collect();
    let d = v.obs_dim();
    let mut rng = SplitMix64::new(5);
    for _ in 0..600 {
        let actions: Vec<u32> = (0..k).map(|_| rng.below(5) as u32).collect();
        v.step(&actions).expect("step");
        for (i, e) in singles.iter_mut().enumerate() {
            let info = e.step(actions[i]).expect("step");
            assert_eq!(&v.next_obs[i * d..(i + 1) * d], e.observation());
            assert_eq!(v.rewards[i].to_bits(), info.reward.to_bits());
            assert_eq!(v.terminated[i], info.terminated);
            assert_eq!(v.truncated[i], info.truncated);
            if info.terminated || info.truncated {
                assert_eq!(v.final_length[i], e.episode_steps());
                e.reset();
            } else {
                assert!(v.final_return[i].is_nan());
            }
            assert_eq!(&v.obs[i * d..(i + 1) * d], e.observation());
        }
    }
}

#[test]
fn vec_env_next_obs_is_final_obs_on_truncation() {
    let mut cfg = EnvConfig::default();
    cfg.episode.max_steps = 3;
    let mut v = VecEnv::new(&cfg, 4, 3).expect("vec");
    for step in 1..=3 {
        // Action 4: tight circles; never collides or reaches in 3 steps from the centre.
        v.step(&[4; 4]).expect("step");
        assert!(v.truncated.iter().all(|&t| t == (step == 3)));
    }
    let d = v.obs_dim();
    for i in 0..4 {
        assert_eq!(v.final_length[i], 3);
        assert!(v.final_return[i].is_finite());
        // Fresh episode: the robot is back at the start, so the goal distance differs from the
        // final observation's (the target is new as well).
        assert_ne!(&v.obs[i * d..(i + 1) * d], &v.next_obs[i * d..(i + 1) * d]);
        assert_eq!(v.envs()[i].episode_steps(), 0);
    }
}

// ---------------------------------------------------------------------------------------------
// Movers and sampling

#[test]
fn movers_stay_inside_boundary_at_constant_speed() {
    for name in ["dynamic_room", "unseen_dynamic"] {
        let cfg = world_cfg(name);
        let dt = cfg.robot.action_dt / cfg.world.movers.physics_steps_per_action as f32;
        let mut world = World::new(&cfg.world, dt, None);
        let mut rng = SplitMix64::new(77);
        for episode in 0..3 {
            world.begin_episode(&mut rng, None, 1000);
            world.add_movers(&mut rng, (0.0, 0.0, 0.15), 1000);
            assert_eq!(world.movers().len(), 4, "{name}");
            let start: Vec<_> = world.movers();
            for _ in 0..(300.0 / dt) as usize {
                world.step_physics();
                for m in world.mover_states() {
                    let margin = boundary_distance(world.boundary(), m[0] as f64, m[1] as f64);
                    // Centre at least the radius inside, less a few mm of solver penetration.
                    assert!(margin >= 0.15 - 0.01, "{name} ep {episode}: mover at {m:?}");
                    let speed = (m[2] as f64).hypot(m[3] as f64);
                    assert!((speed - 0.25).abs() < 1e-4, "{name}: speed {speed}");
                }
            }
            // They did move (300 s at 0.25 m/s).
            let end = world.movers();
            assert!(start
                .iter()
                .zip(&end)
                .all(|(a, b)| (a.x - b.x).hypot(a.y - b.y) > 0.01));
        }
    }
}

#[test]
fn path_mover_follows_its_path() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.world.movers.paths = vec![PathMoverConfig {
        shape: ShapeConfig::Circle { radius: 0.2 },
        waypoints: vec![[1.0, 1.0], [2.0, 1.0], [2.0, 2.0]],
        speed: 0.5,
        phase: 0.0,
    }];
    let dt = 0.01;
    let mut world = World::new(&cfg.world, dt, None);
    let mut rng = SplitMix64::new(1);
    world.begin_episode(&mut rng, None, 100);
    world.add_movers(&mut rng, (-3.0, -3.0, 0.15), 100);
    // After 1 s at 0.5 m/s: 0.5 m along the first segment -> (1.5, 1.0).
    for _ in 0..100 {
        world.step_physics();
    }
    let m = world.movers()[0];
    assert!(
        (m.x - 1.5).abs() < 1e-3 && (m.y - 1.0).abs() < 1e-3,
        "{m:?}"
    );
    // After 2.5 s more: 1.75 m total -> past (2, 1) by 0.75 on the second segment -> (2, 1.75).
    for _ in 0..250 {
        world.step_physics();
    }
    let m = world.movers()[0];
    assert!(
        (m.x - 2.0).abs() < 1e-3 && (m.y - 1.75).abs() < 1e-3,
        "{m:?}"
    );
    // The robot collides with it when driving into its path: ray and overlap see the mover.
    assert!(world.overlaps_colliders(2.0, 1.75, 0.15));
}

#[test]
fn interpolated_mover_overlap_matches_exact_motion() {
    // One path mover crossing the robot's position at 1 m/s; rapier steps every 50 ms and the
    // robot is checked at fifths of each step against the interpolated mover pose.
    let mut cfg = empty_room(7.0, 7.0);
    cfg.world.movers.paths = vec![PathMoverConfig {
        shape: ShapeConfig::Circle { radius: 0.15 },
        waypoints: vec![[-2.0, 0.0], [2.0, 0.0]],
        speed: 1.0,
        phase: 0.0,
    }];
    let mut world = World::new(&cfg.world, 0.05, None);
    let mut rng = SplitMix64::new(1);
    world.begin_episode(&mut rng, None, 100);
    world.add_movers(&mut rng, (0.5, 3.0, 0.15), 100);
    let (rx, ry, r) = (0.5, 0.25, 0.15f32);
    // Overlap while |x_m - 0.5| <= sqrt(0.3^2 - 0.25^2) = 0.1658, x_m(t) = -2 + t.
    let half = (0.09f64 - 0.0625).sqrt();
    let mut hits = 0;
    for step in 0..80 {
        world.step_physics();
        for k in 1..=5 {
            let frac = k as f32 / 5.0;
            let t = (step as f64 + frac as f64) * 0.05;
            let expect = ((-2.0 + t) - rx).abs() <= half;
            let got = world.robot_collides_moving(rx, ry, r, frac);
            if ((-2.0 + t - rx).abs() - half).abs() > 1e-4 {
                assert_eq!(got, expect, "t = {t}");
            }
            hits += got as u32;
        }
    }
    // 0.33 s of overlap sampled every 10 ms.
    assert!((32..=35).contains(&hits), "{hits}");
}

#[test]
fn starts_and_targets_never_overlap_obstacles() {
    for name in WORLDS {
        let cfg = world_cfg(name);
        let mut env = Env::new(&cfg, 21).expect("env");
        let r = cfg.robot.radius as f64;
        let tc = cfg.episode.target_clearance as f64;
        for _ in 0..150 {
            env.reset();
            let p = env.robot_pose();
            let t = env.target();
            let b = env.world().boundary().clone();
            assert!(boundary_distance(&b, p.x, p.y) >= r, "{name}: start {p:?}");
            assert!(
                boundary_distance(&b, t[0], t[1]) >= tc - 1e-6,
                "{name}: target {t:?}"
            );
            let fixed = env.obstacles().to_vec();
            let movers = env.movers();
            for o in fixed.iter().chain(&movers).chain(&map_views(&env)) {
                assert!(
                    point_obstacle_distance(p.x, p.y, o) > r,
                    "{name}: start {p:?} in {o:?}"
                );
                assert!(
                    point_obstacle_distance(t[0], t[1], o) >= tc - 1e-5,
                    "{name}: target {t:?} in {o:?}"
                );
            }
            let d = (t[0] - p.x).hypot(t[1] - p.y);
            assert!(d >= cfg.episode.target_min_distance as f64);
            // Later targets (after reaches) obey the same rules: force a few.
            for _ in 0..3 {
                let t = env.target();
                env.set_robot_pose(RobotPose {
                    x: t[0],
                    y: t[1],
                    theta: 0.0,
                });
                let info = env.step(0).expect("step");
                if info.terminated || info.truncated {
                    break;
                }
                let t = env.target();
                for o in env.obstacles().iter().chain(&map_views(&env)) {
                    assert!(
                        point_obstacle_distance(t[0], t[1], o) >= tc - 1e-5,
                        "{name}: {t:?}"
                    );
                }
            }
        }
        assert_eq!(env.stats().sampling_failures, 0, "{name}");
    }
}

/// With `target_max_distance`, every target (the first of an episode and each after a reach) is
/// between the least and the largest distance from the robot, clear of everything, and drawn
/// over the whole annulus, not only at one of its edges.
#[test]
fn targets_keep_within_the_largest_distance() {
    for name in WORLDS {
        let mut cfg = world_cfg(name);
        cfg.episode.target_min_distance = 0.5;
        cfg.episode.target_max_distance = Some(1.5);
        // Worlds whose episodes end on a reach draw targets after reaches too here.
        cfg.episode.on_reach = OnReach::NewTarget;
        cfg.validate().unwrap();
        let mut env = Env::new(&cfg, 8).expect("env");
        let tc = cfg.episode.target_clearance as f64;
        let (mut ds, mut after_reach) = (Vec::new(), 0);
        for _ in 0..60 {
            env.reset();
            for k in 0..4 {
                after_reach += usize::from(k > 0);
                let (p, t) = (env.robot_pose(), env.target());
                let d = (t[0] - p.x).hypot(t[1] - p.y);
                assert!(
                    (0.5 - 1e-9..=1.5 + 1e-9).contains(&d),
                    "{name}: {t:?} at {d} m"
                );
                assert!(env.world().is_clear(t[0], t[1], tc - 1e-6), "{name}: {t:?}");
                ds.push(d);
                env.set_robot_pose(RobotPose {
                    x: t[0],
                    y: t[1],
                    theta: 0.0,
                });
                let info = env.step(0).expect("step");
                if info.terminated || info.truncated || !info.reached {
                    break;
                }
            }
        }
        assert_eq!(env.stats().sampling_failures, 0, "{name}");
        assert!(
            after_reach > 0,
            "{name}: no target drawn after a reach was checked"
        );
        let near = ds.iter().filter(|d| **d < 0.9).count();
        let far = ds.iter().filter(|d| **d > 1.2).count();
        assert!(
            near > 0 && far > 0,
            "{name}: {near} near, {far} far of {}",
            ds.len()
        );
    }
}

/// A largest target distance below the least, or not positive, is refused by its key.
#[test]
fn a_target_max_distance_below_the_min_is_refused_by_name() {
    for bad in [0.5f32, 0.0, -1.0, f32::NAN] {
        let mut cfg = world_cfg("train_room");
        cfg.episode.target_max_distance = Some(bad);
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("episode.target_max_distance"), "{bad}: {e}");
    }
    let mut cfg = world_cfg("train_room");
    cfg.episode.target_min_distance = 0.0;
    cfg.episode.target_max_distance = Some(0.0);
    let e = cfg.validate().unwrap_err().to_string();
    assert!(
        e.contains("episode.target_max_distance"),
        "0 with a least of 0: {e}"
    );
    let mut cfg = world_cfg("train_room");
    cfg.episode.target_max_distance = Some(1.0);
    cfg.validate()
        .expect("equal to the least distance (1.0 m) is allowed");
}

#[test]
fn random_world_changes_every_episode() {
    let cfg = world_cfg("random_000");
    let mut env = Env::new(&cfg, 5).expect("env");
    let a = env.obstacles().to_vec();
    assert_eq!(a.len(), 30);
    env.reset();
    let b = env.obstacles().to_vec();
    assert_eq!(b.len(), 30);
    assert_ne!(a, b);
    // Rays see the regenerated obstacles (the BVH was refreshed): compare against own geometry.
    for _ in 0..20 {
        env.reset();
        let p = env.robot_pose();
        let obs: Vec<_> = env.obstacles().to_vec();
        for (d, a) in env.ranges().iter().zip(env.ray_angles()) {
            let (ux, uy) = ((*a as f64).cos(), (*a as f64).sin());
            let (hx, hy) = (p.x + ux * *d as f64, p.y + uy * *d as f64);
            if *d < 2.0 - 1e-4 {
                // The hit point lies on some surface (an obstacle or the wall).
                let on_obstacle = obs
                    .iter()
                    .any(|o| point_obstacle_distance(hx, hy, o).abs() < 1e-3);
                let on_wall = boundary_distance(env.world().boundary(), hx, hy).abs() < 1e-3;
                assert!(on_obstacle || on_wall, "hit at ({hx}, {hy}) on nothing");
            } else {
                // No return: no obstacle within range along the ray (sampled).
                for k in 1..200 {
                    let t = 2.0 * k as f64 / 200.0;
                    let (x, y) = (p.x + ux * t, p.y + uy * t);
                    assert!(obs.iter().all(|o| point_obstacle_distance(x, y, o) > -1e-3));
                }
            }
        }
    }
}

#[test]
fn room_layout_leaves_free_paths() {
    let obs = paper001_room_obstacles();
    assert_eq!(obs.len(), 12);
    let circles = obs
        .iter()
        .filter(|o| matches!(o.shape, ShapeConfig::Circle { radius } if radius == 0.15))
        .count();
    let squares = obs
        .iter()
        .filter(|o| matches!(o.shape, ShapeConfig::Rect { half_width, half_height } if half_width == 0.15 && half_height == 0.15))
        .count();
    assert_eq!(
        (circles, squares),
        (7, 5),
        "LiDAR-spec study §2.1: 7 circles, 5 squares"
    );
    for (i, a) in obs.iter().enumerate() {
        let ra = a.shape.bounding_radius();
        assert!(
            3.5 - a.x.abs().max(a.y.abs()) - ra >= 0.6,
            "obstacle {i} near a wall"
        );
        assert!(a.x.hypot(a.y) - ra >= 0.8, "obstacle {i} near the start");
        for b in &obs[i + 1..] {
            let gap = (a.x - b.x).hypot(a.y - b.y) - ra - b.shape.bounding_radius();
            assert!(gap >= 0.85, "gap {gap}");
        }
    }
    assert_eq!(world_cfg("train_room").world, WorldConfig::default());
    assert_eq!(world_cfg("train_room"), EnvConfig::default());
}

// ---------------------------------------------------------------------------------------------
// Evaluation

/// Steers toward the target using the goal bearing (last observation value).
fn homing(obs: &[f32]) -> u32 {
    let bearing = obs[obs.len() - 1];
    if bearing > 0.3 {
        4
    } else if bearing > 0.05 {
        3
    } else if bearing < -0.3 {
        0
    } else if bearing < -0.05 {
        1
    } else {
        2
    }
}

#[test]
fn evaluation_protocol_counts() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.robot.start = StartConfig::default();
    let opts = EvalOptions {
        targets: 10,
        ..EvalOptions::default()
    };
    let rep = evaluate(&cfg, &mut |o| homing(o).into(), &opts, 3).expect("eval");
    assert!(rep.completed);
    assert_eq!(rep.targets_reached, 10);
    assert_eq!(
        rep.attempts,
        rep.targets_reached + rep.collisions + rep.timeouts + rep.nan_resets
    );
    assert_eq!(rep.attempt_log.len() as u32, rep.attempts);
    assert!((rep.success_rate - 10.0 / rep.attempts as f64).abs() < 1e-12);
    let restarts = (rep.attempts - rep.targets_reached) as usize;
    assert_eq!(
        rep.trajectory.len(),
        1 + rep.total_steps as usize + restarts
    );
    let score: f64 = rep.attempt_log.iter().map(|a| a.score).sum();
    assert!((rep.total_score - score).abs() < 1e-9);
    // The score's terms add up to it (up to the f32 rounding of each step's reward), and the
    // goal term is R_g = 200 per reached target.
    let t = &rep.score_terms;
    assert!(
        (t.total() - rep.total_score).abs() < 1e-4 * rep.total_steps as f64,
        "{t:?} vs {}",
        rep.total_score
    );
    assert_eq!(t.goal, 200.0 * 10.0);
    assert!(
        t.progress > 0.0 && t.obstacle <= 0.0 && t.collision == 0.0,
        "{t:?}"
    );
    // Every reached attempt ended within 0.2 m of its target.
    for a in rep
        .attempt_log
        .iter()
        .filter(|a| a.end == AttemptEnd::Reached)
    {
        let last = rep.trajectory[a.first_point + a.steps as usize];
        assert!((last[0] - a.target[0]).hypot(last[1] - a.target[1]) <= 0.2 + 1e-4);
    }
    assert!(rep.total_score > 10.0 * 200.0 * 0.9);
    // Serialisable.
    assert!(toml::to_string(&rep.attempt_log[0]).is_ok());
}

#[test]
fn evaluation_restarts_on_collision_and_timeout() {
    // Always straight: in the room it either hits something or times out, then restarts.
    let cfg = world_cfg("train_room");
    let opts = EvalOptions {
        targets: 1,
        max_steps_per_target: 60,
        record_trajectory: true,
        max_attempts: 30,
    };
    let rep = evaluate(&cfg, &mut |_| 2.into(), &opts, 4).expect("eval");
    assert_eq!(
        rep.attempts,
        rep.targets_reached + rep.collisions + rep.timeouts
    );
    assert!(rep.collisions + rep.timeouts > 0);
    for a in &rep.attempt_log {
        match a.end {
            AttemptEnd::Timeout => assert_eq!(a.steps, 60),
            AttemptEnd::Collision => assert!(a.steps <= 60),
            _ => {}
        }
    }
    // After each restart the robot is back at the origin (the configured start).
    for w in rep.attempt_log.windows(2) {
        if w[0].end != AttemptEnd::Reached {
            let p = rep.trajectory[w[1].first_point];
            assert!(p[0].hypot(p[1]) < 1e-6, "restart at {p:?}");
            assert_eq!(w[1].first_point, w[0].first_point + w[0].steps as usize + 1);
        }
    }
}

/// `greedy_episodes` runs the env's own episodes: circling in an empty room never collides, so
/// every episode is cut at `episode.max_steps`; driving straight in the training room ends
/// episodes in collisions, and the lengths and returns are those of stepping the env by hand.
#[test]
fn greedy_episodes_follow_the_env_episode_rules() {
    let mut cfg = empty_room(7.0, 7.0);
    cfg.episode.max_steps = 37;
    let rep = greedy_episodes(&cfg, &mut |_| 4.into(), 5, 7).expect("episodes");
    assert_eq!((rep.episodes, rep.truncated, rep.collisions), (5, 5, 0));
    assert_eq!(rep.mean_len, 37.0);

    let cfg = world_cfg("train_room");
    let rep = greedy_episodes(&cfg, &mut |_| 2.into(), 6, 4).expect("episodes");
    assert_eq!(rep.episodes, 6);
    assert!(rep.collisions > 0, "{rep:?}");
    let mut env = Env::new(&cfg, 4).expect("env");
    let (mut lens, mut rets, mut collisions) = (0u64, 0.0f64, 0u32);
    for _ in 0..6 {
        loop {
            let info = env.step(2).expect("step");
            lens += 1;
            rets += info.reward as f64;
            if info.terminated || info.truncated {
                collisions += info.collided as u32;
                break;
            }
        }
        env.reset();
    }
    assert_eq!(rep.mean_len, lens as f64 / 6.0);
    assert!((rep.mean_return - rets / 6.0).abs() < 1e-9);
    assert_eq!(rep.collisions, collisions);
    assert_eq!(
        greedy_episodes(&cfg, &mut |_| 2.into(), 0, 4)
            .expect("none")
            .episodes,
        0
    );
}

#[test]
fn an_observer_sees_every_pose_of_the_trajectory_and_changes_nothing() {
    // Straight ahead in the room: collisions and time-outs, so restarts happen.
    let cfg = world_cfg("train_room");
    let opts = EvalOptions {
        targets: 1,
        max_steps_per_target: 40,
        record_trajectory: true,
        max_attempts: 6,
    };
    let plain = evaluate(&cfg, &mut |_| 2.into(), &opts, 4).expect("eval");
    let mut seen: Vec<[f32; 3]> = Vec::new();
    let (mut starts, mut restarts, mut ends) = (0u32, 0u32, Vec::new());
    let mut last_attempt = 0u32;
    let observed = evaluate_observed(&cfg, &mut |_| 2.into(), &opts, 4, &mut |env, ev| {
        let p = env.robot_pose();
        seen.push([p.x as f32, p.y as f32, p.theta as f32]);
        match ev {
            EvalEvent::Start => starts += 1,
            EvalEvent::Restart => restarts += 1,
            EvalEvent::Step { attempt, end, .. } => {
                assert!(attempt >= last_attempt, "attempts in order");
                last_attempt = attempt;
                if let Some(e) = end {
                    ends.push((attempt, e));
                }
            }
        }
    })
    .expect("eval");
    assert_eq!(observed, plain, "the observer changes nothing");
    assert_eq!(seen, plain.trajectory, "one event per trajectory point");
    assert_eq!(starts, 1);
    assert_eq!(restarts, plain.attempts - plain.targets_reached);
    let logged: Vec<(u32, AttemptEnd)> = plain
        .attempt_log
        .iter()
        .enumerate()
        .map(|(i, a)| (i as u32, a.end))
        .collect();
    assert_eq!(ends, logged);
}

// ---------------------------------------------------------------------------------------------
// LiDAR noise, dropout and mounting

/// An empty 7 x 5 m room with a 4-ray fan read as distances, the robot at (0.5, 0) facing +x.
fn sensor_room(f: impl FnOnce(&mut LidarConfig)) -> Env {
    let mut cfg = empty_room(7.0, 5.0);
    cfg.lidar = LidarConfig {
        output: LidarOutput::Distances,
        angles_deg: vec![0.0, 90.0, 180.0, -90.0],
        max_range: 10.0,
        ..LidarConfig::default()
    };
    f(&mut cfg.lidar);
    let mut env = Env::new(&cfg, 1).expect("env");
    env.set_robot_pose(pose(0.5, 0.0, 0.0));
    env
}

#[test]
fn range_noise_is_gaussian_seeded_and_leaves_the_worlds_draws_alone() {
    let exact = [3.0f64, 2.5, 4.0, 2.5];
    let mut env = sensor_room(|l| l.noise_std = 0.05);
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
    let mut first = Vec::new();
    for k in 0..2000 {
        env.set_robot_pose(pose(0.5, 0.0, 0.0));
        for (d, e) in env.ranges().iter().zip(exact) {
            let x = *d as f64 - e;
            (sum, sq, n) = (sum + x, sq + x * x, n + 1.0);
        }
        if k == 0 {
            first = env.ranges().to_vec();
        }
    }
    let (mean, std) = (sum / n, (sq / n - (sum / n).powi(2)).sqrt());
    assert!(mean.abs() < 0.004, "mean {mean}");
    assert!((std - 0.05).abs() < 0.004, "std {std}");
    // Same seed, same noise.
    let mut again = sensor_room(|l| l.noise_std = 0.05);
    again.set_robot_pose(pose(0.5, 0.0, 0.0));
    assert_eq!(again.ranges(), &first[..]);
    // The world's own draws (targets here) do not depend on the sensor's noise.
    let targets = |noise: f32| {
        let mut cfg = world_cfg("train_room");
        cfg.lidar.noise_std = noise;
        let mut e = Env::new(&cfg, 9).expect("env");
        (0..20)
            .map(|_| {
                e.reset();
                e.target()
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(targets(0.0), targets(0.1));
}

#[test]
fn dropout_reads_max_range_at_its_rate() {
    let mut env = sensor_room(|l| l.dropout = 0.3);
    let (mut dropped, mut n) = (0, 0);
    for _ in 0..3000 {
        env.set_robot_pose(pose(0.5, 0.0, 0.0));
        dropped += env.ranges().iter().filter(|&&d| d == 10.0).count();
        n += 4;
    }
    let rate = dropped as f64 / n as f64;
    assert!((rate - 0.3).abs() < 0.02, "{rate}");
}

#[test]
fn a_mounted_lidar_casts_from_its_mount_in_its_own_frame() {
    // 0.2 m ahead of the centre: the east wall is 0.2 m nearer, the west one 0.2 m farther.
    let env = sensor_room(|l| l.mount = [0.2, 0.0]);
    let r = env.ranges();
    assert!(
        (r[0] - 2.8).abs() < 1e-5 && (r[2] - 4.2).abs() < 1e-5,
        "{r:?}"
    );
    // Turned 90 degrees: its ray 0 looks north.
    let env = sensor_room(|l| l.mount_yaw_deg = 90.0);
    let r = env.ranges();
    assert!(
        (r[0] - 2.5).abs() < 1e-5 && (r[1] - 4.0).abs() < 1e-5,
        "{r:?}"
    );
    // Bad values are refused by key.
    for (f, key) in [
        (
            &(|l: &mut LidarConfig| l.noise_std = -1.0) as &dyn Fn(&mut LidarConfig),
            "lidar.noise_std",
        ),
        (&|l: &mut LidarConfig| l.dropout = 1.0, "lidar.dropout"),
        (
            &|l: &mut LidarConfig| l.mount = [f32::NAN, 0.0],
            "lidar.mount",
        ),
        (
            &|l: &mut LidarConfig| l.mount_yaw_deg = 400.0,
            "lidar.mount_yaw_deg",
        ),
    ] {
        let mut cfg = EnvConfig::default();
        f(&mut cfg.lidar);
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
}

// ---------------------------------------------------------------------------------------------
// Differential drive

fn diff_drive(cfg: &mut EnvConfig) {
    cfg.robot.model = toml::from_str("kind = \"diff_drive\"").expect("defaults");
}

#[test]
fn diff_drive_accelerates_within_its_limits_and_follows_arcs() {
    let mut cfg = empty_room(7.0, 5.0);
    diff_drive(&mut cfg);
    let mut env = Env::new(&cfg, 1).expect("env");
    assert_eq!(env.num_actions(), 3 * 5);
    env.set_robot_pose(pose(0.0, 0.0, 0.0));
    // Action 12 = linear[2] (1.0 m/s), angular[2] (0): from rest at 2 m/s^2, 5 substeps of
    // 10 ms: v = 0.02, 0.04, ..., 0.10, so the robot moves 0.003 m.
    env.step(12).expect("step");
    let p = env.robot_pose();
    // (action_dt is an f32: 0.05 is 0.0500000007.)
    assert!((p.x - 0.003).abs() < 1e-9 && p.y.abs() < 1e-12, "{p:?}");
    assert!((env.velocity().0 - 0.1).abs() < 1e-8);
    // After 0.5 s it cruises at the commanded 1 m/s.
    for _ in 0..10 {
        env.step(12).expect("step");
    }
    assert!(
        (env.velocity().0 - 1.0).abs() < 1e-12,
        "{:?}",
        env.velocity()
    );
    // Turning: angular[4] = 1.5 rad/s at 6 rad/s^2 takes 0.25 s to reach.
    for _ in 0..5 {
        env.step(14).expect("step");
    }
    assert!(
        (env.velocity().1 - 1.5).abs() < 1e-12,
        "{:?}",
        env.velocity()
    );
    // A new episode starts at rest.
    env.reset();
    assert_eq!(env.velocity(), (0.0, 0.0));
    // Commands beyond the limits are refused by key.
    let mut bad = cfg.clone();
    bad.robot.model = toml::from_str("kind = \"diff_drive\"\nlinear = [0.0, 3.0]").unwrap();
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("robot.model.linear = 3"), "{e}");
    let mut bad = cfg.clone();
    bad.robot.model = toml::from_str("kind = \"diff_drive\"\nmax_angular_accel = 0.0").unwrap();
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("robot.model.max_angular_accel"), "{e}");
}

#[test]
fn a_rectangular_robot_collides_by_its_shape_not_its_bounding_disc() {
    // A 0.6 x 0.1 m robot (bounding disc 0.305 m) facing +x toward the east wall at x = 1.5.
    let mut cfg = empty_room(3.0, 3.0);
    cfg.robot.footprint = Footprint::Rect {
        length: 0.6,
        width: 0.1,
    };
    cfg.robot.radius = 0.31;
    cfg.robot.model = RobotModel::Unicycle {
        speed: 0.5,
        angular_speeds: vec![0.0],
    };
    let mut env = Env::new(&cfg, 1).expect("env");
    // Its nose is 0.03 m from the wall: the bounding disc would already overlap it, the
    // rectangle does not; a step of 0.025 m leaves 5 mm, the next one hits.
    env.set_robot_pose(pose(1.5 - 0.33, 0.0, 0.0));
    assert!(!env.step(0).expect("step").collided);
    assert!(env.step(0).expect("step").collided);
    // Along the wall, 0.06 m from it (less than the half-length): no collision.
    let mut env = Env::new(&cfg, 1).expect("env");
    env.set_robot_pose(pose(0.0, 1.5 - 0.06, 0.0));
    assert!(!env.step(0).expect("step").collided);
    // A radius that does not contain the rectangle is refused by key.
    let mut bad = cfg.clone();
    bad.robot.radius = 0.2;
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("robot.radius") && e.contains("half-diagonal"),
        "{e}"
    );
}

#[test]
fn a_rectangular_robot_on_a_map_hits_a_cell_only_when_its_shape_does() {
    let mut cfg = world_cfg("office_map");
    cfg.robot.footprint = Footprint::Rect {
        length: 0.5,
        width: 0.2,
    };
    cfg.robot.radius = 0.27;
    cfg.robot.model = RobotModel::Unicycle {
        speed: 0.5,
        angular_speeds: vec![0.0],
    };
    // The office's east outer wall's inner face is at x = 3.9: facing it from 0.27 m (nose at
    // 0.02 m): the first step hits; turned along it, the same centre is clear.
    let mut env = Env::new(&cfg, 2).expect("env");
    env.set_robot_pose(pose(3.9 - 0.27, 1.0, 0.0));
    assert!(env.step(0).expect("step").collided);
    let mut env = Env::new(&cfg, 2).expect("env");
    env.set_robot_pose(pose(3.9 - 0.27, 1.0, std::f64::consts::FRAC_PI_2));
    assert!(!env.step(0).expect("step").collided);
}

#[test]
fn continuous_commands_drive_the_diff_drive_inside_its_box_and_match_the_grid() {
    let mut cfg = empty_room(7.0, 5.0);
    diff_drive(&mut cfg);
    // A grid command and the same continuous command give the same step, bit for bit.
    let mut a = Env::new(&cfg, 3).expect("env");
    let mut b = Env::new(&cfg, 3).expect("env");
    for _ in 0..20 {
        let ia = a.step(14).expect("grid");
        let ib = b.step_command(1.0, 1.5).expect("command");
        assert_eq!(a.robot_pose(), b.robot_pose());
        assert_eq!(ia.reward.to_bits(), ib.reward.to_bits());
        if ia.terminated || ia.truncated {
            break;
        }
    }
    // Between the grid's values too.
    let mut c = Env::new(&cfg, 3).expect("env");
    c.step_command(0.37, -0.2).expect("command");
    assert!(c.velocity().0 > 0.0 && c.velocity().1 < 0.0);
    // Outside the box, non-finite, or a robot without continuous commands: errors.
    for (v, w) in [(2.5, 0.0), (0.0, -3.5), (f64::NAN, 0.0)] {
        let e = c.step_command(v, w).unwrap_err().to_string();
        assert!(e.contains("outside the box"), "{e}");
    }
    let mut u = Env::new(&EnvConfig::default(), 1).expect("env");
    let e = u.step_command(0.1, 0.0).unwrap_err().to_string();
    assert!(e.contains("only a diff_drive robot"), "{e}");
    // The vector env: every command checked before any env steps.
    let mut v = VecEnv::new(&cfg, 2, 5).expect("vec");
    let before = v.envs()[0].robot_pose();
    assert!(v.step_commands(&[(0.5, 0.0), (9.0, 0.0)]).is_err());
    assert_eq!(v.envs()[0].robot_pose(), before);
    v.step_commands(&[(0.5, 0.0), (1.0, 0.5)])
        .expect("commands");
}

/// A policy's unit command is the box's command scaled per axis and clipped at its edges, and
/// it drives the env exactly as `step_command` with that command would.
#[test]
fn unit_commands_are_the_box_scaled_and_clipped() {
    let mut cfg = empty_room(7.0, 5.0);
    diff_drive(&mut cfg);
    let [v_max, w_max] = cfg.robot.model.command_box().expect("diff drive box");
    let mut a = Env::new(&cfg, 3).expect("env");
    let mut b = Env::new(&cfg, 3).expect("env");
    assert_eq!(
        a.unit_command([0.5, -2.0]).unwrap(),
        (0.5 * v_max as f64, -(w_max as f64))
    );
    for u in [[0.5f32, -0.25], [3.0, 1.0], [-0.1, f32::NAN]] {
        let (v, w) = a.unit_command(u).unwrap();
        let ia = a.act(Action::Unit(u)).expect("unit");
        let ib = b.step_command(v, w).expect("command");
        assert_eq!(a.robot_pose(), b.robot_pose());
        assert_eq!(ia.reward.to_bits(), ib.reward.to_bits());
    }
    // An index is a grid step; a robot without a box refuses unit commands.
    assert!(a.act(Action::Index(0)).is_ok());
    let mut u = Env::new(&EnvConfig::default(), 1).expect("env");
    let e = u.act(Action::Unit([0.0; 2])).unwrap_err().to_string();
    assert!(e.contains("only a diff_drive robot"), "{e}");
    let mut uv = VecEnv::new(&EnvConfig::default(), 2, 1).expect("vec");
    assert!(uv.step_units(&[[0.0; 2]; 2]).is_err());
    let mut v = VecEnv::new(&cfg, 2, 5).expect("vec");
    assert!(v.step_units(&[[0.0; 2]]).is_err());
    v.step_units(&[[0.5, 0.0], [1.5, -0.5]]).expect("units");
}

/// A 6 x 4 m room split by a wall from the bottom to 1 m below the top, the robot at (-2, 0)
/// facing the goal (2, 0) straight through the wall; `guide` m of guidance if given.
fn walled_room(guide: Option<f32>) -> EnvConfig {
    let mut cfg = EnvConfig::from_toml_str(
        "[world]\nboundary = { kind = \"rect\", width = 6.0, height = 4.0 }\n\
         obstacles = [ { x = 0.0, y = -0.5, shape = { kind = \"rect\", half_width = 0.1, half_height = 1.5 } } ]\n\
         [robot]\nstart = { kind = \"fixed\", x = -2.0, y = 0.0, heading_deg = 0.0 }\n",
    )
    .unwrap();
    cfg.episode.max_steps = 2000;
    cfg.episode.guide_lookahead = guide;
    cfg
}

/// The unicycle action that turns the robot most directly at `p`: a controller that sees no
/// obstacle at all.
fn head_at(env: &Env, p: [f64; 2]) -> u32 {
    let r = env.robot_pose();
    let RobotModel::Unicycle { angular_speeds, .. } = &env.config().robot.model else {
        unreachable!("the default unicycle")
    };
    let want = super::robot::wrap_angle((p[1] - r.y).atan2(p[0] - r.x) - r.theta);
    let dt = env.config().robot.action_dt as f64;
    (0..angular_speeds.len())
        .min_by(|&a, &b| {
            let err = |i: usize| (want - angular_speeds[i] as f64 * dt).abs();
            err(a).total_cmp(&err(b))
        })
        .unwrap() as u32
}

/// With a guide, the policy's target is a waypoint along the planned path: a controller that
/// only heads at what it observes gets round the wall it drives into without one. The
/// observation's goal part and the progress reward measure the waypoint; only the target
/// itself is reached.
#[test]
fn a_guided_env_leads_round_the_wall_that_an_unguided_one_drives_into() {
    let goal = [2.0, 0.0];
    let drive = |cfg: &EnvConfig| {
        let mut env = Env::new(cfg, 3).unwrap();
        env.set_target(goal);
        let (mut aims, mut progress, mut last) = (Vec::new(), Vec::new(), None);
        for _ in 0..cfg.episode.max_steps {
            let aim = env.aim();
            aims.push(aim);
            let before = (aim[0] - env.robot_pose().x).hypot(aim[1] - env.robot_pose().y);
            // The observation's goal part (distance, bearing) is the aim's.
            let m = cfg.lidar.obs_len();
            assert!((f64::from(env.observation()[m]) - before).abs() < 1e-4);
            let info = env.step(head_at(&env, aim)).unwrap();
            let after = (aim[0] - env.robot_pose().x).hypot(aim[1] - env.robot_pose().y);
            progress.push((before - after, env.last_reward_terms()));
            if info.reached || info.collided {
                last = Some(info);
                break;
            }
        }
        (
            env,
            aims,
            progress,
            last.expect("the episode ends within 2000 steps"),
        )
    };
    let (_, aims, _, plain) = drive(&walled_room(None));
    assert!(plain.collided, "unguided: {plain:?}");
    assert!(aims.iter().all(|&a| a == goal));

    let (env, aims, progress, guided) = drive(&walled_room(Some(0.5)));
    assert!(guided.reached && !guided.collided, "guided: {guided:?}");
    let p = env.robot_pose();
    assert!((p.x - goal[0]).hypot(p.y - goal[1]) <= 0.2);
    assert_eq!(env.stats().targets_reached, 1);
    assert_eq!(env.stats().unguided_targets, 0);
    // The first aim is 0.5 m along the path (less in a straight line where it bends), the
    // last the goal; the path goes over the wall's top end (y = 1).
    let d0 = (aims[0][0] + 2.0).hypot(aims[0][1]);
    assert!((0.3..=0.501).contains(&d0), "{:?} at {d0} m", aims[0]);
    assert_eq!(*aims.last().unwrap(), goal);
    assert!(aims.iter().any(|a| a[1] > 1.0), "over the wall's end");
    // Each step's progress term pays for approaching the aim it was taken towards.
    let RewardConfig::Paper001 { progress_gain, .. } = EnvConfig::default().reward else {
        unreachable!()
    };
    for (k, (closer, terms)) in progress.iter().enumerate() {
        let want = f64::from(progress_gain) * closer;
        assert!(
            (terms.progress - want).abs() < 1e-9,
            "step {k}: {terms:?} vs {want}"
        );
    }
}

/// A look-ahead within the reach distance, past the largest, or not finite, is refused by name.
#[test]
fn a_bad_guide_lookahead_is_refused_by_name() {
    for bad in [0.2f32, 0.1, -1.0, 10.5, f32::NAN, f32::INFINITY] {
        let e = walled_room(Some(bad)).validate().unwrap_err().to_string();
        assert!(
            e.contains("episode.guide_lookahead") && e.contains("reach_distance"),
            "{bad}: {e}"
        );
    }
    walled_room(Some(10.0)).validate().expect("10 m is allowed");
}
