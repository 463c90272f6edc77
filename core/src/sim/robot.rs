//! Robot kinematics: the LiDAR-spec study's unicycle as an exact arc per substep, the point-pairs
//! paper's holonomic point robot.

use std::f64::consts::PI;

/// Robot pose in the world frame: metres and radians (heading wrapped to (-pi, pi]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotPose {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Heading, rad, counter-clockwise from +x (always 0 for the holonomic robot).
    pub theta: f64,
}

impl RobotPose {
    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
}

/// Wraps an angle to (-pi, pi].
pub(crate) fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// Unicycle motion for `dt` at forward speed `v` and angular speed `w` (LiDAR-spec study eqs. 1-3).
///
/// The LiDAR-spec study integrates with explicit 1 ms steps; with v and w constant over the action
/// the exact solution is a circular arc, which those Euler steps converge to (position error
/// O(dt)). The arc is exact at any substep size, so the substep count only sets the collision-check
/// spacing.
pub(crate) fn unicycle(p: RobotPose, v: f64, w: f64, dt: f64) -> RobotPose {
    let th1 = p.theta + w * dt;
    let (x, y) = if (w * dt).abs() < 1e-9 {
        // Straight line (also the arc's limit for w -> 0).
        let mid = p.theta + 0.5 * w * dt;
        (p.x + v * dt * mid.cos(), p.y + v * dt * mid.sin())
    } else {
        let r = v / w;
        (
            p.x + r * (th1.sin() - p.theta.sin()),
            p.y - r * (th1.cos() - p.theta.cos()),
        )
    };
    RobotPose {
        x,
        y,
        theta: wrap_angle(th1),
    }
}

/// The point-pairs paper's holonomic robot: action 0 = up (+y), 1 = down (-y), 2 = left (-x), 3 =
/// right (+x).
pub(crate) fn holonomic(p: RobotPose, action: u32, speed: f64, dt: f64) -> RobotPose {
    let (dx, dy) = match action {
        0 => (0.0, 1.0),
        1 => (0.0, -1.0),
        2 => (-1.0, 0.0),
        _ => (1.0, 0.0),
    };
    RobotPose {
        x: p.x + speed * dt * dx,
        y: p.y + speed * dt * dy,
        theta: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The LiDAR-spec study's scheme: Euler steps of `h`, position updated with the new heading
    /// (eqs. 1-3).
    fn euler(start: RobotPose, w: f64, h: f64, n: usize) -> RobotPose {
        let mut e = start;
        for _ in 0..n {
            e.theta += w * h;
            e.x += 0.5 * h * e.theta.cos();
            e.y += 0.5 * h * e.theta.sin();
        }
        e
    }

    #[test]
    fn arc_matches_fine_euler() {
        for w in [-4.0, -2.0, 0.0, 2.0, 4.0] {
            let start = RobotPose {
                x: 0.3,
                y: -0.2,
                theta: 1.0,
            };
            let a = unicycle(start, 0.5, w, 0.05);
            let err = |e: RobotPose| (a.x - e.x).hypot(a.y - e.y);
            // The LiDAR-spec study's 1 ms steps: O(h) error, about v w h T / 2 = 5e-5 m at w = 4.
            let e1 = euler(start, w, 1e-3, 50);
            let e2 = euler(start, w, 1e-4, 500);
            assert!(err(e1) < 6e-5, "w = {w}: {}", err(e1));
            // Converges to the arc: 10x finer steps, about 10x smaller error.
            assert!(
                err(e2) <= err(e1) / 8.0 + 1e-12,
                "w = {w}: {} vs {}",
                err(e2),
                err(e1)
            );
            assert!((a.theta - wrap_angle(e1.theta)).abs() < 1e-12);
        }
    }

    #[test]
    fn substeps_compose_exactly() {
        let p = RobotPose {
            x: 1.0,
            y: 2.0,
            theta: -3.0,
        };
        let one = unicycle(p, 0.5, 4.0, 0.05);
        let mut five = p;
        for _ in 0..5 {
            five = unicycle(five, 0.5, 4.0, 0.01);
        }
        assert!((one.x - five.x).abs() < 1e-12 && (one.y - five.y).abs() < 1e-12);
        // Travelled arc length is v dt, chord slightly shorter.
        let chord = (one.x - p.x).hypot(one.y - p.y);
        assert!(chord < 0.025 && chord > 0.0249);
    }

    #[test]
    fn wrap_is_half_open() {
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn holonomic_directions() {
        let p = RobotPose {
            x: 0.0,
            y: 0.0,
            theta: 0.0,
        };
        let d = [(0.0, 0.1), (0.0, -0.1), (-0.1, 0.0), (0.1, 0.0)];
        for (a, (dx, dy)) in d.iter().enumerate() {
            let q = holonomic(p, a as u32, 2.0, 0.05);
            assert!((q.x - dx).abs() < 1e-12 && (q.y - dy).abs() < 1e-12);
        }
    }
}
