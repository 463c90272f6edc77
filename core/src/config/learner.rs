//! The learner's hyperparameters as serde configuration (no tch), plus the pure functions the
//! learner and the actors share: the epsilon schedule and building the network layout.
//!
//! It lives in the actor crate (not in `navfleet-learner`) so that the launcher can parse and
//! validate a run's whole configuration without linking libtorch. Defaults are 001 Table 3's DQN
//! (001 §2.4 trained with Stable-Baselines3's DQN, so where Table 3 is silent we take SB3's
//! defaults and say so) and 000's A2C (Fig. 2 caption: lr 1e-4, gamma 0.999).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::policy::{Activation, LayoutError, LocalNotionSpec, NetworkLayout, ShuffleMode};

/// A configuration value outside its domain; the message names the key and the value.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConfigError {
    /// One key has a bad value.
    #[error("learner.{key} = {value}: {reason}")]
    Invalid {
        /// Dotted key below `learner.`.
        key: &'static str,
        /// The offending value, formatted.
        value: String,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// The network sections do not describe a valid network for the environment.
    // Not `#[from]`, which would print the message twice under `{:#}` (as source too).
    #[error("learner.network: {0}")]
    Layout(LayoutError),
}

impl From<LayoutError> for ConfigError {
    fn from(e: LayoutError) -> Self {
        Self::Layout(e)
    }
}

fn invalid(key: &'static str, value: impl std::fmt::Display, reason: &'static str) -> ConfigError {
    ConfigError::Invalid {
        key,
        value: value.to_string(),
        reason,
    }
}

/// Which algorithm the learner runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Algo {
    /// DQN (001). Default.
    #[default]
    Dqn,
    /// Advantage actor-critic (000).
    A2c,
}

/// Which network encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Encoder {
    /// Plain MLP on the whole observation (001). Default.
    #[default]
    Mlp,
    /// 000's shuffle + Local Notion encoder (actor-critic only).
    LocalNotion,
}

/// Network shapes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    /// Encoder type. Default `mlp`.
    pub encoder: Encoder,
    /// Hidden layer widths of the MLP trunk (units). Default `[256, 256, 256]` (001 Table 3).
    pub hidden: Vec<usize>,
    /// Hidden widths of each head before its output layer. Default `[]` (001: output layer
    /// directly on the trunk).
    pub head_hidden: Vec<usize>,
    /// Activation of hidden layers. Default `relu` (001 Table 3).
    pub activation: Activation,
    /// Dueling Q head (Wang et al. 2016), DQN only. Default `false`.
    pub dueling: bool,
    /// 000's network, used when `encoder = "local_notion"`.
    pub local_notion: LocalNotionConfig,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            encoder: Encoder::Mlp,
            hidden: vec![256, 256, 256],
            head_hidden: Vec::new(),
            activation: Activation::Relu,
            dueling: false,
            local_notion: LocalNotionConfig::default(),
        }
    }
}

/// 000's actor-critic. 000 gives no sizes; the defaults are those of its published code
/// (`models/a2ci.py`: per-pair `Block` 2->2->4, `LocalNotion.net` 32-16-16-16, then with the
/// 2 goal inputs 32-16, heads 8 -> out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalNotionConfig {
    /// Index of the first LiDAR value in the observation. Default 0.
    pub lidar_offset: usize,
    /// Number of goal inputs (000's `o_odom`, 2); LiDAR pairs = (obs_dim - goal_dim) / 2. Default 2.
    pub goal_dim: usize,
    /// Widths of the per-pair mini layers (units per pair). Default `[2, 4]`.
    pub pair_hidden: Vec<usize>,
    /// Widths of the MLP on the concatenated mini-layer outputs. Default `[32, 16, 16, 16]`.
    pub lidar_hidden: Vec<usize>,
    /// Widths of the MLP after concatenating the goal. Default `[32, 16]`.
    pub trunk_hidden: Vec<usize>,
    /// Hidden widths of the policy and value heads. Default `[8]`.
    pub head_hidden: Vec<usize>,
    /// Shuffle layer: `off`, `fixed`, `per_sample`. Default `per_sample` (see [`ShuffleMode`]
    /// for why the paper implies it).
    pub shuffle: ShuffleMode,
    /// Seed of the shuffle permutations. Default 0 (the learner mixes in the root seed).
    pub shuffle_seed: u64,
}

