//! Shortest footprint-feasible paths in a world, and the difficulty figures of a world along
//! its path: what generated worlds are kept by, what scenario evaluation's SPL divides by, and
//! what a classical baseline follows.
//!
//! The configuration space is a grid over the world's extent: a cell is free when a disc of the
//! robot's radius at its centre overlaps nothing (the world's own exact test: boundary, map,
//! obstacles). A* runs on it 8-connected (a diagonal step only between two free side cells, so
//! a path never cuts a corner), with the octile distance as its heuristic, and the grid path
//! found is then pulled taut through the free cells (each point joined to the farthest one in
//! sight). The result stays within the free cells and is within a few percent of the true
//! shortest path (tested around a wall: the exact length is known there).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use super::world::World;

/// The free cells of a world for a disc of `radius`, at `resolution` (m per cell).
#[derive(Debug, Clone)]
pub struct FreeGrid {
    x0: f64,
    y0: f64,
    res: f64,
    w: usize,
    h: usize,
    free: Vec<bool>,
    /// Connected-component label per cell (by A*'s own moves), once
    /// [`FreeGrid::label_components`] ran: a start and goal in different components have no
    /// path, which is then known without searching the start's whole component.
    labels: Option<Vec<u32>>,
}

/// Most cells of a planning grid (16 M: a 200 m square at 5 cm).
pub const MAX_PLAN_CELLS: usize = 16 << 20;

