//! `[learner.ppo]`: proximal policy optimisation (Schulman et al. 2017) on the actor fleet's
//! segments, with the settings that make PPO work (GAE, minibatch epochs, advantage
//! normalisation, value clipping as an option, learning-rate annealing) and the treatment of the
//! fleet's policy lag.

use serde::{Deserialize, Serialize};

use super::invalid::{count, ensure, non_negative, positive, unit, InvalidValue};

/// Largest `learner.ppo.n_steps` (as A2C's): a longer segment holds one env's data that long.
pub const MAX_PPO_N_STEPS: u64 = 1000;
/// Largest `learner.ppo.batch_segments` (as A2C's: the most envs one actor has).
pub const MAX_PPO_BATCH_SEGMENTS: u64 = 4096;
/// Largest `learner.ppo.epochs`: more passes over one rollout than this only overfit it.
pub const MAX_PPO_EPOCHS: u64 = 100;
/// Largest `learner.ppo.minibatches`: a rollout cut finer than 1024 pieces is per-sample SGD.
pub const MAX_PPO_MINIBATCHES: u64 = 1024;
/// Largest `learner.ppo.max_ready_batches`.
pub const MAX_PPO_READY_BATCHES: u64 = 1024;

/// PPO's action distribution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PpoActions {
    /// A categorical policy over the robot's discrete actions (`env.robot.model`'s grid).
    #[default]
    Discrete,
    /// A diagonal Gaussian over the differential drive's (v, omega) command box, with a
    /// learned state-independent log-std; samples are clipped to the box when applied
    /// (`navfleet_core::policy::ActionHead::Gaussian`). Needs `env.robot.model.kind =
    /// "diff_drive"`.
    Continuous,
}

/// PPO hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Adam learning rate at the first rollout. Default 3e-4 (SB3's and the PPO paper's).
    pub lr: f64,
    /// Learning rate reached by linear annealing after `anneal_updates` rollouts (the PPO
    /// paper's Atari runs and CleanRL anneal to 0), at most `lr`. Unset (default): the rate
    /// stays `lr`, as in SB3, because a fleet run has no fixed length to anneal over.
    pub lr_end: Option<f64>,
    /// Rollouts (PPO updates) over which the learning rate anneals, >= 1 when `lr_end` is set.
    /// A run has no fixed length here, so the schedule is given in updates; after it the rate
    /// stays at `lr_end`. Default 2,000 (about 2 M env steps at the default rollout).
    pub anneal_updates: u64,
    /// Adam epsilon. Default 1e-5 (CleanRL's PPO; PyTorch's 1e-8 makes early steps erratic).
    pub adam_eps: f64,
    /// Discount per env step, in [0, 1]. Default 0.99.
    pub gamma: f64,
    /// GAE lambda (Schulman et al. 2016), in [0, 1]: 1 is the Monte-Carlo return to the
    /// segment's end, 0 one-step TD. Default 0.95.
    pub gae_lambda: f64,
    /// Segment length T, env steps per segment, 1..=[`MAX_PPO_N_STEPS`]. Default 32.
    pub n_steps: usize,
    /// Segments per rollout B (the rollout is T x B transitions), 1..=[`MAX_PPO_BATCH_SEGMENTS`].
    /// Default 32 (1,024 transitions).
    pub batch_segments: usize,
    /// Passes over each rollout, 1..=[`MAX_PPO_EPOCHS`]. Default 4.
    pub epochs: usize,
    /// Minibatches per pass, 1..=[`MAX_PPO_MINIBATCHES`], at most T x B. Default 4 (256
    /// transitions each).
    pub minibatches: usize,
    /// The clipping range epsilon of the surrogate, in (0, 1): the probability ratio of an
    /// action is kept in [1 - clip, 1 + clip]. Default 0.2.
    pub clip: f64,
    /// Value clipping (the PPO implementations' trick): the new value may move at most this far
    /// from the rollout's value before the loss stops rewarding it; `None` (default) is the
    /// plain squared error, which Andrychowicz et al. 2021 found as good or better.
    pub clip_value: Option<f64>,
    /// Factor applied to every reward before the advantages and value targets (the policy sees
    /// the same ordering of actions; only the value's scale changes), > 0. The LiDAR-spec
    /// study's reward pays 200 at a reach, so values in the hundreds make the value loss
    /// dwarf the surrogate in a shared network's clipped gradient; 0.01 brings them near 1.
    /// Default 1 (the rewards as the env gives them).
    pub reward_scale: f64,
    /// Value-loss coefficient. Default 0.5.
    pub value_coef: f64,
    /// Entropy-bonus coefficient. Default 0.01.
    pub entropy_coef: f64,
    /// Global gradient L2-norm clip. Default 0.5.
    pub max_grad_norm: f64,
    /// Normalise the advantages of each minibatch to mean 0 and standard deviation 1. Default
    /// true.
    pub normalize_advantages: bool,
    /// Stop the epochs of a rollout early once the mean approximate KL divergence from the
    /// behaviour policy exceeds this (nats); `None` (default) runs every epoch.
    pub target_kl: Option<f64>,
    /// Complete segments kept waiting, in rollouts of `batch_segments`: beyond
    /// `max_ready_batches * batch_segments` the oldest are dropped and counted.
    /// 1..=[`MAX_PPO_READY_BATCHES`]. Default 4: the fleet's envs finish their segments
    /// together (64 envs make two rollouts at once), so fewer would drop fresh data in every
    /// burst, and more only trains on older data.
    pub max_ready_batches: usize,
    /// Strict on-policy lock-step, as A2C's: the actors wait for every rollout's weights and
    /// the learner allows one rollout of env steps per update. Needs
    /// `learner.publish_every_updates = 1` and `actor.pace = true`. Default false: the actors
    /// keep stepping during an update and the surrogate's ratio is taken against the policy
    /// that acted (see `learner/src/ppo.rs`).
    pub lock_step: bool,
    /// `discrete` (a categorical policy over the robot's action grid, the default) or
    /// `continuous` (a Gaussian policy over the differential drive's command box).
    pub actions: PpoActions,
    /// A continuous policy's initial log standard deviation per axis, in unit command
    /// coordinates (the box's half-width is 1). Default 0 (std 1: SB3's default), which explores
    /// the whole box at first. -5..=2.
    pub log_std_init: f64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            lr_end: None,
            anneal_updates: 2000,
            adam_eps: 1e-5,
            gamma: 0.99,
            gae_lambda: 0.95,
            n_steps: 32,
            batch_segments: 32,
            epochs: 4,
            minibatches: 4,
            clip: 0.2,
            clip_value: None,
            reward_scale: 1.0,
            value_coef: 0.5,
            entropy_coef: 0.01,
            max_grad_norm: 0.5,
            normalize_advantages: true,
            target_kl: None,
            max_ready_batches: 4,
            lock_step: false,
            actions: PpoActions::Discrete,
            log_std_init: 0.0,
        }
    }
}

