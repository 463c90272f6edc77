//! PPO (Schulman et al. 2017, proximal policy optimisation with a clipped surrogate) on the
//! actor fleet's segments. The whole loop is here, in the order it runs:
//!
//! 1. **Settings**: [`PpoConfig`] (defined in `navfleet-core` so the launcher validates a run
//!    without libtorch; every field is documented there with its unit and default: lr 3e-4,
//!    gamma 0.99, GAE lambda 0.95, T = 32 steps per segment, B = 32 segments per rollout,
//!    4 epochs of 4 minibatches, clip 0.2, value and entropy coefficients 0.5 and 0.01,
//!    gradient clip 0.5, advantages normalised per minibatch).
//! 2. **Ingest**: the stream is cut into per-(actor, env) segments of T steps exactly as for
//!    A2C (`segments.rs`, on the ingest thread); a `seq` gap discards the partial segment.
//! 3. **Schedule**: one update per B ready segments (a rollout of T x B transitions).
//! 4. **Update** ([`Ppo::update_rollout`]), steps a to f in the code:
//!    - a: the B oldest segments as a time-major `[T, B]` batch;
//!    - b: without grad, the current network's `V(s)`, `V(s')` (the true final observation at
//!      truncations) and `log pi(a|s)`;
//!    - c: GAE advantages and value targets on the host ([`crate::returns::gae`]);
//!    - d: the learning rate of this rollout (linear annealing, `PpoConfig::lr_at`);
//!    - e: `epochs` passes, each over a fresh shuffle cut into `minibatches`: the ratio
//!      `r = pi(a|s) / mu(a|s)` against the policy that **acted** (the log-probability each
//!      actor sent with its transition), advantages normalised, and the loss
//!      `L = mean(max(-A r, -A clip(r, 1 - eps, 1 + eps))) + value_coef * Lv - entropy_coef * H`
//!      with `Lv` the squared error to the GAE targets (or its clipped form around the
//!      rollout's values); backprop, clip the global gradient norm, Adam step; with
//!      `target_kl`, the epochs stop once the mean approximate KL from the acting policy
//!      passes it;
//!    - f: the guard: a non-finite or exploding minibatch loss restores the weights and Adam's
//!      state from before the rollout, so a skipped update changes nothing (`guard.rs`).
//! 5. **Pacing**: more env steps only while no rollout is waiting, and then one rollout's worth
//!    (the learner, not the actors, is the bottleneck of PPO on two cores); with `lock_step`,
//!    one rollout of env steps per update and the actors wait for its weights.
//!
//! **Action kinds.** `learner.ppo.actions = "discrete"` is a categorical policy over the
//! robot's grid; `"continuous"` a diagonal Gaussian over the differential drive's (v, omega)
//! command box in unit coordinates, whose means are the policy head and whose log standard
//! deviations are one learned, state-independent tensor (`policy.log_std`, initialised to
//! `log_std_init`). The actor draws `a = mean + std * z` and sends `a` itself with its
//! log-density; the env clips `a` to the box when it applies it (`sim::Env::unit_command`).
//! Clipping rather than squashing with tanh: the log-probability of the drawn `a` is exact
//! without a Jacobian term, the greedy command is the mean, and this is what SB3's PPO does by
//! default. Step b (log-probabilities only) and the loss read both kinds through `Dist`.
//!
//! **Policy lag.** The actors act with weights a few versions old (the fleet does not stop
//! for updates). The surrogate's ratio is taken against the behaviour policy `mu` that acted,
//! not against the learner's weights at the rollout's start, so the clip bounds how far the
//! update moves from the policy that produced the data: a stale sample starts with a ratio away
//! from 1 and is clipped sooner. This is the asynchronous PPO of Sample Factory (Petrenko et al.
//! 2020, §3.4), whose clipping alone was enough at lags of a few versions; the lag is measured
//! at training time (`policy_lag_*` in the metrics) and `mean_rho` is the mean ratio
//! `pi/mu` at the rollout's start (1 with no lag). `lock_step` removes the lag instead, at the
//! cost of actors idle during every update.

pub use navfleet_core::config::PpoConfig;
use navfleet_core::policy::{NetworkLayout, HALF_LN_2PI};
use navfleet_core::seed::SplitMix64;
use tch::{Kind, Tensor};

