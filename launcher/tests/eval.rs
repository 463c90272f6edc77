//! Integration tests of `launcher eval`: the LiDAR-spec study's protocol on synthetic checkpoints
//! written with the safetensors crate in the learner's naming scheme; the binary must reproduce the
//! pure-Rust `Policy::from_flat` evaluation exactly and keep consistent counts.

use navfleet_core::config::RunConfig;
use navfleet_core::policy::{NetworkLayout, Policy};
use navfleet_core::sim::{evaluate, EvalOptions};
use navfleet_tests::fixtures::*;
use std::time::Duration;

const T: Duration = Duration::from_secs(240);

fn small_cfg() -> RunConfig {
    let mut c = RunConfig::embedded_default().unwrap();
    c.learner.network.hidden = vec![32, 32];
    c
}

fn layout_of(c: &RunConfig) -> NetworkLayout {
    c.learner
        .build_layout(c.env.obs_dim(), c.env.num_actions() as usize)
        .unwrap()
}

fn u(v: &serde_json::Value, k: &str) -> u64 {
    v[k].as_u64()
        .unwrap_or_else(|| panic!("{k} missing in {v}"))
}

#[test]
fn random_weights_give_consistent_counts_and_match_policy_from_flat() {
    let d = TempDir::new("eval-random");
    let cfg = small_cfg();
    let layout = layout_of(&cfg);
    let flat = random_flat(&layout, 11);
    write_run(d.path(), &cfg, &flat, true);
    let out = d.path().join("out");
    let o = launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--targets",
            "3",
            "--max-attempts",
            "25",
            "--max-steps-per-target",
            "150",
            "--seed",
            "5",
            "--out",
            "out",
            "--plot",
        ],
        T,
    );
    let stdout = ok(&o);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("EVAL "))
        .expect("summary line");
    for k in [
        "world=train",
        "success_rate=",
        "total_score=",
        "collisions=",
        "mover_collisions=",
        "timeouts=",
        "steps_per_target=",
    ] {
        assert!(line.contains(k), "{k} not in {line}");
    }
    let j = read_json(&out.join("eval-train.json"));
    let (reached, attempts) = (u(&j, "targets_reached"), u(&j, "attempts"));
    assert!(attempts > 0);
    assert_eq!(
        attempts,
        reached + u(&j, "collisions") + u(&j, "timeouts") + u(&j, "nan_resets")
    );
    assert_eq!(j["attempt_log"].as_array().unwrap().len() as u64, attempts);
    let sr = j["success_rate"].as_f64().unwrap();
    assert!((sr - reached as f64 / attempts as f64).abs() < 1e-12);
    assert_eq!(u(&j, "seed"), 5);
    assert_eq!(u(&j, "env_steps"), 12345);
    assert!(
        attempts == 25 || reached == 3,
        "stops at the targets or the attempt limit"
    );
    // Attempt ends obey the protocol: a time-out is exactly 150 steps, a collision at most that.
    for a in j["attempt_log"].as_array().unwrap() {
        let steps = a["steps"].as_u64().unwrap();
        match a["end"].as_str().unwrap() {
            "timeout" => assert_eq!(steps, 150),
            "collision" | "reached" => assert!(steps <= 150),
            e => panic!("unexpected end {e}"),
        }
    }
    // Restarts (after a collision or a time-out) begin at the origin (the configured start).
    let log = j["attempt_log"].as_array().unwrap();
    let traj = j["trajectory"].as_array().unwrap();
    assert!(
        u(&j, "collisions") > 0,
        "this seed exercises collision restarts"
    );
    for w in log.windows(2) {
        if w[0]["end"] != "reached" {
            let p = &traj[u(&w[1], "first_point") as usize];
            let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
            assert!(x.hypot(y) < 1e-6, "restart at ({x}, {y})");
        }
    }
    // The same evaluation in-process with the actors' policy on the same flat weights.
    let policy = Policy::from_flat(&layout, &flat).unwrap();
    let opts = EvalOptions {
        targets: 3,
        max_steps_per_target: 150,
        record_trajectory: true,
        max_attempts: 25,
    };
    let rep = evaluate(
        &cfg.env,
        &mut |o| policy.greedy(o).unwrap().into(),
        &opts,
        5,
    )
    .unwrap();
    assert_eq!(rep.targets_reached as u64, reached);
    assert_eq!(rep.attempts as u64, attempts);
    assert_eq!(rep.collisions as u64, u(&j, "collisions"));
    assert_eq!(rep.total_steps, u(&j, "total_steps"));
    assert_eq!(rep.total_score, j["total_score"].as_f64().unwrap());
    assert_eq!(
        rep.trajectory.len(),
        j["trajectory"].as_array().unwrap().len()
    );
    // --plot: the 2-target path figure (3 targets asked: no 10- or 100-target figure).
    let (w, h, inked) = decode_png(&out.join("paths-train-2.png"));
    assert_eq!((w, h), (760, 760));
    assert!(inked > 1000);
    check_svg(&out.join("paths-train-2.svg"));
    assert!(!out.join("paths-train-10.png").exists());
}

