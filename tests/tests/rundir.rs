//! Run directories and leftovers, with the real binaries: a run
//! directory is locked by its launcher and never silently reused, `--resume` takes the config from
//! the run directory and needs a checkpoint, `launcher clean` removes the shared-memory files of
//! dead runs only, `launcher` warns about them at start, and every node lives under the per-user
//! iceoryx2 root (mode 0700).

use navfleet_protocol::leftovers;
use navfleet_tests::fixtures::{fails, launcher, ok, FAST_TRAIN as FAST};
use navfleet_tests::runs::{lines, prefix, wait_for};
use navfleet_tests::{read_json, KillOnDrop, TempDir, Watchdog};
use std::collections::BTreeMap;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A deadline for single launcher commands that start no run.
const QUICK: Duration = Duration::from_secs(60);

/// Starts `launcher train --actors 1` on `run_dir` with [`FAST`] and `extra`, watched by `wd`.
fn train(wd: &Watchdog, run_dir: &Path, extra: &[&str]) -> KillOnDrop {
    let mut args = vec!["--actors", "1"];
    args.extend_from_slice(extra);
    navfleet_tests::runs::train(wd, run_dir, FAST, &args)
}

/// Waits until the run in `run` is training and counting (its prefix is in run.json).
fn wait_live(run: &Path) -> String {
    wait_for("the run counting", Duration::from_secs(120), || {
        lines(&run.join("throughput.jsonl")) >= 2
    });
    prefix(run)
}

/// Files in /dev/shm whose name starts with `prefix`.
fn shm_files(prefix: &str) -> Vec<PathBuf> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.path())
        .collect()
}

/// Pids of the processes whose command line (NUL-separated) contains `needle`.
fn pids_with(needle: &str) -> Vec<i32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let pid = e.file_name().to_string_lossy().parse::<i32>().ok()?;
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            String::from_utf8_lossy(&cmd)
                .contains(needle)
                .then_some(pid)
        })
        .collect()
}

