//! `[learner.a2c]`: the advantage actor-critic settings (the point-pairs paper's algorithm,
//! batched into segments, with optional V-trace).

use serde::{Deserialize, Serialize};

use super::invalid::{count, non_negative, positive, unit, InvalidValue};

/// How A2C treats the step that ends an episode in a terminal state (collision or reach).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TerminalAdvantage {
    /// The usual estimate, `r - V(s)`, and the value is trained towards `r`. Default.
    #[default]
    Baseline,
    /// The point-pairs paper's published code (`algorithms/a2ci.py`: `advantage = reward +
    /// (1 - done) * (gamma * V(s') - V(s))`): the advantage is `r` alone, with no baseline, and
    /// that step gives the value no gradient. Biased; offered to reproduce the paper, see
    /// docs/results/pointpairs-a2c.md.
    Reward,
}

/// Largest `learner.a2c.n_steps`: segments of more than 1000 steps hold one env's data for that
/// long before any update, and the batch is T x B transitions.
pub const MAX_N_STEPS: u64 = 1000;

/// Largest `learner.a2c.batch_segments`: 4096 segments, the most envs one actor has
/// (`actor.num_envs`).
pub const MAX_BATCH_SEGMENTS: u64 = 4096;

/// Largest `learner.a2c.max_ready_batches`: 1024 batches waiting is far staler data than
/// on-policy training can use.
pub const MAX_READY_BATCHES: u64 = 1024;

/// A2C hyperparameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct A2cConfig {
    /// Adam learning rate, per update. Default 1e-4.
    pub lr: f64,
    /// Adam epsilon (denominator guard, dimensionless). Default 1e-5.
    pub adam_eps: f64,
    /// Discount factor per env step, in [0, 1]. Default 0.999.
    pub gamma: f64,
    /// Segment length T, env steps per segment (the n of n-step returns), 1..=[`MAX_N_STEPS`].
    /// Default 5.
    pub n_steps: usize,
    /// Segments per update B, segments (the update batch is [T, B]), 1..=[`MAX_BATCH_SEGMENTS`].
    /// Default 16.
    pub batch_segments: usize,
    /// Value-loss coefficient (dimensionless weight in the total loss). Default 0.5.
    pub value_coef: f64,
    /// Entropy-bonus coefficient (dimensionless weight in the total loss). Default 0.01.
    pub entropy_coef: f64,
    /// Global gradient L2-norm clip. Default 0.5.
    pub max_grad_norm: f64,
    /// Complete segments kept waiting, in batches of `batch_segments`: at most
    /// `max_ready_batches * batch_segments` segments; beyond that the oldest are dropped (and
    /// counted), because on-policy data loses value with age. 1..=[`MAX_READY_BATCHES`]. Default
    /// 8.
    pub max_ready_batches: usize,
    /// V-trace off-policy correction (IMPALA, Espeholt et al. 2018). Default false.
    pub vtrace: bool,
    /// V-trace rho-bar, the truncation of the importance weight in the target (a ratio).
    /// Default 1.0.
    pub rho_bar: f64,
    /// V-trace c-bar, the truncation of the trace (a ratio). Default 1.0.
    pub c_bar: f64,
    /// Advantage of a step that ends the episode in a terminal state. Default `baseline`.
    pub terminal_advantage: TerminalAdvantage,
    /// Strict on-policy lock-step (the point-pairs paper's own loop): after every update the
    /// actors wait for the new weights before they step again, and the learner allows only one
    /// batch of env steps (`n_steps * batch_segments`) per update, so every segment is trained
    /// on by the version that acted it (policy lag 0 with one actor and one world; with more
    /// actors or worlds an actor may overshoot by one vector step, which the next batch trains
    /// on one version late). Needs `learner.publish_every_updates = 1` and `actor.pace = true`.
    /// Default false.
    pub lock_step: bool,
}

impl Default for A2cConfig {
    fn default() -> Self {
        Self {
            // Point-pairs paper, Fig. 2 caption: "A2C trained with lr = 1e-4 and gamma = 0.999".
            lr: 1e-4,
            gamma: 0.999,
            // Common for A2C with Adam; PyTorch's 1e-8 can blow up steps when the second moment
            // is tiny.
            adam_eps: 1e-5,
            // A3C/A2C's usual 5-step segments (Mnih et al. 2016); the paper's code updates after
            // every step (T = 1), which is very noisy.
            n_steps: 5,
            // 16 segments of 5 steps = 80 transitions per update, each segment from one env.
            batch_segments: 16,
            // SB3 A2C's `vf_coef`, `ent_coef` (0.0 there; 0.01 as in A3C keeps the policy from
            // collapsing early) and `max_grad_norm`.
            value_coef: 0.5,
            entropy_coef: 0.01,
            max_grad_norm: 0.5,
            // 8 batches = 128 segments = 640 transitions: enough to ride out one slow update,
            // few enough that what is trained on stays close to the current policy.
            max_ready_batches: 8,
            // Off, as in plain A2C; with it on, IMPALA's rho-bar = c-bar = 1.
            vtrace: false,
            rho_bar: 1.0,
            c_bar: 1.0,
            // The unbiased textbook estimate; `reward` reproduces the paper's code.
            terminal_advantage: TerminalAdvantage::Baseline,
            // Off: the fleet's actors keep stepping while the learner updates (small lag).
            lock_step: false,
        }
    }
}

impl A2cConfig {
    /// Checks every value (keys `learner.a2c.*`); the first offending key wins.
    pub(crate) fn validate(&self) -> Result<(), InvalidValue> {
        positive("learner.a2c.lr", self.lr)?;
        positive("learner.a2c.adam_eps", self.adam_eps)?;
        unit("learner.a2c.gamma", self.gamma)?;
        count("learner.a2c.n_steps", self.n_steps as u64, 1, MAX_N_STEPS)?;
        let b = self.batch_segments as u64;
        count("learner.a2c.batch_segments", b, 1, MAX_BATCH_SEGMENTS)?;
        non_negative("learner.a2c.value_coef", self.value_coef)?;
        non_negative("learner.a2c.entropy_coef", self.entropy_coef)?;
        positive("learner.a2c.max_grad_norm", self.max_grad_norm)?;
        let r = self.max_ready_batches as u64;
        count("learner.a2c.max_ready_batches", r, 1, MAX_READY_BATCHES)?;
        positive("learner.a2c.rho_bar", self.rho_bar)?;
        positive("learner.a2c.c_bar", self.c_bar)
    }
}
