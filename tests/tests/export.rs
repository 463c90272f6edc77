//! `launcher export --format onnx`: for every network kind (MLP Q, dueling Q, MLP actor-critic,
//! Local Notion actor-critic with each shuffle mode) a synthetic checkpoint is exported by the real
//! binary, checked by the `onnx` package's checker and run in onnxruntime on 1,000 random
//! observations (tests/python/check_onnx.py); every output matches the pure-Rust
//! `Policy::forward_batch_keyed` within 1e-5. Per-sample Local Notion models get the permutations
//! the Rust forward used for the given keys in their `pair_order` input, and with the identity
//! order they compute the unshuffled network. Bad input (an unknown `--format`, a missing
//! checkpoint, non-finite weights) fails cleanly, naming the value, path or tensor.
//!
//! The Python interpreter comes from `NAVFLEET_TEST_PYTHON`, which scripts/test.sh sets to the
//! venv scripts/bootstrap-pyenv.sh creates; without it these tests fail and say so.

use navfleet_core::config::RunConfig;
use navfleet_core::policy::{permutation, sample_key, NetworkLayout, Policy, ShuffleMode};
use navfleet_core::seed::SplitMix64;
use navfleet_tests::fixtures::*;
use navfleet_tests::{parse_kv, KillOnDrop};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const T: Duration = Duration::from_secs(240);
const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
/// Observations per parity check (1,000 random observations: enough to meet every branch of the forward pass).
const BATCH: usize = 1000;
/// Largest allowed |onnxruntime - Rust| of any output element.
const TOL: f32 = 1e-5;

/// The venv's interpreter, checked to import onnx and onnxruntime; panics saying how to get one.
fn python() -> PathBuf {
    navfleet_tests::test_python("import onnx, onnxruntime", "onnx and onnxruntime")
}

fn layout_of(c: &RunConfig) -> NetworkLayout {
    c.learner
        .build_layout(c.env.obs_dim(), c.env.num_actions() as usize)
        .unwrap()
}

fn with(mut c: RunConfig, sets: &[&str]) -> RunConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    c.apply_overrides(&sets).unwrap();
    c.validate().unwrap();
    c
}

/// The point-pairs paper's run: configs/experiments/pointpairs_a2c.toml with the
/// configs/worlds/random_000.toml env (36 LiDAR points = 36 pairs, holonomic robot).
fn pointpairs(sets: &[&str]) -> RunConfig {
    let read = |p: &str| std::fs::read_to_string(format!("{ROOT}/{p}")).unwrap();
    let c = RunConfig::from_layers(&[
        (
            "pointpairs_a2c.toml".into(),
            read("configs/experiments/pointpairs_a2c.toml"),
            None,
        ),
        (
            "random_000.toml".into(),
            read("configs/worlds/random_000.toml"),
            Some("env"),
        ),
    ])
    .unwrap();
    with(c, sets)
}

fn write_f32(p: &Path, v: &[f32]) {
    let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(p, b).unwrap();
}

fn read_f32(p: &Path) -> Vec<f32> {
    let b = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Max |a - b| over equal-length slices (a NaN anywhere counts as infinite).
fn max_diff(what: &str, a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "{what}: lengths differ");
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = (x - y).abs();
            if d.is_nan() {
                f32::INFINITY
            } else {
                d
            }
        })
        .fold(0.0, f32::max)
}

/// Compares every output file `<prefix><name>.f32` in `dir` with the Rust outputs; returns the
/// largest difference.
fn compare(
    case: &str,
    dir: &Path,
    prefix: &str,
    layout: &NetworkLayout,
    rust: &navfleet_core::policy::Outputs,
) -> f32 {
    let pairs: Vec<(&str, &[f32])> = if layout.kind.is_q() {
        vec![("q_values", &rust.primary)]
    } else if layout.is_gaussian() {
        vec![("mean", &rust.primary), ("value", &rust.value)]
    } else {
        vec![("logits", &rust.primary), ("value", &rust.value)]
    };
    let mut worst = 0.0f32;
    for (name, want) in pairs {
        let got = read_f32(&dir.join(format!("{prefix}{name}.f32")));
        let d = max_diff(&format!("{case} {prefix}{name}"), &got, want);
        eprintln!("PARITY case={case} output={prefix}{name} max_abs_diff={d:e}");
        assert!(
            d <= TOL,
            "{case}: output {prefix}{name} differs from the Rust forward by {d:e} (> {TOL:e})"
        );
        worst = worst.max(d);
    }
    worst
}

