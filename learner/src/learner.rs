//! The learner facade the learner process drives: build from config, ingest, update, publish
//! weights (+ layout + epsilon), checkpoint and resume, metrics.
//!
//! Typical loop (single update thread; IPC threads only call [`IngestHandle::push`]):
//! ```text
//! let mut l = Learner::new(cfg, obs_dim, n_actions)?;        // or Learner::resume(..)
//! let h = l.ingest_handle();                                  // give to the ingest thread
//! loop {
//!     l.step()?;                                              // drain staging + <= 1 update
//!     if l.publish_due() { let hdr = l.export_weights(&mut buf); /* send hdr + buf */ }
//!     if metrics.due() { metrics.write(&l.metrics())?; }
//!     if ckpt_timer_due { l.save_checkpoint(&dir)?; }
//! }
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use navfleet_core::config::{Algo, ConfigError, LearnerConfig, ReplayRatio};
use navfleet_core::policy::NetworkLayout;
use thiserror::Error;

use crate::a2c::{A2c, A2cStats};
use crate::checkpoint::{
    read_checkpoint, write_checkpoint, CheckpointData, CheckpointError, CheckpointMeta, Counters,
    CHECKPOINT_FORMAT,
};
use crate::dqn::{Dqn, DqnStats};
use crate::ingest::{validate, IngestError, IngestHandle, Staged, TransitionRef};
use crate::metrics::{MetricsRecord, Window};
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

/// Header published with every weight vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightsHeader {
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

/// What one [`Learner::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UpdateStats {
    /// A DQN update.
    Dqn(DqnStats),
    /// An A2C update.
    A2c(A2cStats),
}

#[derive(Debug)]
enum State {
    Dqn(Box<Dqn>),
    A2c(Box<A2c>),
}