#[test]
fn a_robot_spinning_on_the_spot_times_out_after_600_steps_and_restarts_at_the_origin() {
    // Zero weights and a Q bias that prefers action 4 (turn at 4 rad/s): a circle of 0.125 m
    // radius around the start, which never collides and never reaches.
    let d = TempDir::new("eval-spin");
    let cfg = small_cfg();
    let layout = layout_of(&cfg);
    let mut flat = vec![0.0f32; layout.n_params()];
    let bias = layout.tensors().into_iter().last().unwrap();
    assert!(bias.name.ends_with(".bias") && bias.len == 5);
    flat[bias.offset + 4] = 1.0;
    let ck = write_run(d.path(), &cfg, &flat, true);
    let o = launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ck.to_str().unwrap(),
            "--targets",
            "1",
            "--max-attempts",
            "3",
        ],
        T,
    );
    let stdout = ok(&o);
    assert!(
        stdout.contains("success_rate=0.0000")
            && stdout.contains("timeouts=3")
            && stdout.contains("collisions=0"),
        "{stdout}"
    );
    // Written next to the checkpoint by default.
    let j = read_json(&ck.join("eval-train.json"));
    assert_eq!(
        (
            u(&j, "attempts"),
            u(&j, "timeouts"),
            u(&j, "targets_reached")
        ),
        (3, 3, 0)
    );
    assert_eq!(j["completed"], serde_json::Value::Bool(false));
    assert_eq!(u(&j, "total_steps"), 1800);
    let traj = j["trajectory"].as_array().unwrap();
    for a in j["attempt_log"].as_array().unwrap() {
        assert_eq!(a["end"], "timeout");
        assert_eq!(u(a, "steps"), 600);
        let p = &traj[a["first_point"].as_u64().unwrap() as usize];
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(x.hypot(y) < 1e-6, "restart at the origin, got ({x}, {y})");
    }
    // --no-trajectory: same counts, no path.
    let o = launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--targets",
            "1",
            "--max-attempts",
            "3",
            "--no-trajectory",
            "--out",
            "o2",
        ],
        T,
    );
    ok(&o);
    let j2 = read_json(&d.path().join("o2").join("eval-train.json"));
    assert_eq!(u(&j2, "timeouts"), 3);
    assert_eq!(j2["trajectory"].as_array().unwrap().len(), 0);
    let e = fails(&launcher(
        d.path(),
        &["eval", "--checkpoint", ".", "--no-trajectory", "--plot"],
        T,
    ));
    assert!(e.contains("--plot") || e.contains("--no-trajectory"), "{e}");
}