impl Default for LocalNotionConfig {
    fn default() -> Self {
        Self {
            lidar_offset: 0,
            goal_dim: 2,
            pair_hidden: vec![2, 4],
            lidar_hidden: vec![32, 16, 16, 16],
            trunk_hidden: vec![32, 16],
            head_hidden: vec![8],
            shuffle: ShuffleMode::PerSample,
            shuffle_seed: 0,
        }
    }
}

/// Unit of the target-network update interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum IntervalUnit {
    /// Environment steps received by the learner. Default: 001 used SB3, whose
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
    /// Initial epsilon. Default 1.0 (SB3 `exploration_initial_eps`).
    pub start: f64,
    /// Final epsilon. Default 0.05 (SB3 `exploration_final_eps`).
    pub end: f64,
    /// Fraction of `total_env_steps` over which epsilon decays. Default 0.1 (SB3
    /// `exploration_fraction`).
    pub fraction: f64,
    /// Planned training length (env steps) the fraction refers to. Default 180,000 (001 §2.5).
    pub total_env_steps: u64,
    /// Ape-X per-actor spread: actor `i` of `N` uses `eps^(1 + alpha * i / (N - 1))` where `eps`
    /// is the scheduled value (Horgan et al. 2018 used a constant eps = 0.4, alpha = 7: set
    /// start = end = 0.4). Default none (every actor uses the scheduled value).
    pub apex_alpha: Option<f64>,
}

