//! The sweep's results: each finished cell's final metrics (from its `summary.json` and
//! `eval/eval-<world>.json`), their mean and 95% interval (Student's t) per grid point, and the
//! `sweep.json` / `sweep.md` files and printed table.

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The metrics taken from `summary.json`: (metric name, JSON pointer).
const SUMMARY_METRICS: &[(&str, &str)] = &[
    ("elapsed_s", "/elapsed_s"),
    ("env_steps_per_s", "/env_steps_per_s_mean"),
    ("updates_per_s", "/updates_per_s_mean"),
    ("env_steps", "/learner_summary/0/env_steps"),
    ("updates", "/learner_summary/0/updates"),
    ("eval_success", "/last_counters/eval_success"),
    ("ep_len", "/last_counters/ep_len"),
    ("ep_return", "/last_counters/ep_return"),
];

/// The metrics taken from each `eval-<world>.json`, prefixed `<world>.`: (name, field).
const EVAL_METRICS: &[(&str, &str)] = &[
    ("success_rate", "success_rate"),
    ("total_score", "total_score"),
    ("collisions", "collisions"),
    ("timeouts", "timeouts"),
    ("steps_per_target", "steps_per_target"),
    ("reached", "targets_reached"),
    ("attempts", "attempts"),
];

/// Reads and parses a JSON file; errors name it.
pub(crate) fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// A finished cell's final metrics: [`SUMMARY_METRICS`] (those that are numbers; an unknown
/// `eval_success` is `null` there and left out) and [`EVAL_METRICS`] of every world in
/// `eval_labels`, from `<cell>/eval/eval-<world>.json`.
pub(crate) fn cell_metrics(cell: &Path, eval_labels: &[String]) -> Result<BTreeMap<String, f64>> {
    let s = read_json(&cell.join("summary.json"))?;
    let mut m = BTreeMap::new();
    for (name, ptr) in SUMMARY_METRICS {
        if let Some(v) = s.pointer(ptr).and_then(serde_json::Value::as_f64) {
            m.insert((*name).to_string(), v);
        }
    }
    for w in eval_labels {
        let e = read_json(&eval_file(cell, w))?;
        for (name, field) in EVAL_METRICS {
            if let Some(v) = e.get(*field).and_then(serde_json::Value::as_f64) {
                m.insert(format!("{w}.{name}"), v);
            }
        }
    }
    Ok(m)
}

/// Where a cell's evaluation in world `label` is written.
pub(crate) fn eval_file(cell: &Path, label: &str) -> std::path::PathBuf {
    cell.join("eval").join(format!("eval-{label}.json"))
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom (exact table to 30, then the
/// Cornish-Fisher expansion, within 1e-3 of the exact value).
pub(crate) fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    if (1..=30).contains(&df) {
        return T[df - 1];
    }
    let z = 1.959_964f64;
    let d = df as f64;
    z + (z.powi(3) + z) / (4.0 * d)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * d * d)
}

/// One metric of one grid point over its finished seeds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub(crate) struct Stat {
    /// Mean over the seeds.
    pub(crate) mean: f64,
    /// Half-width of the 95% interval of the mean, `t975(n-1) * sd / sqrt(n)`; `null` for n = 1.
    pub(crate) ci95: Option<f64>,
    /// Sample standard deviation; `null` for n = 1.
    pub(crate) sd: Option<f64>,
    /// Number of seeds with this metric.
    pub(crate) n: usize,
    /// The per-seed values, in the order of `seeds`.
    pub(crate) values: Vec<f64>,
    /// The seeds.
    pub(crate) seeds: Vec<u64>,
}

