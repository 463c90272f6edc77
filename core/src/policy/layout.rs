//! The weight layout: a serde description of a network (tensors, order, shapes, activations)
//! that the learner (tch) and the actors (nalgebra) both interpret, plus its stable hash.
//!
//! One description drives both forward passes, so they cannot drift apart: the learner builds its
//! tch modules from a [`NetworkLayout`] and exports one flat `f32` vector in
//! [`NetworkLayout::tensors`] order; the actors rebuild the same network from the layout and that
//! vector.
//!
//! Evaluation order is fixed by [`Stage`]:
//! `Pair` (Local Notion mini layers, one per LiDAR (x, y) pair) -> flatten -> `Lidar` MLP ->
//! concatenate the goal inputs -> `Trunk` MLP -> heads (`Q`, or `Advantage` + `Value`, or
//! `Policy` + `Value`). Networks without a Local Notion encoder skip the first three stages and
//! feed the whole observation to the trunk.

use serde::{Deserialize, Serialize};

use crate::seed::fnv1a64;
use thiserror::Error;

/// Layout format version; bump when the meaning of any field or of the flat order changes.
pub const LAYOUT_FORMAT: u32 = 1;

/// Element-wise activation applied after a layer's affine map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// No activation (output layers).
    Identity,
    /// max(0, x); the activation of the LiDAR-spec study, Table 3.
    Relu,
    /// tanh(x).
    Tanh,
}

impl Activation {
    fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
        }
    }

    /// Applies the activation to one value (the exact same function in tch and nalgebra).
    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Relu => x.max(0.0),
            Activation::Tanh => x.tanh(),
        }
    }
}

/// What the network computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetworkKind {
    /// MLP Q-network (LiDAR-spec study §2.4): obs -> trunk -> Q(s, ·).
    MlpQ,
    /// Dueling Q-network (Wang et al. 2016): Q = V + A - mean(A).
    DuelingQ,
    /// MLP actor-critic on the LiDAR-spec study's observations: obs -> trunk -> (logits, value).
    MlpActorCritic,
    /// The point-pairs paper's actor-critic (§2.2, Fig. 1): shuffle -> Local Notion -> MLP ->
    /// (logits, value).
    LocalNotionActorCritic,
}

impl NetworkKind {
    fn name(self) -> &'static str {
        match self {
            NetworkKind::MlpQ => "mlp_q",
            NetworkKind::DuelingQ => "dueling_q",
            NetworkKind::MlpActorCritic => "mlp_actor_critic",
            NetworkKind::LocalNotionActorCritic => "local_notion_actor_critic",
        }
    }

    /// True for Q-networks (outputs are action values), false for actor-critics (logits + value).
    pub fn is_q(self) -> bool {
        matches!(self, NetworkKind::MlpQ | NetworkKind::DuelingQ)
    }
}

/// Where a layer sits in the fixed evaluation order (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Local Notion mini layer: its own weights for every LiDAR pair, shape `[pairs, out, in]`.
    Pair,
    /// Dense layers on the concatenated mini-layer outputs (the point-pairs paper's
    /// `LocalNotion.net`).
    Lidar,
    /// Shared dense layers.
    Trunk,
    /// Q-value head (last layer has `n_actions` outputs).
    Q,
    /// Dueling advantage head (last layer has `n_actions` outputs).
    Advantage,
    /// Value head (last layer has 1 output).
    Value,
    /// Policy head (last layer has `n_actions` logits).
    Policy,
}

impl Stage {
    fn name(self) -> &'static str {
        match self {
            Stage::Pair => "pair",
            Stage::Lidar => "lidar",
            Stage::Trunk => "trunk",
            Stage::Q => "q",
            Stage::Advantage => "advantage",
            Stage::Value => "value",
            Stage::Policy => "policy",
        }
    }
}

/// One affine layer. Dense layers have weight shape `[out, in]` (PyTorch's `nn.Linear` layout,
/// row-major) and bias `[out]`; pair layers have weight `[pairs, out, in]` and bias `[pairs, out]`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LayerSpec {
    /// Unique name; tensors are called `<name>.weight` and `<name>.bias`.
    pub name: String,
    /// Stage of the evaluation order.
    pub stage: Stage,
    /// Weight shape (see above).
    pub shape: Vec<usize>,
    /// Activation after the affine map.
    pub activation: Activation,
}

