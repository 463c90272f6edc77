//! The LiDAR's default ray caster: exact ray casts against the few primitive shapes these worlds
//! are made of (discs, rotated rectangles, the rectangular boundary's walls, the circular
//! boundary's chords), vectorised over the rays of one scan.
//!
//! Why not rapier's `QueryPipeline::cast_ray` for every ray: in the static room a scan is 23 rays
//! against 16 shapes, and rapier spends most of each ray in its BVH traversal (ray-vs-AABB tests,
//! dynamic dispatch per shape; 85% of a static env step, docs/benchmarks.md "Simulation"). Here
//! the loop runs the other way round: for each shape, one branch-free pass over every ray of the
//! scan, with the rays in structure-of-arrays form, which the compiler turns into SIMD. A shape
//! whose nearest point lies beyond the LiDAR's range is skipped before its pass.
//!
//! The shapes are the same ones rapier holds (same f32 poses and extents), and the semantics are
//! rapier's solid casts: a ray starting inside a disc or rectangle reads 0, the circular
//! boundary is a hollow polyline, and no return reads `max_range`. Readings agree with rapier's
//! within [`TOLERANCE_M`] of exact geometry (f32 rounding); the test
//! `caster_matches_exact_geometry_and_rapier` checks every world in `configs/worlds` against f64
//! geometry and against rapier (which is less exact on grazing rays, see `cast_disc`). rapier stays
//! the world (bodies, movers, exact overlap tests) and the reference caster
//! (`lidar.caster = "rapier"`).

use super::config::ShapeConfig;

/// A scan whose rays are evenly spaced in angle: ray `k` points at `first + k * step` (rad,
/// world frame), `k < n`. With it, [`Scene::cast`] tests each shape only against the rays
/// inside the angle it subtends from the origin: a scan of many rays among many small shapes
/// costs about one pass per shape over the few rays that can reach it, instead of every ray
/// against every shape. The rays outside that angle cannot hit the shape, so the readings are
/// bit-identical to the full pass.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fan {
    /// World angle of ray 0, rad.
    pub(crate) first: f32,
    /// Angle between neighbouring rays, rad (> 0).
    pub(crate) step: f32,
    /// Rays.
    pub(crate) n: usize,
}

/// `atan2` within [`ATAN2_ERROR`] rad (a minimax polynomial on [0, 1] and the octant
/// symmetries): the fan's culling needs a bearing, not a precise one, and libm's `atan2f` was a
/// fifth of a 720-ray scan's cost.
#[inline]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (mn, mx) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if mx == 0.0 {
        return 0.0;
    }
    let a = mn / mx;
    let s = a * a;
    // Hastings' degree-11 odd polynomial for atan on [0, 1].
    let p = 0.052_653_32 + s * -0.011_721_2;
    let p = -0.116_432_87 + s * p;
    let p = 0.193_543_46 + s * p;
    let p = -0.332_623_47 + s * p;
    let p = 0.999_977_26 + s * p;
    let mut r = a * p;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 {
        -r
    } else {
        r
    }
}

/// Largest error of [`fast_atan2`], rad (measured by its test: 2.0e-6), well inside
/// [`FAN_MARGIN`] (a compile-time check below).
#[cfg_attr(not(test), allow(dead_code))]
const ATAN2_ERROR: f32 = 5e-6;
const _: () = assert!(ATAN2_ERROR < FAN_MARGIN);

/// One shape's ray test over a run of rays: `(dx, dy, out)`.
type Pass<'a> = &'a dyn Fn(&[f32], &[f32], &mut [f32]);

/// Fewest rays for which the angular culling pays (below it, one vectorised pass over all rays
/// per shape is cheaper than working out the angles).
pub(crate) const FAN_MIN_RAYS: usize = 48;

