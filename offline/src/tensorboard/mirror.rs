//! The one place that writes a run's TensorBoard events: [`Mirror`] tails `metrics.jsonl`,
//! `evals.jsonl`, `throughput.jsonl` and `episodes.jsonl` (complete lines only; a partial last
//! line waits for its newline) and writes every numeric field as a namespaced scalar into
//! `<run>/tb/events.out.tfevents.*`, together with the resolved config and run record as text and
//! the run's hparams. The JSON lines stay the source of truth; tags, steps and wall times are
//! documented in docs/metrics.md ("TensorBoard tags").
//!
//! The supervise loop drives it live ([`Mirror::start`], [`Mirror::tick`] once per counters
//! sample, [`Mirror::finish`]); `launcher tb RUN` ([`rewrite`]) writes the same file afresh from a
//! finished run's logs.

use super::{event_file_name, unix_now, EventWriter, HParam, SessionStatus};
use crate::record::{self, RunRecord};
use anyhow::{bail, Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::sim::config::world::BoundaryConfig;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The event files' directory inside a run directory.
pub const TB_DIR: &str = "tb";
/// How often buffered events are written out, so a live TensorBoard sees them.
const FLUSH_INTERVAL: Duration = Duration::from_secs(2);
/// The scalars the hparams table shows next to each run's hyperparameters.
const HPARAM_METRICS: &[&str] = &[
    "eval/success_rate",
    "eval/total_score",
    "charts/ep_return",
    "charts/ep_len",
    "losses/loss",
];

/// A JSON-lines log of a run and how its fields become tags.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Metrics,
    Evals,
    Throughput,
    Episodes,
}

impl Source {
    const ALL: [Source; 4] = [
        Source::Metrics,
        Source::Evals,
        Source::Throughput,
        Source::Episodes,
    ];

    fn file(self) -> &'static str {
        match self {
            Source::Metrics => "metrics.jsonl",
            Source::Evals => "evals.jsonl",
            Source::Throughput => "throughput.jsonl",
            Source::Episodes => "episodes.jsonl",
        }
    }

    /// The field used as the TensorBoard step: env steps (the learner's count of received
    /// transitions) in every file.
    fn step_field(self) -> &'static str {
        match self {
            Source::Metrics | Source::Evals => "env_steps",
            Source::Throughput | Source::Episodes => "received",
        }
    }

    /// The tag of a field: the exceptions of [`RENAMED`], else `<namespace>/<field>`.
    fn tag(self, field: &str) -> String {
        if let Some((_, _, t)) = RENAMED.iter().find(|(s, f, _)| *s == self && *f == field) {
            return (*t).to_string();
        }
        match self {
            Source::Metrics => format!("charts/{field}"),
            Source::Evals => format!("eval/{field}"),
            Source::Throughput => format!("throughput/{field}"),
            Source::Episodes => format!("charts/episode_{field}"),
        }
    }
}

/// Fields whose tag is not `<the file's namespace>/<field>`: losses, the learner's own rates
/// (throughput.jsonl has rates of the same name), the training curves, and fields that would
/// read ambiguously elsewhere.
const RENAMED: &[(Source, &str, &str)] = &[
    (Source::Metrics, "loss", "losses/loss"),
    (Source::Metrics, "policy_loss", "losses/policy_loss"),
    (Source::Metrics, "value_loss", "losses/value_loss"),
    (Source::Metrics, "entropy", "losses/entropy"),
    (Source::Metrics, "grad_norm", "losses/grad_norm"),
    (Source::Metrics, "approx_kl", "losses/approx_kl"),
    (Source::Metrics, "clip_fraction", "losses/clip_fraction"),
    (Source::Metrics, "time_s", "charts/learner_time_s"),
    (
        Source::Metrics,
        "updates_per_s",
        "throughput/learner_updates_per_s",
    ),
    (
        Source::Metrics,
        "samples_per_s",
        "throughput/learner_samples_per_s",
    ),
    (
        Source::Metrics,
        "trained_samples_per_s",
        "throughput/learner_trained_samples_per_s",
    ),
    (Source::Throughput, "ep_return", "charts/ep_return"),
    (Source::Throughput, "ep_len", "charts/ep_len"),
    (
        Source::Throughput,
        "actors",
        "throughput/actor_env_steps_per_s",
    ),
    (Source::Episodes, "return_mean", "charts/episode_return"),
    (Source::Episodes, "return_min", "charts/episode_return_min"),
    (Source::Episodes, "return_max", "charts/episode_return_max"),
    (Source::Episodes, "len_mean", "charts/episode_length"),
    (Source::Episodes, "episode", "charts/episode"),
];

