//! Occupancy-grid maps as worlds: the map format 2D navigation stacks use (a YAML with `image`,
//! `resolution`, `origin`, `negate`, `occupied_thresh`, `free_thresh`, and a PGM or PNG image),
//! its cells as static obstacles, exact disc-overlap tests, and exact ray casts that skip free
//! space.
//!
//! Decisions:
//! - **Unknown cells are obstacles**, and so is everything outside the image: a planner must not
//!   drive where the map says nothing, and a ray leaving the map meets its edge (a wall).
//! - **Ray casts** walk the cells a ray passes (Amanatides-Woo), with each crossing's distance
//!   computed from the ray's origin (no accumulated error), and skip across free space using a
//!   chessboard clearance per cell: from a cell of clearance `k` every cell within `k - 1` in both
//!   axes is free, so the walk can jump `k - 1.25` cells at once. In open space a ray costs a few
//!   jumps; its cost grows with the cells near what it passes, not with the map's size.
//! - **Overlap** of a disc with the map is exact (closest point of each nearby blocked cell), with
//!   an O(1) answer where the disc's cell has clearance to spare.
//! - A map is loaded once per process and shared by every env (`open` keeps a cache).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

/// Most cells of one map (64 M: 400 x 400 m at 5 cm). Each cell costs a byte in every process,
/// and each free cell 4 more (the list starts and targets are drawn from).
pub const MAX_CELLS: usize = 64 << 20;

