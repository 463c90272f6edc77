//! The actors' pure-Rust forward equals the learner's tch forward (max abs diff <= 1e-5) for
//! every network type and every batched kernel this CPU has, on random weights and inputs, and
//! picks the same greedy actions.

use navfleet_core::policy::{
    argmax, Activation, Isa, LocalNotionSpec, NetworkLayout, Policy, ShuffleMode,
};
use navfleet_core::seed::SplitMix64;
use tch::Tensor;

use super::uniform;
use crate::net::{to_vec_f32, TchNet};

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// The kernels this CPU runs: the packed ones it has and nalgebra's product (`Baseline`).
fn kernels() -> Vec<Isa> {
    [Isa::Avx512, Isa::Avx2, Isa::Baseline]
        .into_iter()
        .filter(|i| i.available())
        .collect()
}

fn check(layout: &NetworkLayout, seed: u64) {
    for isa in kernels() {
        check_with(layout, seed, isa);
    }
}

fn check_with(layout: &NetworkLayout, seed: u64, isa: Isa) {
    let net = TchNet::new(layout, seed).unwrap();
    let flat = net.export();
    let policy = Policy::from_flat_with(layout, &flat, isa).unwrap();
    let mut rng = SplitMix64::new(seed ^ 99);
    // A ragged batch: two whole AVX-512 tiles and one sample of a third.
    let batch = 33;
    let obs = uniform(&mut rng, batch * layout.obs_dim, 3.0);
    let keys: Vec<u64> = (0..batch).map(|_| rng.next_u64()).collect();
    let t_obs = Tensor::from_slice(&obs).view([batch as i64, layout.obs_dim as i64]);
    let out = tch::no_grad(|| net.forward(&t_obs, &keys));
    let rust = policy.forward_batch_keyed(&obs, batch, &keys).unwrap();
    let d = max_diff(&to_vec_f32(&out.primary), &rust.primary);
    assert!(
        d <= 1e-5,
        "{:?} {isa:?}: primary max abs diff {d}",
        layout.kind
    );
    if let Some(v) = out.value {
        let dv = max_diff(&to_vec_f32(&v), &rust.value);
        assert!(
            dv <= 1e-5,
            "{:?} {isa:?}: value max abs diff {dv}",
            layout.kind
        );
    }
    // One sample at a time (the evaluation's and the Python policy's path, which has its own
    // single-sample dense layer) matches the same rows of the batched tch output.
    let (d_obs, n_out) = (layout.obs_dim, rust.primary.len() / batch);
    let tch_rows = to_vec_f32(&out.primary);
    for i in 0..batch {
        let one = policy
            .forward_batch_keyed(&obs[i * d_obs..(i + 1) * d_obs], 1, &keys[i..i + 1])
            .unwrap();
        let d = max_diff(&tch_rows[i * n_out..(i + 1) * n_out], &one.primary);
        assert!(
            d <= 1e-5,
            "{:?}: sample {i} alone: max abs diff {d}",
            layout.kind
        );
    }
    if let Some(ls) = &out.log_std {
        assert_eq!(Some(to_vec_f32(ls).as_slice()), policy.log_std());
    }
    // Outputs must not be trivially zero (a forward that ignores weights would pass otherwise).
    assert!(rust.primary.iter().any(|v| v.abs() > 1e-3));
}

#[test]
fn mlp_q_paper_001() {
    check(
        &NetworkLayout::mlp_q(12, 5, &[256, 256, 256], &[], Activation::Relu, false).unwrap(),
        1,
    );
}

#[test]
fn every_kernel_picks_the_greedy_actions_of_tch() {
    // The default Q-network on 4,096 random observations: the argmax of every row agrees with
    // libtorch's wherever the best two Q-values are further apart than the parity tolerance
    // (closer than that, either answer is within rounding of the other).
    let layout =
        NetworkLayout::mlp_q(12, 5, &[256, 256, 256], &[], Activation::Relu, false).unwrap();
    let net = TchNet::new(&layout, 21).unwrap();
    let flat = net.export();
    let batch = 4096;
    let obs = uniform(&mut SplitMix64::new(22), batch * 12, 3.0);
    let t_obs = Tensor::from_slice(&obs).view([batch as i64, 12]);
    let q_tch = to_vec_f32(&tch::no_grad(|| net.forward(&t_obs, &[])).primary);
    for isa in kernels() {
        let policy = Policy::from_flat_with(&layout, &flat, isa).unwrap();
        // In the actors' batches of 32.
        let mut q = Vec::with_capacity(batch * 5);
        for chunk in obs.chunks(32 * 12) {
            q.extend(
                policy
                    .forward_batch(chunk, chunk.len() / 12)
                    .unwrap()
                    .primary,
            );
        }
        let (mut compared, mut ties) = (0, 0);
        for (row_t, row_r) in q_tch.chunks(5).zip(q.chunks(5)) {
            let mut sorted = row_t.to_vec();
            sorted.sort_by(|a, b| b.total_cmp(a));
            if sorted[0] - sorted[1] <= 2e-5 {
                ties += 1;
                continue;
            }
            compared += 1;
            assert_eq!(
                argmax(row_t),
                argmax(row_r),
                "{isa:?}: {row_t:?} vs {row_r:?}"
            );
        }
        assert!(
            compared > batch * 9 / 10,
            "{isa:?}: only {compared} rows compared, {ties} ties"
        );
    }
}

