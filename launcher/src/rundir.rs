//! The run directory: resolved config, run record, iceoryx2 CLI config, logs, and the atomic
//! writes that keep those files whole even if the launcher dies mid-write; its lifecycle (the
//! exclusive lock a launcher holds on it, refusing reuse without `--resume`, and what
//! `--resume` takes from it).
//!
//! Rules (docs/running.md, "Run directories"): a launcher locks `<dir>/.lock` (flock, holding its
//! pid) for the whole run, so a second launcher on the directory is refused naming the holder; a
//! directory that already holds a run (`run.json`) is only reused by `--resume`, which takes the
//! config from `<dir>/config.toml`, lets `--set` change only the stop conditions
//! ([`RESUME_OVERRIDABLE`]), refuses `--config`/`--env`, and needs a `ckpt-*` checkpoint. Commands
//! that only read a run (`stats`, `eval`, `tb`, `plot`) take no lock.

use crate::provenance;
use crate::ConfigArgs;
use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_offline::record::{LaunchRecord, RunRecord};
use navfleet_protocol::leftovers::RunClaim;
use std::fs::{File, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The `--set` keys a resumed run may change: its stop conditions. Any other override that
/// changes the config hash is refused, naming the key.
pub const RESUME_OVERRIDABLE: &[&str] = &[
    "run.max_env_steps",
    "run.max_episodes",
    "run.max_seconds",
    "run.target_success",
    "run.target_episode_len",
];

/// Writes `bytes` to `path` atomically (`navfleet_core::fsutil::write_atomic`).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(navfleet_core::fsutil::write_atomic(path, bytes)?)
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

/// The exclusive lock of a run directory (`<dir>/.lock`, holding the launcher's pid), held by
/// the launcher for the whole run; the kernel releases it when the launcher dies.
#[derive(Debug)]
pub(crate) struct DirLock {
    _file: File,
}

/// Locks `dir` for this launcher, or refuses naming the directory and the holder's pid.
pub(crate) fn lock(dir: &Path) -> Result<DirLock> {
    let path = dir.join(".lock");
    let mut file = File::options()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("opening the run directory lock {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            anyhow::bail!(
                "run directory {} is in use by another launcher (pid {}, which holds {}); wait for it to end or use another --run-dir",
                dir.display(),
                pid.trim(),
                path.display()
            );
        }
        Err(TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
    file.set_len(0)
        .and_then(|()| writeln!(file, "{}", std::process::id()))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(DirLock { _file: file })
}

/// A run directory a launcher opened: its path and record, and the locks held while it runs
/// (the directory's lock and the claim that marks its iceoryx2 prefix alive for `launcher
/// clean`).
#[derive(Debug)]
pub(crate) struct OpenedRun {
    pub(crate) dir: PathBuf,
    pub(crate) record: RunRecord,
    pub(crate) guards: (DirLock, RunClaim),
}

/// What a launch is: its config, where, how many actors, which mode, and whether it resumes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LaunchSpec<'a> {
    pub(crate) cfg: &'a RunConfig,
    pub(crate) runs_root: &'a Path,
    pub(crate) explicit: Option<&'a Path>,
    pub(crate) actors: u32,
    pub(crate) mode: &'a str,
    pub(crate) resume: bool,
}

