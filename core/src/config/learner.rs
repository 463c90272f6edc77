//! `[learner]`: the learner's whole configuration (algorithm choice, process settings,
//! checkpointing, metrics), its validation, and building the network layout it trains.
//!
//! The algorithm sections live beside it: [`super::network`], [`super::dqn`], [`super::a2c`], [`super::ppo`].

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::invalid::{count, seconds, InvalidValue};
use super::{A2cConfig, DqnConfig, GuardConfig, NetworkConfig, PpoActions, PpoConfig};
use crate::policy::{LayoutError, NetworkLayout};

/// A bad `[learner]` section.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// One key has a bad value (`learner.dqn.batch_size = 0: must be > 0`).
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The network sections do not describe a valid network for the environment.
    // Not `#[from]`/`#[source]`: the message already carries the layout error's text, and a
    // source would print it a second time under `{:#}`.
    #[error("learner.network: {0}")]
    Layout(LayoutError),
}

impl From<LayoutError> for ConfigError {
    fn from(e: LayoutError) -> Self {
        Self::Layout(e)
    }
}

/// Which algorithm the learner runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// DQN (the LiDAR-spec study). Default.
    #[default]
    Dqn,
    /// Advantage actor-critic (the point-pairs paper).
    A2c,
    /// Proximal policy optimisation (`[learner.ppo]`).
    Ppo,
}

impl Algo {
    /// True for the algorithms with a policy head and a value head, whose actors sample from
    /// the policy (A2C, PPO); false for DQN's Q-network and epsilon-greedy actors.
    pub fn is_actor_critic(self) -> bool {
        matches!(self, Algo::A2c | Algo::Ppo)
    }
}

/// `learner.precision`: the precision of the learner's matmuls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// bf16 mixed precision where the CPU computes bf16 natively (AVX512_BF16 or AMX-BF16) and
    /// a short measurement at the learner's start finds it faster for this network and batch;
    /// fp32 everywhere else. Default. The choice is made once per run and kept by restarts and
    /// resumes (`precision.json` in the run directory).
    #[default]
    Auto,
    /// Everything in fp32.
    Fp32,
    /// Matmuls (forward and backward) in bfloat16; master weights, gradients, Adam's state, the
    /// loss and checkpoints stay fp32 (autocast's recipe).
    Bf16Mixed,
}

impl Precision {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Precision::Auto => "auto",
            Precision::Fp32 => "fp32",
            Precision::Bf16Mixed => "bf16_mixed",
        }
    }
}

/// Largest `learner.torch_threads`: libtorch's intra-op pool is not meant to exceed the cores of
/// one machine, and 1024 is far beyond any machine this runs on.
pub const MAX_TORCH_THREADS: u64 = 1024;

/// Largest `learner.publish_every_updates`: 1,000,000 updates is longer than any run, so a larger
/// value could only mean the actors never get new weights.
pub const MAX_PUBLISH_EVERY: u64 = 1_000_000;

/// Largest `learner.max_staged`: 2^26 staged transitions (about 4 GB at obs_dim 8) are minutes of
/// any number of actors; beyond that the staging queue itself would exhaust memory.
pub const MAX_STAGED: u64 = 1 << 26;

/// Largest `learner.checkpoint.keep_last`: each checkpoint may hold a whole replay buffer, so a
/// thousand of them is already far more disk than a run should take.
pub const MAX_KEEP_LAST: u64 = 1000;

/// Checkpointing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Seconds between checkpoints, in (0, [`crate::config::MAX_SECONDS`]]. Default 30, so a
    /// learner the launcher restarts after a crash loses at most about 30 s of training (the
    /// learner also checkpoints after every evaluation that sets a new best success rate).
    pub interval_secs: f64,
    /// Checkpoints kept (older ones are deleted), 1..=[`MAX_KEEP_LAST`]. Default 3.
    pub keep_last: usize,
    /// Also save the DQN replay buffer, so a resumed run does not start empty. Default true.
    pub include_replay: bool,
}

impl Default for CheckpointConfig {
    fn default() -> Self {
        Self {
            interval_secs: 30.0,
            keep_last: 3,
            include_replay: true,
        }
    }
}

/// Metrics logging.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsConfig {
    /// Seconds between JSON lines in `metrics.jsonl`, in (0, [`crate::config::MAX_SECONDS`]].
    /// Default 5.
    pub interval_secs: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self { interval_secs: 5.0 }
    }
}

/// The learner's whole configuration (`[learner]` in a run config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LearnerConfig {
    /// `dqn`, `a2c` or `ppo`. Default `dqn`.
    pub algo: Algo,
    /// Root seed of parameter init, replay sampling and shuffles. Default 0.
    pub seed: u64,
    /// libtorch intra-op threads (`tch::set_num_threads`). Default 1: the machines have 2 cores
    /// and the ingest/IPC thread needs the other one. 1..=[`MAX_TORCH_THREADS`].
    pub torch_threads: usize,
    /// Matmul precision: `auto` (default), `fp32` or `bf16_mixed`. Checkpoints are fp32 and
    /// load under any precision.
    pub precision: Precision,
    /// Publish weights every this many updates, 1..=[`MAX_PUBLISH_EVERY`]. Default 10.
    pub publish_every_updates: u64,
    /// Staged transitions not yet drained into replay/segments beyond which new ones are dropped
    /// (and counted), 1..=[`MAX_STAGED`]. Default 262,144 (about 2 s of two actors).
    pub max_staged: usize,
    /// Network shapes.
    pub network: NetworkConfig,
    /// DQN section.
    pub dqn: DqnConfig,
    /// A2C section.
    pub a2c: A2cConfig,
    /// PPO section.
    pub ppo: PpoConfig,
    /// Checkpoint section.
    pub checkpoint: CheckpointConfig,
    /// Metrics section.
    pub metrics: MetricsConfig,
    /// Numerical guards (ingest bounds, loss guard, rollback, publishable weights).
    pub guard: GuardConfig,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self {
            algo: Algo::Dqn,
            seed: 0,
            torch_threads: 1,
            precision: Precision::Auto,
            publish_every_updates: 10,
            max_staged: 262_144,
            network: NetworkConfig::default(),
            dqn: DqnConfig::default(),
            a2c: A2cConfig::default(),
            ppo: PpoConfig::default(),
            checkpoint: CheckpointConfig::default(),
            metrics: MetricsConfig::default(),
            guard: GuardConfig::default(),
        }
    }
}

