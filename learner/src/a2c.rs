//! A2C (Mnih et al. 2016, synchronous advantage actor-critic) as the point-pairs paper trains
//! its Local Notion network (its Fig. 2: lr 1e-4, gamma 0.999), with optional V-trace correction
//! (IMPALA) for the staleness of the weights the actors act with. The whole loop is here, in the
//! order it runs:
//!
//! 1. **Settings**: [`A2cConfig`] (defined in `navfleet-core` so the launcher validates a run
//!    without libtorch; every field is documented there with its unit and default: lr 1e-4,
//!    gamma 0.999, T = 5 steps per segment, B = 16 segments per update, value and entropy
//!    coefficients 0.5 and 0.01, gradient clip 0.5).
//! 2. **Ingest**: the transition stream is cut into per-(actor, env) segments of T consecutive
//!    steps ([`SegmentAssembler`] in `segments.rs`, run by the ingest thread as it stages
//!    records); `seq` must increase by 1, and a gap discards the partial segment rather than
//!    stitching across lost steps. The update thread takes finished segments ([`SegmentQueue`]).
//! 3. **Schedule**: one update per B ready segments; no warm-up.
//! 4. **Update** ([`A2c::update`]): take B ready segments as a time-major `[T, B]` batch,
//!    evaluate the network on all observations (with grad) and on all `next_obs` (without:
//!    bootstrap values, including the true final observation of time-limit truncations),
//!    compute V-trace targets on the host ([`crate::returns::vtrace_targets`]; without V-trace
//!    they are the n-step returns and advantages of A2C) and minimise
//!    `L = -mean(adv * log pi(a|s)) + value_coef * mean((vs - V(s))^2) - entropy_coef * mean(H)`;
//!    a non-finite or exploding `L` skips the update (`guard.rs`).
//! 5. **Pacing**: on-policy, so the actors are asked for more only while no batch is waiting,
//!    which keeps the policy lag small; with `lock_step` only one batch of env steps per update,
//!    and the actors wait for each update's weights (the pacing signal's `min_weights_version`).

pub use navfleet_core::config::A2cConfig;
use navfleet_core::config::TerminalAdvantage;
use navfleet_core::policy::NetworkLayout;
use tch::{Kind, Tensor};

use crate::adam::{clip_grad_norm, FlatAdam};
use crate::algo::{
    Algorithm, LagWindow, StateReader, StateWriter, TrainingProgress, UpdateSummary,
};
use crate::checkpoint::CheckpointError;
use crate::guard::{check_loss, SkipReason};
use crate::ingest::TransitionRef;
use crate::metrics::MetricsRecord;
use crate::net::{to_vec_f32, NetError, TchNet};
use crate::returns::{vtrace_targets, SegmentView};
use crate::segments::{lock_step_level, Segment, SegmentAssembler, SegmentBatch, SegmentQueue};

/// Per-update statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct A2cStats {
    /// Total loss.
    pub loss: f64,
    /// Policy-gradient loss.
    pub policy_loss: f64,
    /// Value loss (before the coefficient).
    pub value_loss: f64,
    /// Mean policy entropy (nats).
    pub entropy: f64,
    /// Mean V(s).
    pub mean_value: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Mean clipped importance weight rho (1 without V-trace).
    pub mean_rho: f64,
}

/// A2C state.
#[derive(Debug)]
pub struct A2c {
    pub(crate) cfg: A2cConfig,
    pub(crate) net: TchNet,
    pub(crate) adam: FlatAdam,
    /// Finished segments, oldest first.
    pub(crate) segments: SegmentQueue,
    /// Cuts records that reach [`Algorithm::ingest`] directly (the learner's ingest handle
    /// normally does it); its segments move to `segments` at once.
    own: SegmentAssembler,
    batch: SegmentBatch,
    /// Sums of the window's update statistics, and their count.
    window: (A2cStats, u64),
    /// Env steps received when the last update ran (lock-step pacing counts one batch from it).
    env_steps_at_update: u64,
}

impl A2c {
    /// Builds the network from `seed` and the optimizer.
    pub fn new(cfg: &A2cConfig, layout: &NetworkLayout, seed: u64) -> Result<Self, NetError> {
        let net = TchNet::new(layout, seed)?;
        Ok(Self {
            cfg: cfg.clone(),
            adam: FlatAdam::new(net.n_params(), cfg.lr, cfg.adam_eps),
            segments: SegmentQueue::new(cfg.max_ready_batches * cfg.batch_segments),
            own: SegmentAssembler::new(cfg.n_steps, cfg.max_ready_batches * cfg.batch_segments),
            net,
            batch: SegmentBatch::default(),
            window: (A2cStats::default(), 0),
            env_steps_at_update: 0,
        })
    }

    /// The network.
    pub fn net(&self) -> &TchNet {
        &self.net
    }

    /// True when a batch of B segments is ready.
    pub fn can_update(&self) -> bool {
        self.segments.ready() >= self.cfg.batch_segments
    }

