//! The run directory: resolved config, run record, iceoryx2 CLI config, logs, and the atomic
//! writes that keep those files whole even if the launcher dies mid-write.

use crate::provenance::{Cpu, GitState, Libtorch, Versions};
use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// `run.json`: what another terminal needs to attach, and what reproduces the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct RunRecord {
    /// Run name (from the config).
    pub(crate) name: String,
    /// iceoryx2 prefix of every resource of the run.
    pub(crate) prefix: String,
    /// Root seed.
    pub(crate) seed: u64,
    /// Number of actors.
    pub(crate) actors: u32,
    /// Hash of the resolved config.
    pub(crate) config_hash: String,
    /// `git rev-parse HEAD` of the checkout the launcher ran from (or "unknown").
    pub(crate) git_revision: String,
    /// Whether the work tree had uncommitted changes.
    pub(crate) git_dirty: bool,
    /// Launch time, s since the Unix epoch.
    pub(crate) started_unix_s: f64,
    /// The launcher's pid.
    pub(crate) launcher_pid: u32,
    /// The command line.
    pub(crate) command: Vec<String>,
    /// Mode: "train" or "bench".
    pub(crate) mode: String,
    /// The checkout's revision, dirty flag and `git diff HEAD` (or why unknown). Absent from
    /// the run.json of older runs, hence the defaults.
    #[serde(default)]
    pub(crate) git: GitState,
    /// navfleet, rustc and core crate versions of the build.
    #[serde(default)]
    pub(crate) versions: Versions,
    /// The libtorch the build links the learner against.
    #[serde(default)]
    pub(crate) libtorch: Libtorch,
    /// The machine's CPU.
    #[serde(default)]
    pub(crate) cpu: Cpu,
}

/// Writes `bytes` to `path` atomically: temp file in the same directory, fsync, rename, fsync of
/// the directory. Readers see the old file or the new one, never a torn one.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
    let written = (|| {
        let mut f =
            std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("syncing {}", tmp.display()))?;
        std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
    })();
    if written.is_err() {
        // A full disk must not also leave a half-written temporary file behind.
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The iceoryx2 prefix of a run: short, unique per launch, valid as a file-name prefix.
fn run_prefix(name: &str, dir: &Path) -> String {
    let h = navfleet_core::seed::fnv1a64(
        format!(
            "{}:{}:{}",
            dir.display(),
            std::process::id(),
            navfleet_protocol::unix_ns()
        )
        .as_bytes(),
    );
    let short: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(8)
        .collect();
    format!("nf_{short}_{:08x}_", h as u32)
}

/// Creates the run directory and writes config.toml, run.json and config/iceoryx2.toml.
pub(crate) fn create(
    cfg: &RunConfig,
    runs_root: &Path,
    explicit: Option<&Path>,
    actors: u32,
    mode: &str,
) -> Result<(PathBuf, RunRecord)> {
    let dir = match explicit {
        Some(d) => d.to_path_buf(),
        None => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            runs_root.join(format!("{}-{}-{}", cfg.run.name, secs, std::process::id()))
        }
    };
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    std::fs::create_dir_all(dir.join("config"))
        .with_context(|| format!("creating {}/config", dir.display()))?;
    let prefix = run_prefix(&cfg.run.name, &dir);
    let git = GitState::capture(Path::new("."));
    let record = RunRecord {
        name: cfg.run.name.clone(),
        prefix: prefix.clone(),
        seed: cfg.run.seed,
        actors,
        config_hash: format!("{:016x}", cfg.config_hash()),
        git_revision: git.revision.clone(),
        git_dirty: git.dirty,
        started_unix_s: navfleet_protocol::unix_ns() as f64 / 1e9,
        launcher_pid: std::process::id(),
        command: std::env::args().collect(),
        mode: mode.into(),
        git,
        versions: Versions::of_build(),
        libtorch: Libtorch::of_build(),
        cpu: Cpu::capture(),
    };
    write_atomic(&dir.join("config.toml"), cfg.to_toml().as_bytes())?;
    write_atomic(
        &dir.join("run.json"),
        serde_json::to_string_pretty(&record)?.as_bytes(),
    )?;
    write_atomic(
        &dir.join("config").join("iceoryx2.toml"),
        navfleet_protocol::iox2_cli_config_toml(&prefix).as_bytes(),
    )?;
    Ok((dir, record))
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

/// Reads run.json and config.toml of a run directory.
pub(crate) fn load(dir: &Path) -> Result<(RunRecord, RunConfig)> {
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
