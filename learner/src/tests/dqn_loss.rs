//! The DQN loss on a hand-made 3-sample batch equals the value computed by hand.

use navfleet_core::config::DqnConfig;
use navfleet_core::policy::{Activation, NetworkLayout};
use tch::Tensor;

use crate::dqn::Dqn;

/// Q(s) = W s + b with obs_dim 1 and 2 actions; online W = [1, -1], b = [0.5, 0], so
/// Q(s) = [s + 0.5, -s]. Batch: s = [1, 2, -1], a = [0, 1, 1], r = [1, 0, 2],
/// discount = [0.9, 0.9, 0] (sample 3 terminal), s' = [0, 3, 5]; Huber delta 1.
fn setup(double: bool, target: [f32; 4]) -> (Dqn, [Tensor; 5]) {
    let layout = NetworkLayout::mlp_q(1, 2, &[], &[], Activation::Relu, false).unwrap();
    let cfg = DqnConfig {
        double_dqn: double,
        replay_capacity: 8,
        batch_size: 3,
        ..Default::default()
    };
    let mut d = Dqn::new(&cfg, &layout, 0, 0).unwrap();
    d.online.load_flat(&[1.0, -1.0, 0.5, 0.0]).unwrap();
    d.target.load_flat(&target).unwrap();
    let t = |v: &[f32]| Tensor::from_slice(v);
    let batch = [
        t(&[1.0, 2.0, -1.0]).view([3, 1]),
        Tensor::from_slice(&[0i64, 1, 1]).view([3, 1]),
        t(&[1.0, 0.0, 2.0]),
        t(&[0.9, 0.9, 0.0]),
        t(&[0.0, 3.0, 5.0]).view([3, 1]),
    ];
    (d, batch)
}

fn loss(d: &Dqn, b: &[Tensor; 5]) -> f64 {
    d.loss(&b[0], &b[1], &b[2], &b[3], &b[4])
        .0
        .double_value(&[])
}

#[test]
fn plain_dqn_target_equals_online() {
    let (d, b) = setup(false, [1.0, -1.0, 0.5, 0.0]);
    // Q(s,a) = [1.5, -2, 1]; max_a Q_t(s') = [max(0.5, 0), max(3.5, -3), -] = [0.5, 3.5, -]
    // y = [1 + 0.9 * 0.5, 0 + 0.9 * 3.5, 2] = [1.45, 3.15, 2]; diff = [0.05, -5.15, -1]
    // Huber = [0.5 * 0.05^2, 5.15 - 0.5, 1 - 0.5] = [0.00125, 4.65, 0.5]; mean = 5.15125 / 3
    let expected = 5.15125 / 3.0;
    assert!((loss(&d, &b) - expected).abs() < 1e-6, "{}", loss(&d, &b));
}

#[test]
fn double_dqn_uses_online_argmax() {
    // Target W = [-1, 1], b = 0: Q_t(s') = [-s', s'].
    let target = [-1.0, 1.0, 0.0, 0.0];
    let (d, b) = setup(false, target);
    // Plain: max Q_t(s') = [0, 3, -]; y = [1, 2.7, 2]; diff = [0.5, -4.7, -1];
    // Huber = [0.125, 4.2, 0.5]; mean = 4.825 / 3.
    assert!(
        (loss(&d, &b) - 4.825 / 3.0).abs() < 1e-6,
        "{}",
        loss(&d, &b)
    );
    let (d, b) = setup(true, target);
    // Double: argmax_a Q(s') = [0 (0.5 > 0), 0 (3.5 > -3), -]; Q_t(s', a*) = [0, -3, -];
    // y = [1, -2.7, 2]; diff = [0.5, 0.7, -1]; Huber = [0.125, 0.245, 0.5]; mean = 0.87 / 3.
    assert!((loss(&d, &b) - 0.87 / 3.0).abs() < 1e-6, "{}", loss(&d, &b));
}

#[test]
fn a_polyak_target_update_moves_the_target_by_tau_and_a_hard_one_copies() {
    for (tau, expected) in [
        (1.0f64, [1.0f32, -1.0, 0.5, 0.0]),
        (0.25, [-0.5, 0.5, 0.125, 0.0]),
    ] {
        let layout = NetworkLayout::mlp_q(1, 2, &[], &[], Activation::Relu, false).unwrap();
        let cfg = DqnConfig {
            replay_capacity: 8,
            batch_size: 3,
            target_tau: tau,
            target_update_interval: 4,
            target_update_unit: navfleet_core::config::IntervalUnit::Updates,
            ..Default::default()
        };
        let mut d = Dqn::new(&cfg, &layout, 0, 0).unwrap();
        d.online.load_flat(&[1.0, -1.0, 0.5, 0.0]).unwrap();
        d.target.load_flat(&[-1.0, 1.0, 0.0, 0.0]).unwrap();
        assert!(!d.maybe_sync_target(0, 3), "not due before the interval");
        assert!(d.maybe_sync_target(0, 4));
        let got = d.target.export();
        for (g, e) in got.iter().zip(expected) {
            assert!((g - e).abs() < 1e-6, "tau {tau}: {got:?} != {expected:?}");
        }
    }
}
