//! Shared figure plumbing for `render`, `plot`, `plot-study` and `eval --plot`: the embedded
//! font, PNG/SVG output chosen by file extension, and drawing a world (boundary, obstacles,
//! movers, robot with heading, LiDAR rays, targets) in metres with equal axis scales. The
//! framing, outlines and colours are the scene's (`scene.rs`), shared with the episode
//! animations.

use crate::scene::{
    self, circle_points, shape_outline, Rgb, WorldView, MOVER_ALPHA, RAY_ALPHA, ROBOT_ALPHA,
};
use anyhow::{anyhow, bail, Context, Result};
use navfleet_core::sim::RobotPose;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Open Sans Regular, subset to ASCII and a few symbols (Apache-2.0; see
/// `offline/assets/README.md`). Embedded so figures have text on machines without fonts.
pub(crate) const FONT: &[u8] = include_bytes!("../assets/OpenSans-Regular-subset.ttf");

/// The family name every figure uses.
pub(crate) const FAMILY: &str = "sans-serif";

/// Registers the embedded font with plotters (once per process) under the generic family names.
pub(crate) fn ensure_fonts() -> Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        ["sans-serif", "serif", "monospace"]
            .iter()
            .all(|n| plotters::style::register_font(n, FontStyle::Normal, FONT).is_ok())
    });
    if ok {
        Ok(())
    } else {
        bail!("the embedded figure font does not parse")
    }
}

/// Turns a plotters error (which borrows nothing but is generic) into anyhow.
pub(crate) fn de<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// Something drawable on any plotters backend.
pub(crate) trait Figure {
    /// Draws onto `root` (already sized; not yet filled).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()>;
}

/// Output format, from the file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Format {
    /// `.png`
    Png,
    /// `.svg`
    Svg,
}

/// The format of `path` (`.png` or `.svg`, case-insensitive); anything else is an error.
pub(crate) fn format_of(path: &Path) -> Result<Format> {
    match path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .as_deref()
    {
        Some("png") => Ok(Format::Png),
        Some("svg") => Ok(Format::Svg),
        _ => bail!("{}: output file must end in .png or .svg", path.display()),
    }
}

/// Draws `fig` into `path` (PNG or SVG by extension) at `size` pixels; creates the parent.
pub(crate) fn save<F: Figure>(fig: &F, path: &Path, size: (u32, u32)) -> Result<()> {
    ensure_fonts()?;
    if size.0 < 64 || size.1 < 64 || size.0 > 8192 || size.1 > 8192 {
        bail!(
            "figure size {}x{}: each side must be in 64..=8192 pixels",
            size.0,
            size.1
        );
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let ctx = || format!("writing {}", path.display());
    match format_of(path)? {
        Format::Png => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            fig.draw(&root).with_context(ctx)?;
            root.present().map_err(de).with_context(ctx)?;
        }
        Format::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            fig.draw(&root).with_context(ctx)?;
            root.present().map_err(de).with_context(ctx)?;
        }
    }
    Ok(())
}

/// Writes `<stem>.png` and `<stem>.svg`; returns both paths.
pub(crate) fn save_png_svg<F: Figure>(
    fig: &F,
    stem: &Path,
    size: (u32, u32),
) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for ext in ["png", "svg"] {
        let p = stem.with_extension(ext);
        save(fig, &p, size)?;
        out.push(p);
    }
    Ok(out)
}

/// A chart in metres.
pub(crate) type MetreChart<'a, DB> =
    ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Builds a metre chart on `root` whose plotting area has equal x and y scales and shows the
/// whole world plus a small margin.
pub(crate) fn world_chart<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    world: &WorldView,
    caption: &str,
) -> Result<MetreChart<'a, DB>> {
    const MARGIN: u32 = 12;
    const XLAB: u32 = 40;
    const YLAB: u32 = 50;
    const CAPTION: u32 = 20;
    let (w, h) = root.dim_in_pixel();
    // Pixel size of the plotting area (approximate: the caption's height is font-dependent).
    let pw = w.saturating_sub(2 * MARGIN + YLAB).max(1) as f64;
    let ph = h.saturating_sub(2 * MARGIN + XLAB + CAPTION + 10).max(1) as f64;
    let (ex, ey) = world.shown_half_extent(pw, ph);
    let chart = ChartBuilder::on(root)
        .caption(caption, (FAMILY, CAPTION))
        .margin(MARGIN)
        .x_label_area_size(XLAB)
        .y_label_area_size(YLAB)
        .build_cartesian_2d(-ex..ex, -ey..ey)
        .map_err(de)?;
    Ok(chart)
}

