//! Episode animations as GIF files (`launcher eval --animate`, `launcher render --animate`): the
//! world, moving obstacles, the robot's path, its LiDAR rays and the current target, one frame
//! after every k-th action.
//!
//! Frames are rasterised here into an indexed pixel buffer (filled polygons and discs, lines; no
//! anti-aliasing) and written with the `gif` crate under one small fixed global palette. Measured on
//! 200 frames of 400 x 400 px before choosing: 4.4x faster and 2.8x smaller than plotters'
//! `bitmap_gif`, which quantises every anti-aliased frame into a palette of its own. Framing,
//! outlines and colours are the static figures' (`draw.rs`), so a frame looks like
//! `launcher render`'s picture without axes. Each frame after the first stores only the rectangle
//! that changed since the previous one, drawn over it.

use crate::scene::{self, WorldView};
use anyhow::{bail, Context, Result};
use navfleet_core::sim::Env;
use std::path::{Path, PathBuf};

/// Default `--animate-every`: one frame per 2 actions (100 ms of simulated time at the papers'
/// 50 ms actions) shown for [`FRAME_DELAY_CS`]: 2.5x real time, so a 100-step attempt plays in
/// 2 s and a 600-step time-out in 12 s.
pub const DEFAULT_EVERY: u32 = 2;
/// Default `--animate-size`, pixels (square frames).
pub const DEFAULT_SIZE: u32 = 400;
/// Default `--animate-targets`: attempts animated by `launcher eval --animate`.
pub const DEFAULT_TARGETS: u32 = 3;
/// Smallest and largest `--animate-size`, pixels.
pub const SIZE_RANGE: std::ops::RangeInclusive<u32> = 64..=2048;
/// Largest `--animate-every`.
pub const MAX_EVERY: u32 = 100_000;
/// Largest `--animate-targets`.
pub const MAX_TARGETS: u32 = 1000;
/// Most frames one animation may have (a few MB at the default size).
pub const MAX_FRAMES: u64 = 10_000;
/// Delay of each frame, centiseconds (40 ms: browsers raise delays of 10 ms or less to about
/// 100 ms, so anything >= 20 ms plays as asked).
pub const FRAME_DELAY_CS: u16 = 4;
/// Delay of the last frame before the loop starts again, centiseconds.
pub const LAST_FRAME_DELAY_CS: u16 = 100;

/// What to animate and how: the `--animate*` flags.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnimateRequest {
    /// Output file (`.gif`).
    pub out: PathBuf,
    /// One frame after every `every`-th action.
    pub every: u32,
    /// Side of the square frames, pixels.
    pub size: u32,
}

impl AnimateRequest {
    /// Checks the output name and ranges (errors name the flag) and that at most `max_steps`
    /// steps make at most [`MAX_FRAMES`] frames; `what` says where `max_steps` comes from.
    pub fn validate(&self, max_steps: u64, what: &str) -> Result<()> {
        let ext = self
            .out
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        if ext.as_deref() != Some("gif") {
            bail!(
                "--animate {}: the animation file must end in .gif",
                self.out.display()
            );
        }
        if !SIZE_RANGE.contains(&self.size) {
            bail!(
                "--animate-size {}: must be in {}..={} pixels",
                self.size,
                SIZE_RANGE.start(),
                SIZE_RANGE.end()
            );
        }
        if self.every == 0 || self.every > MAX_EVERY {
            bail!("--animate-every {}: must be in 1..={MAX_EVERY}", self.every);
        }
        let frames = frame_count(max_steps, self.every);
        if frames > MAX_FRAMES {
            bail!(
                "--animate-every {}: {what} ({max_steps} steps) can make up to {frames} frames, more than {MAX_FRAMES}; raise --animate-every or animate fewer steps",
                self.every
            );
        }
        Ok(())
    }
}

/// Frames of an animation of `steps` actions: the start, then one after every `every`-th action.
pub fn frame_count(steps: u64, every: u32) -> u64 {
    1 + steps / every.max(1) as u64
}