/// Every file under `dir` (relative path -> contents), except the launcher's `.lock`.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(base: &Path, dir: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(base, &p, out);
            } else if e.file_name() != ".lock" {
                out.insert(
                    p.strip_prefix(base).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(dir, dir, &mut m);
    m
}

/// A finished-looking run directory without a checkpoint: run.json, config.toml, a log line.
fn old_run(dir: &Path) {
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    let cfg = navfleet_core::config::RunConfig::embedded_default().unwrap();
    std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
    std::fs::write(
        dir.join("run.json"),
        r#"{"name":"navfleet","prefix":"nf_navfleet_00000000_"}"#,
    )
    .unwrap();
    std::fs::write(dir.join("metrics.jsonl"), "{\"update\":1}\n").unwrap();
    std::fs::write(dir.join("logs/learner.err"), "old log\n").unwrap();
}

#[test]
fn a_reused_run_dir_without_resume_is_refused_and_its_files_are_untouched() {
    let tmp = TempDir::new("reuse");
    let run = tmp.path().join("run");
    old_run(&run);
    let before = snapshot(&run);
    let run_s = run.to_str().unwrap();
    let e = fails(&launcher(
        tmp.path(),
        &["train", "--run-dir", run_s, "--actors", "1"],
        QUICK,
    ));
    assert!(
        e.contains(&format!("run directory {run_s} already holds a run")) && e.contains("--resume"),
        "{e}"
    );
    assert_eq!(snapshot(&run), before, "the old run's files changed");
}

#[test]
fn resume_is_refused_without_a_run_or_a_checkpoint_naming_the_directory() {
    let tmp = TempDir::new("noresume");
    let missing = tmp.path().join("missing");
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let no_ckpt = tmp.path().join("nockpt");
    old_run(&no_ckpt);
    std::fs::create_dir_all(no_ckpt.join("checkpoints/.tmp-ckpt-000000000001-000000000000001-7"))
        .unwrap();
    let before = snapshot(&no_ckpt);
    for (dir, want) in [
        (&missing, "does not exist"),
        (&empty, "holds no run (no run.json)"),
        (&no_ckpt, "has no checkpoint to resume from"),
    ] {
        let d = dir.to_str().unwrap();
        let out = launcher(
            tmp.path(),
            &["train", "--resume", "--run-dir", d, "--actors", "1"],
            QUICK,
        );
        assert_eq!(out.status.code(), Some(2), "{d}");
        let e = fails(&out);
        assert!(e.contains(d) && e.contains(want), "{d}: {e}");
    }
    assert_eq!(snapshot(&no_ckpt), before);
    assert!(!missing.exists());
    // --resume needs --run-dir.
    let e = fails(&launcher(tmp.path(), &["train", "--resume"], QUICK));
    assert!(e.contains("--run-dir"), "{e}");
}

#[test]
fn resume_takes_the_config_from_the_run_dir_and_only_stop_conditions_may_change() {
    let wd = Watchdog::new("resume_config", Duration::from_secs(600));
    let tmp = TempDir::new("resume");
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    let stop = ["--set", "run.max_env_steps=3000"];
    let first = train(&wd, &run, &stop).wait_output(Duration::from_secs(300));
    ok(&first);
    let config_before = std::fs::read_to_string(run.join("config.toml")).unwrap();
    let rec = read_json(&run.join("run.json"));
    let hash = rec["config_hash"].as_str().unwrap().to_string();
    assert_eq!(rec["launches"].as_array().unwrap().len(), 1, "{rec:#}");
    // The learner's precision choice is in the run directory and copied into run.json.
    let precision_before = std::fs::read(run.join("precision.json")).unwrap();
    let choice = read_json(&run.join("precision.json"));
    assert_eq!(rec["precision"], choice, "{rec:#}");
    assert_eq!(choice["requested"], "auto");
    assert!(
        choice["chosen"] == "fp32" || choice["chosen"] == "bf16_mixed",
        "{choice:#}"
    );
    assert!(!choice["reason"].as_str().unwrap().is_empty());

    // Refused, naming the key or the file, and nothing is started or written.
    let e = fails(&launcher(
        tmp.path(),
        &[
            "train",
            "--resume",
            "--run-dir",
            run_s,
            "--set",
            "learner.dqn.lr=0.5",
        ],
        QUICK,
    ));
    assert!(
        e.contains("learner.dqn.lr cannot change when resuming") && e.contains(run_s),
        "{e}"
    );
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, "[run]\nseed = 9\n").unwrap();
    let e = fails(&launcher(
        tmp.path(),
        &[
            "train",
            "--resume",
            "--run-dir",
            run_s,
            "--config",
            other.to_str().unwrap(),
        ],
        QUICK,
    ));
    assert!(
        e.contains("--resume takes the configuration from") && e.contains("other.toml"),
        "{e}"
    );
    assert_eq!(
        std::fs::read_to_string(run.join("config.toml")).unwrap(),
        config_before
    );

    // Resumed with the same flags (they repeat the stored values, so nothing changes): the
    // config, and so its hash, are the first launch's; the learner resumed from a checkpoint.
    let mut args = vec!["--resume"];
    args.extend(stop);
    let second = train(&wd, &run, &args).wait_output(Duration::from_secs(300));
    let out = ok(&second);
    assert!(out.contains("TRAIN run_dir="), "{out}");
    assert_eq!(
        std::fs::read_to_string(run.join("config.toml")).unwrap(),
        config_before
    );
    let rec = read_json(&run.join("run.json"));
    let launches = rec["launches"].as_array().unwrap();
    assert_eq!(launches.len(), 2, "{rec:#}");
    assert_eq!(launches[1]["resumed"], true);
    assert_eq!(launches[1]["config_hash"].as_str(), Some(hash.as_str()));
    assert_eq!(rec["config_hash"].as_str(), Some(hash.as_str()));
    assert_ne!(
        launches[0]["prefix"], launches[1]["prefix"],
        "a fresh prefix per launch"
    );
    assert_eq!(rec["prefix"], launches[1]["prefix"]);
    let learner_err = std::fs::read_to_string(run.join("logs/learner.err")).unwrap();
    assert!(
        learner_err.contains("learner: resuming from"),
        "{learner_err}"
    );
    // The resumed learner kept the run's precision rather than measuring again.
    assert!(
        learner_err.contains("kept from this run's first learner"),
        "{learner_err}"
    );
    assert_eq!(
        std::fs::read(run.join("precision.json")).unwrap(),
        precision_before
    );

    // A stop condition may change: the config changes in that key alone.
    let third = train(&wd, &run, &["--resume", "--set", "run.max_env_steps=4000"])
        .wait_output(Duration::from_secs(300));
    ok(&third);
    let config_after = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert_eq!(
        config_after.replace("max_env_steps = 4000", "max_env_steps = 3000"),
        config_before
    );
    let rec = read_json(&run.join("run.json"));
    assert_eq!(rec["launches"].as_array().unwrap().len(), 3);
    assert_ne!(rec["config_hash"].as_str(), Some(hash.as_str()));
}

