//! TensorBoard event files of a run (`<run>/tb/`): a short real training's live-written file, and
//! the one `launcher tb` rewrites, read back by the real `tensorboard` package
//! (tests/python/check_tb.py, EventAccumulator) hold the same values as the JSON lines; `launcher
//! tb` refuses a running run and a malformed log cleanly.
//!
//! The Python interpreter comes from `NAVFLEET_TEST_PYTHON`, which scripts/test.sh sets to the
//! venv scripts/bootstrap-pyenv.sh creates; without it these tests fail and say so.

use navfleet_tests::fixtures::*;
use navfleet_tests::{workspace_bin, KillOnDrop, Watchdog};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const T: Duration = Duration::from_secs(120);
const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// The venv's interpreter, checked to import tensorboard; panics saying how to get one.
fn python() -> PathBuf {
    navfleet_tests::test_python(
        "import tensorboard; print(tensorboard.__version__)",
        "tensorboard",
    )
}

/// Runs tests/python/check_tb.py on a run directory; returns its `check_tb: OK` line.
fn check_tb(py: &Path, run: &Path) -> String {
    let mut c = Command::new(py);
    c.arg(format!("{ROOT}/tests/python/check_tb.py"))
        .arg(run)
        .arg(format!("{ROOT}/docs/metrics.md"));
    let o = KillOnDrop::spawn("check_tb.py", &mut c).wait_output(T);
    navfleet_tests::assert_success(&o, "check_tb.py")
        .trim()
        .to_string()
}

fn lines(p: &Path) -> usize {
    std::fs::read_to_string(p)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

fn event_files(run: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(run.join("tb"))
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.to_string_lossy().contains("tfevents"))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_real_runs_event_files_read_back_in_tensorboard_as_its_json_lines() {
    let py = python();
    let wd = Watchdog::new("tensorboard_run", Duration::from_secs(300));
    let d = TempDir::new("tb-run");
    let run = d.path().join("run");
    let mut c = Command::new(workspace_bin("launcher"));
    c.arg("train")
        .arg("--run-dir")
        .arg(&run)
        .arg("--actors")
        .arg("2");
    for s in [
        "learner.network.hidden=[32, 32]",
        "learner.dqn.batch_size=32",
        "learner.dqn.learning_starts=500",
        "learner.dqn.lr=0.0005",
        "actor.num_envs=4",
        "learner.metrics.interval_secs=0.5",
        "eval.interval_s=0.5",
        "eval.min_env_steps=0",
        "eval.targets=2",
        "eval.max_attempts=4",
        "eval.max_steps_per_target=100",
        "run.target_success=0",
        // A backstop: the test stops the run itself once every log has lines.
        "run.max_seconds=150",
    ] {
        c.arg("--set").arg(s);
    }
    let child = KillOnDrop::spawn("launcher", &mut c);
    wd.watch(&child);
    let deadline = Instant::now() + Duration::from_secs(150);
    while lines(&run.join("evals.jsonl")) < 1
        || lines(&run.join("metrics.jsonl")) < 2
        || lines(&run.join("throughput.jsonl")) < 2
    {
        assert!(
            Instant::now() < deadline,
            "watchdog: the run did not write evals, metrics and throughput lines in time"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    // While its launcher mirrors it live, `launcher tb` refuses to rewrite it.
    let e = fails(&launcher(d.path(), &["tb", run.to_str().unwrap()], T));
    assert!(e.contains("still running"), "{e}");
    child.signal(libc::SIGTERM);
    ok(&child.wait_output(Duration::from_secs(200)));

    // The live file: exactly one, read back by TensorBoard as the JSON lines say.
    let live = event_files(&run);
    assert_eq!(live.len(), 1, "{live:?}");
    let report = check_tb(&py, &run);
    assert!(report.starts_with("check_tb: OK"), "{report}");
    eprintln!("live: {report}");

    // `launcher tb` replaces it by a file written afresh from the same lines.
    let out = ok(&launcher(d.path(), &["tb", run.to_str().unwrap()], T));
    assert!(out.contains("TB file="), "{out}");
    let rewritten = event_files(&run);
    assert_eq!(rewritten.len(), 1, "{rewritten:?}");
    assert!(!live[0].exists() || rewritten[0] != live[0]);
    let report2 = check_tb(&py, &run);
    eprintln!("rewritten: {report2}");
    assert_eq!(report, report2, "live and rewritten files differ");
}

/// A run directory without processes: run.json, the default config, and `metrics`.
fn synthetic_run(dir: &Path, metrics: &str) {
    std::fs::create_dir_all(dir).unwrap();
    let cfg = navfleet_core::config::RunConfig::embedded_default().unwrap();
    std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
    let rec = serde_json::json!({
        "name": "default", "prefix": "nf_default_00000000_", "seed": 1, "actors": 1,
        "config_hash": "0", "git_revision": "unknown", "git_dirty": false,
        "started_unix_s": 1.0e9, "launcher_pid": 0,
        "command": ["launcher", "--set", "learner.dqn.gamma=0.9"], "mode": "train",
    });
    std::fs::write(dir.join("run.json"), rec.to_string()).unwrap();
    std::fs::write(dir.join("metrics.jsonl"), metrics).unwrap();
}

#[test]
fn launcher_tb_names_a_malformed_line_and_keeps_the_previous_files() {
    let d = TempDir::new("tb-bad");
    let run = d.path().join("old");
    synthetic_run(
        &run,
        "{\"time_s\":1,\"env_steps\":100,\"loss\":0.5}\n{\"torn\":",
    );
    let out = ok(&launcher(d.path(), &["tb", "old"], T));
    // loss and time_s of the first line; the torn last line waits for its newline.
    assert!(out.contains("scalars=2"), "{out}");
    let before = event_files(&run);
    assert_eq!(before.len(), 1);

    std::fs::write(
        run.join("metrics.jsonl"),
        "{\"time_s\":1,\"env_steps\":100,\"loss\":0.5}\n{oops}\n{\"env_steps\":200}\n",
    )
    .unwrap();
    let e = fails(&launcher(d.path(), &["tb", "old"], T));
    assert!(e.contains("metrics.jsonl:2: malformed JSON line"), "{e}");
    assert_eq!(event_files(&run), before, "a failed rewrite replaced tb/");
    let tb_entries = std::fs::read_dir(run.join("tb")).unwrap().count();
    assert_eq!(tb_entries, 1, "the temporary file was left behind");

    std::fs::write(run.join("metrics.jsonl"), "{\"time_s\":1,\"loss\":0.5}\n").unwrap();
    let e = fails(&launcher(d.path(), &["tb", "old"], T));
    assert!(e.contains("metrics.jsonl:1: no numeric `env_steps`"), "{e}");

    let e = fails(&launcher(d.path(), &["tb", "missing-run"], T));
    assert!(e.contains("no run directory \"missing-run\""), "{e}");
}
