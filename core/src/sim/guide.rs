//! Guidance along a planned path (`env.episode.guide_lookahead`): the target a policy sees,
//! and is paid for approaching, is the waypoint a fixed distance along the shortest
//! footprint-feasible path from the robot to the real target, moved on at every step; only the
//! real target counts as reached.
//!
//! This is the division of labour of a classical navigation stack: a global planner that knows
//! the map (here A* on the world's configuration-space grid, [`super::plan`]) and a local
//! planner that sees only its LiDAR (the policy). `launcher eval --guide-lookahead` runs a
//! trained policy this way on scenario tasks; this module lets the training itself run this way,
//! so that the policy learns the job it is evaluated on: follow a waypoint a metre ahead
//! through clutter, rather than cross a whole cluttered world towards a target behind walls.
//!
//! The path is planned for the robot's radius plus the largest of
//! [`super::scenario::PURSUIT_MARGINS_M`] that leaves a path (the scenario baseline's rule, so
//! that a waypoint cut across a corner stays clear), on a 5 cm grid, once per target. The grids
//! of a world whose layout is the same in every episode (a set member or a fixed room: no random
//! obstacles, no movers) are built once per world and kept; otherwise they are built at each
//! reset, from the layout and the movers' poses at the episode's start. A target with no path
//! (walled in at every margin) is steered at directly and counted
//! (`EnvStats::unguided_targets`).

use std::collections::HashMap;

use super::plan::FreeGrid;
use super::scenario::PURSUIT_MARGINS_M;
use super::world::World;

/// The planning grid's resolution, m (the scenario evaluation's).
pub const GUIDE_RESOLUTION_M: f64 = 0.05;

/// The longest waypoint look-ahead, m: beyond it the waypoint cuts corners through whatever
/// stands inside them and the guidance stops being a path.
pub const MAX_GUIDE_LOOKAHEAD_M: f64 = 10.0;

/// One env's guide: the look-ahead, the planning grids and the path to the current target.
#[derive(Debug)]
pub(crate) struct Guide {
    lookahead: f64,
    radius: f64,
    /// The grids (one per margin, largest margin first) of fixed-layout worlds, by set member
    /// (a world without a set is member 0).
    kept: HashMap<usize, Vec<FreeGrid>>,
    /// The grids of the current episode's world when its layout changes per episode.
    fresh: Vec<FreeGrid>,
    /// Which grids the current episode plans on: `Some(member)` of `kept`, or `None` (`fresh`).
    current: Option<usize>,
    /// The path to the current target (empty: none, steer at the target directly).
    path: Vec<[f64; 2]>,
}

impl Guide {
    pub(crate) fn new(lookahead: f64, radius: f64) -> Self {
        Self {
            lookahead,
            radius,
            kept: HashMap::new(),
            fresh: Vec::new(),
            current: None,
            path: Vec::new(),
        }
    }

    fn grids_of(world: &World, radius: f64) -> Vec<FreeGrid> {
        PURSUIT_MARGINS_M
            .iter()
            .chain(&[0.0])
            .filter_map(|m| FreeGrid::of(world, radius + m, GUIDE_RESOLUTION_M))
            .map(|mut g| {
                // Many targets are planned on each grid, and a margin with no path is the
                // common case in a tight world: answer it without a search.
                g.label_components();
                g
            })
            .collect()
    }

    /// A new episode in `world`: `member` names it when its layout is the same in every
    /// episode (its grids are then built once and kept), `None` when it is laid out anew.
    pub(crate) fn begin_episode(&mut self, world: &World, member: Option<usize>) {
        let radius = self.radius;
        match member {
            Some(k) => {
                self.kept
                    .entry(k)
                    .or_insert_with(|| Self::grids_of(world, radius));
            }
            None => self.fresh = Self::grids_of(world, radius),
        }
        self.current = member;
    }

    /// Plans the path from `from` to `target` on the current grids, largest margin first.
    /// Returns false when no grid has a path (the target is then steered at directly).
    pub(crate) fn plan(&mut self, from: [f64; 2], target: [f64; 2]) -> bool {
        let grids = match self.current {
            Some(k) => self.kept.get(&k).map_or(&[][..], Vec::as_slice),
            None => &self.fresh,
        };
        self.path = grids
            .iter()
            .find_map(|g| g.shortest_path(from, target))
            .map(|p| p.points)
            .unwrap_or_default();
        !self.path.is_empty()
    }

    /// The waypoint for a robot at `p`: `lookahead` metres along the path beyond its point
    /// nearest to `p`, or `target` without a path.
    pub(crate) fn aim(&self, p: [f64; 2], target: [f64; 2]) -> [f64; 2] {
        if self.path.len() < 2 {
            return target;
        }
        waypoint(&self.path, p, self.lookahead)
    }
}

/// The point `ahead` metres along the polyline `pts` beyond the point of it nearest to `p`
/// (the last point if the path ends sooner).
pub fn waypoint(pts: &[[f64; 2]], p: [f64; 2], ahead: f64) -> [f64; 2] {
    let mut best = (f64::INFINITY, 0usize, 0.0f64);
    for (k, w) in pts.windows(2).enumerate() {
        let (ex, ey) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let len2 = ex * ex + ey * ey;
        let s = if len2 > 0.0 {
            (((p[0] - w[0][0]) * ex + (p[1] - w[0][1]) * ey) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = (w[0][0] + s * ex - p[0]).hypot(w[0][1] + s * ey - p[1]);
        if d < best.0 {
            best = (d, k, s);
        }
    }
    let (_, mut k, s) = best;
    let Some(w) = pts.get(k..k + 2) else {
        return pts[pts.len() - 1];
    };
    let mut from = [
        w[0][0] + s * (w[1][0] - w[0][0]),
        w[0][1] + s * (w[1][1] - w[0][1]),
    ];
    let mut left = ahead;
    while k + 1 < pts.len() {
        let to = pts[k + 1];
        let seg = (to[0] - from[0]).hypot(to[1] - from[1]);
        if seg >= left && seg > 0.0 {
            let f = left / seg;
            return [
                from[0] + f * (to[0] - from[0]),
                from[1] + f * (to[1] - from[1]),
            ];
        }
        left -= seg;
        from = to;
        k += 1;
    }
    pts[pts.len() - 1]
}
