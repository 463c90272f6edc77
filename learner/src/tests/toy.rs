//! DQN, A2C and PPO each solve a tiny deterministic task in-process within a bounded number of
//! updates, acting through the exported weights and the actors' pure-Rust policy (so the whole
//! publish -> act -> ingest -> update loop is exercised).
//!
//! Task: a chain of `L` states, one-hot observations, start at 0; action 1 moves right, 0 left
//! (clamped at 0). Reaching state L-1 gives +1 and terminates; every other step gives -0.01;
//! episodes are truncated after 20 steps. The optimal policy moves right everywhere.

use navfleet_core::config::{Algo, LearnerConfig, ReplayRatio};
use navfleet_core::policy::{epsilon_greedy, sample_from_logits, sample_key, Policy};
use navfleet_core::seed::SplitMix64;

use crate::ingest::TransitionRef;
use crate::learner::Learner;

const L: usize = 5;
const ENVS: usize = 8;

struct Chain {
    pos: usize,
    t: usize,
    seq: u64,
}

fn one_hot(p: usize) -> Vec<f32> {
    let mut o = vec![0.0; L];
    o[p] = 1.0;
    o
}

/// Runs `steps` vectorised env steps, publishing weights whenever due; returns the learner.
fn train(mut l: Learner, steps: usize, max_updates: u64) -> Learner {
    let mut envs: Vec<Chain> = (0..ENVS)
        .map(|_| Chain {
            pos: 0,
            t: 0,
            seq: 0,
        })
        .collect();
    let mut rng = SplitMix64::new(42);
    let mut buf = Vec::new();
    let mut hdr = l.export_weights(&mut buf).unwrap();
    let mut policy = Policy::from_flat(l.layout(), &buf).unwrap();
    for _ in 0..steps {
        for (e, env) in envs.iter_mut().enumerate() {
            let obs = one_hot(env.pos);
            let (a, logp) = if l.layout().kind.is_q() {
                let q = policy.q_values(&obs).unwrap();
                let eps = l.epsilon_for_actor(0, 1) as f32;
                epsilon_greedy(&q, eps, rng.next_f32(), rng.next_f32())
            } else {
                let logits = policy
                    .logits(&obs, sample_key(0, e as u32, env.seq))
                    .unwrap();
                sample_from_logits(&logits, rng.next_f32())
            };
            env.pos = if a == 1 {
                env.pos + 1
            } else {
                env.pos.saturating_sub(1)
            };
            env.t += 1;
            let terminated = env.pos == L - 1;
            let truncated = !terminated && env.t >= 20;
            let reward = if terminated { 1.0 } else { -0.01 };
            let next = one_hot(env.pos);
            l.ingest(&TransitionRef {
                actor_id: 0,
                env_index: e as u32,
                seq: env.seq,
                policy_version: hdr.version,
                obs: &obs,
                action: a,
                command: [0.0; 2],
                reward,
                terminated,
                truncated,
                next_obs: &next,
                behaviour_log_prob: logp,
            })
            .unwrap();
            env.seq += 1;
            if terminated || truncated {
                env.pos = 0;
                env.t = 0;
            }
        }
        while l.step().is_some() {}
        if l.publish_due() {
            hdr = l.export_weights(&mut buf).unwrap();
            policy = Policy::from_flat(l.layout(), &buf).unwrap();
        }
        if l.progress().updates >= max_updates {
            break;
        }
    }
    l
}

fn greedy_is_right_everywhere(l: &mut Learner) -> Vec<usize> {
    let mut buf = Vec::new();
    l.export_weights(&mut buf).unwrap();
    let p = Policy::from_flat(l.layout(), &buf).unwrap();
    (0..L - 1)
        .filter(|&s| {
            let out = if l.layout().kind.is_q() {
                p.q_values(&one_hot(s)).unwrap()
            } else {
                p.logits(&one_hot(s), 0).unwrap()
            };
            out[1] <= out[0]
        })
        .collect()
}

#[test]
fn dqn_solves_chain() {
    let mut c = LearnerConfig {
        seed: 7,
        ..Default::default()
    };
    c.network.hidden = vec![32];
    c.dqn.lr = 1e-3;
    c.dqn.gamma = 0.9;
    c.dqn.batch_size = 32;
    c.dqn.replay_capacity = 5_000;
    c.dqn.learning_starts = 200;
    c.dqn.replay_ratio = ReplayRatio::Ratio(0.25);
    c.dqn.target_update_interval = 200;
    c.dqn.epsilon.total_env_steps = 4_000;
    c.dqn.epsilon.fraction = 0.5;
    c.dqn.n_step = 2;
    let l = Learner::new(c, L, 2).unwrap();
    let mut l = train(l, 800, 1_500);
    let wrong = greedy_is_right_everywhere(&mut l);
    assert!(l.progress().updates <= 1_500);
    assert!(
        wrong.is_empty(),
        "greedy action is not 'right' in states {wrong:?} after {} updates",
        l.progress().updates
    );
}