/// Extra angle on each side of a shape's subtended angle, rad: covers the f32 error of the
/// rays' directions (rotated and renormalised per scan) and of `atan2`, a few 1e-7 rad.
const FAN_MARGIN: f32 = 1e-4;

impl Fan {
    /// The index ranges (at most two, for a full circle) of the rays that can meet a shape of
    /// bounding radius `rb` centred at (`cx`, `cy`) from the origin, whose distance is `d > rb`.
    fn rays_toward(
        &self,
        cx: f32,
        cy: f32,
        d: f32,
        rb: f32,
        out: &mut [(usize, usize); 3],
    ) -> usize {
        // Half the subtended angle: asin(rb / d) <= atan(rb / sqrt(d^2 - rb^2)) exactly; the
        // tangent bound needs no asin.
        use std::f32::consts::TAU;
        let w = rb / (d * d - rb * rb).max(1e-12).sqrt();
        let w = w.min(std::f32::consts::PI) + FAN_MARGIN;
        // Bearing relative to ray 0, in [0, 2 pi) (both angles are within a few pi of 0).
        let mut rel = fast_atan2(cy, cx) - self.first;
        while rel < 0.0 {
            rel += TAU;
        }
        while rel >= TAU {
            rel -= TAU;
        }
        let last = self.n - 1;
        let inv = 1.0 / self.step;
        let mut k = 0;
        for shift in [-TAU, 0.0, TAU] {
            let lo = (rel + shift - w) * inv;
            let hi = (rel + shift + w) * inv;
            if hi < 0.0 || lo > last as f32 {
                continue;
            }
            // ceil(lo) and floor(hi), clamped to the rays (truncation is floor for >= 0).
            let a = if lo <= 0.0 {
                0
            } else {
                let t = lo as usize;
                t + usize::from((t as f32) < lo)
            };
            let b = (hi as usize).min(last);
            if a <= b {
                out[k] = (a, b);
                k += 1;
            }
        }
        k
    }
}

/// Largest difference from the exact reading the tests accept, m (0.1 mm; the measured maximum
/// over the test's rays, 2.2e-5 m, is printed by `caster_matches_exact_geometry_and_rapier`).
pub const TOLERANCE_M: f32 = 1e-4;

/// A disc.
#[derive(Debug, Clone, Copy)]
struct Disc {
    x: f32,
    y: f32,
    r: f32,
}

/// A rectangle: centre, rotation as (cos, sin), half-extents.
#[derive(Debug, Clone, Copy)]
struct Rect {
    x: f32,
    y: f32,
    cos: f32,
    sin: f32,
    hx: f32,
    hy: f32,
}

/// The fixed shapes of one world (boundary and fixed obstacles). Movers change pose every step
/// and are passed to [`Scene::cast`] per scan.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scene {
    discs: Vec<Disc>,
    rects: Vec<Rect>,
    /// Circular boundary: its polygon's vertices (closed: the last equals the first).
    polygon: Option<Polygon>,
}

/// The circular boundary, a regular polygon of `n` chords inscribed in a circle of `radius`
/// centred at the origin.
#[derive(Debug, Clone)]
struct Polygon {
    verts: Vec<(f32, f32)>,
    radius: f32,
    /// Radius of the polygon's inscribed circle, less a margin: origins within it use the fast
    /// path (only the chords next to the ray's exit from the circle are tested).
    inner: f32,
}

impl Scene {
    /// An empty scene.
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Removes every shape.
    pub(crate) fn clear(&mut self) {
        self.discs.clear();
        self.rects.clear();
        self.polygon = None;
    }

    /// Adds a solid shape at (x, y) rotated by `angle` rad, given as rapier's pose holds it
    /// (f32 translation; the rotation's cos and sin as rapier computes them from the f32 angle).
    pub(crate) fn push(&mut self, shape: &ShapeConfig, x: f32, y: f32, angle: f32) {
        match *shape {
            ShapeConfig::Circle { radius } => self.discs.push(Disc { x, y, r: radius }),
            ShapeConfig::Rect {
                half_width,
                half_height,
            } => {
                let (sin, cos) = angle.sin_cos();
                self.rects.push(Rect {
                    x,
                    y,
                    cos,
                    sin,
                    hx: half_width,
                    hy: half_height,
                })
            }
        }
    }