impl LayerSpec {
    fn dense(stage: Stage, idx: usize, input: usize, out: usize, act: Activation) -> Self {
        Self {
            name: format!("{}.{idx}", stage.name()),
            stage,
            shape: vec![out, input],
            activation: act,
        }
    }

    /// Output width per pair (pair layers) or in total (dense layers).
    pub fn out_dim(&self) -> usize {
        self.shape[self.shape.len() - 2]
    }

    /// Input width per pair (pair layers) or in total (dense layers).
    pub fn in_dim(&self) -> usize {
        self.shape[self.shape.len() - 1]
    }

    /// Bias shape: the weight shape without its last axis.
    pub fn bias_shape(&self) -> Vec<usize> {
        self.shape[..self.shape.len() - 1].to_vec()
    }
}

/// How LiDAR pairs are permuted before the Local Notion mini layers (point-pairs paper §2.2:
/// "previous to this step we added a shuffle layer").
///
/// Which one the paper implies: `per_sample`. The point-pairs paper motivates the layer with the
/// ordering problem of point sets (it cites PointNet, Qi et al. 2017): the network should not rely
/// on the order of the points. A fixed permutation cannot serve that purpose: every pair has its
/// own mini layer, so a fixed permutation only relabels which mini layer reads which pair and the
/// function class is unchanged. Only a fresh permutation per sample forces the network to become
/// insensitive to the order, so that is the paper's intent and the default; `fixed` and `off` exist
/// for ablations. (The point-pairs author's published code has no shuffle layer in the network,
/// `models/a2ci.py`, but its environment shuffles the pairs of the observation at every step,
/// which is the per-sample permutation done before the network instead of inside it.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ShuffleMode {
    /// Pairs are used in sensor order.
    Off,
    /// One permutation, drawn once from `shuffle_seed` ([`crate::policy::permutation`] with key 0).
    Fixed,
    /// A fresh permutation for every sample, a pure function of `shuffle_seed` and the sample's
    /// [`crate::policy::sample_key`] (actor id, env index, step sequence number), so the learner
    /// reproduces exactly the permutation the actor used when it acted.
    #[default]
    PerSample,
}

impl ShuffleMode {
    fn name(self) -> &'static str {
        match self {
            ShuffleMode::Off => "off",
            ShuffleMode::Fixed => "fixed",
            ShuffleMode::PerSample => "per_sample",
        }
    }
}

/// Where the LiDAR pairs are in the observation and how they are shuffled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct LocalNotionSpec {
    /// Index of the first LiDAR value in the observation; pairs are `obs[off + 2i], obs[off + 2i +
    /// 1]`.
    pub lidar_offset: usize,
    /// Number of (x, y) pairs `m`.
    pub n_pairs: usize,
    /// Shuffle layer mode.
    pub shuffle: ShuffleMode,
    /// Seed of the shuffle permutations.
    pub shuffle_seed: u64,
}

impl LocalNotionSpec {
    /// Number of goal inputs: every observation entry outside the LiDAR range, in order.
    pub fn goal_dim(&self, obs_dim: usize) -> usize {
        obs_dim - 2 * self.n_pairs
    }
}

/// What an actor-critic's policy head parameterises.
///
/// `Gaussian` is the continuous policy: the head's `n_actions` outputs are the means of a
/// diagonal Gaussian over the command in *unit* coordinates (each axis of the robot's command
/// box scaled to [-1, 1]), and one more tensor, `policy.log_std` (`[n_actions]`, last in the flat
/// vector), holds its state-independent log standard deviations. A sample is used as drawn for
/// the log-probability and clipped to [-1, 1] only when the env applies it (clipped, not
/// squashed: the log-probability needs no tanh correction and the mean is the greedy command;
/// SB3's PPO does the same by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ActionHead {
    /// `n_actions` logits of a categorical distribution over the discrete actions.
    #[default]
    Categorical,
    /// `n_actions` means of a diagonal Gaussian in unit command coordinates, plus
    /// `policy.log_std`.
    Gaussian,
}