/// What was written: the `ANIMATE` summary line's figures.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AnimationSummary {
    /// The file.
    pub out: PathBuf,
    /// Frames in it.
    pub frames: u64,
    /// Actions animated.
    pub steps: u64,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// File size.
    pub bytes: u64,
}

impl AnimationSummary {
    /// The one-line summary `launcher eval/render --animate` print.
    pub fn line(&self) -> String {
        format!(
            "ANIMATE out={} frames={} steps={} width={} height={} bytes={}",
            self.out.display(),
            self.frames,
            self.steps,
            self.width,
            self.height,
            self.bytes
        )
    }
}

/// Palette indices.
mod ink {
    pub(super) const BACKGROUND: u8 = 0;
    pub(super) const BLACK: u8 = 1;
    pub(super) const OBSTACLE: u8 = 2;
    pub(super) const MOVER: u8 = 3;
    pub(super) const ROBOT: u8 = 4;
    pub(super) const TARGET: u8 = 5;
    pub(super) const RAY_HIT: u8 = 6;
    pub(super) const RAY: u8 = 7;
    pub(super) const PATH: u8 = 8;
}

/// Opacity of the path line over the background.
const PATH_ALPHA: f64 = 0.45;

/// `c` at opacity `alpha` over white (what plotters' `mix` gives on the figures' background).
fn on_white(c: scene::Rgb, alpha: f64) -> [u8; 3] {
    let m = |v: u8| (v as f64 * alpha + 255.0 * (1.0 - alpha)).round() as u8;
    [m(c.0), m(c.1), m(c.2)]
}

/// The global palette, in `ink` order, padded to 16 entries.
fn palette() -> Vec<u8> {
    let colours = [
        [255, 255, 255],
        [0, 0, 0],
        on_white(scene::OBSTACLE, 1.0),
        on_white(scene::MOVER, scene::MOVER_ALPHA),
        on_white(scene::ROBOT, scene::ROBOT_ALPHA),
        on_white(scene::TARGET, 1.0),
        on_white(scene::RAY, 1.0),
        on_white(scene::RAY, scene::RAY_ALPHA),
        on_white(scene::ROBOT, PATH_ALPHA),
    ];
    let mut p: Vec<u8> = colours.iter().flatten().copied().collect();
    p.resize(16 * 3, 255);
    p
}

/// An indexed-colour raster with a world-to-pixel mapping (y up in the world, down in pixels).
#[derive(Debug, Clone)]
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
    /// Pixels per metre.
    scale: f64,
}

impl Canvas {
    fn new(world: &WorldView, w: u32, h: u32) -> Self {
        let (ex, _) = world.shown_half_extent(w as f64, h as f64);
        Self {
            w: w as usize,
            h: h as usize,
            px: vec![ink::BACKGROUND; w as usize * h as usize],
            scale: w as f64 / (2.0 * ex),
        }
    }

    /// Pixel coordinates (continuous; pixel (i, j) covers [i, i+1) x [j, j+1)) of a world point.
    fn to_px(&self, p: (f64, f64)) -> (f64, f64) {
        (
            self.w as f64 / 2.0 + p.0 * self.scale,
            self.h as f64 / 2.0 - p.1 * self.scale,
        )
    }

    fn clear(&mut self) {
        self.px.fill(ink::BACKGROUND);
    }

