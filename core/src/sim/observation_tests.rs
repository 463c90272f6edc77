//! Tests of the observation's motion part (`[env.observation]`): history blocks as differences
//! and as frames at a stride, the last command and the velocity, and their validation.

use std::path::Path;

use super::config::{EnvConfig, HistoryKind, MotionElement, RobotModel};
use super::env::Env;
use super::error::SimError;

/// The dynamic room (four movers) with LiDAR spec B1 (distances), layered from the shipped files.
fn dynamic_b1() -> EnvConfig {
    let c = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    EnvConfig::from_toml_files(&[c.join("worlds/dynamic_room.toml"), c.join("lidar/B1.toml")])
        .expect("dynamic room + B1")
}

/// Runs `steps` steps of action 2 (straight on), returning every observation from the reset on.
fn roll(cfg: &EnvConfig, steps: usize) -> Vec<Vec<f32>> {
    let mut env = Env::new(cfg, 7).expect("env");
    let mut out = vec![env.observation().to_vec()];
    for _ in 0..steps {
        let info = env.step(2).expect("step");
        assert!(
            !info.terminated && !info.truncated,
            "the scripted drive ends early"
        );
        out.push(env.observation().to_vec());
    }
    out
}

#[test]
fn the_default_observation_has_no_motion_part() {
    let cfg = dynamic_b1();
    assert!(cfg.motion_elements().is_empty());
    assert_eq!(cfg.obs_dim(), cfg.lidar.obs_len() + 2);
}

#[test]
fn difference_blocks_are_the_current_reading_minus_the_one_k_strides_ago() {
    let base = dynamic_b1();
    let m = base.lidar.obs_len();
    let mut cfg = base.clone();
    cfg.observation.history = 2;
    cfg.observation.history_stride = 3;
    assert_eq!(cfg.obs_dim(), m + 2 + 2 * m);
    // The same seed and actions give the same trajectory with and without history: the first
    // m + 2 values are the plain observation.
    let plain = roll(&base, 12);
    let with = roll(&cfg, 12);
    for (p, w) in plain.iter().zip(&with) {
        assert_eq!(&w[..m + 2], &p[..]);
    }
    let lidar = |t: usize| &plain[t][..m];
    let mut moved = false;
    for (t, o) in with.iter().enumerate() {
        for k in 1..=2 {
            // Before k strides have passed, the earlier reading is the reset's.
            let past = lidar(t.saturating_sub(3 * k));
            let block = &o[m + 2 + (k - 1) * m..m + 2 + k * m];
            for i in 0..m {
                assert_eq!(
                    block[i],
                    lidar(t)[i] - past[i],
                    "t {t} block {k} element {i}"
                );
            }
            moved |= block.iter().any(|&d| d != 0.0);
        }
    }
    assert!(
        moved,
        "a robot driving among movers sees its readings change"
    );
    // The reset's observation has all-zero differences.
    assert!(with[0][m + 2..].iter().all(|&d| d == 0.0));
}

#[test]
fn frame_blocks_hold_the_earlier_readings_and_restart_at_each_reset() {
    let base = dynamic_b1();
    let m = base.lidar.obs_len();
    let mut cfg = base.clone();
    cfg.observation.history = 3;
    cfg.observation.history_kind = HistoryKind::Frames;
    let with = roll(&cfg, 6);
    for (t, o) in with.iter().enumerate() {
        for k in 1..=3 {
            let past = &with[t.saturating_sub(k)][..m];
            assert_eq!(&o[m + 2 + (k - 1) * m..m + 2 + k * m], past, "t {t} k {k}");
        }
    }
    // After a reset every block is the new first reading again.
    let mut env = Env::new(&cfg, 7).expect("env");
    for _ in 0..4 {
        env.step(2).expect("step");
    }
    let o = env.reset().to_vec();
    for k in 0..3 {
        assert_eq!(&o[m + 2 + k * m..m + 2 + (k + 1) * m], &o[..m]);
    }
}

#[test]
fn last_command_and_velocity_follow_the_model() {
    // Unicycle: both are (speed, the action's angular speed); zeros after a reset.
    let mut cfg = dynamic_b1();
    cfg.observation.last_command = true;
    cfg.observation.velocity = true;
    let n = cfg.obs_dim();
    let mut env = Env::new(&cfg, 3).expect("env");
    assert_eq!(&env.observation()[n - 4..], &[0.0; 4]);
    env.step(4).expect("step");
    assert_eq!(&env.observation()[n - 4..], &[0.5, 4.0, 0.5, 4.0]);
    assert_eq!(
        cfg.motion_elements(),
        vec![
            MotionElement::Command {
                axis: 0,
                bound: 0.5
            },
            MotionElement::Command {
                axis: 1,
                bound: 4.0
            },
            MotionElement::Velocity {
                axis: 0,
                bound: 0.5
            },
            MotionElement::Velocity {
                axis: 1,
                bound: 4.0
            },
        ]
    );

    // Differential drive: the command is what was asked, the velocity what the acceleration
    // limits allowed.
    let c = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut dd = EnvConfig::from_toml_files(&[
        c.join("worlds/train_room.toml"),
        c.join("robots/ugv_diff_drive.toml"),
    ])
    .expect("ugv");
    dd.observation.last_command = true;
    dd.observation.velocity = true;
    let RobotModel::DiffDrive {
        max_linear_accel, ..
    } = dd.robot.model
    else {
        panic!("the UGV preset is a differential drive");
    };
    let n = dd.obs_dim();
    let mut env = Env::new(&dd, 3).expect("env");
    env.step_command(1.0, 0.0).expect("command");
    let o = &env.observation()[n - 4..];
    let (v, w) = env.velocity();
    assert_eq!(&o[..2], &[1.0, 0.0]);
    assert_eq!(&o[2..], &[v as f32, w as f32]);
    assert!(v > 0.0 && v < 1.0 && v <= (max_linear_accel * dd.robot.action_dt) as f64 + 1e-9);

    // Holonomic: the command is the world-frame velocity of the direction.
    let mut pp = EnvConfig::from_toml_files(&[c.join("worlds/pointpairs_author.toml")])
        .expect("point-pairs world");
    pp.observation.last_command = true;
    let n = pp.obs_dim();
    let mut env = Env::new(&pp, 3).expect("env");
    env.step(2).expect("step"); // left: -x
    let speed = pp.robot.model.speed();
    assert_eq!(&env.observation()[n - 2..], &[-speed, 0.0]);
}

#[test]
fn history_settings_out_of_range_are_refused_by_key() {
    for (history, stride, key) in [
        (17, 1, "observation.history"),
        (2, 0, "observation.history_stride"),
        (2, 51, "observation.history_stride"),
    ] {
        let mut cfg = dynamic_b1();
        cfg.observation.history = history;
        cfg.observation.history_stride = stride;
        match cfg.validate() {
            Err(SimError::Invalid(e)) => assert_eq!(e.key, key, "{e}"),
            other => panic!("{history}/{stride}: {other:?}"),
        }
    }
}