use crate::adam::{clip_grad_norm, FlatAdam};
use crate::algo::{
    Algorithm, LagWindow, StateReader, StateWriter, TrainingProgress, UpdateSummary,
};
use crate::checkpoint::CheckpointError;
use crate::guard::{check_loss, SkipReason};
use crate::ingest::TransitionRef;
use crate::metrics::MetricsRecord;
use crate::net::{to_vec_f32, NetError, NetOut, TchNet};
use crate::returns::{gae, SegmentView};
use crate::segments::{lock_step_level, Segment, SegmentAssembler, SegmentBatch, SegmentQueue};

/// Statistics of one rollout update (means over its minibatch steps).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PpoStats {
    /// Total loss.
    pub loss: f64,
    /// Clipped-surrogate loss.
    pub policy_loss: f64,
    /// Value loss (before the coefficient).
    pub value_loss: f64,
    /// Mean policy entropy (nats).
    pub entropy: f64,
    /// Mean V(s) at the rollout's start.
    pub mean_value: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Mean ratio pi/mu at the rollout's start (the lag's effect; 1 without lag).
    pub mean_rho: f64,
    /// Mean approximate KL divergence from the acting policy, `E[(r - 1) - log r]`.
    pub approx_kl: f64,
    /// Fraction of samples whose ratio was outside the clip range.
    pub clip_fraction: f64,
    /// Minibatch steps taken (fewer than epochs x minibatches if `target_kl` stopped early).
    pub steps: u64,
}

/// PPO state.
#[derive(Debug)]
pub struct Ppo {
    pub(crate) cfg: PpoConfig,
    pub(crate) net: TchNet,
    pub(crate) adam: FlatAdam,
    /// Finished segments, oldest first.
    pub(crate) segments: SegmentQueue,
    /// Cuts records that reach [`Algorithm::ingest`] directly.
    own: SegmentAssembler,
    batch: SegmentBatch,
    /// Minibatch shuffles (its state is checkpointed as `TrainingProgress::replay_rng`).
    rng: SplitMix64,
    /// Sums of the window's update statistics, and their count.
    window: (PpoStats, u64),
    /// Env steps received when the last update ran (lock-step pacing).
    env_steps_at_update: u64,
}

/// What one [`Ppo::update_rollout`] did: statistics and behaviour versions of the trained
/// steps, or the guard's reason for skipping and the loss.
pub type PpoUpdate<'a> = Result<(PpoStats, &'a [u64]), (SkipReason, f64)>;

impl Ppo {
    /// Builds the network from `seed`, the optimizer and the minibatch RNG (`shuffle_seed`).
    pub fn new(
        cfg: &PpoConfig,
        layout: &NetworkLayout,
        seed: u64,
        shuffle_seed: u64,
    ) -> Result<Self, NetError> {
        let mut net = TchNet::new(layout, seed)?;
        net.set_log_std(cfg.log_std_init);
        let max_ready = cfg.max_ready_batches * cfg.batch_segments;
        Ok(Self {
            cfg: cfg.clone(),
            adam: FlatAdam::new(net.n_params(), cfg.lr, cfg.adam_eps),
            segments: SegmentQueue::new(max_ready),
            own: SegmentAssembler::new(cfg.n_steps, max_ready),
            net,
            batch: SegmentBatch::default(),
            rng: SplitMix64::new(shuffle_seed),
            window: (PpoStats::default(), 0),
            env_steps_at_update: 0,
        })
    }

    /// True when a rollout of B segments is ready.
    pub fn can_update(&self) -> bool {
        self.segments.ready() >= self.cfg.batch_segments
    }

    /// One PPO update on the B oldest ready segments, the `updates`-th applied so far (for the
    /// learning-rate schedule); `None` if not enough are ready.
    pub fn update_rollout(&mut self, updates: u64, max_loss: f64) -> Option<PpoUpdate<'_>> {
        let (t, b) = (self.cfg.n_steps, self.cfg.batch_segments);
        if self.segments.ready() < b {
            return None;
        }
        let d = self.net.layout().obs_dim;
        let n = t * b;

        // a. The rollout as a time-major [T, B] batch.
        let segs: Vec<Segment> = self.segments.ready.drain(..b).collect();
        self.batch.fill(&segs, t, d);
        self.segments.used.extend(segs);
        let bt = &self.batch;
        let obs_t = Tensor::from_slice(&bt.obs).view([n as i64, d as i64]);
        let act_t = Tensor::from_slice(&bt.actions).view([n as i64, 1]);
        let cmd_t = Tensor::from_slice(&bt.commands).view([n as i64, 2]);
        let zeros = || Tensor::zeros([n as i64], (Kind::Float, tch::Device::Cpu));

