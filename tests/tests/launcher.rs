//! End-to-end tests of `launcher`: real learner and actor processes, a temp run directory per
//! test (so a unique iceoryx2 prefix per run), and deadline waits plus a watchdog so a hang fails.

use navfleet_tests::fixtures::FAST_TRAIN as FAST;
use navfleet_tests::runs::{
    actor_pid, checkpoints, lines, pids_matching, prefix, sum, wait_for, ActorCounts,
};
use navfleet_tests::{assert_success, read_json, workspace_bin, KillOnDrop, TempDir, Watchdog};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Starts `launcher train` on `run_dir` with [`FAST`] and `extra`, watched by `wd`.
fn train(wd: &Watchdog, run_dir: &Path, extra: &[&str]) -> KillOnDrop {
    navfleet_tests::runs::train(wd, run_dir, FAST, extra)
}

/// Every transition the actors produced was received by the learner or counted as dropped.
fn assert_accounting(run: &Path) -> serde_json::Value {
    let s = read_json(&run.join("summary.json"));
    let actors = &s["actor_summaries"];
    let produced = sum(actors, "produced");
    let dropped = sum(actors, "dropped");
    let unacked = sum(actors, "unacknowledged");
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    assert_eq!(sum(actors, "env_steps"), produced);
    assert_eq!(
        produced,
        received + dropped,
        "produced != received + dropped: {s:#}"
    );
    assert_eq!(unacked, 0.0, "{s:#}");
    s
}

#[test]
fn a_short_run_completes_with_a_checkpoint_finite_metrics_and_both_actors() {
    let wd = Watchdog::new("short_run", Duration::from_secs(240));
    let dir = TempDir::new("short");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &["--actors", "2", "--set", "run.max_env_steps=4000"],
    );
    assert_success(&child.wait_output(Duration::from_secs(200)), "launcher");
    assert!(!checkpoints(&run).is_empty(), "no checkpoint written");
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let mut with_loss = 0;
    for l in metrics.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        if let Some(loss) = v["loss"].as_f64() {
            assert!(loss.is_finite(), "non-finite loss in {l}");
            with_loss += 1;
        }
        assert!(v["env_steps"].as_f64().unwrap().is_finite());
    }
    assert!(with_loss > 0, "no metrics line with a loss:\n{metrics}");
    let s = assert_accounting(&run);
    let ids: Vec<f64> = s["actor_summaries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["actor_id"].as_f64().unwrap())
        .collect();
    for id in [0.0, 1.0] {
        let steps: f64 = s["actor_summaries"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["actor_id"].as_f64() == Some(id))
            .map(|a| a["env_steps"].as_f64().unwrap())
            .sum();
        assert!(steps > 0.0, "actor {id} contributed nothing ({ids:?})");
    }
    assert!(navfleet_protocol::leftover_files(&prefix(&run)).is_empty());
    assert_reproducibility_record(&run);
}

/// run.json records the git state, the core versions, libtorch and the CPU (docs/metrics.md).
fn assert_reproducibility_record(run: &Path) {
    let r = read_json(&run.join("run.json"));
    let git = &r["git"];
    // The test runs inside the repository's checkout (cargo's cwd is the package directory).
    let rev = git["revision"].as_str().unwrap();
    assert!(
        rev.len() == 40 && rev.chars().all(|c| c.is_ascii_hexdigit()),
        "{r:#}"
    );
    assert_eq!(r["git_revision"].as_str(), Some(rev), "old field kept");
    let dirty = git["dirty"].as_bool().unwrap();
    assert_eq!(r["git_dirty"].as_bool(), Some(dirty));
    let diff = git["diff"].as_str().unwrap();
    if dirty {
        assert!(
            diff.starts_with("diff --git") || !git["untracked"].as_array().unwrap().is_empty(),
            "dirty, yet neither a diff nor an untracked file: {git:#}"
        );
    } else {
        assert_eq!(diff, "clean");
    }
    let v = &r["versions"];
    assert_eq!(v["navfleet"].as_str(), Some(env!("CARGO_PKG_VERSION")));
    assert!(
        v["rustc"].as_str().unwrap().starts_with("rustc 1."),
        "{v:#}"
    );
    for (name, want) in [
        ("iceoryx2", "0.10.0"),
        ("rapier2d", "0.36.1"),
        ("tch", "0.27.0"),
    ] {
        assert_eq!(v[name].as_str(), Some(want), "{name}: {v:#}");
    }
    assert!(v["nalgebra"].as_str().unwrap().starts_with("0."), "{v:#}");
    // scripts/bootstrap-libtorch.sh assembles the libtorch tch 0.27 needs.
    assert_eq!(r["libtorch"]["version"].as_str(), Some("2.15.0"), "{r:#}");
    let cpu = &r["cpu"];
    assert!(!cpu["model"].as_str().unwrap().is_empty(), "{cpu:#}");
    assert!(cpu["logical_cores"].as_u64().unwrap() >= 1, "{cpu:#}");
    // The compute features are the machine's own: each recorded one is among /proc/cpuinfo's
    // flags, and AVX2 (which every machine of this project has or lacks visibly) is recorded
    // exactly when the flags have it.
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap();
    let flags: Vec<&str> = info
        .lines()
        .find_map(|l| l.split_once(':').filter(|(k, _)| k.trim() == "flags"))
        .map(|(_, v)| v.split_whitespace().collect())
        .unwrap_or_default();
    let features: Vec<&str> = cpu["features"]
        .as_array()
        .unwrap_or_else(|| panic!("no cpu.features: {cpu:#}"))
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    for f in &features {
        assert!(
            flags.contains(f),
            "{f} recorded but not in /proc/cpuinfo's flags"
        );
    }
    assert_eq!(
        features.contains(&"avx2"),
        flags.contains(&"avx2"),
        "{cpu:#}"
    );
}