    fn put(&mut self, x: i64, y: i64, c: u8) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.px[y as usize * self.w + x as usize] = c;
        }
    }

    /// Fills the polygon `pts` (world coordinates; even-odd rule, pixel centres inside).
    fn fill_polygon(&mut self, pts: &[(f64, f64)], c: u8) {
        let p: Vec<(f64, f64)> = pts.iter().map(|&q| self.to_px(q)).collect();
        if p.len() < 3 {
            return;
        }
        let (y0, y1) = p
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), q| (a.min(q.1), b.max(q.1)));
        let row0 = (y0 - 0.5).ceil().max(0.0) as i64;
        let row1 = ((y1 - 0.5).floor() as i64).min(self.h as i64 - 1);
        let mut xs: Vec<f64> = Vec::new();
        for row in row0..=row1 {
            let yc = row as f64 + 0.5;
            xs.clear();
            for i in 0..p.len() {
                let (a, b) = (p[i], p[(i + 1) % p.len()]);
                if (a.1 <= yc) != (b.1 <= yc) {
                    xs.push(a.0 + (yc - a.1) / (b.1 - a.1) * (b.0 - a.0));
                }
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                let x0 = (pair[0] - 0.5).ceil().max(0.0) as i64;
                let x1 = ((pair[1] - 0.5).floor() as i64).min(self.w as i64 - 1);
                for x in x0..=x1 {
                    self.put(x, row, c);
                }
            }
        }
    }

    /// A disc of `r_px` pixels around the world point `p`.
    fn disc_px(&mut self, p: (f64, f64), r_px: f64, c: u8) {
        let (cx, cy) = self.to_px(p);
        let r = r_px.max(0.5);
        for y in (cy - r).floor() as i64..=(cy + r).ceil() as i64 {
            for x in (cx - r).floor() as i64..=(cx + r).ceil() as i64 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// A line between world points, `width` pixels wide (a square brush).
    fn line(&mut self, a: (f64, f64), b: (f64, f64), width: u32, c: u8) {
        let (pa, pb) = (self.to_px(a), self.to_px(b));
        let n = (pb.0 - pa.0).abs().max((pb.1 - pa.1).abs()).ceil().max(1.0) as i64;
        let lo = -((width as i64 - 1) / 2);
        let hi = lo + width.max(1) as i64 - 1;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = (pa.0 + t * (pb.0 - pa.0)).floor() as i64;
            let y = (pa.1 + t * (pb.1 - pa.1)).floor() as i64;
            for dy in lo..=hi {
                for dx in lo..=hi {
                    self.put(x + dx, y + dy, c);
                }
            }
        }
    }

    /// A closed polyline through world points.
    fn outline(&mut self, pts: &[(f64, f64)], width: u32, c: u8) {
        for i in 0..pts.len() {
            self.line(pts[i], pts[(i + 1) % pts.len()], width, c);
        }
    }

    /// An open polyline through world points.
    fn polyline(&mut self, pts: &[(f64, f64)], width: u32, c: u8) {
        for w in pts.windows(2) {
            self.line(w[0], w[1], width, c);
        }
    }
}

/// Draws one env state: what `render.rs`'s `WorldSnapshot` draws, plus the path so far.
fn draw_state(cv: &mut Canvas, env: &Env, path: &[(f64, f64)]) {
    // Line widths grow with the frame: 1 px at 400 px and below.
    let lw = (cv.w as u32 / 400).max(1);
    let world = WorldView::of(env);
    cv.clear();
    cv.outline(&world.boundary_outline(), lw + 1, ink::BLACK);
    for o in &world.obstacles {
        cv.fill_polygon(&scene::shape_outline(o), ink::OBSTACLE);
    }
    for o in &world.movers {
        cv.fill_polygon(&scene::shape_outline(o), ink::MOVER);
    }
    cv.polyline(path, lw, ink::PATH);
    let pose = env.robot_pose();
    let max = env.config().lidar.max_range;
    let ends = env.ray_endpoints();
    for e in &ends {
        cv.line((pose.x, pose.y), (e[0] as f64, e[1] as f64), lw, ink::RAY);
    }
    for (e, &r) in ends.iter().zip(env.ranges()) {
        if r < max - 1e-4 {
            cv.disc_px((e[0] as f64, e[1] as f64), 2.0 * lw as f64, ink::RAY_HIT);
        }
    }
    let t = env.target();
    let reach = env.config().episode.reach_distance as f64;
    cv.outline(
        &scene::circle_points(t[0], t[1], reach, 32),
        lw + 1,
        ink::TARGET,
    );
    let arm = 4.0 * lw as f64 / cv.scale;
    cv.line(
        (t[0] - arm, t[1] - arm),
        (t[0] + arm, t[1] + arm),
        lw + 1,
        ink::TARGET,
    );
    cv.line(
        (t[0] - arm, t[1] + arm),
        (t[0] + arm, t[1] - arm),
        lw + 1,
        ink::TARGET,
    );
    let r = env.config().robot.radius as f64;
    cv.fill_polygon(
        &scene::robot_outline(pose, r, env.config().robot.footprint),
        ink::ROBOT,
    );
    let tip = (
        pose.x + 1.6 * r * pose.theta.cos(),
        pose.y + 1.6 * r * pose.theta.sin(),
    );
    cv.line((pose.x, pose.y), tip, lw + 1, ink::BLACK);
}