        // b. Values, bootstrap values and log pi(a|s) of the current weights, without grad.
        let (values, next_values, log_pi0) = tch::no_grad(|| {
            let out = self.net.forward(&obs_t, &bt.keys);
            let next_t = Tensor::from_slice(&bt.next_obs).view([n as i64, d as i64]);
            let nv = self
                .net
                .forward(&next_t, &bt.next_keys)
                .value
                .unwrap_or_else(zeros);
            let lp = Dist::of(&out).log_prob(&act_t, &cmd_t);
            (out.value.unwrap_or_else(zeros), nv, lp)
        });
        let v_host = to_vec_f32(&values);
        let nv_host = to_vec_f32(&next_values);
        let lp0 = to_vec_f32(&log_pi0);
        let mean_rho = lp0
            .iter()
            .zip(&bt.log_mu)
            .map(|(p, m)| f64::from((p - m).exp()))
            .sum::<f64>()
            / n as f64;

        // c. GAE advantages and value targets, on the rewards times `reward_scale`.
        let scaled: Vec<f32>;
        let rewards = if self.cfg.reward_scale == 1.0 {
            &bt.rewards
        } else {
            let k = self.cfg.reward_scale as f32;
            scaled = bt.rewards.iter().map(|r| r * k).collect();
            &scaled
        };
        let view = SegmentView {
            t,
            b,
            rewards,
            values: &v_host,
            next_values: &nv_host,
            terminated: &bt.terminated,
            episode_end: &bt.episode_end,
            log_ratio: &[],
        };
        let (adv, ret) = gae(&view, self.cfg.gamma as f32, self.cfg.gae_lambda as f32);
        let adv_t = Tensor::from_slice(&adv);
        let ret_t = Tensor::from_slice(&ret);
        let log_mu_t = Tensor::from_slice(&bt.log_mu);

        // d. This rollout's learning rate.
        self.adam.lr = self.cfg.lr_at(updates);

        // The state to restore if a minibatch fails the guard.
        let before = (
            self.net.export(),
            self.adam.moments().0.copy(),
            self.adam.moments().1.copy(),
            self.adam.steps(),
        );

