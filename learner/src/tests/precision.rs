//! bf16 mixed precision: the weights, their export and the checkpoints stay fp32 and move
//! between precisions bit for bit; the bf16 forward pass stays within bf16's documented
//! tolerance of the actors' fp32 forward; a bf16 learner trains and checkpoints like an fp32 one.

use navfleet_core::config::{Algo, LearnerConfig, Precision, ReplayRatio, Unlimited};
use navfleet_core::policy::{Activation, NetworkLayout, Policy};
use navfleet_core::seed::SplitMix64;
use tch::Tensor;

use super::uniform;
use crate::checkpoint::latest_checkpoint;
use crate::ingest::TransitionRef;
use crate::learner::Learner;
use crate::net::{to_vec_f32, TchNet};

/// bf16 keeps 8 significant bits: a product of 3 x 256 layers in bf16 (fp32 accumulation, as
/// oneDNN does) stays within this fraction of the output's scale of the fp32 result. The
/// actors always act with the fp32 forward; this bounds how far the learner's own view of the
/// same weights may differ.
const BF16_TOLERANCE: f32 = 3e-2;

#[test]
fn bf16_forward_is_within_its_tolerance_of_the_fp32_policy_and_weights_stay_fp32() {
    let layout =
        NetworkLayout::mlp_q(12, 5, &[256, 256, 256], &[], Activation::Relu, false).unwrap();
    let mut net = TchNet::new(&layout, 5).unwrap();
    let flat = net.export();
    net.set_precision(Precision::Bf16Mixed);
    assert_eq!(net.precision(), Precision::Bf16Mixed);
    // The parameters themselves are untouched by the precision: the export is bit-identical.
    assert_eq!(net.export(), flat);
    let policy = Policy::from_flat(&layout, &flat).unwrap();
    let batch = 64;
    let obs = uniform(&mut SplitMix64::new(6), batch * 12, 3.0);
    let t = Tensor::from_slice(&obs).view([batch as i64, 12]);
    let out = tch::no_grad(|| net.forward(&t, &[]));
    assert_eq!(
        out.primary.kind(),
        tch::Kind::Float,
        "outputs come back as fp32"
    );
    let bf = to_vec_f32(&out.primary);
    let fp = policy.forward_batch(&obs, batch).unwrap().primary;
    let scale = fp.iter().fold(0f32, |m, v| m.max(v.abs()));
    let worst = bf
        .iter()
        .zip(&fp)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        worst <= BF16_TOLERANCE * scale,
        "bf16 forward off by {worst} at output scale {scale}"
    );
    // And it is bf16: not bit-equal to fp32 (a forward that ignored the precision would be).
    assert!(worst > 0.0);
}

fn cfg(precision: Precision) -> LearnerConfig {
    let mut c = LearnerConfig {
        algo: Algo::Dqn,
        seed: 4,
        precision,
        ..Default::default()
    };
    c.network.hidden = vec![64, 64];
    c.dqn.batch_size = 32;
    c.dqn.replay_capacity = 512;
    c.dqn.learning_starts = 32;
    c.dqn.replay_ratio = ReplayRatio::Max(Unlimited::Max);
    c
}

fn feed(l: &Learner, rng: &mut SplitMix64, n: usize, start_seq: u64) {
    for k in 0..n {
        let obs = uniform(rng, 6, 1.0);
        let next = uniform(rng, 6, 1.0);
        l.ingest(&TransitionRef {
            actor_id: 0,
            env_index: 0,
            seq: start_seq + k as u64,
            policy_version: 0,
            obs: &obs,
            action: (k % 3) as u32,
            command: [0.0; 2],
            reward: rng.next_f32(),
            terminated: k % 9 == 8,
            truncated: false,
            next_obs: &next,
            behaviour_log_prob: -(3f32).ln(),
        })
        .unwrap();
    }
}

#[test]
fn a_bf16_learner_trains_and_its_checkpoint_resumes_bit_for_bit_in_fp32() {
    let dir = std::env::temp_dir().join(format!("navfleet-bf16-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut l = Learner::new(cfg(Precision::Bf16Mixed), 6, 3).unwrap();
    l.set_precision(Precision::Bf16Mixed);
    assert_eq!(l.precision(), Precision::Bf16Mixed);
    let mut rng = SplitMix64::new(2);
    feed(&l, &mut rng, 200, 0);
    let (mut before, mut after) = (Vec::new(), Vec::new());
    l.export_weights(&mut before).unwrap();
    let mut losses = Vec::new();
    for _ in 0..20 {
        if let Some(s) = l.step() {
            losses.push(s.loss);
        }
    }
    assert!(
        !losses.is_empty() && losses.iter().all(|v| v.is_finite()),
        "{losses:?}"
    );
    l.export_weights(&mut after).unwrap();
    assert_ne!(
        before, after,
        "bf16 updates changed the fp32 master weights"
    );
    l.save_checkpoint(&dir).unwrap();
    // Resumed under fp32 (a learner always starts in fp32 until told otherwise): the same
    // fp32 weights, bit for bit, and training goes on.
    let mut r = Learner::resume(
        cfg(Precision::Fp32),
        6,
        3,
        &latest_checkpoint(&dir).unwrap(),
    )
    .unwrap();
    assert_eq!(r.precision(), Precision::Fp32);
    let mut resumed = Vec::new();
    r.export_weights(&mut resumed).unwrap();
    assert_eq!(resumed, after);
    feed(&r, &mut rng, 50, 1000);
    assert!(r.step().is_some_and(|s| s.loss.is_finite()));
    let _ = std::fs::remove_dir_all(&dir);
}