#[test]
fn a_second_launcher_on_a_live_run_dir_is_refused_naming_the_dir_and_the_holder() {
    let wd = Watchdog::new("second_launcher", Duration::from_secs(600));
    let tmp = TempDir::new("locked");
    let run = tmp.path().join("run");
    let run_s = run.to_str().unwrap();
    // No checkpoint comes due during the test, so `--resume` has none to resume from.
    let first = train(
        &wd,
        &run,
        &[
            "--set",
            "run.max_seconds=600",
            "--set",
            "learner.checkpoint.interval_secs=100000",
        ],
    );
    let announced = wait_live(&run);
    for extra in [&[][..], &["--resume"][..]] {
        let mut args = vec!["train", "--actors", "1", "--run-dir", run_s];
        args.extend(extra.iter().copied());
        let e = fails(&launcher(tmp.path(), &args, QUICK));
        // With --resume the run has no checkpoint yet, which is refused first.
        let want = if extra.is_empty() {
            format!(
                "run directory {run_s} is in use by another launcher (pid {}",
                first.pid()
            )
        } else {
            format!("run directory {run_s} has no checkpoint")
        };
        assert!(e.contains(&want), "{extra:?}: {e}");
    }
    assert_eq!(prefix(&run), announced, "run.json was rewritten");
    // Reading a live run takes no lock.
    let stats = ok(&launcher(
        tmp.path(),
        &["stats", run_s, "--once"],
        Duration::from_secs(120),
    ));
    assert!(stats.contains("env_steps/s="), "{stats}");
    first.signal(libc::SIGINT);
    let out = first.wait_output(Duration::from_secs(200));
    ok(&out);
    // The lock is gone with its launcher: the next refusal is about reuse, not the lock.
    let e = fails(&launcher(
        tmp.path(),
        &["train", "--actors", "1", "--run-dir", run_s],
        QUICK,
    ));
    assert!(e.contains("already holds a run"), "{e}");
}

