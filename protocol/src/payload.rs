//! The `#[repr(C)]` zero-copy payloads that cross process boundaries, one struct per message kind.
//!
//! Rules (checked by tests in this file): every type is `#[repr(C)]`, derives `ZeroCopySend`, carries
//! an explicit `#[type_name]` that names its layout version, and holds no heap types. A layout change
//! must change the type name *and* bump [`crate::PROTOCOL_VERSION`], so an old peer gets a clear
//! refusal instead of misreading bytes.
//!
//! Every message kind starts with `mac`, the keyed MAC of everything after it (and of the slice
//! payload, for transitions and weights) under the run's secret ([`crate::auth`]). It is the
//! first field so that fields appended at the end of a struct never move it.
//!
//! Every type also derives zerocopy's `IntoBytes` and `FromBytes`: the derives refuse to compile
//! a layout with padding or with a field for which some bit pattern is invalid, so the MAC, the
//! bridge's frames and the fuzz targets view records as bytes, and read them back from untrusted
//! bytes, without `unsafe` in this workspace.

use crate::auth::Mac;
use iceoryx2::prelude::*;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Largest number of transitions in one [`TransitionBatchHeader`]. Batching amortises the per-message
/// cost of iceoryx2 (about 200 ns to loan and send) and of the learner's wake-up.
pub const MAX_BATCH: usize = 64;

/// [`TransitionMeta::flags`] bit: the episode ended in a terminal state (a collision, or reaching
/// the goal where that ends the episode). The learner must not bootstrap from `next_obs`.
pub const FLAG_TERMINATED: u32 = 1;
/// [`TransitionMeta::flags`] bit: the episode was cut by the step limit. The learner *must*
/// bootstrap from `next_obs`; the state itself was not terminal.
pub const FLAG_TRUNCATED: u32 = 2;

/// Everything about one transition except its two observations (which travel in the slice
/// payload, see [`TransitionBatchHeader`]).
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.TransitionMeta.v2")]
#[repr(C)]
pub struct TransitionMeta {
    /// Per-env step sequence number: the actor's `n`-th step of that env since the actor started
    /// (it does not reset at episode ends). Gaps mean lost or dropped transitions.
    pub seq: u64,
    /// Version of the weights that chose `action` (for policy lag and off-policy correction).
    pub policy_version: u64,
    /// Index of the env inside the actor's vectorized env.
    pub env_index: u32,
    /// Discrete action taken.
    pub action: u32,
    /// Reward received for the step.
    pub reward: f32,
    /// log pi_behaviour(action | obs) under the acting policy. For epsilon-greedy (DQN) this is
    /// log(1 - eps + eps/A) for the greedy action and log(eps/A) otherwise.
    pub behaviour_log_prob: f32,
    /// [`FLAG_TERMINATED`] | [`FLAG_TRUNCATED`].
    pub flags: u32,
    /// Explicit padding so the layout has no implicit holes.
    pub _reserved: u32,
    /// The continuous command a Gaussian policy drew, in unit coordinates and before the
    /// env clipped it to its box (the behaviour log-probability is this sample's density);
    /// zeros under a discrete policy, whose choice is `action`.
    pub command: [f32; 2],
}

impl TransitionMeta {
    /// Whether the episode ended in a terminal state (no bootstrap).
    pub fn terminated(&self) -> bool {
        self.flags & FLAG_TERMINATED != 0
    }
    /// Whether the episode was cut by the time limit (bootstrap from `next_obs`).
    pub fn truncated(&self) -> bool {
        self.flags & FLAG_TRUNCATED != 0
    }
}