impl Default for EpsilonConfig {
    fn default() -> Self {
        Self {
            start: 1.0,
            end: 0.05,
            fraction: 0.1,
            total_env_steps: 180_000,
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
pub fn linear_epsilon(start: f64, end: f64, decay_steps: f64, steps: u64) -> f64 {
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

/// DQN hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Adam learning rate. Default 3e-4 (001 Table 3).
    pub lr: f64,
    /// Adam epsilon. Default 1e-8 (PyTorch default, used by SB3's DQN).
    pub adam_eps: f64,
    /// Discount factor. Default 0.995 (001 Table 3).
    pub gamma: f64,
    /// Minibatch size (transitions). Default 256 (001 Table 3).
    pub batch_size: usize,
    /// Target network hard-update interval. Default 512 (001 Table 3).
    pub target_update_interval: u64,
    /// Unit of `target_update_interval`. Default `env_steps` (SB3 semantics).
    pub target_update_unit: IntervalUnit,
    /// Huber loss threshold. Default 1.0 (SB3 uses `smooth_l1_loss`, i.e. delta 1).
    pub huber_delta: f64,
    /// Global gradient L2-norm clip. Default 10.0 (SB3 DQN `max_grad_norm`).
    pub max_grad_norm: f64,
    /// Replay capacity (transitions). Default 1,000,000 (SB3 `buffer_size`; about 110 MB at
    /// obs_dim 12).
    pub replay_capacity: usize,
    /// Env steps to collect before the first update. Default 10,000: SB3's 100 would make the
    /// first batches of 256 draw the same few transitions many times, and 10,000 transitions are
    /// under a tenth of a second of two actors' output.
    pub learning_starts: u64,
    /// Updates per received env step, or `"max"`. Default 0.25 (SB3 `train_freq = 4`,
    /// `gradient_steps = 1`). An upper bound: a slower CPU simply falls behind.
    pub replay_ratio: ReplayRatio,
    /// Double DQN target (van Hasselt et al. 2016). Default false (001 used plain DQN).
    pub double_dqn: bool,
    /// n-step returns. Default 1 (001).
    pub n_step: usize,
    /// Exploration schedule published with the weights.
    pub epsilon: EpsilonConfig,
}

impl Default for DqnConfig {
    fn default() -> Self {
        Self {
            lr: 3e-4,
            adam_eps: 1e-8,
            gamma: 0.995,
            batch_size: 256,
            target_update_interval: 512,
            target_update_unit: IntervalUnit::EnvSteps,
            huber_delta: 1.0,
            max_grad_norm: 10.0,
            replay_capacity: 1_000_000,
            learning_starts: 10_000,
            replay_ratio: ReplayRatio::Ratio(0.25),
            double_dqn: false,
            n_step: 1,
            epsilon: EpsilonConfig::default(),
        }
    }
}

/// A2C hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct A2cConfig {
    /// Adam learning rate. Default 1e-4 (000 Fig. 2).
    pub lr: f64,
    /// Adam epsilon. Default 1e-5 (common for A2C with Adam; PyTorch's 1e-8 can blow up steps
    /// when the second moment is tiny).
    pub adam_eps: f64,
    /// Discount factor. Default 0.999 (000 Fig. 2).
    pub gamma: f64,
    /// Segment length T (env steps per segment, the n of n-step returns). Default 5 (A3C/A2C,
    /// Mnih et al. 2016; 000's code updates every step, i.e. T = 1, which is very noisy).
    pub n_steps: usize,
    /// Segments per update B (the update batch is [T, B]). Default 16.
    pub batch_segments: usize,
    /// Value-loss coefficient. Default 0.5.
    pub value_coef: f64,
    /// Entropy-bonus coefficient. Default 0.01.
    pub entropy_coef: f64,
    /// Global gradient L2-norm clip. Default 0.5 (SB3 A2C `max_grad_norm`).
    pub max_grad_norm: f64,
    /// Complete segments kept waiting, in batches: at most `max_ready_batches * batch_segments`
    /// segments; beyond that the oldest are dropped (and counted), because on-policy data loses
    /// value with age. Default 8.
    pub max_ready_batches: usize,
    /// V-trace off-policy correction (IMPALA, Espeholt et al. 2018). Default false.
    pub vtrace: bool,
    /// V-trace rho-bar (truncation of the importance weight in the target). Default 1.0.
    pub rho_bar: f64,
    /// V-trace c-bar (truncation of the trace). Default 1.0.
    pub c_bar: f64,
    /// Advantage of a step that ends the episode in a terminal state. Default `baseline`.
    pub terminal_advantage: TerminalAdvantage,
}

/// How A2C treats the step that ends an episode in a terminal state (collision or reach).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TerminalAdvantage {
    /// The usual estimate, `r - V(s)`, and the value is trained towards `r`. Default.
    #[default]
    Baseline,
    /// 000's published code (`algorithms/a2ci.py`: `advantage = reward + (1 - done) * (gamma *
    /// V(s') - V(s))`): the advantage is `r` alone, with no baseline, and that step gives the
    /// value no gradient. Biased; offered to reproduce 000, see docs/results/pointpairs-a2c.md.
    Reward,
}

impl Default for A2cConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            adam_eps: 1e-5,
            gamma: 0.999,
            n_steps: 5,
            batch_segments: 16,
            value_coef: 0.5,
            entropy_coef: 0.01,
            max_grad_norm: 0.5,
            max_ready_batches: 8,
            vtrace: false,
            rho_bar: 1.0,
            c_bar: 1.0,
            terminal_advantage: TerminalAdvantage::Baseline,
        }
    }
}

/// Checkpointing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CheckpointConfig {
    /// Seconds between checkpoints. Default 600.
    pub interval_secs: f64,
    /// Checkpoints kept (older ones are deleted). Default 3.
    pub keep_last: usize,
    /// Also save the DQN replay buffer, so a resumed run does not start empty. Default true.
    pub include_replay: bool,
}

impl Default for CheckpointConfig {
    fn default() -> Self {
        Self {
            interval_secs: 600.0,
            keep_last: 3,
            include_replay: true,
        }
    }
}