/// Why a map could not be used. Every message names the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MapError {
    /// The YAML or its image could not be read.
    #[error("map {}: reading {}: {source}", map.display(), file.display())]
    Io {
        /// The map's YAML.
        map: PathBuf,
        /// The file that failed (the YAML or the image).
        file: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The YAML did not parse, had unknown keys, or lacked a required one.
    #[error("map {}: {error}", map.display())]
    Yaml {
        /// The map's YAML.
        map: PathBuf,
        /// The parser's message (names the key).
        error: String,
    },
    /// A key of the YAML has a value the format does not allow.
    #[error("map {}: {key} = {value}: {reason}", map.display())]
    Value {
        /// The map's YAML.
        map: PathBuf,
        /// The key.
        key: &'static str,
        /// Its value as written.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// No free cell of the map has room for the robot.
    #[error("map {}: no free cell has room for the robot's radius {radius} m (the widest free disc is about {widest:.3} m)", map.display())]
    NoRoom {
        /// The map's YAML.
        map: PathBuf,
        /// The robot's radius, m.
        radius: f64,
        /// The widest disc the clearances promise, m.
        widest: f64,
    },
    /// The image is not a PGM or PNG this reader takes, or is damaged.
    #[error("map {}: image {}: {reason}", map.display(), image.display())]
    Image {
        /// The map's YAML.
        map: PathBuf,
        /// The image.
        image: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
}

/// The YAML of a map (every key the format defines; unknown keys are refused).
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapYaml {
    image: String,
    resolution: f64,
    origin: Vec<f64>,
    negate: i64,
    occupied_thresh: f64,
    free_thresh: f64,
    #[serde(default)]
    mode: Option<String>,
}

/// An occupancy grid: cell (i, j) is column i from the left, row j from the bottom, and covers
/// `[origin + res * (i, j), origin + res * (i + 1, j + 1))` in the world frame (m).
#[derive(Debug, Clone)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    /// Per cell, row-major from the bottom row: the chessboard distance in cells to the nearest
    /// blocked cell or the outside, capped at 255; 0 = blocked (occupied or unknown). One byte
    /// per cell answers both "blocked?" and "how far may a ray jump?" from one cache line.
    clear: Vec<u8>,
    /// Free cells, for sampling starts and targets.
    free: Vec<u32>,
    /// Where the map came from (for messages).
    source: String,
    /// `rectangles()`, computed on first use.
    rects: std::sync::OnceLock<Vec<(f64, f64, f64, f64)>>,
}

impl OccupancyGrid {
    /// A grid from explicit cells (`blocked[j * width + i]`, row 0 at the bottom), for generated
    /// worlds and tests.
    pub fn from_cells(
        width: usize,
        height: usize,
        resolution: f64,
        origin: [f64; 2],
        blocked: Vec<bool>,
        source: &str,
    ) -> Self {
        assert_eq!(blocked.len(), width * height, "cells != width * height");
        let blocked: Vec<u8> = blocked.into_iter().map(u8::from).collect();
        let clear = chessboard(&blocked, width, height);
        let free = (0..blocked.len() as u32)
            .filter(|&c| blocked[c as usize] == 0)
            .collect();
        Self {
            width,
            height,
            resolution,
            origin,
            clear,
            free,
            source: source.to_string(),
            rects: std::sync::OnceLock::new(),
        }
    }

    /// Loads `path` (a map YAML), or returns the copy this process already loaded.
    pub fn open(path: &Path) -> Result<Arc<Self>, MapError> {
        static CACHE: Mutex<Option<HashMap<PathBuf, Weak<OccupancyGrid>>>> = Mutex::new(None);
        let key = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        let cache = cache.get_or_insert_with(HashMap::new);
        if let Some(g) = cache.get(&key).and_then(Weak::upgrade) {
            return Ok(g);
        }
        let g = Arc::new(Self::load(path)?);
        cache.retain(|_, w| w.strong_count() > 0);
        cache.insert(key, Arc::downgrade(&g));
        Ok(g)
    }

    /// Reads and checks a map YAML and its image.
    pub fn load(path: &Path) -> Result<Self, MapError> {
        let map = path.to_path_buf();
        let io = |file: &Path, source| MapError::Io {
            map: map.clone(),
            file: file.to_path_buf(),
            source,
        };
        let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
        let y: MapYaml = serde_yaml::from_str(&text).map_err(|e| MapError::Yaml {
            map: map.clone(),
            error: e.to_string(),
        })?;
        let bad = |key, value: String, reason: &str| MapError::Value {
            map: map.clone(),
            key,
            value,
            reason: reason.to_string(),
        };
        if !(y.resolution.is_finite() && y.resolution > 0.0) {
            return Err(bad(
                "resolution",
                y.resolution.to_string(),
                "must be a positive number of metres per cell",
            ));
        }
        if y.origin.len() != 3 || y.origin.iter().any(|v| !v.is_finite()) {
            return Err(bad(
                "origin",
                format!("{:?}", y.origin),
                "must be [x, y, yaw], three finite numbers",
            ));
        }
        if y.origin[2] != 0.0 {
            return Err(bad(
                "origin",
                format!("{:?}", y.origin),
                "a rotated map (yaw != 0) is not supported: rotate the image instead",
            ));
        }
        if !(0..=1).contains(&y.negate) {
            return Err(bad("negate", y.negate.to_string(), "must be 0 or 1"));
        }
        for (key, v) in [
            ("occupied_thresh", y.occupied_thresh),
            ("free_thresh", y.free_thresh),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(key, v.to_string(), "must be a probability in 0..=1"));
            }
        }
        if y.free_thresh >= y.occupied_thresh {
            return Err(bad(
                "free_thresh",
                y.free_thresh.to_string(),
                "must be below occupied_thresh",
            ));
        }
        match y.mode.as_deref() {
            None | Some("trinary") | Some("scale") => {}
            Some(m) => {
                return Err(bad(
                    "mode",
                    format!("{m:?}"),
                    "must be \"trinary\" or \"scale\" (\"raw\" maps are not supported)",
                ))
            }
        }
        let image = path
            .parent()
            .unwrap_or(Path::new("."))
            .join(Path::new(&y.image));
        let bytes = std::fs::read(&image).map_err(|e| io(&image, e))?;
        let img_err = |reason: String| MapError::Image {
            map: map.clone(),
            image: image.clone(),
            reason,
        };
        let (w, h, grey) = if bytes.starts_with(b"P5") {
            read_pgm(&bytes).map_err(img_err)?
        } else if bytes.starts_with(b"\x89PNG") {
            read_png(&bytes).map_err(img_err)?
        } else {
            return Err(img_err("neither a binary PGM (P5) nor a PNG".to_string()));
        };
        // Occupancy probability of a pixel (trinary and scale classify alike here: a planner
        // only needs blocked or not): p = (255 - v) / 255, or v / 255 when negated. Between
        // the thresholds is unknown, and unknown is blocked.
        let mut blocked = vec![false; w * h];
        for row in 0..h {
            let j = h - 1 - row;
            for i in 0..w {
                let v = grey[row * w + i] as f64;
                let p = if y.negate == 1 { v } else { 255.0 - v } / 255.0;
                blocked[j * w + i] = p >= y.free_thresh;
            }
        }
        let g = Self::from_cells(
            w,
            h,
            y.resolution,
            [y.origin[0], y.origin[1]],
            blocked,
            &path.display().to_string(),
        );
        if g.free.is_empty() {
            return Err(img_err("no free cell".to_string()));
        }
        Ok(g)
    }

    /// Cells along x.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Cells along y.
    pub fn height(&self) -> usize {
        self.height
    }
    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// World position of the lower-left corner of cell (0, 0), m.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }
    /// Where the map came from.
    pub fn source(&self) -> &str {
        &self.source
    }
    /// The map's extent `[x0, y0, x1, y1]`, m.
    pub fn bounds(&self) -> [f64; 4] {
        let r = self.resolution;
        [
            self.origin[0],
            self.origin[1],
            self.origin[0] + r * self.width as f64,
            self.origin[1] + r * self.height as f64,
        ]
    }
    /// True when cell (i, j) is blocked; cells outside the map are.
    pub fn is_blocked(&self, i: i64, j: i64) -> bool {
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            return true;
        }
        self.clear[j as usize * self.width + i as usize] == 0
    }

    /// Chessboard clearance of cell (i, j) in cells (0 outside or blocked).
    fn clearance(&self, i: i64, j: i64) -> u8 {
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            return 0;
        }
        self.clear[j as usize * self.width + i as usize]
    }

    /// The radius of the widest disc that surely fits somewhere (m, from the clearances; the
    /// exact widest may be up to a cell more).
    pub fn widest_free_radius(&self) -> f64 {
        let k = self.clear.iter().copied().max().unwrap_or(0) as f64;
        ((k - 1.0) * self.resolution).max(0.0)
    }

    /// A cell centre where a disc of `radius` overlaps nothing, trying the cells of largest
    /// clearance first (`None`: the robot fits nowhere in this map).
    pub fn place_for(&self, radius: f64) -> Option<(f64, f64)> {
        let mut cells: Vec<u32> = self.free.clone();
        cells.sort_unstable_by_key(|&c| std::cmp::Reverse(self.clear[c as usize]));
        let r = self.resolution;
        cells.into_iter().take(4096).find_map(|c| {
            let c = c as usize;
            let x = self.origin[0] + r * ((c % self.width) as f64 + 0.5);
            let y = self.origin[1] + r * ((c / self.width) as f64 + 0.5);
            (!self.overlaps_disc(x, y, radius)).then_some((x, y))
        })
    }

    /// A uniform point of a uniformly drawn free cell.
    pub fn sample_free(&self, rng: &mut crate::seed::SplitMix64) -> (f64, f64) {
        let k = (rng.next_f64() * self.free.len() as f64) as usize;
        let c = self.free[k.min(self.free.len() - 1)] as usize;
        let (i, j) = ((c % self.width) as f64, (c / self.width) as f64);
        let r = self.resolution;
        (
            self.origin[0] + r * (i + rng.next_f64()),
            self.origin[1] + r * (j + rng.next_f64()),
        )
    }

    /// Exact: does a disc of `radius` at (x, y) overlap a blocked cell or leave the map?
    pub fn overlaps_disc(&self, x: f64, y: f64, radius: f64) -> bool {
        let r = self.resolution;
        let (gx, gy) = ((x - self.origin[0]) / r, (y - self.origin[1]) / r);
        let (ci, cj) = (gx.floor() as i64, gy.floor() as i64);
        // From any point of a cell of clearance k, every point within (k - 1) cells is free.
        let k = self.clearance(ci, cj) as f64;
        if k >= 2.0 && radius < (k - 1.0) * r {
            return false;
        }
        let rr = radius / r;
        let (i0, i1) = ((gx - rr).floor() as i64, (gx + rr).floor() as i64);
        let (j0, j1) = ((gy - rr).floor() as i64, (gy + rr).floor() as i64);
        for j in j0..=j1 {
            for i in i0..=i1 {
                if !self.is_blocked(i, j) {
                    continue;
                }
                let dx = (gx - gx.clamp(i as f64, i as f64 + 1.0)).abs();
                let dy = (gy - gy.clamp(j as f64, j as f64 + 1.0)).abs();
                if dx * dx + dy * dy <= rr * rr {
                    return true;
                }
            }
        }
        false
    }

    /// Exact: does a rectangle of half-extents (`hx`, `hy`), rotated by `theta` and centred at
    /// (x, y), overlap a blocked cell or leave the map? (Separating axes: the cell's two and the
    /// rectangle's two.)
    pub fn overlaps_rect(&self, x: f64, y: f64, theta: f64, hx: f64, hy: f64) -> bool {
        let r = self.resolution;
        let (s, c) = theta.sin_cos();
        // The rectangle's extent along the world axes.
        let (ex, ey) = (c.abs() * hx + s.abs() * hy, s.abs() * hx + c.abs() * hy);
        let (gx, gy) = ((x - self.origin[0]) / r, (y - self.origin[1]) / r);
        let (i0, i1) = (floor(gx - ex / r), floor(gx + ex / r));
        let (j0, j1) = (floor(gy - ey / r), floor(gy + ey / r));
        for j in j0..=j1 {
            for i in i0..=i1 {
                if !self.is_blocked(i, j) {
                    continue;
                }
                // The cell's centre relative to the rectangle's, m.
                let (dx, dy) = (
                    self.origin[0] + (i as f64 + 0.5) * r - x,
                    self.origin[1] + (j as f64 + 0.5) * r - y,
                );
                let h = 0.5 * r;
                // World axes: the rectangle's extent against the cell's half-size.
                let sep_world = dx.abs() >= ex + h || dy.abs() >= ey + h;
                // The rectangle's axes: the cell projects to h (|c| + |s|) on each.
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                let hc = h * (c.abs() + s.abs());
                let sep_rect = u.abs() >= hx + hc || v.abs() >= hy + hc;
                if !(sep_world || sep_rect) {
                    return true;
                }
            }
        }
        false
    }

    /// Casts rays from `origin` along unit directions (`dx[i]`, `dy[i]`), keeping in `out[i]` the
    /// nearer of its value and the distance to the first blocked cell (solid: a ray starting in
    /// a blocked cell, or outside the map, reads 0).
    ///
    /// Four rays walk at once, one step each in turn: a walk is a chain of dependent loads and
    /// conversions, and interleaving independent chains lets the CPU overlap them (the readings
    /// are [`OccupancyGrid::cast_one`]'s, bit for bit).
    pub fn cast(&self, origin: (f32, f32), dx: &[f32], dy: &[f32], out: &mut [f32]) {
        // 4 measured fastest (8: 13% slower on a 100 m map, 30 m range).
        const LANES: usize = 4;
        let (ox, oy) = (origin.0 as f64, origin.1 as f64);
        let n = out.len().min(dx.len()).min(dy.len());
        let mut lanes: [Option<(usize, Walk)>; LANES] = [None; LANES];
        let mut next = 0;
        let mut active = 0;
        loop {
            for lane in lanes.iter_mut() {
                if lane.is_none() && next < n {
                    let w = Walk::start(
                        self,
                        ox,
                        oy,
                        dx[next] as f64,
                        dy[next] as f64,
                        out[next] as f64,
                    );
                    match w {
                        Ok(w) => {
                            *lane = Some((next, w));
                            active += 1;
                        }
                        Err(t) => keep(&mut out[next], t),
                    }
                    next += 1;
                }
                if let Some((k, w)) = lane {
                    if let Some(t) = w.advance(self) {
                        keep(&mut out[*k], t);
                        *lane = None;
                        active -= 1;
                    }
                }
            }
            if active == 0 && next >= n {
                return;
            }
        }
    }

    /// One ray: distance to the first blocked cell, or `max_t` if none is nearer.
    pub fn cast_one(&self, ox: f64, oy: f64, ux: f64, uy: f64, max_t: f64) -> f64 {
        let r = self.resolution;
        // In cell units from here on.
        let (gx, gy) = ((ox - self.origin[0]) / r, (oy - self.origin[1]) / r);
        let t_end = max_t / r;
        let (mut i, mut j) = (floor(gx), floor(gy));
        if self.is_blocked(i, j) {
            return 0.0;
        }
        let (si, sj) = (if ux > 0.0 { 1 } else { -1 }, if uy > 0.0 { 1 } else { -1 });
        let (inv_x, inv_y) = (1.0 / ux, 1.0 / uy);
        let (w, h) = (self.width as i64, self.height as i64);
        let mut t = 0.0f64;
        let mut k = self.clear[j as usize * self.width + i as usize];
        loop {
            if k >= 3 {
                // Jump: every cell within k - 1 of this one is free (see the module's doc), so
                // the cell landed in is free and inside the map.
                t += k as f64 - 1.25;
                if t >= t_end {
                    return max_t;
                }
                (i, j) = (floor(gx + t * ux), floor(gy + t * uy));
                k = if i < 0 || j < 0 || i >= w || j >= h {
                    0
                } else {
                    self.clear[j as usize * self.width + i as usize]
                };
                if k == 0 {
                    // Unreachable unless rounding put the point on a far edge: be exact anyway.
                    return self.cast_cells(gx, gy, ux, uy, max_t);
                }
                continue;
            }
            // One cell: the crossings of this cell's exit sides, from the origin (exact).
            let bx = (i + i64::from(ux > 0.0)) as f64;
            let by = (j + i64::from(uy > 0.0)) as f64;
            let tx = if ux != 0.0 {
                (bx - gx) * inv_x
            } else {
                f64::INFINITY
            };
            let ty = if uy != 0.0 {
                (by - gy) * inv_y
            } else {
                f64::INFINITY
            };
            if tx <= ty {
                i += si;
                t = tx;
            } else {
                j += sj;
                t = ty;
            }
            if t >= t_end {
                return max_t;
            }
            if i < 0 || j < 0 || i >= w || j >= h {
                return (t * r).max(0.0);
            }
            k = self.clear[j as usize * self.width + i as usize];
            if k == 0 {
                return (t * r).max(0.0);
            }
        }
    }

    /// The cell-by-cell walk alone (no jumps), from the ray's origin in cell units.
    fn cast_cells(&self, gx: f64, gy: f64, ux: f64, uy: f64, max_t: f64) -> f64 {
        let r = self.resolution;
        let t_end = max_t / r;
        let (mut i, mut j) = (gx.floor() as i64, gy.floor() as i64);
        let (si, sj) = (if ux > 0.0 { 1 } else { -1 }, if uy > 0.0 { 1 } else { -1 });
        loop {
            let tx = if ux != 0.0 {
                ((i + i64::from(ux > 0.0)) as f64 - gx) / ux
            } else {
                f64::INFINITY
            };
            let ty = if uy != 0.0 {
                ((j + i64::from(uy > 0.0)) as f64 - gy) / uy
            } else {
                f64::INFINITY
            };
            let t = if tx <= ty {
                i += si;
                tx
            } else {
                j += sj;
                ty
            };
            if t >= t_end {
                return max_t;
            }
            if self.is_blocked(i, j) {
                return (t * r).max(0.0);
            }
        }
    }

    /// The blocked cells as axis-aligned rectangles `(x, y, half_width, half_height)` (centre
    /// and half-extents, m), merged along rows then between equal runs of consecutive rows:
    /// what rapier needs so that bouncers bounce off the map.
    pub fn rectangles(&self) -> &[(f64, f64, f64, f64)] {
        self.rects.get_or_init(|| self.merge_cells())
    }

    fn merge_cells(&self) -> Vec<(f64, f64, f64, f64)> {
        // Open runs: (i0, i1) -> first row.
        let mut open: HashMap<(usize, usize), usize> = HashMap::new();
        let mut out = Vec::new();
        let r = self.resolution;
        let mut emit = |i0: usize, i1: usize, j0: usize, j1: usize| {
            let (w, h) = ((i1 - i0) as f64 * r, (j1 - j0) as f64 * r);
            out.push((
                self.origin[0] + i0 as f64 * r + w / 2.0,
                self.origin[1] + j0 as f64 * r + h / 2.0,
                w / 2.0,
                h / 2.0,
            ));
        };
        for j in 0..=self.height {
            let mut runs = Vec::new();
            if j < self.height {
                let row = &self.clear[j * self.width..(j + 1) * self.width];
                let mut i = 0;
                while i < self.width {
                    if row[i] == 0 {
                        let s = i;
                        while i < self.width && row[i] == 0 {
                            i += 1;
                        }
                        runs.push((s, i));
                    } else {
                        i += 1;
                    }
                }
            }
            let mut next: HashMap<(usize, usize), usize> = HashMap::new();
            for run in runs {
                next.insert(run, open.remove(&run).unwrap_or(j));
            }
            let mut closed: Vec<_> = open.drain().collect();
            closed.sort_unstable();
            for ((i0, i1), j0) in closed {
                emit(i0, i1, j0, j);
            }
            open = next;
        }
        out
    }
}

