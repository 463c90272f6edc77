//! A2C / V-trace targets and PPO's GAE advantages as pure functions (unit-tested against naive
//! loops).
//!
//! Conventions: `terminated` means no bootstrap (collision, goal); `truncated` means the time
//! limit cut the episode, so the target bootstraps from the true final observation (`next_obs`).
//! The DQN n-step assembler lives with DQN in `dqn.rs`.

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

/// Generalised advantage estimates (Schulman et al. 2016) and the value targets `adv + V`:
/// `delta_t = r_t + gamma (1 - term_t) V(next_t) - V(x_t)`,
/// `adv_t = delta_t + gamma lambda (1 - end_t) adv_{t+1}` within a segment (the last step's is
/// its `delta`, which bootstraps from `V(next)`; a time-limit truncation bootstraps from the
/// true final observation the same way). `s.log_ratio` is not used: PPO corrects for the
/// policy that acted in its surrogate, not in its targets.
pub fn gae(s: &SegmentView<'_>, gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let n = s.t * s.b;
    let mut adv = vec![0.0f32; n];
    let mut ret = vec![0.0f32; n];
    for b in 0..s.b {
        let mut acc = 0.0f32; // adv_{t+1}
        for t in (0..s.t).rev() {
            let i = t * s.b + b;
            let not_term = if s.terminated[i] { 0.0 } else { 1.0 };
            let inside = !s.episode_end[i] && t + 1 < s.t;
            let delta = s.rewards[i] + gamma * not_term * s.next_values[i] - s.values[i];
            acc = delta + if inside { gamma * lambda * acc } else { 0.0 };
            adv[i] = acc;
            ret[i] = acc + s.values[i];
        }
    }
    (adv, ret)
}