#[test]
fn a2c_solves_chain() {
    let mut c = LearnerConfig {
        algo: Algo::A2c,
        seed: 7,
        ..Default::default()
    };
    c.network.hidden = vec![32];
    c.a2c.lr = 3e-3;
    c.a2c.gamma = 0.9;
    c.a2c.n_steps = 5;
    c.a2c.batch_segments = ENVS;
    c.a2c.max_grad_norm = 1.0;
    c.a2c.vtrace = true;
    let l = Learner::new(c, L, 2).unwrap();
    let mut l = train(l, 2_500, 400);
    let wrong = greedy_is_right_everywhere(&mut l);
    assert!(
        wrong.is_empty(),
        "most likely action is not 'right' in states {wrong:?} after {} updates",
        l.progress().updates
    );
}

#[test]
fn ppo_solves_chain() {
    let mut c = LearnerConfig {
        algo: Algo::Ppo,
        seed: 7,
        ..Default::default()
    };
    c.network.hidden = vec![32];
    c.ppo.lr = 3e-3;
    c.ppo.gamma = 0.9;
    c.ppo.n_steps = 5;
    c.ppo.batch_segments = ENVS;
    c.ppo.minibatches = 2;
    c.ppo.lr_end = Some(1e-4);
    c.ppo.anneal_updates = 100;
    let l = Learner::new(c, L, 2).unwrap();
    let mut l = train(l, 2_500, 150);
    let wrong = greedy_is_right_everywhere(&mut l);
    assert!(
        wrong.is_empty(),
        "most likely action is not 'right' in states {wrong:?} after {} updates",
        l.progress().updates
    );
}

/// The continuous toy: a one-step task whose context `c` (one of four values, inside the box so
/// that clipping never flattens the reward near a target) asks for the
/// command `(c, -c / 2)` in unit coordinates; the reward is minus the squared distance of the
/// applied (clipped) command from it. A Gaussian PPO policy must move its mean to the target of
/// every context and narrow its standard deviation.
#[test]
fn ppo_gaussian_learns_a_continuous_target() {
    use navfleet_core::config::PpoActions;
    use navfleet_core::policy::{sample_gaussian, standard_normal};
    const CONTEXTS: [f32; 4] = [-0.6, -0.2, 0.3, 0.7];
    let target = |c: f32| [c, -0.5 * c];
    let mut c = LearnerConfig {
        algo: Algo::Ppo,
        seed: 11,
        ..Default::default()
    };
    c.network.hidden = vec![32];
    c.ppo.actions = PpoActions::Continuous;
    c.ppo.lr = 1e-3;
    c.ppo.n_steps = 4;
    c.ppo.batch_segments = ENVS;
    c.ppo.minibatches = 2;
    c.ppo.entropy_coef = 0.0;
    let mut l = Learner::new(c, 2, 9).unwrap();
    assert!(l.layout().is_gaussian());
    assert_eq!(l.layout().n_actions, 2);
    let mut rng = SplitMix64::new(5);
    let mut buf = Vec::new();
    let mut hdr = l.export_weights(&mut buf).unwrap();
    let mut policy = Policy::from_flat(l.layout(), &buf).unwrap();
    let std0 = policy.log_std().unwrap()[0].exp();
    let mut seqs = [0u64; ENVS];
    for _ in 0..3_000 {
        for (e, seq) in seqs.iter_mut().enumerate() {
            let ctx = CONTEXTS[rng.below(CONTEXTS.len() as u64) as usize];
            let obs = [ctx, 1.0];
            let mean = policy.mean_action(&obs, 0).unwrap();
            let z = [
                standard_normal(rng.next_f32(), rng.next_f32()),
                standard_normal(rng.next_f32(), rng.next_f32()),
            ];
            let mut u = [0.0f32; 2];
            let logp = sample_gaussian(&mean, policy.log_std().unwrap(), &z, &mut u);
            let t = target(ctx);
            let reward = -(0..2)
                .map(|k| (u[k].clamp(-1.0, 1.0) - t[k]).powi(2))
                .sum::<f32>();
            l.ingest(&TransitionRef {
                actor_id: 0,
                env_index: e as u32,
                seq: *seq,
                policy_version: hdr.version,
                obs: &obs,
                action: 0,
                command: u,
                reward,
                terminated: true,
                truncated: false,
                next_obs: &obs,
                behaviour_log_prob: logp,
            })
            .unwrap();
            *seq += 1;
        }
        while l.step().is_some() {}
        if l.publish_due() {
            hdr = l.export_weights(&mut buf).unwrap();
            policy = Policy::from_flat(l.layout(), &buf).unwrap();
        }
    }
    l.export_weights(&mut buf).unwrap();
    let p = Policy::from_flat(l.layout(), &buf).unwrap();
    for ctx in CONTEXTS {
        let m = p.mean_action(&[ctx, 1.0], 0).unwrap();
        let t = target(ctx);
        let err = (m[0] - t[0]).abs().max((m[1] - t[1]).abs());
        assert!(
            err < 0.1,
            "context {ctx}: mean {m:?}, target {t:?} after {} updates",
            l.progress().updates
        );
    }
    let std: Vec<f32> = p.log_std().unwrap().iter().map(|v| v.exp()).collect();
    assert!(
        std.iter().all(|&s| s < 0.5 * std0),
        "std {std:?} did not narrow from {std0}"
    );
}