/// Name of the Gaussian policy's log-std tensor (see [`ActionHead::Gaussian`]).
pub const LOG_STD_TENSOR: &str = "policy.log_std";

/// A complete network description. `PartialEq` compares everything, `layout_hash` summarises it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct NetworkLayout {
    /// [`LAYOUT_FORMAT`] at creation.
    pub format: u32,
    /// Network type.
    pub kind: NetworkKind,
    /// Observation width.
    pub obs_dim: usize,
    /// Number of discrete actions, or of command axes under a Gaussian head.
    pub n_actions: usize,
    /// The policy head's distribution (actor-critics; Q-networks are always `categorical`).
    /// Absent in layouts written before continuous policies existed, which were categorical.
    #[serde(default)]
    pub action: ActionHead,
    /// Local Notion encoder (only for `local_notion_actor_critic`).
    pub local_notion: Option<LocalNotionSpec>,
    /// All layers, in flat-vector order (within a stage, in evaluation order).
    pub layers: Vec<LayerSpec>,
}

/// One tensor of the flat vector.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// `<layer>.weight` or `<layer>.bias`.
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Offset of its first element in the flat vector.
    pub offset: usize,
    /// Number of elements.
    pub len: usize,
}

/// A layout that does not describe a computable network.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum LayoutError {
    /// Format version the code does not understand.
    #[error("weight layout format {found} is not supported (this build reads format {expected})")]
    Format {
        /// Version in the layout.
        found: u32,
        /// Version this build writes.
        expected: u32,
    },
    /// Width mismatch between consecutive layers or with the observation.
    #[error("layer '{layer}': expected input width {expected}, shape says {found}")]
    Width {
        /// Layer name.
        layer: String,
        /// Width the previous stage produces.
        expected: usize,
        /// Width in the layer's shape.
        found: usize,
    },
    /// A layer's shape has the wrong rank or a zero dimension.
    #[error("layer '{layer}': bad shape {shape:?} for stage {stage}")]
    Shape {
        /// Layer name.
        layer: String,
        /// The shape.
        shape: Vec<usize>,
        /// The stage name.
        stage: &'static str,
    },
    /// The stages present do not fit the network kind.
    #[error("network kind {kind}: {reason}")]
    Structure {
        /// Kind name.
        kind: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A zero width or a dimension that does not fit.
    #[error("{what} = {value}: {reason}")]
    Dimension {
        /// Which dimension.
        what: &'static str,
        /// Its value.
        value: usize,
        /// Why it is wrong.
        reason: &'static str,
    },
    /// The flat vector has the wrong length.
    #[error("flat weight vector has {found} values, layout needs {expected}")]
    ParamCount {
        /// Values required.
        expected: usize,
        /// Values given.
        found: usize,
    },
}

fn dense_stack(
    layers: &mut Vec<LayerSpec>,
    stage: Stage,
    mut input: usize,
    hidden: &[usize],
    act: Activation,
    out: Option<usize>,
) -> usize {
    for (i, &h) in hidden.iter().enumerate() {
        layers.push(LayerSpec::dense(stage, i, input, h, act));
        input = h;
    }
    if let Some(o) = out {
        layers.push(LayerSpec::dense(
            stage,
            hidden.len(),
            input,
            o,
            Activation::Identity,
        ));
        input = o;
    }
    input
}

/// The policy head (`n_actions` logits) and the value head (one value), both `head_hidden` wide
/// layers then linear, on a trunk of width `trunk`.
fn actor_critic_heads(
    layers: &mut Vec<LayerSpec>,
    trunk: usize,
    head_hidden: &[usize],
    act: Activation,
    n_actions: usize,
) {
    dense_stack(
        layers,
        Stage::Policy,
        trunk,
        head_hidden,
        act,
        Some(n_actions),
    );
    dense_stack(layers, Stage::Value, trunk, head_hidden, act, Some(1));
}