/// Writes a synthetic checkpoint for `cfg`, exports it with the real binary (`--checkpoint` the
/// run directory, or the checkpoint directory with `by_ckpt_dir`), runs check_onnx.py on 1,000
/// random observations and compares every output with the Rust forward.
fn parity(case: &str, cfg: &RunConfig, by_ckpt_dir: bool) {
    let py = python();
    let d = TempDir::new(&format!("export-{case}"));
    let layout = layout_of(cfg);
    let flat = random_flat(&layout, 0xE8_0000 + layout.n_params() as u64);
    let ck = write_run(d.path(), cfg, &flat, true);
    let ckpt = if by_ckpt_dir {
        ck.display().to_string()
    } else {
        ".".to_string()
    };
    let o = launcher(
        d.path(),
        &[
            "export",
            "--checkpoint",
            &ckpt,
            "--format",
            "onnx",
            "--out",
            "models/policy.onnx",
        ],
        T,
    );
    ok(&o);
    let kv = parse_kv(&o.stdout, "EXPORT");
    let model = d.path().join("models").join("policy.onnx");
    let bytes = std::fs::metadata(&model).unwrap().len();
    assert_eq!(kv["bytes"], bytes.to_string());
    assert_eq!(kv["params"], layout.n_params().to_string());
    assert!(
        bytes as usize > 4 * layout.n_params(),
        "{bytes} bytes for {} weights",
        layout.n_params()
    );
    // Written atomically: nothing but the model in its directory.
    let left: Vec<_> = std::fs::read_dir(d.path().join("models"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("policy.onnx")]);
    eprintln!(
        "EXPORTED case={case} kind={} params={} bytes={bytes} ms={}",
        kv["kind"],
        layout.n_params(),
        kv["ms"]
    );

    // 1,000 observations uniform in [-4, 4] (beyond every LiDAR range and goal value).
    let mut rng = SplitMix64::new(0x0B5 ^ layout.layout_hash());
    let obs: Vec<f32> = (0..BATCH * layout.obs_dim)
        .map(|_| 8.0 * rng.next_f32() - 4.0)
        .collect();
    let input = d.path().join("in");
    let output = d.path().join("out");
    std::fs::create_dir_all(&input).unwrap();
    std::fs::create_dir_all(&output).unwrap();
    write_f32(&input.join("obs.f32"), &obs);
    let ln = layout.local_notion;
    let per_sample = ln.is_some_and(|l| l.shuffle == ShuffleMode::PerSample);
    let keys: Vec<u64> = (0..BATCH as u64)
        .map(|i| sample_key((i % 3) as u32, (i % 7) as u32, i / 21))
        .collect();
    if let Some(ln) = ln.filter(|_| per_sample) {
        let mut order = Vec::with_capacity(BATCH * ln.n_pairs);
        let mut p = vec![0usize; ln.n_pairs];
        for &k in &keys {
            permutation(ln.shuffle_seed, k, &mut p);
            order.extend(p.iter().map(|&v| v as i64));
        }
        let b: Vec<u8> = order.iter().flat_map(|x| x.to_le_bytes()).collect();
        std::fs::write(input.join("pair_order.i64"), b).unwrap();
        std::fs::write(
            input.join("shuffle_keys.json"),
            serde_json::to_string(&keys).unwrap(),
        )
        .unwrap();
    }
    let mut c = Command::new(&py);
    c.arg(format!("{ROOT}/tests/python/check_onnx.py"))
        .arg(&model)
        .arg(&input)
        .arg(&output);
    let o = KillOnDrop::spawn("check_onnx.py", &mut c).wait_output(T);
    let line = navfleet_tests::assert_success(&o, "check_onnx.py");
    assert!(line.contains("check_onnx: OK"), "{line}");

    let policy = Policy::from_flat(&layout, &flat).unwrap();
    let rust = policy.forward_batch_keyed(&obs, BATCH, &keys).unwrap();
    let worst = compare(case, &output, "", &layout, &rust);
    if layout.is_gaussian() {
        // The greedy command is what `launcher eval` drives: the env's clip and scale of the
        // mean, for every row.
        let got = read_f32(&output.join("action.f32"));
        let env = navfleet_core::sim::Env::new(&cfg.env, 1).unwrap();
        let want: Vec<f32> = rust
            .primary
            .chunks_exact(2)
            .flat_map(|m| {
                let (v, w) = env.unit_command([m[0], m[1]]).unwrap();
                [v as f32, w as f32]
            })
            .collect();
        let d = max_diff(&format!("{case} action"), &got, &want);
        assert!(
            d <= TOL,
            "{case}: action differs from the env's command by {d:e}"
        );
        // Random weights on inputs in [-4, 4] drive some means past the box: the clip is seen.
        let [v_max, _] = cfg.env.robot.model.command_box().unwrap();
        assert!(got
            .iter()
            .step_by(2)
            .any(|&v| (v.abs() - v_max).abs() < 1e-6));
    }
    eprintln!("PARITY case={case} max_abs_diff={worst:e}");
    if per_sample {
        // The identity order computes the network without a shuffle.
        let mut off = layout.clone();
        if let Some(l) = off.local_notion.as_mut() {
            l.shuffle = ShuffleMode::Off;
        }
        let plain = Policy::from_flat(&off, &flat)
            .unwrap()
            .forward_batch(&obs, BATCH)
            .unwrap();
        compare(case, &output, "identity.", &off, &plain);
        // ...and differs from the shuffled outputs, so the test sees the permutations.
        let shuffled = max_diff("shuffled vs identity", &rust.primary, &plain.primary);
        assert!(
            shuffled > 1e-3,
            "identity and shuffled logits differ by only {shuffled:e}"
        );
    }
}

