//! What a transition record must satisfy before the learner stages it: the borrowed record as it
//! arrives, the run's bounds (actor ids, env indices, observation width, action count, value
//! magnitude), the reasons a record is refused, and the per-reason refusal counters. Pure (no
//! libtorch), so the fuzz targets check exactly the rules the learner applies.

use std::sync::atomic::{AtomicU64, Ordering};

use thiserror::Error;

/// One transition as it arrives from an actor (borrowed; nothing is copied until staged).
#[derive(Debug, Clone, Copy)]
pub struct TransitionRef<'a> {
    /// Actor process index.
    pub actor_id: u32,
    /// Env index within the actor's vectorised env.
    pub env_index: u32,
    /// Per-(actor, env) step sequence number, +1 per env step; a gap means lost transitions.
    pub seq: u64,
    /// Weight version the actor acted with.
    pub policy_version: u64,
    /// Observation before the action, `obs_dim` values.
    pub obs: &'a [f32],
    /// Action taken.
    pub action: u32,
    /// The unit-coordinate command a Gaussian policy drew (zeros under a discrete policy).
    pub command: [f32; 2],
    /// Reward received.
    pub reward: f32,
    /// The episode ended in a terminal state (collision, goal): no bootstrap.
    pub terminated: bool,
    /// The episode was cut by the time limit: bootstrap from `next_obs`.
    pub truncated: bool,
    /// The true successor observation (the final observation at episode end, not the reset one).
    pub next_obs: &'a [f32],
    /// log pi_behaviour(action | obs) under the acting policy (V-trace needs it).
    pub behaviour_log_prob: f32,
}

/// Why a record was refused at ingest; every refusal is counted under one reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RefusalReason {
    /// `actor_id` is not below `run.max_actors`.
    ActorId,
    /// `env_index` is not below the actor's `actor.num_envs`.
    EnvIndex,
    /// `obs` or `next_obs` does not have `obs_dim` values.
    ObsWidth,
    /// An observation value is non-finite or above `learner.guard.max_abs_value`.
    Obs,
    /// A successor-observation value is non-finite or above the bound.
    NextObs,
    /// The reward is non-finite or above the bound.
    Reward,
    /// The action is not below the run's action count.
    Action,
    /// The behaviour log-probability is non-finite, above the bound, or above 0 (a probability
    /// is at most 1; [`LOG_PROB_TOLERANCE`] allows for rounding).
    LogProb,
    /// Flags other than `terminated` and `truncated`, or both at once (they exclude each other).
    Flags,
}

impl RefusalReason {
    /// Every reason, in the order metrics list them.
    pub const ALL: [RefusalReason; 9] = [
        Self::ActorId,
        Self::EnvIndex,
        Self::ObsWidth,
        Self::Obs,
        Self::NextObs,
        Self::Reward,
        Self::Action,
        Self::LogProb,
        Self::Flags,
    ];

    /// The reason's name in metrics, summaries and messages (the field it is about).
    pub fn name(self) -> &'static str {
        match self {
            Self::ActorId => "actor_id",
            Self::EnvIndex => "env_index",
            Self::ObsWidth => "obs_width",
            Self::Obs => "obs",
            Self::NextObs => "next_obs",
            Self::Reward => "reward",
            Self::Action => "action",
            Self::LogProb => "log_prob",
            Self::Flags => "flags",
        }
    }

    /// Position in [`Self::ALL`] (the slot of its counter).
    pub fn index(self) -> usize {
        Self::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// How far above 0 a behaviour log-probability may be from rounding (`ln(1 - eps + eps / A)`
/// in f32 can come out a few ulps above 0).
pub const LOG_PROB_TOLERANCE: f32 = 1e-4;

/// What the run allows in an ingested record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IngestBounds {
    /// Observation width.
    pub obs_dim: usize,
    /// Number of actions.
    pub n_actions: usize,
    /// `run.max_actors`: actor ids are below it.
    pub max_actors: u32,
    /// `actor.num_envs`: env indices are below it.
    pub num_envs: u32,
    /// `learner.guard.max_abs_value`: the largest |value| of observations, rewards and
    /// log-probabilities.
    pub max_abs_value: f32,
    /// The policy is continuous (Gaussian): its behaviour log-probability is a log-density,
    /// which may be above 0.
    pub continuous: bool,
}

impl IngestBounds {
    /// The learner's own dimensions with the guard's magnitude bound; actor ids and env
    /// indices unrestricted until `Learner::restrict_ingest`.
    pub fn for_learner(
        obs_dim: usize,
        n_actions: usize,
        guard: &crate::config::GuardConfig,
    ) -> Self {
        Self {
            obs_dim,
            n_actions,
            max_actors: u32::MAX,
            num_envs: u32::MAX,
            max_abs_value: guard.max_abs_value as f32,
            continuous: false,
        }
    }
}

/// A record that cannot be ingested.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum IngestError {
    /// A field breaks the run's bounds.
    #[error("actor {actor_id} env {env_index} seq {seq}: refused ({}): {detail}", reason.name())]
    Invalid {
        /// Actor.
        actor_id: u32,
        /// Env.
        env_index: u32,
        /// Sequence number.
        seq: u64,
        /// Which rule.
        reason: RefusalReason,
        /// The offending value and the bound.
        detail: String,
    },
    /// The staging buffer is full (the learner is not draining); the record was dropped.
    #[error("staging buffer full ({capacity} records): transition dropped")]
    Full {
        /// The limit.
        capacity: usize,
    },
}

