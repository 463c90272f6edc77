//! The `[run]`, `[actor]`, `[eval]` and `[supervise]` sections of a run config: their keys,
//! documented defaults and maxima, and the one target rule the launcher and the learner share.
//! (Validation of the whole run, which checks them with the other sections, is `run.rs`'s.)

use serde::{Deserialize, Serialize};

/// Run-level settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunSection {
    /// Name used for the run directory and the iceoryx2 prefix. Default "navfleet".
    pub name: String,
    /// Root seed; every env, actor and the learner derive their seeds from it. Default 1.
    pub seed: u64,
    /// Stop after this many env steps (received by the learner). Default 0 = no limit.
    pub max_env_steps: u64,
    /// Stop once the learner has received this many finished training episodes (counted by the
    /// current learner incarnation; the point-pairs paper trains 1000 in Fig. 2b). Default 0 = no
    /// limit.
    pub max_episodes: u64,
    /// Stop after this many seconds of wall-clock, at most [`crate::config::MAX_SECONDS`] (one
    /// year). Default 0 = no limit.
    pub max_seconds: f64,
    /// Stop once a periodic evaluation reaches this success rate in [0, 1]. Default 0 = off.
    pub target_success: f64,
    /// Also require the mean length of the last 100 training episodes to be at least this (the
    /// LiDAR-spec study's saturation criterion, Fig. 3) before `target_success` stops the run.
    /// Default 0.
    pub target_episode_len: f64,
    /// Largest number of concurrent actors the run's services accept, 1..=[`MAX_ACTORS`].
    /// Default 64.
    pub max_actors: u32,
}

/// Largest `run.max_actors`: `navfleet_protocol::MAX_ACKS`, the entries of one receipt (acks)
/// record. An actor beyond it would never see its delivered batches acknowledged and would report
/// them as dropped. Repeated here because `navfleet-core` does not depend on the protocol crate;
/// the protocol crate's tests pin the two together.
pub const MAX_ACTORS: u32 = 160;

/// Largest `actor.num_envs`: 4096 worlds already take over a second per vectorized step on the
/// 2-core machines, and the batched forward pass is sized by it.
pub const MAX_NUM_ENVS: usize = 4096;

/// Largest `eval.targets`, `eval.max_steps_per_target` and `eval.max_attempts`: 1,000,000 keeps
/// one evaluation's step count (targets x steps) within u64 and a trajectory log within memory.
pub const MAX_EVAL_COUNT: u32 = 1_000_000;

impl RunSection {
    /// Whether an evaluation's success rate and the training episodes' mean length meet the
    /// run's target (`target_success`, qualified by `target_episode_len`): never when the target
    /// is off or a value is unknown (NaN). The one rule for the launcher, which stops the run on
    /// it, and the learner, which keeps the weights that met it, so the two cannot disagree.
    pub fn target_met(&self, eval_success: f64, ep_len: f64) -> bool {
        self.target_success > 0.0
            && eval_success >= self.target_success
            && (self.target_episode_len <= 0.0 || ep_len >= self.target_episode_len)
    }
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            name: "navfleet".into(),
            seed: 1,
            max_env_steps: 0,
            max_episodes: 0,
            max_seconds: 0.0,
            target_success: 0.0,
            target_episode_len: 0.0,
            max_actors: 64,
        }
    }
}

/// Actor process settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActorConfig {
    /// Worlds stepped per actor process (the vectorized env width K). Default 32: large enough
    /// that the batched forward pass amortises its per-call cost, small enough that a batch of
    /// transitions leaves the actor within a few ms (see docs/benchmarks.md).
    pub num_envs: usize,
    /// Transitions per message, 1..=64 (`navfleet_protocol::MAX_BATCH`, the message's fixed
    /// array). Default 64.
    pub batch_len: usize,
    /// A batch that finds the learner's queue full is retried this long before it counts as
    /// dropped, ms, 0..=[`crate::config::MAX_MS`] (0: dropped at once). Default 2000.
    pub send_timeout_ms: u64,
    /// Counters publication interval, ms, 1..=[`crate::config::MAX_MS`]. Default 500.
    pub counters_interval_ms: u64,
    /// How long a starting actor waits for the learner's announcement, ms,
    /// 1..=[`crate::config::MAX_MS`] (0 would make every actor fail to join). Default 60000 (the
    /// learner loads libtorch first).
    pub join_timeout_ms: u64,
    /// Follow the learner's pacing signal (pause while the learner is behind its replay ratio).
    /// Default true: with 2 cores shared by actors and learner, unpaced actors take the CPU the
    /// learner needs and generate data it never trains on. `launcher bench` ignores pacing.
    pub pace: bool,
}

