//! `[learner.network]`: the network shapes (MLP trunk and heads, or the point-pairs paper's
//! Local Notion encoder) and how they become a [`NetworkLayout`] for an environment.

use serde::{Deserialize, Serialize};

use super::invalid::{ensure, InvalidValue};
use super::learner::{Algo, ConfigError};
use crate::policy::{Activation, LocalNotionSpec, NetworkLayout, ShuffleMode};

/// Which network encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Encoder {
    /// Plain MLP on the whole observation (the LiDAR-spec study). Default.
    #[default]
    Mlp,
    /// The point-pairs paper's shuffle + Local Notion encoder (actor-critic only).
    LocalNotion,
}

/// Network shapes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    /// Encoder type. Default `mlp`.
    pub encoder: Encoder,
    /// Hidden layer widths of the MLP trunk, units: at most [`MAX_LAYERS`] layers of
    /// 1..=[`MAX_WIDTH`] units (and the network must fit in memory). Default `[256, 256, 256]`.
    pub hidden: Vec<usize>,
    /// Hidden widths of each head before its output layer, units. Default `[]` (output layer
    /// directly on the trunk).
    pub head_hidden: Vec<usize>,
    /// Activation of hidden layers. Default `relu`.
    pub activation: Activation,
    /// Dueling Q head (Wang et al. 2016), DQN only. Default `false`.
    pub dueling: bool,
    /// The point-pairs paper's network, used when `encoder = "local_notion"`.
    pub local_notion: LocalNotionConfig,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            encoder: Encoder::Mlp,
            // LiDAR-spec study §2.4 and Table 3: three hidden layers of 256 nodes, ReLU (SB3's
            // DQN default activation), no extra head layers, plain (not dueling) DQN.
            hidden: vec![256, 256, 256],
            head_hidden: Vec::new(),
            activation: Activation::Relu,
            dueling: false,
            local_notion: LocalNotionConfig::default(),
        }
    }
}

/// The point-pairs paper's actor-critic. The paper gives no sizes; the defaults are those of its
/// published code (`models/a2ci.py`: per-pair `Block` 2->2->4, `LocalNotion.net` 32-16-16-16,
/// then with the 2 goal inputs 32-16, heads 8 -> out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalNotionConfig {
    /// Index of the first LiDAR value in the observation. Default 0.
    pub lidar_offset: usize,
    /// Number of goal inputs (the paper's `o_odom`, 2); LiDAR pairs = (obs_dim - goal_dim) / 2.
    /// Default 2.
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

/// Widest hidden layer of any `learner.network.*` list, units: 16,384 x 16,384 is already 268 M
/// parameters (over 6 GB with the learner's copies); wider layers cannot train on these machines.
pub const MAX_WIDTH: usize = 16_384;

/// Most hidden layers in one `learner.network.*` list: 64 layers is far deeper than a plain MLP
/// trains without normalization.
pub const MAX_LAYERS: usize = 64;

fn widths(key: &str, v: &[usize]) -> Result<(), InvalidValue> {
    ensure(
        v.len() <= MAX_LAYERS,
        key,
        format!("{v:?}"),
        format!("at most {MAX_LAYERS} layers"),
    )?;
    ensure(
        v.iter().all(|w| (1..=MAX_WIDTH).contains(w)),
        key,
        format!("{v:?}"),
        format!("layer widths must be in 1..={MAX_WIDTH}"),
    )
}

impl NetworkConfig {
    /// Checks the layer widths (keys `learner.network.*`).
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        widths("learner.network.hidden", &self.hidden)?;
        widths("learner.network.head_hidden", &self.head_hidden)?;
        let ln = &self.local_notion;
        widths("learner.network.local_notion.pair_hidden", &ln.pair_hidden)?;
        ensure(
            !ln.pair_hidden.is_empty(),
            "learner.network.local_notion.pair_hidden",
            "[]",
            "needs at least one mini layer",
        )?;
        widths(
            "learner.network.local_notion.lidar_hidden",
            &ln.lidar_hidden,
        )?;
        widths(
            "learner.network.local_notion.trunk_hidden",
            &ln.trunk_hidden,
        )?;
        widths("learner.network.local_notion.head_hidden", &ln.head_hidden)
    }

    /// Checks that the network suits `algo` (a Local Notion network is an actor-critic, a
    /// dueling head is a Q head).
    pub(crate) fn validate_for(&self, algo: Algo) -> Result<(), InvalidValue> {
        match algo {
            Algo::Dqn => ensure(
                self.encoder != Encoder::LocalNotion,
                "learner.network.encoder",
                "\"local_notion\"",
                "the Local Notion network is an actor-critic; use algo = \"a2c\" or \"ppo\"",
            ),
            Algo::A2c | Algo::Ppo => ensure(
                !self.dueling,
                "learner.network.dueling",
                true,
                "only for algo = \"dqn\"",
            ),
        }
    }

    /// The layout of this network for `algo` on an environment with `obs_dim` inputs and
    /// `n_actions` actions; `seed` is the learner's root seed (mixed into the shuffle seed).
    /// Assumes [`NetworkConfig::validate`] passed.
    pub(crate) fn layout(
        &self,
        algo: Algo,
        seed: u64,
        obs_dim: usize,
        n_actions: usize,
    ) -> Result<NetworkLayout, ConfigError> {
        let layout = match (algo, self.encoder) {
            (Algo::Dqn, _) => NetworkLayout::mlp_q(
                obs_dim,
                n_actions,
                &self.hidden,
                &self.head_hidden,
                self.activation,
                self.dueling,
            )?,
            (Algo::A2c | Algo::Ppo, Encoder::Mlp) => NetworkLayout::mlp_actor_critic(
                obs_dim,
                n_actions,
                &self.hidden,
                &self.head_hidden,
                self.activation,
            )?,
            (Algo::A2c | Algo::Ppo, Encoder::LocalNotion) => {
                let ln = &self.local_notion;
                let lidar = obs_dim.saturating_sub(ln.goal_dim);
                ensure(
                    lidar > 0 && lidar.is_multiple_of(2),
                    "learner.network.local_notion.goal_dim",
                    ln.goal_dim,
                    "obs_dim - goal_dim must be a positive even number (LiDAR (x, y) pairs)",
                )?;
                let spec = LocalNotionSpec {
                    lidar_offset: ln.lidar_offset,
                    n_pairs: lidar / 2,
                    shuffle: ln.shuffle,
                    shuffle_seed: crate::seed::derive_seed(seed, ln.shuffle_seed),
                };
                NetworkLayout::local_notion(
                    obs_dim,
                    n_actions,
                    spec,
                    &ln.pair_hidden,
                    &ln.lidar_hidden,
                    &ln.trunk_hidden,
                    &ln.head_hidden,
                    self.activation,
                )?
            }
        };
        Ok(layout)
    }
}