#[test]
fn clean_removes_a_dead_runs_files_and_leaves_a_live_run_alone() {
    let wd = Watchdog::new("clean", Duration::from_secs(900));
    let tmp = TempDir::new("clean");
    let dead_run = tmp.path().join("dead");
    let live_run = tmp.path().join("live");

    // A dead run: the launcher and its children SIGKILLed mid-run (the launcher stopped first,
    // so it cannot clean up after its children).
    let doomed = train(&wd, &dead_run, &["--set", "run.max_seconds=600"]);
    let dead = wait_live(&dead_run);
    doomed.signal(libc::SIGSTOP);
    let children = pids_with(&dead);
    assert!(
        children.len() >= 2,
        "learner and actor of {dead}: {children:?}"
    );
    for pid in children {
        // SAFETY: kill(2) on the children of this test's launcher.
        unsafe {
            libc::kill(pid, libc::SIGKILL);
        }
    }
    doomed.signal(libc::SIGKILL);
    drop(doomed.wait_output(Duration::from_secs(60)));
    wait_for(
        "the dead run's nodes dead",
        Duration::from_secs(120),
        || leftovers::liveness(&dead).is_dead(),
    );
    let left = shm_files(&dead);
    assert!(!left.is_empty(), "SIGKILL left no files of {dead}");

    // A live run: it warns about the dead one at start.
    let live = train(&wd, &live_run, &["--set", "run.max_seconds=600"]);
    let live_prefix = wait_live(&live_run);
    let live_files = navfleet_protocol::leftover_files(&live_prefix);
    assert!(!live_files.is_empty());

    let listed = ok(&launcher(tmp.path(), &["clean", "--dry-run"], QUICK));
    let line = |p: &str| {
        listed
            .lines()
            .find(|l| l.contains(p))
            .unwrap_or_else(|| panic!("{p} not listed:\n{listed}"))
            .to_string()
    };
    let d = line(&dead);
    assert!(
        d.starts_with(&format!("dead {dead} files="))
            && d.contains(" would remove: no live iceoryx2 node")
            && d.contains("no longer holds the run's claim"),
        "{d}"
    );
    let l = line(&live_prefix);
    assert!(
        l.starts_with(&format!("alive {live_prefix} ")) && l.contains(" kept: "),
        "{l}"
    );
    assert_eq!(shm_files(&dead), left, "--dry-run removed files");

    let cleaned = ok(&launcher(tmp.path(), &["clean"], QUICK));
    assert!(
        cleaned
            .lines()
            .any(|l| l.starts_with(&format!("dead {dead} ")) && l.contains(" removed: ")),
        "{cleaned}"
    );
    assert!(shm_files(&dead).is_empty(), "{:?}", shm_files(&dead));
    assert!(leftovers::run_files(&dead).is_empty());
    for f in &live_files {
        assert!(f.exists(), "clean removed {} of the live run", f.display());
    }
    let mut live = live;
    assert!(live.try_status().is_none(), "the live launcher ended");

    live.signal(libc::SIGINT);
    let out = live.wait_output(Duration::from_secs(200));
    ok(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.lines().any(|l| l.starts_with("launcher: warning: ")
            && l.contains(&dead)
            && l.contains("`launcher clean`")),
        "{stderr}"
    );
    assert!(read_json(&live_run.join("summary.json"))["failed"] == false);
    assert!(navfleet_protocol::leftover_files(&live_prefix).is_empty());
}

#[test]
fn every_node_lives_under_the_owner_only_per_user_root() {
    let wd = Watchdog::new("root", Duration::from_secs(600));
    let tmp = TempDir::new("root");
    let run = tmp.path().join("run");
    let child = train(&wd, &run, &["--set", "run.max_seconds=600"]);
    let prefix = wait_live(&run);
    let root = navfleet_protocol::root::iox_root();
    let meta = std::fs::symlink_metadata(&root).unwrap();
    assert!(meta.is_dir());
    // SAFETY: geteuid(2) has no preconditions.
    assert_eq!(meta.uid(), unsafe { libc::geteuid() });
    assert_eq!(meta.mode() & 0o7777, 0o700, "{}", root.display());
    // The run's node and service files are under it, none under the shared /tmp/iceoryx2.
    let files = navfleet_protocol::leftover_files(&prefix);
    assert!(files.iter().any(|f| f.starts_with(&root)), "{files:?}");
    assert!(
        !files.iter().any(|f| f.starts_with("/tmp/iceoryx2/")),
        "{files:?}"
    );
    // The iox2 CLI config of the run names the same root.
    let cli = std::fs::read_to_string(run.join("config/iceoryx2.toml")).unwrap();
    assert!(
        cli.contains(&format!("root-path = \"{}/\"", root.display())),
        "{cli}"
    );
    child.signal(libc::SIGINT);
    ok(&child.wait_output(Duration::from_secs(200)));
    assert!(navfleet_protocol::leftover_files(&prefix).is_empty());
}

