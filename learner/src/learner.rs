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
//!     if l.publish_due() { let hdr = l.export_weights(&mut buf)?; /* send hdr + buf */ }
//!     if metrics.due() { metrics.write(&l.metrics())?; }
//!     if ckpt_timer_due { l.save_checkpoint(&dir)?; }
//! }
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use navfleet_core::config::{Algo, ConfigError, GuardConfig, LearnerConfig};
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
use crate::guard::{check_weights, BadWeight, GuardCounters, SkipReason};
use crate::ingest::{validate, IngestBounds, IngestError, IngestHandle, Staged, TransitionRef};
use crate::metrics::MetricsRecord;
use crate::net::{NetError, TchNet};
use crate::ppo::Ppo;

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
    /// The weights to resume from, or the initial ones, fail the guard (non-finite or above
    /// `learner.guard.max_abs_weight`).
    #[error("{what}: {bad} (limit learner.guard.max_abs_weight = {limit})")]
    UnusableWeights {
        /// Which weights ("checkpoint DIR", "initial weights").
        what: String,
        /// The first offending value.
        bad: BadWeight,
        /// The bound.
        limit: f64,
    },
    /// Every good snapshot failed too, so there are no weights the learner may publish.
    #[error("no publishable weights: {0}")]
    NoGoodWeights(String),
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

/// The numerical guard's state (see `guard.rs` for the policy).
#[derive(Debug)]
struct Guard {
    cfg: GuardConfig,
    counters: GuardCounters,
    /// The last good state: networks and optimizer (no replay), weights checked.
    snapshot: Option<CheckpointData>,
    /// Applied updates since the snapshot was taken.
    applied_since_snapshot: u64,
    /// Set when `max_rollbacks` is reached: training has stopped, with this reason.
    gave_up: Option<String>,
    /// Guard events (skips, rollbacks, refused exports) not yet reported: the latest message
    /// and how many events it stands for.
    pending_event: Option<(String, u64)>,
}