impl PpoConfig {
    /// The learning rate of the rollout update that follows `updates` applied ones.
    pub fn lr_at(&self, updates: u64) -> f64 {
        super::dqn::linear_lr(self.lr, self.lr_end, self.anneal_updates, updates)
    }

    /// Transitions per rollout (T x B).
    pub fn rollout_len(&self) -> usize {
        self.n_steps * self.batch_segments
    }

    /// Checks every value (keys `learner.ppo.*`); the first offending key wins.
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        positive("learner.ppo.lr", self.lr)?;
        if let Some(end) = self.lr_end {
            non_negative("learner.ppo.lr_end", end)?;
            ensure(
                end <= self.lr,
                "learner.ppo.lr_end",
                end,
                "must not exceed learner.ppo.lr",
            )?;
            count(
                "learner.ppo.anneal_updates",
                self.anneal_updates,
                1,
                u64::MAX,
            )?;
        }
        positive("learner.ppo.adam_eps", self.adam_eps)?;
        unit("learner.ppo.gamma", self.gamma)?;
        unit("learner.ppo.gae_lambda", self.gae_lambda)?;
        count(
            "learner.ppo.n_steps",
            self.n_steps as u64,
            1,
            MAX_PPO_N_STEPS,
        )?;
        let b = self.batch_segments as u64;
        count("learner.ppo.batch_segments", b, 1, MAX_PPO_BATCH_SEGMENTS)?;
        count("learner.ppo.epochs", self.epochs as u64, 1, MAX_PPO_EPOCHS)?;
        let mb = self.minibatches as u64;
        count("learner.ppo.minibatches", mb, 1, MAX_PPO_MINIBATCHES)?;
        ensure(
            self.minibatches <= self.rollout_len(),
            "learner.ppo.minibatches",
            self.minibatches,
            "must not exceed n_steps * batch_segments (a minibatch needs a transition)",
        )?;
        ensure(
            self.clip > 0.0 && self.clip < 1.0,
            "learner.ppo.clip",
            self.clip,
            "must be in (0, 1)",
        )?;
        if let Some(c) = self.clip_value {
            positive("learner.ppo.clip_value", c)?;
        }
        positive("learner.ppo.reward_scale", self.reward_scale)?;
        non_negative("learner.ppo.value_coef", self.value_coef)?;
        non_negative("learner.ppo.entropy_coef", self.entropy_coef)?;
        positive("learner.ppo.max_grad_norm", self.max_grad_norm)?;
        if let Some(k) = self.target_kl {
            positive("learner.ppo.target_kl", k)?;
        }
        ensure(
            (-5.0..=2.0).contains(&self.log_std_init),
            "learner.ppo.log_std_init",
            self.log_std_init,
            "must be in -5..=2",
        )?;
        let r = self.max_ready_batches as u64;
        count("learner.ppo.max_ready_batches", r, 1, MAX_PPO_READY_BATCHES)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_the_rate_anneals_linearly() {
        let c = PpoConfig::default();
        c.validate().expect("defaults");
        assert_eq!(c.lr_at(5000), 3e-4);
        let annealed = PpoConfig {
            lr_end: Some(0.0),
            ..c.clone()
        };
        annealed.validate().expect("annealed to zero");
        assert_eq!(annealed.lr_at(0), 3e-4);
        assert!((annealed.lr_at(1000) - 1.5e-4).abs() < 1e-12);
        assert_eq!(annealed.lr_at(5000), 0.0);
    }

    #[test]
    fn bad_values_name_their_key() {
        type Edit = fn(&mut PpoConfig);
        let cases: [(&str, Edit); 6] = [
            ("learner.ppo.clip", |c| c.clip = 1.0),
            ("learner.ppo.minibatches", |c| c.minibatches = 2000),
            ("learner.ppo.lr_end", |c| c.lr_end = Some(1.0)),
            ("learner.ppo.gae_lambda", |c| c.gae_lambda = 1.5),
            ("learner.ppo.clip_value", |c| c.clip_value = Some(-1.0)),
            ("learner.ppo.log_std_init", |c| c.log_std_init = 3.0),
        ];
        for (key, f) in cases {
            let mut c = PpoConfig::default();
            f(&mut c);
            assert_eq!(c.validate().expect_err(key).key, key);
        }
    }
}