/// Opens the run directory of a launch: creates it (a new run) or reopens it (`--resume`), locks
/// it, claims a fresh iceoryx2 prefix, and writes config.toml, run.json and config/iceoryx2.toml.
/// A directory that already holds a run is refused without `--resume`, and one that does not is
/// refused with it.
pub(crate) fn open(spec: LaunchSpec<'_>) -> Result<OpenedRun> {
    let dir = match spec.explicit {
        Some(d) => d.to_path_buf(),
        None if spec.resume => anyhow::bail!("--resume needs --run-dir DIR"),
        None => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            spec.runs_root.join(format!(
                "{}-{}-{}",
                spec.cfg.run.name,
                secs,
                std::process::id()
            ))
        }
    };
    if spec.resume {
        check_resumable(&dir)?;
    }
    std::fs::create_dir_all(dir.join("logs"))
        .with_context(|| format!("creating {}", dir.display()))?;
    let dir_lock = lock(&dir)?;
    let previous = if spec.resume {
        // Checked again under the lock: the directory's last launcher may have just ended.
        check_resumable(&dir)?;
        let (rec, _) = navfleet_offline::record::load(&dir)?;
        retire_previous_launch(&dir, &rec.prefix)?;
        Some(rec)
    } else {
        if dir.join("run.json").exists() {
            anyhow::bail!(
                "run directory {} already holds a run ({}); continue it with `--resume --run-dir {}`, or choose a new --run-dir",
                dir.display(),
                dir.join("run.json").display(),
                dir.display()
            );
        }
        None
    };
    std::fs::create_dir_all(dir.join("config"))
        .with_context(|| format!("creating {}/config", dir.display()))?;
    let prefix = run_prefix(&spec.cfg.run.name, &dir);
    let claim = RunClaim::acquire(&prefix)
        .with_context(|| format!("claiming the iceoryx2 prefix of run {}", dir.display()))?;
    let git = provenance::git_state(Path::new("."));
    let launch = LaunchRecord {
        prefix: prefix.clone(),
        launcher_pid: std::process::id(),
        started_unix_s: navfleet_protocol::unix_ns() as f64 / 1e9,
        command: std::env::args().collect(),
        actors: spec.actors,
        resumed: spec.resume,
        config_hash: format!("{:016x}", spec.cfg.config_hash()),
        git_revision: git.revision.clone(),
    };
    let record = match previous {
        Some(mut rec) => {
            if rec.launches.is_empty() {
                // A run.json of an older build: its first launch from the top-level fields.
                rec.launches.push(LaunchRecord {
                    prefix: rec.prefix.clone(),
                    launcher_pid: rec.launcher_pid,
                    started_unix_s: rec.started_unix_s,
                    command: rec.command.clone(),
                    actors: rec.actors,
                    resumed: false,
                    config_hash: rec.config_hash.clone(),
                    git_revision: rec.git_revision.clone(),
                });
            }
            rec.prefix = prefix.clone();
            rec.launcher_pid = launch.launcher_pid;
            rec.started_unix_s = launch.started_unix_s;
            rec.command = launch.command.clone();
            rec.actors = spec.actors;
            rec.config_hash = launch.config_hash.clone();
            rec.launches.push(launch);
            rec
        }
        None => RunRecord {
            name: spec.cfg.run.name.clone(),
            prefix: prefix.clone(),
            seed: spec.cfg.run.seed,
            actors: spec.actors,
            config_hash: launch.config_hash.clone(),
            git_revision: git.revision.clone(),
            git_dirty: git.dirty,
            started_unix_s: launch.started_unix_s,
            launcher_pid: launch.launcher_pid,
            command: launch.command.clone(),
            mode: spec.mode.into(),
            git,
            versions: provenance::versions_of_build(),
            libtorch: provenance::libtorch_of_build(),
            cpu: navfleet_core::cpu::Cpu::detect(),
            launches: vec![launch],
            precision: None,
        },
    };
    write_atomic(&dir.join("config.toml"), spec.cfg.to_toml().as_bytes())?;
    write_atomic(
        &dir.join("run.json"),
        serde_json::to_string_pretty(&record)?.as_bytes(),
    )?;
    write_atomic(
        &dir.join("config").join("iceoryx2.toml"),
        navfleet_protocol::iox2_cli_config_toml(&prefix).as_bytes(),
    )?;
    Ok(OpenedRun {
        dir,
        record,
        guards: (dir_lock, claim),
    })
}