impl Guard {
    fn event(&mut self, msg: String) {
        let n = self.pending_event.take().map_or(0, |(_, n)| n);
        self.pending_event = Some((msg, n + 1));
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
    /// Env steps the resumed checkpoint had received (0 for a fresh learner). The ingest
    /// thread's `received` counts this incarnation only, while the algorithm's schedule counts
    /// the run's whole history: pacing converts between the two with this offset.
    env_steps_at_start: u64,
    /// Largest |reward| of the transitions drained so far (the value bound's numerator).
    reward_abs_max: f32,
    last_publish_version: Option<u64>,
    window: Window,
    started: Instant,
    guard: Guard,
}

/// Checks the weights tensors of a state (networks, not optimizer moments: Adam's second moment
/// is a squared gradient and may legitimately be large) against `max_abs`, and every tensor
/// for finiteness.
fn check_state(data: &CheckpointData, max_abs: f32) -> Result<(), (String, BadWeight)> {
    for (name, _, values) in &data.tensors {
        let limit = if name.starts_with("optim/") {
            f32::MAX
        } else {
            max_abs
        };
        check_weights(values, limit).map_err(|b| (name.clone(), b))?;
    }
    Ok(())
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
            Algo::Ppo => Box::new(Ppo::new(
                &cfg.ppo,
                &layout,
                init_seed,
                derive_seed(cfg.seed, stream::REPLAY),
            )?),
        };
        let progress = TrainingProgress::default();
        let bounds = IngestBounds {
            continuous: layout.is_gaussian(),
            ..IngestBounds::for_learner(obs_dim, n_actions, &cfg.guard)
        };
        // A2C's and PPO's segments are cut where records are staged (the ingest thread), so
        // their updates do not pay for the per-record copies (`segments.rs`).
        let ingest = match cfg.algo {
            Algo::Dqn => IngestHandle::new(bounds, cfg.max_staged),
            Algo::A2c => IngestHandle::with_segments(
                bounds,
                cfg.max_staged,
                cfg.a2c.n_steps,
                cfg.a2c.max_ready_batches * cfg.a2c.batch_segments,
            ),
            Algo::Ppo => IngestHandle::with_segments(
                bounds,
                cfg.max_staged,
                cfg.ppo.n_steps,
                cfg.ppo.max_ready_batches * cfg.ppo.batch_segments,
            ),
        };
        let mut l = Self {
            ingest,
            spare: Staged::new(obs_dim),
            layout,
            algo,
            window: Window::new(&progress),
            progress,
            env_steps_at_start: 0,
            reward_abs_max: 0.0,
            last_publish_version: None,
            started: Instant::now(),
            guard: Guard {
                cfg: cfg.guard.clone(),
                counters: GuardCounters::default(),
                snapshot: None,
                applied_since_snapshot: 0,
                gave_up: None,
                pending_event: None,
            },
            cfg,
        };
        l.take_initial_snapshot("initial weights")?;
        Ok(l)
    }

    /// Restricts ingest to the run's actors and worlds: `actor_id < max_actors` and
    /// `env_index < num_envs` (the learner process calls this before handing out ingest
    /// handles; without it only the learner's own dimensions are checked).
    pub fn restrict_ingest(&mut self, max_actors: u32, num_envs: u32) {
        let mut b = self.ingest.bounds();
        b.max_actors = max_actors;
        b.num_envs = num_envs;
        self.ingest = self.ingest.rebound(b);
    }

    /// The snapshot of the state just built or resumed, which must pass the weights check.
    fn take_initial_snapshot(&mut self, what: &str) -> Result<(), LearnerError> {
        let data = self.snapshot_data();
        self.usable(&data, what)?;
        self.guard.snapshot = Some(data);
        self.guard.applied_since_snapshot = 0;
        Ok(())
    }

    /// The networks and optimizer state, without the replay buffer.
    fn snapshot_data(&self) -> CheckpointData {
        let mut w = StateWriter::default();
        self.algo.save(&mut w);
        self.state_data(w)
    }

    /// Restores the last good snapshot (networks, target, optimizer moments and step; replay,
    /// counters and the weight version stay), counts it and reports why. Gives up training
    /// once `max_rollbacks` is reached.
    fn rollback(&mut self, why: String) {
        self.guard.counters.rollbacks += 1;
        self.guard.counters.skips_in_a_row = 0;
        self.guard.applied_since_snapshot = 0;
        let Some(mut snap) = self.guard.snapshot.take() else {
            self.guard.gave_up = Some(format!(
                "{why}, and there is no good snapshot to roll back to"
            ));
            return;
        };
        // Counters continue; only the optimizer's step count belongs to the restored moments.
        let mut p = self.progress;
        self.algo.record_progress(&mut p);
        snap.meta.progress = TrainingProgress {
            adam_step: snap.meta.progress.adam_step,
            ..p
        };
        let restored = self.algo.restore(&StateReader {
            data: &snap,
            path: Path::new("(in-memory snapshot)"),
        });
        self.guard.snapshot = Some(snap);
        let g = &mut self.guard;
        if let Err(e) = restored {
            g.gave_up = Some(format!("{why}; rolling back failed: {e}"));
            return;
        }
        let n = g.counters.rollbacks;
        if g.cfg.max_rollbacks > 0 && n >= g.cfg.max_rollbacks {
            g.gave_up = Some(format!(
                "training diverged: {n} rollbacks (learner.guard.max_rollbacks = {}), the last after {why}; lower the learning rate",
                g.cfg.max_rollbacks
            ));
        }
        g.event(format!(
            "learner: {why}: rolled back to the last good weights (rollback {n}, version {})",
            self.progress.version
        ));
    }

    /// Test hook: overwrites every weight (online and target, not the optimizer) with `value`,
    /// as a diverged update would.
    #[cfg(test)]
    pub(crate) fn poison_weights(&mut self, value: f32) {
        let mut w = StateWriter::default();
        self.algo.save(&mut w);
        for (name, _, values) in &mut w.tensors {
            if !name.starts_with("optim/") {
                values.fill(value);
            }
        }
        let mut data = self.state_data(w);
        data.meta.progress = self.progress();
        let reader = StateReader {
            data: &data,
            path: Path::new("(test)"),
        };
        self.algo.restore(&reader).expect("same layout");
    }

    /// The guard's counters (skipped updates, rollbacks, refused exports).
    pub fn guard_counters(&self) -> GuardCounters {
        self.guard.counters
    }

    /// `Some(reason)` once the guard gave up (`learner.guard.max_rollbacks` rollbacks): no
    /// further update is applied, and the process should stop with this error.
    pub fn diverged(&self) -> Option<&str> {
        self.guard.gave_up.as_deref()
    }

    /// The latest guard event not yet reported (a stderr line) and how many events happened
    /// since the last call, taken.
    pub fn take_guard_event(&mut self) -> Option<(String, u64)> {
        self.guard.pending_event.take()
    }

    /// The configuration.
    pub fn config(&self) -> &LearnerConfig {
        &self.cfg
    }

    /// Sets the matmul precision (`Fp32` or `Bf16Mixed`; `Auto` is resolved by the learner
    /// process with [`crate::precision::choose`], and means fp32 here). A fresh or resumed
    /// learner starts in fp32.
    pub fn set_precision(&mut self, p: navfleet_core::config::Precision) {
        self.algo.set_precision(p);
    }

    /// The matmul precision the learner computes in.
    pub fn precision(&self) -> navfleet_core::config::Precision {
        self.algo.policy_net().precision()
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
        if let Some(q) = self.algo.segment_queue() {
            // Segments were cut on the producers' side: only finished ones move here.
            let n = self.ingest.take_segments(q);
            self.progress.env_steps += n as u64;
            return n;
        }
        self.ingest.swap(&mut self.spare);
        let n = self.spare.len();
        let version = self.progress.version;
        for i in 0..n {
            let t = self.spare.get(i);
            // Records were validated at push; re-check cheaply in debug builds only.
            debug_assert!(validate(&t, &self.ingest.bounds()).is_ok());
            self.reward_abs_max = self.reward_abs_max.max(t.reward.abs());
            self.algo.ingest(&t, version, &mut self.window.lag);
        }
        self.progress.env_steps += n as u64;
        self.spare.clear();
        n
    }

    /// Number of updates the algorithm's schedule allows now (none once the guard gave up).
    pub fn updates_due(&self) -> u64 {
        if self.guard.gave_up.is_some() {
            return 0;
        }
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

    /// Performs one update if data allows, ignoring the schedule (benchmarks, tests). A
    /// skipped update (the loss failed the guard) is returned with `skipped` set and does not
    /// count as an update; `skips_before_rollback` of them in a row roll back to the last good
    /// snapshot.
    pub fn update_now(&mut self) -> Option<UpdateSummary> {
        if self.guard.gave_up.is_some() {
            return None;
        }
        // A snapshot candidate is the state *before* an update whose loss passes the guard: a
        // passing loss shows the network computes sane values in that state.
        let candidate = (self.guard.applied_since_snapshot
            >= self.guard.cfg.snapshot_every_updates)
            .then(|| self.snapshot_data());
        let max_loss = self.guard.cfg.max_loss;
        let s = self
            .algo
            .update(&self.progress, &mut self.window.lag, max_loss)?;
        if let Some(reason) = s.skipped {
            self.skipped(reason, s.loss);
            return Some(s);
        }
        let g = &mut self.guard;
        g.counters.skips_in_a_row = 0;
        g.applied_since_snapshot += 1;
        if let Some(c) = candidate {
            if check_state(&c, g.cfg.max_abs_weight as f32).is_ok() {
                g.snapshot = Some(c);
                g.applied_since_snapshot = 1;
            }
        }
        self.window.n += 1;
        self.window.loss += s.loss;
        self.window.grad_norm += s.grad_norm;
        self.progress.updates += 1;
        self.progress.version += 1;
        self.progress.samples_trained += s.samples;
        Some(s)
    }

    fn skipped(&mut self, reason: SkipReason, loss: f64) {
        let g = &mut self.guard;
        match reason {
            SkipReason::NonFinite => g.counters.skipped_nonfinite += 1,
            SkipReason::Exploding => g.counters.skipped_exploding += 1,
        }
        g.counters.skips_in_a_row += 1;
        let why = format!(
            "{} skipped updates in a row ({reason} {loss:e}, learner.guard.max_loss = {:e})",
            g.counters.skips_in_a_row, g.cfg.max_loss
        );
        if g.counters.skips_in_a_row >= g.cfg.skips_before_rollback {
            self.rollback(why);
        } else {
            g.event(format!("learner: update skipped: {why}"));
        }
    }

    /// The most env steps the learner wants received right now (the pacing level), with
    /// `slack` for batches in flight. `received` and the level count this incarnation's
    /// transitions (what the ingest thread counts); the schedule behind them counts the run's
    /// (a resumed learner's checkpoint adds its env steps). Without that conversion a learner
    /// resumed at env step E would let the actors run E env steps ahead of its updates: a
    /// burst of data trained at a far lower replay ratio than configured, and with env-step
    /// target syncs, a target that follows the online network update after update.
    pub fn env_steps_wanted(&self, received: u64, slack: u64) -> u64 {
        let offset = self.env_steps_at_start;
        match self
            .algo
            .env_steps_wanted(&self.progress, received.saturating_add(offset), slack)
        {
            u64::MAX => u64::MAX,
            level => level.saturating_sub(offset),
        }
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

    /// Copies the current weights into `out` and returns what to publish with them. Weights
    /// that fail the guard (non-finite, or above `learner.guard.max_abs_weight`) are never
    /// exported: the learner rolls back to the last good snapshot and exports that (counted in
    /// [`GuardCounters::refused_exports`]); the error means even the snapshot failed, and `out`
    /// must not be published.
    pub fn export_weights(&mut self, out: &mut Vec<f32>) -> Result<ExportedWeights, LearnerError> {
        self.net().export_into(out);
        let limit = self.guard.cfg.max_abs_weight as f32;
        if let Err(bad) = check_weights(out, limit) {
            self.guard.counters.refused_exports += 1;
            self.rollback(format!(
                "weights of version {} not published ({bad})",
                self.progress.version
            ));
            self.net().export_into(out);
            if let Err(bad) = check_weights(out, limit) {
                return Err(LearnerError::NoGoodWeights(format!(
                    "after a rollback, {bad}"
                )));
            }
        }
        self.last_publish_version = Some(self.progress.version);
        Ok(ExportedWeights {
            version: self.progress.version,
            layout_hash: self.layout.layout_hash(),
            epsilon: self.epsilon() as f32,
            n_params: out.len(),
        })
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
            rejected_invalid: ic.refused.total(),
            rejected_by_reason: ic.refused.by_name(),
            skipped_updates: self.guard.counters.skipped(),
            skipped_nonfinite: self.guard.counters.skipped_nonfinite,
            skipped_exploding: self.guard.counters.skipped_exploding,
            rollbacks: self.guard.counters.rollbacks,
            refused_exports: self.guard.counters.refused_exports,
            ..Default::default()
        };
        self.algo.take_metrics(&p, &mut r);
        r.value_bound = self.value_bound();
        if let (Some(v), Some(b)) = (r.mean_q.or(r.mean_value), r.value_bound) {
            r.value_ratio = Some(v / b);
            if v.abs() > b {
                r.learning_flags |= navfleet_protocol::learning::VALUE_ABOVE_BOUND;
            }
        }
        self.window = Window::new(&p);
        r
    }

    /// `max |r| / (1 - gamma)` over the rewards drained so far: no return, discounted with the
    /// algorithm's gamma, can exceed it in magnitude, so no correct value estimate can either
    /// (`None` before the first non-zero reward, for A2C and PPO, whose segments are cut before the
    /// learner sees single rewards, and for gamma = 1).
    pub fn value_bound(&self) -> Option<f64> {
        let gamma = match self.cfg.algo {
            Algo::Dqn => self.cfg.dqn.gamma,
            Algo::A2c | Algo::Ppo => return None,
        };
        (self.reward_abs_max > 0.0 && gamma < 1.0)
            .then(|| self.reward_abs_max as f64 / (1.0 - gamma))
    }

    fn checkpoint_data(&self) -> CheckpointData {
        let mut w = StateWriter {
            include_replay: self.cfg.checkpoint.include_replay,
            ..Default::default()
        };
        self.algo.save(&mut w);
        self.state_data(w)
    }

    fn state_data(&self, w: StateWriter) -> CheckpointData {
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
    /// A state that fails the guard (weights non-finite or above `max_abs_weight`, optimizer
    /// moments non-finite) is never written: the learner rolls back to the last good snapshot
    /// and writes that.
    pub fn save_checkpoint(&mut self, dir: &Path) -> Result<PathBuf, LearnerError> {
        let data = self.checkpoint_snapshot()?;
        Ok(write_checkpoint(dir, &data, self.cfg.checkpoint.keep_last)?)
    }

    /// The state [`Learner::save_checkpoint`] writes, checked by the guard the same way, for a
    /// caller that writes it elsewhere (the learner process writes on a helper thread with
    /// [`write_checkpoint`] and `checkpoint.keep_last`, so the update loop does not wait for the
    /// disk).
    pub fn checkpoint_snapshot(&mut self) -> Result<CheckpointData, LearnerError> {
        self.drain();
        let limit = self.guard.cfg.max_abs_weight as f32;
        let mut data = self.checkpoint_data();
        if let Err((name, bad)) = check_state(&data, limit) {
            self.guard.counters.refused_exports += 1;
            self.rollback(format!(
                "checkpoint not written as is (tensor {name}: {bad})"
            ));
            data = self.checkpoint_data();
            if let Err((name, bad)) = check_state(&data, limit) {
                return Err(LearnerError::NoGoodWeights(format!(
                    "after a rollback, tensor {name}: {bad}"
                )));
            }
        }
        Ok(data)
    }

    /// The kept checkpoint of `weights` (the flat weights of an evaluated policy, version
    /// `version` after `env_steps` env steps): the policy network only, with this learner's
    /// layout and config, in the checkpoint format every reader of weights opens. Weights that
    /// fail the guard's check are refused.
    pub fn policy_checkpoint_data(
        &self,
        weights: &[f32],
        version: u64,
        env_steps: u64,
    ) -> Result<CheckpointData, LearnerError> {
        if weights.len() != self.layout.n_params() {
            return Err(NetError::ParamCount {
                expected: self.layout.n_params(),
                found: weights.len(),
            }
            .into());
        }
        let tensors = self
            .layout
            .tensors()
            .into_iter()
            .map(|t| {
                (
                    t.name.clone(),
                    t.shape.clone(),
                    weights[t.offset..t.offset + t.len].to_vec(),
                )
            })
            .collect();
        let mut data = self.state_data(StateWriter {
            tensors,
            ..Default::default()
        });
        data.meta.progress.version = version;
        data.meta.progress.env_steps = env_steps;
        self.usable(&data, &format!("kept weights of version {version}"))?;
        Ok(data)
    }

    /// Checks `data` against the weights guard (`learner.guard.max_abs_weight`, finiteness);
    /// the error names `what` and the first offending tensor.
    fn usable(&self, data: &CheckpointData, what: &str) -> Result<(), LearnerError> {
        let limit = self.guard.cfg.max_abs_weight;
        check_state(data, limit as f32).map_err(|(name, bad)| LearnerError::UnusableWeights {
            what: format!("{what}, tensor {name}"),
            bad,
            limit,
        })
    }

    /// `checkpoint.keep_last` of the configuration.
    pub fn checkpoint_keep_last(&self) -> usize {
        self.cfg.checkpoint.keep_last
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
        l.env_steps_at_start = l.progress.env_steps;
        l.window = Window::new(&l.progress);
        l.take_initial_snapshot(&format!("checkpoint {}", path.display()))?;
        Ok(l)
    }
}