impl NetworkLayout {
    /// MLP Q-network: `hidden` trunk layers with `act`, then a linear layer to `n_actions`
    /// (LiDAR-spec study §2.4: three hidden layers of 256, ReLU, five outputs). With `dueling`,
    /// the trunk is followed by a value and an advantage stream, each `head_hidden` wide layers
    /// then linear.
    pub fn mlp_q(
        obs_dim: usize,
        n_actions: usize,
        hidden: &[usize],
        head_hidden: &[usize],
        act: Activation,
        dueling: bool,
    ) -> Result<Self, LayoutError> {
        let mut layers = Vec::new();
        let t = dense_stack(&mut layers, Stage::Trunk, obs_dim, hidden, act, None);
        let kind = if dueling {
            dense_stack(&mut layers, Stage::Value, t, head_hidden, act, Some(1));
            dense_stack(
                &mut layers,
                Stage::Advantage,
                t,
                head_hidden,
                act,
                Some(n_actions),
            );
            NetworkKind::DuelingQ
        } else {
            dense_stack(&mut layers, Stage::Q, t, head_hidden, act, Some(n_actions));
            NetworkKind::MlpQ
        };
        Self::finish(kind, obs_dim, n_actions, None, layers)
    }

    /// MLP actor-critic on flat observations: trunk, then a policy head and a value head.
    pub fn mlp_actor_critic(
        obs_dim: usize,
        n_actions: usize,
        hidden: &[usize],
        head_hidden: &[usize],
        act: Activation,
    ) -> Result<Self, LayoutError> {
        let mut layers = Vec::new();
        let t = dense_stack(&mut layers, Stage::Trunk, obs_dim, hidden, act, None);
        actor_critic_heads(&mut layers, t, head_hidden, act, n_actions);
        Self::finish(
            NetworkKind::MlpActorCritic,
            obs_dim,
            n_actions,
            None,
            layers,
        )
    }

    /// The point-pairs paper's actor-critic (§2.2, Fig. 1): per-pair mini layers (`pair_hidden`,
    /// each its own weights per pair), their concatenated outputs through `lidar_hidden`,
    /// concatenated with the goal inputs, through `trunk_hidden`, then policy and value heads of
    /// `head_hidden`.
    #[allow(clippy::too_many_arguments)]
    pub fn local_notion(
        obs_dim: usize,
        n_actions: usize,
        spec: LocalNotionSpec,
        pair_hidden: &[usize],
        lidar_hidden: &[usize],
        trunk_hidden: &[usize],
        head_hidden: &[usize],
        act: Activation,
    ) -> Result<Self, LayoutError> {
        if spec.n_pairs == 0 {
            return Err(LayoutError::Dimension {
                what: "n_pairs",
                value: 0,
                reason: "the Local Notion encoder needs at least one LiDAR pair",
            });
        }
        if spec.lidar_offset + 2 * spec.n_pairs > obs_dim {
            return Err(LayoutError::Dimension {
                what: "lidar_offset + 2 * n_pairs",
                value: spec.lidar_offset + 2 * spec.n_pairs,
                reason: "exceeds the observation width",
            });
        }
        if pair_hidden.is_empty() {
            return Err(LayoutError::Dimension {
                what: "pair_hidden.len()",
                value: 0,
                reason: "the Local Notion encoder needs at least one mini layer",
            });
        }
        let m = spec.n_pairs;
        let mut layers = Vec::new();
        let mut input = 2;
        for (i, &h) in pair_hidden.iter().enumerate() {
            layers.push(LayerSpec {
                name: format!("pair.{i}"),
                stage: Stage::Pair,
                shape: vec![m, h, input],
                activation: act,
            });
            input = h;
        }
        let l = dense_stack(
            &mut layers,
            Stage::Lidar,
            m * input,
            lidar_hidden,
            act,
            None,
        );
        let t = dense_stack(
            &mut layers,
            Stage::Trunk,
            l + spec.goal_dim(obs_dim),
            trunk_hidden,
            act,
            None,
        );
        actor_critic_heads(&mut layers, t, head_hidden, act, n_actions);
        Self::finish(
            NetworkKind::LocalNotionActorCritic,
            obs_dim,
            n_actions,
            Some(spec),
            layers,
        )
    }

