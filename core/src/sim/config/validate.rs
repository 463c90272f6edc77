//! Validation of an [`EnvConfig`]: every value is range-checked, in schema order, and the first
//! failure names the key and the value (`lidar.n_nearest = 24: must be 1..=23`).

use super::episode::MAX_SAMPLING_ATTEMPTS;
use super::lidar::MAX_RAYS;
use super::world::{MAX_MOVERS, MAX_OBSTACLES, MAX_WAYPOINTS};
use super::{
    BoundaryConfig, EnvConfig, LidarOutput, RewardConfig, RobotModel, ShapeConfig, StartConfig,
};
use crate::config::invalid::{ensure, InvalidValue};
use crate::sim::map::{MapError, OccupancyGrid};
use crate::sim::SimError;
use std::path::Path;
use std::sync::Arc;

/// A finite value in `(0, max]`, `unit` naming the range's unit ("m", "s").
fn in_range(key: impl Into<String>, v: f32, max: f32, unit: &str) -> Result<(), InvalidValue> {
    ensure(
        v.is_finite() && v > 0.0 && v <= max,
        key,
        v,
        format!("must be in (0, {max}] {unit}"),
    )
}

/// A finite value >= 0 m.
fn non_negative_m(key: impl Into<String>, v: f32) -> Result<(), InvalidValue> {
    ensure(v.is_finite() && v >= 0.0, key, v, "must be >= 0 m")
}

/// A finite value.
fn finite(key: impl Into<String>, v: f32) -> Result<(), InvalidValue> {
    ensure(v.is_finite(), key, v, "must be finite")
}

/// Every size of a shape in (0, 10] m; `key` is the shape's own key.
fn shape(key: &str, s: &ShapeConfig) -> Result<(), InvalidValue> {
    match *s {
        ShapeConfig::Circle { radius } => in_range(format!("{key}.radius"), radius, 10.0, "m"),
        ShapeConfig::Rect {
            half_width,
            half_height,
        } => {
            in_range(format!("{key}.half_width"), half_width, 10.0, "m")?;
            in_range(format!("{key}.half_height"), half_height, 10.0, "m")
        }
    }
}

/// A point inside `boundary` (no margin), written as `value` in the error.
fn inside(
    boundary: &BoundaryConfig,
    key: String,
    (x, y): (f32, f32),
    value: String,
) -> Result<(), InvalidValue> {
    let ok = x.is_finite() && y.is_finite() && boundary.contains(x as f64, y as f64, 0.0);
    ensure(ok, key, value, "must lie inside the boundary")
}

impl EnvConfig {
    /// Loads `world.set` (shared within the process; every member checked as this config's
    /// world); `None` without a set.
    pub fn open_set(&self) -> Result<Option<crate::sim::set::WorldSet>, SimError> {
        match &self.world.set {
            Some(dir) => Ok(Some(crate::sim::set::open(self, Path::new(dir))?)),
            None => Ok(None),
        }
    }

    /// Loads `world.map` (shared within the process) and checks that the robot fits somewhere
    /// in it and, with bouncers, that rapier can hold it; `None` without a map.
    pub fn open_map(&self) -> Result<Option<Arc<OccupancyGrid>>, SimError> {
        let Some(path) = &self.world.map else {
            return Ok(None);
        };
        let path = Path::new(path);
        let m = OccupancyGrid::open(path)?;
        let radius = self.robot.radius as f64;
        if m.place_for(radius).is_none() {
            return Err(MapError::NoRoom {
                map: path.to_path_buf(),
                radius,
                widest: m.widest_free_radius(),
            }
            .into());
        }
        if self.world.movers.bouncers.count > 0 {
            let n = m.rectangles().len();
            ensure(
                n <= MAX_OBSTACLES,
                "world.movers.bouncers.count",
                self.world.movers.bouncers.count,
                format!(
                    "bouncers need the map as rapier colliders, and {} makes {n} rectangles (at most {MAX_OBSTACLES}): use a coarser map or path movers",
                    path.display()
                ),
            )?;
        }
        Ok(Some(m))
    }