/// Runs `script` (with `$1` = `path`) under `sh` as the unprivileged user nobody, and says
/// whether it succeeded.
fn as_nobody(script: &str, path: &Path) -> bool {
    std::process::Command::new("setpriv")
        .args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "--",
            "sh",
            "-c",
        ])
        .arg(script)
        .arg("sh")
        .arg(path)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("running setpriv")
        .success()
}

#[test]
fn another_user_can_neither_read_write_nor_remove_a_runs_files_nor_reach_its_services() {
    // SAFETY: geteuid(2) has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        // Switching to another user needs root; CI and this project's machines run as root.
        panic!("this test switches to the user nobody with setpriv and must run as root");
    }
    let wd = Watchdog::new("other_users", Duration::from_secs(600));
    let tmp = TempDir::new("other-users");
    let run = tmp.path().join("run");
    let child = train(&wd, &run, &["--set", "run.max_seconds=600"]);
    let prefix = wait_live(&run);
    let files = leftovers::run_files(&prefix);
    let shm: Vec<&PathBuf> = files.iter().filter(|f| f.starts_with("/dev/shm")).collect();
    assert!(shm.len() >= 10, "{files:?}");
    // iceoryx2 creates the run's global_mgmt segment world-writable; navfleet restricts it
    // when its nodes are created: every file of the run is its owner's alone.
    assert!(
        shm.iter()
            .any(|f| f.to_string_lossy().ends_with(".global_mgmt")),
        "{files:?}"
    );
    for f in &shm {
        let mode = std::fs::symlink_metadata(f).unwrap().mode() & 0o777;
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    // The files under the iceoryx2 root are kept from others by the root itself (0700).
    let root = navfleet_protocol::root::iox_root();
    assert_eq!(std::fs::metadata(&root).unwrap().mode() & 0o777, 0o700);
    assert!(files.iter().any(|f| f.starts_with(&root)), "{files:?}");
    // The harness's control: a 0666 file of ours in /dev/shm (as global_mgmt was) nobody can
    // read and write; removing it is refused by /dev/shm's sticky bit alone, as for every file
    // of the run there.
    let control = PathBuf::from(format!(
        "/dev/shm/navfleet-test-{}-control",
        std::process::id()
    ));
    std::fs::write(&control, "x").unwrap();
    std::fs::set_permissions(&control, std::fs::Permissions::from_mode(0o666)).unwrap();
    let (read, wrote) = (
        as_nobody("cat \"$1\"", &control),
        as_nobody("printf y >> \"$1\"", &control),
    );
    let removed = as_nobody("rm -f \"$1\" && test ! -e \"$1\"", &control);
    let _ = std::fs::remove_file(&control);
    assert!(
        read && wrote,
        "the harness cannot act as nobody (read {read}, wrote {wrote})"
    );
    assert!(!removed, "/dev/shm lets another user remove our files");
    for f in &files {
        assert!(!as_nobody("cat \"$1\"", f), "nobody read {}", f.display());
        assert!(
            !as_nobody("printf y >> \"$1\"", f),
            "nobody wrote {}",
            f.display()
        );
        assert!(
            !as_nobody("rm -f \"$1\" && test ! -e \"$1\"", f),
            "nobody removed {}",
            f.display()
        );
        assert!(f.exists(), "{} is gone", f.display());
    }
    // Opening a service means reading its static config under the per-user root and mapping
    // its segments in /dev/shm: nobody can list the root, and the segments are refused above.
    assert!(
        !as_nobody("ls \"$1\"", &root),
        "nobody listed {}",
        root.display()
    );
    // Nothing of that disturbed the run: it goes on and ends cleanly, leaving nothing.
    assert!(lines(&run.join("throughput.jsonl")) >= 2);
    child.signal(libc::SIGINT);
    ok(&child.wait_output(Duration::from_secs(200)));
    assert!(navfleet_protocol::leftover_files(&prefix).is_empty());
}
