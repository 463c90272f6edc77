//! The learner facade the learner process drives: build from config, stage arriving
//! transitions, run the algorithm's updates, export weights (with layout hash and epsilon),
//! checkpoint and resume, metrics. What is specific to DQN or A2C lives behind
//! [`Algorithm`] in `dqn.rs` and `a2c.rs`.
//!
//! Typical loop (single update thread; IPC threads only call [`IngestHandle::push`]):
//! ```text
//! let mut l = Learner::new(cfg, obs_dim, n_actions)?;        // or Learner::resume(..)
//! let h = l.ingest_handle();                                  // give to the ingest thread
//! loop {
//!     l.step();                                               // drain staging + <= 1 update
//!     if l.publish_due() { let hdr = l.export_weights(&mut buf); /* send hdr + buf */ }
//!     if metrics.due() { metrics.write(&l.metrics())?; }
//!     if ckpt_timer_due { l.save_checkpoint(&dir)?; }
//! }
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use navfleet_core::config::{Algo, ConfigError, LearnerConfig};
use navfleet_core::policy::NetworkLayout;
use navfleet_core::seed::{derive_seed, stream};
use thiserror::Error;

use crate::a2c::A2c;
use crate::algo::{
    Algorithm, LagWindow, StateReader, StateWriter, TrainingProgress, UpdateSummary,
};
use crate::checkpoint::{
    read_checkpoint, write_checkpoint, CheckpointData, CheckpointError, CheckpointMeta,
    CHECKPOINT_FORMAT,
};
use crate::dqn::Dqn;
use crate::ingest::{validate, IngestError, IngestHandle, Staged, TransitionRef};
use crate::metrics::MetricsRecord;
use crate::net::{NetError, TchNet};

/// Errors building or resuming a learner.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LearnerError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Network construction failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// Checkpoint failure.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
}

/// What [`Learner::export_weights`] returns alongside the flat weights (the learner's view; the
/// wire header is `navfleet_protocol::WeightsHeader`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExportedWeights {
    /// Weight version (= updates applied).
    pub version: u64,
    /// [`NetworkLayout::layout_hash`] of the layout.
    pub layout_hash: u64,
    /// Scheduled epsilon (DQN; 0 for A2C). Actors apply
    /// `LearnerConfig::dqn.epsilon.for_actor(epsilon, i, n)` for the Ape-X spread.
    pub epsilon: f32,
    /// Number of f32 values.
    pub n_params: usize,
}

/// The generic part of a metrics window (the algorithm keeps its own sums).
#[derive(Debug)]
struct Window {
    start: Instant,
    updates_at_start: u64,
    env_steps_at_start: u64,
    samples_trained_at_start: u64,
    n: u64,
    loss: f64,
    grad_norm: f64,
    lag: LagWindow,
}

impl Window {
    fn new(p: &TrainingProgress) -> Self {
        Self {
            start: Instant::now(),
            updates_at_start: p.updates,
            env_steps_at_start: p.env_steps,
            samples_trained_at_start: p.samples_trained,
            n: 0,
            loss: 0.0,
            grad_norm: 0.0,
            lag: LagWindow::default(),
        }
    }
}

/// The learner.
#[derive(Debug)]
pub struct Learner {
    cfg: LearnerConfig,
    layout: NetworkLayout,
    algo: Box<dyn Algorithm>,
    ingest: IngestHandle,
    spare: Staged,
    progress: TrainingProgress,
    last_publish_version: Option<u64>,
    window: Window,
    started: Instant,
}