/// The scalars of one JSON line: its step, its wall-clock offset (`time_s`, if any) and the
/// tagged values. Numbers become one scalar each; an array of `[id, value]` pairs (the
/// throughput log's `actors`) one scalar per id, `<tag>/<id>`; strings and nulls none.
#[derive(Debug, PartialEq)]
struct LinePoints {
    step: i64,
    time_s: Option<f64>,
    values: Vec<(String, f32)>,
}

fn line_points(source: Source, line: &str) -> Result<Option<LinePoints>, String> {
    if line.trim().is_empty() {
        return Ok(None);
    }
    let obj = match serde_json::from_str::<serde_json::Value>(line) {
        Ok(serde_json::Value::Object(m)) => m,
        Ok(_) => return Err("not a JSON object".into()),
        Err(e) => return Err(format!("malformed JSON line: {e}")),
    };
    let step_field = source.step_field();
    let step = obj
        .get(step_field)
        .and_then(|v| v.as_f64())
        .ok_or_else(|| format!("no numeric `{step_field}` (the TensorBoard step)"))?;
    let mut values = Vec::new();
    for (field, v) in &obj {
        if field == step_field {
            continue;
        }
        if let Some(x) = v.as_f64() {
            values.push((source.tag(field), x as f32));
        } else if let Some(items) = v.as_array() {
            for item in items {
                if let Some([id, x]) = item.as_array().map(Vec::as_slice) {
                    if let (Some(id), Some(x)) = (id.as_u64(), x.as_f64()) {
                        values.push((format!("{}/{id}", source.tag(field)), x as f32));
                    }
                }
            }
        }
    }
    Ok(Some(LinePoints {
        step: step as i64,
        time_s: obj.get("time_s").and_then(|v| v.as_f64()),
        values,
    }))
}

/// A JSON-lines file read incrementally: each call returns the complete lines appended since
/// the last one.
#[derive(Debug)]
struct Tail {
    source: Source,
    path: PathBuf,
    offset: u64,
    lines_read: usize,
}

impl Tail {
    fn new(run_dir: &Path, source: Source) -> Self {
        Self {
            source,
            path: run_dir.join(source.file()),
            offset: 0,
            lines_read: 0,
        }
    }

    /// New complete lines with their 1-based line numbers; none while the file does not exist.
    fn read_new(&mut self) -> Result<Vec<(usize, String)>> {
        let mut f = match std::fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e).with_context(|| format!("opening {}", self.path.display())),
        };
        let mut buf = Vec::new();
        f.seek(SeekFrom::Start(self.offset))
            .and_then(|_| f.read_to_end(&mut buf))
            .with_context(|| format!("reading {}", self.path.display()))?;
        let Some(end) = buf.iter().rposition(|&b| b == b'\n') else {
            return Ok(Vec::new());
        };
        self.offset += end as u64 + 1;
        let text = String::from_utf8_lossy(&buf[..end]);
        let mut out = Vec::new();
        for l in text.split('\n') {
            self.lines_read += 1;
            out.push((self.lines_read, l.to_string()));
        }
        Ok(out)
    }
}

/// Mirrors one run directory's JSON lines into one event file.
#[derive(Debug)]
pub struct Mirror {
    writer: EventWriter,
    tails: Vec<Tail>,
    started_unix_s: f64,
    last_flush: Instant,
    points: u64,
    warned: bool,
    /// `run.json` as last written as text, and how many times (the text's step): the launcher
    /// adds to it during the run (the learner's precision), and the "run" text follows.
    run_json: (std::path::PathBuf, String, i64),
}

