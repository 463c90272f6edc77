//! Learner metrics: one JSON object per line in `<run_dir>/metrics.jsonl` every
//! `metrics.interval_secs`. Each field is documented in `docs/metrics.md`.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

/// One metrics line. Window quantities cover the time since the previous line.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct MetricsRecord {
    /// Seconds since the learner started.
    pub time_s: f64,
    /// "dqn" or "a2c".
    pub algo: &'static str,
    /// Weight version at the end of the window.
    pub version: u64,
    /// Total gradient updates.
    pub updates: u64,
    /// Total env steps received.
    pub env_steps: u64,
    /// Updates per second in the window.
    pub updates_per_s: f64,
    /// Env steps (transitions) received per second in the window.
    pub samples_per_s: f64,
    /// Transitions consumed by updates per second (updates/s x batch).
    pub trained_samples_per_s: f64,
    /// Mean total loss over the window's updates.
    pub loss: Option<f64>,
    /// DQN: mean Q(s, a) of the sampled batches.
    pub mean_q: Option<f64>,
    /// A2C: mean V(s) over the trained steps.
    pub mean_value: Option<f64>,
    /// The largest value a return can have given the rewards received so far:
    /// `max |r| / (1 - gamma)` (DQN; A2C's rewards are not seen one by one). A mean value beyond
    /// it cannot be earned by any policy: the values are diverging.
    pub value_bound: Option<f64>,
    /// Mean value (`mean_q` or `mean_value`) over `value_bound`: at most 1 for values any
    /// policy could earn; a rising ratio near or above 1 is divergence on its way.
    pub value_ratio: Option<f64>,
    /// Signs of learning going wrong in this window, bits of
    /// `navfleet_protocol::learning` (1 = value above the bound, 2 = evaluations collapsed).
    pub learning_flags: u32,
    /// A2C: mean policy-gradient loss.
    pub policy_loss: Option<f64>,
    /// A2C: mean value loss (before its coefficient).
    pub value_loss: Option<f64>,
    /// A2C: mean policy entropy in nats.
    pub entropy: Option<f64>,
    /// A2C with V-trace: mean clipped importance weight; PPO: mean ratio pi/mu at the
    /// rollout's start (the policy lag's effect, 1 without lag).
    pub mean_rho: Option<f64>,
    /// PPO: mean approximate KL divergence from the acting policy, `E[(r - 1) - log r]`.
    pub approx_kl: Option<f64>,
    /// PPO: fraction of samples whose ratio was outside the clip range.
    pub clip_fraction: Option<f64>,
    /// Mean global gradient norm before clipping.
    pub grad_norm: Option<f64>,
    /// DQN: transitions in replay.
    pub replay_size: Option<u64>,
    /// A2C: complete segments waiting for an update.
    pub segments_ready: Option<u64>,
    /// Policy lag (versions) minimum over the window.
    pub policy_lag_min: Option<u64>,
    /// Policy lag mean.
    pub policy_lag_mean: Option<f64>,
    /// Policy lag maximum.
    pub policy_lag_max: Option<u64>,
    /// DQN: scheduled epsilon published with the weights.
    pub epsilon: Option<f64>,
    /// DQN: target-network syncs so far.
    pub target_syncs: u64,
    /// Records waiting in the staging buffer.
    pub staged: u64,
    /// Total records dropped because staging was full.
    pub dropped_full: u64,
    /// Total records refused at ingest (validation, every reason).
    pub rejected_invalid: u64,
    /// Records refused at ingest per reason, totals, as flat fields `rejected_<reason>`
    /// (`actor_id`, `env_index`, `obs_width`, `obs`, `next_obs`, `reward`, `action`, `log_prob`,
    /// `flags`), so every one is a plain number (and a TensorBoard scalar).
    #[serde(flatten)]
    pub rejected_by_reason: std::collections::BTreeMap<String, u64>,
    /// Updates skipped by the loss guard (non-finite or exploding loss), total.
    pub skipped_updates: u64,
    /// Of those, non-finite losses.
    pub skipped_nonfinite: u64,
    /// Of those, losses above `learner.guard.max_loss`.
    pub skipped_exploding: u64,
    /// Rollbacks to the last good snapshot, total.
    pub rollbacks: u64,
    /// Weight exports and checkpoints whose state failed the weights check (never written as
    /// is), total.
    pub refused_exports: u64,
    /// Total sequence gaps (DQN n-step streams) or cut partial segments (A2C).
    pub seq_gaps: u64,
    /// A2C: total ready segments dropped because the learner fell behind.
    pub segments_dropped: u64,
    /// Where the learner process's time went in the window (learner process only): `time_<phase>`
    /// as fractions of the window's wall time on the main thread (`drain`, `update`, `weights`,
    /// `eval`, `metrics`, `checkpoint`, `ipc`, `idle`), and `cpu_main`, `cpu_ingest`,
    /// `cpu_other` as cores busy (CPU seconds per wall second) of the main thread, the ingest
    /// thread and every other thread.
    #[serde(flatten)]
    pub time: std::collections::BTreeMap<String, f64>,
}

/// Appends [`MetricsRecord`]s to `metrics.jsonl` at a fixed interval.
#[derive(Debug)]
pub struct MetricsWriter {
    path: PathBuf,
    out: BufWriter<File>,
    interval: Duration,
    last: Instant,
}

impl MetricsWriter {
    /// Opens (appends to) `<run_dir>/metrics.jsonl`; a resumed run continues the same file.
    pub fn open(run_dir: &Path, interval_secs: f64) -> std::io::Result<Self> {
        std::fs::create_dir_all(run_dir)?;
        let path = run_dir.join("metrics.jsonl");
        let f = OpenOptions::new().create(true).append(true).open(&path)?;
        Ok(Self {
            path,
            out: BufWriter::new(f),
            interval: navfleet_core::log::saturating_secs(interval_secs),
            last: Instant::now(),
        })
    }

    /// The file path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// True when the interval has elapsed since the last line.
    pub fn due(&self) -> bool {
        self.last.elapsed() >= self.interval
    }

    /// Writes one line and flushes it.
    pub fn write(&mut self, r: &MetricsRecord) -> std::io::Result<()> {
        serde_json::to_writer(&mut self.out, r)?;
        self.out.write_all(b"\n")?;
        self.out.flush()?;
        self.last = Instant::now();
        Ok(())
    }
}