/// User header of one transition batch from one actor.
///
/// The slice payload (`[f32]`) holds `2 * len * obs_dim` values: first the `len` observations
/// (row-major, `obs_dim` each), then the `len` successor observations in the same order. The
/// successor is the true `s_{t+1}` even at an episode end (the final observation, not the reset
/// one), so nothing is lost at episode boundaries and truncations can bootstrap.
#[derive(Debug, Clone, Copy, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[type_name("navfleet.TransitionBatchHeader.v3")]
#[repr(C)]
pub struct TransitionBatchHeader {
    /// Keyed MAC of the rest of the header and of the slice payload ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`] of the sender.
    pub protocol_version: u32,
    /// Actor id (0-based) that produced the batch.
    pub actor_id: u32,
    /// Hash of the resolved run configuration the sender runs with.
    pub config_hash: u64,
    /// Per-actor message sequence number (0, 1, 2, ... for every batch the actor *produced*,
    /// delivered or dropped): the receiver sees dropped batches as gaps.
    pub batch_seq: u64,
    /// Incarnation of the actor process (restarts get a new one), so a restarted actor's
    /// `batch_seq` starting again at 0 is not mistaken for a duplicate.
    pub incarnation: u64,
    /// Incarnation of the learner the batch is meant for (its [`RunInfo::incarnation`]): a
    /// restarted learner refuses batches addressed to its predecessor, so the actor can count
    /// them as lost with that learner instead of them being acknowledged twice or never.
    pub learner_incarnation: u64,
    /// Observation length in f32 values.
    pub obs_dim: u32,
    /// Number of valid entries in `meta` (1..=MAX_BATCH).
    pub len: u32,
    /// Per-transition metadata; entries `len..` are unused.
    pub meta: [TransitionMeta; MAX_BATCH],
}

impl Default for TransitionBatchHeader {
    fn default() -> Self {
        Self {
            mac: Mac::default(),
            protocol_version: 0,
            actor_id: 0,
            config_hash: 0,
            batch_seq: 0,
            incarnation: 0,
            learner_incarnation: 0,
            obs_dim: 0,
            len: 0,
            meta: [TransitionMeta::default(); MAX_BATCH],
        }
    }
}

/// User header of the weights broadcast; the `[f32]` payload is the flat parameter vector.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.WeightsHeader.v2")]
#[repr(C)]
pub struct WeightsHeader {
    /// Keyed MAC of the rest of the header and of the parameters ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`] of the learner.
    pub protocol_version: u32,
    /// Number of actors the epsilon schedule is spread over (Ape-X); 0 = same epsilon for all.
    pub apex_actors: u32,
    /// Monotonic weight version (continues across learner restarts from a checkpoint).
    pub version: u64,
    /// Hash of the network layout (names, shapes, order, activations): an actor refuses weights
    /// whose layout it was not built for.
    pub layout_hash: u64,
    /// Number of f32 parameters in the payload.
    pub n_params: u64,
    /// Env steps the learner had received when it published (drives schedules).
    pub env_steps: u64,
    /// Wall-clock time of publication, ns since the Unix epoch (for latency measurements).
    pub published_unix_ns: u64,
    /// Exploration epsilon the actors should use (DQN); base epsilon with Ape-X spreading.
    pub epsilon: f32,
    /// Ape-X exponent alpha: actor i uses epsilon^(1 + alpha * i / (N - 1)).
    pub apex_alpha: f32,
}

/// Which kind of process published a [`Counters`] record.
pub mod role {
    /// The learner process.
    pub const LEARNER: u32 = 1;
    /// An actor process.
    pub const ACTOR: u32 = 2;
    /// The launcher (supervisor) process.
    pub const LAUNCHER: u32 = 3;
    /// A test or benchmark peer.
    pub const PEER: u32 = 4;
}

