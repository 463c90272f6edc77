//! The algorithm interface: what the [`crate::Learner`] asks of DQN and A2C, and the progress
//! counters and checkpoint state they share.
//!
//! An algorithm owns its whole loop: how arriving transitions are assembled (n-step replay
//! insertion, on-policy segments), when updates are due (warm-up, replay ratio, ready batches),
//! one update with its step comments, what it syncs afterwards (DQN's target network), how many
//! env steps it wants the actors to produce (pacing), its metrics and what its checkpoint holds.
//! The learner around it only stages transitions, counts, publishes weights and writes files.
//! Read `dqn.rs` and `a2c.rs` top to bottom; each starts with its settings and their defaults.

use serde::{Deserialize, Serialize};

use crate::adam::FlatAdam;
use crate::checkpoint::{CheckpointData, CheckpointError};
use crate::guard::SkipReason;
use crate::ingest::TransitionRef;
use crate::metrics::MetricsRecord;
use crate::net::{to_vec_f32, TchNet};
use crate::replay::ReplayBuffer;
use crate::segments::SegmentQueue;

/// Every counter that must continue across a resume (stored in each checkpoint's metadata).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainingProgress {
    /// Gradient updates applied.
    pub updates: u64,
    /// Weight version (incremented by every update; published with the weights).
    pub version: u64,
    /// Env steps (transitions) received and drained.
    pub env_steps: u64,
    /// Transitions consumed by updates (batch size per update).
    pub samples_trained: u64,
    /// Target-network syncs (DQN).
    pub target_syncs: u64,
    /// Env steps or updates at the last target sync (DQN).
    pub last_target_sync: u64,
    /// Adam steps.
    pub adam_step: u64,
    /// Replay sampling RNG state (DQN).
    pub replay_rng: u64,
}

/// What one update reports to the learner (the algorithm keeps its own detailed statistics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateSummary {
    /// The total loss.
    pub loss: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Transitions this update trained on.
    pub samples: u64,
    /// Whether the update was followed by a target-network sync.
    pub target_synced: bool,
    /// `Some` if the loss failed the guard ([`crate::guard::check_loss`]): no backward pass and
    /// no optimizer step ran, so weights and optimizer state are unchanged.
    pub skipped: Option<SkipReason>,
}

impl UpdateSummary {
    /// The summary of an update the loss guard skipped (`reason`, at loss `loss`): nothing
    /// trained, no target sync.
    pub fn skipped(reason: SkipReason, loss: f64) -> Self {
        Self {
            loss,
            grad_norm: f64::NAN,
            samples: 0,
            target_synced: false,
            skipped: Some(reason),
        }
    }
}

/// Policy lag (learner version minus acting version) over a metrics window.
#[derive(Debug, Clone, Copy)]
pub struct LagWindow {
    /// Smallest lag seen.
    pub min: u64,
    /// Largest lag seen.
    pub max: u64,
    /// Sum of lags.
    pub sum: f64,
    /// Number of lags.
    pub n: u64,
}

impl Default for LagWindow {
    fn default() -> Self {
        Self {
            min: u64::MAX,
            max: 0,
            sum: 0.0,
            n: 0,
        }
    }
}

impl LagWindow {
    /// Records one lag.
    pub fn record(&mut self, lag: u64) {
        self.min = self.min.min(lag);
        self.max = self.max.max(lag);
        self.sum += lag as f64;
        self.n += 1;
    }
}

/// A training algorithm driven by the [`crate::Learner`] (single update thread).
pub trait Algorithm: std::fmt::Debug + Send {
    /// Short name in metrics ("dqn", "a2c").
    fn name(&self) -> &'static str;

