//! The numerical guards: a diverging learner (a huge learning rate) skips its bad
//! updates and rolls back, never exports or checkpoints non-finite weights, and gives up after
//! `max_rollbacks`; poisoned weights are refused at export and at checkpoint time; a checkpoint
//! with non-finite weights is refused at resume.

use std::path::PathBuf;

use navfleet_core::config::{Algo, LearnerConfig, ReplayRatio, Unlimited};
use navfleet_core::seed::SplitMix64;

use super::uniform;
use crate::checkpoint::{latest_checkpoint, read_checkpoint, write_checkpoint};
use crate::guard::check_weights;
use crate::ingest::TransitionRef;
use crate::learner::{Learner, LearnerError};

const OBS: usize = 4;
const ACT: usize = 3;

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("navfleet-guard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cfg(algo: Algo, lr: f64) -> LearnerConfig {
    let mut c = LearnerConfig {
        algo,
        seed: 5,
        ..Default::default()
    };
    c.network.hidden = vec![16, 16];
    c.dqn.lr = lr;
    c.dqn.batch_size = 8;
    c.dqn.replay_capacity = 512;
    c.dqn.learning_starts = 16;
    c.dqn.replay_ratio = ReplayRatio::Max(Unlimited::Max);
    c.a2c.lr = lr;
    c.a2c.n_steps = 3;
    c.a2c.batch_segments = 2;
    c.ppo.lr = lr;
    c.ppo.n_steps = 3;
    c.ppo.batch_segments = 2;
    // One minibatch step per rollout, so a rollout is applied or skipped as a whole (the
    // rollout-level restore is tested on its own below).
    c.ppo.epochs = 1;
    c.ppo.minibatches = 1;
    c.publish_every_updates = 1;
    c.guard.snapshot_every_updates = 1;
    c.guard.max_rollbacks = 0;
    c
}

fn feed(l: &Learner, rng: &mut SplitMix64, n: usize, seq0: u64) {
    for k in 0..n {
        let obs = uniform(rng, OBS, 1.0);
        let next = uniform(rng, OBS, 1.0);
        l.ingest(&TransitionRef {
            actor_id: 0,
            env_index: (k % 2) as u32,
            seq: seq0 + (k / 2) as u64,
            policy_version: 0,
            obs: &obs,
            action: (k % ACT) as u32,
            command: [0.0; 2],
            reward: 10.0 * rng.next_f32(),
            terminated: k % 7 == 6,
            truncated: false,
            next_obs: &next,
            behaviour_log_prob: -(ACT as f32).ln(),
        })
        .unwrap();
    }
}

/// Trains `rounds` rounds of fresh data and updates, exporting after every update; returns the
/// number of updates applied. Every export must pass the weights check.
fn train_and_export(l: &mut Learner, rounds: usize) -> u64 {
    let mut rng = SplitMix64::new(9);
    let mut buf = Vec::new();
    let limit = l.config().guard.max_abs_weight as f32;
    for r in 0..rounds {
        feed(l, &mut rng, 12, (r * 6) as u64);
        l.drain();
        for _ in 0..4 {
            if l.update_now().is_none() {
                break;
            }
            if l.publish_due() {
                let h = l.export_weights(&mut buf).unwrap();
                assert_eq!(
                    check_weights(&buf, limit),
                    Ok(()),
                    "export of version {}",
                    h.version
                );
            }
        }
    }
    l.progress().updates
}