impl LearnerConfig {
    /// Checks every value that does not depend on the environment; the first offending key wins
    /// (in order: process settings, network, algorithm fit, dqn, a2c, ppo, checkpoint, metrics,
    /// guard).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = self.torch_threads as u64;
        count("learner.torch_threads", t, 1, MAX_TORCH_THREADS)?;
        let p = self.publish_every_updates;
        count("learner.publish_every_updates", p, 1, MAX_PUBLISH_EVERY)?;
        count("learner.max_staged", self.max_staged as u64, 1, MAX_STAGED)?;
        self.network.validate()?;
        self.network.validate_for(self.algo)?;
        self.dqn.validate()?;
        self.a2c.validate()?;
        self.ppo.validate()?;
        let c = &self.checkpoint;
        seconds("learner.checkpoint.interval_secs", c.interval_secs)?;
        count(
            "learner.checkpoint.keep_last",
            c.keep_last as u64,
            1,
            MAX_KEEP_LAST,
        )?;
        seconds("learner.metrics.interval_secs", self.metrics.interval_secs)?;
        self.guard.validate()?;
        Ok(())
    }

    /// Whether the run is strictly on-policy lock-step (`learner.a2c.lock_step` or
    /// `learner.ppo.lock_step` of the algorithm that runs).
    pub fn lock_step(&self) -> bool {
        match self.algo {
            Algo::Dqn => false,
            Algo::A2c => self.a2c.lock_step,
            Algo::Ppo => self.ppo.lock_step,
        }
    }

    /// Transitions per update of the on-policy algorithms (T x B), `None` for DQN.
    pub fn rollout_len(&self) -> Option<usize> {
        match self.algo {
            Algo::Dqn => None,
            Algo::A2c => Some(self.a2c.n_steps * self.a2c.batch_segments),
            Algo::Ppo => Some(self.ppo.rollout_len()),
        }
    }

    /// True when the policy is continuous (PPO with `actions = "continuous"`).
    pub fn continuous(&self) -> bool {
        self.algo == Algo::Ppo && self.ppo.actions == PpoActions::Continuous
    }

    /// The network layout for an environment with `obs_dim` inputs and `n_actions` discrete
    /// actions. A continuous policy ignores `n_actions`: its head is a Gaussian over the
    /// differential drive's two command axes. Validates first, so the launcher can call this
    /// alone.
    pub fn build_layout(
        &self,
        obs_dim: usize,
        n_actions: usize,
    ) -> Result<NetworkLayout, ConfigError> {
        self.validate()?;
        if self.continuous() {
            let l = self.network.layout(self.algo, self.seed, obs_dim, 2)?;
            return Ok(l.into_gaussian()?);
        }
        self.network
            .layout(self.algo, self.seed, obs_dim, n_actions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Encoder, ReplayRatio, Unlimited};

    #[test]
    fn defaults_are_valid_and_follow_table_3() {
        let c = LearnerConfig::default();
        c.validate().unwrap();
        assert_eq!(c.dqn.lr, 3e-4);
        assert_eq!(c.dqn.gamma, 0.995);
        assert_eq!(c.dqn.batch_size, 256);
        assert_eq!(c.network.hidden, vec![256, 256, 256]);
        let l = c.build_layout(12, 5).unwrap();
        assert_eq!(l.layers.len(), 4);
    }

    #[test]
    fn validate_names_key_and_value() {
        let mut c = LearnerConfig::default();
        c.dqn.batch_size = 0;
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "learner.dqn.batch_size = 0: must be in 1..=65536"
        );
        let mut c = LearnerConfig::default();
        c.a2c.gamma = 1.5;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("a2c.gamma = 1.5"));
    }

    #[test]
    fn toml_round_trip_and_unknown_keys() {
        let c: LearnerConfig = toml::from_str(
            "algo = \"a2c\"\n[dqn]\nreplay_ratio = \"max\"\n[network]\nencoder = \"local_notion\"\n",
        )
        .unwrap();
        assert_eq!(c.dqn.replay_ratio, ReplayRatio::Max(Unlimited::Max));
        assert_eq!(c.network.encoder, Encoder::LocalNotion);
        let s = toml::to_string(&c).unwrap();
        let back: LearnerConfig = toml::from_str(&s).unwrap();
        assert_eq!(back, c);
        assert!(toml::from_str::<LearnerConfig>("[dqn]\nbatchsize = 3\n").is_err());
        let r: LearnerConfig = toml::from_str("[dqn]\nreplay_ratio = 2.0\n").unwrap();
        assert_eq!(r.dqn.replay_ratio, ReplayRatio::Ratio(2.0));
    }

    #[test]
    fn local_notion_layout_from_config() {
        let mut c = LearnerConfig {
            algo: Algo::A2c,
            ..Default::default()
        };
        c.network.encoder = Encoder::LocalNotion;
        let l = c.build_layout(12, 4).unwrap();
        assert_eq!(l.local_notion.unwrap().n_pairs, 5);
        assert!(c.build_layout(13, 4).is_err());
    }
}