#[test]
fn max_episodes_stops_the_run_and_every_finished_episode_is_logged() {
    let wd = Watchdog::new("max_episodes", Duration::from_secs(240));
    let dir = TempDir::new("episodes");
    let run = dir.path().join("run");
    // In the random_000 world episodes end on reach or collision, so a random policy finishes
    // them fast.
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worlds/random_000.toml");
    let child = train(
        &wd,
        &run,
        &[
            "--actors",
            "2",
            "--env",
            world.to_str().unwrap(),
            "--set",
            "run.max_episodes=40",
            "--set",
            "run.max_seconds=150",
        ],
    );
    assert_success(&child.wait_output(Duration::from_secs(200)), "launcher");
    let s = assert_accounting(&run);
    assert_eq!(
        s["reason"].as_str(),
        Some("run.max_episodes = 40 reached"),
        "{s:#}"
    );
    let blocks = navfleet_core::episode_log::read_episode_log(&run.join("episodes.jsonl")).unwrap();
    // Numbered 1, 2, ... one episode per line (the first 1000 are logged exactly).
    for (i, b) in blocks.iter().enumerate() {
        assert_eq!((b.episode, b.count), (i as u64 + 1, 1), "line {i}: {b:?}");
        assert!(b.return_mean.is_finite() && b.len_mean >= 1.0, "{b:?}");
    }
    // Every episode an actor finished reached the learner's log, and no more.
    let actor_episodes = sum(&s["actor_summaries"], "episodes") as usize;
    assert!(actor_episodes >= 40, "{s:#}");
    assert_eq!(blocks.len(), actor_episodes, "{s:#}");
    let steps_in_episodes: f64 = blocks.iter().map(|b| b.len_mean).sum();
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    assert!(
        steps_in_episodes <= received,
        "{steps_in_episodes} > {received}"
    );
}

#[test]
fn a_sigkilled_actor_is_restarted_and_the_run_completes() {
    let wd = Watchdog::new("sigkill_actor", Duration::from_secs(240));
    let dir = TempDir::new("kill");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &[
            "--actors",
            "2",
            // A time budget, not an env-step one: the run must outlive the kill and the
            // restart however fast this machine trains.
            "--set",
            "run.max_seconds=15",
        ],
    );
    // Wait until actor 0 is running and training has started, then kill it.
    let mut pid = None;
    wait_for(
        "actor 0 running and counters flowing",
        Duration::from_secs(90),
        || {
            pid = actor_pid(&run, 0);
            pid.is_some() && lines(&run.join("throughput.jsonl")) >= 1
        },
    );
    // SAFETY: kill(2) on the actor process this test's launcher started.
    unsafe {
        libc::kill(pid.unwrap(), libc::SIGKILL);
    }
    let out = child.wait_output(Duration::from_secs(200));
    assert_success(&out, "launcher");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("actor 0 exited with signal 9; restarting"),
        "{stderr}"
    );
    let s = read_json(&run.join("summary.json"));
    assert!(s["actor_restarts"][0].as_u64().unwrap() >= 1, "{s:#}");
    // The restarted incarnation finished cleanly and contributed.
    let restarted = s["actor_summaries"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|a| a["actor_id"].as_f64() == Some(0.0))
        .count();
    assert!(restarted >= 1, "{s:#}");
    assert!(!checkpoints(&run).is_empty());
    assert!(navfleet_protocol::leftover_files(&prefix(&run)).is_empty());
}