/// Before a resume: refuses while processes of the run's previous launch still run (a learner
/// of a killed launcher may still be writing its final checkpoint), and removes what that
/// launch left in shared memory once they are all gone.
fn retire_previous_launch(dir: &Path, prefix: &str) -> Result<()> {
    use navfleet_protocol::leftovers::{self, Liveness};
    if navfleet_protocol::validate_prefix(prefix).is_err() {
        return Ok(());
    }
    if let Liveness::Alive(why) = leftovers::liveness(prefix) {
        anyhow::bail!(
            "run directory {}: processes of its previous launch (prefix {prefix}) are still running ({why}); wait for them to exit, then resume",
            dir.display()
        );
    }
    let (files, bytes) = leftovers::remove_dead(prefix).with_context(|| {
        format!(
            "removing the files of the previous launch of {}",
            dir.display()
        )
    })?;
    if files > 0 {
        navfleet_core::elog!(
            "launcher: removed {files} iceoryx2 file(s) ({bytes} bytes) the previous launch of {} (prefix {prefix}) left behind",
            dir.display()
        );
    }
    Ok(())
}

/// Copies the learner's precision choice into `run.json` (rewritten atomically), unless it
/// holds that choice already.
pub(crate) fn record_precision(
    dir: &Path,
    choice: &navfleet_offline::record::PrecisionChoice,
) -> Result<()> {
    let path = dir.join("run.json");
    let mut rec: RunRecord = serde_json::from_slice(
        &std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?,
    )
    .with_context(|| format!("parsing {}", path.display()))?;
    if rec.precision.as_ref() == Some(choice) {
        return Ok(());
    }
    rec.precision = Some(choice.clone());
    write_atomic(&path, serde_json::to_string_pretty(&rec)?.as_bytes())
}

/// Whether `dir` can be resumed: it exists, holds a run (`run.json`) and has a checkpoint (a
/// `ckpt-*` directory in `checkpoints/`); the error names the directory otherwise.
pub(crate) fn check_resumable(dir: &Path) -> Result<()> {
    if !dir.is_dir() {
        anyhow::bail!("--resume: run directory {} does not exist", dir.display());
    }
    if !dir.join("run.json").is_file() {
        anyhow::bail!(
            "--resume: {} holds no run (no run.json); start a new run there without --resume",
            dir.display()
        );
    }
    let ckpts = dir.join("checkpoints");
    let has_checkpoint = std::fs::read_dir(&ckpts)
        .map(|entries| {
            entries
                .flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with("ckpt-") && e.path().is_dir())
        })
        .unwrap_or(false);
    if !has_checkpoint {
        anyhow::bail!(
            "--resume: run directory {} has no checkpoint to resume from (no ckpt-* directory in {}); start a new run in a new directory instead",
            dir.display(),
            ckpts.display()
        );
    }
    Ok(())
}