        // e. Epochs of shuffled minibatches.
        let mut sum = PpoStats::default();
        let mut order: Vec<usize> = (0..n).collect();
        let mb = n / self.cfg.minibatches;
        let clip = self.cfg.clip;
        'epochs: for _ in 0..self.cfg.epochs {
            shuffle(&mut order, &mut self.rng);
            let mut epoch_kl = (0.0, 0u64);
            for k in 0..self.cfg.minibatches {
                // The last minibatch takes the remainder.
                let end = if k + 1 == self.cfg.minibatches {
                    n
                } else {
                    (k + 1) * mb
                };
                let idx: Vec<i64> = order[k * mb..end].iter().map(|&i| i as i64).collect();
                let keys: Vec<u64> = idx.iter().map(|&i| self.batch.keys[i as usize]).collect();
                let idx_t = Tensor::from_slice(&idx);
                let out = self.net.forward(&obs_t.index_select(0, &idx_t), &keys);
                let dist = Dist::of(&out);
                let log_pi = dist.log_prob(
                    &act_t.index_select(0, &idx_t),
                    &cmd_t.index_select(0, &idx_t),
                );
                let entropy = dist.entropy();
                let log_ratio = &log_pi - log_mu_t.index_select(0, &idx_t);
                let ratio = log_ratio.exp();
                let mut a = adv_t.index_select(0, &idx_t);
                if self.cfg.normalize_advantages && idx.len() > 1 {
                    a = (&a - a.mean(Kind::Float)) / (a.std(true) + 1e-8);
                }
                let pg1 = -&a * &ratio;
                let pg2 = -&a * ratio.clamp(1.0 - clip, 1.0 + clip);
                let policy_loss = pg1.maximum(&pg2).mean(Kind::Float);
                let v = out.value.unwrap_or_else(|| {
                    Tensor::zeros([idx.len() as i64], (Kind::Float, tch::Device::Cpu))
                });
                let r = ret_t.index_select(0, &idx_t);
                let value_loss = match self.cfg.clip_value {
                    None => (&v - &r).square().mean(Kind::Float),
                    Some(c) => {
                        let v_old = values.index_select(0, &idx_t);
                        let v_clip = &v_old + (&v - &v_old).clamp(-c, c);
                        (&v - &r)
                            .square()
                            .maximum(&(&v_clip - &r).square())
                            .mean(Kind::Float)
                    }
                };
                let ent = entropy.mean(Kind::Float);
                let loss =
                    &policy_loss + self.cfg.value_coef * &value_loss - self.cfg.entropy_coef * &ent;

                // f. The guard, before the backward pass: restore the rollout's start state.
                let loss_value = loss.double_value(&[]);
                if let Err(reason) = check_loss(loss_value, max_loss) {
                    if let Err(e) = self.net.load_flat(&before.0) {
                        // Same layout, same length: cannot fail; say so if it ever does.
                        navfleet_core::elog!("restoring PPO weights after a skipped update: {e}");
                    }
                    if let Err(e) = self.adam.restore(&before.1, &before.2, before.3) {
                        navfleet_core::elog!(
                            "restoring PPO's Adam state after a skipped update: {e}"
                        );
                    }
                    return Some(Err((reason, loss_value)));
                }

                self.net.params_mut().zero_grad();
                loss.backward();
                let mut grad = self.net.params().grad();
                let grad_norm = clip_grad_norm(&mut grad, self.cfg.max_grad_norm);
                self.adam.step(self.net.params_mut(), &grad);

                let (kl, clipped) = tch::no_grad(|| {
                    let kl = ((&ratio - 1.0) - &log_ratio)
                        .mean(Kind::Float)
                        .double_value(&[]);
                    let c = (&ratio - 1.0)
                        .abs()
                        .gt(clip)
                        .to_kind(Kind::Float)
                        .mean(Kind::Float)
                        .double_value(&[]);
                    (kl, c)
                });
                sum.loss += loss_value;
                sum.policy_loss += policy_loss.double_value(&[]);
                sum.value_loss += value_loss.double_value(&[]);
                sum.entropy += ent.double_value(&[]);
                sum.grad_norm += grad_norm;
                sum.approx_kl += kl;
                sum.clip_fraction += clipped;
                sum.steps += 1;
                epoch_kl.0 += kl;
                epoch_kl.1 += 1;
            }
            if let Some(target) = self.cfg.target_kl {
                if epoch_kl.0 / epoch_kl.1.max(1) as f64 > target {
                    break 'epochs;
                }
            }
        }
        let k = sum.steps.max(1) as f64;
        let stats = PpoStats {
            loss: sum.loss / k,
            policy_loss: sum.policy_loss / k,
            value_loss: sum.value_loss / k,
            entropy: sum.entropy / k,
            mean_value: v_host.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64,
            grad_norm: sum.grad_norm / k,
            mean_rho,
            approx_kl: sum.approx_kl / k,
            clip_fraction: sum.clip_fraction / k,
            steps: sum.steps,
        };
        Some(Ok((stats, &self.batch.versions)))
    }
}

/// The policy's distribution over actions given the network's outputs.
enum Dist<'a> {
    /// A categorical head: the log-softmax of its logits, `[N, A]`.
    Categorical(Tensor),
    /// A Gaussian head: its means `[N, D]` and state-independent log-std `[D]`.
    Gaussian {
        mean: &'a Tensor,
        log_std: &'a Tensor,
    },
}

impl<'a> Dist<'a> {
    fn of(out: &'a NetOut) -> Self {
        match &out.log_std {
            None => Dist::Categorical(out.primary.log_softmax(1, Kind::Float)),
            Some(log_std) => Dist::Gaussian {
                mean: &out.primary,
                log_std,
            },
        }
    }

    /// `log pi(a|s)` per sample, `[N]`: the log-softmax at `actions` (`[N, 1]`), or the
    /// diagonal Gaussian's log-density at `commands` (`[N, D]`, the samples as drawn).
    fn log_prob(&self, actions: &Tensor, commands: &Tensor) -> Tensor {
        match self {
            Dist::Categorical(log_all) => log_all.gather(1, actions, false).squeeze_dim(1),
            Dist::Gaussian { mean, log_std } => {
                let z = (commands - *mean) / log_std.exp();
                (z.square() * -0.5 - *log_std - f64::from(HALF_LN_2PI)).sum_dim_intlist(
                    1,
                    false,
                    Kind::Float,
                )
            }
        }
    }

