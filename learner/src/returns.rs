//! Return computations as pure functions: the DQN n-step assembler and the A2C / V-trace targets.
//!
//! Conventions shared by both: `terminated` means no bootstrap (collision, goal);
//! `truncated` means the time limit cut the episode, so the target bootstraps from the true
//! final observation (`next_obs`). A gap in a stream's `seq` means lost transitions: pending
//! n-step entries are emitted with the shorter horizon they have (a k-step return bootstrapped
//! from the last received `next_obs` is still a correct target), never stitched across the gap.

use std::collections::{HashMap, VecDeque};

use crate::ingest::TransitionRef;

/// An n-step transition ready for replay.
#[derive(Debug, Clone, PartialEq)]
pub struct NStepTransition {
    /// Observation at t.
    pub obs: Vec<f32>,
    /// Action at t.
    pub action: u32,
    /// sum_{k<h} gamma^k r_{t+k}.
    pub reward: f32,
    /// gamma^h, or 0 if the episode terminated within the horizon.
    pub discount: f32,
    /// Observation after h steps (the true successor).
    pub next_obs: Vec<f32>,
    /// Behaviour version at t.
    pub version: u64,
}

#[derive(Debug, Default)]
struct Stream {
    last_seq: Option<u64>,
    /// (obs, action, reward, version) of steps not yet emitted, oldest first.
    pending: VecDeque<(Vec<f32>, u32, f32, u64)>,
    last_next_obs: Vec<f32>,
}

/// Turns per-(actor, env) streams of 1-step transitions into n-step transitions (Ape-X style).
#[derive(Debug)]
pub struct NStepAssembler {
    n: usize,
    gamma: f32,
    streams: HashMap<(u32, u32), Stream>,
    /// Sequence gaps seen.
    pub gaps: u64,
}

impl NStepAssembler {
    /// Assembler for horizon `n >= 1`.
    pub fn new(n: usize, gamma: f64) -> Self {
        Self {
            n: n.max(1),
            gamma: gamma as f32,
            streams: HashMap::new(),
            gaps: 0,
        }
    }

    fn emit_all(
        gamma: f32,
        s: &mut Stream,
        next_obs: &[f32],
        bootstrap: bool,
        out: &mut impl FnMut(NStepTransition),
    ) {
        while let Some((obs, action, _, version)) = s.pending.front().cloned() {
            let mut ret = 0.0f32;
            let mut g = 1.0f32;
            for (_, _, r, _) in &s.pending {
                ret += g * r;
                g *= gamma;
            }
            out(NStepTransition {
                obs,
                action,
                reward: ret,
                discount: if bootstrap { g } else { 0.0 },
                next_obs: next_obs.to_vec(),
                version,
            });
            s.pending.pop_front();
        }
    }

    /// Feeds one transition; calls `out` for every n-step transition it completes.
    pub fn push(&mut self, t: &TransitionRef<'_>, mut out: impl FnMut(NStepTransition)) {
        let gamma = self.gamma;
        let n = self.n;
        let s = self.streams.entry((t.actor_id, t.env_index)).or_default();
        if let Some(last) = s.last_seq {
            if t.seq != last.wrapping_add(1) && !s.pending.is_empty() {
                self.gaps += 1;
                let last_next = std::mem::take(&mut s.last_next_obs);
                Self::emit_all(gamma, s, &last_next, true, &mut out);
            }
        }
        s.last_seq = Some(t.seq);
        s.pending
            .push_back((t.obs.to_vec(), t.action, t.reward, t.policy_version));
        if t.terminated || t.truncated {
            Self::emit_all(gamma, s, t.next_obs, !t.terminated, &mut out);
        } else if s.pending.len() == n {
            let mut ret = 0.0f32;
            let mut g = 1.0f32;
            for (_, _, r, _) in &s.pending {
                ret += g * r;
                g *= gamma;
            }
            if let Some((obs, action, _, version)) = s.pending.pop_front() {
                out(NStepTransition {
                    obs,
                    action,
                    reward: ret,
                    discount: g,
                    next_obs: t.next_obs.to_vec(),
                    version,
                });
            }
        }
        s.last_next_obs.clear();
        s.last_next_obs.extend_from_slice(t.next_obs);
    }
}

/// Inputs of [`vtrace_targets`], each time-major `[T * B]` (index `t * B + b`).
#[derive(Debug, Clone, Copy)]
pub struct SegmentView<'a> {
    /// Segment length T.
    pub t: usize,
    /// Number of segments B.
    pub b: usize,
    /// r_t.
    pub rewards: &'a [f32],
    /// V(x_t) under the current network.
    pub values: &'a [f32],
    /// V(next_obs_t) under the current network.
    pub next_values: &'a [f32],
    /// terminated_t.
    pub terminated: &'a [bool],
    /// terminated_t || truncated_t.
    pub episode_end: &'a [bool],
    /// log pi(a_t|x_t) - log mu(a_t|x_t); all zeros for plain on-policy A2C.
    pub log_ratio: &'a [f32],
}

/// V-trace targets `vs` and policy-gradient advantages (Espeholt et al. 2018, §4.1, lambda = 1),
/// by the backward recursion
/// `vs_t - V(x_t) = delta_t + gamma c_t (1 - end_t) (vs_{t+1} - V(x_{t+1}))`,
/// `delta_t = rho_t (r_t + gamma (1 - term_t) V(next_t) - V(x_t))`,
/// `adv_t = rho_t (r_t + gamma (1 - term_t) q_t - V(x_t))`, `q_t = vs_{t+1}` inside an episode
/// and segment, else `V(next_t)`. With `rho_bar = c_bar = inf` and zero log-ratios this is the
/// plain n-step A2C target (each step bootstraps from the segment end or its episode end).
pub fn vtrace_targets(
    s: &SegmentView<'_>,
    gamma: f32,
    rho_bar: f32,
    c_bar: f32,
) -> (Vec<f32>, Vec<f32>) {
    let n = s.t * s.b;
    let mut vs = vec![0.0f32; n];
    let mut adv = vec![0.0f32; n];
    for b in 0..s.b {
        let mut acc = 0.0f32; // vs_{t+1} - V(x_{t+1})
        for t in (0..s.t).rev() {
            let i = t * s.b + b;
            let ratio = s.log_ratio[i].exp();
            let rho = ratio.min(rho_bar);
            let c = ratio.min(c_bar);
            let not_term = if s.terminated[i] { 0.0 } else { 1.0 };
            let inside = !s.episode_end[i] && t + 1 < s.t;
            let carry = if inside { acc } else { 0.0 };
            let delta = rho * (s.rewards[i] + gamma * not_term * s.next_values[i] - s.values[i]);
            acc = delta + gamma * c * carry;
            vs[i] = s.values[i] + acc;
            let q = if inside {
                vs[(t + 1) * s.b + b]
            } else {
                s.next_values[i]
            };
            adv[i] = rho * (s.rewards[i] + gamma * not_term * q - s.values[i]);
        }
    }
    (vs, adv)
}
