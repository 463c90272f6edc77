//! The one helper crate of navfleet's tests and benchmarks: unique run prefixes, temp dirs, child
//! processes that die with the test, deadline waits, a watchdog that fails a hung test instead of
//! letting it hang CI, and assertions on a finished child's output. It is a dependency of tests and
//! benchmarks only, never of a binary users run.
//!
//! - [`fixtures`]: the launcher's integration-test fixtures (running `launcher`, images,
//!   synthetic checkpoints).
//! - [`netns`]: network namespaces as hosts for the multi-host tests.
//! - [`peer_weights`]: the synthetic weights `iox-peer` and `transport-bench` exchange.
//! - [`runs`]: driving whole `launcher train` runs (processes, files, checkpoints).

pub mod fixtures;
pub mod netns;
pub mod peer_weights;
pub mod runs;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// The MAC key of `iox-peer` processes started without `--secret-fd` (and of `transport-bench`):
/// fixed, so the peers of one test understand each other; never a run's secret, so a run started
/// by `launcher` refuses every message made with it.
pub const PEER_KEY: [u8; 32] = [0x17; 32];

/// The tests' Python interpreter (`NAVFLEET_TEST_PYTHON`: the venv scripts/bootstrap-pyenv.sh
/// creates), checked to run `probe` (e.g. `import onnx, onnxruntime`); panics saying it cannot
/// import `what`, and how to get the venv. Never a silent skip.
pub fn test_python(probe: &str, what: &str) -> PathBuf {
    let how =
        "run scripts/test.sh, which creates the venv (scripts/bootstrap-pyenv.sh) and sets it, \
               or `export NAVFLEET_TEST_PYTHON=$(scripts/bootstrap-pyenv.sh)`";
    let p = std::env::var_os("NAVFLEET_TEST_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| panic!("NAVFLEET_TEST_PYTHON is not set: {how}"));
    let o = Command::new(&p)
        .args(["-c", probe])
        .output()
        .unwrap_or_else(|e| panic!("NAVFLEET_TEST_PYTHON={}: {e}; {how}", p.display()));
    assert!(
        o.status.success(),
        "NAVFLEET_TEST_PYTHON={} cannot import {what}: {}; {how}",
        p.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    p
}

/// Hands `key` to the child `cmd` starts through an inherited pipe (adds `--secret-fd N`), as
/// the launcher does for its learner and actors: how a test starts a `learner`, `actor` or
/// `iox-peer` by hand inside a run whose secret it chose.
pub fn give_secret(cmd: &mut Command, key: &navfleet_protocol::RunKey) {
    navfleet_protocol::auth::hand_secret(cmd, key).expect("creating the secret pipe");
}

/// A [`unique_prefix`] that removes every shared-memory file of its run when dropped, for tests
/// that drive peers directly instead of through the launcher (whose own cleanup does this).
/// Declare it before the children that use it, so they are gone when it drops.
#[derive(Debug)]
pub struct TestPrefix(String);

impl TestPrefix {
    /// A fresh prefix tagged with `tag`.
    pub fn new(tag: &str) -> Self {
        Self(unique_prefix(tag))
    }
}

impl std::ops::Deref for TestPrefix {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for TestPrefix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Drop for TestPrefix {
    fn drop(&mut self) {
        navfleet_protocol::remove_run_files(&self.0);
    }
}

/// A run prefix unique to this process and call, short enough for iceoryx2 file names.
pub fn unique_prefix(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let tag: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(8)
        .collect();
    format!(
        "nft{}_{}{:x}_{}_",
        std::process::id(),
        n,
        nanos % 0xfff,
        tag
    )
}

/// A temporary directory removed on drop.
#[derive(Debug)]
pub struct TempDir(PathBuf);

impl TempDir {
    /// Creates a fresh directory under the system temp dir.
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!(
            "navfleet-test-{}-{}-{}",
            std::process::id(),
            n,
            tag
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("create temp dir");
        Self(p)
    }
    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // NAVFLEET_KEEP_TEST_DIRS=1 keeps them for looking at what a test wrote (figures, logs).
        if std::env::var_os("NAVFLEET_KEEP_TEST_DIRS").is_some() {
            eprintln!("kept {}", self.0.display());
            return;
        }
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Where a workspace binary (`target/<profile>/<name>`) is, next to the running executable
/// (a test's `target/<profile>/deps/…` or a binary's `target/<profile>/…`); it may not exist.
pub fn workspace_bin_path(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let mut dir = exe.parent().expect("exe dir").to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir.join(name)
}

/// [`workspace_bin_path`], panicking with a clear message when the binary was not built.
pub fn workspace_bin(name: &str) -> PathBuf {
    let p = workspace_bin_path(name);
    assert!(
        p.exists(),
        "binary {} not found; build the workspace binaries first (`cargo build --workspace --bins`, which scripts/test.sh does)",
        p.display()
    );
    p
}

/// A child process killed (SIGKILL) and reaped when dropped, so a failing test never leaks one.
#[derive(Debug)]
pub struct KillOnDrop {
    child: Option<Child>,
    /// Human-readable name for messages.
    pub name: String,
}

impl KillOnDrop {
    /// Spawns `cmd` with piped stdout/stderr.
    pub fn spawn(name: &str, cmd: &mut Command) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {name}: {e}"));
        Self {
            child: Some(child),
            name: name.to_string(),
        }
    }
    /// OS pid.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }
    /// Sends a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) with a pid we own.
        unsafe {
            libc::kill(self.pid() as i32, sig);
        }
    }
    /// Whether the child has exited (without reaping output).
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }
    /// Waits until the child exits or `deadline` passes; on timeout kills it and panics with its
    /// stderr, so a hang becomes a failure.
    pub fn wait_output(mut self, timeout: Duration) -> Output {
        let start = Instant::now();
        let mut child = self.child.take().expect("child");
        // Drain pipes on threads so a chatty child cannot block on a full pipe.
        let mut out = child.stdout.take().expect("stdout");
        let mut err = child.stderr.take().expect("stderr");
        let t_out = std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = std::io::Read::read_to_end(&mut out, &mut v);
            v
        });
        let t_err = std::thread::spawn(move || {
            let mut v = Vec::new();
            let _ = std::io::Read::read_to_end(&mut err, &mut v);
            v
        });
        let status = loop {
            if let Some(s) = child.try_wait().expect("try_wait") {
                break s;
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let _ = child.wait();
                let stderr = t_err.join().unwrap_or_default();
                panic!(
                    "watchdog: {} did not exit within {:?}; killed it. stderr:\n{}",
                    self.name,
                    timeout,
                    String::from_utf8_lossy(&stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        Output {
            status,
            stdout: t_out.join().unwrap_or_default(),
            stderr: t_err.join().unwrap_or_default(),
        }
    }
}

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A backstop for a whole test: if the test is still running after `limit`, SIGKILLs every
/// registered pid and aborts the test process with a message naming the test. Deadline waits
/// ([`KillOnDrop::wait_output`]) are the first line of defence; this catches a hang anywhere.
#[derive(Debug)]
pub struct Watchdog {
    pids: Arc<Mutex<Vec<u32>>>,
    done: Arc<std::sync::atomic::AtomicBool>,
}

impl Watchdog {
    /// Arms the watchdog.
    pub fn new(test: &'static str, limit: Duration) -> Self {
        let pids = Arc::new(Mutex::new(Vec::<u32>::new()));
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (p, d) = (pids.clone(), done.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            while start.elapsed() < limit {
                if d.load(Ordering::Relaxed) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            if d.load(Ordering::Relaxed) {
                return;
            }
            for pid in p.lock().map(|v| v.clone()).unwrap_or_default() {
                // SAFETY: kill(2) on pids this test spawned.
                unsafe {
                    libc::kill(pid as i32, libc::SIGKILL);
                }
            }
            eprintln!("watchdog: test {test} exceeded {limit:?}; killed its children, aborting");
            std::process::exit(101);
        });
        Self { pids, done }
    }
    /// Registers a child to kill if the watchdog fires.
    pub fn watch(&self, child: &KillOnDrop) {
        if let Ok(mut v) = self.pids.lock() {
            v.push(child.pid());
        }
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
    }
}

/// Sends `sig` to process `pid`, one this test started (directly or through a launcher): the
/// fault tests' way to kill or stop a grandchild they found by name.
pub fn signal_pid(pid: i32, sig: i32) {
    // SAFETY: kill(2) has no memory effects; the pid is one of this test's processes.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// Parses `key=value` tokens of the last line of `stdout` that starts with `tag`.
pub fn parse_kv(stdout: &[u8], tag: &str) -> std::collections::HashMap<String, String> {
    let text = String::from_utf8_lossy(stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with(tag))
        .unwrap_or_else(|| panic!("no line starting with {tag:?} in output:\n{text}"));
    line.split_whitespace()
        .skip(1)
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// Asserts that `who` exited successfully and returns its stdout; the panic shows both streams.
pub fn assert_success(out: &Output, who: &str) -> String {
    assert!(
        out.status.success(),
        "{who} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

/// Asserts that `who` failed cleanly (non-zero exit, no panic) and returns its stderr.
pub fn assert_clean_failure(out: &Output, who: &str) -> String {
    let e = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        !out.status.success(),
        "expected {who} to fail, got success; stderr:\n{e}"
    );
    assert!(!e.contains("panicked"), "{who} panicked:\n{e}");
    e
}

/// Reads and parses a JSON file; panics naming the file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unique_prefixes_are_valid_run_prefixes_and_differ() {
        let a = unique_prefix("a very long tag with spaces");
        let b = unique_prefix("a very long tag with spaces");
        navfleet_protocol::validate_prefix(&a).unwrap();
        assert_ne!(a, b);
    }

    #[test]
    fn parse_kv_reads_the_last_tagged_line() {
        let out = b"RESULT total=1\nnoise\nRESULT total=2 bad=0\n";
        let kv = parse_kv(out, "RESULT");
        assert_eq!((kv["total"].as_str(), kv["bad"].as_str()), ("2", "0"));
    }
}
