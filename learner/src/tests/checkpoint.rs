//! Checkpoints: save, load, identical outputs and continued counters after resuming; truncated,
//! foreign and corrupted files are rejected with clear errors.

use std::path::PathBuf;

use navfleet_core::config::{Algo, LearnerConfig, ReplayRatio, Unlimited};
use navfleet_core::seed::SplitMix64;
use tch::Tensor;

use super::uniform;
use crate::checkpoint::{latest_checkpoint, list_checkpoints, read_checkpoint, CheckpointError};
use crate::ingest::TransitionRef;
use crate::learner::{Learner, LearnerError};
use crate::net::to_vec_f32;

const OBS: usize = 6;
const ACT: usize = 3;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("navfleet-learner-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small_cfg(algo: Algo) -> LearnerConfig {
    let mut c = LearnerConfig {
        algo,
        seed: 3,
        ..Default::default()
    };
    c.network.hidden = vec![16, 16];
    c.dqn.batch_size = 8;
    c.dqn.replay_capacity = 256;
    c.dqn.learning_starts = 16;
    c.dqn.replay_ratio = ReplayRatio::Max(Unlimited::Max);
    c.dqn.target_update_interval = 5;
    c.a2c.n_steps = 3;
    c.a2c.batch_segments = 2;
    c.ppo.n_steps = 3;
    c.ppo.batch_segments = 2;
    c.ppo.minibatches = 2;
    c.checkpoint.keep_last = 2;
    c
}

fn feed(l: &Learner, rng: &mut SplitMix64, n: usize, start_seq: u64) {
    for k in 0..n {
        let obs = uniform(rng, OBS, 1.0);
        let next = uniform(rng, OBS, 1.0);
        l.ingest(&TransitionRef {
            actor_id: 0,
            env_index: (k % 2) as u32,
            seq: start_seq + (k / 2) as u64,
            policy_version: 0,
            obs: &obs,
            action: (k % ACT) as u32,
            // Read by a Gaussian policy only; a discrete one ignores it.
            command: [rng.next_f32() - 0.5, 0.25],
            reward: rng.next_f32(),
            terminated: k % 7 == 6,
            truncated: false,
            next_obs: &next,
            behaviour_log_prob: -(ACT as f32).ln(),
        })
        .unwrap();
    }
}

fn outputs(l: &Learner) -> Vec<f32> {
    let obs = uniform(&mut SplitMix64::new(77), 4 * OBS, 1.0);
    let t = Tensor::from_slice(&obs).view([4, OBS as i64]);
    to_vec_f32(&tch::no_grad(|| l.net().forward(&t, &[])).primary)
}

fn roundtrip(algo: Algo) {
    roundtrip_with(small_cfg(algo));
}

