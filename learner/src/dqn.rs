//! DQN (Mnih et al. 2015) as the LiDAR-spec study trained it (Stable-Baselines3's DQN with the
//! study's Table 3 hyperparameters), with Double DQN, n-step returns and dueling heads as
//! options. The whole loop is here, in the order it runs:
//!
//! 1. **Settings**: [`DqnConfig`] (defined in `navfleet-core` so the launcher validates a run
//!    without libtorch; every field is documented there with its unit and default: Table 3's
//!    lr 3e-4, gamma 0.995, batch 256, target update 512, replay ratio 0.25, a 10,000-step
//!    warm-up). The exploration schedule is `DqnConfig::epsilon`.
//! 2. **Ingest**: each transition goes through the n-step assembler ([`NStepAssembler`], at the
//!    bottom of this file) into the replay buffer; 1-step (the study's setting) passes straight
//!    through without a copy.
//! 3. **Schedule**: no update before `learning_starts` env steps and a full batch; then at most
//!    `replay_ratio` updates per env step received after the warm-up ([`Dqn::updates_due`]).
//! 4. **Update** ([`Dqn::update`]): sample a minibatch; target
//!    `y = R + discount * max_a' Q_target(s', a')` (Double DQN:
//!    `Q_target(s', argmax_a' Q(s', a'))`) where `R` is the (n-step) discounted reward and
//!    `discount = gamma^n`, or 0 at a terminal; Huber loss between `Q(s, a)` and `y` (SB3's
//!    `smooth_l1_loss`); a non-finite or exploding loss skips the update (`guard.rs`); backprop;
//!    clip the global gradient norm; Adam step.
//! 5. **Target sync**: the target network is hard-copied every `target_update_interval` env
//!    steps (SB3 semantics) or updates.
//! 6. **Pacing**: the actors are asked for just enough env steps for the next update at the
//!    replay ratio, so two shared cores go to updates instead of data nobody trains on.

use std::collections::{HashMap, VecDeque};

pub use navfleet_core::config::DqnConfig;
use navfleet_core::config::{IntervalUnit, ReplayRatio};
use navfleet_core::policy::NetworkLayout;
use tch::{Kind, Reduction, Tensor};

use crate::adam::{clip_grad_norm, FlatAdam};
use crate::algo::{
    Algorithm, LagWindow, StateReader, StateWriter, TrainingProgress, UpdateSummary,
};
use crate::checkpoint::CheckpointError;
use crate::guard::{check_loss, SkipReason};
use crate::ingest::TransitionRef;
use crate::metrics::MetricsRecord;
use crate::net::{NetError, TchNet};
use crate::replay::{Batch, ReplayBuffer};

/// Per-update statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DqnStats {
    /// Huber loss.
    pub loss: f64,
    /// Mean Q(s, a) over the batch.
    pub mean_q: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
}

/// DQN state: online and target networks, optimizer, replay, n-step assembler.
#[derive(Debug)]
pub struct Dqn {
    pub(crate) cfg: DqnConfig,
    pub(crate) online: TchNet,
    pub(crate) target: TchNet,
    pub(crate) adam: FlatAdam,
    pub(crate) replay: ReplayBuffer,
    nstep: NStepAssembler,
    batch: Batch,
    /// Env steps (or updates) at the last target sync.
    last_target_sync: u64,
    target_syncs: u64,
    /// Sum of the batches' mean Q over the current metrics window, and its update count.
    window_q: (f64, u64),
}

impl Dqn {
    /// Builds networks (online initialised from `seed`, target a copy), optimizer and replay.
    pub fn new(
        cfg: &DqnConfig,
        layout: &NetworkLayout,
        seed: u64,
        replay_seed: u64,
    ) -> Result<Self, NetError> {
        let online = TchNet::new(layout, seed)?;
        let target = TchNet::from_flat(layout, &online.export())?;
        Ok(Self {
            cfg: cfg.clone(),
            adam: FlatAdam::new(online.n_params(), cfg.lr, cfg.adam_eps),
            replay: ReplayBuffer::new(cfg.replay_capacity, layout.obs_dim, replay_seed),
            nstep: NStepAssembler::new(cfg.n_step, cfg.gamma),
            batch: Batch::new(cfg.batch_size, layout.obs_dim),
            online,
            target,
            last_target_sync: 0,
            target_syncs: 0,
            window_q: (0.0, 0),
        })
    }

    /// Online network.
    pub fn online(&self) -> &TchNet {
        &self.online
    }

