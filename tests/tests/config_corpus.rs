//! The malformed-config corpus: one table of bad `--set` overrides and bad `--config`/`--env`
//! files (wrong types, out-of-range values, NaN/inf, huge values, unknown keys, unreadable or
//! non-TOML files). Each case runs the real `launcher train` and must exit 2 with a message naming
//! the offending key (and value where it has one), without a panic and without creating a run
//! directory.

use navfleet_tests::fixtures::{launcher, FAST_TRAIN};
use navfleet_tests::TempDir;
use std::path::Path;
use std::time::Duration;

/// One malformed input: the extra `launcher train` arguments and the texts stderr must contain.
struct Case {
    name: &'static str,
    args: Vec<String>,
    needles: Vec<&'static str>,
}

/// A case of one `--set` override.
fn set(name: &'static str, assignment: &str, needles: &[&'static str]) -> Case {
    Case {
        name,
        args: vec!["--set".into(), assignment.into()],
        needles: needles.to_vec(),
    }
}

/// A case of several `--set` overrides.
fn sets(name: &'static str, assignments: &[&str], needles: &[&'static str]) -> Case {
    Case {
        name,
        args: assignments
            .iter()
            .flat_map(|a| ["--set".to_string(), a.to_string()])
            .collect(),
        needles: needles.to_vec(),
    }
}