impl Stat {
    /// The statistics of `(seed, value)` pairs; `None` when empty.
    pub(crate) fn of(pairs: &[(u64, f64)]) -> Option<Self> {
        if pairs.is_empty() {
            return None;
        }
        let n = pairs.len();
        let mean = pairs.iter().map(|p| p.1).sum::<f64>() / n as f64;
        let sd = (n > 1).then(|| {
            (pairs.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        Some(Self {
            mean,
            ci95: sd.map(|s| t975(n - 1) * s / (n as f64).sqrt()),
            sd,
            n,
            values: pairs.iter().map(|p| p.1).collect(),
            seeds: pairs.iter().map(|p| p.0).collect(),
        })
    }

    /// `mean ± ci95` (or the mean alone for one seed), with `digits` decimals.
    pub(crate) fn show(&self, digits: usize) -> String {
        match self.ci95 {
            Some(c) => format!("{:.*} ± {:.*}", digits, self.mean, digits, c),
            None => format!("{:.*}", digits, self.mean),
        }
    }
}

/// One cell in `sweep.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct CellRecord {
    /// Cell name (`<point>__seed=<seed>`), also its directory under `cells/`.
    pub(crate) name: String,
    /// Its grid point's name.
    pub(crate) point: String,
    /// Root seed (`run.seed`).
    pub(crate) seed: u64,
    /// `done`, `failed` or `not run` (an interrupted sweep).
    pub(crate) status: String,
    /// Run directory, relative to the sweep directory.
    pub(crate) run_dir: String,
    /// What went wrong, for a failed cell.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) error: Option<String>,
    /// Final metrics of a done cell.
    #[serde(default)]
    pub(crate) metrics: BTreeMap<String, f64>,
}

/// One grid point in `sweep.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct PointRecord {
    /// Name (`env=A3`, `base` without a grid).
    pub(crate) name: String,
    /// Label for tables and figures (`A3`).
    pub(crate) label: String,
    /// The label of each axis' value, by key.
    pub(crate) values: BTreeMap<String, String>,
    /// Seeds that finished.
    pub(crate) n: usize,
    /// Per metric: mean, 95% interval, per-seed values.
    pub(crate) metrics: BTreeMap<String, Stat>,
}

/// Groups the done cells of each point and computes every metric's statistics.
pub(crate) fn point_stats(cells: &[CellRecord], point: &str) -> (usize, BTreeMap<String, Stat>) {
    let done: Vec<&CellRecord> = cells
        .iter()
        .filter(|c| c.point == point && c.status == "done")
        .collect();
    let mut names: Vec<&String> = done.iter().flat_map(|c| c.metrics.keys()).collect();
    names.sort();
    names.dedup();
    let stats = names
        .into_iter()
        .filter_map(|k| {
            let pairs: Vec<(u64, f64)> = done
                .iter()
                .filter_map(|c| c.metrics.get(k).map(|v| (c.seed, *v)))
                .collect();
            Stat::of(&pairs).map(|s| (k.clone(), s))
        })
        .collect();
    (done.len(), stats)
}

/// The columns of the table: per eval world its success rate and total score, then the
/// training's final figures, those present in some point.
fn columns(points: &[PointRecord], eval_labels: &[String]) -> Vec<(String, usize)> {
    let mut cols: Vec<(String, usize)> = Vec::new();
    for w in eval_labels {
        cols.push((format!("{w}.success_rate"), 3));
        cols.push((format!("{w}.total_score"), 1));
    }
    for (k, d) in [
        ("eval_success", 3),
        ("ep_len", 1),
        ("ep_return", 1),
        ("env_steps", 0),
        ("elapsed_s", 0),
    ] {
        cols.push((k.into(), d));
    }
    cols.retain(|(k, _)| points.iter().any(|p| p.metrics.contains_key(k)));
    cols
}

/// The Markdown table of the points: label, seeds, then `mean ± 95% interval` per column.
pub(crate) fn table(points: &[PointRecord], eval_labels: &[String]) -> String {
    let cols = columns(points, eval_labels);
    let mut t = String::from("| point | n |");
    for (k, _) in &cols {
        t.push_str(&format!(" {k} |"));
    }
    t.push_str("\n|---|---:|");
    t.push_str(&"---:|".repeat(cols.len()));
    t.push('\n');
    for p in points {
        t.push_str(&format!("| {} | {} |", p.label, p.n));
        for (k, d) in &cols {
            let cell = p.metrics.get(k).map(|s| s.show(*d));
            t.push_str(&format!(" {} |", cell.as_deref().unwrap_or("-")));
        }
        t.push('\n');
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_table_and_the_normal_limit() {
        assert_eq!(t975(1), 12.706);
        assert_eq!(t975(4), 2.776);
        // Exact values: df 40 -> 2.0211, df 120 -> 1.9799.
        assert!((t975(40) - 2.0211).abs() < 1e-3, "{}", t975(40));
        assert!((t975(120) - 1.9799).abs() < 1e-3, "{}", t975(120));
        assert!((t975(100_000) - 1.96).abs() < 1e-3);
    }

    #[test]
    fn stats_of_three_seeds() {
        let s = Stat::of(&[(1, 1.0), (2, 2.0), (3, 3.0)]).unwrap();
        assert_eq!((s.mean, s.sd, s.n), (2.0, Some(1.0), 3));
        // t975(2) * 1 / sqrt(3)
        assert!((s.ci95.unwrap() - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.show(2), "2.00 ± 2.48");
        let one = Stat::of(&[(7, 0.5)]).unwrap();
        assert_eq!((one.ci95, one.show(1)), (None, "0.5".to_string()));
        assert!(Stat::of(&[]).is_none());
    }

    #[test]
    fn failed_cells_stay_out_of_the_means_and_the_table_shows_present_columns() {
        let cell = |seed, status: &str, v: f64| CellRecord {
            name: format!("p__seed={seed}"),
            point: "p".into(),
            seed,
            status: status.into(),
            run_dir: String::new(),
            error: None,
            metrics: BTreeMap::from([("train.success_rate".to_string(), v)]),
        };
        let cells = [
            cell(1, "done", 0.5),
            cell(2, "failed", 9.0),
            cell(3, "done", 0.7),
        ];
        let (n, m) = point_stats(&cells, "p");
        assert_eq!(n, 2);
        assert_eq!(m["train.success_rate"].values, vec![0.5, 0.7]);
        assert_eq!(m["train.success_rate"].seeds, vec![1, 3]);
        let p = PointRecord {
            name: "p".into(),
            label: "P".into(),
            values: BTreeMap::new(),
            n,
            metrics: m,
        };
        let t = table(&[p], &["train".into()]);
        assert!(t.contains("| point | n | train.success_rate |"), "{t}");
        assert!(t.contains("| P | 2 | 0.600 ± 1.271 |"), "{t}");
    }
}