/// Per-process counters, published about once a second with history 1 so that a late
/// inspector (`launcher stats`) sees the latest record of every live process at once.
/// All counters are cumulative since the process started; rates are derived by readers.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.Counters.v3")]
#[repr(C)]
pub struct Counters {
    /// Keyed MAC of the rest of the record ([`crate::auth`]).
    pub mac: Mac,
    /// Messages this process refused for a missing or bad MAC, over every service it reads
    /// (filled in by [`crate::CountersPublisher`]; per service in [`crate::auth::refusals`]).
    pub mac_refused: u64,
    /// [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// One of [`role`].
    pub role: u32,
    /// Actor id for actors; 0 otherwise.
    pub id: u32,
    /// OS process id.
    pub pid: u32,
    /// Incarnation of the process (see [`TransitionBatchHeader::incarnation`]).
    pub incarnation: u64,
    /// Publication counter of this record (a heartbeat: it increases every publication).
    pub heartbeat: u64,
    /// Wall-clock time of publication, ns since the Unix epoch.
    pub unix_ns: u64,
    /// Actor: env steps taken (over all its envs). Learner: env steps received.
    pub env_steps: u64,
    /// Actor: transitions delivered to the learner. Learner: transitions accepted.
    pub transitions: u64,
    /// Messages (batches) sent (actor) or received (learner).
    pub messages: u64,
    /// Actor: transitions produced but not delivered (counted drops). Learner: transitions
    /// missing according to batch sequence gaps.
    pub drops: u64,
    /// Learner: transitions refused (wrong protocol version, config hash or shape).
    pub refused: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Learner: gradient updates done.
    pub updates: u64,
    /// Learner: replay buffer size (transitions).
    pub replay_size: u64,
    /// Latest weight version published (learner) or in use (actor).
    pub weight_version: u64,
    /// Time spent busy (stepping + inference for actors, updates for the learner), ns.
    pub busy_ns: u64,
    /// Time spent in transport (send/receive/retries), ns.
    pub transport_ns: u64,
    /// Exponential moving average of episode return (actors) or NaN when unknown.
    pub episode_return_avg: f32,
    /// Exponential moving average of episode length in steps (actors) or NaN.
    pub episode_len_avg: f32,
    /// Policy lag of the transitions last received, in weight versions: min, mean, max.
    pub policy_lag_min: f32,
    /// See `policy_lag_min`.
    pub policy_lag_mean: f32,
    /// See `policy_lag_min`.
    pub policy_lag_max: f32,
    /// Latest evaluation success rate in [0, 1], or NaN when none ran yet.
    pub eval_success: f32,
    /// Latest training loss (learner), or NaN.
    pub loss: f32,
    /// Learner: the signs of learning going wrong that hold now, bits of [`learning`]
    /// (0 for actors).
    pub learning_flags: u32,
    // v2 (the numerical guards): appended so the fields above keep their offsets.
    /// Learner: transitions refused by record validation (out-of-range or non-finite fields,
    /// per reason in `metrics.jsonl`); not part of `refused`, which counts transport refusals.
    pub refused_invalid: u64,
    /// Learner: updates skipped by the loss guard (non-finite or exploding loss).
    pub skipped_updates: u64,
    /// Learner: rollbacks to the last good weights.
    pub rollbacks: u64,
    /// Actor: weight publications it refused (non-finite values, wrong length or layout,
    /// epsilon outside [0, 1], an older version); it kept acting with the previous weights.
    pub weights_refused: u64,
    // v3 (the learning signals): appended so the fields above keep their offsets.
    /// Learner: mean estimated value of the latest metrics window (DQN's mean Q(s, a) over the
    /// sampled batches, A2C's mean V(s)), or NaN.
    pub mean_value: f32,
    /// Learner: the largest value any return can have given the rewards received so far,
    /// `max |r| / (1 - gamma)`, or NaN before the first reward (see [`learning`]).
    pub value_bound: f32,
}

/// Bits of [`Counters::learning_flags`]: what the learner sees going wrong with learning before
/// its guards trip (those act on non-finite or exploding losses and weights, far later).
pub mod learning {
    /// The mean estimated value is beyond `value_bound` in magnitude: no policy can earn that
    /// with the rewards seen, so the values are diverging (typically an overestimation feeding
    /// on itself through the bootstrap).
    pub const VALUE_ABOVE_BOUND: u32 = 1;
    /// The latest two evaluations are both below half the best one of this learner: a policy
    /// that was good has collapsed.
    pub const EVAL_COLLAPSE: u32 = 2;