/// Keeps the nearer reading.
#[inline(always)]
fn keep(best: &mut f32, t: f64) {
    if t < *best as f64 {
        *best = t as f32;
    }
}

/// One ray's walk through the cells, a step at a time ([`OccupancyGrid::cast_one`] as a state
/// machine, for [`OccupancyGrid::cast`]'s interleaving).
#[derive(Debug, Clone, Copy)]
struct Walk {
    gx: f64,
    gy: f64,
    ux: f64,
    uy: f64,
    inv_x: f64,
    inv_y: f64,
    t: f64,
    t_end: f64,
    max_t: f64,
    i: i64,
    j: i64,
    k: u8,
}

impl Walk {
    /// The walk of one ray, or its reading at once (`Err`: it starts blocked).
    #[inline(always)]
    fn start(
        g: &OccupancyGrid,
        ox: f64,
        oy: f64,
        ux: f64,
        uy: f64,
        max_t: f64,
    ) -> Result<Self, f64> {
        let r = g.resolution;
        let (gx, gy) = ((ox - g.origin[0]) / r, (oy - g.origin[1]) / r);
        let (i, j) = (floor(gx), floor(gy));
        if g.is_blocked(i, j) {
            return Err(0.0);
        }
        Ok(Self {
            gx,
            gy,
            ux,
            uy,
            inv_x: 1.0 / ux,
            inv_y: 1.0 / uy,
            t: 0.0,
            t_end: max_t / r,
            max_t,
            i,
            j,
            k: g.clear[j as usize * g.width + i as usize],
        })
    }

