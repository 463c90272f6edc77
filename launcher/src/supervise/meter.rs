//! The counters as the supervise loop samples them: rates against the previous sample, the live
//! display, one line of `throughput.jsonl` per sample, the window of rates the run's means come
//! from, and the learning signals seen.

use super::{COUNTERS_INTERVAL, WARM_UP_S};
use crate::display::{self, CountersSnapshot, Screen, Summary};
use anyhow::{Context, Result};
use navfleet_core::config::RunSection;
use navfleet_protocol::{self as proto, Counters};
use std::fs::File;
use std::path::Path;
use std::time::Instant;

/// One sample of the measured window: seconds into the run, env steps/s, learner updates/s.
#[derive(Debug, Clone, Copy)]
struct Rates {
    t: f64,
    env_per_s: f64,
    updates_per_s: f64,
}

/// The counters as the supervise loop samples them: rates against the previous sample, the live
/// display, one line of `throughput.jsonl` per sample, and the window of rates the run's means
/// come from.
pub(super) struct Meter {
    pub(super) start: Instant,
    last_sample: Instant,
    prev: Option<CountersSnapshot>,
    pub(super) last: Summary,
    pub(super) screen: Screen,
    title: &'static str,
    /// The run directory (where the learner's `precision.json` appears).
    dir: std::path::PathBuf,
    /// The learner's matmul precision, once it chose it (shown in the live block's title).
    precision: Option<String>,
    window: Vec<Rates>,
    throughput_log: File,
    /// Every learning signal the learner raised during the run (`proto::learning::ALL` names),
    /// with the first time each was seen.
    pub(super) learning_seen: Vec<(&'static str, f64)>,
}

impl Meter {
    pub(super) fn new(dir: &Path, title: &'static str, run: &RunSection) -> Result<Self> {
        let screen = Screen::new(display::live_block(), run);
        let start = Instant::now();
        let throughput_log = File::options()
            .create(true)
            .append(true)
            .open(dir.join("throughput.jsonl"))
            .context("opening throughput.jsonl")?;
        Ok(Self {
            start,
            last_sample: Instant::now(),
            prev: None,
            last: Summary::default(),
            screen,
            title,
            dir: dir.to_path_buf(),
            precision: None,
            window: Vec::new(),
            throughput_log,
            learning_seen: Vec::new(),
        })
    }

    pub(super) fn due(&self) -> bool {
        self.last_sample.elapsed() >= COUNTERS_INTERVAL
    }

    /// Takes a sample; returns its summary and the seconds since the start.
    pub(super) fn sample(&mut self, counters: Vec<Counters>) -> (Summary, f64) {
        use std::io::Write;
        let cur = CountersSnapshot::now(counters);
        let s = display::summarize(self.prev.as_ref(), &cur);
        let t = self.start.elapsed().as_secs_f64();
        if self.prev.is_some() {
            self.window.push(Rates {
                t,
                env_per_s: s.env_per_s,
                updates_per_s: s.updates_per_s,
            });
        }
        let _ = writeln!(self.throughput_log, "{}", throughput_record(&s, t));
        self.watch_precision();
        let title = match &self.precision {
            Some(p) => format!("{} · learner {p}", self.title),
            None => self.title.to_string(),
        };
        self.screen.show(&s, t, &title);
        for (bit, name) in proto::learning::ALL {
            if s.learning_flags & bit != 0 && !self.learning_seen.iter().any(|(n, _)| *n == name) {
                self.learning_seen.push((name, t));
            }
        }
        self.last = s.clone();
        self.prev = Some(cur);
        self.last_sample = Instant::now();
        (s, t)
    }

    /// Once the learner has chosen its matmul precision: says so under the live block, shows it
    /// in the block's title, and records it in `run.json` (where `launcher stats`, the run's
    /// summary and the benchmarks read it).
    fn watch_precision(&mut self) {
        if self.precision.is_some() {
            return;
        }
        let Some(c) = navfleet_offline::record::precision_choice(&self.dir) else {
            return;
        };
        if let Err(e) = crate::rundir::record_precision(&self.dir, &c) {
            display::notice(&format!(
                "launcher: recording the precision in run.json: {e:#}"
            ));
        }
        display::notice(&format!(
            "launcher: learner matmul precision {} ({})",
            c.chosen.name(),
            c.reason
        ));
        self.precision = Some(c.chosen.name().to_string());
    }

    /// The summary of `counters`, with rates against the last sample (the final summary, and
    /// the stop checks between samples).
    pub(super) fn summarize_final(&self, counters: Vec<Counters>) -> Summary {
        display::summarize(self.prev.as_ref(), &CountersSnapshot::now(counters))
    }

    /// Mean env steps/s and updates/s over the samples after the warm-up (0 without any).
    pub(super) fn mean_rates(&self) -> (f64, f64) {
        let measured: Vec<&Rates> = self.window.iter().filter(|r| r.t >= WARM_UP_S).collect();
        let mean_of = |f: fn(&Rates) -> f64| {
            if measured.is_empty() {
                0.0
            } else {
                measured.iter().map(|r| f(r)).sum::<f64>() / measured.len() as f64
            }
        };
        (mean_of(|r| r.env_per_s), mean_of(|r| r.updates_per_s))
    }
}

/// One line of `throughput.jsonl` (docs/metrics.md describes the fields).
fn throughput_record(s: &Summary, t: f64) -> serde_json::Value {
    serde_json::json!({
        "time_s": t, "env_steps_per_s": s.env_per_s, "recv_per_s": s.recv_per_s,
        "updates_per_s": s.updates_per_s, "actor_env_steps": s.actor_env_steps,
        "received": s.received, "episodes": s.learner_episodes, "drops": s.drops, "replay": s.replay, "version": s.version,
        "ep_return": finite(s.ep_return), "ep_len": finite(s.ep_len),
        "eval_success": finite(s.eval_success), "actors": s.actor_rates,
    })
}

pub(super) fn finite(x: f32) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else {
        serde_json::Value::Null
    }
}
