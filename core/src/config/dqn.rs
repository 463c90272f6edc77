//! `[learner.dqn]`: the DQN settings and its epsilon-greedy exploration schedule.
//!
//! The LiDAR-spec study trained with Stable-Baselines3's DQN and lists its settings in Table 3;
//! where the table is silent the defaults are SB3's, and each one says so.

use serde::{Deserialize, Serialize};

use super::invalid::{count, ensure, non_negative, nonzero, positive, unit, InvalidValue};

/// Unit of the target-network update interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum IntervalUnit {
    /// Environment steps received by the learner. Default: the LiDAR-spec study used SB3, whose
    /// `target_update_interval` counts environment steps.
    #[default]
    EnvSteps,
    /// Gradient updates.
    Updates,
}

/// Marker for "as many updates as the CPU allows".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unlimited {
    /// Written `replay_ratio = "max"`.
    Max,
}

/// Gradient updates per received env step: a number, or `"max"`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ReplayRatio {
    /// At most this many updates per env step received after `learning_starts`.
    Ratio(f64),
    /// Update continuously.
    Max(Unlimited),
}

/// Linear epsilon schedule over received env steps, optionally spread per actor as in Ape-X.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EpsilonConfig {
    /// Initial epsilon, probability in [0, 1]. Default 1.0.
    pub start: f64,
    /// Final epsilon, probability in [0, 1]. Default 0.05.
    pub end: f64,
    /// Fraction of `total_env_steps` over which epsilon decays, in [0, 1]. Default 0.1.
    pub fraction: f64,
    /// Planned training length the fraction refers to, env steps. Default 180,000.
    pub total_env_steps: u64,
    /// Ape-X per-actor spread (dimensionless exponent): actor `i` of `N` uses
    /// `eps^(1 + alpha * i / (N - 1))` where `eps` is the scheduled value (Horgan et al. 2018
    /// used a constant eps = 0.4, alpha = 7: set start = end = 0.4). Default none (every actor
    /// uses the scheduled value).
    pub apex_alpha: Option<f64>,
}

impl Default for EpsilonConfig {
    fn default() -> Self {
        Self {
            // SB3's `exploration_initial_eps`, `exploration_final_eps` and
            // `exploration_fraction`: Table 3 gives no exploration settings, so the study ran
            // SB3's defaults.
            start: 1.0,
            end: 0.05,
            fraction: 0.1,
            // LiDAR-spec study §2.5: each specification was trained for 180,000 steps.
            total_env_steps: 180_000,
            // Off: the study ran one environment, so there is no per-actor spread to copy.
            apex_alpha: None,
        }
    }
}

impl EpsilonConfig {
    /// Scheduled epsilon after `env_steps` received env steps (linear, then constant).
    pub fn scheduled(&self, env_steps: u64) -> f64 {
        linear_epsilon(
            self.start,
            self.end,
            self.fraction * self.total_env_steps as f64,
            env_steps,
        )
    }

    /// Epsilon of actor `actor_index` out of `n_actors`, given the scheduled (published) value.
    pub fn for_actor(&self, scheduled: f64, actor_index: usize, n_actors: usize) -> f64 {
        match self.apex_alpha {
            Some(alpha) => apex_epsilon(scheduled, alpha, actor_index, n_actors),
            None => scheduled,
        }
    }
}

/// Linear decay from `start` to `end` over `decay_steps` steps, then `end`.
pub(crate) fn linear_epsilon(start: f64, end: f64, decay_steps: f64, steps: u64) -> f64 {
    if decay_steps <= 0.0 {
        return end;
    }
    let f = steps as f64 / decay_steps;
    if f >= 1.0 {
        end
    } else {
        start + f * (end - start)
    }
}

/// Ape-X: `eps^(1 + alpha * i / (n - 1))`; a single actor gets `eps`.
pub fn apex_epsilon(eps: f64, alpha: f64, i: usize, n: usize) -> f64 {
    if n <= 1 {
        return eps;
    }
    eps.powf(1.0 + alpha * i as f64 / (n - 1) as f64)
}

/// Largest `learner.dqn.batch_size`: 65,536 transitions is a gradient step of several seconds on
/// the 2-core machines; larger batches only make sense on hardware this does not target.
pub const MAX_BATCH_SIZE: u64 = 65_536;

/// Largest `learner.dqn.replay_capacity`: 2^31 transitions (the replay indexes its arrays with
/// `capacity * obs_dim`, which must stay far inside `usize`, and 2^31 transitions are already over
/// 100 GB at any obs_dim). The memory check at start is usually the tighter bound.
pub const MAX_REPLAY_CAPACITY: u64 = 1 << 31;