impl FreeGrid {
    /// Tests every cell centre of `world`'s extent. `None` if the grid would exceed
    /// [`MAX_PLAN_CELLS`].
    pub fn of(world: &World, radius: f64, resolution: f64) -> Option<Self> {
        let [x0, y0, x1, y1] = world.bounds();
        let w = ((x1 - x0) / resolution).ceil().max(1.0) as usize;
        let h = ((y1 - y0) / resolution).ceil().max(1.0) as usize;
        if w.checked_mul(h)? > MAX_PLAN_CELLS {
            return None;
        }
        let mut free = vec![false; w * h];
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (
                    x0 + (i as f64 + 0.5) * resolution,
                    y0 + (j as f64 + 0.5) * resolution,
                );
                free[j * w + i] = world.is_clear(x, y, radius);
            }
        }
        Some(Self {
            x0,
            y0,
            res: resolution,
            w,
            h,
            free,
            labels: None,
        })
    }

    /// The free cells reachable from cell `c` by one A* move: a side neighbour, or a diagonal
    /// one between two free side cells (so that no move cuts a corner).
    fn moves(&self, c: usize) -> impl Iterator<Item = (usize, bool)> + '_ {
        let (i, j) = ((c % self.w) as i64, (c / self.w) as i64);
        [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ]
        .into_iter()
        .filter_map(move |(di, dj)| {
            let (ni, nj) = (i + di, j + dj);
            if ni < 0 || nj < 0 || ni >= self.w as i64 || nj >= self.h as i64 {
                return None;
            }
            let n = nj as usize * self.w + ni as usize;
            let diagonal = di != 0 && dj != 0;
            let ok = self.free[n]
                && (!diagonal
                    || (self.free[j as usize * self.w + ni as usize]
                        && self.free[nj as usize * self.w + i as usize]));
            ok.then_some((n, diagonal))
        })
    }

    /// Labels the grid's connected components, so that [`Self::shortest_path`] answers "no
    /// path" between two components at once (for a grid planned on many times, such as a
    /// training guide's).
    pub fn label_components(&mut self) {
        let mut labels = vec![u32::MAX; self.free.len()];
        let mut next = 0u32;
        let mut stack = Vec::new();
        for c0 in 0..self.free.len() {
            if !self.free[c0] || labels[c0] != u32::MAX {
                continue;
            }
            labels[c0] = next;
            stack.push(c0);
            while let Some(c) = stack.pop() {
                for (n, _) in self.moves(c) {
                    if labels[n] == u32::MAX {
                        labels[n] = next;
                        stack.push(n);
                    }
                }
            }
            next += 1;
        }
        self.labels = Some(labels);
    }

    /// The cell holding (x, y), if inside the grid.
    fn cell(&self, x: f64, y: f64) -> Option<usize> {
        let i = ((x - self.x0) / self.res).floor();
        let j = ((y - self.y0) / self.res).floor();
        (i >= 0.0 && j >= 0.0 && (i as usize) < self.w && (j as usize) < self.h)
            .then(|| j as usize * self.w + i as usize)
    }

    /// The centre of cell `c`, m.
    fn centre(&self, c: usize) -> [f64; 2] {
        [
            self.x0 + ((c % self.w) as f64 + 0.5) * self.res,
            self.y0 + ((c / self.w) as f64 + 0.5) * self.res,
        ]
    }

    /// The free cell nearest to (x, y) within `reach` cells (start and goal points seldom sit
    /// exactly on a free cell centre).
    fn nearest_free(&self, x: f64, y: f64, reach: i64) -> Option<usize> {
        let c = self.cell(x, y)?;
        let (ci, cj) = ((c % self.w) as i64, (c / self.w) as i64);
        let mut best: Option<(f64, usize)> = None;
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let (i, j) = (ci + di, cj + dj);
                if i < 0 || j < 0 || i >= self.w as i64 || j >= self.h as i64 {
                    continue;
                }
                let k = j as usize * self.w + i as usize;
                if !self.free[k] {
                    continue;
                }
                let p = self.centre(k);
                let d = (p[0] - x).hypot(p[1] - y);
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, k));
                }
            }
        }
        best.map(|(_, k)| k)
    }

    /// The shortest 8-connected path of free cells from `start` to `goal` (both snapped to the
    /// nearest free cell within two cells), as points from `start` to `goal` inclusive, and its
    /// length in metres. `None` when no such path exists.
    pub fn shortest_path(&self, start: [f64; 2], goal: [f64; 2]) -> Option<GridPath> {
        let s = self.nearest_free(start[0], start[1], 2)?;
        let g = self.nearest_free(goal[0], goal[1], 2)?;
        if self.labels.as_ref().is_some_and(|l| l[s] != l[g]) {
            return None;
        }
        let (gi, gj) = ((g % self.w) as i64, (g / self.w) as i64);
        let octile = |c: usize| {
            let (di, dj) = (
                ((c % self.w) as i64 - gi).unsigned_abs() as f64,
                ((c / self.w) as i64 - gj).unsigned_abs() as f64,
            );
            (di.max(dj) + (std::f64::consts::SQRT_2 - 1.0) * di.min(dj)) * self.res
        };
        let mut cost = vec![f64::INFINITY; self.free.len()];
        let mut parent = vec![usize::MAX; self.free.len()];
        let mut open = BinaryHeap::new();
        cost[s] = 0.0;
        open.push(Node { f: octile(s), c: s });
        while let Some(Node { f, c }) = open.pop() {
            if c == g {
                break;
            }
            if f > cost[c] + octile(c) + 1e-12 {
                continue;
            }
            for (n, diagonal) in self.moves(c) {
                let step = if diagonal {
                    std::f64::consts::SQRT_2 * self.res
                } else {
                    self.res
                };
                let c2 = cost[c] + step;
                if c2 < cost[n] {
                    cost[n] = c2;
                    parent[n] = c;
                    open.push(Node {
                        f: c2 + octile(n),
                        c: n,
                    });
                }
            }
        }
        if !cost[g].is_finite() {
            return None;
        }
        let mut cells = vec![g];
        while *cells.last().expect("non-empty") != s {
            cells.push(parent[*cells.last().expect("non-empty")]);
        }
        cells.reverse();
        let centres: Vec<[f64; 2]> = cells.iter().map(|&c| self.centre(c)).collect();
        let mut points = vec![start];
        points.extend(self.pull_taut(&centres));
        points.push(goal);
        let length = points
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum();
        Some(GridPath { points, length })
    }
}

