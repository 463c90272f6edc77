//! `launcher plot RUN`: the training curves of a run directory, one figure per quantity, from its
//! JSONL logs (`throughput.jsonl`, `evals.jsonl`, `episodes.jsonl`, `metrics.jsonl`; see
//! docs/metrics.md): episode length and return (the LiDAR-spec study's Figs. 3-4), throughput,
//! greedy evaluation success, the accumulated reward per episode (the point-pairs paper's
//! Fig. 2b) and the learner's loss.

use super::line::{LineFigure, Series};
use crate::draw;
use anyhow::{bail, Context, Result};
use navfleet_core::episode_log::{read_episode_log, EpisodeBlock};
use std::path::{Path, PathBuf};

/// Default figure size, pixels.
const SIZE: (u32, u32) = (900, 560);

/// One line of a JSONL log.
type Row = serde_json::Map<String, serde_json::Value>;

/// Parses a JSONL file into objects; an unparsable line is an error naming file and line.
/// `Ok(None)` when the file does not exist.
fn read_jsonl(path: &Path) -> Result<Option<Vec<Row>>> {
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

fn num(m: &Row, keys: &[&str]) -> Option<f64> {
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

/// The points (x, y) of the rows that have both: x is the first of the keys `xk` a row has, y
/// the first of `yk`.
fn xy(rows: &[Row], xk: &[&str], yk: &[&str]) -> Vec<(f64, f64)> {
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

impl PlotOutcome {
    /// Writes each figure that has a point into `out`, and notes each that has none.
    fn emit(&mut self, out: &Path, figures: Vec<RunFigure>) -> Result<()> {
        for f in figures {
            if f.figure.has_points() {
                self.written
                    .extend(draw::save_png_svg(&f.figure, &out.join(f.name), SIZE)?);
            } else {
                self.notes
                    .push(format!("{}: skipped ({})", f.name, f.why_empty));
            }
        }
        Ok(())
    }
}

/// A figure of [`plot_run`]: its file stem, and why it is skipped when it has no points.
struct RunFigure {
    name: &'static str,
    figure: LineFigure,
    why_empty: String,
}

/// The rows of a run's JSONL log (none when the file does not exist), and why a figure drawn from
/// them has no points: the file is missing, or `no_rows`.
fn log_rows(path: &Path, no_rows: &str) -> Result<(Vec<Row>, String)> {
    Ok(match read_jsonl(path)? {
        Some(rows) => (rows, no_rows.to_string()),
        None => (Vec::new(), not_found(path)),
    })
}

fn not_found(path: &Path) -> String {
    let name = path.file_name().unwrap_or(path.as_os_str());
    format!("{} not found", name.to_string_lossy())
}

/// Keys of the env-step count, in order of preference.
const ENV_STEPS: &[&str] = &[
    "env_steps",
    "learner_env_steps",
    "actor_env_steps",
    "received",
];

/// From `throughput.jsonl`: mean episode length and return against env steps, and the env and
/// receive rates against time.
fn throughput_figures(path: &Path) -> Result<Vec<RunFigure>> {
    let (rows, why) = log_rows(path, "no rows with these values in throughput.jsonl")?;
    let training = |points| vec![Series::new("training episodes", points)];
    let mut rates = vec![Series::new(
        "env steps/s",
        xy(&rows, &["time_s"], &["env_steps_per_s"]),
    )];
    let recv = xy(&rows, &["time_s"], &["recv_per_s"]);
    if !recv.is_empty() {
        rates.push(Series::new("received by the learner/s", recv));
    }
    Ok(vec![
        RunFigure {
            name: "episode_length",
            figure: LineFigure::new(
                "Mean episode length (the run's last 100 training episodes, all actors)",
                "env steps",
                "episode length (steps)",
                training(xy(&rows, ENV_STEPS, &["ep_len"])),
            ),
            why_empty: why.clone(),
        },
        RunFigure {
            name: "episode_return",
            figure: LineFigure::new(
                "Mean episode return (the run's last 100 training episodes, all actors)",
                "env steps",
                "episode return",
                training(xy(&rows, ENV_STEPS, &["ep_return"])),
            ),
            why_empty: why.clone(),
        },
        RunFigure {
            name: "throughput",
            figure: LineFigure::new("Throughput", "time (s)", "per second", rates),
            why_empty: why,
        },
    ])
}

/// From `evals.jsonl`: the greedy evaluations' success rate against env steps.
fn eval_figures(path: &Path) -> Result<Vec<RunFigure>> {
    let (rows, why) = log_rows(
        path,
        "no rows with env_steps and success_rate in evals.jsonl",
    )?;
    let figure = LineFigure::new(
        "Greedy evaluation (LiDAR-spec study protocol)",
        "env steps",
        "success rate",
        vec![Series::new(
            "success rate",
            xy(&rows, &["env_steps"], &["success_rate"]),
        )],
    )
    .with_y_range((0.0, 1.02));
    Ok(vec![RunFigure {
        name: "eval_success",
        figure,
        why_empty: why,
    }])
}

/// From `metrics.jsonl`: the learner's loss against env steps.
fn loss_figures(path: &Path) -> Result<Vec<RunFigure>> {
    let (rows, why) = log_rows(path, "no rows with env_steps and loss in metrics.jsonl")?;
    Ok(vec![RunFigure {
        name: "loss",
        figure: LineFigure::new(
            "Learner loss",
            "env steps",
            "loss (window mean)",
            vec![Series::new("loss", xy(&rows, &["env_steps"], &["loss"]))],
        ),
        why_empty: why,
    }])
}

/// From `episodes.jsonl` (the point-pairs paper's Fig. 2b): the accumulated reward of every
/// training episode against its index, over the whole run and over the first 1000 episodes.
fn episode_figures(path: &Path) -> Result<Vec<RunFigure>> {
    let (blocks, why) = if path.exists() {
        let blocks =
            read_episode_log(path).with_context(|| format!("reading {}", path.display()))?;
        (blocks, "no episodes in episodes.jsonl".to_string())
    } else {
        (Vec::new(), not_found(path))
    };
    let (all, first) = episode_return_series(&blocks);
    Ok(vec![
        RunFigure {
            name: "episode_return_per_episode",
            figure: LineFigure::new(
                "Accumulated reward per episode (point-pairs paper, Fig. 2b)",
                "episode",
                "accumulated reward",
                all,
            ),
            why_empty: why.clone(),
        },
        RunFigure {
            name: "episode_return_first_1000",
            figure: LineFigure::new(
                "Accumulated reward, first 1000 episodes (point-pairs paper, Fig. 2b's span)",
                "episode",
                "accumulated reward",
                first,
            ),
            why_empty: why,
        },
    ])
}

/// Series of the point-pairs paper's Fig. 2b from `episodes.jsonl`: every line (one episode, or
/// the mean of a block of episodes after the first 1000) at the block's centre, and a moving mean
/// over 50 episodes (or 1% of the run's episodes, whichever is more); then the first 1000
/// episodes with a moving mean over 50.
fn episode_return_series(blocks: &[EpisodeBlock]) -> (Vec<Series>, Vec<Series>) {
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
            Series::new("episode (block mean after episode 1000)", pts),
            Series::new(format!("moving mean, {w} episodes"), smooth),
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
    // Each log is read (and its figures written) before the next: a malformed later log still
    // leaves the earlier figures on disk.
    o.emit(&out, throughput_figures(&run.join("throughput.jsonl"))?)?;
    o.emit(&out, eval_figures(&run.join("evals.jsonl"))?)?;
    o.emit(&out, episode_figures(&run.join("episodes.jsonl"))?)?;
    o.emit(&out, loss_figures(&run.join("metrics.jsonl"))?)?;
    Ok(o)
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
    fn a_run_without_logs_skips_every_figure_and_names_the_missing_file() {
        let d = std::env::temp_dir().join(format!("nf-plot-empty-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let o = plot_run(&d, None).unwrap();
        assert!(o.written.is_empty());
        assert_eq!(
            o.notes,
            vec![
                "episode_length: skipped (throughput.jsonl not found)",
                "episode_return: skipped (throughput.jsonl not found)",
                "throughput: skipped (throughput.jsonl not found)",
                "eval_success: skipped (evals.jsonl not found)",
                "episode_return_per_episode: skipped (episodes.jsonl not found)",
                "episode_return_first_1000: skipped (episodes.jsonl not found)",
                "loss: skipped (metrics.jsonl not found)",
            ]
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