    /// One jump or one cell; `Some(reading)` when the walk is over.
    #[inline(always)]
    fn advance(&mut self, g: &OccupancyGrid) -> Option<f64> {
        let (w, h) = (g.width as i64, g.height as i64);
        if self.k >= 3 {
            self.t += self.k as f64 - 1.25;
            if self.t >= self.t_end {
                return Some(self.max_t);
            }
            self.i = floor(self.gx + self.t * self.ux);
            self.j = floor(self.gy + self.t * self.uy);
            self.k = if self.i < 0 || self.j < 0 || self.i >= w || self.j >= h {
                0
            } else {
                g.clear[self.j as usize * g.width + self.i as usize]
            };
            if self.k == 0 {
                return Some(g.cast_cells(self.gx, self.gy, self.ux, self.uy, self.max_t));
            }
            return None;
        }
        let bx = (self.i + i64::from(self.ux > 0.0)) as f64;
        let by = (self.j + i64::from(self.uy > 0.0)) as f64;
        let tx = if self.ux != 0.0 {
            (bx - self.gx) * self.inv_x
        } else {
            f64::INFINITY
        };
        let ty = if self.uy != 0.0 {
            (by - self.gy) * self.inv_y
        } else {
            f64::INFINITY
        };
        if tx <= ty {
            self.i += if self.ux > 0.0 { 1 } else { -1 };
            self.t = tx;
        } else {
            self.j += if self.uy > 0.0 { 1 } else { -1 };
            self.t = ty;
        }
        if self.t >= self.t_end {
            return Some(self.max_t);
        }
        if self.i < 0 || self.j < 0 || self.i >= w || self.j >= h {
            return Some((self.t * g.resolution).max(0.0));
        }
        self.k = g.clear[self.j as usize * g.width + self.i as usize];
        (self.k == 0).then(|| (self.t * g.resolution).max(0.0))
    }
}