/// Largest `learner.dqn.n_step`: returns over more than 1000 steps are longer than any episode
/// the envs allow by default and the n-step window is kept per env.
pub const MAX_N_STEP: u64 = 1000;

/// Largest numeric `learner.dqn.replay_ratio`: 1000 updates per env step; above that, use
/// `"max"`.
pub const MAX_REPLAY_RATIO: f64 = 1000.0;

/// DQN hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Adam learning rate, per update, at the first update. Default 3e-4.
    pub lr: f64,
    /// Learning rate reached at `lr_decay_updates` updates, decayed linearly from `lr` and
    /// held after (positive, at most `lr`). Default none: `lr` throughout, as in Table 3.
    pub lr_end: Option<f64>,
    /// Updates over which the learning rate decays from `lr` to `lr_end` (at least 1 when
    /// `lr_end` is set). Default 10,000.
    pub lr_decay_updates: u64,
    /// Adam epsilon (denominator guard, dimensionless). Default 1e-8.
    pub adam_eps: f64,
    /// Discount factor per env step, in [0, 1]. Default 0.995.
    pub gamma: f64,
    /// Minibatch size, transitions, 1..=[`MAX_BATCH_SIZE`] and at most `replay_capacity`.
    /// Default 256.
    pub batch_size: usize,
    /// Target network hard-update interval, in `target_update_unit`s. Default 512.
    pub target_update_interval: u64,
    /// Unit of `target_update_interval`. Default `env_steps`.
    pub target_update_unit: IntervalUnit,
    /// Weight of the online network at each target update, in (0, 1]: 1 copies it (the hard
    /// update of Mnih et al. 2015 and the LiDAR-spec study), below 1 is Polyak averaging
    /// `target = tau * online + (1 - tau) * target` (SB3's `tau`), which moves the target
    /// smoothly instead of in jumps. Default 1.0.
    pub target_tau: f64,
    /// Huber loss threshold, in units of Q (return). Default 1.0.
    pub huber_delta: f64,
    /// Global gradient L2-norm clip. Default 10.0.
    pub max_grad_norm: f64,
    /// Replay capacity, transitions, 1..=[`MAX_REPLAY_CAPACITY`], and the buffer (`8 * obs_dim +
    /// 20` bytes per transition) must fit in the machine's available memory at start. Default
    /// 1,000,000.
    pub replay_capacity: usize,
    /// Env steps to collect before the first update. Default 10,000.
    pub learning_starts: u64,
    /// Updates per received env step (finite, in (0, [`MAX_REPLAY_RATIO`]]), or `"max"`. Default
    /// 0.25. An upper bound: a slower CPU
    /// simply falls behind.
    pub replay_ratio: ReplayRatio,
    /// Double DQN target (van Hasselt et al. 2016). Default false.
    pub double_dqn: bool,
    /// n of the n-step returns, env steps, 1..=[`MAX_N_STEP`]. Default 1.
    pub n_step: usize,
    /// Exploration schedule published with the weights. Default [`EpsilonConfig::default`].
    pub epsilon: EpsilonConfig,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            // LiDAR-spec study, Table 3.
            lr: 3e-4,
            // Table 3 gives one learning rate.
            lr_end: None,
            lr_decay_updates: 10_000,
            gamma: 0.995,
            batch_size: 256,
            target_update_interval: 512,
            // Table 3 says "512 steps"; SB3's `target_update_interval` counts env steps.
            target_update_unit: IntervalUnit::EnvSteps,
            // SB3's default: a hard copy.
            target_tau: 1.0,
            // PyTorch's Adam default, which SB3's DQN uses.
            adam_eps: 1e-8,
            // SB3 uses `smooth_l1_loss`, i.e. a Huber loss with delta 1.
            huber_delta: 1.0,
            // SB3 DQN `max_grad_norm`.
            max_grad_norm: 10.0,
            // SB3 `buffer_size`; about 110 MB at obs_dim 12.
            replay_capacity: 1_000_000,
            // Not SB3's 100: that would make the first batches of 256 draw the same few
            // transitions many times, and 10,000 transitions are under a tenth of a second of
            // two actors' output.
            learning_starts: 10_000,
            // SB3 `train_freq = 4`, `gradient_steps = 1`.
            replay_ratio: ReplayRatio::Ratio(0.25),
            // The study used SB3's plain DQN: single-step targets from the target network.
            double_dqn: false,
            n_step: 1,
            epsilon: EpsilonConfig::default(),
        }
    }
}