impl FreeGrid {
    /// True when the segment a-b stays in free cells (sampled every quarter cell).
    fn visible(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / (0.25 * self.res)).ceil() as usize;
        (0..=n).all(|k| {
            let t = if n == 0 { 0.0 } else { k as f64 / n as f64 };
            self.cell(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
                .is_some_and(|c| self.free[c])
        })
    }

    /// The grid path pulled taut: from each kept point, the farthest later point still in
    /// sight (through free cells) is kept next. This removes the 8-connected grid's zigzags
    /// and its 45-degree detours around corners, so the length approaches the true shortest.
    fn pull_taut(&self, pts: &[[f64; 2]]) -> Vec<[f64; 2]> {
        if pts.len() <= 2 {
            return pts.to_vec();
        }
        let mut out = vec![pts[0]];
        let mut i = 0;
        while i < pts.len() - 1 {
            let mut j = i + 1;
            while j + 1 < pts.len() && self.visible(pts[i], pts[j + 1]) {
                j += 1;
            }
            out.push(pts[j]);
            i = j;
        }
        out
    }
}

/// An A* queue entry, ordered by smallest `f` first.
#[derive(Debug, Clone, Copy)]
struct Node {
    f: f64,
    c: usize,
}
impl PartialEq for Node {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then(o.c.cmp(&self.c))
    }
}

/// A path: points from start to goal, and its length, m.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GridPath {
    /// Start, the cell centres in order, goal.
    pub points: Vec<[f64; 2]>,
    /// Sum of the segment lengths, m.
    pub length: f64,
}

/// How hard a world is along its shortest feasible path (the figures the navigation-benchmark
/// literature sorts worlds by).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Difficulty {
    /// Length of the shortest feasible path, m.
    pub path_length: f64,
    /// Straight-line distance from start to goal, m.
    pub straight_distance: f64,
    /// `path_length / straight_distance` (1 = a straight run).
    pub tortuosity: f64,
    /// Mean distance from the path (sampled every 5 cm) to the nearest obstacle surface, m.
    pub mean_clearance: f64,
    /// Twice the smallest such distance, m: the narrowest opening the path goes through.
    pub narrowest_gap: f64,
}