impl Learner {
    /// Builds a fresh learner for an environment with `obs_dim` inputs and `n_actions` actions.
    /// Sets libtorch's thread count to `cfg.torch_threads` (process-wide).
    pub fn new(cfg: LearnerConfig, obs_dim: usize, n_actions: usize) -> Result<Self, LearnerError> {
        let layout = cfg.build_layout(obs_dim, n_actions)?;
        tch::set_num_threads(cfg.torch_threads as i32);
        let init_seed = derive_seed(cfg.seed, stream::INIT);
        let algo: Box<dyn Algorithm> = match cfg.algo {
            Algo::Dqn => Box::new(Dqn::new(
                &cfg.dqn,
                &layout,
                init_seed,
                derive_seed(cfg.seed, stream::REPLAY),
            )?),
            Algo::A2c => Box::new(A2c::new(&cfg.a2c, &layout, init_seed)?),
        };
        let progress = TrainingProgress::default();
        Ok(Self {
            ingest: IngestHandle::new(obs_dim, n_actions, cfg.max_staged),
            spare: Staged::new(obs_dim),
            layout,
            algo,
            window: Window::new(&progress),
            progress,
            last_publish_version: None,
            started: Instant::now(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LearnerConfig {
        &self.cfg
    }

    /// The network layout (send it to actors once; its hash is in every weights header).
    pub fn layout(&self) -> &NetworkLayout {
        &self.layout
    }

    /// Progress counters (updates, version, env steps, optimizer step, replay RNG state, ...):
    /// exactly what a checkpoint stores.
    pub fn progress(&self) -> TrainingProgress {
        let mut p = self.progress;
        self.algo.record_progress(&mut p);
        p
    }

    /// A handle for ingest threads (clone freely).
    pub fn ingest_handle(&self) -> IngestHandle {
        self.ingest.clone()
    }

    /// Stages one transition from the update thread itself (same path as the handle).
    pub fn ingest(&self, t: &TransitionRef<'_>) -> Result<(), IngestError> {
        self.ingest.push(t)
    }

    /// The network the actors act with (DQN: the online network).
    pub fn net(&self) -> &TchNet {
        self.algo.policy_net()
    }

    /// Transitions held for training (replay size, or steps in ready segments).
    pub fn buffered(&self) -> u64 {
        self.algo.buffered()
    }

    /// Moves all staged transitions into the algorithm (replay or segments). Returns how many
    /// were drained. Called by [`Self::step`].
    pub fn drain(&mut self) -> usize {
        self.ingest.swap(&mut self.spare);
        let n = self.spare.len();
        let version = self.progress.version;
        for i in 0..n {
            let t = self.spare.get(i);
            // Records were validated at push; re-check cheaply in debug builds only.
            debug_assert!(validate(&t, self.layout.obs_dim, self.layout.n_actions).is_ok());
            self.algo.ingest(&t, version, &mut self.window.lag);
        }
        self.progress.env_steps += n as u64;
        self.spare.clear();
        n
    }

    /// Number of updates the algorithm's schedule allows now.
    pub fn updates_due(&self) -> u64 {
        self.algo.updates_due(&self.progress)
    }

    /// Drains staging, then performs at most one update if one is due. Never blocks on ingest.
    pub fn step(&mut self) -> Option<UpdateSummary> {
        self.drain();
        if self.updates_due() == 0 {
            return None;
        }
        self.update_now()
    }

    /// Performs one update if data allows, ignoring the schedule (benchmarks, tests).
    pub fn update_now(&mut self) -> Option<UpdateSummary> {
        let s = self.algo.update(&self.progress, &mut self.window.lag)?;
        self.window.n += 1;
        self.window.loss += s.loss;
        self.window.grad_norm += s.grad_norm;
        self.progress.updates += 1;
        self.progress.version += 1;
        self.progress.samples_trained += s.samples;
        Some(s)
    }

    /// The most env steps the learner wants received right now (the pacing level), with
    /// `slack` for batches in flight.
    pub fn env_steps_wanted(&self, received: u64, slack: u64) -> u64 {
        self.algo.env_steps_wanted(&self.progress, received, slack)
    }

    /// Scheduled epsilon (DQN; 0 for A2C) for the env steps received so far.
    pub fn epsilon(&self) -> f64 {
        self.algo.epsilon(&self.progress)
    }

    /// Epsilon of actor `i` of `n` (Ape-X spread if configured).
    pub fn epsilon_for_actor(&self, i: usize, n: usize) -> f64 {
        self.cfg.dqn.epsilon.for_actor(self.epsilon(), i, n)
    }

    /// True if at least `publish_every_updates` updates happened since the last export (or
    /// nothing was exported yet).
    pub fn publish_due(&self) -> bool {
        match self.last_publish_version {
            None => true,
            Some(v) => self.progress.version >= v + self.cfg.publish_every_updates,
        }
    }

    /// Copies the current weights into `out` and returns what to publish with them.
    pub fn export_weights(&mut self, out: &mut Vec<f32>) -> ExportedWeights {
        self.net().export_into(out);
        self.last_publish_version = Some(self.progress.version);
        ExportedWeights {
            version: self.progress.version,
            layout_hash: self.layout.layout_hash(),
            epsilon: self.epsilon() as f32,
            n_params: out.len(),
        }
    }

    /// Ends the metrics window and returns its record.
    pub fn metrics(&mut self) -> MetricsRecord {
        let p = self.progress();
        let w = &self.window;
        let dt = w.start.elapsed().as_secs_f64().max(1e-9);
        let mean = |s: f64| (w.n > 0).then(|| s / w.n as f64);
        let du = p.updates - w.updates_at_start;
        let ic = self.ingest.counters();
        let lag = &w.lag;
        let mut r = MetricsRecord {
            time_s: self.started.elapsed().as_secs_f64(),
            algo: self.algo.name(),
            version: p.version,
            updates: p.updates,
            env_steps: p.env_steps,
            updates_per_s: du as f64 / dt,
            samples_per_s: (p.env_steps - w.env_steps_at_start) as f64 / dt,
            // Each update adds its batch size to `samples_trained` (UpdateSummary::samples).
            trained_samples_per_s: (p.samples_trained - w.samples_trained_at_start) as f64 / dt,
            loss: mean(w.loss),
            grad_norm: mean(w.grad_norm),
            policy_lag_min: (lag.n > 0).then_some(lag.min),
            policy_lag_mean: (lag.n > 0).then(|| lag.sum / lag.n as f64),
            policy_lag_max: (lag.n > 0).then_some(lag.max),
            target_syncs: p.target_syncs,
            staged: self.ingest.staged() as u64,
            dropped_full: ic.dropped_full,
            rejected_invalid: ic.rejected_invalid,
            ..Default::default()
        };
        self.algo.take_metrics(&p, &mut r);
        self.window = Window::new(&p);
        r
    }

    fn checkpoint_data(&self) -> CheckpointData {
        let mut w = StateWriter {
            include_replay: self.cfg.checkpoint.include_replay,
            ..Default::default()
        };
        self.algo.save(&mut w);
        CheckpointData {
            meta: CheckpointMeta {
                format: CHECKPOINT_FORMAT,
                layout: self.layout.clone(),
                layout_hash: self.layout.layout_hash(),
                progress: self.progress(),
                config: self.cfg.clone(),
            },
            tensors: w.tensors,
            replay: w.replay,
        }
    }

    /// Writes a checkpoint under `dir` (atomically; keeps `checkpoint.keep_last`). Drains
    /// staging first so the saved counters include every received transition.
    pub fn save_checkpoint(&mut self, dir: &Path) -> Result<PathBuf, CheckpointError> {
        self.drain();
        write_checkpoint(dir, &self.checkpoint_data(), self.cfg.checkpoint.keep_last)
    }

    /// Builds a learner from `cfg` and restores the checkpoint directory `path` (see
    /// [`crate::checkpoint::latest_checkpoint`]): weights, target, Adam state, counters, weight
    /// version, replay (if saved) and its sampling RNG. The checkpoint's layout must equal the
    /// layout `cfg` builds for this environment.
    pub fn resume(
        cfg: LearnerConfig,
        obs_dim: usize,
        n_actions: usize,
        path: &Path,
    ) -> Result<Self, LearnerError> {
        let data = read_checkpoint(path)?;
        let mut l = Self::new(cfg, obs_dim, n_actions)?;
        let reader = StateReader { data: &data, path };
        if data.meta.layout != l.layout {
            return Err(reader
                .mismatch(format!(
                    "layout hash {:#018x}, configured network has {:#018x}",
                    data.meta.layout_hash,
                    l.layout.layout_hash()
                ))
                .into());
        }
        l.algo.restore(&reader)?;
        l.progress = data.meta.progress;
        l.window = Window::new(&l.progress);
        Ok(l)
    }
}