impl Mirror {
    /// Opens `path` for the run in `run_dir` and writes what the run's files say about it: the
    /// resolved config and the run record as text, and the hparams (session start).
    fn open(run_dir: &Path, path: &Path) -> Result<Self> {
        let (rec, cfg) = record::load(run_dir)?;
        let config_text = std::fs::read_to_string(run_dir.join("config.toml"))
            .with_context(|| format!("reading {}/config.toml", run_dir.display()))?;
        let run_text = std::fs::read_to_string(run_dir.join("run.json"))
            .with_context(|| format!("reading {}/run.json", run_dir.display()))?;
        let mut writer = EventWriter::create(path)
            .with_context(|| format!("creating the event file {}", path.display()))?;
        let t0 = rec.started_unix_s;
        writer
            .text(
                t0,
                0,
                "config",
                &format!("```toml\n{}\n```", config_text.trim_end()),
            )
            .and_then(|_| {
                writer.text(
                    t0,
                    0,
                    "run",
                    &format!("```json\n{}\n```", run_text.trim_end()),
                )
            })
            .and_then(|_| writer.hparams_start(t0, &hparams(&rec, &cfg), HPARAM_METRICS))
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self {
            writer,
            tails: Source::ALL.iter().map(|s| Tail::new(run_dir, *s)).collect(),
            started_unix_s: t0,
            last_flush: Instant::now(),
            points: 0,
            warned: false,
            run_json: (run_dir.join("run.json"), run_text, 0),
        })
    }

    /// Live mirroring of a run the launcher is starting (or resuming): replaces any earlier
    /// event files in `<run>/tb/` by a new one that mirrors the logs from their first line.
    pub fn start(run_dir: &Path) -> Result<Self> {
        let tb = run_dir.join(TB_DIR);
        std::fs::create_dir_all(&tb).with_context(|| format!("creating {}", tb.display()))?;
        remove_event_files(&tb)?;
        let mut m = Self::open(run_dir, &tb.join(event_file_name(unix_now() as u64)))?;
        m.writer.flush().context("writing the event file")?;
        Ok(m)
    }

    /// The event file.
    pub fn path(&self) -> &Path {
        self.writer.path()
    }

    /// Scalars written so far.
    pub fn points(&self) -> u64 {
        self.points
    }

    /// Mirrors every complete line appended since the last call. A line that does not parse is
    /// passed over (the rest still mirrored) and reported in the error, naming file and line.
    pub fn poll(&mut self) -> Result<()> {
        let mut bad: Vec<String> = Vec::new();
        for i in 0..self.tails.len() {
            let lines = self.tails[i].read_new()?;
            let (source, path) = (self.tails[i].source, self.tails[i].path.clone());
            for (no, line) in lines {
                match line_points(source, &line) {
                    Ok(Some(p)) if !p.values.is_empty() => {
                        let wall = p
                            .time_s
                            .map(|t| self.started_unix_s + t)
                            .unwrap_or_else(unix_now);
                        self.writer
                            .scalars(wall, p.step, &p.values)
                            .with_context(|| format!("writing {}", self.writer.path().display()))?;
                        self.points += p.values.len() as u64;
                    }
                    Ok(_) => {}
                    Err(e) => bad.push(format!("{}:{no}: {e}", path.display())),
                }
            }
        }
        self.follow_run_json()?;
        if let Some(first) = bad.first() {
            bail!("{first} (and {} more such lines)", bad.len() - 1);
        }
        Ok(())
    }

    /// Writes the "run" text again, at the next step, when `run.json` changed (TensorBoard shows
    /// a text's latest step). A missing or half-written file is left for the next poll: the
    /// launcher replaces it atomically, so a read sees the old or the new one whole.
    fn follow_run_json(&mut self) -> Result<()> {
        let (path, last, step) = &mut self.run_json;
        let Ok(now) = std::fs::read_to_string(&*path) else {
            return Ok(());
        };
        if now == *last {
            return Ok(());
        }
        *step += 1;
        self.writer
            .text(
                unix_now(),
                *step,
                "run",
                &format!("```json\n{}\n```", now.trim_end()),
            )
            .with_context(|| format!("writing {}", self.writer.path().display()))?;
        *last = now;
        Ok(())
    }

    /// The supervise loop's call, once per counters sample: mirrors new lines and flushes every
    /// [`FLUSH_INTERVAL`]. A failure is reported once and never stops the run.
    pub fn tick(&mut self) {
        let mut r = self.poll();
        if r.is_ok() && self.last_flush.elapsed() >= FLUSH_INTERVAL {
            r = self.writer.flush().context("writing the event file");
            self.last_flush = Instant::now();
        }
        self.warn(r);
    }

    fn warn(&mut self, r: Result<()>) {
        if let Err(e) = r {
            if !self.warned {
                navfleet_core::elog!("launcher: tensorboard: {e:#} (the JSON lines are unaffected; `launcher tb RUN` rewrites tb/ later; further such errors are not shown)");
                self.warned = true;
            }
        }
    }

    /// The run is over: mirrors the last lines (the learner's final metrics), ends the hparams
    /// session and flushes.
    pub fn finish(mut self, failed: bool) {
        let r = self.end(failed);
        self.warn(r);
    }

    fn end(&mut self, failed: bool) -> Result<()> {
        let polled = self.poll();
        let status = if failed {
            SessionStatus::Failure
        } else {
            SessionStatus::Success
        };
        self.writer
            .hparams_end(unix_now(), status)
            .and_then(|_| self.writer.flush())
            .context("writing the event file")?;
        polled
    }
}

