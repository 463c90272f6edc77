//! `launcher eval --plot`: the robot's paths to the first 2, 10 and 100 targets of an
//! evaluation (the LiDAR-spec study, Figs. 6-9), drawn over the evaluation's world.

use crate::draw::{self, de, Figure, FAMILY};
use crate::eval::EvalFile;
use crate::scene::WorldView;
use anyhow::{bail, Context, Result};
use navfleet_core::sim::{AttemptEnd, Env, EnvConfig};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

struct PathFigure<'a> {
    file: &'a EvalFile,
    world: WorldView,
    reach: f64,
    /// Attempts drawn: `attempt_log[..n_attempts]`.
    n_attempts: usize,
    n_targets: u32,
}

impl Figure for PathFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        let r = &self.file.report;
        let attempts = &r.attempt_log[..self.n_attempts];
        let reached = attempts
            .iter()
            .filter(|a| a.end == AttemptEnd::Reached)
            .count();
        let caption = format!(
            "{}: paths to {} targets ({} reached in {} attempts)",
            self.file.world,
            self.n_targets,
            reached,
            attempts.len()
        );
        let mut chart = draw::world_chart(root, &self.world, &caption)?;
        draw::world_mesh(&mut chart)?;
        draw::draw_world(&mut chart, &self.world, false)?;
        let mut k = 0;
        for a in attempts {
            let end = (a.first_point + a.steps as usize + 1).min(r.trajectory.len());
            let pts: Vec<(f64, f64)> = r.trajectory[a.first_point.min(end)..end]
                .iter()
                .map(|p| (p[0] as f64, p[1] as f64))
                .collect();
            let c = match a.end {
                AttemptEnd::Reached => draw::ROBOT,
                AttemptEnd::Collision => draw::RAY,
                _ => RGBColor(255, 127, 14),
            };
            chart
                .draw_series(std::iter::once(PathElement::new(pts, c.stroke_width(2))))
                .map_err(de)?;
        }
        // Targets on top of every path.
        for a in attempts {
            let t = (a.target[0] as f64, a.target[1] as f64);
            if a.end == AttemptEnd::Reached {
                k += 1;
                draw::draw_target(&mut chart, t, self.reach, draw::TARGET)?;
                if self.n_targets <= 10 {
                    chart
                        .draw_series(std::iter::once(Text::new(
                            k.to_string(),
                            (t.0 + self.reach, t.1 + self.reach),
                            (FAMILY, 15).into_font().color(&BLACK),
                        )))
                        .map_err(de)?;
                }
            } else {
                chart
                    .draw_series(std::iter::once(Cross::new(
                        t,
                        5,
                        RGBColor(120, 120, 120).stroke_width(2),
                    )))
                    .map_err(de)?;
            }
        }
        if let Some(p) = r.trajectory.first() {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(
                    (p[0] as f64, p[1] as f64),
                    7,
                    BLACK.filled(),
                )))
                .map_err(de)?;
        }
        Ok(())
    }
}

/// The LiDAR-spec study's Figs. 6-9: the robot's paths to the first 2, 10 and 100 targets of an
/// evaluation (as many as `options.targets` allows), targets marked (reached: ring, numbered up
/// to 10; abandoned after a collision or time-out: grey cross; paths blue, red ending in a
/// collision, orange timing out). The obstacles drawn are those of the evaluation's first episode.
/// Writes `paths-<world>-<n>.png/.svg` into `out_dir`.
pub(crate) fn eval_path_figures(
    file: &EvalFile,
    env: &EnvConfig,
    out_dir: &Path,
) -> Result<Vec<PathBuf>> {
    let r = &file.report;
    if r.trajectory.is_empty() {
        bail!("the evaluation recorded no trajectory");
    }
    let e = Env::new(env, file.seed).context("building the env for the path figure")?;
    let world = WorldView::of(&e);
    let mut written = Vec::new();
    for n in [2u32, 10, 100] {
        if n > file.options.targets.max(2) {
            break;
        }
        let mut reached = 0;
        let mut n_attempts = r.attempt_log.len();
        for (i, a) in r.attempt_log.iter().enumerate() {
            if a.end == AttemptEnd::Reached {
                reached += 1;
                if reached == n {
                    n_attempts = i + 1;
                    break;
                }
            }
        }
        let fig = PathFigure {
            file,
            world: world.clone(),
            reach: env.episode.reach_distance as f64,
            n_attempts,
            n_targets: n,
        };
        written.extend(draw::save_png_svg(
            &fig,
            &out_dir.join(format!("paths-{}-{n}", file.world)),
            (760, 760),
        )?);
    }
    Ok(written)
}