/// The learner.
#[derive(Debug)]
pub struct Learner {
    cfg: LearnerConfig,
    layout: NetworkLayout,
    state: State,
    ingest: IngestHandle,
    spare: Staged,
    c: Counters,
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
        let init_seed =
            navfleet_core::seed::derive_seed(cfg.seed, navfleet_core::seed::stream::INIT);
        let replay_seed =
            navfleet_core::seed::derive_seed(cfg.seed, navfleet_core::seed::stream::REPLAY);
        let state = match cfg.algo {
            Algo::Dqn => State::Dqn(Box::new(Dqn::new(
                &cfg.dqn,
                &layout,
                init_seed,
                replay_seed,
            )?)),
            Algo::A2c => State::A2c(Box::new(A2c::new(&cfg.a2c, &layout, init_seed)?)),
        };
        Ok(Self {
            ingest: IngestHandle::new(obs_dim, n_actions, cfg.max_staged),
            spare: Staged::new(obs_dim),
            layout,
            state,
            c: Counters::default(),
            last_publish_version: None,
            window: Window::new(0, 0),
            started: Instant::now(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LearnerConfig {
        &self.cfg
    }

    /// The network layout (send it to actors once; its hash is in every [`WeightsHeader`]).
    pub fn layout(&self) -> &NetworkLayout {
        &self.layout
    }

    /// Counters (updates, version, env steps, optimizer step, replay RNG state, ...): exactly
    /// what a checkpoint stores.
    pub fn counters(&self) -> Counters {
        let mut c = self.c;
        match &self.state {
            State::Dqn(d) => {
                c.adam_step = d.adam.steps();
                c.last_target_sync = d.last_target_sync;
                c.replay_rng = d.replay.rng_state();
            }
            State::A2c(a) => c.adam_step = a.adam.steps(),
        }
        c
    }

    /// A handle for ingest threads (clone freely).
    pub fn ingest_handle(&self) -> IngestHandle {
        self.ingest.clone()
    }

    /// Stages one transition from the update thread itself (same path as the handle).
    pub fn ingest(&self, t: &TransitionRef<'_>) -> Result<(), IngestError> {
        self.ingest.push(t)
    }

    /// The network being trained (DQN: online network).
    pub fn net(&self) -> &TchNet {
        match &self.state {
            State::Dqn(d) => d.online(),
            State::A2c(a) => a.net(),
        }
    }

    /// DQN state, if DQN.
    pub fn dqn(&self) -> Option<&Dqn> {
        match &self.state {
            State::Dqn(d) => Some(d),
            State::A2c(_) => None,
        }
    }

    /// Moves all staged transitions into replay (DQN, via the n-step assembler) or into
    /// segments (A2C). Returns how many were drained. Called by [`Self::step`].
    pub fn drain(&mut self) -> usize {
        self.ingest.swap(&mut self.spare);
        let n = self.spare.len();
        let version = self.c.version;
        let (obs_dim, n_actions) = (self.layout.obs_dim, self.layout.n_actions);
        for i in 0..n {
            let t = self.spare.get(i);
            // Records were validated at push; re-check cheaply in debug builds only.
            debug_assert!(validate(&t, obs_dim, n_actions).is_ok());
            match &mut self.state {
                State::Dqn(d) => {
                    // DQN lag is measured at arrival: replay age is intended, acting staleness
                    // is what the metric is for.
                    self.window.lag(version.saturating_sub(t.policy_version));
                    let Dqn {
                        nstep, replay, cfg, ..
                    } = &mut **d;
                    if cfg.n_step == 1 {
                        // Fast path (001's setting): no per-transition allocation; terminal
                        // transitions do not bootstrap, truncated ones do.
                        let disc = if t.terminated { 0.0 } else { cfg.gamma as f32 };
                        replay.push(
                            t.obs,
                            t.action,
                            t.reward,
                            disc,
                            t.next_obs,
                            t.policy_version,
                        );
                        continue;
                    }
                    nstep.push(&t, |x| {
                        replay.push(
                            &x.obs,
                            x.action,
                            x.reward,
                            x.discount,
                            &x.next_obs,
                            x.version,
                        )
                    });
                }
                State::A2c(a) => a.segments.push(&t),
            }
        }
        self.c.env_steps += n as u64;
        self.spare.clear();
        n
    }

    /// Number of updates the replay ratio allows now (DQN), or ready batches (A2C).
    pub fn updates_due(&self) -> u64 {
        match &self.state {
            State::Dqn(d) => {
                let cfg = &self.cfg.dqn;
                if self.c.env_steps < cfg.learning_starts
                    || d.replay.len() < cfg.batch_size.min(d.replay.capacity())
                    || d.replay.is_empty()
                {
                    return 0;
                }
                match cfg.replay_ratio {
                    ReplayRatio::Max(_) => u64::MAX,
                    ReplayRatio::Ratio(r) => {
                        let allowed =
                            ((self.c.env_steps - cfg.learning_starts) as f64 * r).floor() as u64;
                        allowed.saturating_sub(self.c.updates)
                    }
                }
            }
            State::A2c(a) => (a.segments.ready() / self.cfg.a2c.batch_segments) as u64,
        }
    }

    /// Drains staging, then performs at most one update if one is due. Never blocks on ingest.
    pub fn step(&mut self) -> Option<UpdateStats> {
        self.drain();
        if self.updates_due() == 0 {
            return None;
        }
        self.update_now()
    }

    /// Performs one update if data allows, ignoring the replay ratio (benchmarks, tests).
    pub fn update_now(&mut self) -> Option<UpdateStats> {
        let version = self.c.version;
        let (stats, trained) = match &mut self.state {
            State::Dqn(d) => {
                if d.replay.is_empty() {
                    return None;
                }
                let (s, _) = d.update();
                self.window.q_or_v += s.mean_q;
                self.window.loss += s.loss;
                self.window.grad_norm += s.grad_norm;
                (UpdateStats::Dqn(s), self.cfg.dqn.batch_size as u64)
            }
            State::A2c(a) => {
                let (s, versions) = a.update()?;
                for &v in versions {
                    self.window.lag(version.saturating_sub(v));
                }
                let w = &mut self.window;
                w.loss += s.loss;
                w.q_or_v += s.mean_value;
                w.policy_loss += s.policy_loss;
                w.value_loss += s.value_loss;
                w.entropy += s.entropy;
                w.rho += s.mean_rho;
                w.grad_norm += s.grad_norm;
                (
                    UpdateStats::A2c(s),
                    (self.cfg.a2c.n_steps * self.cfg.a2c.batch_segments) as u64,
                )
            }
        };
        self.window.n += 1;
        self.c.updates += 1;
        self.c.version += 1;
        self.c.samples_trained += trained;
        if let State::Dqn(d) = &mut self.state {
            if d.maybe_sync_target(self.c.env_steps, self.c.updates) {
                self.c.target_syncs += 1;
            }
        }
        Some(stats)
    }

    /// Scheduled epsilon (DQN; 0 for A2C) for the env steps received so far.
    pub fn epsilon(&self) -> f64 {
        match self.cfg.algo {
            Algo::Dqn => self.cfg.dqn.epsilon.scheduled(self.c.env_steps),
            Algo::A2c => 0.0,
        }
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
            Some(v) => self.c.version >= v + self.cfg.publish_every_updates,
        }
    }

    /// Copies the current weights into `out` and returns the header to publish with them.
    pub fn export_weights(&mut self, out: &mut Vec<f32>) -> WeightsHeader {
        self.net().export_into(out);
        self.last_publish_version = Some(self.c.version);
        WeightsHeader {
            version: self.c.version,
            layout_hash: self.layout.layout_hash(),
            epsilon: self.epsilon() as f32,
            n_params: out.len(),
        }
    }

    /// Ends the metrics window and returns its record.
    pub fn metrics(&mut self) -> MetricsRecord {
        let w = &self.window;
        let dt = w.start.elapsed().as_secs_f64().max(1e-9);
        let n = w.n as f64;
        let mean = |s: f64| if w.n > 0 { Some(s / n) } else { None };
        let du = self.c.updates - w.updates_at_start;
        let batch = match self.cfg.algo {
            Algo::Dqn => self.cfg.dqn.batch_size,
            Algo::A2c => self.cfg.a2c.n_steps * self.cfg.a2c.batch_segments,
        } as f64;
        let ic = self.ingest.counters();
        let mut r = MetricsRecord {
            time_s: self.started.elapsed().as_secs_f64(),
            algo: match self.cfg.algo {
                Algo::Dqn => "dqn",
                Algo::A2c => "a2c",
            },
            version: self.c.version,
            updates: self.c.updates,
            env_steps: self.c.env_steps,
            updates_per_s: du as f64 / dt,
            samples_per_s: (self.c.env_steps - w.env_steps_at_start) as f64 / dt,
            trained_samples_per_s: du as f64 * batch / dt,
            loss: mean(w.loss),
            grad_norm: mean(w.grad_norm),
            policy_lag_min: (w.lag_n > 0).then_some(w.lag_min),
            policy_lag_mean: (w.lag_n > 0).then(|| w.lag_sum / w.lag_n as f64),
            policy_lag_max: (w.lag_n > 0).then_some(w.lag_max),
            target_syncs: self.c.target_syncs,
            staged: self.ingest.staged() as u64,
            dropped_full: ic.dropped_full,
            rejected_invalid: ic.rejected_invalid,
            ..Default::default()
        };
        match &self.state {
            State::Dqn(d) => {
                r.mean_q = mean(w.q_or_v);
                r.replay_size = Some(d.replay.len() as u64);
                r.epsilon = Some(self.epsilon());
                r.seq_gaps = d.nstep.gaps;
            }
            State::A2c(a) => {
                r.mean_value = mean(w.q_or_v);
                r.policy_loss = mean(w.policy_loss);
                r.value_loss = mean(w.value_loss);
                r.entropy = mean(w.entropy);
                r.mean_rho = mean(w.rho);
                r.segments_ready = Some(a.segments.ready() as u64);
                r.seq_gaps = a.segments.cut;
                r.segments_dropped = a.segments.dropped;
            }
        }
        self.window = Window::new(self.c.updates, self.c.env_steps);
        r
    }

    fn checkpoint_data(&self) -> CheckpointData {
        let c = self.counters();
        let mut tensors: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
        let specs = self.layout.tensors();
        let push_net = |tensors: &mut Vec<_>, net: &TchNet, prefix: &str| {
            let flat = net.export();
            for t in &specs {
                tensors.push((
                    format!("{prefix}{}", t.name),
                    t.shape.clone(),
                    flat[t.offset..t.offset + t.len].to_vec(),
                ));
            }
        };
        let (adam, replay) = match &self.state {
            State::Dqn(d) => {
                push_net(&mut tensors, d.online(), "");
                push_net(&mut tensors, d.target(), "target/");
                let r = self.cfg.checkpoint.include_replay.then(|| d.replay.clone());
                (&d.adam, r)
            }
            State::A2c(a) => {
                push_net(&mut tensors, a.net(), "");
                (&a.adam, None)
            }
        };
        let (m, v) = adam.moments();
        let n = m.numel();
        tensors.push(("optim/adam_m".into(), vec![n], crate::net::to_vec_f32(m)));
        tensors.push(("optim/adam_v".into(), vec![n], crate::net::to_vec_f32(v)));
        CheckpointData {
            meta: CheckpointMeta {
                format: CHECKPOINT_FORMAT,
                layout: self.layout.clone(),
                layout_hash: self.layout.layout_hash(),
                counters: c,
                config: self.cfg.clone(),
            },
            tensors,
            replay,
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
        let mpath = path.join("model.safetensors");
        let mismatch = |reason: String| CheckpointError::Mismatch {
            path: mpath.clone(),
            reason,
        };
        if data.meta.layout != l.layout {
            return Err(mismatch(format!(
                "layout hash {:#018x}, configured network has {:#018x}",
                data.meta.layout_hash,
                l.layout.layout_hash()
            ))
            .into());
        }
        let specs = l.layout.tensors();
        let gather = |prefix: &str| -> Result<Vec<f32>, CheckpointError> {
            let mut flat = Vec::with_capacity(l.layout.n_params());
            for t in &specs {
                let name = format!("{prefix}{}", t.name);
                let v = data
                    .tensor(&name)
                    .ok_or_else(|| mismatch(format!("tensor {name} missing")))?;
                if v.len() != t.len {
                    return Err(mismatch(format!(
                        "tensor {name} has {} values, needs {}",
                        v.len(),
                        t.len
                    )));
                }
                flat.extend_from_slice(v);
            }
            Ok(flat)
        };
        let online = gather("")?;
        let n = online.len();
        let moment = |name: &str| -> Result<tch::Tensor, CheckpointError> {
            let v = data
                .tensor(name)
                .ok_or_else(|| mismatch(format!("tensor {name} missing")))?;
            if v.len() != n {
                return Err(mismatch(format!(
                    "tensor {name} has {} values, needs {n}",
                    v.len()
                )));
            }
            Ok(tch::Tensor::from_slice(v))
        };
        let (m, v) = (moment("optim/adam_m")?, moment("optim/adam_v")?);
        let c = data.meta.counters;
        let adam = match &mut l.state {
            State::Dqn(d) => {
                d.online
                    .load_flat(&online)
                    .map_err(|e| mismatch(e.to_string()))?;
                let target = gather("target/")?;
                d.target
                    .load_flat(&target)
                    .map_err(|e| mismatch(e.to_string()))?;
                d.last_target_sync = c.last_target_sync;
                if let Some(r) = data.replay {
                    if r.obs_dim() != obs_dim || r.capacity() != l.cfg.dqn.replay_capacity {
                        return Err(mismatch(format!(
                            "replay has obs_dim {} capacity {}, config needs {obs_dim} / {}",
                            r.obs_dim(),
                            r.capacity(),
                            l.cfg.dqn.replay_capacity
                        ))
                        .into());
                    }
                    d.replay = r;
                }
                d.replay.set_rng_state(c.replay_rng);
                &mut d.adam
            }
            State::A2c(a) => {
                a.net
                    .load_flat(&online)
                    .map_err(|e| mismatch(e.to_string()))?;
                &mut a.adam
            }
        };
        adam.restore(&m, &v, c.adam_step).map_err(mismatch)?;
        l.c = c;
        l.window = Window::new(c.updates, c.env_steps);
        Ok(l)
    }
}