    /// Sets the circular boundary: a closed polygon with these vertices (first = last), all at
    /// `radius` from the origin.
    pub(crate) fn set_polygon(&mut self, verts: Vec<(f32, f32)>, radius: f32) {
        let n = verts.len().saturating_sub(1).max(3);
        let apothem = radius * (std::f32::consts::PI / n as f32).cos();
        self.polygon = Some(Polygon {
            verts,
            radius,
            inner: apothem - 1e-3,
        });
    }

    /// Casts one ray per direction (`dx[i]`, `dy[i]`, unit length) from `origin` against the
    /// scene and the `movers` (shape, x, y and the rotation's cos and sin, as rapier's body holds
    /// them), writing distances capped at `max_range` into
    /// `out`. All three slices have the same length.
    /// `fan`, when the rays are evenly spaced (and there are at least [`FAN_MIN_RAYS`]),
    /// lets each shape be tested against only the rays that can reach it.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn cast(
        &self,
        origin: (f32, f32),
        dx: &[f32],
        dy: &[f32],
        max_range: f32,
        fan: Option<Fan>,
        movers: impl Iterator<Item = (ShapeConfig, f32, f32, f32, f32)>,
        out: &mut [f32],
    ) {
        let n = out.len();
        let (dx, dy) = (&dx[..n], &dy[..n]);
        out.fill(max_range);
        let fan = fan.filter(|f| f.n == n && n >= FAN_MIN_RAYS && f.step > 0.0);
        let Some(fan) = fan else {
            // Few rays: one vectorised pass per shape over all of them.
            self.cast_all(origin, dx, dy, max_range, movers, out);
            return;
        };
        let mut ranges = [(0, 0); 3];
        // One shape: the full pass, or the passes over the rays inside its angle.
        let mut each = |cx: f32, cy: f32, rb: f32, pass: Pass<'_>| {
            let (vx, vy) = (cx - origin.0, cy - origin.1);
            let d = (vx * vx + vy * vy).sqrt();
            if d - rb >= max_range {
                return;
            }
            if d > rb * 1.001 {
                let k = fan.rays_toward(vx, vy, d, rb, &mut ranges);
                for &(a, b) in &ranges[..k] {
                    pass(&dx[a..=b], &dy[a..=b], &mut out[a..=b]);
                }
            } else {
                pass(dx, dy, out)
            }
        };
        for d in &self.discs {
            each(d.x, d.y, d.r, &|dx, dy, out| {
                cast_disc(origin, d, max_range, dx, dy, out)
            });
        }
        for r in &self.rects {
            each(r.x, r.y, r.hx.hypot(r.hy), &|dx, dy, out| {
                cast_rect(origin, r, max_range, dx, dy, out)
            });
        }
        for (shape, x, y, cos, sin) in movers {
            match shape {
                ShapeConfig::Circle { radius } => {
                    let d = Disc { x, y, r: radius };
                    each(x, y, radius, &|dx, dy, out| {
                        cast_disc(origin, &d, max_range, dx, dy, out)
                    })
                }
                ShapeConfig::Rect {
                    half_width,
                    half_height,
                } => {
                    let r = Rect {
                        x,
                        y,
                        cos,
                        sin,
                        hx: half_width,
                        hy: half_height,
                    };
                    each(x, y, half_width.hypot(half_height), &|dx, dy, out| {
                        cast_rect(origin, &r, max_range, dx, dy, out)
                    })
                }
            }
        }
        if let Some(p) = &self.polygon {
            cast_polygon(origin, p, dx, dy, out);
        }
    }
}

