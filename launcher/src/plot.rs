//! `launcher plot RUN` and `launcher plot-study FILE`, plus eval's path figures: training curves
//! from a run directory's JSONL logs (001 Figs. 3-4, 000 Fig. 2b, throughput), the LiDAR study's
//! success-rate and total-score bars (001 Fig. 5), and the agent's paths to 2, 10 and 100 targets
//! (001 Figs. 6-9). Every figure is written as PNG and SVG.

use crate::draw::{self, de, Figure, WorldView, FAMILY};
use crate::eval::EvalFile;
use anyhow::{bail, Context, Result};
use navfleet_core::sim::{AttemptEnd, Env, EnvConfig};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Default figure size, pixels.
pub const SIZE: (u32, u32) = (900, 560);

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// One curve.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
}

/// A line chart with axis labels and a legend.
#[derive(Debug, Clone)]
pub struct LineFigure {
    /// Caption.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Fixed y range (default: the data's, padded).
    pub y_range: Option<(f64, f64)>,
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        let d = lo.abs().max(1.0) * 0.05;
        return (lo - d, hi + d);
    }
    let d = (hi - lo) * 0.05;
    (lo - d, hi + d)
}

impl Figure for LineFigure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(de)?;
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let (x0, x1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
        let (y0, y1) = pts().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
        let (x0, x1) = if x1 > x0 { (x0, x1) } else { padded(x0, x1) };
        let (y0, y1) = self.y_range.unwrap_or_else(|| padded(y0, y1));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, (FAMILY, 20))
            .margin(14)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(de)?;
        chart
            .configure_mesh()
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .max_light_lines(4)
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&|v| si(*v))
            .y_label_formatter(&|v| si(*v))
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 15))
            .draw()
            .map_err(de)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            let style = c.stroke_width(2);
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), style))
                .map_err(de)?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            if s.points.len() <= 60 {
                chart
                    .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                    .map_err(de)?;
            }
        }
        if self.series.len() < 2 {
            // One curve: the caption and the y label say what it is.
            return Ok(());
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FAMILY, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(de)?;
        Ok(())
    }
}

/// Short number labels: 1.5k, 2M, 6.9M, 0.25.
fn si(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let a = v.abs();
    if a >= 1e6 {
        format!("{}M", trim(format!("{:.3}", v / 1e6)))
    } else if a >= 1e4 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if a >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

/// Parses a JSONL file into objects; an unparsable line is an error naming file and line.
/// `Ok(None)` when the file does not exist.
pub fn read_jsonl(path: &Path) -> Result<Option<Vec<serde_json::Map<String, serde_json::Value>>>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut out = Vec::new();
    let n_lines = text.lines().count();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<serde_json::Value>(line) {
            Ok(serde_json::Value::Object(m)) => out.push(m),
            Ok(_) => bail!("{}:{}: not a JSON object", path.display(), i + 1),
            // A torn last line (the writer was killed mid-line) is skipped, not fatal.
            Err(_) if i + 1 == n_lines && !text.ends_with('\n') => {}
            Err(e) => bail!("{}:{}: malformed JSON line: {e}", path.display(), i + 1),
        }
    }
    Ok(Some(out))
}

fn num(m: &serde_json::Map<String, serde_json::Value>, keys: &[&str]) -> Option<f64> {
    keys.iter()
        .find_map(|k| m.get(*k).and_then(|v| v.as_f64()))
        .filter(|v| v.is_finite())
}

/// Makes a coordinate that restarts (a resumed run appends to the same file with its own clock
/// and counters) continue from where the previous segment ended.
fn continued(v: &mut [f64]) {
    let (mut offset, mut last) = (0.0, f64::NEG_INFINITY);
    for x in v.iter_mut() {
        if *x + offset < last {
            offset = last;
        }
        *x += offset;
        last = *x;
    }
}

fn xy(
    rows: &[serde_json::Map<String, serde_json::Value>],
    xk: &[&str],
    yk: &[&str],
) -> Vec<(f64, f64)> {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<Option<f64>> = Vec::new();
    for r in rows {
        if let Some(x) = num(r, xk) {
            xs.push(x);
            ys.push(num(r, yk));
        }
    }
    continued(&mut xs);
    xs.into_iter()
        .zip(ys)
        .filter_map(|(x, y)| y.map(|y| (x, y)))
        .collect()
}

/// What `plot_run` did.
#[derive(Debug, Clone, Default)]
pub struct PlotOutcome {
    /// Files written.
    pub written: Vec<PathBuf>,
    /// Figures skipped and why.
    pub notes: Vec<String>,
}

const ENV_STEPS: &[&str] = &[
    "env_steps",
    "learner_env_steps",
    "actor_env_steps",
    "received",
];