    /// One update on the B oldest ready segments; `None` if not enough are ready. A loss that
    /// fails the guard (`max_loss`, [`check_loss`]) skips the backward pass and the Adam step.
    pub fn update_batch(&mut self, max_loss: f64) -> Option<A2cUpdate<'_>> {
        let (t, b) = (self.cfg.n_steps, self.cfg.batch_segments);
        if self.segments.ready() < b {
            return None;
        }
        let d = self.net.layout().obs_dim;
        let n = t * b;

        // 1. The B oldest ready segments as a time-major [T, B] batch.
        let segs: Vec<Segment> = self.segments.ready.drain(..b).collect();
        self.batch.fill(&segs, t, d);
        // Their buffers go back to the assembler at the next hand-over.
        self.segments.used.extend(segs);
        let bt = &self.batch;

        // 2. Policy and value on every observation (with grad), log pi(a|s) and entropy.
        let obs_t = Tensor::from_slice(&bt.obs).view([n as i64, d as i64]);
        let act_t = Tensor::from_slice(&bt.actions).view([n as i64, 1]);
        let zeros = || Tensor::zeros([n as i64], (Kind::Float, tch::Device::Cpu));
        let out = self.net.forward(&obs_t, &bt.keys);
        let values = out.value.unwrap_or_else(zeros);
        let log_pi_all = out.primary.log_softmax(1, Kind::Float);
        let log_pi = log_pi_all.gather(1, &act_t, false).squeeze_dim(1);
        let entropy = -(log_pi_all.exp() * &log_pi_all).sum_dim_intlist(1, false, Kind::Float);

        // 3. Bootstrap values V(s') without grad (the true final observation at truncations).
        let next_t = Tensor::from_slice(&bt.next_obs).view([n as i64, d as i64]);
        let next_values = tch::no_grad(|| {
            self.net
                .forward(&next_t, &bt.next_keys)
                .value
                .unwrap_or_else(zeros)
        });

        // 4. Targets vs and advantages on the host: V-trace with clipped importance weights,
        //    or plain n-step returns (infinite clips, zero log-ratios) without it.
        let v_host = to_vec_f32(&values);
        let nv_host = to_vec_f32(&next_values);
        let (log_ratio, rho_bar, c_bar) = if self.cfg.vtrace {
            let lp = to_vec_f32(&log_pi);
            let lr: Vec<f32> = lp.iter().zip(&bt.log_mu).map(|(p, m)| p - m).collect();
            (lr, self.cfg.rho_bar as f32, self.cfg.c_bar as f32)
        } else {
            (vec![0.0; n], f32::INFINITY, f32::INFINITY)
        };
        let view = SegmentView {
            t,
            b,
            rewards: &bt.rewards,
            values: &v_host,
            next_values: &nv_host,
            terminated: &bt.terminated,
            episode_end: &bt.episode_end,
            log_ratio: &log_ratio,
        };
        let (mut vs, mut adv) = vtrace_targets(&view, self.cfg.gamma as f32, rho_bar, c_bar);
        if self.cfg.terminal_advantage == TerminalAdvantage::Reward {
            apply_reward_terminal_advantage(
                &bt.rewards,
                &v_host,
                &bt.terminated,
                &mut vs,
                &mut adv,
            );
        }
        let mean_rho = log_ratio
            .iter()
            .map(|l| f64::from(l.exp().min(rho_bar)))
            .sum::<f64>()
            / n as f64;

        // 5. Loss: policy gradient + value regression - entropy bonus.
        let vs_t = Tensor::from_slice(&vs);
        let adv_t = Tensor::from_slice(&adv);
        let policy_loss = -(&adv_t * &log_pi).mean(Kind::Float);
        let value_loss = (&values - &vs_t).square().mean(Kind::Float);
        let ent = entropy.mean(Kind::Float);
        let loss = &policy_loss + self.cfg.value_coef * &value_loss - self.cfg.entropy_coef * &ent;

        // 6. The guard: a non-finite or exploding loss changes nothing (`guard.rs`); the batch's
        //    segments are consumed either way (on-policy data is not worth keeping).
        let loss_value = loss.double_value(&[]);
        if let Err(reason) = check_loss(loss_value, max_loss) {
            return Some(Err((reason, loss_value)));
        }

        // 7. Backprop, clip the global gradient norm, Adam step.
        self.net.params_mut().zero_grad();
        loss.backward();
        let mut grad = self.net.params().grad();
        let grad_norm = clip_grad_norm(&mut grad, self.cfg.max_grad_norm);
        self.adam.step(self.net.params_mut(), &grad);
        let stats = A2cStats {
            loss: loss_value,
            policy_loss: policy_loss.double_value(&[]),
            value_loss: value_loss.double_value(&[]),
            entropy: ent.double_value(&[]),
            mean_value: v_host.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64,
            grad_norm,
            mean_rho,
        };
        Some(Ok((stats, &self.batch.versions)))
    }
}