/// Metrics logging.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MetricsConfig {
    /// Seconds between JSON lines in `metrics.jsonl`. Default 5.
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
    /// `dqn` or `a2c`. Default `dqn`.
    pub algo: Algo,
    /// Root seed of parameter init, replay sampling and shuffles. Default 0.
    pub seed: u64,
    /// libtorch intra-op threads (`tch::set_num_threads`). Default 1: the machines have 2 cores
    /// and the ingest/IPC thread needs the other one.
    pub torch_threads: usize,
    /// Publish weights every this many updates. Default 10.
    pub publish_every_updates: u64,
    /// Staged transitions not yet drained into replay/segments beyond which new ones are dropped
    /// (and counted). Default 262,144 (about 2 s of two actors).
    pub max_staged: usize,
    /// Network shapes.
    pub network: NetworkConfig,
    /// DQN section.
    pub dqn: DqnConfig,
    /// A2C section.
    pub a2c: A2cConfig,
    /// Checkpoint section.
    pub checkpoint: CheckpointConfig,
    /// Metrics section.
    pub metrics: MetricsConfig,
}

impl Default for LearnerConfig {
    fn default() -> Self {
        Self {
            algo: Algo::Dqn,
            seed: 0,
            torch_threads: 1,
            publish_every_updates: 10,
            max_staged: 262_144,
            network: NetworkConfig::default(),
            dqn: DqnConfig::default(),
            a2c: A2cConfig::default(),
            checkpoint: CheckpointConfig::default(),
            metrics: MetricsConfig::default(),
        }
    }
}

fn positive(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(key, v, "must be a finite number > 0"))
    }
}

fn nonzero(key: &'static str, v: u64) -> Result<(), ConfigError> {
    if v > 0 {
        Ok(())
    } else {
        Err(invalid(key, v, "must be > 0"))
    }
}

fn unit(key: &'static str, v: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(key, v, "must be in [0, 1]"))
    }
}

fn widths(key: &'static str, v: &[usize]) -> Result<(), ConfigError> {
    if v.contains(&0) {
        Err(invalid(key, format!("{v:?}"), "layer widths must be > 0"))
    } else {
        Ok(())
    }
}

impl LearnerConfig {
    /// Checks every value that does not depend on the environment; the first offending key wins.
    pub fn validate(&self) -> Result<(), ConfigError> {
        nonzero("torch_threads", self.torch_threads as u64)?;
        nonzero("publish_every_updates", self.publish_every_updates)?;
        nonzero("max_staged", self.max_staged as u64)?;
        let n = &self.network;
        widths("network.hidden", &n.hidden)?;
        widths("network.head_hidden", &n.head_hidden)?;
        let ln = &n.local_notion;
        widths("network.local_notion.pair_hidden", &ln.pair_hidden)?;
        if ln.pair_hidden.is_empty() {
            return Err(invalid(
                "network.local_notion.pair_hidden",
                "[]",
                "needs at least one mini layer",
            ));
        }
        widths("network.local_notion.lidar_hidden", &ln.lidar_hidden)?;
        widths("network.local_notion.trunk_hidden", &ln.trunk_hidden)?;
        widths("network.local_notion.head_hidden", &ln.head_hidden)?;
        match self.algo {
            Algo::Dqn => {
                if n.encoder == Encoder::LocalNotion {
                    return Err(invalid(
                        "network.encoder",
                        "\"local_notion\"",
                        "the Local Notion network is an actor-critic; use algo = \"a2c\"",
                    ));
                }
            }
            Algo::A2c => {
                if n.dueling {
                    return Err(invalid("network.dueling", true, "only for algo = \"dqn\""));
                }
            }
        }
        let d = &self.dqn;
        positive("dqn.lr", d.lr)?;
        positive("dqn.adam_eps", d.adam_eps)?;
        unit("dqn.gamma", d.gamma)?;
        nonzero("dqn.batch_size", d.batch_size as u64)?;
        nonzero("dqn.target_update_interval", d.target_update_interval)?;
        positive("dqn.huber_delta", d.huber_delta)?;
        positive("dqn.max_grad_norm", d.max_grad_norm)?;
        nonzero("dqn.replay_capacity", d.replay_capacity as u64)?;
        if d.batch_size > d.replay_capacity {
            return Err(invalid(
                "dqn.batch_size",
                d.batch_size,
                "must not exceed dqn.replay_capacity",
            ));
        }
        if let ReplayRatio::Ratio(r) = d.replay_ratio {
            positive("dqn.replay_ratio", r)?;
        }
        nonzero("dqn.n_step", d.n_step as u64)?;
        if d.n_step > 1000 {
            return Err(invalid("dqn.n_step", d.n_step, "must be <= 1000"));
        }
        unit("dqn.epsilon.start", d.epsilon.start)?;
        unit("dqn.epsilon.end", d.epsilon.end)?;
        unit("dqn.epsilon.fraction", d.epsilon.fraction)?;
        if let Some(a) = d.epsilon.apex_alpha {
            if !(a.is_finite() && a >= 0.0) {
                return Err(invalid(
                    "dqn.epsilon.apex_alpha",
                    a,
                    "must be finite and >= 0",
                ));
            }
        }
        let a = &self.a2c;
        positive("a2c.lr", a.lr)?;
        positive("a2c.adam_eps", a.adam_eps)?;
        unit("a2c.gamma", a.gamma)?;
        nonzero("a2c.n_steps", a.n_steps as u64)?;
        nonzero("a2c.batch_segments", a.batch_segments as u64)?;
        if !(a.value_coef.is_finite() && a.value_coef >= 0.0) {
            return Err(invalid(
                "a2c.value_coef",
                a.value_coef,
                "must be finite and >= 0",
            ));
        }
        if !(a.entropy_coef.is_finite() && a.entropy_coef >= 0.0) {
            return Err(invalid(
                "a2c.entropy_coef",
                a.entropy_coef,
                "must be finite and >= 0",
            ));
        }
        positive("a2c.max_grad_norm", a.max_grad_norm)?;
        nonzero("a2c.max_ready_batches", a.max_ready_batches as u64)?;
        positive("a2c.rho_bar", a.rho_bar)?;
        positive("a2c.c_bar", a.c_bar)?;
        positive("checkpoint.interval_secs", self.checkpoint.interval_secs)?;
        nonzero("checkpoint.keep_last", self.checkpoint.keep_last as u64)?;
        positive("metrics.interval_secs", self.metrics.interval_secs)?;
        Ok(())
    }

