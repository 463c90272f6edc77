//! n-step returns, V-trace and GAE equal naive reference loops written from the definitions.

use navfleet_core::seed::SplitMix64;

use super::uniform;
use crate::dqn::NStepAssembler;
use crate::ingest::TransitionRef;
use crate::returns::{gae, vtrace_targets, SegmentView};

#[derive(Clone)]
struct Rec {
    env: u32,
    seq: u64,
    id: f32,
    reward: f32,
    term: bool,
    trunc: bool,
}

#[test]
fn nstep_assembler_matches_naive_sums() {
    let gamma = 0.9f32;
    let n = 3;
    let mut rng = SplitMix64::new(11);
    // Two interleaved env streams with episode ends and a seq gap in each.
    let mut streams: Vec<Vec<Rec>> = vec![Vec::new(), Vec::new()];
    let mut id = 0.0;
    for (env, s) in streams.iter_mut().enumerate() {
        let mut seq = 0u64;
        for k in 0..40 {
            if k == 17 {
                seq += 3; // lost transitions
            }
            let u = rng.next_f32();
            id += 1.0;
            s.push(Rec {
                env: env as u32,
                seq,
                id,
                reward: rng.next_f32() * 2.0 - 1.0,
                term: u < 0.1,
                trunc: (0.1..0.15).contains(&u),
            });
            seq += 1;
        }
    }
    let mut asm = NStepAssembler::new(n, f64::from(gamma));
    // (obs id, return, discount, next_obs id) of every emitted transition.
    let mut got: Vec<(f32, f32, f32, f32)> = Vec::new();
    for k in 0..40 {
        for s in &streams {
            let r = &s[k];
            let obs = [r.id];
            let next = [r.id + 0.5];
            asm.push(
                &TransitionRef {
                    actor_id: 0,
                    env_index: r.env,
                    seq: r.seq,
                    policy_version: 0,
                    obs: &obs,
                    action: 0,
                    command: [0.0; 2],
                    reward: r.reward,
                    terminated: r.term,
                    truncated: r.trunc,
                    next_obs: &next,
                    behaviour_log_prob: 0.0,
                },
                |x| got.push((x.obs[0], x.reward, x.discount, x.next_obs[0])),
            );
        }
    }
    // Naive: for each step t, walk forward up to n steps, stopping after an episode end or
    // before a seq gap; steps whose horizon reaches the end of the data are still pending.
    let mut expected = Vec::new();
    for s in &streams {
        for t in 0..s.len() {
            let mut ret = 0.0f32;
            let mut h = 0;
            let mut bootstrap = true;
            let mut complete = false;
            loop {
                let k = t + h;
                ret += gamma.powi(h as i32) * s[k].reward;
                h += 1;
                if s[k].term || s[k].trunc {
                    bootstrap = !s[k].term;
                    complete = true;
                    break;
                }
                if h == n {
                    complete = true;
                    break;
                }
                if k + 1 >= s.len() {
                    break;
                }
                if s[k + 1].seq != s[k].seq + 1 {
                    complete = true;
                    break;
                }
            }
            if complete {
                let disc = if bootstrap { gamma.powi(h as i32) } else { 0.0 };
                expected.push((s[t].id, ret, disc, s[t + h - 1].id + 0.5));
            }
        }
    }
    assert_eq!(asm.gaps, 2);
    assert_eq!(got.len(), expected.len());
    got.sort_by(|a, b| a.0.total_cmp(&b.0));
    expected.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!(g.0, e.0);
        assert!((g.1 - e.1).abs() < 1e-5, "id {}: {} vs {}", e.0, g.1, e.1);
        assert!((g.2 - e.2).abs() < 1e-6, "id {}: {} vs {}", e.0, g.2, e.2);
        assert_eq!(g.3, e.3, "id {}", e.0);
    }
}

#[test]
fn one_step_assembly_passes_every_transition_through() {
    let gamma = 0.99f32;
    let mut asm = NStepAssembler::new(1, f64::from(gamma));
    let mut got = Vec::new();
    // A seq gap, a terminal and a truncation: each record comes out at once, unchanged, with
    // discount 0 only at the terminal.
    for (seq, term, trunc) in [(0u64, false, false), (5, true, false), (6, false, true)] {
        let obs = [seq as f32];
        let next = [seq as f32 + 0.5];
        asm.push(
            &TransitionRef {
                actor_id: 1,
                env_index: 2,
                seq,
                policy_version: seq,
                obs: &obs,
                action: 1,
                command: [0.0; 2],
                reward: 2.0,
                terminated: term,
                truncated: trunc,
                next_obs: &next,
                behaviour_log_prob: 0.0,
            },
            |x| got.push((x.obs[0], x.reward, x.discount, x.next_obs[0], x.version)),
        );
    }
    assert_eq!(
        got,
        vec![
            (0.0, 2.0, gamma, 0.5, 0),
            (5.0, 2.0, 0.0, 5.5, 5),
            (6.0, 2.0, gamma, 6.5, 6)
        ]
    );
    assert_eq!(asm.gaps, 0);
}