#[test]
fn sigint_stops_everything_in_order_with_a_final_checkpoint_and_no_leftovers() {
    let wd = Watchdog::new("sigint", Duration::from_secs(240));
    let dir = TempDir::new("sigint");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &[
            "--actors",
            "2",
            "--set",
            "run.max_seconds=150",
            // Neither a periodic nor a new-best checkpoint: the only one must be the final one.
            "--set",
            "learner.checkpoint.interval_secs=600",
            "--set",
            "eval.interval_s=0",
        ],
    );
    wait_for("training started", Duration::from_secs(90), || {
        lines(&run.join("metrics.jsonl")) >= 2
    });
    assert!(
        checkpoints(&run).is_empty(),
        "no periodic checkpoint is due this early"
    );
    // Another terminal can attach and read the same counters over iceoryx2.
    let stats = KillOnDrop::spawn(
        "launcher stats",
        Command::new(workspace_bin("launcher"))
            .arg("stats")
            .arg(&run)
            .arg("--once"),
    );
    wd.watch(&stats);
    let text = assert_success(
        &stats.wait_output(Duration::from_secs(60)),
        "launcher stats",
    );
    assert!(
        text.contains("env_steps/s=") && text.contains("a0=") && text.contains("a1="),
        "{text}"
    );
    // And the learner's matmul precision, as the run's precision.json has it.
    let choice = navfleet_tests::read_json(&run.join("precision.json"));
    let chosen = choice["chosen"].as_str().unwrap();
    assert!(
        text.contains(&format!("stats: learner matmul precision {chosen} (")),
        "{text}"
    );
    child.signal(libc::SIGINT);
    let out = child.wait_output(Duration::from_secs(120));
    assert_success(&out, "launcher (after SIGINT)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("stopping (signal 2)"), "{stderr}");
    assert_eq!(checkpoints(&run).len(), 1, "exactly the final checkpoint");
    assert_accounting(&run);
    let left = navfleet_protocol::leftover_files(&prefix(&run));
    assert!(left.is_empty(), "leftover shared-memory files: {left:?}");
}

#[test]
fn a_second_signal_exits_the_launcher_at_once_with_status_1() {
    let wd = Watchdog::new("second_signal", Duration::from_secs(240));
    let dir = TempDir::new("second");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &["--actors", "1", "--set", "run.max_seconds=150"],
    );
    // The supervise loop runs (its handlers were installed before the children started).
    wait_for("counters flowing", Duration::from_secs(90), || {
        lines(&run.join("throughput.jsonl")) >= 1
    });
    // Two different signals, so the kernel cannot merge them into one pending signal.
    child.signal(libc::SIGINT);
    child.signal(libc::SIGTERM);
    let out = child.wait_output(Duration::from_secs(60));
    assert_eq!(
        out.status.code(),
        Some(1),
        "the second signal must exit at once with status 1 (a graceful stop exits 0):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !run.join("summary.json").exists(),
        "the ordered stop did not run to its end"
    );
    // The children were told by PR_SET_PDEATHSIG and stop in order on their own.
    let run_s = run.display().to_string();
    wait_for(
        "the orphaned children exited",
        Duration::from_secs(120),
        || pids_matching(|cmd| cmd.contains(&run_s)).is_empty(),
    );
    navfleet_protocol::remove_run_files(&prefix(&run));
}

#[test]
fn a_config_error_exits_non_zero_before_spawning_anything() {
    let dir = TempDir::new("cfgerr");
    for (args, want) in [
        (vec!["--set", "actor.num_envs=0"], "actor.num_envs = 0"),
        (vec!["--set", "learner.dqn.nosuch=1"], "nosuch"),
        (vec!["--set", "env.lidar.n_nearest=24"], "n_nearest"),
        // Every value valid, but no target can be placed 50 m from the robot in a 7 m room:
        // refused up front instead of actors restarting until the restart budget runs out.
        (
            vec!["--set", "env.episode.target_min_distance=50"],
            "could not place target",
        ),
        // Link options for actor hosts are checked before anything starts, too.
        (
            vec!["--listen", "udp/0.0.0.0:7447", "--insecure-tcp"],
            "udp/0.0.0.0:7447",
        ),
        (vec!["--listen", "tcp/0.0.0.0:7447"], "--insecure-tcp"),
        (
            vec![
                "--listen",
                "tls/0.0.0.0:7447",
                "--tls-ca",
                "/nonexistent/ca.crt",
                "--tls-cert",
                "c",
                "--tls-key",
                "k",
            ],
            "--tls-ca \"/nonexistent/ca.crt\"",
        ),
    ] {
        refused_before_start("train", &args, want, &dir.path().join("never"));
    }
}