/// `x.floor() as i64` without libm: the default x86-64 target has no SSE4.1 `roundsd`, so
/// `f64::floor` is a library call, and it was a fifth of a long-range scan in a large map.
#[inline(always)]
fn floor(x: f64) -> i64 {
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// Chessboard distance transform: per cell, the distance in cells to the nearest blocked cell,
/// the outside of the grid counting as blocked (two passes; exact for the chessboard metric).
fn chessboard(blocked: &[u8], w: usize, h: usize) -> Vec<u8> {
    let cap = u8::MAX as u32;
    let mut d: Vec<u32> = blocked
        .iter()
        .map(|&b| if b != 0 { 0 } else { cap })
        .collect();
    let at = |d: &Vec<u32>, i: i64, j: i64| -> u32 {
        if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
            0
        } else {
            d[j as usize * w + i as usize]
        }
    };
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let c = j as usize * w + i as usize;
            if d[c] == 0 {
                continue;
            }
            let m = at(&d, i - 1, j)
                .min(at(&d, i - 1, j - 1))
                .min(at(&d, i, j - 1))
                .min(at(&d, i + 1, j - 1));
            d[c] = d[c].min(m + 1);
        }
    }
    for j in (0..h as i64).rev() {
        for i in (0..w as i64).rev() {
            let c = j as usize * w + i as usize;
            if d[c] == 0 {
                continue;
            }
            let m = at(&d, i + 1, j)
                .min(at(&d, i + 1, j + 1))
                .min(at(&d, i, j + 1))
                .min(at(&d, i - 1, j + 1));
            d[c] = d[c].min(m + 1);
        }
    }
    d.into_iter().map(|v| v.min(cap) as u8).collect()
}

/// A binary PGM (`P5`, maxval < 256, `#` comments between header fields): width, height and the
/// grey values row by row from the top.
fn read_pgm(b: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let mut pos = 2;
    let mut field = || -> Result<usize, String> {
        loop {
            match b.get(pos) {
                Some(c) if c.is_ascii_whitespace() => pos += 1,
                Some(b'#') => {
                    while b.get(pos).is_some_and(|&c| c != b'\n') {
                        pos += 1;
                    }
                }
                Some(_) => break,
                None => return Err("the PGM header ends early".into()),
            }
        }
        let s = pos;
        while b.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        std::str::from_utf8(&b[s..pos])
            .ok()
            .and_then(|t| t.parse().ok())
            .ok_or_else(|| format!("a PGM header field at byte {s} is not a number"))
    };
    let (w, h, maxval) = (field()?, field()?, field()?);
    if maxval == 0 || maxval > 255 {
        return Err(format!(
            "maxval {maxval}: only 8-bit PGMs (maxval 1..=255) are read"
        ));
    }
    check_size(w, h)?;
    // Exactly one whitespace byte separates the header from the pixels.
    let start = pos + 1;
    let need = w * h;
    let px = b
        .get(start..start + need)
        .ok_or_else(|| format!("{w} x {h} needs {need} pixel bytes, the file has fewer"))?;
    let scale = |v: u8| ((v as u32 * 255 + maxval as u32 / 2) / maxval as u32).min(255) as u8;
    Ok((w, h, px.iter().map(|&v| scale(v)).collect()))
}

