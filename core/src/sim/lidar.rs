//! The LiDAR: ray directions, casting against the rapier world, and the three encodings
//! (the LiDAR-spec study's approach A nearest pairs and B/C fixed-angle distances, the point-pairs
//! paper's Cartesian points).

use super::caster::Fan;
use super::config::{Caster, LidarConfig, LidarOutput, ObstacleReadings};
use super::robot::RobotPose;
use super::world::World;

/// Ray set and per-step buffers (reused; no allocation per step).
#[derive(Debug, Clone)]
pub(crate) struct Lidar {
    output: LidarOutput,
    n_nearest: usize,
    max_range: f32,
    caster: Caster,
    /// Ray angles in the robot frame, rad.
    angles: Vec<f32>,
    /// (cos, sin) of each ray angle, so a step costs one sin/cos of the heading.
    local_dirs: Vec<(f32, f32)>,
    /// World-frame unit directions of the last scan, as separate x and y arrays (the caster
    /// vectorises over them).
    dir_x: Vec<f32>,
    dir_y: Vec<f32>,
    /// Last distances, one per ray, m.
    ranges: Vec<f32>,
    /// Ray indices, nearest first (approach A); scratch reused each step.
    order: Vec<u32>,
    origin: (f32, f32),
    heading: f32,
    /// (angle of ray 0, spacing), robot frame, rad, when the rays are an even fan.
    fan: Option<(f32, f32)>,
    /// `lidar.noise_std`, `lidar.dropout`, and their stream.
    noise_std: f32,
    dropout: f32,
    rng: crate::seed::SplitMix64,
    /// `lidar.mount` (m) and `lidar.mount_yaw_deg` (rad), robot frame.
    mount: (f64, f64),
    mount_yaw: f64,
}

impl Lidar {
    /// Builds the ray set of `cfg` (validated).
    /// `seed` is the env's: the noise stream is derived from it.
    pub(crate) fn new(cfg: &LidarConfig, seed: u64) -> Self {
        let angles: Vec<f32> = cfg
            .ray_angles_deg()
            .iter()
            .map(|a| (*a as f64).to_radians() as f32)
            .collect();
        let local_dirs = angles
            .iter()
            .map(|a| ((*a as f64).cos() as f32, (*a as f64).sin() as f32))
            .collect();
        let n = angles.len();
        // An even fan (as `num_rays` over `fov_deg` makes, checked rather than assumed, so an
        // explicit list that happens to be even qualifies too).
        let fan = (n >= 2)
            .then(|| {
                let step = (angles[n - 1] as f64 - angles[0] as f64) / (n - 1) as f64;
                let even = angles
                    .iter()
                    .enumerate()
                    .all(|(i, &a)| (a as f64 - (angles[0] as f64 + step * i as f64)).abs() < 1e-6);
                (even && step > 0.0).then_some((angles[0], step as f32))
            })
            .flatten();
        Self {
            output: cfg.output,
            n_nearest: cfg.n_nearest as usize,
            max_range: cfg.max_range,
            caster: cfg.caster,
            angles,
            local_dirs,
            dir_x: vec![1.0; n],
            dir_y: vec![0.0; n],
            ranges: vec![cfg.max_range; n],
            order: (0..n as u32).collect(),
            origin: (0.0, 0.0),
            heading: 0.0,
            fan,
            noise_std: cfg.noise_std,
            dropout: cfg.dropout,
            rng: crate::seed::SplitMix64::new(crate::seed::derive_seed(
                seed,
                crate::seed::stream::SENSOR,
            )),
            mount: (cfg.mount[0] as f64, cfg.mount[1] as f64),
            mount_yaw: (cfg.mount_yaw_deg as f64).to_radians(),
        }
    }