    /// Every signal with its name, for messages and JSON.
    pub const ALL: [(u32, &str); 2] = [
        (VALUE_ABOVE_BOUND, "value_above_bound"),
        (EVAL_COLLAPSE, "eval_collapse"),
    ];

    /// The names of the signals set in `flags`, in [`ALL`]'s order.
    pub fn names(flags: u32) -> Vec<&'static str> {
        ALL.iter()
            .filter(|(bit, _)| flags & bit != 0)
            .map(|(_, name)| *name)
            .collect()
    }
}

/// Largest number of (actor, incarnation) entries in one [`Acks`] record.
pub const MAX_ACKS: usize = 160;

/// How many transitions of one actor incarnation the learner has taken out of its queue.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.AckEntry.v1")]
#[repr(C)]
pub struct AckEntry {
    /// Actor id.
    pub actor_id: u32,
    /// Explicit padding.
    pub _reserved: u32,
    /// Actor incarnation.
    pub incarnation: u64,
    /// Transitions received from it (accepted or refused: both left the queue).
    pub transitions: u64,
}

/// The learner's receipt for every actor incarnation it has heard from. An actor that shuts down
/// waits (bounded) until its delivered count is acknowledged, because iceoryx2 discards samples of
/// a publisher that is gone before the subscriber attached to it; without the receipt, the last
/// batches of a short-lived actor could vanish uncounted.
#[derive(Debug, Clone, Copy, ZeroCopySend, FromBytes, IntoBytes, Immutable, KnownLayout)]
#[type_name("navfleet.Acks.v2")]
#[repr(C)]
pub struct Acks {
    /// Keyed MAC of the rest of the record ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Valid entries in `entries`.
    pub len: u32,
    /// Incarnation of the learner that wrote the receipt: counts of an earlier learner say
    /// nothing about what the current one has received.
    pub learner_incarnation: u64,
    /// Entries, most recently active first.
    pub entries: [AckEntry; MAX_ACKS],
}

impl Default for Acks {
    fn default() -> Self {
        Self {
            mac: Mac::default(),
            protocol_version: 0,
            len: 0,
            learner_incarnation: 0,
            entries: [AckEntry::default(); MAX_ACKS],
        }
    }
}

/// The learner's pacing signal: actors pause (after flushing) while the learner has received
/// `env_steps_allowed` or more env steps, so that the configured replay ratio holds on both
/// sides (like a sample-to-insert rate limiter) instead of actors flooding a learner that cannot
/// keep up. `u64::MAX` = no limit.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.Pace.v3")]
#[repr(C)]
pub struct Pace {
    /// Keyed MAC of the rest of the record ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Explicit padding.
    pub _reserved: u32,
    /// Env steps the learner has received so far.
    pub env_steps_received: u64,
    /// Env steps the learner wants at most, given its update count.
    pub env_steps_allowed: u64,
    /// Publication time, ns since the Unix epoch.
    pub unix_ns: u64,
    /// Strict on-policy lock-step (`learner.a2c.lock_step`): actors do not step with weights
    /// older than this version (they wait for the learner's newest). 0 = no such limit.
    pub min_weights_version: u64,
}

/// Kinds of [`Control`] message.
pub mod control {
    /// Stop in order: finish the current step, flush, write the final checkpoint, exit 0.
    pub const STOP: u32 = 1;
}

/// A control message from the launcher to every process of the run.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.Control.v2")]
#[repr(C)]
pub struct Control {
    /// Keyed MAC of the rest of the record ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// One of [`control`].
    pub kind: u32,
    /// Sequence number of the command (receivers act once per sequence number).
    pub seq: u64,
    /// Wall-clock time of the command, ns since the Unix epoch.
    pub unix_ns: u64,
}

