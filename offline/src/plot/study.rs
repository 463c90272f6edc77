//! The LiDAR study's figure (the LiDAR-spec study, Fig. 5): success rate and total score per
//! LiDAR spec as two bar panels, from a JSON list of results.

use super::{si, PALETTE};
use crate::draw::{self, de, Figure, FAMILY};
use anyhow::{bail, Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One bar group of the LiDAR study, as the results file holds it.
#[derive(Debug, Clone, Deserialize)]
struct StudyEntry {
    /// Spec label (A1, B4, ...).
    #[serde(alias = "label")]
    spec: String,
    /// Success rate in [0, 1].
    success_rate: f64,
    /// Total score.
    total_score: f64,
}

struct StudyFigure<'a> {
    results: &'a [(String, f64, f64)],
}

/// One panel of the study figure: area, title, y label, values.
type Panel<'a, DB> = (&'a DrawingArea<DB, Shift>, &'a str, &'a str, Vec<f64>);

impl Figure for StudyFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        let (left, right) = root.split_horizontally(root.dim_in_pixel().0 / 2);
        let n = self.results.len() as i32;
        let labels: Vec<String> = self.results.iter().map(|r| r.0.clone()).collect();
        let panels: [Panel<'_, DB>; 2] = [
            (
                &left,
                "(a) Success rate per LiDAR spec",
                "success rate",
                self.results.iter().map(|r| r.1).collect(),
            ),
            (
                &right,
                "(b) Total score per LiDAR spec",
                "total score",
                self.results.iter().map(|r| r.2).collect(),
            ),
        ];
        for (pi, (area, title, ylab, vals)) in panels.into_iter().enumerate() {
            let hi = vals.iter().copied().fold(0.0f64, f64::max);
            let lo = vals.iter().copied().fold(0.0f64, f64::min);
            let (y0, y1) = if pi == 0 {
                (0.0, 1.05)
            } else {
                (lo * 1.1, if hi > 0.0 { hi * 1.1 } else { 1.0 })
            };
            let mut chart = ChartBuilder::on(area)
                .caption(title, (FAMILY, 18))
                .margin(12)
                .x_label_area_size(40)
                .y_label_area_size(65)
                .build_cartesian_2d((0..(n - 1).max(1)).into_segmented(), y0..y1)
                .map_err(de)?;
            let fmt = |v: &SegmentValue<i32>| match v {
                SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                    labels.get(*i as usize).cloned().unwrap_or_default()
                }
                SegmentValue::Last => String::new(),
            };
            chart
                .configure_mesh()
                .disable_x_mesh()
                .max_light_lines(4)
                .x_labels(self.results.len().max(1))
                .x_label_formatter(&fmt)
                .y_label_formatter(&|v| si(*v))
                .x_desc("LiDAR spec")
                .y_desc(ylab)
                .label_style((FAMILY, 13))
                .axis_desc_style((FAMILY, 15))
                .draw()
                .map_err(de)?;
            let color = PALETTE[pi];
            chart
                .draw_series(vals.iter().enumerate().map(|(i, &v)| {
                    let i = i as i32;
                    let mut r = Rectangle::new(
                        [
                            (SegmentValue::Exact(i), 0.0),
                            (SegmentValue::Exact(i + 1), v),
                        ],
                        color.mix(0.8).filled(),
                    );
                    r.set_margin(0, 0, 6, 6);
                    r
                }))
                .map_err(de)?;
            chart
                .draw_series(vals.iter().enumerate().map(|(i, &v)| {
                    let text = if pi == 0 { format!("{v:.2}") } else { si(v) };
                    Text::new(
                        text,
                        (SegmentValue::CenterOf(i as i32), v),
                        (FAMILY, 12)
                            .into_font()
                            .color(&BLACK)
                            .pos(Pos::new(HPos::Center, VPos::Bottom)),
                    )
                }))
                .map_err(de)?;
        }
        Ok(())
    }
}

/// The LiDAR-spec study's Fig. 5: success rate (a) and total score (b) per LiDAR spec, side by
/// side; writes `<out>.png` and `<out>.svg` (`out` is a path stem; an extension is replaced).
pub fn plot_study(results: &[(String, f64, f64)], out: &Path) -> Result<Vec<PathBuf>> {
    if results.is_empty() {
        bail!("plot-study: no results to plot");
    }
    for (s, r, t) in results {
        if !(0.0..=1.0).contains(r) || !t.is_finite() {
            bail!("plot-study: spec {s}: success_rate {r} must be in [0, 1] and total_score {t} finite");
        }
    }
    let w = (220 + 70 * results.len() as u32).clamp(700, 2400);
    draw::save_png_svg(&StudyFigure { results }, out, (2 * (w / 2), 520))
}

/// Reads a study results file: a JSON list of `{"spec", "success_rate", "total_score"}`, or a
/// `launcher sweep`'s `sweep.json` (see [`from_sweep`]).
pub fn read_study(path: &Path) -> Result<Vec<(String, f64, f64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let expected = || {
        format!(
            "{}: expected a JSON list of {{\"spec\": \"A1\", \"success_rate\": 0.9, \"total_score\": 123.4}} or a sweep.json",
            path.display()
        )
    };
    let v: serde_json::Value = serde_json::from_str(&text).with_context(expected)?;
    if v.get("format")
        .and_then(serde_json::Value::as_str)
        .is_some_and(|f| f.starts_with("navfleet-sweep/"))
    {
        return from_sweep(&v).with_context(|| format!("{}: sweep results", path.display()));
    }
    let v: Vec<StudyEntry> = serde_json::from_value(v).with_context(expected)?;
    Ok(v.into_iter()
        .map(|e| (e.spec, e.success_rate, e.total_score))
        .collect())
}

/// The bars of a `sweep.json`: per grid point (in grid order, labelled by its values) the mean
/// success rate and total score over its seeds in the evaluation world `train`, or the first
/// evaluated world when the sweep did not evaluate in `train`. Points without that evaluation
/// are left out.
fn from_sweep(v: &serde_json::Value) -> Result<Vec<(String, f64, f64)>> {
    let worlds: Vec<&str> = v["eval_worlds"]
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_str).collect())
        .unwrap_or_default();
    let world = worlds
        .iter()
        .copied()
        .find(|w| *w == "train")
        .or_else(|| worlds.first().copied())
        .context("the sweep evaluated no world (run it with --eval-world train)")?;
    let mean = |p: &serde_json::Value, metric: &str| {
        p["metrics"][format!("{world}.{metric}")]["mean"].as_f64()
    };
    let out: Vec<(String, f64, f64)> = v["points"]
        .as_array()
        .context("no \"points\" list")?
        .iter()
        .filter_map(|p| {
            Some((
                p["label"].as_str()?.to_string(),
                mean(p, "success_rate")?,
                mean(p, "total_score")?,
            ))
        })
        .collect();
    if out.is_empty() {
        bail!("no grid point has a finished evaluation in world {world}");
    }
    Ok(out)
}