fn roundtrip_with(cfg: LearnerConfig) {
    let algo = cfg.algo;
    let dir = tmpdir(&format!("rt-{algo:?}-{:?}", cfg.ppo.actions));
    let mut rng = SplitMix64::new(1);
    let mut l = Learner::new(cfg.clone(), OBS, ACT).unwrap();
    feed(&l, &mut rng, 64, 0);
    for _ in 0..5 {
        l.step();
    }
    assert!(l.progress().updates > 0);
    for _ in 0..3 {
        feed(&l, &mut rng, 12, 1000 + l.progress().env_steps);
        l.step();
        l.save_checkpoint(&dir).unwrap();
    }
    // keep_last = 2
    assert_eq!(list_checkpoints(&dir).unwrap().len(), 2);
    let path = latest_checkpoint(&dir).unwrap();
    let mut r = Learner::resume(cfg, OBS, ACT, &path).unwrap();
    assert_eq!(r.progress(), l.progress());
    assert_eq!(outputs(&r), outputs(&l));
    let (mut wa, mut wb) = (Vec::new(), Vec::new());
    assert_eq!(
        r.export_weights(&mut wa).unwrap().version,
        l.export_weights(&mut wb).unwrap().version
    );
    assert_eq!(wa, wb);
    // DQN resumed training continues exactly: same data, same next update, same weights.
    // A2C and PPO do not save partially assembled segments (stale on-policy data after a
    // restart), so there the resumed learner only has to train again from fresh data.
    let mut rng_a = SplitMix64::new(9);
    let mut rng_b = SplitMix64::new(9);
    feed(&l, &mut rng_a, 12, 5000);
    feed(&r, &mut rng_b, 12, 5000);
    let (sa, sb) = (l.step(), r.step());
    assert!(sa.is_some() && sb.is_some());
    if algo == Algo::Dqn {
        assert_eq!(sa, sb);
        assert_eq!(outputs(&r), outputs(&l));
    }
    assert_eq!(r.progress().version, l.progress().version);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn dqn_checkpoint_roundtrip_and_exact_resume() {
    roundtrip(Algo::Dqn);
}

#[test]
fn a2c_checkpoint_roundtrip_and_exact_resume() {
    roundtrip(Algo::A2c);
}

#[test]
fn ppo_checkpoint_roundtrip_and_exact_resume() {
    roundtrip(Algo::Ppo);
}

#[test]
fn gaussian_ppo_checkpoint_roundtrip_keeps_its_log_std() {
    let mut c = small_cfg(Algo::Ppo);
    c.ppo.actions = navfleet_core::config::PpoActions::Continuous;
    c.ppo.log_std_init = -0.5;
    roundtrip_with(c);
}

#[test]
fn corrupted_checkpoints_are_rejected_with_clear_errors() {
    let dir = tmpdir("corrupt");
    let mut l = Learner::new(small_cfg(Algo::Dqn), OBS, ACT).unwrap();
    feed(&l, &mut SplitMix64::new(2), 32, 0);
    let path = l.save_checkpoint(&dir).unwrap();
    let model = path.join("model.safetensors");
    let replay = path.join("replay.bin");
    let good_model = std::fs::read(&model).unwrap();
    let good_replay = std::fs::read(&replay).unwrap();

    // Truncated model file.
    std::fs::write(&model, &good_model[..good_model.len() / 2]).unwrap();
    let e = read_checkpoint(&path).unwrap_err();
    assert!(matches!(e, CheckpointError::Safetensors { .. }), "{e}");
    assert!(e.to_string().contains("model.safetensors"), "{e}");

    // Garbage.
    std::fs::write(&model, b"definitely not a checkpoint").unwrap();
    assert!(matches!(
        read_checkpoint(&path),
        Err(CheckpointError::Safetensors { .. })
    ));

    // A valid safetensors file without navfleet metadata (e.g. a PyTorch export).
    let data = vec![0u8; 16];
    let v = safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![4], &data).unwrap();
    let foreign = safetensors::tensor::serialize([("w", v)], None).unwrap();
    std::fs::write(&model, foreign).unwrap();
    let e = read_checkpoint(&path).unwrap_err();
    assert!(matches!(e, CheckpointError::Foreign { .. }), "{e}");
    assert!(e.to_string().contains("navfleet.format"), "{e}");

    // Flipped byte in the replay body, then a truncated replay file.
    std::fs::write(&model, &good_model).unwrap();
    let mut bad = good_replay.clone();
    let k = bad.len() - 10;
    bad[k] ^= 0xff;
    std::fs::write(&replay, &bad).unwrap();
    let e = read_checkpoint(&path).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    std::fs::write(&replay, &good_replay[..good_replay.len() - 100]).unwrap();
    let e = read_checkpoint(&path).unwrap_err();
    assert!(matches!(e, CheckpointError::Replay { .. }), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");

    // Intact again: loads; but a different network config is refused.
    std::fs::write(&replay, &good_replay).unwrap();
    read_checkpoint(&path).unwrap();
    let mut other = small_cfg(Algo::Dqn);
    other.network.hidden = vec![16, 17];
    let e = Learner::resume(other, OBS, ACT, &path).unwrap_err();
    assert!(
        matches!(
            e,
            LearnerError::Checkpoint(CheckpointError::Mismatch { .. })
        ),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_flipped_bit_in_a_weight_fails_the_checksum() {
    let dir = tmpdir("bitflip");
    let mut l = Learner::new(small_cfg(Algo::Dqn), OBS, ACT).unwrap();
    let path = l.save_checkpoint(&dir).unwrap();
    let model = path.join("model.safetensors");
    let mut bytes = std::fs::read(&model).unwrap();
    // The last bytes are tensor data (the JSON header comes first).
    let k = bytes.len() - 3;
    bytes[k] ^= 0x10;
    std::fs::write(&model, &bytes).unwrap();
    let e = read_checkpoint(&path).unwrap_err();
    assert!(matches!(e, CheckpointError::Checksum { .. }), "{e}");
    assert!(e.to_string().contains("model.safetensors"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_replay_with_an_out_of_range_action_is_refused_on_resume() {
    let dir = tmpdir("replay-action");
    let l = Learner::new(small_cfg(Algo::Dqn), OBS, ACT).unwrap();
    feed(&l, &mut SplitMix64::new(5), 16, 0);
    let mut l = l;
    let path = l.save_checkpoint(&dir).unwrap();
    // A replay file with a valid checksum whose first action exceeds the network's outputs.
    let replay_path = path.join("replay.bin");
    let mut replay =
        crate::checkpoint::decode_replay(&replay_path, &std::fs::read(&replay_path).unwrap())
            .unwrap();
    replay.corrupt_first_action_for_tests(ACT as u32 + 4);
    std::fs::write(&replay_path, crate::checkpoint::encode_replay(&replay)).unwrap();
    let e = Learner::resume(small_cfg(Algo::Dqn), OBS, ACT, &path).unwrap_err();
    assert!(e.to_string().contains("action 7"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn leftovers_of_interrupted_writes_are_removed_and_a_same_name_rewrite_keeps_one() {
    let dir = tmpdir("stale");
    let mut l = Learner::new(small_cfg(Algo::Dqn), OBS, ACT).unwrap();
    let first = l.save_checkpoint(&dir).unwrap();
    // Same version and env steps: the new checkpoint replaces the old one under its name.
    let second = l.save_checkpoint(&dir).unwrap();
    assert_eq!(first, second);
    assert_eq!(list_checkpoints(&dir).unwrap(), vec![second.clone()]);
    read_checkpoint(&second).unwrap();
    std::fs::create_dir_all(dir.join(".tmp-ckpt-000000000009-000000000000009-123")).unwrap();
    std::fs::create_dir_all(dir.join(".old-ckpt-000000000001-000000000000001-123")).unwrap();
    let removed = crate::checkpoint::remove_stale_temps(&dir).unwrap();
    assert_eq!(removed.len(), 2, "{removed:?}");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_resumed_learner_paces_its_own_incarnations_env_steps_as_the_one_it_replaced() {
    // The ingest thread of a new incarnation counts from 0; the schedule counts the run's env
    // steps. The level a resumed learner sends must be what the killed one would have sent,
    // shifted into the new incarnation's count: not the run's whole history ahead of it.
    let dir = tmpdir("pace-resume");
    let mut cfg = small_cfg(Algo::Dqn);
    cfg.dqn.replay_ratio = ReplayRatio::Ratio(0.25);
    let mut rng = SplitMix64::new(4);
    let mut l = Learner::new(cfg.clone(), OBS, ACT).unwrap();
    feed(&l, &mut rng, 200, 0);
    while l.step().is_some() {}
    let p = l.progress();
    assert!(p.updates > 0 && p.env_steps == 200, "{p:?}");
    let slack = 4;
    let level = l.env_steps_wanted(p.env_steps, slack);
    l.save_checkpoint(&dir).unwrap();
    let r = Learner::resume(cfg, OBS, ACT, &latest_checkpoint(&dir).unwrap()).unwrap();
    assert_eq!(r.env_steps_wanted(0, slack), level - p.env_steps);
    // Before the fix this was the killed learner's absolute level: 200 env steps of the new
    // incarnation allowed at once, with no update due for them.
    assert!(r.env_steps_wanted(0, slack) < level);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_value_bound_follows_the_largest_reward_and_flags_values_beyond_it() {
    let mut cfg = small_cfg(Algo::Dqn);
    cfg.dqn.gamma = 0.9;
    let mut l = Learner::new(cfg, OBS, ACT).unwrap();
    assert_eq!(l.value_bound(), None, "no reward seen yet");
    let obs = [0.5f32; OBS];
    for (k, reward) in [0.5f32, -2.0, 1.0].into_iter().enumerate() {
        l.ingest(&TransitionRef {
            actor_id: 0,
            env_index: 0,
            seq: k as u64,
            policy_version: 0,
            obs: &obs,
            action: 0,
            command: [0.0; 2],
            reward,
            terminated: false,
            truncated: false,
            next_obs: &obs,
            behaviour_log_prob: 0.0,
        })
        .unwrap();
    }
    l.drain();
    let b = l.value_bound().unwrap();
    assert!((b - 20.0).abs() < 1e-9, "max |r| 2 / (1 - 0.9): {b}");
    let m = l.metrics();
    assert_eq!(m.value_bound, Some(b));
    assert_eq!(
        m.learning_flags, 0,
        "no update yet, so no mean value to judge"
    );
}

#[test]
fn the_kept_checkpoint_holds_the_given_weights_and_is_never_resumed_from_or_pruned() {
    let dir = tmpdir("kept");
    let mut rng = SplitMix64::new(6);
    let mut l = Learner::new(small_cfg(Algo::Dqn), OBS, ACT).unwrap();
    feed(&l, &mut rng, 64, 0);
    l.step();
    let mut evaluated = Vec::new();
    l.export_weights(&mut evaluated).unwrap();
    for _ in 0..5 {
        l.step();
    }
    let data = l.policy_checkpoint_data(&evaluated, 1, 64).unwrap();
    let kept = crate::checkpoint::write_kept_checkpoint(&dir, &data).unwrap();
    assert!(kept
        .file_name()
        .unwrap()
        .to_string_lossy()
        .starts_with("target-"));
    for _ in 0..3 {
        l.step();
        l.save_checkpoint(&dir).unwrap();
    }
    assert!(kept.is_dir(), "keep_last prunes ckpt-* only");
    assert!(!list_checkpoints(&dir).unwrap().contains(&kept));
    assert!(
        latest_checkpoint(&dir).unwrap() != kept,
        "resume never takes it"
    );
    let back = read_checkpoint(&kept).unwrap();
    assert_eq!(back.meta.progress.version, 1);
    let net: Vec<f32> = l
        .layout()
        .tensors()
        .iter()
        .flat_map(|t| back.tensor(&t.name).unwrap().to_vec())
        .collect();
    assert_eq!(
        net, evaluated,
        "the evaluated weights, not the current ones"
    );
    // A newer kept checkpoint replaces the older one.
    let newer = crate::checkpoint::write_kept_checkpoint(
        &dir,
        &l.policy_checkpoint_data(&evaluated, 2, 80).unwrap(),
    )
    .unwrap();
    assert!(newer.is_dir() && !kept.exists());
    // Weights of the wrong length are refused.
    assert!(l.policy_checkpoint_data(&evaluated[1..], 3, 90).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