    fn finish(
        kind: NetworkKind,
        obs_dim: usize,
        n_actions: usize,
        local_notion: Option<LocalNotionSpec>,
        layers: Vec<LayerSpec>,
    ) -> Result<Self, LayoutError> {
        let l = Self {
            format: LAYOUT_FORMAT,
            kind,
            obs_dim,
            n_actions,
            action: ActionHead::Categorical,
            local_notion,
            layers,
        };
        l.validate()?;
        Ok(l)
    }

    /// This actor-critic with a Gaussian policy head instead of the categorical one: the policy
    /// head's outputs become the means over `n_actions` command axes (see [`ActionHead`]).
    pub fn into_gaussian(mut self) -> Result<Self, LayoutError> {
        self.action = ActionHead::Gaussian;
        self.validate()?;
        Ok(self)
    }

    /// True for a continuous (Gaussian) policy.
    pub fn is_gaussian(&self) -> bool {
        self.action == ActionHead::Gaussian
    }

    /// Layers of one stage, in evaluation order.
    pub fn stage(&self, stage: Stage) -> impl Iterator<Item = (usize, &LayerSpec)> {
        self.layers
            .iter()
            .enumerate()
            .filter(move |(_, l)| l.stage == stage)
    }

    /// Checks that the layers chain: every input width equals the previous output width, heads
    /// end in the right widths, and the stages fit the kind. Call on any layout read from outside.
    pub fn validate(&self) -> Result<(), LayoutError> {
        if self.format != LAYOUT_FORMAT {
            return Err(LayoutError::Format {
                found: self.format,
                expected: LAYOUT_FORMAT,
            });
        }
        if self.obs_dim == 0 {
            return Err(LayoutError::Dimension {
                what: "obs_dim",
                value: 0,
                reason: "must be > 0",
            });
        }
        if self.n_actions == 0 {
            return Err(LayoutError::Dimension {
                what: "n_actions",
                value: 0,
                reason: "must be > 0",
            });
        }
        if self.is_gaussian() && self.kind.is_q() {
            return Err(LayoutError::Structure {
                kind: self.kind.name(),
                reason: "a Gaussian policy head needs an actor-critic".into(),
            });
        }
        for l in &self.layers {
            let rank = if l.stage == Stage::Pair { 3 } else { 2 };
            if l.shape.len() != rank || l.shape.contains(&0) {
                return Err(LayoutError::Shape {
                    layer: l.name.clone(),
                    shape: l.shape.clone(),
                    stage: l.stage.name(),
                });
            }
        }
        let kind = self.kind.name();
        let structure = |reason: &str| LayoutError::Structure {
            kind,
            reason: reason.to_string(),
        };
        let check_chain = |stage: Stage, mut width: usize| -> Result<usize, LayoutError> {
            for (_, l) in self.stage(stage) {
                if l.in_dim() != width {
                    return Err(LayoutError::Width {
                        layer: l.name.clone(),
                        expected: width,
                        found: l.in_dim(),
                    });
                }
                width = l.out_dim();
            }
            Ok(width)
        };
        // Stage order within the flat vector must equal the evaluation order.
        let order = |s: Stage| match s {
            Stage::Pair => 0,
            Stage::Lidar => 1,
            Stage::Trunk => 2,
            _ => 3,
        };
        if self
            .layers
            .windows(2)
            .any(|w| order(w[0].stage) > order(w[1].stage))
        {
            return Err(structure(
                "layers must be ordered pair, lidar, trunk, heads",
            ));
        }
        let mut width = self.obs_dim;
        match (&self.local_notion, self.kind) {
            (Some(ln), NetworkKind::LocalNotionActorCritic) => {
                if ln.n_pairs == 0 || ln.lidar_offset + 2 * ln.n_pairs > self.obs_dim {
                    return Err(LayoutError::Dimension {
                        what: "lidar_offset + 2 * n_pairs",
                        value: ln.lidar_offset + 2 * ln.n_pairs,
                        reason: "must be in 2..=obs_dim",
                    });
                }
                let mut w = 2;
                let mut any = false;
                for (_, l) in self.stage(Stage::Pair) {
                    any = true;
                    if l.shape[0] != ln.n_pairs || l.in_dim() != w {
                        return Err(LayoutError::Width {
                            layer: l.name.clone(),
                            expected: w,
                            found: l.in_dim(),
                        });
                    }
                    w = l.out_dim();
                }
                if !any {
                    return Err(structure("needs at least one pair layer"));
                }
                width = check_chain(Stage::Lidar, ln.n_pairs * w)? + ln.goal_dim(self.obs_dim);
            }
            (None, NetworkKind::LocalNotionActorCritic) => {
                return Err(structure("needs a local_notion section"));
            }
            (Some(_), _) => {
                return Err(structure(
                    "only local_notion_actor_critic has a local_notion section",
                ))
            }
            (None, _) => {
                if self.stage(Stage::Pair).next().is_some()
                    || self.stage(Stage::Lidar).next().is_some()
                {
                    return Err(structure("pair/lidar layers need a local_notion section"));
                }
            }
        }
        let trunk = check_chain(Stage::Trunk, width)?;
        let heads: &[(Stage, usize)] = match self.kind {
            NetworkKind::MlpQ => &[(Stage::Q, self.n_actions)],
            NetworkKind::DuelingQ => &[(Stage::Value, 1), (Stage::Advantage, self.n_actions)],
            _ => &[(Stage::Policy, self.n_actions), (Stage::Value, 1)],
        };
        for &(stage, want) in heads {
            if self.stage(stage).next().is_none() {
                return Err(structure(&format!("missing the {} head", stage.name())));
            }
            let out = check_chain(stage, trunk)?;
            if out != want {
                return Err(structure(&format!(
                    "{} head ends with {out} outputs, needs {want}",
                    stage.name()
                )));
            }
        }
        let allowed = |s: Stage| {
            matches!(s, Stage::Pair | Stage::Lidar | Stage::Trunk) || heads.iter().any(|h| h.0 == s)
        };
        if let Some(l) = self.layers.iter().find(|l| !allowed(l.stage)) {
            return Err(structure(&format!(
                "layer '{}' has stage {} which this kind does not use",
                l.name,
                l.stage.name()
            )));
        }
        let mut names: Vec<&str> = self.layers.iter().map(|l| l.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(structure(&format!("duplicate layer name '{}'", w[0])));
        }
        Ok(())
    }