/// One frame of `env` as RGB bytes (row-major, `height` rows of `width` x 3), drawn exactly like
/// an animation frame (no path): what the Python package's `render()` returns. Errors name a
/// size outside 16..=4096.
pub fn frame_rgb(env: &Env, width: u32, height: u32) -> Result<Vec<u8>> {
    for (name, v) in [("width", width), ("height", height)] {
        if !(16..=4096).contains(&v) {
            bail!("render {name} {v} is outside 16..=4096 pixels");
        }
    }
    let mut cv = Canvas::new(&WorldView::of(env), width, height);
    draw_state(&mut cv, env, &[]);
    let pal = palette();
    let mut rgb = Vec::with_capacity(cv.px.len() * 3);
    for &i in &cv.px {
        rgb.extend_from_slice(&pal[i as usize * 3..i as usize * 3 + 3]);
    }
    Ok(rgb)
}

/// The smallest rectangle (x, y, w, h) holding every pixel where `a` and `b` differ, or `None`.
fn changed_rect(a: &[u8], b: &[u8], w: usize) -> Option<(usize, usize, usize, usize)> {
    let rows: Vec<usize> = (0..a.len() / w)
        .filter(|&y| a[y * w..(y + 1) * w] != b[y * w..(y + 1) * w])
        .collect();
    let (&y0, &y1) = (rows.first()?, rows.last()?);
    let (mut x0, mut x1) = (w, 0);
    for &y in &rows {
        let (ra, rb) = (&a[y * w..(y + 1) * w], &b[y * w..(y + 1) * w]);
        if let Some(first) = (0..w).find(|&x| ra[x] != rb[x]) {
            x0 = x0.min(first);
            x1 = x1.max((0..w).rev().find(|&x| ra[x] != rb[x]).unwrap_or(first));
        }
    }
    Some((x0, y0, x1 - x0 + 1, y1 - y0 + 1))
}

/// Records an episode (or an evaluation) frame by frame and writes it as a GIF on
/// [`Animator::finish`]. Call [`Animator::restart`] at every reset (the path starts again) and
/// [`Animator::step`] after every action.
pub struct Animator {
    req: AnimateRequest,
    canvas: Canvas,
    /// The last frame written (what the GIF shows before the next one).
    shown: Vec<u8>,
    /// The latest frame, not yet written (its delay depends on whether another follows).
    pending: Option<Vec<u8>>,
    encoder: gif::Encoder<Vec<u8>>,
    path: Vec<(f64, f64)>,
    steps: u64,
    /// Frames drawn (the pending one included).
    frames: u64,
    /// Frames written to the encoder.
    written: u64,
}

impl std::fmt::Debug for Animator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // `gif::Encoder` has no Debug.
        f.debug_struct("Animator")
            .field("req", &self.req)
            .field("steps", &self.steps)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

fn enc_err(e: gif::EncodingError) -> anyhow::Error {
    anyhow::anyhow!("encoding the GIF: {e}")
}