#[test]
fn a_huge_learning_rate_is_skipped_and_rolled_back_for_every_algorithm() {
    for algo in [Algo::Dqn, Algo::A2c, Algo::Ppo] {
        let mut c = cfg(algo, 1e12);
        // Publishing after every update would catch the huge weights at export first (also a
        // rollback, counted in `refused_exports`); every 10th lets the loss guard see them.
        c.publish_every_updates = 10;
        let mut l = Learner::new(c, OBS, ACT).unwrap();
        let applied = train_and_export(&mut l, 60);
        let g = l.guard_counters();
        assert!(applied > 0, "{algo:?}: some updates are applied");
        assert!(g.skipped() > 0, "{algo:?}: {g:?}");
        assert!(g.rollbacks > 0, "{algo:?}: {g:?}");
        assert!(l.diverged().is_none(), "max_rollbacks = 0 never gives up");
        // What is left in the learner is publishable, and its checkpoint finite.
        let dir = tmpdir(&format!("huge-lr-{algo:?}"));
        l.save_checkpoint(&dir).unwrap();
        let data = read_checkpoint(&latest_checkpoint(&dir).unwrap()).unwrap();
        for (name, _, v) in &data.tensors {
            assert!(
                v.iter().all(|x| x.is_finite()),
                "{algo:?}: {name} not finite"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
        assert!(l.take_guard_event().is_some());
    }
}

#[test]
fn a_sane_learning_rate_is_never_skipped() {
    let mut l = Learner::new(cfg(Algo::Dqn, 1e-3), OBS, ACT).unwrap();
    let applied = train_and_export(&mut l, 30);
    assert!(applied > 50, "{applied}");
    assert_eq!(l.guard_counters(), Default::default());
    assert!(l.take_guard_event().is_none());
}

#[test]
fn skips_in_a_row_roll_back_and_max_rollbacks_gives_up() {
    let mut c = cfg(Algo::Dqn, 1e-3);
    // Every loss "explodes": each update is skipped, every 2nd skip rolls back, the 3rd
    // rollback gives up.
    c.guard.max_loss = 1e-30;
    c.guard.skips_before_rollback = 2;
    c.guard.max_rollbacks = 3;
    let mut l = Learner::new(c, OBS, ACT).unwrap();
    let mut rng = SplitMix64::new(1);
    feed(&l, &mut rng, 64, 0);
    l.drain();
    let mut buf = Vec::new();
    let before = {
        l.export_weights(&mut buf).unwrap();
        buf.clone()
    };
    let mut n = 0;
    while let Some(s) = l.update_now() {
        assert!(s.skipped.is_some());
        n += 1;
        assert!(
            n <= 6,
            "the guard must give up after 3 rollbacks of 2 skips"
        );
    }
    assert_eq!(n, 6);
    let g = l.guard_counters();
    assert_eq!((g.skipped_exploding, g.rollbacks), (6, 3));
    assert_eq!(l.progress().updates, 0, "skipped updates are not updates");
    assert_eq!(l.updates_due(), 0);
    let why = l.diverged().expect("gave up");
    assert!(why.contains("training diverged: 3 rollbacks"), "{why}");
    assert!(why.contains("learner.guard.max_rollbacks = 3"), "{why}");
    // Nothing was applied: the weights are the initial ones.
    l.export_weights(&mut buf).unwrap();
    assert_eq!(buf, before);
}

#[test]
fn poisoned_weights_are_never_exported_or_checkpointed() {
    for poison in [f32::NAN, f32::INFINITY, 1e20] {
        let mut l = Learner::new(cfg(Algo::Dqn, 1e-3), OBS, ACT).unwrap();
        let mut good = Vec::new();
        l.export_weights(&mut good).unwrap();
        l.poison_weights(poison);
        let mut buf = Vec::new();
        let h = l.export_weights(&mut buf).unwrap();
        assert_eq!(buf, good, "the snapshot is exported instead ({poison})");
        assert_eq!(h.version, 0);
        let g = l.guard_counters();
        assert_eq!((g.refused_exports, g.rollbacks), (1, 1), "{poison}");
        // Same at checkpoint time.
        l.poison_weights(poison);
        let dir = tmpdir("poison");
        l.save_checkpoint(&dir).unwrap();
        let data = read_checkpoint(&latest_checkpoint(&dir).unwrap()).unwrap();
        let w0 = &l.layout().tensors()[0];
        assert_eq!(
            data.tensor(&w0.name),
            Some(&good[w0.offset..w0.offset + w0.len])
        );
        assert!(data
            .tensors
            .iter()
            .all(|(_, _, v)| v.iter().all(|x| x.is_finite())));
        assert_eq!(l.guard_counters().refused_exports, 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_checkpoint_with_non_finite_weights_is_refused_at_resume() {
    let c = cfg(Algo::Dqn, 1e-3);
    let mut l = Learner::new(c.clone(), OBS, ACT).unwrap();
    let dir = tmpdir("resume-nan");
    let path = l.save_checkpoint(&dir).unwrap();
    // Rewrite it with a NaN in the online network, as a run before the guards could have.
    let mut data = read_checkpoint(&path).unwrap();
    let t = data
        .tensors
        .iter_mut()
        .find(|t| !t.0.starts_with("optim/") && !t.0.starts_with("target/"))
        .unwrap();
    t.2[0] = f32::NAN;
    let name = t.0.clone();
    std::fs::remove_dir_all(&dir).unwrap();
    let path = write_checkpoint(&dir, &data, 3).unwrap();
    let e = Learner::resume(c, OBS, ACT, &path).unwrap_err();
    assert!(matches!(e, LearnerError::UnusableWeights { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains(&name) && msg.contains("NaN"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}