    /// Every tensor of the flat vector in order: for each layer, weight then bias; then a
    /// Gaussian head's `policy.log_std`.
    pub fn tensors(&self) -> Vec<TensorSpec> {
        let mut out = Vec::with_capacity(2 * self.layers.len());
        let mut offset = 0;
        for l in &self.layers {
            for (suffix, shape) in [("weight", l.shape.clone()), ("bias", l.bias_shape())] {
                let len = shape.iter().product();
                out.push(TensorSpec {
                    name: format!("{}.{suffix}", l.name),
                    shape,
                    offset,
                    len,
                });
                offset += len;
            }
        }
        if self.is_gaussian() {
            out.push(TensorSpec {
                name: LOG_STD_TENSOR.into(),
                shape: vec![self.n_actions],
                offset,
                len: self.n_actions,
            });
        }
        out
    }

    /// Length of the flat weight vector.
    pub fn n_params(&self) -> usize {
        self.tensors().iter().map(|t| t.len).sum()
    }

    /// The canonical one-line description hashed by [`Self::layout_hash`]. Field order and
    /// spelling are fixed here (not by serde) so the hash does not change with serializer details.
    pub fn canonical_string(&self) -> String {
        let mut s = format!(
            "navfleet-layout/{};kind={};obs={};actions={}",
            self.format,
            self.kind.name(),
            self.obs_dim,
            self.n_actions
        );
        if let Some(ln) = &self.local_notion {
            s += &format!(
                ";ln(off={},pairs={},shuffle={},seed={})",
                ln.lidar_offset,
                ln.n_pairs,
                ln.shuffle.name(),
                ln.shuffle_seed
            );
        }
        // Only a Gaussian head adds to the string, so every categorical layout keeps its hash.
        if self.is_gaussian() {
            s += ";head=gaussian";
        }
        for l in &self.layers {
            let shape: Vec<String> = l.shape.iter().map(|d| d.to_string()).collect();
            s += &format!(
                ";{}:{}[{}]{}",
                l.name,
                l.stage.name(),
                shape.join("x"),
                l.activation.name()
            );
        }
        s
    }

