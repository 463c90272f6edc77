//! A run's records as files: `run.json` (what the run was: name, prefix, seed, launches, the
//! checkout, build and machine it ran on), reading it with `config.toml`, finding a run directory
//! by name, and what `summary.json` says of a finished run. The launcher writes these files; this
//! module is their one definition, so every reader (`launcher stats`, `tb`, `eval`, the Python
//! package) parses them the same way.

use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
/// The CPU record lives in core (the learner and the benchmarks detect it too).
pub use navfleet_core::cpu::{Cpu, COMPUTE_FEATURES};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `run.json`: what another terminal needs to attach, and what reproduces the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run name (from the config).
    pub name: String,
    /// iceoryx2 prefix of every resource of the run.
    pub prefix: String,
    /// Root seed.
    pub seed: u64,
    /// Number of actors.
    pub actors: u32,
    /// Hash of the resolved config.
    pub config_hash: String,
    /// `git rev-parse HEAD` of the checkout the launcher ran from (or "unknown").
    pub git_revision: String,
    /// Whether the work tree had uncommitted changes.
    pub git_dirty: bool,
    /// Launch time, s since the Unix epoch.
    pub started_unix_s: f64,
    /// The launcher's pid.
    pub launcher_pid: u32,
    /// The command line.
    pub command: Vec<String>,
    /// Mode: "train" or "bench".
    pub mode: String,
    /// The checkout's revision, dirty flag and `git diff HEAD` (or why unknown). Absent from
    /// the run.json of older runs, hence the defaults.
    #[serde(default)]
    pub git: GitState,
    /// navfleet, rustc and core crate versions of the build.
    #[serde(default)]
    pub versions: Versions,
    /// The libtorch the build links the learner against.
    #[serde(default)]
    pub libtorch: Libtorch,
    /// The machine's CPU.
    #[serde(default)]
    pub cpu: Cpu,
    /// Every launch of the run in order: the first, then one per `--resume`. The top-level
    /// `prefix`, `launcher_pid`, `started_unix_s`, `command`, `actors` and `config_hash` are the
    /// latest launch's (what `launcher stats` attaches to); `git` and the versions are the
    /// first's. Absent from the run.json of older runs.
    #[serde(default)]
    pub launches: Vec<LaunchRecord>,
    /// The learner's matmul precision and why (`precision.json`, recorded once the run's first
    /// learner chose it). Absent until then, and from the run.json of older runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub precision: Option<PrecisionChoice>,
}

/// The precision record lives in core (the learner writes it).
pub use navfleet_core::cpu::PrecisionChoice;

/// The run's precision choice as its learner wrote it (`precision.json`), if it has yet.
pub fn precision_choice(dir: &Path) -> Option<PrecisionChoice> {
    let bytes = std::fs::read(dir.join("precision.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// One launch of a run (`run.json`'s `launches`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LaunchRecord {
    /// The launch's iceoryx2 prefix (fresh per launch).
    pub prefix: String,
    /// The launcher's pid.
    pub launcher_pid: u32,
    /// Launch time, s since the Unix epoch.
    pub started_unix_s: f64,
    /// The command line.
    pub command: Vec<String>,
    /// Number of actors.
    pub actors: u32,
    /// Whether it resumed from a checkpoint.
    pub resumed: bool,
    /// Hash of the config it ran (differs from the first only by `--set` stop conditions).
    pub config_hash: String,
    /// `git rev-parse HEAD` of the checkout this launch ran from.
    pub git_revision: String,
}

/// The checkout's state at launch.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GitState {
    /// The checkout's top-level directory (`git rev-parse --show-toplevel`), "" if unknown.
    pub checkout: String,
    /// `git rev-parse HEAD`, or "unknown".
    pub revision: String,
    /// Whether `git status --porcelain` lists anything (untracked files included).
    pub dirty: bool,
    /// `git diff HEAD` (tracked files, staged or not), "clean" when empty, "unknown" without git.
    pub diff: String,
    /// Untracked files (`git ls-files --others --exclude-standard`), which the diff leaves out.
    pub untracked: Vec<String>,
    /// Why the rest is unknown (not a git checkout, git missing), if it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Versions of navfleet, rustc and the core dependencies, fixed at build time.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Versions {
    /// The workspace version (`CARGO_PKG_VERSION`).
    pub navfleet: String,
    /// `rustc -V` of the build.
    pub rustc: String,
    /// From the workspace `Cargo.lock` (several versions of one crate are joined by ", ").
    pub iceoryx2: String,
    pub rapier2d: String,
    pub tch: String,
    pub nalgebra: String,
}

/// The libtorch the workspace build links the learner against: the one `LIBTORCH` named when
/// the launcher was built (the launcher itself links no libtorch; one `cargo build` builds both
/// with the same environment, and the learner's rpath points at the same directory).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Libtorch {
    /// `MAJOR.MINOR.PATCH` from its `include/torch/headeronly/version.h`, or "unknown (why)".
    pub version: String,
    /// The `.complete` stamp scripts/bootstrap-libtorch.sh leaves (how it was assembled), or
    /// "none".
    pub bootstrap: String,
    /// Its directory at build time ("" if `LIBTORCH` was unset).
    pub path: String,
}

/// Finds a run directory from a path or a run name (the newest `<runs_root>/<name>-*`).
pub fn find(run: &str, runs_root: &Path) -> Result<PathBuf> {
    let p = PathBuf::from(run);
    if p.join("run.json").exists() {
        return Ok(p);
    }
    let mut best: Option<(std::time::SystemTime, PathBuf)> = None;
    if let Ok(entries) = std::fs::read_dir(runs_root) {
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if (n == run || n.starts_with(&format!("{run}-"))) && e.path().join("run.json").exists()
            {
                let t = e
                    .metadata()
                    .and_then(|m| m.modified())
                    .unwrap_or(std::time::UNIX_EPOCH);
                if best.as_ref().is_none_or(|(bt, _)| t > *bt) {
                    best = Some((t, e.path()));
                }
            }
        }
    }
    best.map(|(_, p)| p).with_context(|| {
        format!(
            "no run directory {run:?} (looked for {run}/run.json and {}/{run}-*/run.json)",
            runs_root.display()
        )
    })
}

/// What a tool outside this crate needs to attach to a run (the Python package's `Run`): the
/// run's iceoryx2 prefix and its resolved config, read from `run.json` and `config.toml`.
pub fn attach_info(dir: &Path) -> Result<(String, RunConfig)> {
    let (rec, cfg) = load(dir)?;
    Ok((rec.prefix, cfg))
}

/// Reads run.json and config.toml of a run directory.
pub fn load(dir: &Path) -> Result<(RunRecord, RunConfig)> {
    let rec: RunRecord = serde_json::from_str(
        &std::fs::read_to_string(dir.join("run.json"))
            .with_context(|| format!("reading {}/run.json", dir.display()))?,
    )
    .with_context(|| format!("parsing {}/run.json", dir.display()))?;
    let text = std::fs::read_to_string(dir.join("config.toml"))
        .with_context(|| format!("reading {}/config.toml", dir.display()))?;
    let cfg = RunConfig::from_toml_str(&text, "config.toml")?;
    Ok((rec, cfg))
}

/// `summary.json` of a finished run as JSON, or None while the run has none (it is still
/// running, or it died before writing one).
pub fn summary(dir: &Path) -> Result<Option<serde_json::Value>> {
    let p = dir.join("summary.json");
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", p.display())),
    };
    let v = serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
    Ok(Some(v))
}