/// Series of 000 Fig. 2b from `episodes.jsonl`: every line (one episode, or the mean of a block
/// of episodes after the first 1000) at the block's centre, and a moving mean over 50 episodes
/// (or 1% of the run's episodes, whichever is more); then the first 1000 episodes with a moving
/// mean over 50.
fn episode_return_series(
    blocks: &[navfleet_core::episode_log::EpisodeBlock],
) -> (Vec<Series>, Vec<Series>) {
    let pts: Vec<(f64, f64)> = blocks
        .iter()
        .map(|b| {
            (
                b.episode as f64 + (b.count as f64 - 1.0) / 2.0,
                b.return_mean,
            )
        })
        .collect();
    // Moving mean over the last `w` episodes, weighting each line by its episode count.
    let smooth_over = |w: u32| {
        let mut window: std::collections::VecDeque<(u32, f64)> = Default::default();
        let mut smooth = Vec::with_capacity(blocks.len());
        for (b, p) in blocks.iter().zip(&pts) {
            window.push_back((b.count, b.return_mean * b.count as f64));
            while window.len() > 1 && window.iter().map(|w| w.0).sum::<u32>() - window[0].0 >= w {
                window.pop_front();
            }
            let n: u32 = window.iter().map(|w| w.0).sum();
            smooth.push((p.0, window.iter().map(|w| w.1).sum::<f64>() / n as f64));
        }
        smooth
    };
    let total: u64 = blocks.iter().map(|b| b.count as u64).sum();
    let w_all = (total / 100).max(50) as u32;
    let series = |pts: Vec<(f64, f64)>, smooth: Vec<(f64, f64)>, w: u32| {
        vec![
            Series {
                label: "episode (block mean after episode 1000)".into(),
                points: pts,
            },
            Series {
                label: format!("moving mean, {w} episodes"),
                points: smooth,
            },
        ]
    };
    let cut = |v: &[(f64, f64)]| v.iter().copied().filter(|p| p.0 <= 1000.0).collect();
    let first = series(cut(&pts), cut(&smooth_over(50)), 50);
    let smooth_all = smooth_over(w_all);
    (series(pts, smooth_all, w_all), first)
}

/// Writes the training figures of run directory `run` into `out` (default `<run>/plots`).
pub fn plot_run(run: &Path, out: Option<&Path>) -> Result<PlotOutcome> {
    if !run.is_dir() {
        bail!("{}: not a directory", run.display());
    }
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| run.join("plots"));
    let mut o = PlotOutcome::default();
    let emit =
        |o: &mut PlotOutcome, name: &str, fig: Option<LineFigure>, why: String| -> Result<()> {
            match fig {
                Some(f) if f.series.iter().any(|s| !s.points.is_empty()) => {
                    o.written
                        .extend(draw::save_png_svg(&f, &out.join(name), SIZE)?);
                }
                _ => o.notes.push(format!("{name}: skipped ({why})")),
            }
            Ok(())
        };
    let tp_path = run.join("throughput.jsonl");
    let tp = read_jsonl(&tp_path)?;
    let line = |title: &str, x: &str, y: &str, series: Vec<Series>, y_range| LineFigure {
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        series,
        y_range,
    };
    let none = |f: &str| format!("{f} not found");
    match &tp {
        Some(rows) => {
            let len = xy(rows, ENV_STEPS, &["ep_len"]);
            let ret = xy(rows, ENV_STEPS, &["ep_return"]);
            let rate = xy(rows, &["time_s"], &["env_steps_per_s"]);
            let recv = xy(rows, &["time_s"], &["recv_per_s"]);
            let why = "no rows with these values in throughput.jsonl".to_string();
            emit(
                &mut o,
                "episode_length",
                Some(line(
                    "Mean episode length (last 100 episodes per actor)",
                    "env steps",
                    "episode length (steps)",
                    vec![Series {
                        label: "training episodes".into(),
                        points: len,
                    }],
                    None,
                )),
                why.clone(),
            )?;
            emit(
                &mut o,
                "episode_return",
                Some(line(
                    "Mean episode return (last 100 episodes per actor)",
                    "env steps",
                    "episode return",
                    vec![Series {
                        label: "training episodes".into(),
                        points: ret,
                    }],
                    None,
                )),
                why.clone(),
            )?;
            let mut series = vec![Series {
                label: "env steps/s".into(),
                points: rate,
            }];
            if !recv.is_empty() {
                series.push(Series {
                    label: "received by the learner/s".into(),
                    points: recv,
                });
            }
            emit(
                &mut o,
                "throughput",
                Some(line("Throughput", "time (s)", "per second", series, None)),
                why,
            )?;
        }
        None => {
            for n in ["episode_length", "episode_return", "throughput"] {
                o.notes
                    .push(format!("{n}: skipped ({})", none("throughput.jsonl")));
            }
        }
    }
    match read_jsonl(&run.join("evals.jsonl"))? {
        Some(rows) => {
            let s = xy(&rows, &["env_steps"], &["success_rate"]);
            emit(
                &mut o,
                "eval_success",
                Some(line(
                    "Greedy evaluation (001 protocol)",
                    "env steps",
                    "success rate",
                    vec![Series {
                        label: "success rate".into(),
                        points: s,
                    }],
                    Some((0.0, 1.02)),
                )),
                "no rows with env_steps and success_rate in evals.jsonl".into(),
            )?;
        }
        None => o
            .notes
            .push(format!("eval_success: skipped ({})", none("evals.jsonl"))),
    }
    // 000 Fig. 2b: the accumulated reward of every training episode against its index.
    let ep_path = run.join("episodes.jsonl");
    if ep_path.exists() {
        let blocks = navfleet_core::episode_log::read_episode_log(&ep_path)
            .with_context(|| format!("reading {}", ep_path.display()))?;
        let why = "no episodes in episodes.jsonl".to_string();
        let (all, first) = episode_return_series(&blocks);
        emit(
            &mut o,
            "episode_return_per_episode",
            Some(line(
                "Accumulated reward per episode (000 Fig. 2b)",
                "episode",
                "accumulated reward",
                all,
                None,
            )),
            why.clone(),
        )?;
        emit(
            &mut o,
            "episode_return_first_1000",
            Some(line(
                "Accumulated reward, first 1000 episodes (000 Fig. 2b's span)",
                "episode",
                "accumulated reward",
                first,
                None,
            )),
            why,
        )?;
    } else {
        for n in ["episode_return_per_episode", "episode_return_first_1000"] {
            o.notes
                .push(format!("{n}: skipped ({})", none("episodes.jsonl")));
        }
    }
    match read_jsonl(&run.join("metrics.jsonl"))? {
        Some(rows) => {
            let s = xy(&rows, &["env_steps"], &["loss"]);
            emit(
                &mut o,
                "loss",
                Some(line(
                    "Learner loss",
                    "env steps",
                    "loss (window mean)",
                    vec![Series {
                        label: "loss".into(),
                        points: s,
                    }],
                    None,
                )),
                "no rows with env_steps and loss in metrics.jsonl".into(),
            )?;
        }
        None => o
            .notes
            .push(format!("loss: skipped ({})", none("metrics.jsonl"))),
    }
    Ok(o)
}