struct Case {
    t: usize,
    b: usize,
    r: Vec<f32>,
    v: Vec<f32>,
    nv: Vec<f32>,
    term: Vec<bool>,
    end: Vec<bool>,
    lr: Vec<f32>,
}

fn random_case(seed: u64) -> Case {
    let (t, b) = (7, 4);
    let n = t * b;
    let mut rng = SplitMix64::new(seed);
    let mut term = vec![false; n];
    let mut end = vec![false; n];
    for i in 0..n {
        let u = rng.next_f32();
        term[i] = u < 0.12;
        end[i] = u < 0.24; // the rest of them are truncations
    }
    Case {
        t,
        b,
        r: uniform(&mut rng, n, 1.0),
        v: uniform(&mut rng, n, 1.0),
        nv: uniform(&mut rng, n, 1.0),
        term,
        end,
        lr: uniform(&mut rng, n, 1.0),
    }
}

/// V-trace from its definition (Espeholt et al. 2018, eq. 1): for each s,
/// v_s = V(x_s) + sum_{t=s}^{e} gamma^{t-s} (prod_{i=s}^{t-1} c_i) delta_t, where e is the first
/// episode end at or after s, or the segment's last step.
fn naive_vtrace(c: &Case, gamma: f32, rho_bar: f32, c_bar: f32) -> (Vec<f32>, Vec<f32>) {
    let idx = |t: usize, b: usize| t * c.b + b;
    let mut vs = vec![0.0; c.t * c.b];
    let mut adv = vec![0.0; c.t * c.b];
    for b in 0..c.b {
        let e_of = |s: usize| (s..c.t).find(|&t| c.end[idx(t, b)]).unwrap_or(c.t - 1);
        for s in 0..c.t {
            let e = e_of(s);
            let mut sum = 0.0f32;
            for t in s..=e {
                let i = idx(t, b);
                let rho = c.lr[i].exp().min(rho_bar);
                let nt = if c.term[i] { 0.0 } else { 1.0 };
                let delta = rho * (c.r[i] + gamma * nt * c.nv[i] - c.v[i]);
                let mut prod = 1.0f32;
                for k in s..t {
                    prod *= c.lr[idx(k, b)].exp().min(c_bar);
                }
                sum += gamma.powi((t - s) as i32) * prod * delta;
            }
            vs[idx(s, b)] = c.v[idx(s, b)] + sum;
        }
        for s in 0..c.t {
            let i = idx(s, b);
            let q = if s < e_of(s) {
                vs[idx(s + 1, b)]
            } else {
                c.nv[i]
            };
            let rho = c.lr[i].exp().min(rho_bar);
            let nt = if c.term[i] { 0.0 } else { 1.0 };
            adv[i] = rho * (c.r[i] + gamma * nt * q - c.v[i]);
        }
    }
    (vs, adv)
}

fn view(c: &Case, zero_ratio: bool) -> (SegmentView<'_>, Vec<f32>) {
    let zeros = vec![0.0; c.t * c.b];
    (
        SegmentView {
            t: c.t,
            b: c.b,
            rewards: &c.r,
            values: &c.v,
            next_values: &c.nv,
            terminated: &c.term,
            episode_end: &c.end,
            log_ratio: if zero_ratio { &[] } else { &c.lr },
        },
        zeros,
    )
}

#[test]
fn vtrace_matches_definition() {
    for seed in 0..5 {
        let c = random_case(seed);
        for (rb, cb) in [(1.0, 1.0), (2.0, 0.5), (f32::INFINITY, f32::INFINITY)] {
            let (v, _) = view(&c, false);
            let (vs, adv) = vtrace_targets(&v, 0.95, rb, cb);
            let (evs, eadv) = naive_vtrace(&c, 0.95, rb, cb);
            for i in 0..vs.len() {
                assert!(
                    (vs[i] - evs[i]).abs() < 1e-4,
                    "seed {seed} i {i}: {} vs {}",
                    vs[i],
                    evs[i]
                );
                assert!(
                    (adv[i] - eadv[i]).abs() < 1e-4,
                    "seed {seed} i {i}: {} vs {}",
                    adv[i],
                    eadv[i]
                );
            }
        }
    }
}