/// `launcher SUB ARGS --run-dir RUN` exits 2 with `want` in its stderr and creates no run
/// directory: the error is found before anything starts.
fn refused_before_start(sub: &str, args: &[&str], want: &str, run: &Path) {
    let out = Command::new(workspace_bin("launcher"))
        .arg(sub)
        .args(args)
        .arg("--run-dir")
        .arg(run)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{sub} {args:?}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(want),
        "{sub} {args:?}: stderr should name {want:?}: {stderr}"
    );
    assert!(
        !run.exists(),
        "{sub} {args:?}: a run directory was created before validation"
    );
}

/// `launcher join` checks its link options before it starts anything: plain TCP only when asked
/// for by name, and a scheme it knows.
#[test]
fn a_join_with_bad_link_options_exits_non_zero_before_spawning_anything() {
    let dir = TempDir::new("joinerr");
    for (args, want) in [
        (vec!["tcp/10.0.0.1:7447"], "--insecure-tcp"),
        (
            vec!["quic/10.0.0.1:7447", "--insecure-tcp"],
            "quic/10.0.0.1:7447",
        ),
    ] {
        refused_before_start("join", &args, want, &dir.path().join("never"));
    }
}

/// Strict on-policy lock-step (`learner.a2c.lock_step`, the point-pairs paper's own loop: one
/// world, an update after every step): every env step is trained on exactly once, by the weights
/// version that acted it, and nothing is dropped as stale: policy lag 0 in every window. (A lag
/// of 1 in a few updates, seen under load, came from the learner counting a batch as received
/// only after the update thread could already train on it; fixed in the ingest thread.)
/// Without lock-step the same loop runs ~20 versions behind (max ~70), so this fails if the
/// actors stop waiting.
#[test]
fn a2c_lock_step_trains_every_step_once_with_zero_policy_lag() {
    let wd = Watchdog::new("a2c_lock_step", Duration::from_secs(240));
    let dir = TempDir::new("lockstep");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &[
            "--actors",
            "1",
            "--set",
            "learner.algo=\"a2c\"",
            "--set",
            "actor.num_envs=1",
            "--set",
            "actor.batch_len=1",
            "--set",
            "learner.a2c.n_steps=1",
            "--set",
            "learner.a2c.batch_segments=1",
            "--set",
            "learner.a2c.lock_step=true",
            "--set",
            "learner.publish_every_updates=1",
            "--set",
            "run.max_env_steps=1500",
        ],
    );
    assert_success(&child.wait_output(Duration::from_secs(200)), "launcher");
    let s = assert_accounting(&run);
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let metrics: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut windows_with_lag = 0;
    for m in &metrics {
        if let Some(max) = m["policy_lag_max"].as_f64() {
            assert_eq!(max, 0.0, "policy lag under lock-step: {m}");
            windows_with_lag += 1;
        }
    }
    assert!(windows_with_lag > 0, "no metrics window measured the lag");
    let last = metrics.last().expect("metrics.jsonl is empty");
    assert_eq!(last["segments_dropped"].as_f64(), Some(0.0), "{last}");
    // One update per env step: the learner trained on everything it received, once.
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    let updates = s["learner_summary"][0]["updates"].as_f64().unwrap();
    assert!(received >= 1500.0, "{s:#}");
    assert_eq!(updates, received, "{s:#}");
}

/// PPO's strict lock-step (`learner.ppo.lock_step`): one world, rollouts of one 4-step segment,
/// one minibatch step each. Every env step is trained on exactly once, in the rollout of the
/// weights that acted it (policy lag 0 in every window), nothing is dropped, and the fleet's
/// metrics carry PPO's own figures (KL, clip fraction, the ratio at the rollout's start).
#[test]
fn ppo_lock_step_trains_every_step_once_with_zero_policy_lag() {
    ppo_lock_step("ppo_lock_step", &[]);
}

/// The same with a continuous policy: a Gaussian over the differential drive's command box,
/// sampled by the actor, its commands and log-densities carried over the wire, trained on by
/// the learner with the same zero lag and a starting ratio of 1.
#[test]
fn continuous_ppo_lock_step_trains_every_step_once_with_zero_policy_lag() {
    ppo_lock_step(
        "ppo_lock_step_continuous",
        &[
            "--set",
            "learner.ppo.actions=\"continuous\"",
            "--set",
            "env.robot.model={kind=\"diff_drive\", max_linear=1.0, max_angular=2.0}",
        ],
    );
}