/// The clearance of (x, y): the distance to the nearest obstacle surface (boundary, map,
/// obstacles), by bisection on the world's exact disc test, to 1 mm, capped at `cap`.
pub fn clearance(world: &World, x: f64, y: f64, cap: f64) -> f64 {
    if world.is_clear(x, y, cap) {
        return cap;
    }
    let (mut lo, mut hi) = (0.0, cap);
    while hi - lo > 1e-3 {
        let mid = 0.5 * (lo + hi);
        if world.is_clear(x, y, mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The difficulty figures of `path` in `world`.
pub fn difficulty(world: &World, path: &GridPath) -> Difficulty {
    let (a, b) = (path.points[0], path.points[path.points.len() - 1]);
    let straight = (b[0] - a[0]).hypot(b[1] - a[1]);
    // Clearance every 5 cm along the path (its points alone are few once pulled taut).
    let mut c = Vec::new();
    for w in path.points.windows(2) {
        let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let n = (len / 0.05).ceil().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            let (x, y) = (
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            );
            c.push(clearance(world, x, y, 5.0));
        }
    }
    c.push(clearance(world, b[0], b[1], 5.0));
    Difficulty {
        path_length: path.length,
        straight_distance: straight,
        tortuosity: if straight > 0.0 {
            path.length / straight
        } else {
            1.0
        },
        mean_clearance: c.iter().sum::<f64>() / c.len() as f64,
        narrowest_gap: 2.0 * c.iter().copied().fold(f64::INFINITY, f64::min),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::config::{BoundaryConfig, ObstacleConfig, WorldConfig};

    fn room(obstacles: Vec<ObstacleConfig>) -> World {
        let cfg = WorldConfig {
            boundary: BoundaryConfig::Rect {
                width: 6.0,
                height: 4.0,
                wall_thickness: 0.5,
            },
            obstacles,
            ..WorldConfig::default()
        };
        World::new(&cfg, 0.01, None)
    }

    /// A wall from the room's bottom up to y = 1.0 at x = 0 (0.2 m thick; a 1 m gap above it).
    fn wall() -> ObstacleConfig {
        ObstacleConfig {
            x: 0.0,
            y: -0.5,
            angle_deg: 0.0,
            shape: crate::sim::ShapeConfig::Rect {
                half_width: 0.1,
                half_height: 1.5,
            },
        }
    }

    #[test]
    fn an_empty_room_gives_the_straight_line_and_a_wall_forces_a_detour() {
        let w = room(Vec::new());
        let g = FreeGrid::of(&w, 0.2, 0.05).unwrap();
        let p = g.shortest_path([-2.0, 0.0], [2.0, 0.0]).unwrap();
        assert!((p.length - 4.0).abs() < 0.11, "{}", p.length);
        let d = difficulty(&w, &p);
        assert!((d.tortuosity - 1.0).abs() < 0.03, "{d:?}");
        // 2 m to the long walls in the middle, 1 m to the side walls at the ends.
        assert!(d.mean_clearance > 1.5 && d.mean_clearance < 2.0, "{d:?}");
        assert!((d.narrowest_gap - 2.0).abs() < 0.06, "{d:?}");
        // A wall from the bottom up to y = 1.0 between them: around its top (the gap above it
        // is 1 m, the robot needs 0.4 m).
        let w = room(vec![wall()]);
        let g = FreeGrid::of(&w, 0.2, 0.05).unwrap();
        let p = g.shortest_path([-2.0, 0.0], [2.0, 0.0]).unwrap();
        // Exact shortest: tangents from start and goal to the radius-0.2 arcs around the
        // wall's top corners (-0.1, 1) and (0.1, 1), the arcs up to the top (each turning by
        // the tangent's angle), and the 0.2 m across.
        let sc = 1.9f64.hypot(1.0);
        let tangent = (sc * sc - 0.04).sqrt();
        let turn = 1.0f64.atan2(1.9) + (0.2 / sc).asin();
        let exact = 2.0 * tangent + 2.0 * 0.2 * turn + 0.2;
        assert!(
            p.length >= exact - 0.02 && p.length <= exact * 1.04,
            "{} vs {exact}: {:?}",
            p.length,
            p.points
        );
        let d = difficulty(&w, &p);
        assert!(d.narrowest_gap < 0.6 && d.narrowest_gap > 0.35, "{d:?}");
        // Closed off entirely (the gap above is 1 m; a 0.6 m robot radius does not pass).
        let g = FreeGrid::of(&w, 0.6, 0.05).unwrap();
        assert!(g.shortest_path([-2.0, 0.0], [2.0, 0.0]).is_none());
    }

    /// Labelled components change no answer: the same path, or none, between any two points,
    /// in a room whose wall splits it for a large robot and not for a small one.
    #[test]
    fn labelled_components_give_the_same_paths_and_refusals() {
        let w = room(vec![wall()]);
        let mut rng = crate::seed::SplitMix64::new(7);
        let (mut some, mut none) = (0, 0);
        for radius in [0.2, 0.6] {
            let plain = FreeGrid::of(&w, radius, 0.05).unwrap();
            let mut labelled = plain.clone();
            labelled.label_components();
            for _ in 0..40 {
                let mut p = || [rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 1.5)];
                let (a, b) = (p(), p());
                let want = plain.shortest_path(a, b);
                let placed = w.is_clear(a[0], a[1], radius) && w.is_clear(b[0], b[1], radius);
                match &want {
                    Some(_) => some += 1,
                    // Refused although both points are free: different components.
                    None if placed => none += 1,
                    None => {}
                }
                assert_eq!(
                    labelled.shortest_path(a, b),
                    want,
                    "{radius}: {a:?} -> {b:?}"
                );
            }
        }
        // Both answers were exercised.
        assert!(some > 10 && none > 3, "{some} paths, {none} refusals");
    }
}