/// What one [`A2c::update_batch`] did: statistics and behaviour versions of the trained steps,
/// or the guard's reason for skipping and the loss.
pub type A2cUpdate<'a> = Result<(A2cStats, &'a [u64]), (SkipReason, f64)>;

impl Algorithm for A2c {
    fn name(&self) -> &'static str {
        "a2c"
    }

    fn ingest(&mut self, t: &TransitionRef<'_>, _learner_version: u64, _lag: &mut LagWindow) {
        self.own.push(t);
        self.own.hand_over(&mut self.segments);
    }

    fn segment_queue(&mut self) -> Option<&mut SegmentQueue> {
        Some(&mut self.segments)
    }

    fn updates_due(&self, _p: &TrainingProgress) -> u64 {
        (self.segments.ready() / self.cfg.batch_segments) as u64
    }

    fn update(
        &mut self,
        p: &TrainingProgress,
        lag: &mut LagWindow,
        max_loss: f64,
    ) -> Option<UpdateSummary> {
        let version = p.version;
        self.env_steps_at_update = p.env_steps;
        let (s, versions) = match self.update_batch(max_loss)? {
            Ok(x) => x,
            Err((reason, loss)) => return Some(UpdateSummary::skipped(reason, loss)),
        };
        // On-policy lag is measured at training time: how stale the acting weights were.
        for &v in versions {
            lag.record(version.saturating_sub(v));
        }
        let w = &mut self.window.0;
        w.policy_loss += s.policy_loss;
        w.value_loss += s.value_loss;
        w.entropy += s.entropy;
        w.mean_value += s.mean_value;
        w.mean_rho += s.mean_rho;
        self.window.1 += 1;
        Some(UpdateSummary {
            loss: s.loss,
            grad_norm: s.grad_norm,
            samples: (self.cfg.n_steps * self.cfg.batch_segments) as u64,
            target_synced: false,
            skipped: None,
        })
    }

    fn env_steps_wanted(&self, p: &TrainingProgress, received: u64, slack: u64) -> u64 {
        if self.can_update() {
            return received;
        }
        if self.cfg.lock_step {
            let batch = (self.cfg.n_steps * self.cfg.batch_segments) as u64;
            return lock_step_level(self.env_steps_at_update, batch, p.env_steps, received);
        }
        received + slack
    }

    fn policy_net(&self) -> &TchNet {
        &self.net
    }

    fn set_precision(&mut self, p: navfleet_core::config::Precision) {
        self.net.set_precision(p);
    }

    fn epsilon(&self, _p: &TrainingProgress) -> f64 {
        0.0
    }

    fn record_progress(&self, p: &mut TrainingProgress) {
        p.adam_step = self.adam.steps();
    }

    fn take_metrics(&mut self, _p: &TrainingProgress, r: &mut MetricsRecord) {
        let (w, n) = std::mem::take(&mut self.window);
        let mean = |x: f64| (n > 0).then(|| x / n as f64);
        r.mean_value = mean(w.mean_value);
        r.policy_loss = mean(w.policy_loss);
        r.value_loss = mean(w.value_loss);
        r.entropy = mean(w.entropy);
        r.mean_rho = mean(w.mean_rho);
        self.segments.record_metrics(r);
    }

    fn buffered(&self) -> u64 {
        (self.segments.ready() * self.cfg.n_steps) as u64
    }

    fn save(&self, w: &mut StateWriter) {
        w.net("", &self.net);
        w.adam(&self.adam);
    }

    fn restore(&mut self, r: &StateReader<'_>) -> Result<(), CheckpointError> {
        r.net("", &mut self.net)?;
        r.adam(&mut self.adam)
    }
}

/// The point-pairs paper's code's rule for terminal steps ([`TerminalAdvantage::Reward`]): the advantage is the
/// reward alone, and the value target is the value itself (no gradient from that step).
fn apply_reward_terminal_advantage(
    rewards: &[f32],
    values: &[f32],
    terminated: &[bool],
    vs: &mut [f32],
    adv: &mut [f32],
) {
    for i in 0..rewards.len() {
        if terminated[i] {
            adv[i] = rewards[i];
            vs[i] = values[i];
        }
    }
}

#[cfg(test)]
mod terminal_tests {
    use super::apply_reward_terminal_advantage;

    #[test]
    fn reward_rule_changes_only_terminal_steps() {
        let rewards = [1.0, -10.0, 0.5, 10.0];
        let values = [3.0, -20.0, 2.0, 4.0];
        let term = [false, true, false, true];
        let mut vs = [5.0, -10.0, 6.0, 10.0];
        let mut adv = [2.0, 10.0, 4.0, 6.0];
        apply_reward_terminal_advantage(&rewards, &values, &term, &mut vs, &mut adv);
        // A collision at V = -20 is "better than expected" (+10) under the baseline rule; under
        // the point-pairs code's rule it is penalised by its reward.
        assert_eq!(adv, [2.0, -10.0, 4.0, 10.0]);
        assert_eq!(vs, [5.0, -20.0, 6.0, 4.0]);
    }
}
