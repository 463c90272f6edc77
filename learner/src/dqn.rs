//! DQN (Mnih et al. 2015) as 001 §2.4 trained it (SB3 DQN, Table 3 hyperparameters), with
//! Double DQN, n-step returns and dueling heads as options.
//!
//! One update, in the paper's order: sample a minibatch from replay; target
//! `y = R + discount * max_a' Q_target(s', a')` (Double DQN: `Q_target(s', argmax_a' Q(s', a'))`),
//! where `R` is the (n-step) discounted reward and `discount = gamma^n` or 0 at a terminal;
//! Huber loss between `Q(s, a)` and `y` (SB3's `smooth_l1_loss`); backprop; clip the global
//! gradient norm; Adam step. The target network is hard-copied every `target_update_interval`
//! env steps (SB3 semantics) or updates.

use navfleet_core::config::{DqnConfig, IntervalUnit};
use navfleet_core::policy::NetworkLayout;
use tch::{Kind, Reduction, Tensor};

use crate::adam::{clip_grad_norm, FlatAdam};
use crate::net::{NetError, TchNet};
use crate::replay::{Batch, ReplayBuffer};
use crate::returns::NStepAssembler;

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
    pub(crate) nstep: NStepAssembler,
    batch: Batch,
    /// Env steps (or updates) at the last target sync.
    pub(crate) last_target_sync: u64,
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
        let mut target = TchNet::from_flat(layout, &online.export())?;
        target.copy_weights_from(&online);
        Ok(Self {
            cfg: cfg.clone(),
            adam: FlatAdam::new(online.n_params(), cfg.lr, cfg.adam_eps),
            replay: ReplayBuffer::new(cfg.replay_capacity, layout.obs_dim, replay_seed),
            nstep: NStepAssembler::new(cfg.n_step, cfg.gamma),
            batch: Batch::new(cfg.batch_size, layout.obs_dim),
            online,
            target,
            last_target_sync: 0,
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

    /// One gradient update on a fresh minibatch; the caller ensures replay is non-empty.
    /// Returns the stats and the behaviour versions of the batch (borrowed).
    pub fn update(&mut self) -> (DqnStats, &[u64]) {
        self.replay.sample_into(&mut self.batch);
        let b = &self.batch;
        let (loss, q_sa) = self.loss(&b.obs, &b.action, &b.reward, &b.discount, &b.next_obs);
        self.online.params_mut().zero_grad();
        loss.backward();
        let mut grad = self.online.params().grad();
        let grad_norm = clip_grad_norm(&mut grad, self.cfg.max_grad_norm);
        self.adam.step(self.online.params_mut(), &grad);
        let stats = DqnStats {
            loss: loss.double_value(&[]),
            mean_q: q_sa.detach().mean(Kind::Float).double_value(&[]),
            grad_norm,
        };
        (stats, &self.batch.versions)
    }

    /// Hard-copies the online weights into the target network if the interval has passed;
    /// `env_steps` and `updates` are the learner's counters. Returns true if it synced.
    pub fn maybe_sync_target(&mut self, env_steps: u64, updates: u64) -> bool {
        let now = match self.cfg.target_update_unit {
            IntervalUnit::EnvSteps => env_steps,
            IntervalUnit::Updates => updates,
        };
        if now >= self.last_target_sync + self.cfg.target_update_interval {
            self.target.copy_weights_from(&self.online);
            self.last_target_sync = now;
            true
        } else {
            false
        }
    }
}