    /// Casts every ray from the robot centre.
    pub(crate) fn scan(&mut self, world: &World, pose: &RobotPose) {
        // The sensor's pose: the robot's, moved by the mount (the default mount is the identity,
        // and adds exact zeros).
        let pose = &if self.mount == (0.0, 0.0) && self.mount_yaw == 0.0 {
            *pose
        } else {
            let (s, c) = pose.theta.sin_cos();
            RobotPose {
                x: pose.x + c * self.mount.0 - s * self.mount.1,
                y: pose.y + s * self.mount.0 + c * self.mount.1,
                theta: pose.theta + self.mount_yaw,
            }
        };
        let (s, c) = pose.theta.sin_cos();
        let (s, c) = (s as f32, c as f32);
        for ((wx, wy), l) in self
            .dir_x
            .iter_mut()
            .zip(&mut self.dir_y)
            .zip(&self.local_dirs)
        {
            // Rotate the local direction by the heading; renormalise against f32 drift so that
            // the time of impact stays a distance in metres.
            let (x, y) = (c * l.0 - s * l.1, s * l.0 + c * l.1);
            let n = (x * x + y * y).sqrt();
            (*wx, *wy) = (x / n, y / n);
        }
        self.origin = (pose.x as f32, pose.y as f32);
        self.heading = pose.theta as f32;
        let fan = self.fan.map(|(a0, step)| Fan {
            first: (pose.theta + a0 as f64) as f32,
            step,
            n: self.ranges.len(),
        });
        world.cast_rays(
            self.caster,
            self.origin,
            &self.dir_x,
            &self.dir_y,
            self.max_range,
            fan,
            &mut self.ranges,
        );
        if self.noise_std > 0.0 || self.dropout > 0.0 {
            self.corrupt();
        }
        if self.output == LidarOutput::Nearest {
            self.sort_nearest();
        }
    }

    /// Dropout, then Gaussian noise (Box-Muller), per ray, clamped to [0, max_range].
    fn corrupt(&mut self) {
        let max = self.max_range;
        for r in self.ranges.iter_mut() {
            if self.dropout > 0.0 && self.rng.next_f64() < self.dropout as f64 {
                *r = max;
                continue;
            }
            if self.noise_std > 0.0 {
                let u1 = 1.0 - self.rng.next_f64();
                let u2 = self.rng.next_f64();
                let n = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                *r = (*r as f64 + self.noise_std as f64 * n).clamp(0.0, max as f64) as f32;
            }
        }
    }

    /// Puts the `n_nearest` nearest ray indices first, ordered by (distance, index).
    fn sort_nearest(&mut self) {
        let ranges = &self.ranges;
        let key = |i: &u32| (ranges[*i as usize], *i);
        let cmp = |a: &u32, b: &u32| {
            let (da, ia) = key(a);
            let (db, ib) = key(b);
            da.total_cmp(&db).then(ia.cmp(&ib))
        };
        let n = self.n_nearest.min(self.order.len());
        if n < self.order.len() {
            self.order.select_nth_unstable_by(n - 1, cmp);
        }
        self.order[..n].sort_unstable_by(cmp);
    }

    /// Writes the LiDAR part of the observation (length `obs_len`).
    ///
    /// Units: distances m, angles rad in the robot frame, points m in the robot frame (world-
    /// aligned for the holonomic robot). No normalisation.
    pub(crate) fn encode(&self, out: &mut [f32]) {
        match self.output {
            LidarOutput::Nearest => {
                for (k, &i) in self.order[..self.n_nearest].iter().enumerate() {
                    out[2 * k] = self.ranges[i as usize];
                    out[2 * k + 1] = self.angles[i as usize];
                }
            }
            LidarOutput::Distances => out[..self.ranges.len()].copy_from_slice(&self.ranges),
            LidarOutput::Points => {
                for (k, (&d, &(c, s))) in self.ranges.iter().zip(&self.local_dirs).enumerate() {
                    out[2 * k] = d * c;
                    out[2 * k + 1] = d * s;
                }
            }
        }
    }

    /// The distances the LiDAR-spec study's obstacle sum runs over (see `ObstacleReadings`).
    pub(crate) fn readings(&self, which: ObstacleReadings, out: &mut Vec<f32>) {
        out.clear();
        match (which, self.output) {
            (ObstacleReadings::Observed, LidarOutput::Nearest) => {
                out.extend(
                    self.order[..self.n_nearest]
                        .iter()
                        .map(|&i| self.ranges[i as usize]),
                );
            }
            _ => out.extend_from_slice(&self.ranges),
        }
    }

    /// Last distances, one per ray, m.
    pub(crate) fn ranges(&self) -> &[f32] {
        &self.ranges
    }

    /// Ray angles, rad, robot frame.
    pub(crate) fn angles(&self) -> &[f32] {
        &self.angles
    }

    /// World-frame end points of the last scan's rays (hit point or max-range point).
    pub(crate) fn endpoints(&self) -> Vec<[f32; 2]> {
        self.dir_x
            .iter()
            .zip(&self.dir_y)
            .zip(&self.ranges)
            .map(|((x, y), r)| [self.origin.0 + r * x, self.origin.1 + r * y])
            .collect()
    }
}