/// The configuration of a resumed run: `<dir>/config.toml`, with `--set` overrides of the stop
/// conditions ([`RESUME_OVERRIDABLE`]) only. `--config` and `--env` are refused, and so is any
/// other `--set` that would change the config hash, naming the key (one that sets a key to its
/// current value changes nothing and passes).
pub fn resume_config(dir: &Path, args: &ConfigArgs) -> Result<RunConfig> {
    check_resumable(dir)?;
    let path = dir.join("config.toml");
    if let Some(f) = args.configs.first().or(args.envs.first()) {
        anyhow::bail!(
            "--resume takes the configuration from {}; {} would replace it (with --resume only --set of the stop conditions {} is allowed)",
            path.display(),
            f.display(),
            RESUME_OVERRIDABLE.join(", ")
        );
    }
    let mut cfg =
        RunConfig::load(&path).with_context(|| format!("--resume: {}", path.display()))?;
    for a in &args.sets {
        let mut next = cfg.clone();
        next.apply_overrides(std::slice::from_ref(a))?;
        let key = a.split_once('=').map_or(a.as_str(), |(k, _)| k.trim());
        if next.config_hash() != cfg.config_hash() && !RESUME_OVERRIDABLE.contains(&key) {
            anyhow::bail!(
                "--set {a}: {key} cannot change when resuming {} (the run keeps the configuration in {}); only the stop conditions {} can",
                dir.display(),
                path.display(),
                RESUME_OVERRIDABLE.join(", ")
            );
        }
        cfg = next;
    }
    cfg.validate()?;
    Ok(cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A resumable run directory (run.json, config.toml, one checkpoint directory) in a fresh
    /// temp dir.
    fn resumable(tag: &str) -> (navfleet_tests::TempDir, PathBuf, RunConfig) {
        let tmp = navfleet_tests::TempDir::new(tag);
        let dir = tmp.path().join("run");
        std::fs::create_dir_all(dir.join("checkpoints/ckpt-000000000001-000000000000100")).unwrap();
        std::fs::write(dir.join("run.json"), "{}").unwrap();
        let cfg = RunConfig::embedded_default().unwrap();
        std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
        (tmp, dir, cfg)
    }

    fn sets(v: &[&str]) -> ConfigArgs {
        ConfigArgs {
            sets: v.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn resume_takes_the_stored_config_and_lets_only_stop_conditions_change() {
        let (_tmp, dir, stored) = resumable("resume-cfg");
        let same = resume_config(&dir, &sets(&[])).unwrap();
        assert_eq!(same.config_hash(), stored.config_hash());
        // Repeating a stored value changes nothing and passes.
        let lr = format!("learner.dqn.lr={}", stored.learner.dqn.lr);
        let repeated = resume_config(&dir, &sets(&[&lr])).unwrap();
        assert_eq!(repeated.config_hash(), stored.config_hash());
        let longer = resume_config(&dir, &sets(&["run.max_seconds=900"])).unwrap();
        assert_eq!(longer.run.max_seconds, 900.0);
        assert_eq!(longer.learner, stored.learner);
        for key in RESUME_OVERRIDABLE {
            let value = if key.ends_with("success") { "0.5" } else { "7" };
            resume_config(&dir, &sets(&[&format!("{key}={value}")]))
                .unwrap_or_else(|e| panic!("{key}: {e:#}"));
        }
        let e = format!(
            "{:#}",
            resume_config(&dir, &sets(&["run.max_seconds=900", "learner.dqn.lr=0.5"])).unwrap_err()
        );
        assert!(
            e.contains("learner.dqn.lr cannot change when resuming"),
            "{e}"
        );
        let e = format!(
            "{:#}",
            resume_config(&dir, &sets(&["run.seed=99"])).unwrap_err()
        );
        assert!(e.contains("run.seed cannot change"), "{e}");
        let with_file = ConfigArgs {
            envs: vec![PathBuf::from("configs/lidar/A3.toml")],
            ..Default::default()
        };
        let e = format!("{:#}", resume_config(&dir, &with_file).unwrap_err());
        assert!(e.contains("configs/lidar/A3.toml would replace it"), "{e}");
    }

    #[test]
    fn a_directory_is_locked_once_and_the_refusal_names_it_and_the_holder() {
        let tmp = navfleet_tests::TempDir::new("dirlock");
        let held = lock(tmp.path()).unwrap();
        let e = format!("{:#}", lock(tmp.path()).unwrap_err());
        assert!(
            e.contains(&tmp.path().display().to_string())
                && e.contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        drop(held);
        // flock(2) belongs to the open file: a child that another test of this process forks
        // while `held` is open keeps a copy of the descriptor until it execs (close-on-exec),
        // and with it the lock, for a moment after the drop. So the relock may have to wait for
        // that exec (CI saw it once); it must succeed then.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            match lock(tmp.path()) {
                Ok(_) => break,
                Err(_) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(e) => panic!("the released directory could not be locked again: {e:#}"),
            }
        }
    }
}