/// Removes the event files (`*tfevents*`) of a tb/ directory.
fn remove_event_files(tb: &Path) -> Result<()> {
    for e in std::fs::read_dir(tb).with_context(|| format!("listing {}", tb.display()))? {
        let p = e?.path();
        if p.file_name()
            .is_some_and(|n| n.to_string_lossy().contains("tfevents"))
        {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    Ok(())
}

/// What `launcher tb` wrote.
#[derive(Debug)]
pub struct Rewritten {
    /// The new event file.
    pub path: PathBuf,
    /// Scalars in it.
    pub points: u64,
}

/// `launcher tb RUN`: (re)writes `<run>/tb/` from a finished run's JSON lines with the same code
/// as the live mirror. The new file is written under a temporary name (no `tfevents` in it, so a
/// TensorBoard ignores it), synced, and renamed into place; only then are older event files
/// removed. Any malformed line is an error naming file and line, and nothing is replaced.
pub fn rewrite(run_dir: &Path) -> Result<Rewritten> {
    refuse_if_running(run_dir)?;
    let tb = run_dir.join(TB_DIR);
    std::fs::create_dir_all(&tb).with_context(|| format!("creating {}", tb.display()))?;
    let tmp = tb.join(format!(".rewrite.{}", std::process::id()));
    let result = (|| {
        let mut m = Mirror::open(run_dir, &tmp)?;
        m.poll()?;
        if let Some(failed) = summary_failed(run_dir)? {
            let status = if failed {
                SessionStatus::Failure
            } else {
                SessionStatus::Success
            };
            m.writer.hparams_end(unix_now(), status)?;
        }
        m.writer.sync()?;
        Ok::<_, anyhow::Error>(m.points)
    })();
    let points = match result {
        Ok(p) => p,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    remove_event_files(&tb)?;
    let path = tb.join(event_file_name(unix_now() as u64));
    std::fs::rename(&tmp, &path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(Rewritten { path, points })
}

/// `summary.json`'s `failed`, or None while the run has no summary (it did not finish).
fn summary_failed(run_dir: &Path) -> Result<Option<bool>> {
    Ok(record::summary(run_dir)?.map(|v| v["failed"].as_bool().unwrap_or(false)))
}

/// A run without `summary.json` whose launcher still runs is mirrored live by that launcher;
/// rewriting under it would delete the file it appends to.
fn refuse_if_running(run_dir: &Path) -> Result<()> {
    if run_dir.join("summary.json").exists() {
        return Ok(());
    }
    let (rec, _) = record::load(run_dir)?;
    let cmdline = std::fs::read(format!("/proc/{}/cmdline", rec.launcher_pid)).unwrap_or_default();
    if rec.launcher_pid != std::process::id()
        && String::from_utf8_lossy(&cmdline).contains("launcher")
    {
        bail!(
            "run {} is still running (launcher pid {}, no summary.json yet); its launcher writes {}/{TB_DIR}/ live",
            run_dir.display(),
            rec.launcher_pid,
            run_dir.display()
        );
    }
    Ok(())
}

/// The hparams of a run: algorithm, learning rate, discount, seed, actors, world and LiDAR, the
/// `--config`/`--env` files, and every `--set KEY=VALUE` of the command line under its key, with
/// the value the resolved config holds (so `launcher sweep`'s grid keys, passed as `--set`, are
/// the sweep's hparams).
fn hparams(rec: &RunRecord, cfg: &RunConfig) -> Vec<(String, HParam)> {
    use navfleet_core::config::Algo;
    let (lr, gamma) = match cfg.learner.algo {
        Algo::Dqn => (cfg.learner.dqn.lr, cfg.learner.dqn.gamma),
        Algo::A2c => (cfg.learner.a2c.lr, cfg.learner.a2c.gamma),
        Algo::Ppo => (cfg.learner.ppo.lr, cfg.learner.ppo.gamma),
    };
    let json = serde_json::to_value(cfg).unwrap_or_default();
    let text_of = |v: &serde_json::Value| v.as_str().map(str::to_string).unwrap_or(v.to_string());
    let mut out = vec![
        (
            "algo".to_string(),
            HParam::Text(text_of(&json["learner"]["algo"])),
        ),
        ("lr".into(), HParam::Number(lr)),
        ("gamma".into(), HParam::Number(gamma)),
        ("seed".into(), HParam::Number(cfg.run.seed as f64)),
        ("actors".into(), HParam::Number(rec.actors as f64)),
        ("world".into(), HParam::Text(world_summary(cfg))),
        ("lidar".into(), HParam::Text(lidar_summary(cfg, &json))),
    ];
    let mut files: Vec<(&str, Vec<String>)> = vec![("config_files", vec![]), ("env_files", vec![])];
    for (flag, value) in flags(&rec.command) {
        match flag {
            "--set" => {
                let Some((key, raw)) = value.split_once('=') else {
                    continue;
                };
                let key = key.trim();
                let v = key.split('.').fold(&json, |node, part| &node[part]);
                let hp = match v {
                    serde_json::Value::Number(n) => HParam::Number(n.as_f64().unwrap_or(0.0)),
                    serde_json::Value::Bool(b) => HParam::Bool(*b),
                    serde_json::Value::String(s) => HParam::Text(s.clone()),
                    serde_json::Value::Null => HParam::Text(raw.trim().to_string()),
                    other => HParam::Text(other.to_string()),
                };
                out.retain(|(n, _)| n != key);
                out.push((key.to_string(), hp));
            }
            "--config" | "--env" => {
                let stem = Path::new(value)
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
                    .unwrap_or_default();
                files[usize::from(flag == "--env")].1.push(stem);
            }
            _ => {}
        }
    }
    for (name, stems) in files {
        if !stems.is_empty() {
            out.push((name.into(), HParam::Text(stems.join("+"))));
        }
    }
    out
}

/// `(flag, value)` of every `--flag value` and `--flag=value` in a command line.
fn flags(command: &[String]) -> Vec<(&str, &str)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < command.len() {
        let a = command[i].as_str();
        if let Some((f, v)) = a.split_once('=').filter(|(f, _)| f.starts_with("--")) {
            out.push((f, v));
        } else if a.starts_with("--") && i + 1 < command.len() {
            out.push((a, command[i + 1].as_str()));
            i += 1;
        }
        i += 1;
    }
    out
}

/// E.g. "rect 7x7 m, 12 obstacles, 4 movers".
fn world_summary(cfg: &RunConfig) -> String {
    let w = &cfg.env.world;
    let mut s = match &w.boundary {
        BoundaryConfig::Rect { width, height, .. } => format!("rect {width}x{height} m"),
        BoundaryConfig::Circle { radius, .. } => format!("circle r={radius} m"),
        BoundaryConfig::None => "no boundary".to_string(),
    };
    if let Some(m) = &w.map {
        s += &format!(", map {m}");
    }
    s += &format!(", {} obstacles", w.obstacles.len());
    if let Some(r) = &w.random_obstacles {
        s += &format!(", {} random", r.count);
    }
    if w.movers.count() > 0 {
        s += &format!(", {} movers", w.movers.count());
    }
    s
}

/// E.g. "nearest n=3, 23 rays over 180 deg, 3.5 m" (the LiDAR-spec study's A3).
fn lidar_summary(cfg: &RunConfig, json: &serde_json::Value) -> String {
    let l = &cfg.env.lidar;
    let output = json["env"]["lidar"]["output"].as_str().unwrap_or("?");
    let output = if output == "nearest" {
        format!("nearest n={}", l.n_nearest)
    } else {
        output.to_string()
    };
    let rays = if l.angles_deg.is_empty() {
        format!("{} rays over {} deg", l.num_rays, l.fov_deg)
    } else {
        format!("{} listed rays", l.angles_deg.len())
    };
    format!("{output}, {rays}, {} m", l.max_range)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_become_namespaced_scalars_at_the_env_step() {
        let p = line_points(
            Source::Metrics,
            r#"{"time_s":2.5,"algo":"dqn","env_steps":4096,"loss":0.5,"mean_q":1.25,"policy_loss":null}"#,
        )
        .unwrap()
        .unwrap();
        assert_eq!(p.step, 4096);
        assert_eq!(p.time_s, Some(2.5));
        let mut v = p.values;
        v.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(
            v,
            vec![
                ("charts/learner_time_s".to_string(), 2.5),
                ("charts/mean_q".to_string(), 1.25),
                ("losses/loss".to_string(), 0.5),
            ]
        );
        let p = line_points(
            Source::Throughput,
            r#"{"time_s":1,"received":10,"ep_return":null,"actors":[[0,100.5],[1,99]]}"#,
        )
        .unwrap()
        .unwrap();
        assert_eq!(p.step, 10);
        assert!(p
            .values
            .contains(&("throughput/actor_env_steps_per_s/1".to_string(), 99.0)));
        assert_eq!(Source::Evals.tag("success_rate"), "eval/success_rate");
        assert_eq!(Source::Episodes.tag("return_mean"), "charts/episode_return");
        assert_eq!(Source::Episodes.tag("count"), "charts/episode_count");
    }

    #[test]
    fn bad_lines_name_the_problem() {
        assert!(line_points(Source::Evals, "  ").unwrap().is_none());
        assert!(line_points(Source::Evals, "[1]")
            .unwrap_err()
            .contains("not a JSON object"));
        assert!(line_points(Source::Evals, "{\"x\":")
            .unwrap_err()
            .contains("malformed"));
        let e = line_points(Source::Episodes, r#"{"episode":1}"#).unwrap_err();
        assert!(e.contains("`received`"), "{e}");
    }

    /// The rows of docs/metrics.md's "TensorBoard tags" table: (file, field, tag).
    fn documented_tags() -> Vec<(String, String, String)> {
        let doc = include_str!("../../../docs/metrics.md");
        let section = &doc[doc
            .find("# TensorBoard tags")
            .expect("docs/metrics.md has the section")..];
        let code = |cell: &str| cell.split('`').nth(1).unwrap_or("").to_string();
        section
            .lines()
            .filter(|l| l.starts_with("| `"))
            .map(|l| {
                let c: Vec<&str> = l.split('|').collect();
                (code(c[1]), code(c[2]), code(c[3]))
            })
            .collect()
    }

    #[test]
    fn the_documented_tags_are_the_ones_written_and_no_two_fields_share_one() {
        let rows = documented_tags();
        assert!(rows.len() > 50, "{rows:?}");
        let mut seen = std::collections::HashMap::new();
        for (file, field, tag) in &rows {
            let source = Source::ALL
                .into_iter()
                .find(|s| s.file() == file)
                .unwrap_or_else(|| panic!("unknown file {file}"));
            let written = source.tag(field);
            let expected = tag.strip_suffix("/<id>").unwrap_or(tag);
            assert_eq!(written, expected, "{file} {field}");
            if let Some(prev) = seen.insert(tag.clone(), (file, field)) {
                panic!("{tag} is the tag of {prev:?} and of {:?}", (file, field));
            }
        }
        for (s, f, _) in RENAMED {
            assert!(
                rows.iter()
                    .any(|(file, field, _)| file == s.file() && field == f),
                "{}.{f} is renamed but not documented",
                s.file()
            );
        }
    }

    #[test]
    fn a_tail_returns_only_complete_new_lines() {
        let d = std::env::temp_dir().join(format!("nf-tb-tail-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let mut t = Tail::new(&d, Source::Evals);
        assert!(t.read_new().unwrap().is_empty(), "missing file: no lines");
        let p = d.join("evals.jsonl");
        std::fs::write(&p, "{\"a\":1}\n{\"b\":").unwrap();
        assert_eq!(t.read_new().unwrap(), vec![(1, "{\"a\":1}".to_string())]);
        assert!(t.read_new().unwrap().is_empty(), "the partial line waits");
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"2}\n{\"c\":3}\n").unwrap();
        assert_eq!(
            t.read_new().unwrap(),
            vec![(2, "{\"b\":2}".to_string()), (3, "{\"c\":3}".to_string())]
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn command_line_flags_are_found_in_both_spellings() {
        let cmd: Vec<String> = [
            "launcher",
            "train",
            "--set",
            "a.b=1",
            "--set=c=x",
            "--env",
            "w/dyn.toml",
            "--resume",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        assert_eq!(
            flags(&cmd),
            vec![
                ("--set", "a.b=1"),
                ("--set", "c=x"),
                ("--env", "w/dyn.toml")
            ]
        );
    }
}