    /// Takes one validated transition off the stream. `learner_version` is the current weight
    /// version (algorithms that measure lag at arrival record it in `lag`).
    fn ingest(&mut self, t: &TransitionRef<'_>, learner_version: u64, lag: &mut LagWindow);

    /// Where an algorithm that trains on segments cut at staging (A2C; the learner's ingest
    /// handle is then [`crate::IngestHandle::with_segments`]) takes them; `None` (the default)
    /// means records arrive one by one through [`Self::ingest`].
    fn segment_queue(&mut self) -> Option<&mut SegmentQueue> {
        None
    }

    /// How many updates are due now (warm-up, replay ratio or ready batches).
    fn updates_due(&self, p: &TrainingProgress) -> u64;

    /// One update if the data allows it, ignoring the schedule (benchmarks and tests call it
    /// directly). `p` is the progress before this update; this update is number `p.updates + 1`.
    /// The loss is computed and checked against `max_loss` ([`crate::guard::check_loss`])
    /// before the backward pass; a loss that fails returns a summary with `skipped` set and
    /// changes nothing but the data consumed.
    fn update(
        &mut self,
        p: &TrainingProgress,
        lag: &mut LagWindow,
        max_loss: f64,
    ) -> Option<UpdateSummary>;

    /// The most env steps the learner wants to have received right now (the pacing level the
    /// actors follow), given what it has received and slack for batches in flight.
    fn env_steps_wanted(&self, p: &TrainingProgress, received: u64, slack: u64) -> u64;

    /// The network the actors act with.
    fn policy_net(&self) -> &TchNet;

    /// Sets the matmul precision of every network it trains or bootstraps from
    /// ([`TchNet::set_precision`]).
    fn set_precision(&mut self, p: navfleet_core::config::Precision);

    /// Exploration epsilon the actors apply (0 for on-policy sampling).
    fn epsilon(&self, p: &TrainingProgress) -> f64;

    /// Writes the algorithm's own fields of `p` (optimizer step, target sync, RNG states).
    fn record_progress(&self, p: &mut TrainingProgress);

    /// Fills the algorithm's fields of a metrics record and starts a new window.
    fn take_metrics(&mut self, p: &TrainingProgress, r: &mut MetricsRecord);

    /// Number of transitions held for training (replay size or ready segments' steps).
    fn buffered(&self) -> u64;

    /// Writes the algorithm's state into a checkpoint.
    fn save(&self, w: &mut StateWriter);

    /// Restores the algorithm's state from a checkpoint written by [`Self::save`].
    fn restore(&mut self, r: &StateReader<'_>) -> Result<(), CheckpointError>;
}

/// Collects an algorithm's tensors for a checkpoint.
#[derive(Debug, Default)]
pub struct StateWriter {
    /// `(name, shape, values)`.
    pub(crate) tensors: Vec<(String, Vec<usize>, Vec<f32>)>,
    /// The replay buffer, if the algorithm has one and the config saves it.
    pub(crate) replay: Option<ReplayBuffer>,
    /// Whether the config asks for the replay buffer (`learner.checkpoint.include_replay`).
    pub(crate) include_replay: bool,
}

impl StateWriter {
    /// Saves a network's tensors under `prefix` (e.g. "" for the trained net, "target/").
    pub fn net(&mut self, prefix: &str, net: &TchNet) {
        let flat = net.export();
        for t in net.layout().tensors() {
            self.tensors.push((
                format!("{prefix}{}", t.name),
                t.shape.clone(),
                flat[t.offset..t.offset + t.len].to_vec(),
            ));
        }
    }

    /// Saves Adam's moments.
    pub fn adam(&mut self, adam: &FlatAdam) {
        let (m, v) = adam.moments();
        let n = m.numel();
        self.tensors
            .push(("optim/adam_m".into(), vec![n], to_vec_f32(m)));
        self.tensors
            .push(("optim/adam_v".into(), vec![n], to_vec_f32(v)));
    }

    /// Saves the replay buffer if the config asks for it.
    pub fn replay(&mut self, replay: &ReplayBuffer) {
        if self.include_replay {
            self.replay = Some(replay.clone());
        }
    }
}

/// Reads an algorithm's state back from a checkpoint.
#[derive(Debug)]
pub struct StateReader<'a> {
    pub(crate) data: &'a CheckpointData,
    pub(crate) path: &'a std::path::Path,
}

impl StateReader<'_> {
    /// The progress counters saved with the state.
    pub fn progress(&self) -> TrainingProgress {
        self.data.meta.progress
    }

    /// A mismatch error naming the checkpoint file.
    pub fn mismatch(&self, reason: String) -> CheckpointError {
        CheckpointError::Mismatch {
            path: self.path.join("model.safetensors"),
            reason,
        }
    }

    fn values(&self, name: &str, len: usize) -> Result<&[f32], CheckpointError> {
        let v = self
            .data
            .tensor(name)
            .ok_or_else(|| self.mismatch(format!("tensor {name} missing")))?;
        if v.len() != len {
            return Err(self.mismatch(format!("tensor {name} has {} values, needs {len}", v.len())));
        }
        Ok(v)
    }

    /// Loads the network saved under `prefix` into `net`.
    pub fn net(&self, prefix: &str, net: &mut TchNet) -> Result<(), CheckpointError> {
        let mut flat = Vec::with_capacity(net.n_params());
        for t in net.layout().tensors() {
            flat.extend_from_slice(self.values(&format!("{prefix}{}", t.name), t.len)?);
        }
        net.load_flat(&flat)
            .map_err(|e| self.mismatch(e.to_string()))
    }

    /// Restores Adam's moments and step count.
    pub fn adam(&self, adam: &mut FlatAdam) -> Result<(), CheckpointError> {
        let n = adam.n_params();
        let m = tch::Tensor::from_slice(self.values("optim/adam_m", n)?);
        let v = tch::Tensor::from_slice(self.values("optim/adam_v", n)?);
        adam.restore(&m, &v, self.progress().adam_step)
            .map_err(|e| self.mismatch(e))
    }

    /// The saved replay buffer, if the checkpoint has one.
    pub fn replay(&self) -> Option<&ReplayBuffer> {
        self.data.replay.as_ref()
    }
}