impl Animator {
    /// Starts an animation of `env`'s world (its boundary fixes the framing) with the current
    /// state as the first frame. `req` must have passed [`AnimateRequest::validate`].
    pub fn new(req: &AnimateRequest, env: &Env) -> Result<Self> {
        let (w, h) = (req.size, req.size);
        let canvas = Canvas::new(&WorldView::of(env), w, h);
        let mut encoder =
            gif::Encoder::new(Vec::new(), w as u16, h as u16, &palette()).map_err(enc_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(enc_err)?;
        let mut a = Self {
            req: req.clone(),
            shown: vec![ink::BACKGROUND; canvas.px.len()],
            canvas,
            pending: None,
            encoder,
            path: Vec::new(),
            steps: 0,
            frames: 0,
            written: 0,
        };
        a.restart(env);
        a.frame(env)?;
        Ok(a)
    }

    /// The env was reset: the path starts again at the robot's pose.
    pub fn restart(&mut self, env: &Env) {
        let p = env.robot_pose();
        self.path.clear();
        self.path.push((p.x, p.y));
    }

    /// One action was taken: extends the path, and draws a frame after every `every`-th.
    pub fn step(&mut self, env: &Env) -> Result<()> {
        let p = env.robot_pose();
        self.path.push((p.x, p.y));
        self.steps += 1;
        if self.steps.is_multiple_of(self.req.every as u64) {
            self.frame(env)?;
        }
        Ok(())
    }

    /// Actions seen so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn frame(&mut self, env: &Env) -> Result<()> {
        draw_state(&mut self.canvas, env, &self.path);
        self.flush(FRAME_DELAY_CS)?;
        self.pending = Some(self.canvas.px.clone());
        self.frames += 1;
        Ok(())
    }

    /// Writes the pending frame with `delay`: the first in full, later ones as the rectangle that
    /// changed since the frame before, drawn over it (an unchanged frame is one pixel).
    fn flush(&mut self, delay: u16) -> Result<()> {
        let Some(px) = self.pending.take() else {
            return Ok(());
        };
        let w = self.canvas.w;
        let (x, y, fw, fh) = if self.written == 0 {
            (0, 0, w, self.canvas.h)
        } else {
            changed_rect(&self.shown, &px, w).unwrap_or((0, 0, 1, 1))
        };
        // Not with the unchanged pixels inside the rectangle made transparent: on the white
        // background that doubles the ink LZW must encode (measured: files 15% larger).
        let sub: Vec<u8> = (y..y + fh)
            .flat_map(|r| px[r * w + x..r * w + x + fw].iter().copied())
            .collect();
        let mut f = gif::Frame::from_indexed_pixels(fw as u16, fh as u16, sub, None);
        f.left = x as u16;
        f.top = y as u16;
        f.delay = delay;
        f.dispose = gif::DisposalMethod::Keep;
        self.encoder.write_frame(&f).map_err(enc_err)?;
        self.written += 1;
        self.shown = px;
        Ok(())
    }

    /// Writes the last frame (held [`LAST_FRAME_DELAY_CS`]) and the file, atomically.
    pub fn finish(mut self) -> Result<AnimationSummary> {
        self.flush(LAST_FRAME_DELAY_CS)?;
        let bytes = self.encoder.into_inner().map_err(enc_err)?;
        write_file(&self.req.out, &bytes)?;
        Ok(AnimationSummary {
            out: self.req.out.clone(),
            frames: self.frames,
            steps: self.steps,
            width: self.canvas.w as u32,
            height: self.canvas.h as u32,
            bytes: bytes.len() as u64,
        })
    }
}