#[test]
fn unseen_worlds_and_bad_inputs() {
    let d = TempDir::new("eval-worlds");
    let cfg = small_cfg();
    let layout = layout_of(&cfg);
    write_run(d.path(), &cfg, &random_flat(&layout, 3), true);
    for w in ["unseen-static", "unseen-dynamic"] {
        let o = launcher(
            d.path(),
            &[
                "eval",
                "--checkpoint",
                ".",
                "--world",
                w,
                "--targets",
                "2",
                "--max-attempts",
                "4",
                "--max-steps-per-target",
                "100",
                "--out",
                "o",
            ],
            T,
        );
        assert!(ok(&o).contains(&format!("world={w} ")));
        let j = read_json(&d.path().join("o").join(format!("eval-{w}.json")));
        assert_eq!(
            u(&j, "attempts"),
            u(&j, "targets_reached")
                + u(&j, "collisions")
                + u(&j, "timeouts")
                + u(&j, "nan_resets")
        );
    }
    // A missing world file names the file.
    let e = fails(&launcher(
        d.path(),
        &["eval", "--checkpoint", ".", "--world", "nope.toml"],
        T,
    ));
    assert!(e.contains("nope.toml"), "{e}");
    // A world fragment that changes the LiDAR does not fit the network.
    std::fs::write(
        d.path().join("wide.toml"),
        "[lidar]\nnum_rays = 23\nn_nearest = 3\n",
    )
    .unwrap();
    let e = fails(&launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--world",
            "wide.toml",
            "--targets",
            "1",
        ],
        T,
    ));
    assert!(e.contains("do not fit the network"), "{e}");
    // A directory without checkpoints.
    std::fs::create_dir_all(d.path().join("empty")).unwrap();
    let e = fails(&launcher(d.path(), &["eval", "--checkpoint", "empty"], T));
    assert!(e.contains("not a checkpoint"), "{e}");
}

#[test]
fn checkpoints_that_do_not_fit_are_rejected_with_clear_errors() {
    let d = TempDir::new("eval-mismatch");
    let cfg = small_cfg();
    let layout = layout_of(&cfg);
    let ck = write_run(d.path(), &cfg, &random_flat(&layout, 3), true);
    // The run's config.toml now describes a different network than the checkpoint's metadata:
    // the metadata's learner config wins, so evaluation still works ...
    let mut other = cfg.clone();
    other.learner.network.hidden = vec![16];
    std::fs::write(d.path().join("config.toml"), other.to_toml()).unwrap();
    ok(&launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--targets",
            "1",
            "--max-attempts",
            "2",
            "--max-steps-per-target",
            "20",
        ],
        T,
    ));
    // ... but without metadata the weights must match the config's layout by name and shape.
    write_run(d.path(), &cfg, &random_flat(&layout, 3), false);
    std::fs::write(d.path().join("config.toml"), other.to_toml()).unwrap();
    let e = fails(&launcher(
        d.path(),
        &["eval", "--checkpoint", ".", "--targets", "1"],
        T,
    ));
    assert!(
        e.contains("model.safetensors") && e.contains("shape"),
        "{e}"
    );
    // Garbage instead of a safetensors file.
    std::fs::write(ck.join("model.safetensors"), b"not a safetensors file").unwrap();
    let e = fails(&launcher(
        d.path(),
        &["eval", "--checkpoint", ck.to_str().unwrap()],
        T,
    ));
    assert!(e.contains("not a readable safetensors file"), "{e}");
}

/// Weights that implement "turn toward the target when its bearing exceeds 0.1 rad, else drive
/// straight" for spec A1 (obs = d1, phi1, d_goal, bearing): hidden unit 0 = relu(bearing),
/// 1 = relu(-bearing), 2 = 1; Q4 = 2 h0, Q0 = 2 h1, Q2 = 0.2 h2.
fn homing_weights(layout: &NetworkLayout) -> Vec<f32> {
    let mut flat = vec![0.0f32; layout.n_params()];
    let t = layout.tensors();
    let find = |n: &str| {
        t.iter()
            .find(|s| s.name == n)
            .unwrap_or_else(|| panic!("no tensor {n}"))
    };
    let (w0, b0, w1, wq) = (
        find("trunk.0.weight"),
        find("trunk.0.bias"),
        find("trunk.1.weight"),
        t.iter()
            .rev()
            .find(|s| s.name.starts_with("q.") && s.name.ends_with(".weight"))
            .expect("Q head"),
    );
    let in0 = w0.shape[1];
    flat[w0.offset + 3] = 1.0; // row 0, column 3 (bearing): row-major [out, in]
    flat[w0.offset + in0 + 3] = -1.0; // row 1
    flat[b0.offset + 2] = 1.0; // unit 2 is constant 1
    let in1 = w1.shape[1];
    for i in 0..3 {
        flat[w1.offset + i * in1 + i] = 1.0;
    }
    let inq = wq.shape[1];
    flat[wq.offset + 4 * inq] = 2.0; // Q4 (turn left at 4 rad/s) = 2 relu(bearing)
    flat[wq.offset + 1] = 2.0; // Q0 (turn right) = 2 relu(-bearing)
    flat[wq.offset + 2 * inq + 2] = 0.2; // Q2 (straight) = 0.2
    flat
}