#[test]
fn mlp_q_default_network_matches_onnxruntime() {
    // The embedded default run: the LiDAR-spec study's DQN, 4 -> 256 -> 256 -> 256 -> 5.
    parity("mlp_q", &RunConfig::embedded_default().unwrap(), false);
}

#[test]
fn dueling_q_matches_onnxruntime() {
    let c = with(
        RunConfig::embedded_default().unwrap(),
        &[
            "learner.network.dueling=true",
            "learner.network.hidden=[64, 64]",
            "learner.network.head_hidden=[16]",
        ],
    );
    parity("dueling_q", &c, true);
}

#[test]
fn mlp_actor_critic_matches_onnxruntime() {
    let c = with(
        RunConfig::embedded_default().unwrap(),
        &[
            "learner.algo=\"a2c\"",
            "learner.network.hidden=[64, 32]",
            "learner.network.activation=\"tanh\"",
        ],
    );
    parity("mlp_actor_critic", &c, false);
}

/// A PPO policy over an observation with a motion part (two difference blocks, the last
/// command and the velocity): separate policy and value MLPs, as the SB3 comparison trains.
#[test]
fn ppo_with_observation_history_matches_onnxruntime() {
    let c = with(
        RunConfig::embedded_default().unwrap(),
        &[
            "learner.algo=\"ppo\"",
            "learner.network.hidden=[]",
            "learner.network.head_hidden=[48, 24]",
            "env.observation.history=2",
            "env.observation.history_stride=3",
            "env.observation.last_command=true",
            "env.observation.velocity=true",
        ],
    );
    let m = c.env.lidar.obs_len();
    assert_eq!(layout_of(&c).obs_dim, m + 2 + 2 * m + 4);
    parity("ppo_history", &c, false);
}

/// A continuous PPO policy (a Gaussian over the differential drive's command box): its means
/// and value match, and its `action` output is the env's clipped, scaled command.
#[test]
fn gaussian_ppo_matches_onnxruntime_and_its_action_is_the_envs_command() {
    let c = with(
        RunConfig::embedded_default().unwrap(),
        &[
            "learner.algo=\"ppo\"",
            "learner.ppo.actions=\"continuous\"",
            "env.robot.model={kind=\"diff_drive\", max_linear=1.0, max_angular=2.0}",
            "learner.network.hidden=[32]",
        ],
    );
    let l = layout_of(&c);
    assert!(l.is_gaussian() && l.n_actions == 2);
    parity("ppo_gaussian", &c, false);
}

#[test]
fn local_notion_without_shuffle_matches_onnxruntime() {
    let c = pointpairs(&["learner.network.local_notion.shuffle=\"off\""]);
    assert_eq!(layout_of(&c).local_notion.unwrap().n_pairs, 36);
    parity("local_notion_off", &c, false);
}

#[test]
fn local_notion_fixed_shuffle_with_split_goal_inputs_matches_onnxruntime() {
    // LiDAR at offset 1: the goal inputs are obs[0] and obs[73], on both sides of the pairs.
    let c = pointpairs(&[
        "learner.network.local_notion.shuffle=\"fixed\"",
        "learner.network.local_notion.shuffle_seed=5",
        "learner.network.local_notion.lidar_offset=1",
    ]);
    parity("local_notion_fixed", &c, true);
}

#[test]
fn local_notion_per_sample_shuffle_matches_onnxruntime_with_the_same_pair_order() {
    let c = pointpairs(&[]);
    assert_eq!(
        layout_of(&c).local_notion.unwrap().shuffle,
        ShuffleMode::PerSample
    );
    parity("local_notion_per_sample", &c, false);
}

#[test]
fn an_unknown_format_a_missing_checkpoint_and_bad_weights_fail_naming_them() {
    let d = TempDir::new("export-bad");
    let cfg = with(
        RunConfig::embedded_default().unwrap(),
        &["learner.network.hidden=[8]"],
    );
    let layout = layout_of(&cfg);
    let mut flat = random_flat(&layout, 3);
    write_run(d.path(), &cfg, &flat, true);
    let export = |args: &[&str]| {
        let mut a = vec!["export"];
        a.extend_from_slice(args);
        launcher(d.path(), &a, T)
    };
    let e = fails(&export(&[
        "--checkpoint",
        ".",
        "--format",
        "tflite",
        "--out",
        "p.tflite",
    ]));
    assert!(e.contains("tflite") && e.contains("onnx"), "{e}");
    assert!(!d.path().join("p.tflite").exists());

    let e = fails(&export(&[
        "--checkpoint",
        "no/such/run",
        "--format",
        "onnx",
        "--out",
        "p.onnx",
    ]));
    assert!(e.contains("no/such/run"), "{e}");
    assert!(!d.path().join("p.onnx").exists());

    // A NaN weight: refused naming the tensor, and no file.
    flat[1] = f32::NAN;
    write_run(d.path(), &cfg, &flat, true);
    let e = fails(&export(&["--checkpoint", ".", "--out", "p.onnx"]));
    assert!(
        e.contains("trunk.0.weight") && e.contains("not finite"),
        "{e}"
    );
    assert!(!d.path().join("p.onnx").exists());
}