/// A case of one file passed with `flag` (`--config` or `--env`), written into `dir` unless
/// `text` is `None` (a missing file).
fn file(
    dir: &Path,
    name: &'static str,
    flag: &str,
    file_name: &str,
    text: Option<&str>,
    needles: &[&'static str],
) -> Case {
    let path = dir.join(file_name);
    if let Some(t) = text {
        std::fs::write(&path, t).expect("write corpus file");
    }
    Case {
        name,
        args: vec![flag.into(), path.display().to_string()],
        needles: needles.to_vec(),
    }
}

fn corpus(dir: &Path) -> Vec<Case> {
    let deep = format!("learner.network.hidden=[{}]", vec!["8"; 65].join(","));
    vec![
        // Wrong types.
        set(
            "string for a count",
            "actor.num_envs=\"many\"",
            &["actor.num_envs", "many"],
        ),
        set(
            "bare word for a float",
            "learner.dqn.lr=fast",
            &["learner.dqn.lr", "fast"],
        ),
        set("negative for a u64", "run.seed=-1", &["run.seed", "-1"]),
        set(
            "scalar for a list",
            "learner.network.hidden=64",
            &["learner.network.hidden"],
        ),
        set("integer for a bool", "actor.pace=3", &["actor.pace", "3"]),
        set(
            "unknown enum variant",
            "learner.algo=sac",
            &["learner.algo", "sac"],
        ),
        set(
            "float for a count",
            "eval.targets=1.5",
            &["eval.targets", "1.5"],
        ),
        set(
            "too big for u32",
            "env.episode.max_steps=5000000000",
            &["env.episode.max_steps"],
        ),
        // Out of range.
        set("zero envs", "actor.num_envs=0", &["actor.num_envs = 0"]),
        sets(
            "lock-step without per-update weights",
            &["learner.algo=\"a2c\"", "learner.a2c.lock_step=true"],
            &[
                "learner.publish_every_updates = 10",
                "learner.a2c.lock_step",
            ],
        ),
        sets(
            "lock-step without pacing",
            &[
                "learner.algo=\"a2c\"",
                "learner.a2c.lock_step=true",
                "learner.publish_every_updates=1",
                "actor.pace=false",
            ],
            &["actor.pace = false", "learner.a2c.lock_step"],
        ),
        set(
            "too many envs",
            "actor.num_envs=4097",
            &["actor.num_envs = 4097"],
        ),
        set(
            "batch past the message",
            "actor.batch_len=65",
            &["actor.batch_len = 65"],
        ),
        set(
            "actors past the receipts",
            "run.max_actors=161",
            &["run.max_actors = 161", "160"],
        ),
        set("zero actors", "run.max_actors=0", &["run.max_actors = 0"]),
        set(
            "success above 1",
            "run.target_success=1.5",
            &["run.target_success = 1.5"],
        ),
        set(
            "gamma above 1",
            "learner.dqn.gamma=1.1",
            &["learner.dqn.gamma = 1.1"],
        ),
        set(
            "zero batch",
            "learner.dqn.batch_size=0",
            &["learner.dqn.batch_size = 0"],
        ),
        set(
            "negative epsilon",
            "learner.dqn.epsilon.start=-0.1",
            &["learner.dqn.epsilon.start = -0.1"],
        ),
        set(
            "zero join timeout",
            "actor.join_timeout_ms=0",
            &["actor.join_timeout_ms = 0"],
        ),
        set(
            "zero counters interval",
            "actor.counters_interval_ms=0",
            &["actor.counters_interval_ms = 0"],
        ),
        set(
            "zero eval attempts",
            "eval.max_attempts=0",
            &["eval.max_attempts = 0"],
        ),
        set(
            "too many greedy episodes per evaluation",
            "eval.greedy_episodes=1000001",
            &["eval.greedy_episodes = 1000001"],
        ),
        set(
            "keep no checkpoint",
            "learner.checkpoint.keep_last=0",
            &["learner.checkpoint.keep_last = 0"],
        ),
        set(
            "more nearest than rays",
            "env.lidar.n_nearest=24",
            &["lidar.n_nearest = 24"],
        ),
        set(
            "zero robot radius",
            "env.robot.radius=0",
            &["robot.radius = 0"],
        ),
        set(
            "too many substeps",
            "env.robot.substeps=2000",
            &["robot.substeps = 2000"],
        ),
        set(
            "zero layer width",
            "learner.network.head_hidden=[0]",
            &["learner.network.head_hidden"],
        ),
        set(
            "bad run name",
            "run.name=\"bad name!\"",
            &["run.name", "bad name!"],
        ),
        // NaN and infinities.
        set(
            "NaN learning rate",
            "learner.dqn.lr=nan",
            &["learner.dqn.lr = NaN"],
        ),
        set(
            "infinite learning rate",
            "learner.dqn.lr=inf",
            &["learner.dqn.lr = inf"],
        ),
        set(
            "NaN run length",
            "run.max_seconds=nan",
            &["run.max_seconds = NaN"],
        ),
        set(
            "-inf eval interval",
            "eval.interval_s=-inf",
            &["eval.interval_s = -inf"],
        ),
        // The numerical guards' own bounds.
        set(
            "NaN loss bound",
            "learner.guard.max_loss=nan",
            &["learner.guard.max_loss = NaN"],
        ),
        set(
            "weight bound beyond 1e30",
            "learner.guard.max_abs_weight=1e31",
            &["learner.guard.max_abs_weight", "1e30"],
        ),
        set(
            "rollback after zero skips",
            "learner.guard.skips_before_rollback=0",
            &["learner.guard.skips_before_rollback = 0"],
        ),
        set(
            "NaN metrics interval",
            "learner.metrics.interval_secs=nan",
            &["learner.metrics.interval_secs = NaN"],
        ),
        set(
            "infinite LiDAR range",
            "env.lidar.max_range=inf",
            &["lidar.max_range = inf"],
        ),
        // Huge values.
        set(
            "checkpoint interval past Duration",
            "learner.checkpoint.interval_secs=1e20",
            &["learner.checkpoint.interval_secs = 100000000000000000000"],
        ),
        set(
            "run length past a year",
            "run.max_seconds=1e20",
            &["run.max_seconds = 100000000000000000000"],
        ),
        set(
            "replay past its maximum",
            "learner.dqn.replay_capacity=4000000000",
            &["learner.dqn.replay_capacity = 4000000000"],
        ),
        set(
            "layers too wide",
            "learner.network.hidden=[100000,100000]",
            &["learner.network.hidden", "100000"],
        ),
        set(
            "send timeout past i64",
            "actor.send_timeout_ms=18446744073709551615",
            &["actor.send_timeout_ms", "18446744073709551615"],
        ),
        set(
            "too many random obstacles",
            "env.world.random_obstacles.count=100000",
            &["world.random_obstacles.count = 100000"],
        ),
        set(
            "n-step too long",
            "learner.dqn.n_step=100000",
            &["learner.dqn.n_step = 100000"],
        ),
        set(
            "too many torch threads",
            "learner.torch_threads=100000",
            &["learner.torch_threads = 100000"],
        ),
        set(
            "too many layers",
            &deep,
            &["learner.network.hidden", "at most 64 layers"],
        ),
        sets(
            "replay larger than memory",
            &[
                "env.lidar.output=\"distances\"",
                "env.lidar.num_rays=4096",
                "learner.dqn.replay_capacity=2147483648",
            ],
            &[
                "learner.dqn.replay_capacity = 2147483648",
                "bytes are available",
            ],
        ),
        // Unknown keys and malformed overrides.
        set("unknown actor key", "actor.num_envz=8", &["actor.num_envz"]),
        set(
            "unknown dqn key",
            "learner.dqn.batchsize=3",
            &["learner.dqn.batchsize"],
        ),
        set("unknown section", "nosection.key=1", &["nosection"]),
        set(
            "key below a scalar",
            "run.name.sub=1",
            &["run.name.sub", "run.name is not a table"],
        ),
        set(
            "no equals sign",
            "nonsense",
            &["nonsense", "expected key=value"],
        ),
        set("empty key", "=5", &["=5", "invalid key"]),
        // Bad files.
        file(
            dir,
            "missing --config",
            "--config",
            "missing.toml",
            None,
            &["missing.toml"],
        ),
        file(
            dir,
            "missing --env",
            "--env",
            "missing-env.toml",
            None,
            &["missing-env.toml"],
        ),
        file(
            dir,
            "not TOML",
            "--config",
            "not_toml.txt",
            Some("this is = = not toml [[\n"),
            &["not_toml.txt"],
        ),
        file(
            dir,
            "unknown section in a file",
            "--config",
            "unknown_section.toml",
            Some("[bogus]\nx = 1\n"),
            &["unknown_section.toml", "bogus"],
        ),
        file(
            dir,
            "wrong type in a file",
            "--config",
            "wrong_type.toml",
            Some("[actor]\nnum_envs = \"x\"\n"),
            &["wrong_type.toml", "actor.num_envs"],
        ),
        file(
            dir,
            "NaN in a file",
            "--config",
            "nan.toml",
            Some("[learner.dqn]\nlr = nan\n"),
            &["learner.dqn.lr = NaN"],
        ),
        file(
            dir,
            "lidar file with a wrong type",
            "--env",
            "lidar_bad.toml",
            Some("[lidar]\nnum_rays = \"many\"\n"),
            &["lidar_bad.toml", "lidar.num_rays"],
        ),
        file(
            dir,
            "lidar file out of range",
            "--env",
            "lidar_range.toml",
            Some("[lidar]\nnum_rays = 5000\n"),
            &["lidar.num_rays = 5000"],
        ),
    ]
}

#[test]
fn every_malformed_config_exits_2_naming_the_key_and_creates_no_run() {
    let tmp = TempDir::new("corpus");
    let cases = corpus(tmp.path());
    assert!(cases.len() >= 40, "the corpus has {} cases", cases.len());
    let mut failures = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        let runs_root = tmp.path().join(format!("runs-{i}"));
        let mut args: Vec<String> = vec![
            "train".into(),
            "--actors".into(),
            "1".into(),
            "--runs-root".into(),
            runs_root.display().to_string(),
        ];
        args.extend(FAST_TRAIN.iter().map(|s| s.to_string()));
        args.extend(case.args.iter().cloned());
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = launcher(tmp.path(), &argv, Duration::from_secs(120));
        let stderr = String::from_utf8_lossy(&out.stderr);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let mut problems = Vec::new();
        if out.status.code() != Some(2) {
            problems.push(format!("exit {:?}, want 2", out.status.code()));
        }
        for n in &case.needles {
            if !stderr.contains(n) {
                problems.push(format!("stderr lacks {n:?}"));
            }
        }
        if stderr.contains("panicked") || stdout.contains("panicked") {
            problems.push("panicked".into());
        }
        let created = std::fs::read_dir(&runs_root)
            .map(|d| d.count())
            .unwrap_or(0);
        if created != 0 {
            problems.push(format!("{created} entries under --runs-root"));
        }
        if !problems.is_empty() {
            failures.push(format!(
                "[{i}] {} ({:?}): {}\n    stderr: {}",
                case.name,
                case.args,
                problems.join("; "),
                stderr.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} corpus cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