impl Default for ActorConfig {
    fn default() -> Self {
        Self {
            num_envs: 32,
            batch_len: 64,
            send_timeout_ms: 2000,
            counters_interval_ms: 500,
            join_timeout_ms: 60_000,
            pace: true,
        }
    }
}

/// Periodic evaluation during training (LiDAR-spec study §3.2 protocol, greedy policy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Seconds between evaluations, at most [`crate::config::MAX_SECONDS`]; 0 disables periodic
    /// evaluation. Default 10.
    pub interval_s: f64,
    /// Targets per evaluation, 1..=[`MAX_EVAL_COUNT`]. Default 100 (LiDAR-spec study §3.2).
    pub targets: u32,
    /// Steps without reaching the current target before a restart, 1..=[`MAX_EVAL_COUNT`].
    /// Default 600 (LiDAR-spec study §3.2).
    pub max_steps_per_target: u32,
    /// Do not evaluate before the learner has received this many env steps. Default 20000.
    pub min_env_steps: u64,
    /// Give up an evaluation after this many attempts (success is then targets / attempts
    /// below 100%), so a poor early policy cannot stall evaluation for minutes,
    /// 1..=[`MAX_EVAL_COUNT`]. Default 300.
    pub max_attempts: u32,
    /// Greedy episodes under the training env's own rules (its `episode.max_steps`, a collision
    /// ends one) run after each evaluation, 0..=[`MAX_EVAL_COUNT`]; their mean length is the
    /// saturation criterion's (LiDAR-spec study Fig. 3) measured without exploration
    /// (`greedy_ep_len` in evals.jsonl). Default 0 (off).
    pub greedy_episodes: u32,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            interval_s: 10.0,
            targets: 100,
            max_steps_per_target: 600,
            min_env_steps: 20_000,
            max_attempts: 300,
            greedy_episodes: 0,
        }
    }
}

/// How the launcher supervises its children (`[supervise]`): restarts, their budgets, and the
/// heartbeat watchdog.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SuperviseConfig {
    /// A child whose counters record has not changed for this many seconds is taken as hung:
    /// killed and restarted (the learner from its latest checkpoint). 0 = no watchdog; else in
    /// [1, [`crate::config::MAX_SECONDS`]]. Default 30 (above the longest checkpoint write of
    /// a default run by two orders of magnitude).
    pub heartbeat_timeout_s: f64,
    /// Seconds a freshly started child may take before its first counters record (setup:
    /// libtorch start-up, resuming a checkpoint with a large replay buffer), in
    /// [1, [`crate::config::MAX_SECONDS`]]. Default 120.
    pub startup_timeout_s: f64,
    /// Learner restarts the run allows (each resumes from the latest usable checkpoint); one
    /// more failure fails the run. In 0..=1000; default 5.
    pub learner_restarts: u32,
    /// Restarts allowed per actor id over the run, in 0..=1,000,000; default 1000.
    pub actor_restarts: u32,
    /// Failures in a row without progress (a process that exits or hangs before its first
    /// counters record: an actor that never joined the run, a learner that never finished its
    /// setup) that fail the run, whatever budget is left: a child that cannot start must not
    /// restart forever. In 1..=1000; default 5.
    pub failures_in_a_row: u32,
}

/// Largest `supervise.learner_restarts`.
pub const MAX_LEARNER_RESTARTS: u64 = 1000;
/// Largest `supervise.actor_restarts`.
pub const MAX_ACTOR_RESTARTS: u64 = 1_000_000;

impl Default for SuperviseConfig {
    fn default() -> Self {
        Self {
            heartbeat_timeout_s: 30.0,
            startup_timeout_s: 120.0,
            learner_restarts: 5,
            actor_restarts: 1000,
            failures_in_a_row: 5,
        }
    }
}