#[test]
fn dueling_q() {
    check(
        &NetworkLayout::mlp_q(12, 5, &[64, 64], &[32], Activation::Relu, true).unwrap(),
        2,
    );
}

#[test]
fn mlp_actor_critic_tanh() {
    check(
        &NetworkLayout::mlp_actor_critic(12, 5, &[64, 64], &[16], Activation::Tanh).unwrap(),
        3,
    );
}

#[test]
fn gaussian_actor_critics_and_their_log_std() {
    let mlp = NetworkLayout::mlp_actor_critic(12, 2, &[32, 32], &[8], Activation::Tanh)
        .unwrap()
        .into_gaussian()
        .unwrap();
    check(&mlp, 21);
    let spec = LocalNotionSpec {
        lidar_offset: 0,
        n_pairs: 5,
        shuffle: ShuffleMode::PerSample,
        shuffle_seed: 3,
    };
    let ln = NetworkLayout::local_notion(12, 2, spec, &[4], &[16], &[16], &[], Activation::Relu)
        .unwrap()
        .into_gaussian()
        .unwrap();
    check(&ln, 22);
    // The log-std is the flat vector's last tensor on both sides, and is saved by name.
    let mut net = TchNet::new(&mlp, 3).unwrap();
    net.set_log_std(-0.7);
    let p = Policy::from_flat(&mlp, &net.export()).unwrap();
    assert_eq!(p.log_std(), Some([-0.7f32, -0.7].as_slice()));
    let named = net.named_tensors();
    assert_eq!(named.last().unwrap().0, "policy.log_std");
    assert_eq!(to_vec_f32(&named.last().unwrap().1), vec![-0.7f32, -0.7]);
}

#[test]
fn local_notion_every_shuffle_mode() {
    for (i, shuffle) in [ShuffleMode::Off, ShuffleMode::Fixed, ShuffleMode::PerSample]
        .into_iter()
        .enumerate()
    {
        // Goal inputs on both sides of the LiDAR block exercise the concatenation order.
        let spec = LocalNotionSpec {
            lidar_offset: 1,
            n_pairs: 6,
            shuffle,
            shuffle_seed: 17,
        };
        let layout = NetworkLayout::local_notion(
            14,
            4,
            spec,
            &[2, 4],
            &[32, 16, 16, 16],
            &[32, 16],
            &[8],
            Activation::Relu,
        )
        .unwrap();
        check(&layout, 10 + i as u64);
    }
}

#[test]
fn per_sample_shuffle_changes_outputs() {
    // Guards the test above: if the shuffle were ignored on both sides, equality would still hold.
    let spec = LocalNotionSpec {
        lidar_offset: 0,
        n_pairs: 6,
        shuffle: ShuffleMode::PerSample,
        shuffle_seed: 5,
    };
    let layout =
        NetworkLayout::local_notion(14, 4, spec, &[4], &[16], &[16], &[], Activation::Relu)
            .unwrap();
    let net = TchNet::new(&layout, 4).unwrap();
    let p = Policy::from_flat(&layout, &net.export()).unwrap();
    let obs = uniform(&mut SplitMix64::new(1), 14, 2.0);
    let a = p.logits(&obs, 1).unwrap();
    let b = p.logits(&obs, 2).unwrap();
    assert!(max_diff(&a, &b) > 1e-4);
}

#[test]
fn wrong_weight_count_is_an_error() {
    let layout = NetworkLayout::mlp_q(4, 2, &[8], &[], Activation::Relu, false).unwrap();
    assert!(Policy::from_flat(&layout, &[0.0; 3]).is_err());
    assert!(TchNet::from_flat(&layout, &[0.0; 3]).is_err());
}
