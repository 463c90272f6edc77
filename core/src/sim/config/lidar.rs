//! `[env.lidar]`: the LiDAR's rays and how their distances become observation values.

use serde::{Deserialize, Serialize};

/// How ray distances become the LiDAR part of the observation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LidarOutput {
    /// LiDAR-spec study approach A (§2.5.1): the `n_nearest` smallest distances with their ray
    /// angles, as pairs `(d_1, phi_1, d_2, phi_2, ...)`, nearest first, ties broken by ray index; m
    /// = 2n.
    Nearest,
    /// LiDAR-spec study approaches B/C (§2.5.2-3): one distance per ray, in ray order; m = rays.
    Distances,
    /// Point-pairs paper (§2.1): one robot-frame point `(x_i, y_i) = d_i (cos phi_i, sin phi_i)`
    /// per ray; a ray without return gives the point at maximum range, so m stays constant; m = 2
    /// rays.
    Points,
}

/// Which ray caster computes the LiDAR's distances. Both give the same readings within 0.1 mm
/// (`sim::caster::TOLERANCE_M`, checked against every world in `configs/worlds` by the tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Caster {
    /// Exact casts against the world's primitive shapes, vectorised over the rays of a scan
    /// (`sim::caster`; default, several times faster, docs/benchmarks.md "Simulation").
    #[default]
    Shapes,
    /// rapier's `QueryPipeline::cast_ray`, one ray at a time: the reference.
    Rapier,
}

/// Most rays of one LiDAR (`lidar.num_rays`, `lidar.angles_deg`): 4096 casts per step per env
/// already dominate a step, and the observation (up to 2 values per ray) sizes the network input.
pub const MAX_RAYS: u32 = 4096;

/// The LiDAR: ray angles and output encoding. Rays start at the robot centre, so distances are
/// centre-to-surface, metres, capped at `max_range`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    /// Output encoding (default `nearest`, approach A).
    pub output: LidarOutput,
    /// Explicit ray angles, degrees in the robot frame (LiDAR-spec study B/C lists). When empty
    /// (default) the rays are a fan of `num_rays` over `fov_deg`.
    pub angles_deg: Vec<f32>,
    /// Number of rays of the fan, 1..=[`MAX_RAYS`] (default 23, approach A).
    pub num_rays: u32,
    /// Fan width, degrees (default 180: -90..+90 with both ends, spacing fov/(n-1) = 8.18 deg for
    /// approach A). At 360 the rays are spaced 360/n starting at -180 (no duplicate end ray).
    pub fov_deg: f32,
    /// For `nearest`: how many nearest readings (n = 1..5 for A1..A5; default 1).
    pub n_nearest: u32,
    /// Maximum range, m (default 3.5; neither paper states it. It must exceed the LiDAR-spec
    /// study's d_col = 2 m so the potential-field terms see every obstacle they penalise).
    pub max_range: f32,
    /// Ray caster (default `shapes`; `rapier` is the reference implementation).
    pub caster: Caster,
    /// Gaussian range noise: the standard deviation added to every reading, m, the result
    /// clamped to [0, `max_range`] (default 0: exact readings). Drawn from the env's own sensor
    /// stream (`seed::stream::SENSOR`), so a seed fixes it and the world's draws are unchanged.
    #[serde(skip_serializing_if = "is_zero")]
    pub noise_std: f32,
    /// Probability that a ray returns nothing and reads `max_range` (default 0), drawn per ray
    /// and scan from the same stream.
    #[serde(skip_serializing_if = "is_zero")]
    pub dropout: f32,
    /// Where the LiDAR sits on the robot: `[x, y]` in the robot frame, m (default `[0, 0]`, the
    /// centre). Rays start there.
    #[serde(skip_serializing_if = "is_origin")]
    pub mount: [f32; 2],
    /// The LiDAR's yaw on the robot, degrees counter-clockwise (default 0); ray angles in the
    /// observation are in the LiDAR's frame.
    #[serde(skip_serializing_if = "is_zero")]
    pub mount_yaw_deg: f32,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}
fn is_origin(v: &[f32; 2]) -> bool {
    v[0] == 0.0 && v[1] == 0.0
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
            caster: Caster::Shapes,
            noise_std: 0.0,
            dropout: 0.0,
            mount: [0.0, 0.0],
            mount_yaw_deg: 0.0,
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

    /// Length of the LiDAR part of the observation (the LiDAR-spec study's m).
    pub fn obs_len(&self) -> usize {
        match self.output {
            LidarOutput::Nearest => 2 * self.n_nearest as usize,
            LidarOutput::Distances => self.num_cast_rays(),
            LidarOutput::Points => 2 * self.num_cast_rays(),
        }
    }
}