/// A learning rate going linearly from `lr` to `end` over `over` updates (at least 1), then
/// staying at `end`; constant `lr` without an end. The schedule of DQN's `lr_end` and PPO's.
pub(crate) fn linear_lr(lr: f64, end: Option<f64>, over: u64, updates: u64) -> f64 {
    match end {
        None => lr,
        Some(end) => {
            let f = (updates as f64 / over.max(1) as f64).min(1.0);
            lr + f * (end - lr)
        }
    }
}

impl DqnConfig {
    /// The learning rate of the update that follows `updates` applied ones.
    pub fn lr_at(&self, updates: u64) -> f64 {
        linear_lr(self.lr, self.lr_end, self.lr_decay_updates, updates)
    }

    /// Checks every value (keys `learner.dqn.*`); the first offending key wins.
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        positive("learner.dqn.lr", self.lr)?;
        if let Some(end) = self.lr_end {
            positive("learner.dqn.lr_end", end)?;
            ensure(
                end <= self.lr,
                "learner.dqn.lr_end",
                end,
                "must not exceed learner.dqn.lr",
            )?;
            nonzero("learner.dqn.lr_decay_updates", self.lr_decay_updates)?;
        }
        positive("learner.dqn.adam_eps", self.adam_eps)?;
        unit("learner.dqn.gamma", self.gamma)?;
        count(
            "learner.dqn.batch_size",
            self.batch_size as u64,
            1,
            MAX_BATCH_SIZE,
        )?;
        nonzero(
            "learner.dqn.target_update_interval",
            self.target_update_interval,
        )?;
        ensure(
            self.target_tau > 0.0 && self.target_tau <= 1.0,
            "learner.dqn.target_tau",
            self.target_tau,
            "must be in (0, 1]",
        )?;
        positive("learner.dqn.huber_delta", self.huber_delta)?;
        positive("learner.dqn.max_grad_norm", self.max_grad_norm)?;
        let cap = self.replay_capacity as u64;
        count("learner.dqn.replay_capacity", cap, 1, MAX_REPLAY_CAPACITY)?;
        ensure(
            self.batch_size <= self.replay_capacity,
            "learner.dqn.batch_size",
            self.batch_size,
            "must not exceed dqn.replay_capacity",
        )?;
        if let ReplayRatio::Ratio(r) = self.replay_ratio {
            ensure(
                r.is_finite() && r > 0.0 && r <= MAX_REPLAY_RATIO,
                "learner.dqn.replay_ratio",
                r,
                format!("must be in (0, {MAX_REPLAY_RATIO}] or \"max\""),
            )?;
        }
        count("learner.dqn.n_step", self.n_step as u64, 1, MAX_N_STEP)?;
        let e = &self.epsilon;
        unit("learner.dqn.epsilon.start", e.start)?;
        unit("learner.dqn.epsilon.end", e.end)?;
        unit("learner.dqn.epsilon.fraction", e.fraction)?;
        if let Some(a) = e.apex_alpha {
            non_negative("learner.dqn.epsilon.apex_alpha", a)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learning_rate_decays_linearly_to_its_end_and_holds() {
        let mut c = DqnConfig {
            lr: 1e-3,
            ..Default::default()
        };
        assert_eq!(c.lr_at(123_456), 1e-3, "no lr_end: constant");
        c.lr_end = Some(1e-4);
        c.lr_decay_updates = 1000;
        assert_eq!(c.lr_at(0), 1e-3);
        assert!((c.lr_at(500) - 5.5e-4).abs() < 1e-12);
        assert!((c.lr_at(1000) - 1e-4).abs() < 1e-12);
        assert!((c.lr_at(9999) - 1e-4).abs() < 1e-12);
        assert!(c.validate().is_ok());
        c.lr_end = Some(2e-3);
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("learner.dqn.lr_end"));
    }

    #[test]
    fn epsilon_schedule() {
        let e = EpsilonConfig::default();
        assert_eq!(e.scheduled(0), 1.0);
        // Halfway through the 18,000 decay steps.
        assert!((e.scheduled(9_000) - 0.525).abs() < 1e-12);
        assert_eq!(e.scheduled(1_000_000), 0.05);
        assert_eq!(apex_epsilon(0.4, 7.0, 0, 8), 0.4);
        assert!((apex_epsilon(0.4, 7.0, 7, 8) - 0.4f64.powi(8)).abs() < 1e-15);
        assert_eq!(apex_epsilon(0.4, 7.0, 0, 1), 0.4);
    }
}