/// A PNG in any colour type: grey values (colour channels averaged, alpha ignored, 16-bit
/// samples by their high byte) row by row from the top.
fn read_png(b: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(b));
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec.read_info().map_err(|e| e.to_string())?;
    let (w, h) = (reader.info().width as usize, reader.info().height as usize);
    check_size(w, h)?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buf).map_err(|e| e.to_string())?;
    let channels = frame.color_type.samples();
    let colour = match frame.color_type {
        png::ColorType::Grayscale | png::ColorType::GrayscaleAlpha => 1,
        _ => 3,
    };
    let line = frame.line_size;
    let mut grey = Vec::with_capacity(w * h);
    for row in 0..h {
        let l = &buf[row * line..row * line + w * channels];
        for px in l.chunks_exact(channels) {
            let s: u32 = px[..colour].iter().map(|&v| v as u32).sum();
            grey.push((s / colour as u32) as u8);
        }
    }
    Ok((w, h, grey))
}

fn check_size(w: usize, h: usize) -> Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!("{w} x {h} pixels: empty"));
    }
    if w.saturating_mul(h) > MAX_CELLS {
        return Err(format!(
            "{w} x {h} pixels: more than {MAX_CELLS} cells (crop or coarsen it)"
        ));
    }
    Ok(())
}