fn ppo_lock_step(name: &'static str, extra: &[&str]) {
    let wd = Watchdog::new(name, Duration::from_secs(240));
    let dir = TempDir::new(name);
    let run = dir.path().join("run");
    let mut args = vec![
        "--actors",
        "1",
        "--set",
        "learner.algo=\"ppo\"",
        "--set",
        "actor.num_envs=1",
        "--set",
        "actor.batch_len=1",
        "--set",
        "learner.ppo.n_steps=4",
        "--set",
        "learner.ppo.batch_segments=1",
        "--set",
        "learner.ppo.minibatches=1",
        "--set",
        "learner.ppo.epochs=1",
        "--set",
        "learner.ppo.lock_step=true",
        "--set",
        "learner.publish_every_updates=1",
        "--set",
        "run.max_env_steps=1200",
    ];
    args.extend_from_slice(extra);
    let child = train(&wd, &run, &args);
    assert_success(&child.wait_output(Duration::from_secs(200)), "launcher");
    let s = assert_accounting(&run);
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let metrics: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut windows = 0;
    for m in &metrics {
        if let Some(max) = m["policy_lag_max"].as_f64() {
            assert_eq!(max, 0.0, "policy lag under lock-step: {m}");
            assert_eq!(m["algo"], "ppo", "{m}");
            let rho = m["mean_rho"].as_f64().unwrap();
            // Lag 0: the weights that acted are the rollout's, so the ratio starts at 1.
            assert!((rho - 1.0).abs() < 1e-3, "{m}");
            assert!(m["approx_kl"].as_f64().unwrap().is_finite(), "{m}");
            assert!(
                (0.0..=1.0).contains(&m["clip_fraction"].as_f64().unwrap()),
                "{m}"
            );
            windows += 1;
        }
    }
    assert!(windows > 0, "no metrics window measured the lag");
    let last = metrics.last().expect("metrics.jsonl is empty");
    assert_eq!(last["segments_dropped"].as_f64(), Some(0.0), "{last}");
    // One update per 4-step rollout: every full rollout received is trained on once. The stop
    // can cut the last rollout short (fewer than 4 steps received after the last update), and
    // no update takes a partial rollout.
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    let updates = s["learner_summary"][0]["updates"].as_f64().unwrap();
    assert!(received >= 1200.0, "{s:#}");
    assert!(
        4.0 * updates <= received && received < 4.0 * (updates + 1.0),
        "{updates} updates of 4 steps for {received} received: {s:#}"
    );
}

/// `launcher bench --synthetic`: each actor takes one real vector step, then re-sends it. The
/// replayed steps end no episode (a real run of this length ends over 2,000: the worlds'
/// episodes are at most 500 steps), every transition is still accounted for, and the batches
/// keep their order (the learner counts a gap in the sender's batch numbers as
/// `missing_batches`; only a dropped batch may leave one).
#[test]
fn a_synthetic_bench_replays_one_step_with_exact_accounting_and_no_episodes() {
    let wd = Watchdog::new("synthetic_bench", Duration::from_secs(120));
    let dir = TempDir::new("synthetic");
    let run = dir.path().join("run");
    let mut c = Command::new(workspace_bin("launcher"));
    c.args(["bench", "--synthetic", "--actors", "1", "--seconds", "3"])
        .arg("--run-dir")
        .arg(&run);
    let child = KillOnDrop::spawn("launcher bench", &mut c);
    wd.watch(&child);
    assert_success(
        &child.wait_output(Duration::from_secs(100)),
        "launcher bench",
    );
    let s = read_json(&run.join("summary.json"));
    let actors = &s["actor_summaries"];
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    // No learner restart in a bench, so nothing is counted lost.
    assert_eq!(sum(actors, "lost"), 0.0, "{s:#}");
    let counts = ActorCounts::of(actors, "launcher bench");
    counts.assert_received(received, &s);
    // Far more steps than one vector step's 32 worlds: the replay ran.
    assert!(counts.produced > 100_000.0, "{s:#}");
    assert_eq!(sum(actors, "episodes"), 0.0, "{s:#}");
    let missing = s["learner_summary"][0]["missing_batches"].as_f64().unwrap();
    assert!(missing <= sum(actors, "dropped"), "{s:#}");
}