    /// The entropy per sample, `[N]`; a Gaussian's is `sum(log_std + 1/2 + ln(2 pi)/2)`, the
    /// same for every sample.
    fn entropy(&self) -> Tensor {
        match self {
            Dist::Categorical(log_all) => {
                -(log_all.exp() * log_all).sum_dim_intlist(1, false, Kind::Float)
            }
            Dist::Gaussian { mean, log_std } => (*log_std + 0.5 + f64::from(HALF_LN_2PI))
                .sum(Kind::Float)
                .expand([mean.size()[0]], false),
        }
    }
}

/// Fisher-Yates shuffle from `rng`.
fn shuffle(v: &mut [usize], rng: &mut SplitMix64) {
    for i in (1..v.len()).rev() {
        let j = rng.below_usize(i + 1);
        v.swap(i, j);
    }
}

impl Algorithm for Ppo {
    fn name(&self) -> &'static str {
        "ppo"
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
        let (s, versions) = match self.update_rollout(p.updates, max_loss)? {
            Ok(x) => x,
            Err((reason, loss)) => return Some(UpdateSummary::skipped(reason, loss)),
        };
        for &v in versions {
            lag.record(version.saturating_sub(v));
        }
        let w = &mut self.window.0;
        w.policy_loss += s.policy_loss;
        w.value_loss += s.value_loss;
        w.entropy += s.entropy;
        w.mean_value += s.mean_value;
        w.mean_rho += s.mean_rho;
        w.approx_kl += s.approx_kl;
        w.clip_fraction += s.clip_fraction;
        self.window.1 += 1;
        Some(UpdateSummary {
            loss: s.loss,
            grad_norm: s.grad_norm,
            samples: self.cfg.rollout_len() as u64,
            target_synced: false,
            skipped: None,
        })
    }

    fn env_steps_wanted(&self, p: &TrainingProgress, received: u64, slack: u64) -> u64 {
        if self.can_update() {
            return received;
        }
        if !self.cfg.lock_step {
            // One rollout's worth beyond what has arrived, not the whole slack: every actor
            // counts its own steps against the level, so two actors with the full slack made
            // four rollouts while the learner trained one, and the queue dropped half of
            // them. The level still slides with `received`, so many envs whose partial
            // segments hold more than a rollout keep stepping.
            return received + slack.min(self.cfg.rollout_len() as u64);
        }
        let batch = self.cfg.rollout_len() as u64;
        lock_step_level(self.env_steps_at_update, batch, p.env_steps, received)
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
        p.replay_rng = self.rng.state();
    }

    fn take_metrics(&mut self, _p: &TrainingProgress, r: &mut MetricsRecord) {
        let (w, n) = std::mem::take(&mut self.window);
        let mean = |x: f64| (n > 0).then(|| x / n as f64);
        r.mean_value = mean(w.mean_value);
        r.policy_loss = mean(w.policy_loss);
        r.value_loss = mean(w.value_loss);
        r.entropy = mean(w.entropy);
        r.mean_rho = mean(w.mean_rho);
        r.approx_kl = mean(w.approx_kl);
        r.clip_fraction = mean(w.clip_fraction);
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
        r.adam(&mut self.adam)?;
        self.rng = SplitMix64::new(r.progress().replay_rng);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfleet_core::config::LearnerConfig;

    /// A PPO learner on 4-wide observations and 3 actions, and `segments` two-step segments of
    /// random data from two envs.
    fn ppo_with_data(cfg: &PpoConfig, segments: u64) -> Ppo {
        let l = LearnerConfig {
            algo: navfleet_core::config::Algo::Ppo,
            ..Default::default()
        };
        let layout = l.build_layout(4, 3).expect("layout");
        let mut p = Ppo::new(cfg, &layout, 1, 2).expect("ppo");
        let mut rng = SplitMix64::new(5);
        let mut lag = LagWindow::default();
        for k in 0..segments * cfg.n_steps as u64 {
            let obs: Vec<f32> = (0..4).map(|_| rng.next_f32()).collect();
            p.ingest(
                &TransitionRef {
                    actor_id: 0,
                    env_index: (k % 2) as u32,
                    seq: k / 2,
                    policy_version: 0,
                    obs: &obs,
                    action: (k % 3) as u32,
                    command: [0.0; 2],
                    reward: rng.next_f32(),
                    terminated: false,
                    truncated: false,
                    next_obs: &obs,
                    behaviour_log_prob: -(3f32).ln(),
                },
                0,
                &mut lag,
            );
        }
        p
    }

    #[test]
    fn a_rollout_runs_every_epoch_and_minibatch_and_moves_the_policy() {
        let cfg = PpoConfig {
            n_steps: 4,
            batch_segments: 4,
            epochs: 3,
            minibatches: 2,
            ..Default::default()
        };
        let mut p = ppo_with_data(&cfg, 4);
        let before = p.net.export();
        let (s, versions) = p.update_rollout(0, 1e10).expect("ready").expect("applied");
        assert_eq!(s.steps, 6);
        assert_eq!(versions.len(), 16);
        assert_eq!(p.adam.steps(), 6);
        assert_ne!(p.net.export(), before);
        // Fresh weights act almost uniformly, as the behaviour policy did: ratios near 1.
        assert!((s.mean_rho - 1.0).abs() < 0.2, "{}", s.mean_rho);
        assert!(s.clip_fraction >= 0.0 && s.clip_fraction <= 1.0);
        assert!(
            p.update_rollout(1, 1e10).is_none(),
            "one rollout of data, one update"
        );
    }

    #[test]
    fn a_loss_that_fails_the_guard_mid_rollout_restores_the_rollouts_start() {
        // A huge rate: the first minibatch step is applied, the second one's loss explodes.
        let cfg = PpoConfig {
            lr: 1e12,
            n_steps: 4,
            batch_segments: 4,
            epochs: 2,
            minibatches: 2,
            ..Default::default()
        };
        let mut p = ppo_with_data(&cfg, 4);
        let before = p.net.export();
        let m_before = p.adam.moments().0.copy();
        match p.update_rollout(0, 1e10).expect("ready") {
            Err((_, loss)) => assert!(!loss.is_finite() || loss.abs() > 1e10, "{loss}"),
            Ok((s, _)) => panic!("a 1e12 learning rate was applied: {s:?}"),
        }
        assert_eq!(p.net.export(), before);
        assert_eq!(p.adam.steps(), 0);
        assert_eq!(to_vec_f32(p.adam.moments().0), to_vec_f32(&m_before));
    }

    #[test]
    fn the_gaussian_log_prob_and_entropy_match_their_definitions() {
        // Means [2, 2] and log-std [2] as the network gives them; commands as drawn.
        let mean = [0.1f32, -0.4, 0.7, 0.0];
        let log_std = [-0.5f32, 0.3];
        let cmd = [0.3f32, -1.2, 0.2, 0.5];
        let out = NetOut {
            primary: Tensor::from_slice(&mean).view([2, 2]),
            value: None,
            log_std: Some(Tensor::from_slice(&log_std)),
        };
        let dist = Dist::of(&out);
        let lp = dist.log_prob(
            &Tensor::zeros([2, 1], (Kind::Int64, tch::Device::Cpu)),
            &Tensor::from_slice(&cmd).view([2, 2]),
        );
        let ent = dist.entropy();
        let (lp, ent) = (to_vec_f32(&lp), to_vec_f32(&ent));
        for i in 0..2 {
            let want = navfleet_core::policy::gaussian_log_prob(
                &cmd[2 * i..2 * i + 2],
                &mean[2 * i..2 * i + 2],
                &log_std,
            );
            assert!((lp[i] - want).abs() < 1e-5, "{} vs {want}", lp[i]);
            // Entropy of a diagonal Gaussian: sum of (1/2) ln(2 pi e sigma^2).
            let h: f64 = log_std
                .iter()
                .map(|&l| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln() + l as f64)
                .sum();
            assert!((f64::from(ent[i]) - h).abs() < 1e-5);
        }
    }

    #[test]
    fn the_shuffle_is_a_permutation_and_its_stream_resumes() {
        let mut v: Vec<usize> = (0..50).collect();
        let mut rng = SplitMix64::new(3);
        shuffle(&mut v, &mut rng);
        let mut sorted = v.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..50).collect::<Vec<_>>());
        assert_ne!(v, sorted);
        let mut resumed = SplitMix64::new(rng.state());
        assert_eq!(resumed.next_u64(), rng.next_u64());
    }
}