fn write_file(out: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::write_atomic(out, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfleet_core::config::RunConfig;

    fn req(out: &str) -> AnimateRequest {
        AnimateRequest {
            out: out.into(),
            every: 2,
            size: 128,
        }
    }

    #[test]
    fn validation_names_the_flag() {
        assert!(req("a.gif").validate(100, "x").is_ok());
        let e = req("a.png").validate(100, "x").unwrap_err().to_string();
        assert!(e.contains("--animate a.png") && e.contains(".gif"), "{e}");
        for (size, ok) in [(63, false), (64, true), (2048, true), (2049, false)] {
            let r = AnimateRequest {
                size,
                ..req("a.gif")
            };
            let res = r.validate(10, "x");
            assert_eq!(res.is_ok(), ok, "{size}");
            if let Err(e) = res {
                assert!(e.to_string().contains("--animate-size"), "{e}");
            }
        }
        let r = AnimateRequest {
            every: 0,
            ..req("a.gif")
        };
        assert!(r
            .validate(10, "x")
            .unwrap_err()
            .to_string()
            .contains("--animate-every 0"));
        let e = req("a.gif")
            .validate(2 * MAX_FRAMES, "--steps")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--animate-every 2") && e.contains("--steps"),
            "{e}"
        );
        assert!(req("a.gif").validate(2 * (MAX_FRAMES - 1), "x").is_ok());
    }

    #[test]
    fn polygons_discs_and_lines_cover_the_expected_pixels() {
        let run = RunConfig::embedded_default().unwrap();
        let env = Env::new(&run.env, 1).unwrap();
        let mut cv = Canvas::new(&WorldView::of(&env), 100, 100);
        // A square of 2 m side around the origin covers 2 * scale pixels per side.
        let s = cv.scale;
        cv.fill_polygon(&[(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)], 3);
        let n = cv.px.iter().filter(|&&p| p == 3).count() as f64;
        assert!(
            (n - 4.0 * s * s).abs() <= 4.0 * 2.0 * s + 4.0,
            "{n} vs {}",
            4.0 * s * s
        );
        // The world's y axis points up: the pixel of (0, 1.2) is above the centre.
        cv.clear();
        cv.disc_px((0.0, 1.2), 2.0, 5);
        let (cx, cy) = cv.to_px((0.0, 1.2));
        assert!(cy < 50.0);
        assert_eq!(cv.px[cy as usize * 100 + cx as usize], 5);
        // A horizontal line of width 1 paints one row.
        cv.clear();
        cv.line((-1.0, 0.0), (1.0, 0.0), 1, 7);
        let rows: std::collections::BTreeSet<usize> = cv
            .px
            .iter()
            .enumerate()
            .filter(|(_, &p)| p == 7)
            .map(|(i, _)| i / 100)
            .collect();
        assert_eq!(rows.len(), 1);
        // Off-canvas drawing is clipped, not a panic.
        cv.line((-100.0, -100.0), (100.0, 100.0), 3, 1);
        cv.fill_polygon(&[(-50.0, -50.0), (50.0, -50.0), (0.0, 50.0)], 2);
    }

    #[test]
    fn the_file_shows_exactly_the_frames_drawn() {
        // Movers and random actions; every frame decoded and composited (sub-rectangles,
        // transparency) equals the canvas drawn for it.
        let mut run = RunConfig::embedded_default().unwrap();
        run.env.world =
            navfleet_core::sim::EnvConfig::from_toml_str(crate::eval::UNSEEN_DYNAMIC_TOML)
                .unwrap()
                .world;
        let d = navfleet_tests::TempDir::new("anim-unit");
        let out = d.path().join("a.gif");
        let r = AnimateRequest {
            out: out.clone(),
            every: 3,
            size: 96,
        };
        let mut env = Env::new(&run.env, 2).unwrap();
        let mut anim = Animator::new(&r, &env).unwrap();
        let mut drawn = vec![anim.canvas.px.clone()];
        let mut rng = navfleet_core::seed::SplitMix64::new(5);
        for _ in 0..40 {
            let info = env.step((rng.next_u64() % 5) as u32).unwrap();
            let before = anim.frames;
            anim.step(&env).unwrap();
            if anim.frames > before {
                drawn.push(anim.canvas.px.clone());
            }
            if info.terminated || info.truncated {
                env.reset();
                anim.restart(&env);
            }
        }
        let s = anim.finish().unwrap();
        assert_eq!((s.frames, s.steps), (1 + 40 / 3, 40));
        let g = navfleet_tests::fixtures::decode_gif(&out);
        assert_eq!(g.screens, drawn);
        assert_eq!(*g.delays.last().unwrap(), LAST_FRAME_DELAY_CS);
        assert_eq!(s.bytes, std::fs::metadata(&out).unwrap().len());
    }

    #[test]
    fn changed_rect_bounds_the_difference() {
        let a = vec![0u8; 20];
        let mut b = a.clone();
        assert_eq!(changed_rect(&a, &b, 5), None);
        b[5 + 1] = 1;
        b[3 * 5 + 3] = 1;
        assert_eq!(changed_rect(&a, &b, 5), Some((1, 1, 3, 3)));
    }
}
