//! Ordinary faults end in a clear error and an orderly stop, never a panic: stdout closed under
//! the launcher (`launcher ... | head`), a full disk under the run directory (a small tmpfs), and
//! an unwritable `--runs-root`. Each test checks that no process panicked, and that the run's
//! iceoryx2 files are gone.

use navfleet_tests::fixtures::FAST_TRAIN as FAST;
use navfleet_tests::{assert_clean_failure, read_json, workspace_bin, KillOnDrop, TempDir};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A launcher child killed and reaped on drop (the test reads its stdout pipe itself, which
/// [`KillOnDrop`] keeps to itself).
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits for `c` to exit; kills it and fails the test after `limit` (a hang is a failure).
fn wait_or_kill(c: &mut Guard, limit: Duration) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = c.0.try_wait().expect("try_wait") {
            return s;
        }
        if start.elapsed() > limit {
            let _ = c.0.kill();
            let _ = c.0.wait();
            panic!("watchdog: the launcher did not exit within {limit:?}; killed it");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every child log (`logs/*.err`, `logs/*.out`) of the run under `run`, as (path, text).
fn child_logs(run: &Path) -> Vec<(PathBuf, String)> {
    let Ok(d) = std::fs::read_dir(run.join("logs")) else {
        return Vec::new();
    };
    d.flatten()
        .map(|e| e.path())
        .map(|p| {
            let t = String::from_utf8_lossy(&std::fs::read(&p).unwrap_or_default()).to_string();
            (p, t)
        })
        .collect()
}

fn assert_no_panic_in_logs(run: &Path) {
    for (p, t) in child_logs(run) {
        assert!(
            !t.contains("panicked"),
            "{} shows a panic:\n{t}",
            p.display()
        );
    }
}

/// The iceoryx2 prefix the launcher announced on stderr (`..., prefix P; inspect ...`).
fn announced_prefix(stderr: &str) -> String {
    let line = stderr
        .lines()
        .find(|l| l.starts_with("launcher: run ") && l.contains(" prefix "))
        .unwrap_or_else(|| panic!("the launcher announced no run; stderr:\n{stderr}"));
    let rest = &line[line.find(" prefix ").expect("prefix") + " prefix ".len()..];
    rest.split(';').next().expect("prefix").trim().to_string()
}

fn assert_no_leftovers(prefix: &str) {
    let left = navfleet_protocol::leftover_files(prefix);
    assert!(left.is_empty(), "leftover shared-memory files: {left:?}");
}

#[test]
fn closed_stdout_is_no_panic_and_the_run_ends_with_summary_and_cleanup() {
    let tmp = TempDir::new("epipe");
    let run = tmp.path().join("run");
    let mut cmd = Command::new(workspace_bin("launcher"));
    cmd.arg("train")
        .arg("--run-dir")
        .arg(&run)
        .args(FAST)
        .args(["--set", "run.max_seconds=8"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = Guard(cmd.spawn().expect("spawning the launcher"));
    let mut err_pipe = child.0.stderr.take().expect("stderr");
    let stderr = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err_pipe.read_to_string(&mut s);
        s
    });
    // Like `| head -n 3`: three lines of counters, then the reader goes away.
    let mut out = BufReader::new(child.0.stdout.take().expect("stdout"));
    for i in 0..3 {
        let mut l = String::new();
        let n = out
            .read_line(&mut l)
            .expect("reading the launcher's stdout");
        assert!(n > 0, "stdout ended after {i} lines");
    }
    drop(out);

    let status = wait_or_kill(&mut child, Duration::from_secs(120));
    let stderr = stderr.join().expect("stderr reader");
    assert!(
        !stderr.contains("panicked"),
        "the launcher panicked:\n{stderr}"
    );
    assert!(
        status.success(),
        "the launcher failed ({status}):\n{stderr}"
    );
    let summary = read_json(&run.join("summary.json"));
    assert_eq!(summary["failed"], serde_json::json!(false), "{summary}");
    assert!(
        summary["reason"]
            .as_str()
            .is_some_and(|r| r.contains("max_seconds")),
        "the run did not reach its normal end: {summary}"
    );
    assert_no_panic_in_logs(&run);
    let prefix = read_json(&run.join("run.json"))["prefix"]
        .as_str()
        .expect("prefix")
        .to_string();
    assert_eq!(announced_prefix(&stderr), prefix);
    assert_no_leftovers(&prefix);
}

/// A tmpfs mounted at a directory, unmounted (lazily, so a busy file cannot keep it) on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts a tmpfs of `size` (e.g. `600k`) at `dir`; fails the test if it cannot.
    fn mount(dir: &Path, size: &str) -> Self {
        std::fs::create_dir_all(dir).expect("mount point");
        let st = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .expect("running mount");
        assert!(
            st.success(),
            "mount -t tmpfs at {} failed ({st}): the full-disk test needs root",
            dir.display()
        );
        Self(dir.to_path_buf())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_ends_in_a_clear_error_without_panics_or_leftovers() {
    let tmp = TempDir::new("enospc");
    let root = tmp.path().join("runs");
    let _mnt = Tmpfs::mount(&root, "600k");
    let mut cmd = Command::new(workspace_bin("launcher"));
    cmd.arg("train")
        .arg("--runs-root")
        .arg(&root)
        .args(FAST)
        // Checkpoints of a wide network (online and target weights, Adam's moments) are
        // megabytes: the first one fills the 600 KiB disk.
        .args(["--set", "learner.network.hidden=[256, 256]"])
        .args(["--set", "learner.checkpoint.interval_secs=1"])
        .args(["--set", "run.max_seconds=60"]);
    let o = KillOnDrop::spawn("launcher", &mut cmd).wait_output(Duration::from_secs(240));
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(
        !stderr.contains("panicked"),
        "the launcher panicked:\n{stderr}"
    );
    assert!(
        !stdout.contains("panicked"),
        "the launcher panicked:\n{stdout}"
    );
    // A child's panic message cannot reach its log on a full disk; its exit status (101, Rust's
    // panic status) still reaches the launcher's report.
    assert!(
        !stderr.contains("exit code 101"),
        "a child panicked (exit code 101):\n{stderr}"
    );
    let prefix = announced_prefix(&stderr);
    let run = std::fs::read_dir(&root)
        .expect("runs root")
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .expect("a run directory");
    assert_no_panic_in_logs(&run);
    let logs: String = child_logs(&run).into_iter().map(|(_, t)| t).collect();
    assert!(
        stderr.contains("No space left") || logs.contains("No space left"),
        "no clear 'No space left' error; status {}, stderr:\n{stderr}\nlogs:\n{logs}",
        o.status
    );
    let summary_ok = run.join("summary.json").exists()
        && read_json(&run.join("summary.json"))["failed"] == serde_json::json!(true);
    assert!(
        !o.status.success() || summary_ok,
        "the run neither failed nor recorded its failure ({}):\n{stderr}",
        o.status
    );
    let tmp_files: Vec<_> = std::fs::read_dir(&run)
        .expect("run dir")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(tmp_files.is_empty(), "temporary files left: {tmp_files:?}");
    assert_no_leftovers(&prefix);
}

#[test]
fn an_unwritable_runs_root_is_a_clear_error_naming_the_path() {
    let tmp = TempDir::new("rootfile");
    // Root ignores permission bits, so the root is made unwritable by putting it under a file.
    let file = tmp.path().join("file.txt");
    std::fs::write(&file, "not a directory").expect("writing the file");
    let root = file.join("runs");
    let mut cmd = Command::new(workspace_bin("launcher"));
    cmd.arg("train").arg("--runs-root").arg(&root).args(FAST);
    let o = KillOnDrop::spawn("launcher", &mut cmd).wait_output(Duration::from_secs(60));
    let stderr = assert_clean_failure(&o, "launcher");
    assert!(
        stderr.contains(&*root.to_string_lossy()) && stderr.contains("launcher: error:"),
        "the error does not name {}:\n{stderr}",
        root.display()
    );
    assert!(
        !stderr.contains("launcher: run "),
        "a run started anyway:\n{stderr}"
    );
}