impl IngestError {
    /// The refusal reason, `None` for a full buffer.
    pub fn reason(&self) -> Option<RefusalReason> {
        match self {
            Self::Invalid { reason, .. } => Some(*reason),
            Self::Full { .. } => None,
        }
    }
}

/// Refusal counts per reason (cumulative).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RefusalCounts(pub [u64; RefusalReason::ALL.len()]);

impl RefusalCounts {
    /// All refusals.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// Refusals for `r`.
    pub fn get(&self, r: RefusalReason) -> u64 {
        self.0[r.index()]
    }

    /// Every reason's count under `rejected_<name>` (the fields of metrics.jsonl).
    pub fn by_name(&self) -> std::collections::BTreeMap<String, u64> {
        RefusalReason::ALL
            .iter()
            .map(|r| (format!("rejected_{}", r.name()), self.get(*r)))
            .collect()
    }

    /// The non-zero counts as `name=count` joined by commas, or "none" (summary lines).
    pub fn breakdown(&self) -> String {
        let parts: Vec<String> = RefusalReason::ALL
            .iter()
            .filter(|r| self.get(**r) > 0)
            .map(|r| format!("{}={}", r.name(), self.get(*r)))
            .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(",")
        }
    }
}

/// Thread-safe refusal counters, one per reason.
#[derive(Debug, Default)]
pub struct Refusals([AtomicU64; RefusalReason::ALL.len()]);

impl Refusals {
    /// Counts `n` refusals for `r`.
    pub fn count(&self, r: RefusalReason, n: u64) {
        self.0[r.index()].fetch_add(n, Ordering::Relaxed);
    }

    /// The counts so far.
    pub fn snapshot(&self) -> RefusalCounts {
        let mut c = RefusalCounts::default();
        for (dst, src) in c.0.iter_mut().zip(&self.0) {
            *dst = src.load(Ordering::Relaxed);
        }
        c
    }
}

/// `Ok` if every value is finite and at most `max` in magnitude.
fn in_range(values: &[f32], max: f32) -> Result<(), (usize, f32)> {
    match values
        .iter()
        .position(|v| !(v.is_finite() && v.abs() <= max))
    {
        None => Ok(()),
        Some(i) => Err((i, values[i])),
    }
}

/// Checks one record against the run: actor id and env index in range, both observations
/// `obs_dim` wide with every value finite and within `max_abs_value`, the reward and the command
/// likewise, the action below `n_actions`, the behaviour log-probability finite, within the bound
/// and <= 0 (a continuous policy's log-density may be above 0),
/// `terminated` and `truncated` not both set. The first broken rule is the reason.
pub fn validate(t: &TransitionRef<'_>, b: &IngestBounds) -> Result<(), IngestError> {
    let refuse = |reason, detail: String| IngestError::Invalid {
        actor_id: t.actor_id,
        env_index: t.env_index,
        seq: t.seq,
        reason,
        detail,
    };
    if t.actor_id >= b.max_actors {
        return Err(refuse(
            RefusalReason::ActorId,
            format!(
                "actor_id {} not below run.max_actors = {}",
                t.actor_id, b.max_actors
            ),
        ));
    }
    if t.env_index >= b.num_envs {
        return Err(refuse(
            RefusalReason::EnvIndex,
            format!(
                "env_index {} not below actor.num_envs = {}",
                t.env_index, b.num_envs
            ),
        ));
    }
    for (field, s) in [("obs", t.obs), ("next_obs", t.next_obs)] {
        if s.len() != b.obs_dim {
            return Err(refuse(
                RefusalReason::ObsWidth,
                format!("{field} has {} values, obs_dim is {}", s.len(), b.obs_dim),
            ));
        }
    }
    let max = b.max_abs_value;
    for (reason, field, s) in [
        (RefusalReason::Obs, "obs", t.obs),
        (RefusalReason::NextObs, "next_obs", t.next_obs),
    ] {
        if let Err((i, v)) = in_range(s, max) {
            return Err(refuse(
                reason,
                format!("{field}[{i}] = {v} (must be finite, |v| <= learner.guard.max_abs_value = {max})"),
            ));
        }
    }
    if in_range(&[t.reward], max).is_err() {
        return Err(refuse(
            RefusalReason::Reward,
            format!(
                "reward {} (must be finite, |v| <= learner.guard.max_abs_value = {max})",
                t.reward
            ),
        ));
    }
    if t.action as usize >= b.n_actions {
        return Err(refuse(
            RefusalReason::Action,
            format!("action {} not below {} actions", t.action, b.n_actions),
        ));
    }
    if let Err((i, v)) = in_range(&t.command, max) {
        return Err(refuse(
            RefusalReason::Action,
            format!(
                "command[{i}] = {v} (must be finite, |v| <= learner.guard.max_abs_value = {max})"
            ),
        ));
    }
    let lp = t.behaviour_log_prob;
    let top = if b.continuous {
        max
    } else {
        LOG_PROB_TOLERANCE
    };
    if !(lp.abs() <= max && lp <= top) {
        let kind = if b.continuous {
            "a log-density: finite"
        } else {
            "finite, <= 0 and"
        };
        return Err(refuse(
            RefusalReason::LogProb,
            format!("behaviour_log_prob {lp} (must be {kind} >= -{max})"),
        ));
    }
    if t.terminated && t.truncated {
        return Err(refuse(
            RefusalReason::Flags,
            "terminated and truncated both set".into(),
        ));
    }
    Ok(())
}