    /// Checks every value; the error names the key and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        self.validate_world()?;
        self.validate_robot()?;
        self.validate_lidar()?;
        self.validate_reward()?;
        self.validate_episode()?;
        self.observation.validate()?;
        Ok(())
    }

    fn validate_world(&self) -> Result<(), InvalidValue> {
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
                    in_range(format!("world.boundary.{k}"), v, 1000.0, "m")?;
                }
            }
            BoundaryConfig::Circle { radius, segments } => {
                in_range("world.boundary.radius", radius, 500.0, "m")?;
                ensure(
                    (16..=65_536).contains(&segments),
                    "world.boundary.segments",
                    segments,
                    "must be 16..=65536",
                )?;
            }
            BoundaryConfig::None => ensure(
                w.map.is_some() || w.set.is_some(),
                "world.boundary.kind",
                "\"none\"",
                "needs world.map (the map's edge is then the boundary) or world.set",
            )?,
        }
        if let Some(s) = &w.set {
            ensure(
                !s.trim().is_empty(),
                "world.set",
                format!("{s:?}"),
                "must name a folder of world files",
            )?;
            ensure(
                w.map.is_none(),
                "world.map",
                format!("{:?}", w.map.as_deref().unwrap_or_default()),
                "a world set's members give their own maps: set world.map or world.set, not both",
            )?;
            ensure(
                w.obstacles.is_empty(),
                "world.obstacles",
                format!("[{} obstacles]", w.obstacles.len()),
                "a world set's members give their own obstacles: leave world.obstacles empty",
            )?;
        }
        if let Some(m) = &w.map {
            ensure(
                !m.trim().is_empty(),
                "world.map",
                format!("{m:?}"),
                "must name a map YAML file",
            )?;
        }
        ensure(
            w.obstacles.len() <= MAX_OBSTACLES,
            "world.obstacles",
            w.obstacles.len(),
            format!("at most {MAX_OBSTACLES} obstacles"),
        )?;
        for (i, o) in w.obstacles.iter().enumerate() {
            let key = format!("world.obstacles[{i}]");
            shape(&format!("{key}.shape"), &o.shape)?;
            finite(format!("{key}.angle_deg"), o.angle_deg)?;
            inside(
                &w.boundary,
                format!("{key}.(x, y)"),
                (o.x, o.y),
                format!("({}, {})", o.x, o.y),
            )?;
        }
        if let Some(r) = &w.random_obstacles {
            ensure(
                r.count as usize <= MAX_OBSTACLES,
                "world.random_obstacles.count",
                r.count,
                format!("must be <= {MAX_OBSTACLES}"),
            )?;
            ensure(
                !r.shapes.is_empty(),
                "world.random_obstacles.shapes",
                "[]",
                "needs at least one shape",
            )?;
            for (i, s) in r.shapes.iter().enumerate() {
                shape(&format!("world.random_obstacles.shapes[{i}]"), s)?;
            }
            non_negative_m("world.random_obstacles.min_gap", r.min_gap)?;
            non_negative_m("world.random_obstacles.wall_gap", r.wall_gap)?;
        }
        let psteps = w.movers.physics_steps_per_action;
        ensure(
            psteps != 0 && self.robot.substeps.is_multiple_of(psteps),
            "world.movers.physics_steps_per_action",
            psteps,
            format!(
                "must be >= 1 and divide robot.substeps = {}",
                self.robot.substeps
            ),
        )?;
        let sub_dt = self.robot.action_dt / psteps as f32;
        let b = &w.movers.bouncers;
        ensure(
            b.count as usize <= MAX_MOVERS,
            "world.movers.bouncers.count",
            b.count,
            format!("must be <= {MAX_MOVERS}"),
        )?;
        ensure(
            w.movers.paths.len() <= MAX_MOVERS,
            "world.movers.paths",
            w.movers.paths.len(),
            format!("at most {MAX_MOVERS} path movers"),
        )?;
        shape("world.movers.bouncers.shape", &b.shape)?;
        non_negative_m("world.movers.bouncers.start_clearance", b.start_clearance)?;
        // No tunnelling: per physics step a mover must move less than half its smallest size.
        let mover_speed = |key: String, speed: f32, shape: &ShapeConfig| {
            let half = shape.min_half_size();
            ensure(
                speed.is_finite() && speed >= 0.0 && speed * sub_dt < half,
                key,
                speed,
                format!("must be >= 0 and move less than {half} m per physics step of {sub_dt} s"),
            )
        };
        mover_speed("world.movers.bouncers.speed".into(), b.speed, &b.shape)?;
        for (i, p) in w.movers.paths.iter().enumerate() {
            let key = format!("world.movers.paths[{i}]");
            shape(&format!("{key}.shape"), &p.shape)?;
            mover_speed(format!("{key}.speed"), p.speed, &p.shape)?;
            ensure(
                (2..=MAX_WAYPOINTS).contains(&p.waypoints.len()),
                format!("{key}.waypoints"),
                p.waypoints.len(),
                format!("needs 2..={MAX_WAYPOINTS} waypoints"),
            )?;
            for (j, wp) in p.waypoints.iter().enumerate() {
                inside(
                    &w.boundary,
                    format!("{key}.waypoints[{j}]"),
                    (wp[0], wp[1]),
                    format!("[{}, {}]", wp[0], wp[1]),
                )?;
            }
            ensure(
                p.phase.is_finite() && (0.0..=1.0).contains(&p.phase),
                format!("{key}.phase"),
                p.phase,
                "must be in [0, 1]",
            )?;
        }
        Ok(())
    }

    fn validate_robot(&self) -> Result<(), InvalidValue> {
        let r = &self.robot;
        in_range("robot.radius", r.radius, 5.0, "m")?;
        in_range("robot.action_dt", r.action_dt, 10.0, "s")?;
        ensure(
            (1..=1000).contains(&r.substeps),
            "robot.substeps",
            r.substeps,
            "must be 1..=1000",
        )?;
        if let super::Footprint::Rect { length, width } = r.footprint {
            in_range("robot.footprint.length", length, 10.0, "m")?;
            in_range("robot.footprint.width", width, 10.0, "m")?;
            let half_diagonal = 0.5 * length.hypot(width);
            ensure(
                r.radius >= half_diagonal,
                "robot.radius",
                r.radius,
                format!(
                    "with a rect footprint, must contain it: at least its half-diagonal {half_diagonal} m"
                ),
            )?;
        }
        let speed = r.model.speed();
        // No tunnelling: the robot moves less than its radius between two overlap checks.
        let per_sub = speed * r.action_dt / r.substeps as f32;
        ensure(
            speed.is_finite() && speed >= 0.0 && per_sub < r.radius,
            if matches!(r.model, RobotModel::DiffDrive { .. }) {
                "robot.model.max_linear"
            } else {
                "robot.model.speed"
            },
            speed,
            format!(
                "must be >= 0 and move less than robot.radius = {} m per substep (now {per_sub} m)",
                r.radius
            ),
        )?;
        if let RobotModel::DiffDrive {
            linear,
            angular,
            max_linear,
            max_angular,
            max_linear_accel,
            max_angular_accel,
        } = &r.model
        {
            in_range("robot.model.max_angular", *max_angular, 1000.0, "rad/s")?;
            in_range(
                "robot.model.max_linear_accel",
                *max_linear_accel,
                1000.0,
                "m/s^2",
            )?;
            in_range(
                "robot.model.max_angular_accel",
                *max_angular_accel,
                10_000.0,
                "rad/s^2",
            )?;
            ensure(
                !linear.is_empty() && !angular.is_empty() && linear.len() * angular.len() <= 1024,
                "robot.model.linear",
                format!("{} x {} commands", linear.len(), angular.len()),
                "needs 1..=1024 commands (linear x angular)",
            )?;
            if let Some(v) = linear
                .iter()
                .find(|v| !(v.is_finite() && v.abs() <= *max_linear))
            {
                return Err(InvalidValue::new(
                    "robot.model.linear",
                    v,
                    format!("each must be within max_linear = {max_linear} m/s"),
                ));
            }
            if let Some(w) = angular
                .iter()
                .find(|w| !(w.is_finite() && w.abs() <= *max_angular))
            {
                return Err(InvalidValue::new(
                    "robot.model.angular",
                    w,
                    format!("each must be within max_angular = {max_angular} rad/s"),
                ));
            }
        }
        if let RobotModel::Unicycle { angular_speeds, .. } = &r.model {
            ensure(
                (1..=256).contains(&angular_speeds.len()),
                "robot.model.angular_speeds",
                angular_speeds.len(),
                "needs 1..=256 actions",
            )?;
            if let Some(w) = angular_speeds
                .iter()
                .find(|w| !w.is_finite() || w.abs() > 1000.0)
            {
                return Err(InvalidValue::new(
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
                ensure(
                    x.is_finite() && y.is_finite() && inside,
                    "robot.start.(x, y)",
                    format!("({x}, {y})"),
                    "must lie inside the boundary with the robot radius to spare",
                )?;
                if let Some(h) = heading_deg {
                    finite("robot.start.heading_deg", h)?;
                }
            }
            StartConfig::Uniform { clearance } => ensure(
                clearance.is_finite() && clearance > r.radius,
                "robot.start.clearance",
                clearance,
                format!("must exceed robot.radius = {}", r.radius),
            )?,
        }
        Ok(())
    }

    fn validate_lidar(&self) -> Result<(), InvalidValue> {
        let l = &self.lidar;
        in_range("lidar.max_range", l.max_range, 1000.0, "m")?;
        if l.angles_deg.is_empty() {
            ensure(
                (1..=MAX_RAYS).contains(&l.num_rays),
                "lidar.num_rays",
                l.num_rays,
                format!("must be 1..={MAX_RAYS}"),
            )?;
            in_range("lidar.fov_deg", l.fov_deg, 360.0, "degrees")?;
        } else {
            ensure(
                l.angles_deg.len() <= MAX_RAYS as usize,
                "lidar.angles_deg",
                l.angles_deg.len(),
                format!("at most {MAX_RAYS} rays"),
            )?;
            if let Some(a) = l
                .angles_deg
                .iter()
                .find(|a| !(a.is_finite() && a.abs() <= 180.0))
            {
                return Err(InvalidValue::new(
                    "lidar.angles_deg",
                    a,
                    "each angle must be in [-180, 180] degrees",
                ));
            }
        }
        ensure(
            l.noise_std.is_finite() && (0.0..=10.0).contains(&l.noise_std),
            "lidar.noise_std",
            l.noise_std,
            "must be in [0, 10] m",
        )?;
        ensure(
            l.dropout.is_finite() && (0.0..1.0).contains(&l.dropout),
            "lidar.dropout",
            l.dropout,
            "must be a probability in [0, 1)",
        )?;
        ensure(
            l.mount.iter().all(|v| v.is_finite() && v.abs() <= 10.0),
            "lidar.mount",
            format!("{:?}", l.mount),
            "each coordinate must be in [-10, 10] m",
        )?;
        ensure(
            l.mount_yaw_deg.is_finite() && l.mount_yaw_deg.abs() <= 180.0,
            "lidar.mount_yaw_deg",
            l.mount_yaw_deg,
            "must be in [-180, 180] degrees",
        )?;
        let rays = l.num_cast_rays() as u32;
        ensure(
            l.output != LidarOutput::Nearest || (1..=rays).contains(&l.n_nearest),
            "lidar.n_nearest",
            l.n_nearest,
            format!("must be 1..={rays}"),
        )
    }

    fn validate_reward(&self) -> Result<(), InvalidValue> {
        match self.reward {
            RewardConfig::Paper001 {
                progress_gain,
                reach_bonus,
                d_col,
                collision_reward,
                ..
            } => {
                finite("reward.progress_gain", progress_gain)?;
                finite("reward.reach_bonus", reach_bonus)?;
                finite("reward.collision_reward", collision_reward)?;
                ensure(
                    d_col.is_finite() && d_col > 0.0,
                    "reward.d_col",
                    d_col,
                    "must be > 0 m",
                )
            }
            RewardConfig::Paper000 {
                reach_reward,
                distance_gain,
                collision_reward,
            } => {
                finite("reward.reach_reward", reach_reward)?;
                finite("reward.distance_gain", distance_gain)?;
                finite("reward.collision_reward", collision_reward)
            }
        }
    }

    fn validate_episode(&self) -> Result<(), InvalidValue> {
        let e = &self.episode;
        ensure(
            e.max_steps != 0,
            "episode.max_steps",
            e.max_steps,
            "must be >= 1",
        )?;
        ensure(
            e.reach_distance.is_finite() && e.reach_distance > 0.0,
            "episode.reach_distance",
            e.reach_distance,
            "must be > 0 m",
        )?;
        non_negative_m("episode.target_clearance", e.target_clearance)?;
        non_negative_m("episode.target_min_distance", e.target_min_distance)?;
        if let Some(d) = e.target_max_distance {
            ensure(
                d.is_finite() && d > 0.0 && d >= e.target_min_distance,
                "episode.target_max_distance",
                d,
                "must be > 0 m and >= episode.target_min_distance",
            )?;
        }
        if let Some(m) = e.guide_lookahead {
            let max = crate::sim::guide::MAX_GUIDE_LOOKAHEAD_M;
            ensure(
                m.is_finite() && m > e.reach_distance && f64::from(m) <= max,
                "episode.guide_lookahead",
                m,
                format!("must be longer than episode.reach_distance and at most {max} m"),
            )?;
        }
        ensure(
            (1..=MAX_SAMPLING_ATTEMPTS).contains(&e.max_sampling_attempts),
            "episode.max_sampling_attempts",
            e.max_sampling_attempts,
            format!("must be 1..={MAX_SAMPLING_ATTEMPTS}"),
        )
    }
}