/// Writes a map (YAML and binary PGM, occupied black, free white) for tests, benchmarks and
/// generated worlds: `blocked[j * width + i]` with row 0 at the bottom.
pub fn write_map(
    yaml: &Path,
    width: usize,
    height: usize,
    resolution: f64,
    origin: [f64; 2],
    blocked: &[bool],
) -> std::io::Result<()> {
    let stem = yaml
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "map".into());
    let image = format!("{stem}.pgm");
    let mut pgm = format!("P5\n{width} {height}\n255\n").into_bytes();
    for row in 0..height {
        let j = height - 1 - row;
        pgm.extend((0..width).map(|i| if blocked[j * width + i] { 0u8 } else { 254 }));
    }
    let dir = yaml.parent().unwrap_or(Path::new("."));
    crate::fsutil::write_atomic(&dir.join(&image), &pgm)?;
    let text = format!(
        "image: {image}\nresolution: {resolution}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        origin[0], origin[1]
    );
    crate::fsutil::write_atomic(yaml, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed::SplitMix64;

    /// A fresh temp dir for one test.
    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("navfleet-map-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A random map: each cell blocked with probability `p`.
    fn noise(w: usize, h: usize, p: f64, seed: u64) -> Vec<bool> {
        let mut rng = SplitMix64::new(seed);
        (0..w * h).map(|_| rng.next_f64() < p).collect()
    }

    /// Exact f64 reference: the nearest entry of the ray into any blocked cell, the outside
    /// included (slab test per cell).
    fn brute_cast(g: &OccupancyGrid, o: (f64, f64), u: (f64, f64), max_t: f64) -> f64 {
        let r = g.resolution;
        let [x0, y0, x1, y1] = g.bounds();
        let inside = |x: f64, y: f64| x >= x0 && x < x1 && y >= y0 && y < y1;
        if !inside(o.0, o.1) {
            return 0.0;
        }
        let mut best = max_t;
        // Leaving the map: the exit through its edge.
        let exit = |p: f64, v: f64, lo: f64, hi: f64| {
            if v > 0.0 {
                (hi - p) / v
            } else if v < 0.0 {
                (lo - p) / v
            } else {
                f64::INFINITY
            }
        };
        best = best.min(exit(o.0, u.0, x0, x1).min(exit(o.1, u.1, y0, y1)));
        for j in 0..g.height {
            for i in 0..g.width {
                if !g.is_blocked(i as i64, j as i64) {
                    continue;
                }
                let (cx0, cy0) = (g.origin[0] + r * i as f64, g.origin[1] + r * j as f64);
                let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                let mut miss = false;
                for (p, v, a, b) in [(o.0, u.0, cx0, cx0 + r), (o.1, u.1, cy0, cy0 + r)] {
                    if v == 0.0 {
                        miss |= p < a || p > b;
                    } else {
                        let (s, t) = ((a - p) / v, (b - p) / v);
                        lo = lo.max(s.min(t));
                        hi = hi.min(s.max(t));
                    }
                }
                if !miss && lo <= hi && hi >= 0.0 {
                    best = best.min(lo.max(0.0));
                }
            }
        }
        best
    }

    #[test]
    fn ray_walk_matches_exact_cell_geometry() {
        let mut rng = SplitMix64::new(7);
        let mut worst = 0.0f64;
        let mut rays = 0;
        for (w, h, p, res) in [
            (40, 30, 0.05, 0.05),
            (64, 64, 0.01, 0.1),
            (25, 50, 0.3, 0.2),
        ] {
            let g =
                OccupancyGrid::from_cells(w, h, res, [-1.3, -0.7], noise(w, h, p, w as u64), "t");
            let [x0, y0, x1, y1] = g.bounds();
            for _ in 0..400 {
                let o = (
                    rng.uniform(x0 - 0.2, x1 + 0.2),
                    rng.uniform(y0 - 0.2, y1 + 0.2),
                );
                let a = rng.uniform(0.0, std::f64::consts::TAU);
                // Every 50th ray exactly along an axis.
                let u = if rays % 50 == 0 {
                    (0.0, 1.0)
                } else {
                    (a.cos(), a.sin())
                };
                rays += 1;
                let max_t = rng.uniform(0.1, 8.0);
                let got = g.cast_one(o.0, o.1, u.0, u.1, max_t);
                let want = brute_cast(&g, o, u, max_t);
                let d = (got - want).abs();
                assert!(
                    d < 1e-9,
                    "{w}x{h}: origin {o:?} dir {u:?}: walk {got}, exact {want}"
                );
                worst = worst.max(d);
            }
        }
        eprintln!("ray walk: {rays} rays, largest difference {worst:.1e} m");
    }

    #[test]
    fn interleaved_casts_equal_single_walks() {
        let (w, h) = (120, 90);
        let g = OccupancyGrid::from_cells(w, h, 0.05, [-3.0, -2.0], noise(w, h, 0.03, 11), "t");
        let mut rng = SplitMix64::new(4);
        for n in [1usize, 3, 4, 5, 37, 360] {
            let o = (rng.uniform(-3.2, 3.2) as f32, rng.uniform(-2.2, 2.7) as f32);
            let (dx, dy): (Vec<f32>, Vec<f32>) = (0..n)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / n as f64 + 0.3;
                    (a.cos() as f32, a.sin() as f32)
                })
                .unzip();
            let mut out: Vec<f32> = (0..n).map(|_| rng.uniform(0.5, 9.0) as f32).collect();
            let want: Vec<f32> = out
                .iter()
                .zip(dx.iter().zip(&dy))
                .map(|(&m, (&x, &y))| {
                    let t = g.cast_one(o.0 as f64, o.1 as f64, x as f64, y as f64, m as f64);
                    if t < m as f64 {
                        t as f32
                    } else {
                        m
                    }
                })
                .collect();
            g.cast(o, &dx, &dy, &mut out);
            assert_eq!(out, want, "{n} rays from {o:?}");
        }
    }

    #[test]
    fn disc_overlap_is_exact() {
        let (w, h) = (50, 40);
        let g = OccupancyGrid::from_cells(w, h, 0.05, [0.0, 0.0], noise(w, h, 0.02, 3), "t");
        let mut rng = SplitMix64::new(9);
        let mut hits = 0;
        for _ in 0..3000 {
            let (x, y, r) = (
                rng.uniform(-0.1, 2.6),
                rng.uniform(-0.1, 2.1),
                rng.uniform(0.01, 0.4),
            );
            // Reference: distance to every blocked cell and to the outside.
            let outside = x - r < 0.0 || y - r < 0.0 || x + r > 2.5 || y + r > 2.0;
            let cells = (0..w * h).any(|c| {
                let (i, j) = ((c % w) as f64 * 0.05, (c / w) as f64 * 0.05);
                g.clear[c] == 0 && {
                    let dx = x - x.clamp(i, i + 0.05);
                    let dy = y - y.clamp(j, j + 0.05);
                    dx * dx + dy * dy <= r * r
                }
            });
            let want = outside || cells;
            assert_eq!(g.overlaps_disc(x, y, r), want, "({x}, {y}) r {r}");
            hits += usize::from(want);
        }
        assert!(hits > 300 && hits < 2700, "{hits}");
    }

    #[test]
    fn rect_overlap_agrees_with_point_sampling_away_from_touching() {
        let (w, h) = (40, 30);
        let g = OccupancyGrid::from_cells(w, h, 0.05, [0.0, 0.0], noise(w, h, 0.03, 8), "t");
        let mut rng = SplitMix64::new(21);
        let inside_blocked = |x: f64, y: f64| g.is_blocked(floor(x / 0.05), floor(y / 0.05));
        // Any sampled point of the rectangle grown (or shrunk) by `m` in a blocked cell.
        let sampled = |x: f64, y: f64, th: f64, hx: f64, hy: f64, m: f64| {
            let (s, c) = th.sin_cos();
            let (ax, ay) = (hx + m, hy + m);
            let n = 60;
            (0..=n).any(|a| {
                (0..=n).any(|b| {
                    let lx = -ax + 2.0 * ax * a as f64 / n as f64;
                    let ly = -ay + 2.0 * ay * b as f64 / n as f64;
                    inside_blocked(x + c * lx - s * ly, y + s * lx + c * ly)
                })
            })
        };
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..300 {
            let (x, y) = (rng.uniform(0.2, 1.8), rng.uniform(0.2, 1.3));
            let th = rng.uniform(-3.2, 3.2);
            let (hx, hy) = (rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.1));
            let got = g.overlaps_rect(x, y, th, hx, hy);
            if sampled(x, y, th, hx, hy, -0.004) {
                assert!(got, "({x}, {y}) {th} {hx}x{hy}: overlaps but not reported");
                hits += 1;
            } else if !sampled(x, y, th, hx, hy, 0.004) {
                assert!(!got, "({x}, {y}) {th} {hx}x{hy}: reported but clear");
                misses += 1;
            }
        }
        assert!(hits > 30 && misses > 30, "{hits} {misses}");
    }

    #[test]
    fn rectangles_cover_exactly_the_blocked_cells() {
        let (w, h) = (37, 23);
        let g = OccupancyGrid::from_cells(w, h, 0.1, [1.0, 2.0], noise(w, h, 0.4, 5), "t");
        let mut covered = vec![0u8; w * h];
        for &(x, y, hx, hy) in g.rectangles() {
            let i0 = ((x - hx - 1.0) / 0.1).round() as usize;
            let i1 = ((x + hx - 1.0) / 0.1).round() as usize;
            let j0 = ((y - hy - 2.0) / 0.1).round() as usize;
            let j1 = ((y + hy - 2.0) / 0.1).round() as usize;
            for j in j0..j1 {
                for i in i0..i1 {
                    covered[j * w + i] += 1;
                }
            }
        }
        let blocked: Vec<u8> = g.clear.iter().map(|&k| u8::from(k == 0)).collect();
        assert_eq!(covered, blocked, "every blocked cell once, no free cell");
        assert!(g.rectangles().len() < blocked.iter().filter(|&&b| b != 0).count());
    }

    #[test]
    fn pgm_and_png_read_alike_and_thresholds_classify() {
        let d = tmp("formats");
        // 4 x 2: black, white, map_saver's unknown grey, light grey (free: p = 0.18).
        let px = [0u8, 254, 205, 209, 254, 0, 254, 254];
        let mut pgm = b"P5\n# comment\n4 2\n255\n".to_vec();
        pgm.extend(px);
        std::fs::write(d.join("a.pgm"), &pgm).unwrap();
        let yaml = |img: &str| {
            format!("image: {img}\nresolution: 0.5\norigin: [-1.0, -0.5, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
        };
        std::fs::write(d.join("a.yaml"), yaml("a.pgm")).unwrap();
        {
            let f = std::fs::File::create(d.join("a.png")).unwrap();
            let mut e = png::Encoder::new(f, 4, 2);
            e.set_color(png::ColorType::Rgb);
            let rgb: Vec<u8> = px.iter().flat_map(|&v| [v, v, v]).collect();
            e.write_header().unwrap().write_image_data(&rgb).unwrap();
        }
        std::fs::write(d.join("b.yaml"), yaml("a.png")).unwrap();
        let a = OccupancyGrid::load(&d.join("a.yaml")).unwrap();
        let b = OccupancyGrid::load(&d.join("b.yaml")).unwrap();
        let blocked = |g: &OccupancyGrid| {
            g.clear
                .iter()
                .map(|&k| u8::from(k == 0))
                .collect::<Vec<_>>()
        };
        assert_eq!(blocked(&a), blocked(&b));
        // Bottom row (j = 0) is the image's last row.
        assert_eq!(blocked(&a), vec![0, 1, 0, 0, 1, 0, 1, 0]);
        assert_eq!(a.bounds(), [-1.0, -0.5, 1.0, 0.5]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_maps_are_errors_naming_the_file_and_the_reason() {
        let d = tmp("bad");
        let good_pgm = {
            let mut v = b"P5\n4 4\n255\n".to_vec();
            v.extend([254u8; 16]);
            v
        };
        std::fs::write(d.join("ok.pgm"), &good_pgm).unwrap();
        let base = "image: ok.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
        let cases: Vec<(&str, String, &str)> = vec![
            (
                "unknown key",
                format!("{base}colour: red\n"),
                "unknown field `colour`",
            ),
            (
                "missing key",
                base.replace("negate: 0\n", ""),
                "missing field `negate`",
            ),
            ("resolution", base.replace("0.05", "-1"), "resolution = -1"),
            (
                "origin",
                base.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]"),
                "origin = [0.0, 0.0]",
            ),
            (
                "yaw",
                base.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0, 0.5]"),
                "rotated map",
            ),
            (
                "negate",
                base.replace("negate: 0", "negate: 2"),
                "negate = 2",
            ),
            (
                "thresholds",
                base.replace("0.196", "0.7"),
                "free_thresh = 0.7",
            ),
            ("mode", format!("{base}mode: raw\n"), "mode = \"raw\""),
            (
                "no image",
                base.replace("ok.pgm", "missing.pgm"),
                "missing.pgm",
            ),
            (
                "not an image",
                base.replace("ok.pgm", "bad.yaml"),
                "neither a binary PGM",
            ),
        ];
        for (what, text, expect) in cases {
            std::fs::write(d.join("bad.yaml"), &text).unwrap();
            let e = OccupancyGrid::load(&d.join("bad.yaml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("bad.yaml"), "{what}: the file is not named: {e}");
            assert!(e.contains(expect), "{what}: {e}");
        }
        for (what, bytes, expect) in [
            (
                "truncated",
                b"P5\n4 4\n255\n\xfe\xfe".to_vec(),
                "needs 16 pixel bytes",
            ),
            ("16-bit", b"P5\n4 4\n65535\n".to_vec(), "maxval 65535"),
            ("header", b"P5\n4".to_vec(), "header ends early"),
            (
                "all blocked",
                [b"P5\n2 2\n255\n".as_slice(), &[0, 0, 0, 0]].concat(),
                "no free cell",
            ),
        ] {
            std::fs::write(d.join("x.pgm"), bytes).unwrap();
            std::fs::write(d.join("x.yaml"), base.replace("ok.pgm", "x.pgm")).unwrap();
            let e = OccupancyGrid::load(&d.join("x.yaml"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("x.pgm") && e.contains(expect), "{what}: {e}");
        }
        let e = OccupancyGrid::load(&d.join("nope.yaml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("nope.yaml"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_map_without_room_for_the_robot_is_refused_by_env_new() {
        let d = tmp("room");
        // 12 x 12 cells of 5 cm with a free 4 x 4 patch: 0.2 m wide, the robot is 0.3 m.
        let mut blocked = vec![true; 144];
        for j in 4..8 {
            for i in 4..8 {
                blocked[j * 12 + i] = false;
            }
        }
        write_map(&d.join("tight.yaml"), 12, 12, 0.05, [0.0, 0.0], &blocked).unwrap();
        let world: crate::sim::WorldConfig = toml::from_str(&format!(
            "map = {:?}",
            d.join("tight.yaml").display().to_string()
        ))
        .unwrap();
        let cfg = crate::sim::EnvConfig {
            world,
            ..Default::default()
        };
        let e = crate::sim::Env::new(&cfg, 1).unwrap_err().to_string();
        assert!(
            e.contains("tight.yaml") && e.contains("no free cell has room"),
            "{e}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