impl Scene {
    /// Every ray against every shape in range (the pass for scans of few rays).
    fn cast_all(
        &self,
        origin: (f32, f32),
        dx: &[f32],
        dy: &[f32],
        max_range: f32,
        movers: impl Iterator<Item = (ShapeConfig, f32, f32, f32, f32)>,
        out: &mut [f32],
    ) {
        for d in &self.discs {
            cast_disc(origin, d, max_range, dx, dy, out);
        }
        for r in &self.rects {
            cast_rect(origin, r, max_range, dx, dy, out);
        }
        for (shape, x, y, cos, sin) in movers {
            match shape {
                ShapeConfig::Circle { radius } => {
                    cast_disc(origin, &Disc { x, y, r: radius }, max_range, dx, dy, out)
                }
                ShapeConfig::Rect {
                    half_width,
                    half_height,
                } => {
                    let r = Rect {
                        x,
                        y,
                        cos,
                        sin,
                        hx: half_width,
                        hy: half_height,
                    };
                    cast_rect(origin, &r, max_range, dx, dy, out)
                }
            }
        }
        if let Some(p) = &self.polygon {
            cast_polygon(origin, p, dx, dy, out);
        }
    }
}

/// Branch-free minimum that the compiler vectorises (`minps`); NaN in `t` keeps `best`.
#[inline(always)]
fn keep_nearer(best: f32, hit: bool, t: f32) -> f32 {
    if hit && t < best {
        t
    } else {
        best
    }
}

/// Solid disc: a ray from inside reads 0.
fn cast_disc(o: (f32, f32), d: &Disc, max_range: f32, dx: &[f32], dy: &[f32], out: &mut [f32]) {
    let (cx, cy) = (d.x - o.0, d.y - o.1);
    let dist2 = cx * cx + cy * cy;
    let c = dist2 - d.r * d.r;
    if c <= 0.0 {
        out.fill(0.0);
        return;
    }
    if dist2.sqrt() - d.r >= max_range {
        return;
    }
    let r2 = d.r * d.r;
    for ((x, y), best) in dx.iter().zip(dy).zip(out.iter_mut()) {
        // |o + t u - c|^2 = r^2  =>  t^2 - 2 b t + c = 0 with b = u.(c - o).
        let b = x * cx + y * cy;
        // The discriminant b^2 - c as r^2 - |perpendicular from the centre to the ray|^2: the
        // textbook form loses the grazing rays to cancellation in f32 (b^2 ~ 25, disc ~ 1e-4:
        // errors of 0.2-0.3 mm, which rapier's own casts show), this one keeps ~1e-9.
        let (qx, qy) = (cx - b * x, cy - b * y);
        let disc = r2 - (qx * qx + qy * qy);
        // The nearer root in the cancellation-free form c / (b + sqrt(disc)).
        let t = c / (b + disc.max(0.0).sqrt());
        *best = keep_nearer(*best, disc >= 0.0 && b > 0.0, t);
    }
}

/// Solid rectangle (slab test in its frame): a ray from inside reads 0.
fn cast_rect(o: (f32, f32), r: &Rect, max_range: f32, dx: &[f32], dy: &[f32], out: &mut [f32]) {
    let (px, py) = (o.0 - r.x, o.1 - r.y);
    // The origin in the rectangle's frame (rotation by -angle).
    let lx = r.cos * px + r.sin * py;
    let ly = -r.sin * px + r.cos * py;
    if lx.abs() <= r.hx && ly.abs() <= r.hy {
        out.fill(0.0);
        return;
    }
    // Distance from the origin to the rectangle, for the range cull.
    let ex = (lx.abs() - r.hx).max(0.0);
    let ey = (ly.abs() - r.hy).max(0.0);
    if (ex * ex + ey * ey).sqrt() >= max_range {
        return;
    }
    let (x0, x1) = (-r.hx - lx, r.hx - lx);
    let (y0, y1) = (-r.hy - ly, r.hy - ly);
    for ((x, y), best) in dx.iter().zip(dy).zip(out.iter_mut()) {
        let ux = r.cos * x + r.sin * y;
        let uy = -r.sin * x + r.cos * y;
        let (ix, iy) = (1.0 / ux, 1.0 / uy);
        let (ta, tb) = (x0 * ix, x1 * ix);
        let (tc, td) = (y0 * iy, y1 * iy);
        let tx_near = if ta < tb { ta } else { tb };
        let tx_far = if ta < tb { tb } else { ta };
        let ty_near = if tc < td { tc } else { td };
        let ty_far = if tc < td { td } else { tc };
        let near = if tx_near > ty_near { tx_near } else { ty_near };
        let far = if tx_far < ty_far { tx_far } else { ty_far };
        *best = keep_nearer(*best, near <= far && near >= 0.0, near);
    }
}

