//! What a picture of a world shows, independent of how it is drawn: the world's snapshot
//! (`WorldView`: boundary, obstacles, movers), the framing both figures and animations use, the
//! outlines of shapes, and the palette. The figures (`draw.rs`, plotters) and the GIF animations
//! (`animate.rs`, an own canvas) both draw from here, so a frame and a figure of one world match.

use navfleet_core::sim::{BoundaryConfig, Env, Footprint, ObstacleView, RobotPose, ShapeConfig};

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rgb(pub(crate) u8, pub(crate) u8, pub(crate) u8);

/// What of a world to draw (a snapshot, independent of the env).
#[derive(Debug, Clone)]
pub(crate) struct WorldView {
    /// The boundary.
    pub(crate) boundary: BoundaryConfig,
    /// Fixed obstacles (a map's blocked cells first, as merged rectangles).
    pub(crate) obstacles: Vec<ObstacleView>,
    /// Movers at their poses.
    pub(crate) movers: Vec<ObstacleView>,
    /// The map's extent `[x0, y0, x1, y1]` (m), for worlds with an occupancy-grid map.
    pub(crate) map_bounds: Option<[f64; 4]>,
}

impl WorldView {
    /// Snapshot of `env`'s world.
    pub(crate) fn of(env: &Env) -> Self {
        // A map's blocked cells are drawn as the obstacles they are: its merged rectangles.
        let mut obstacles: Vec<ObstacleView> = env
            .world()
            .map()
            .map(|m| {
                m.rectangles()
                    .iter()
                    .map(|&(x, y, hx, hy)| ObstacleView {
                        shape: ShapeConfig::Rect {
                            half_width: hx as f32,
                            half_height: hy as f32,
                        },
                        x: x as f32,
                        y: y as f32,
                        angle: 0.0,
                        moving: false,
                    })
                    .collect()
            })
            .unwrap_or_default();
        obstacles.extend_from_slice(env.obstacles());
        Self {
            boundary: env.world().boundary().clone(),
            obstacles,
            movers: env.movers(),
            map_bounds: env.world().map().map(|m| m.bounds()),
        }
    }

    /// Half extents (x, y) in metres of what a `pw` x `ph` pixel plotting area centred on the
    /// origin shows: the whole world plus a small margin, at equal x and y scales (figures and
    /// animations frame a world alike).
    pub(crate) fn shown_half_extent(&self, pw: f64, ph: f64) -> (f64, f64) {
        let (hx, hy) = self.half_extent();
        let pad = 0.05 * hx.max(hy) + 0.1;
        let (ex, ey) = (hx + pad, hy + pad);
        if ex / ey < pw / ph {
            (ey * pw / ph, ey)
        } else {
            (ex, ex * ph / pw)
        }
    }

    /// The boundary's outline, a closed polygon (first point not repeated), m.
    pub(crate) fn boundary_outline(&self) -> Vec<(f64, f64)> {
        match self.boundary {
            BoundaryConfig::Rect { width, height, .. } => {
                let (hw, hh) = (width as f64 / 2.0, height as f64 / 2.0);
                vec![(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
            }
            BoundaryConfig::Circle { radius, .. } => circle_points(0.0, 0.0, radius as f64, 256),
            BoundaryConfig::None => {
                let [x0, y0, x1, y1] = self.map_bounds.unwrap_or_default();
                vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            }
        }
    }

    /// Half extents of the boundary (x, y), m.
    pub(crate) fn half_extent(&self) -> (f64, f64) {
        match self.boundary {
            BoundaryConfig::Rect { width, height, .. } => (width as f64 / 2.0, height as f64 / 2.0),
            BoundaryConfig::Circle { radius, .. } => (radius as f64, radius as f64),
            // Framing is centred on the origin: the map's farthest edge on each axis.
            BoundaryConfig::None => {
                let [x0, y0, x1, y1] = self.map_bounds.unwrap_or_default();
                (x0.abs().max(x1.abs()), y0.abs().max(y1.abs()))
            }
        }
    }
}

/// Points of a circle of radius `r` around (`x`, `y`), `n` of them, counter-clockwise.
pub(crate) fn circle_points(x: f64, y: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            (x + r * a.cos(), y + r * a.sin())
        })
        .collect()
}

/// The robot's outline at `pose`: the disc of `radius`, or its rotated rectangle.
pub(crate) fn robot_outline(pose: RobotPose, radius: f64, footprint: Footprint) -> Vec<(f64, f64)> {
    match footprint {
        Footprint::Disc => circle_points(pose.x, pose.y, radius, 48),
        Footprint::Rect { length, width } => shape_outline(&ObstacleView {
            shape: ShapeConfig::Rect {
                half_width: 0.5 * length,
                half_height: 0.5 * width,
            },
            x: pose.x as f32,
            y: pose.y as f32,
            angle: pose.theta as f32,
            moving: false,
        }),
    }
}

/// Outline of a shape at a pose, as a closed polygon (first point not repeated).
pub(crate) fn shape_outline(o: &ObstacleView) -> Vec<(f64, f64)> {
    let (x, y) = (o.x as f64, o.y as f64);
    match o.shape {
        ShapeConfig::Circle { radius } => circle_points(x, y, radius as f64, 48),
        ShapeConfig::Rect {
            half_width,
            half_height,
        } => {
            let (c, s) = ((o.angle as f64).cos(), (o.angle as f64).sin());
            [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .iter()
                .map(|(sx, sy)| {
                    let (lx, ly) = (sx * half_width as f64, sy * half_height as f64);
                    (x + c * lx - s * ly, y + s * lx + c * ly)
                })
                .collect()
        }
    }
}

/// Obstacle fill colour.
pub(crate) const OBSTACLE: Rgb = Rgb(90, 90, 90);
/// Mover fill colour.
pub(crate) const MOVER: Rgb = Rgb(230, 126, 34);
/// Robot colour.
pub(crate) const ROBOT: Rgb = Rgb(31, 119, 180);
/// Target colour.
pub(crate) const TARGET: Rgb = Rgb(44, 160, 44);
/// Ray colour.
pub(crate) const RAY: Rgb = Rgb(214, 39, 40);
/// Opacity of movers over the background.
pub(crate) const MOVER_ALPHA: f64 = 0.85;
/// Opacity of the robot's disc.
pub(crate) const ROBOT_ALPHA: f64 = 0.8;
/// Opacity of ray lines.
pub(crate) const RAY_ALPHA: f64 = 0.7;