    /// Target network.
    pub fn target(&self) -> &TchNet {
        &self.target
    }

    /// Replay buffer.
    pub fn replay(&self) -> &ReplayBuffer {
        &self.replay
    }

    /// The loss on given batch tensors (exposed for the hand-computed test):
    /// returns `(loss, q_sa)`, loss with grad.
    pub fn loss(
        &self,
        obs: &Tensor,
        action: &Tensor,
        reward: &Tensor,
        discount: &Tensor,
        next_obs: &Tensor,
    ) -> (Tensor, Tensor) {
        let q_sa = self
            .online
            .forward(obs, &[])
            .primary
            .gather(1, action, false)
            .squeeze_dim(1);
        let y = tch::no_grad(|| {
            let q_next_t = self.target.forward(next_obs, &[]).primary;
            let next = if self.cfg.double_dqn {
                let a_star = self.online.forward(next_obs, &[]).primary.argmax(1, true);
                q_next_t.gather(1, &a_star, false).squeeze_dim(1)
            } else {
                q_next_t.amax(1, false)
            };
            reward + discount * next
        });
        let loss = q_sa.huber_loss(&y, Reduction::Mean, self.cfg.huber_delta);
        (loss, q_sa)
    }

    /// One gradient step on a fresh minibatch; the caller ensures replay is non-empty. A loss
    /// that fails the guard (`max_loss`, [`check_loss`]) skips the backward pass and the Adam
    /// step: the error carries the loss.
    fn gradient_step(&mut self, max_loss: f64) -> Result<DqnStats, (SkipReason, f64)> {
        // 1. A uniform minibatch from replay.
        self.replay.sample_into(&mut self.batch);
        let b = &self.batch;
        // 2. Huber loss between Q(s, a) and the (Double) DQN target.
        let (loss, q_sa) = self.loss(&b.obs, &b.action, &b.reward, &b.discount, &b.next_obs);
        // 3. The guard: a non-finite or exploding loss changes nothing (`guard.rs`).
        let loss_value = loss.double_value(&[]);
        check_loss(loss_value, max_loss).map_err(|r| (r, loss_value))?;
        // 4. Backprop, clip the global gradient norm, Adam step.
        self.online.params_mut().zero_grad();
        loss.backward();
        let mut grad = self.online.params().grad();
        let grad_norm = clip_grad_norm(&mut grad, self.cfg.max_grad_norm);
        self.adam.step(self.online.params_mut(), &grad);
        Ok(DqnStats {
            loss: loss_value,
            mean_q: q_sa.detach().mean(Kind::Float).double_value(&[]),
            grad_norm,
        })
    }

    /// Hard-copies the online weights into the target network if the interval has passed;
    /// `env_steps` and `updates` count this update. Returns true if it synced.
    pub(crate) fn maybe_sync_target(&mut self, env_steps: u64, updates: u64) -> bool {
        let now = match self.cfg.target_update_unit {
            IntervalUnit::EnvSteps => env_steps,
            IntervalUnit::Updates => updates,
        };
        if now >= self.last_target_sync + self.cfg.target_update_interval {
            if self.cfg.target_tau >= 1.0 {
                self.target.copy_weights_from(&self.online);
            } else {
                self.target.polyak_from(&self.online, self.cfg.target_tau);
            }
            self.last_target_sync = now;
            self.target_syncs += 1;
            true
        } else {
            false
        }
    }
}