#[test]
fn weights_are_read_in_the_learners_layout_a_homing_network_reaches_its_targets() {
    // A mistake in names, offsets or the [out, in] orientation turns this network into noise.
    let d = TempDir::new("eval-homing");
    let cfg = small_cfg();
    let layout = layout_of(&cfg);
    write_run(d.path(), &cfg, &homing_weights(&layout), true);
    let o = launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--targets",
            "10",
            "--max-attempts",
            "200",
            "--seed",
            "2",
            "--plot",
            "--out",
            "o",
        ],
        T,
    );
    ok(&o);
    let j = read_json(&d.path().join("o").join("eval-train.json"));
    assert_eq!(u(&j, "targets_reached"), 10);
    let sr = j["success_rate"].as_f64().unwrap();
    assert!(sr > 0.5, "success rate {sr}");
    assert!(j["steps_per_target"].as_f64().unwrap() < 200.0);
    for n in [2, 10] {
        let (_, _, inked) = decode_png(&d.path().join("o").join(format!("paths-train-{n}.png")));
        assert!(inked > 1000);
    }
}

#[test]
fn actor_critic_checkpoints_evaluate_greedily_on_their_logits() {
    // The point-pairs paper's Local Notion actor-critic on the points LiDAR of
    // configs/figures/000_fig2a.toml.
    let d = TempDir::new("eval-a2c");
    let fig = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/figures/000_fig2a.toml"
    ))
    .unwrap();
    let mut cfg = RunConfig::from_layers(&[("000_fig2a.toml".into(), fig, None)]).unwrap();
    cfg.apply_overrides(&[
        "learner.algo=\"a2c\"".into(),
        "learner.network.encoder=\"local_notion\"".into(),
    ])
    .unwrap();
    let layout = layout_of(&cfg);
    assert!(!layout.kind.is_q() && layout.local_notion.is_some());
    // Scaled up: at the init scale the logits are nearly constant and one action always wins.
    let flat: Vec<f32> = random_flat(&layout, 21).iter().map(|w| 4.0 * w).collect();
    write_run(d.path(), &cfg, &flat, true);
    let o = launcher(
        d.path(),
        &[
            "eval",
            "--checkpoint",
            ".",
            "--targets",
            "2",
            "--max-attempts",
            "6",
            "--max-steps-per-target",
            "80",
            "--seed",
            "4",
            "--out",
            "o",
        ],
        T,
    );
    ok(&o);
    let j = read_json(&d.path().join("o").join("eval-train.json"));
    // In-process: argmax of the logits with the step index as the shuffle key.
    let policy = Policy::from_flat(&layout, &flat).unwrap();
    let mut step = 0u64;
    let mut used = std::collections::HashSet::new();
    let mut act = |o: &[f32]| {
        step += 1;
        let a = navfleet_core::policy::argmax(&policy.logits(o, step).unwrap()) as u32;
        used.insert(a);
        a.into()
    };
    let opts = EvalOptions {
        targets: 2,
        max_steps_per_target: 80,
        record_trajectory: false,
        max_attempts: 6,
    };
    let rep = evaluate(&cfg.env, &mut act, &opts, 4).unwrap();
    // Several actions are chosen, so a binary that fell back to a constant action would differ.
    assert!(used.len() > 1, "actions used: {used:?}");
    assert_eq!(rep.total_steps, u(&j, "total_steps"));
    assert_eq!(rep.total_score, j["total_score"].as_f64().unwrap());
    assert_eq!(rep.attempts as u64, u(&j, "attempts"));
}