/// One bar group of the LiDAR study.
#[derive(Debug, Clone, Deserialize)]
pub struct StudyEntry {
    /// Spec label (A1, B4, ...).
    #[serde(alias = "label")]
    pub spec: String,
    /// Success rate in [0, 1].
    pub success_rate: f64,
    /// Total score.
    pub total_score: f64,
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

/// 001 Fig. 5: success rate (a) and total score (b) per LiDAR spec, side by side; writes
/// `<out>.png` and `<out>.svg` (`out` is a path stem; an extension is replaced).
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

/// Reads a study results file: a JSON list of `{"spec", "success_rate", "total_score"}`.
pub fn read_study(path: &Path) -> Result<Vec<(String, f64, f64)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Vec<StudyEntry> = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: expected a JSON list of {{\"spec\": \"A1\", \"success_rate\": 0.9, \"total_score\": 123.4}}",
            path.display()
        )
    })?;
    Ok(v.into_iter()
        .map(|e| (e.spec, e.success_rate, e.total_score))
        .collect())
}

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

/// 001 Figs. 6-9: the robot's paths to the first 2, 10 and 100 targets of an evaluation
/// (as many as `options.targets` allows), targets marked (reached: ring, numbered up to 10;
/// abandoned after a collision or time-out: grey cross; paths blue, red ending in a collision,
/// orange timing out). The obstacles drawn are those of the evaluation's first episode.
/// Writes `paths-<world>-<n>.png/.svg` into `out_dir`.
pub fn eval_path_figures(file: &EvalFile, env: &EnvConfig, out_dir: &Path) -> Result<Vec<PathBuf>> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resumed_logs_continue_instead_of_jumping_back() {
        let mut v = vec![0.0, 1.0, 2.0, 0.5, 1.5];
        continued(&mut v);
        assert_eq!(v, vec![0.0, 1.0, 2.0, 2.5, 3.5]);
    }

    #[test]
    fn malformed_lines_name_file_and_line_and_a_torn_tail_is_skipped() {
        let d = std::env::temp_dir().join(format!("nf-plot-unit-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join("x.jsonl");
        std::fs::write(&p, "{\"a\": 1}\n{\"a\": 2}\n{\"a\":").unwrap();
        assert_eq!(read_jsonl(&p).unwrap().unwrap().len(), 2);
        std::fs::write(&p, "{\"a\": 1}\nnot json\n{\"a\": 3}\n").unwrap();
        let e = read_jsonl(&p).unwrap_err().to_string();
        assert!(e.contains("x.jsonl:2"), "{e}");
        assert!(read_jsonl(&d.join("missing.jsonl")).unwrap().is_none());
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn si_labels_are_short() {
        assert_eq!(si(1_500_000.0), "1.5M");
        assert_eq!(si(6_900_000.0), "6.9M");
        assert_eq!(si(7_213_120.0), "7.213M");
        assert_eq!(si(2_000_000.0), "2M");
        assert_eq!(si(25_000.0), "25k");
        assert_eq!(si(0.25), "0.25");
        assert_eq!(si(3.0), "3");
    }
}