impl Algorithm for Dqn {
    fn name(&self) -> &'static str {
        "dqn"
    }

    fn ingest(&mut self, t: &TransitionRef<'_>, learner_version: u64, lag: &mut LagWindow) {
        // Lag is measured at arrival: replay age is intended, acting staleness is what the
        // metric is for.
        lag.record(learner_version.saturating_sub(t.policy_version));
        let replay = &mut self.replay;
        self.nstep.push(t, |x| {
            replay.push(x.obs, x.action, x.reward, x.discount, x.next_obs, x.version)
        });
    }

    fn updates_due(&self, p: &TrainingProgress) -> u64 {
        let cfg = &self.cfg;
        // Warm-up: `learning_starts` env steps and at least one full batch in replay.
        if p.env_steps < cfg.learning_starts
            || self.replay.len() < cfg.batch_size.min(self.replay.capacity())
            || self.replay.is_empty()
        {
            return 0;
        }
        // Replay ratio: updates per env step received after the warm-up.
        match cfg.replay_ratio {
            ReplayRatio::Max(_) => u64::MAX,
            ReplayRatio::Ratio(r) => {
                let allowed = ((p.env_steps - cfg.learning_starts) as f64 * r).floor() as u64;
                allowed.saturating_sub(p.updates)
            }
        }
    }

    fn update(
        &mut self,
        p: &TrainingProgress,
        _lag: &mut LagWindow,
        max_loss: f64,
    ) -> Option<UpdateSummary> {
        if self.replay.is_empty() {
            return None;
        }
        // The learning-rate schedule is a function of the updates applied, so a resumed or
        // rolled-back learner continues it where its counters are.
        self.adam.lr = self.cfg.lr_at(p.updates);
        let s = match self.gradient_step(max_loss) {
            Ok(s) => s,
            Err((reason, loss)) => return Some(UpdateSummary::skipped(reason, loss)),
        };
        self.window_q.0 += s.mean_q;
        self.window_q.1 += 1;
        let target_synced = self.maybe_sync_target(p.env_steps, p.updates + 1);
        Some(UpdateSummary {
            loss: s.loss,
            grad_norm: s.grad_norm,
            samples: self.cfg.batch_size as u64,
            target_synced,
            skipped: None,
        })
    }

    fn env_steps_wanted(&self, p: &TrainingProgress, received: u64, slack: u64) -> u64 {
        // Enough env steps for the next update at the replay ratio, plus slack for batches in
        // flight; `max` has no limit. A learner with nothing to do is never left waiting.
        let by_ratio = match self.cfg.replay_ratio {
            ReplayRatio::Ratio(r) if r > 0.0 => {
                let start = self.cfg.learning_starts.max(self.cfg.batch_size as u64);
                start + ((p.updates + 1) as f64 / r).ceil() as u64 + slack
            }
            _ => u64::MAX,
        };
        if self.updates_due(p) == 0 {
            by_ratio.max(received + slack)
        } else {
            by_ratio
        }
    }

    fn policy_net(&self) -> &TchNet {
        &self.online
    }

    fn set_precision(&mut self, p: navfleet_core::config::Precision) {
        self.online.set_precision(p);
        self.target.set_precision(p);
    }

    fn epsilon(&self, p: &TrainingProgress) -> f64 {
        self.cfg.epsilon.scheduled(p.env_steps)
    }

    fn record_progress(&self, p: &mut TrainingProgress) {
        p.adam_step = self.adam.steps();
        p.last_target_sync = self.last_target_sync;
        p.target_syncs = self.target_syncs;
        p.replay_rng = self.replay.rng_state();
    }

    fn take_metrics(&mut self, p: &TrainingProgress, r: &mut MetricsRecord) {
        let (sum, n) = std::mem::take(&mut self.window_q);
        r.mean_q = (n > 0).then(|| sum / n as f64);
        r.epsilon = Some(self.epsilon(p));
        r.replay_size = Some(self.replay.len() as u64);
        r.seq_gaps = self.nstep.gaps;
    }

    fn buffered(&self) -> u64 {
        self.replay.len() as u64
    }

    fn save(&self, w: &mut StateWriter) {
        w.net("", &self.online);
        w.net("target/", &self.target);
        w.adam(&self.adam);
        w.replay(&self.replay);
    }

    fn restore(&mut self, r: &StateReader<'_>) -> Result<(), CheckpointError> {
        r.net("", &mut self.online)?;
        r.net("target/", &mut self.target)?;
        r.adam(&mut self.adam)?;
        let p = r.progress();
        self.last_target_sync = p.last_target_sync;
        self.target_syncs = p.target_syncs;
        if let Some(saved) = r.replay() {
            let obs_dim = self.online.layout().obs_dim;
            if saved.obs_dim() != obs_dim || saved.capacity() != self.cfg.replay_capacity {
                return Err(r.mismatch(format!(
                    "replay has obs_dim {} capacity {}, config needs {obs_dim} / {}",
                    saved.obs_dim(),
                    saved.capacity(),
                    self.cfg.replay_capacity
                )));
            }
            if let Err(reason) = saved.check_values(self.online.layout().n_actions) {
                return Err(r.mismatch(format!("replay contents: {reason}")));
            }
            self.replay = saved.clone();
        }
        self.replay.set_rng_state(p.replay_rng);
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// n-step assembly
// ---------------------------------------------------------------------------------------------

/// An n-step transition ready for replay (borrowed from the assembler or the arriving record).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NStepRef<'a> {
    /// Observation at t.
    pub obs: &'a [f32],
    /// Action at t.
    pub action: u32,
    /// sum_{k<h} gamma^k r_{t+k}.
    pub reward: f32,
    /// gamma^h, or 0 if the episode terminated within the horizon.
    pub discount: f32,
    /// Observation after h steps (the true successor).
    pub next_obs: &'a [f32],
    /// Behaviour version at t.
    pub version: u64,
}