    /// The network layout for an environment with `obs_dim` inputs and `n_actions` actions.
    /// Validates first, so the launcher can call this alone.
    pub fn build_layout(
        &self,
        obs_dim: usize,
        n_actions: usize,
    ) -> Result<NetworkLayout, ConfigError> {
        self.validate()?;
        let n = &self.network;
        let layout = match (self.algo, n.encoder) {
            (Algo::Dqn, _) => NetworkLayout::mlp_q(
                obs_dim,
                n_actions,
                &n.hidden,
                &n.head_hidden,
                n.activation,
                n.dueling,
            )?,
            (Algo::A2c, Encoder::Mlp) => NetworkLayout::mlp_actor_critic(
                obs_dim,
                n_actions,
                &n.hidden,
                &n.head_hidden,
                n.activation,
            )?,
            (Algo::A2c, Encoder::LocalNotion) => {
                let ln = &n.local_notion;
                let lidar = obs_dim.saturating_sub(ln.goal_dim);
                if lidar == 0 || !lidar.is_multiple_of(2) {
                    return Err(invalid(
                        "network.local_notion.goal_dim",
                        ln.goal_dim,
                        "obs_dim - goal_dim must be a positive even number (LiDAR (x, y) pairs)",
                    ));
                }
                let spec = LocalNotionSpec {
                    lidar_offset: ln.lidar_offset,
                    n_pairs: lidar / 2,
                    shuffle: ln.shuffle,
                    shuffle_seed: crate::seed::derive_seed(self.seed, ln.shuffle_seed),
                };
                NetworkLayout::local_notion(
                    obs_dim,
                    n_actions,
                    spec,
                    &ln.pair_hidden,
                    &ln.lidar_hidden,
                    &ln.trunk_hidden,
                    &ln.head_hidden,
                    n.activation,
                )?
            }
        };
        Ok(layout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            "learner.dqn.batch_size = 0: must be > 0"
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