    /// FNV-1a 64 over [`Self::canonical_string`]: stable across builds and platforms, cheap to
    /// compare in every weights message (no external hash crate; std's hasher is not stable).
    pub fn layout_hash(&self) -> u64 {
        fnv1a64(self.canonical_string().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_001_mlp_has_expected_param_count() {
        let l =
            NetworkLayout::mlp_q(12, 5, &[256, 256, 256], &[], Activation::Relu, false).unwrap();
        let expected = (12 * 256 + 256) + 2 * (256 * 256 + 256) + (256 * 5 + 5);
        assert_eq!(l.n_params(), expected);
        let t = l.tensors();
        assert_eq!(t[0].name, "trunk.0.weight");
        assert_eq!(t[0].shape, vec![256, 12]);
        assert_eq!(t.last().unwrap().name, "q.0.bias");
    }

    #[test]
    fn hash_is_stable_and_sensitive() {
        let a = NetworkLayout::mlp_q(12, 5, &[64, 64], &[], Activation::Relu, false).unwrap();
        let b = NetworkLayout::mlp_q(12, 5, &[64, 64], &[], Activation::Tanh, false).unwrap();
        assert_eq!(a.layout_hash(), a.clone().layout_hash());
        assert_ne!(a.layout_hash(), b.layout_hash());
    }

    #[test]
    fn local_notion_widths_chain() {
        let spec = LocalNotionSpec {
            lidar_offset: 0,
            n_pairs: 5,
            shuffle: ShuffleMode::PerSample,
            shuffle_seed: 1,
        };
        let l = NetworkLayout::local_notion(
            12,
            4,
            spec,
            &[2, 4],
            &[32, 16],
            &[32, 16],
            &[8],
            Activation::Relu,
        )
        .unwrap();
        assert_eq!(l.layers[0].shape, vec![5, 2, 2]);
        assert_eq!(l.layers[1].shape, vec![5, 4, 2]);
        assert_eq!(l.layers[2].shape, vec![32, 20]);
        // Trunk input = lidar output 16 + goal 2.
        assert_eq!(l.stage(Stage::Trunk).next().unwrap().1.shape, vec![32, 18]);
    }

    #[test]
    fn a_gaussian_head_adds_its_log_std_last_and_changes_the_hash() {
        let c = NetworkLayout::mlp_actor_critic(6, 2, &[8], &[], Activation::Tanh).unwrap();
        let g = c.clone().into_gaussian().unwrap();
        assert_eq!(g.n_params(), c.n_params() + 2);
        let t = g.tensors();
        let last = t.last().unwrap();
        assert_eq!((last.name.as_str(), last.len), (LOG_STD_TENSOR, 2));
        assert_eq!(last.offset, c.n_params());
        assert_ne!(g.layout_hash(), c.layout_hash());
        assert!(!c.canonical_string().contains("gaussian"));
        let q = NetworkLayout::mlp_q(6, 2, &[8], &[], Activation::Relu, false).unwrap();
        assert!(matches!(
            q.into_gaussian(),
            Err(LayoutError::Structure { .. })
        ));
        // A layout serialised before the field existed reads as categorical.
        let mut v = serde_json::to_value(&c).unwrap();
        v.as_object_mut().unwrap().remove("action");
        let back: NetworkLayout = serde_json::from_value(v).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn tampered_layout_is_rejected() {
        let mut l = NetworkLayout::mlp_q(12, 5, &[8], &[], Activation::Relu, false).unwrap();
        l.layers[1].shape = vec![5, 9];
        assert!(matches!(l.validate(), Err(LayoutError::Width { .. })));
        let mut l2 = NetworkLayout::mlp_q(12, 5, &[8], &[], Activation::Relu, false).unwrap();
        l2.format = 99;
        assert!(matches!(
            l2.validate(),
            Err(LayoutError::Format { found: 99, .. })
        ));
    }
}