#[derive(Debug, Default)]
struct Stream {
    last_seq: Option<u64>,
    /// (obs, action, reward, version) of steps not yet emitted, oldest first.
    pending: VecDeque<(Vec<f32>, u32, f32, u64)>,
    last_next_obs: Vec<f32>,
}

/// Turns per-(actor, env) streams of 1-step transitions into n-step transitions (Ape-X style).
///
/// Conventions: `terminated` means no bootstrap (collision, goal); `truncated` means the time
/// limit cut the episode, so the target bootstraps from the true final observation. A gap in a
/// stream's `seq` means lost transitions: pending entries are emitted with the shorter horizon
/// they have (a k-step return bootstrapped from the last received `next_obs` is still a correct
/// target), never stitched across the gap. With n = 1 every transition passes straight through.
#[derive(Debug)]
pub struct NStepAssembler {
    n: usize,
    gamma: f32,
    streams: HashMap<(u32, u32), Stream>,
    /// Sequence gaps seen (n > 1 only: a 1-step transition is complete on its own).
    pub gaps: u64,
}

impl NStepAssembler {
    /// Assembler for horizon `n >= 1`.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self {
            n: n.max(1),
            gamma: gamma as f32,
            streams: HashMap::new(),
            gaps: 0,
        }
    }

    /// The discounted return of the pending steps and gamma to the power of their count.
    fn pending_return(gamma: f32, s: &Stream) -> (f32, f32) {
        let mut ret = 0.0f32;
        let mut g = 1.0f32;
        for (_, _, r, _) in &s.pending {
            ret += g * r;
            g *= gamma;
        }
        (ret, g)
    }

    /// Emits the oldest pending step with the return of all pending steps, and drops it.
    fn emit_front(
        gamma: f32,
        s: &mut Stream,
        next_obs: &[f32],
        bootstrap: bool,
        out: &mut impl FnMut(NStepRef<'_>),
    ) {
        let (ret, g) = Self::pending_return(gamma, s);
        if let Some((obs, action, _, version)) = s.pending.pop_front() {
            out(NStepRef {
                obs: &obs,
                action,
                reward: ret,
                discount: if bootstrap { g } else { 0.0 },
                next_obs,
                version,
            });
        }
    }

    fn emit_all(
        gamma: f32,
        s: &mut Stream,
        next_obs: &[f32],
        bootstrap: bool,
        out: &mut impl FnMut(NStepRef<'_>),
    ) {
        while !s.pending.is_empty() {
            Self::emit_front(gamma, s, next_obs, bootstrap, out);
        }
    }

    /// Feeds one transition; calls `out` for every n-step transition it completes.
    pub fn push(&mut self, t: &TransitionRef<'_>, mut out: impl FnMut(NStepRef<'_>)) {
        let gamma = self.gamma;
        if self.n == 1 {
            // The LiDAR-spec study's setting: no state, no copy.
            out(NStepRef {
                obs: t.obs,
                action: t.action,
                reward: t.reward,
                discount: if t.terminated { 0.0 } else { gamma },
                next_obs: t.next_obs,
                version: t.policy_version,
            });
            return;
        }
        let s = self.streams.entry((t.actor_id, t.env_index)).or_default();
        if let Some(last) = s.last_seq {
            if t.seq != last.wrapping_add(1) && !s.pending.is_empty() {
                self.gaps += 1;
                let last_next = std::mem::take(&mut s.last_next_obs);
                Self::emit_all(gamma, s, &last_next, true, &mut out);
            }
        }
        s.last_seq = Some(t.seq);
        s.pending
            .push_back((t.obs.to_vec(), t.action, t.reward, t.policy_version));
        if t.terminated || t.truncated {
            Self::emit_all(gamma, s, t.next_obs, !t.terminated, &mut out);
        } else if s.pending.len() == self.n {
            Self::emit_front(gamma, s, t.next_obs, true, &mut out);
        }
        s.last_next_obs.clear();
        s.last_next_obs.extend_from_slice(t.next_obs);
    }
}