/// Ray against one chord a-b: the distance along the ray, if it crosses the chord.
#[inline]
fn chord_hit(o: (f32, f32), u: (f32, f32), a: (f32, f32), b: (f32, f32)) -> Option<f32> {
    let e = (b.0 - a.0, b.1 - a.1);
    let denom = u.0 * e.1 - u.1 * e.0;
    if denom == 0.0 {
        return None;
    }
    let w = (a.0 - o.0, a.1 - o.1);
    let t = (w.0 * e.1 - w.1 * e.0) / denom;
    let s = (w.0 * u.1 - w.1 * u.0) / denom;
    (t >= 0.0 && (0.0..=1.0).contains(&s)).then_some(t)
}

/// The circular boundary's chords (hollow: a ray from inside meets the chord it leaves through).
fn cast_polygon(o: (f32, f32), p: &Polygon, dx: &[f32], dy: &[f32], out: &mut [f32]) {
    let n = p.verts.len() - 1;
    let o2 = o.0 * o.0 + o.1 * o.1;
    let fast = o2.sqrt() < p.inner;
    let step = std::f32::consts::TAU / n as f32;
    for ((&x, &y), best) in dx.iter().zip(dy).zip(out.iter_mut()) {
        let u = (x, y);
        let mut t_min = *best;
        if fast {
            // The ray leaves the circle at q; the polygon lies inside the circle within the
            // sagitta (0.26 mm for 256 chords at 3.5 m), so the chord it leaves through is the
            // one under q or a neighbour.
            let b = x * o.0 + y * o.1;
            let c = o2 - p.radius * p.radius;
            let t = -b + (b * b - c).max(0.0).sqrt();
            let q = (o.0 + t * x, o.1 + t * y);
            let k = (q.1.atan2(q.0).rem_euclid(std::f32::consts::TAU) / step) as usize;
            for j in [k + n - 1, k, k + 1] {
                let j = j % n;
                if let Some(t) = chord_hit(o, u, p.verts[j], p.verts[j + 1]) {
                    t_min = t_min.min(t);
                }
            }
        } else {
            for w in p.verts.windows(2) {
                if let Some(t) = chord_hit(o, u, w[0], w[1]) {
                    t_min = t_min.min(t);
                }
            }
        }
        *best = t_min;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_atan2_is_within_its_error() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let a = i as f64 * std::f64::consts::TAU / 200_000.0;
            for r in [1e-3, 1.0, 37.0] {
                let (y, x) = ((r * a.sin()) as f32, (r * a.cos()) as f32);
                let exact = (y as f64).atan2(x as f64);
                let mut d = (fast_atan2(y, x) as f64 - exact).abs();
                // +-pi are the same bearing.
                d = d.min((d - std::f64::consts::TAU).abs());
                worst = worst.max(d);
            }
        }
        eprintln!("fast_atan2: largest error {worst:.2e} rad");
        assert!(worst <= ATAN2_ERROR as f64, "{worst}");
    }
}