/// The learner's announcement of the run it serves, published with history 1 as soon as its
/// transition subscriber is attached. Joining processes compare it with their own values and
/// refuse to run on a mismatch.
///
/// This struct's layout is frozen across protocol versions from version 2 on (its type name
/// carries no version), so that a peer of any later version can read it and report "protocol
/// version mismatch: learner has X, actor has Y" instead of failing with an opaque type error.
/// Version 2 added the leading `mac`; a version-1 peer gets iceoryx2's incompatible-type error.
#[derive(
    Debug,
    Default,
    Clone,
    Copy,
    PartialEq,
    Eq,
    ZeroCopySend,
    FromBytes,
    IntoBytes,
    Immutable,
    KnownLayout,
)]
#[type_name("navfleet.RunInfo")]
#[repr(C)]
pub struct RunInfo {
    /// Keyed MAC of the rest of the record ([`crate::auth`]).
    pub mac: Mac,
    /// [`crate::PROTOCOL_VERSION`] of the learner.
    pub protocol_version: u32,
    /// Observation length in f32 values.
    pub obs_dim: u32,
    /// Hash of the resolved run configuration.
    pub config_hash: u64,
    /// Number of discrete actions.
    pub n_actions: u32,
    /// Learner's OS process id.
    pub learner_pid: u32,
    /// Hash of the policy network layout.
    pub layout_hash: u64,
    /// Number of f32 parameters of the policy.
    pub n_params: u64,
    /// Incarnation of the learner (changes when the learner restarts).
    pub incarnation: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    #[test]
    fn layouts_have_no_implicit_padding() {
        // repr(C) sizes equal the sum of field sizes: nothing uninitialised crosses processes.
        // `M` is the leading MAC every message kind carries.
        const M: usize = crate::auth::MAC_LEN;
        assert_eq!(size_of::<TransitionMeta>(), 8 + 8 + 4 * 8);
        assert_eq!(
            size_of::<TransitionBatchHeader>(),
            M + 4 + 4 + 8 + 8 + 8 + 8 + 4 + 4 + MAX_BATCH * size_of::<TransitionMeta>()
        );
        assert_eq!(size_of::<WeightsHeader>(), M + 4 + 4 + 8 * 5 + 4 + 4);
        assert_eq!(
            size_of::<Counters>(),
            M + 8 + 4 * 4 + 8 * 14 + 4 * 8 + 8 * 4 + 4 * 2
        );
        assert_eq!(size_of::<Control>(), M + 4 + 4 + 8 + 8);
        assert_eq!(size_of::<Pace>(), M + 4 + 4 + 8 + 8 + 8 + 8);
        assert_eq!(
            size_of::<Acks>(),
            M + 4 + 4 + 8 + MAX_ACKS * size_of::<AckEntry>()
        );
        assert_eq!(size_of::<RunInfo>(), M + 4 + 4 + 8 + 4 + 4 + 8 + 8 + 8);
        assert!(align_of::<TransitionBatchHeader>() <= 8);
    }

    #[test]
    fn type_names_are_explicit_and_versioned() {
        use iceoryx2::prelude::ZeroCopySend;
        fn name<T: ZeroCopySend>() -> &'static str {
            // SAFETY: type_name is a plain accessor of the derive.
            unsafe { <T as ZeroCopySend>::type_name() }
        }
        assert_eq!(name::<TransitionMeta>(), "navfleet.TransitionMeta.v2");
        assert_eq!(
            name::<TransitionBatchHeader>(),
            "navfleet.TransitionBatchHeader.v3"
        );
        assert_eq!(name::<WeightsHeader>(), "navfleet.WeightsHeader.v2");
        assert_eq!(name::<Counters>(), "navfleet.Counters.v3");
        assert_eq!(name::<Control>(), "navfleet.Control.v2");
        assert_eq!(name::<Pace>(), "navfleet.Pace.v3");
        assert_eq!(name::<Acks>(), "navfleet.Acks.v2");
        assert_eq!(name::<RunInfo>(), "navfleet.RunInfo");
    }

    #[test]
    fn flags_decode() {
        let m = TransitionMeta {
            flags: FLAG_TRUNCATED,
            ..Default::default()
        };
        assert!(m.truncated() && !m.terminated());
        let m = TransitionMeta {
            flags: FLAG_TERMINATED,
            ..Default::default()
        };
        assert!(m.terminated() && !m.truncated());
    }
}
