//! Helpers of the tests that drive whole training runs through `launcher train`: starting one on
//! a run directory, finding its processes, waiting on its files, and reading its checkpoints.

use crate::{read_json, workspace_bin, KillOnDrop, Watchdog};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// Starts `launcher train --run-dir run_dir` with `base` (e.g. [`crate::fixtures::FAST_TRAIN`])
/// and `extra`, watched by `wd`.
pub fn train(wd: &Watchdog, run_dir: &Path, base: &[&str], extra: &[&str]) -> KillOnDrop {
    let mut c = Command::new(workspace_bin("launcher"));
    c.arg("train")
        .arg("--run-dir")
        .arg(run_dir)
        .args(base)
        .args(extra);
    let child = KillOnDrop::spawn("launcher", &mut c);
    wd.watch(&child);
    child
}

/// The sum of `key` over the objects of the JSON array `v`.
pub fn sum(v: &serde_json::Value, key: &str) -> f64 {
    v.as_array()
        .unwrap()
        .iter()
        .map(|a| {
            a[key]
                .as_f64()
                .unwrap_or_else(|| panic!("no number {key} in {a}"))
        })
        .sum()
}

/// What a set of actor summaries (one host's, or several hosts' added up) says it produced and
/// how much of it it counted as not received.
#[derive(Debug, Clone, Copy, Default)]
pub struct ActorCounts {
    /// Transitions produced.
    pub produced: f64,
    /// Transitions dropped (never delivered to a subscriber).
    pub dropped: f64,
    /// Dropped, unacknowledged (delivered, no receipt before the actor stopped) or lost (to a
    /// learner restart).
    pub counted: f64,
}

impl ActorCounts {
    /// The counts of the summaries in the JSON array `actors`, after checking that each env
    /// step produced one transition and each transition was delivered or dropped (`who` names
    /// them in a failure).
    pub fn of(actors: &serde_json::Value, who: &str) -> Self {
        let produced = sum(actors, "produced");
        let dropped = sum(actors, "dropped");
        assert_eq!(sum(actors, "env_steps"), produced, "{who}: {actors:#}");
        assert_eq!(
            produced,
            sum(actors, "delivered") + dropped,
            "{who}: produced != delivered + dropped: {actors:#}"
        );
        Self {
            produced,
            dropped,
            counted: dropped + sum(actors, "unacknowledged") + sum(actors, "lost"),
        }
    }

    /// These counts and another host's together.
    pub fn plus(self, o: Self) -> Self {
        Self {
            produced: self.produced + o.produced,
            dropped: self.dropped + o.dropped,
            counted: self.counted + o.counted,
        }
    }

    /// A learner that `received` this many transitions got nothing twice or from nowhere
    /// (`received + dropped <= produced`) and nothing vanished (`produced <= received +
    /// counted`: a transition received after its actor stopped waiting for the receipt counts on
    /// both sides). `ctx` is shown on a failure.
    pub fn assert_received(&self, received: f64, ctx: &serde_json::Value) {
        assert!(received + self.dropped <= self.produced, "{ctx:#}");
        assert!(
            self.produced <= received + self.counted,
            "produced {} > received {received} + counted {}: {ctx:#}",
            self.produced,
            self.counted
        );
    }
}

/// The complete checkpoint directories of a run (`ckpt-*`, not the `.tmp-*` of one being
/// written), oldest first.
pub fn checkpoints(run: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(run.join("checkpoints"))
        .map(|d| {
            d.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with("ckpt-"))
                .map(|e| e.path())
                .filter(|p| p.join("model.safetensors").exists())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The env steps in a checkpoint directory's name (`ckpt-<version>-<env_steps>`).
pub fn checkpoint_env_steps(ckpt: &Path) -> u64 {
    let name = ckpt.file_name().unwrap().to_string_lossy().to_string();
    name.rsplit('-').next().unwrap().parse().unwrap()
}

/// The run's iceoryx2 prefix, from its `run.json`.
pub fn prefix(run: &Path) -> String {
    read_json(&run.join("run.json"))["prefix"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Polls `f` every 100 ms; panics (failing the test) if it is not true within `timeout`.
pub fn wait_for(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(
            start.elapsed() < timeout,
            "watchdog: {what} did not happen within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Lines in a text file (0 if it does not exist yet).
pub fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count())
        .unwrap_or(0)
}

/// Pids of the processes whose command line (NUL-separated) matches `f`.
pub fn pids_matching(f: impl Fn(&str) -> bool) -> Vec<i32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.flatten()
        .filter_map(|e| {
            let pid = e.file_name().to_string_lossy().parse::<i32>().ok()?;
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            f(&String::from_utf8_lossy(&cmd)).then_some(pid)
        })
        .collect()
}

/// The pid of actor `id` of the run in `run`, if it runs.
pub fn actor_pid(run: &Path, id: u32) -> Option<i32> {
    let needle = format!("--actor-id\0{id}\0");
    let run_s = run.display().to_string();
    pids_matching(|cmd| cmd.contains(&needle) && cmd.contains(&run_s))
        .first()
        .copied()
}

/// The pid of the learner of the run in `run`, if it runs.
pub fn learner_pid(run: &Path) -> Option<i32> {
    let needle = format!("--run-dir\0{}\0", run.display());
    pids_matching(|cmd| {
        cmd.split('\0')
            .next()
            .is_some_and(|exe| exe.ends_with("/learner"))
            && cmd.contains(&needle)
    })
    .first()
    .copied()
}

/// Sends `sig` to process `pid` (one of the test's own run's children).
pub fn send_signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a process of the run this test started.
    unsafe {
        libc::kill(pid, sig);
    }
}