#[test]
fn on_policy_targets_are_n_step_returns() {
    // With zero log-ratios vs_s is the discounted reward sum to the segment or episode end,
    // bootstrapped from V(next) unless that end is terminal.
    let gamma = 0.99f32;
    for seed in 10..15 {
        let mut c = random_case(seed);
        // Inside an episode next_obs_t is obs_{t+1}, so the learner's V(next_t) equals
        // V(x_{t+1}); the identity below relies on it.
        for t in 0..c.t - 1 {
            for b in 0..c.b {
                if !c.end[t * c.b + b] {
                    c.nv[t * c.b + b] = c.v[(t + 1) * c.b + b];
                }
            }
        }
        let (mut v, zeros) = view(&c, true);
        v.log_ratio = &zeros;
        let (vs, adv) = vtrace_targets(&v, gamma, f32::INFINITY, f32::INFINITY);
        for b in 0..c.b {
            for s in 0..c.t {
                let e = (s..c.t).find(|&t| c.end[t * c.b + b]).unwrap_or(c.t - 1);
                let mut ret = 0.0f32;
                for t in s..=e {
                    ret += gamma.powi((t - s) as i32) * c.r[t * c.b + b];
                }
                let ie = e * c.b + b;
                if !c.term[ie] {
                    ret += gamma.powi((e - s + 1) as i32) * c.nv[ie];
                }
                let i = s * c.b + b;
                assert!((vs[i] - ret).abs() < 1e-4, "{} vs {ret}", vs[i]);
                assert!((adv[i] - (ret - c.v[i])).abs() < 1e-4);
            }
        }
    }
}

/// GAE from its definition (Schulman et al. 2016, eq. 16): adv_s = sum_{t=s}^{e}
/// (gamma lambda)^{t-s} delta_t, with e the first episode end at or after s, or the segment's
/// last step.
fn naive_gae(c: &Case, gamma: f32, lambda: f32) -> Vec<f32> {
    let idx = |t: usize, b: usize| t * c.b + b;
    let mut adv = vec![0.0; c.t * c.b];
    for b in 0..c.b {
        for s in 0..c.t {
            let e = (s..c.t).find(|&t| c.end[idx(t, b)]).unwrap_or(c.t - 1);
            let mut sum = 0.0f32;
            for t in s..=e {
                let i = idx(t, b);
                let nt = if c.term[i] { 0.0 } else { 1.0 };
                let delta = c.r[i] + gamma * nt * c.nv[i] - c.v[i];
                sum += (gamma * lambda).powi((t - s) as i32) * delta;
            }
            adv[idx(s, b)] = sum;
        }
    }
    adv
}

#[test]
fn gae_matches_definition_and_its_lambda_one_targets_are_the_a2c_ones() {
    for seed in 20..25 {
        let c = random_case(seed);
        let (v, _) = view(&c, false);
        for lambda in [0.0f32, 0.5, 0.95, 1.0] {
            let (adv, ret) = gae(&v, 0.97, lambda);
            let expect = naive_gae(&c, 0.97, lambda);
            for i in 0..adv.len() {
                assert!(
                    (adv[i] - expect[i]).abs() < 1e-4,
                    "seed {seed} lambda {lambda} i {i}"
                );
                assert!((ret[i] - (adv[i] + c.v[i])).abs() < 1e-6);
            }
        }
        // lambda = 0 is the one-step TD error.
        let (adv0, _) = gae(&v, 0.97, 0.0);
        let i = 3;
        let nt = if c.term[i] { 0.0 } else { 1.0 };
        assert!((adv0[i] - (c.r[i] + 0.97 * nt * c.nv[i] - c.v[i])).abs() < 1e-6);
        // lambda = 1: the targets are V-trace's on-policy ones (plain n-step A2C).
        let (mut v1, zeros) = view(&c, true);
        v1.log_ratio = &zeros;
        let (_, ret1) = gae(&v1, 0.97, 1.0);
        let (vs, _) = vtrace_targets(&v1, 0.97, f32::INFINITY, f32::INFINITY);
        for i in 0..vs.len() {
            assert!((ret1[i] - vs[i]).abs() < 1e-4, "seed {seed} i {i}");
        }
    }
}