/// Draws the mesh with metre labels.
pub(crate) fn world_mesh<DB: DrawingBackend>(chart: &mut MetreChart<'_, DB>) -> Result<()> {
    chart
        .configure_mesh()
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .max_light_lines(4)
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 14))
        .draw()
        .map_err(de)?;
    Ok(())
}

fn closed(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if let Some(&p) = v.first() {
        v.push(p);
    }
    v
}

/// The scene's colour as plotters' colour.
const fn rgb(c: Rgb) -> RGBColor {
    RGBColor(c.0, c.1, c.2)
}

/// Obstacle fill colour.
pub(crate) const OBSTACLE: RGBColor = rgb(scene::OBSTACLE);
/// Mover fill colour.
pub(crate) const MOVER: RGBColor = rgb(scene::MOVER);
/// Robot colour.
pub(crate) const ROBOT: RGBColor = rgb(scene::ROBOT);
/// Target colour.
pub(crate) const TARGET: RGBColor = rgb(scene::TARGET);
/// Ray colour.
pub(crate) const RAY: RGBColor = rgb(scene::RAY);

/// Draws boundary, obstacles and (with `movers`) movers.
pub(crate) fn draw_world<DB: DrawingBackend>(
    chart: &mut MetreChart<'_, DB>,
    world: &WorldView,
    movers: bool,
) -> Result<()> {
    chart
        .draw_series(std::iter::once(PathElement::new(
            closed(world.boundary_outline()),
            BLACK.stroke_width(3),
        )))
        .map_err(de)?;
    chart
        .draw_series(
            world
                .obstacles
                .iter()
                .map(|o| Polygon::new(shape_outline(o), OBSTACLE.filled())),
        )
        .map_err(de)?;
    if movers {
        chart
            .draw_series(
                world
                    .movers
                    .iter()
                    .map(|o| Polygon::new(shape_outline(o), MOVER.mix(MOVER_ALPHA).filled())),
            )
            .map_err(de)?;
    }
    Ok(())
}

/// Draws the robot (its footprint: the disc of `radius` or its rectangle; a heading line) at
/// `pose`.
pub(crate) fn draw_robot<DB: DrawingBackend>(
    chart: &mut MetreChart<'_, DB>,
    pose: RobotPose,
    radius: f64,
    footprint: navfleet_core::sim::Footprint,
) -> Result<()> {
    chart
        .draw_series(std::iter::once(Polygon::new(
            scene::robot_outline(pose, radius, footprint),
            ROBOT.mix(ROBOT_ALPHA).filled(),
        )))
        .map_err(de)?;
    let tip = (
        pose.x + 1.6 * radius * pose.theta.cos(),
        pose.y + 1.6 * radius * pose.theta.sin(),
    );
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(pose.x, pose.y), tip],
            BLACK.stroke_width(2),
        )))
        .map_err(de)?;
    Ok(())
}

/// Draws LiDAR rays from `origin` to each end point, with a dot where `hit` (a return; rays at
/// their maximum range get none).
pub(crate) fn draw_rays<DB: DrawingBackend>(
    chart: &mut MetreChart<'_, DB>,
    origin: (f64, f64),
    ends: &[[f32; 2]],
    hit: &[bool],
) -> Result<()> {
    chart
        .draw_series(ends.iter().map(|e| {
            PathElement::new(
                vec![origin, (e[0] as f64, e[1] as f64)],
                RAY.mix(RAY_ALPHA).stroke_width(1),
            )
        }))
        .map_err(de)?;
    chart
        .draw_series(
            ends.iter()
                .zip(hit)
                .filter(|(_, &h)| h)
                .map(|(e, _)| Circle::new((e[0] as f64, e[1] as f64), 2, RAY.filled())),
        )
        .map_err(de)?;
    Ok(())
}

/// Draws a target marker (ring + cross) of `radius` m (the reach distance) at `t`.
pub(crate) fn draw_target<DB: DrawingBackend>(
    chart: &mut MetreChart<'_, DB>,
    t: (f64, f64),
    radius: f64,
    color: RGBColor,
) -> Result<()> {
    chart
        .draw_series(std::iter::once(PathElement::new(
            closed(circle_points(t.0, t.1, radius, 32)),
            color.stroke_width(2),
        )))
        .map_err(de)?;
    chart
        .draw_series(std::iter::once(Cross::new(t, 4, color.stroke_width(2))))
        .map_err(de)?;
    Ok(())
}
