//! Supervision end to end: a killed learner is restarted from its checkpoint and the actors
//! follow it with every transition accounted for; hung (SIGSTOPped) processes are detected by
//! the heartbeat watchdog, killed and restarted.

use navfleet_tests::fixtures::FAST_TRAIN;
use navfleet_tests::runs::{
    actor_pid, checkpoint_env_steps, checkpoints, learner_pid, prefix, send_signal, sum, train,
    wait_for,
};
use navfleet_tests::{assert_success, read_json, TempDir, Watchdog};
use std::path::Path;
use std::time::Duration;

/// For every actor: produced = delivered + dropped, and delivered = acknowledged (by some
/// learner incarnation) + lost (with a learner that died) + unacknowledged; the last learner's
/// receipts add up to what it says it received.
fn assert_accounting_across_learners(run: &Path) -> serde_json::Value {
    let s = read_json(&run.join("summary.json"));
    let actors = s["actor_summaries"].as_array().unwrap().clone();
    assert!(!actors.is_empty(), "{s:#}");
    for a in &actors {
        let f = |k: &str| {
            a[k].as_f64()
                .unwrap_or_else(|| panic!("{k} missing in {a}"))
        };
        assert_eq!(f("produced"), f("delivered") + f("dropped"), "{a}");
        assert_eq!(
            f("delivered"),
            f("acknowledged") + f("lost") + f("unacknowledged"),
            "{a}"
        );
        assert_eq!(f("unacknowledged"), 0.0, "{a}");
    }
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    assert_eq!(
        sum(&s["actor_summaries"], "acknowledged_by_last_learner"),
        received,
        "{s:#}"
    );
    s
}

#[test]
fn a_sigkilled_learner_is_resumed_from_its_checkpoint_and_the_actors_follow_it() {
    let wd = Watchdog::new("sigkill_learner", Duration::from_secs(300));
    let dir = TempDir::new("kill-learner");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        FAST_TRAIN,
        &[
            "--actors",
            "2",
            // A time budget: the run must outlive the kill and the restart.
            "--set",
            "run.max_seconds=30",
            "--set",
            "learner.checkpoint.interval_secs=1",
        ],
    );
    let mut pid = None;
    wait_for(
        "the learner running with a checkpoint past its warm-up",
        Duration::from_secs(120),
        || {
            pid = learner_pid(&run);
            pid.is_some()
                && checkpoints(&run)
                    .last()
                    .is_some_and(|c| checkpoint_env_steps(c) > 1000)
        },
    );
    let before = checkpoints(&run);
    send_signal(pid.unwrap(), libc::SIGKILL);
    let out = child.wait_output(Duration::from_secs(240));
    let stderr = assert_success(&out, "launcher");
    let stderr = format!("{stderr}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        stderr.contains(
            "learner exited with signal 9; restarting it from its latest usable checkpoint"
        ),
        "{stderr}"
    );
    let s = assert_accounting_across_learners(&run);
    assert_eq!(s["learner_restarts"], 1, "{s:#}");
    assert_eq!(s["failed"], false, "{s:#}");
    assert_eq!(s["reason"], "run.max_seconds = 30 reached", "{s:#}");
    // The replacement resumed (it did not start from scratch) and trained on.
    let learner_err = std::fs::read_to_string(run.join("logs/learner.err")).unwrap();
    assert!(
        learner_err.contains("learner: resuming from"),
        "{learner_err}"
    );
    let resumed_from = before
        .iter()
        .map(|c| checkpoint_env_steps(c))
        .max()
        .unwrap();
    let final_steps = s["learner_summary"][0]["env_steps"].as_f64().unwrap() as u64;
    assert!(
        final_steps > resumed_from,
        "{final_steps} <= {resumed_from}"
    );
    // Both actors noticed the new learner and readdressed their transitions to it.
    for a in s["actor_summaries"].as_array().unwrap() {
        assert_eq!(a["learner_restarts_seen"], 1.0, "{a}");
    }
    assert!(navfleet_protocol::leftover_files(&prefix(&run)).is_empty());
}

#[test]
fn hung_learner_and_actor_are_killed_by_the_watchdog_and_restarted() {
    let wd = Watchdog::new("sigstop", Duration::from_secs(300));
    let dir = TempDir::new("hang");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        FAST_TRAIN,
        &[
            "--actors",
            "2",
            "--set",
            "run.max_seconds=40",
            "--set",
            "learner.checkpoint.interval_secs=1",
            // The smallest heartbeat timeout the default actor settings allow.
            "--set",
            "supervise.heartbeat_timeout_s=5",
        ],
    );
    let (mut learner, mut actor) = (None, None);
    wait_for(
        "the learner and actor 1 running, with a checkpoint",
        Duration::from_secs(120),
        || {
            learner = learner_pid(&run);
            actor = actor_pid(&run, 1);
            learner.is_some() && actor.is_some() && !checkpoints(&run).is_empty()
        },
    );
    // Alive but silent: only the missing heartbeat can tell.
    send_signal(learner.unwrap(), libc::SIGSTOP);
    send_signal(actor.unwrap(), libc::SIGSTOP);
    let out = child.wait_output(Duration::from_secs(240));
    let stdout = assert_success(&out, "launcher");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("learner was hung (no new counters record for"),
        "{stdout}{stderr}"
    );
    assert!(
        stderr.contains("actor 1 was hung (no new counters record for"),
        "{stderr}"
    );
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["failed"], false, "{s:#}");
    assert_eq!(s["hung_kills"]["learner"], 1, "{s:#}");
    assert_eq!(s["hung_kills"]["actors"][1], 1, "{s:#}");
    assert_eq!(s["learner_restarts"], 1, "{s:#}");
    assert!(s["actor_restarts"][1].as_u64().unwrap() >= 1, "{s:#}");
    // The killed actor printed no summary; the others reconcile with the last learner.
    for a in s["actor_summaries"].as_array().unwrap() {
        let f = |k: &str| a[k].as_f64().unwrap();
        assert_eq!(f("produced"), f("delivered") + f("dropped"), "{a}");
        assert_eq!(
            f("delivered"),
            f("acknowledged") + f("lost") + f("unacknowledged"),
            "{a}"
        );
    }
    assert!(navfleet_protocol::leftover_files(&prefix(&run)).is_empty());
}

#[test]
fn a_learner_that_cannot_start_fails_the_run_after_its_failures_in_a_row() {
    let wd = Watchdog::new("crashloop", Duration::from_secs(240));
    let dir = TempDir::new("crashloop");
    let run = dir.path().join("run");
    std::fs::create_dir_all(run.join("checkpoints/ckpt-000000000001-000000000000001")).unwrap();
    // A checkpoint directory with garbage in it: every restart of the learner fails to resume.
    std::fs::write(
        run.join("checkpoints/ckpt-000000000001-000000000000001/model.safetensors"),
        b"not a checkpoint",
    )
    .unwrap();
    let child = train(
        &wd,
        &run,
        FAST_TRAIN,
        &[
            "--actors",
            "1",
            "--set",
            "run.max_seconds=120",
            "--set",
            "supervise.failures_in_a_row=2",
            // The learner dies right after its start: no checkpoint of its own is written.
            "--set",
            "learner.checkpoint.interval_secs=600",
        ],
    );
    // Let the first learner start, then kill it: its replacement must resume, cannot, and the
    // run fails after two failures in a row without progress.
    let mut pid = None;
    wait_for("the learner running", Duration::from_secs(120), || {
        pid = learner_pid(&run);
        pid.is_some()
    });
    send_signal(pid.unwrap(), libc::SIGKILL);
    let out = child.wait_output(Duration::from_secs(200));
    assert_ne!(out.status.code(), Some(0), "the run must fail");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("supervise.failures_in_a_row = 2"),
        "{stderr}"
    );
    let learner_err = std::fs::read_to_string(run.join("logs/learner.err")).unwrap();
    assert!(
        learner_err.contains("is unusable, falling back to the previous one"),
        "{learner_err}"
    );
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["failed"], true, "{s:#}");
    assert!(navfleet_protocol::leftover_files(&prefix(&run)).is_empty());
}

/// The learner's metrics windows, split where a new incarnation starts (its `time_s` restarts).
fn metrics_by_incarnation(run: &Path) -> Vec<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap_or_default();
    let mut out: Vec<Vec<serde_json::Value>> = Vec::new();
    let mut last_t = f64::INFINITY;
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        let m: serde_json::Value = serde_json::from_str(l).unwrap();
        let t = m["time_s"].as_f64().unwrap();
        if t < last_t {
            out.push(Vec::new());
        }
        last_t = t;
        out.last_mut().unwrap().push(m);
    }
    out
}

/// Largest value of `key` over the windows that have it.
fn max_of(windows: &[serde_json::Value], key: &str) -> f64 {
    windows
        .iter()
        .filter_map(|m| m[key].as_f64())
        .fold(f64::NAN, f64::max)
}

#[test]
fn a_learner_killed_mid_run_resumes_learning_where_it_was_and_the_run_meets_its_target() {
    // The default run, as `launcher --actors 2` trains it, with its target off for the first
    // launch so that the learner is killed mid-training (not after the run solved) and the
    // resumed learner trains long enough to show whether it goes on learning. The default's
    // checkpoint interval (30 s) is kept: the resumed learner starts from the last new-best
    // checkpoint, thousands of updates older than the killed learner, as in a real crash.
    let wd = Watchdog::new("resume_continues", Duration::from_secs(420));
    let dir = TempDir::new("resume-continues");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &[],
        &[
            "--actors",
            "2",
            "--set",
            "run.target_success=0",
            "--set",
            "run.max_seconds=60",
        ],
    );
    // Killed after three metrics windows of training (15 s), well before the default's values
    // have converged, so the resumed learner's climb back is part of what is checked.
    let mut pid = None;
    wait_for(
        "the learner into training, with a checkpoint",
        Duration::from_secs(180),
        || {
            pid = learner_pid(&run);
            pid.is_some()
                && !checkpoints(&run).is_empty()
                && metrics_by_incarnation(&run)
                    .first()
                    .is_some_and(|w| w.iter().filter(|m| m["mean_q"].is_number()).count() >= 3)
        },
    );
    send_signal(pid.unwrap(), libc::SIGKILL);
    let out = child.wait_output(Duration::from_secs(240));
    assert_success(&out, "launcher");
    let s = assert_accounting_across_learners(&run);
    assert_eq!(s["learner_restarts"], 1, "{s:#}");
    let inc = metrics_by_incarnation(&run);
    assert_eq!(inc.len(), 2, "two learner incarnations: {inc:#?}");
    let (before, after) = (&inc[0], &inc[1]);
    assert!(
        after.len() >= 3,
        "the resumed learner trained on: {after:#?}"
    );
    // Near the values before the kill: a resumed learner that diverged went from a mean Q of
    // ~330 to millions within 5 s, with losses of 1e5 and more. A resumed learner may sit below
    // its predecessor (its checkpoint is older) and goes on climbing as its values converge
    // (release build: 71-254 over the first 25 s, then 105-286 after a resume), never by orders
    // of magnitude.
    let (q0, loss0) = (max_of(before, "mean_q"), max_of(before, "loss"));
    let (q1, loss1) = (max_of(after, "mean_q"), max_of(after, "loss"));
    assert!(q0.is_finite() && loss0.is_finite(), "{before:#?}");
    assert!(
        q1 <= 5.0 * q0 && loss1 <= 10.0 * loss0.max(1.0),
        "after the resume mean_q {q1} / loss {loss1}, before {q0} / {loss0}: {after:#?}"
    );
    for m in after {
        assert_eq!(m["rollbacks"], 0, "{m}");
        assert_eq!(m["skipped_updates"], 0, "{m}");
        assert_eq!(
            m["learning_flags"].as_u64().unwrap() & 1,
            0,
            "value above bound: {m}"
        );
    }
    // The resumed run still meets the default's criterion: resume it with the target on.
    let mut c = std::process::Command::new(navfleet_tests::workspace_bin("launcher"));
    c.args(["train", "--resume", "--run-dir"]).arg(&run).args([
        "--set",
        "run.target_success=0.99",
        "--set",
        "run.max_seconds=150",
    ]);
    let again = navfleet_tests::KillOnDrop::spawn("launcher", &mut c);
    wd.watch(&again);
    let out = again.wait_output(Duration::from_secs(240));
    assert_success(&out, "launcher --resume");
    let s = read_json(&run.join("summary.json"));
    assert!(
        s["reason"].as_str().unwrap().starts_with("target reached"),
        "{s:#}"
    );
    // ...and the weights that met it are the ones kept and named.
    let kept = s["kept"]["checkpoint"]
        .as_str()
        .unwrap_or_else(|| panic!("{s:#}"));
    assert!(kept.starts_with("checkpoints/target-"), "{s:#}");
    assert!(run.join(kept).join("model.safetensors").is_file());
    assert!(
        s["kept"]["evaluation"]["success_rate"].as_f64().unwrap() >= 0.99,
        "{s:#}"
    );
}

/// Best greedy success per learner incarnation, from `evals.jsonl` (an incarnation's
/// evaluations restart their `time_s`).
fn best_eval_by_incarnation(run: &Path) -> Vec<f64> {
    let text = std::fs::read_to_string(run.join("evals.jsonl")).unwrap_or_default();
    let mut out: Vec<f64> = Vec::new();
    let mut last_t = f64::INFINITY;
    for l in text.lines().filter(|l| !l.trim().is_empty()) {
        let e: serde_json::Value = serde_json::from_str(l).unwrap();
        let t = e["time_s"].as_f64().unwrap();
        if t < last_t {
            out.push(0.0);
        }
        last_t = t;
        let best = out.last_mut().unwrap();
        *best = best.max(e["success_rate"].as_f64().unwrap());
    }
    out
}

#[test]
fn a_ppo_learner_killed_mid_run_resumes_from_its_checkpoint_and_goes_on_learning() {
    // PPO on the default world, killed after three metrics windows of training with a
    // checkpoint every 3 s; the resumed learner must continue from the checkpoint's weights
    // version (not from fresh weights), train without a skipped update or a rollback, and
    // evaluate at least about as well as before the kill.
    let wd = Watchdog::new("ppo_resume", Duration::from_secs(420));
    let dir = TempDir::new("ppo-resume");
    let run = dir.path().join("run");
    let child = train(
        &wd,
        &run,
        &[],
        &[
            "--actors",
            "2",
            "--set",
            "learner.algo=\"ppo\"",
            "--set",
            "learner.ppo.reward_scale=0.01",
            "--set",
            "learner.ppo.entropy_coef=0.0",
            "--set",
            "learner.checkpoint.interval_secs=3",
            "--set",
            "run.target_success=0",
            "--set",
            "run.max_seconds=50",
        ],
    );
    let mut pid = None;
    wait_for(
        "the PPO learner into training, with a checkpoint",
        Duration::from_secs(180),
        || {
            pid = learner_pid(&run);
            pid.is_some()
                && !checkpoints(&run).is_empty()
                && metrics_by_incarnation(&run)
                    .first()
                    .is_some_and(|w| w.iter().filter(|m| m["policy_loss"].is_number()).count() >= 3)
        },
    );
    send_signal(pid.unwrap(), libc::SIGKILL);
    let out = child.wait_output(Duration::from_secs(240));
    assert_success(&out, "launcher");
    let s = assert_accounting_across_learners(&run);
    assert_eq!(s["learner_restarts"], 1, "{s:#}");
    let inc = metrics_by_incarnation(&run);
    assert_eq!(inc.len(), 2, "two learner incarnations: {inc:#?}");
    let (before, after) = (&inc[0], &inc[1]);
    let trained: Vec<&serde_json::Value> = after
        .iter()
        .filter(|m| m["policy_loss"].is_number())
        .collect();
    assert!(
        trained.len() >= 2,
        "the resumed learner trained on: {after:#?}"
    );
    // Versions continue from the checkpoint: the resumed learner's first window is already
    // past the first incarnation's early versions.
    let first_before = before[0]["version"].as_u64().unwrap();
    let first_after = after[0]["version"].as_u64().unwrap();
    assert!(first_after > first_before + 10, "{before:#?} {after:#?}");
    for m in after {
        assert_eq!(m["algo"], "ppo", "{m}");
        assert_eq!(m["rollbacks"], 0, "{m}");
        assert_eq!(m["skipped_updates"], 0, "{m}");
    }
    for m in &trained {
        assert!(m["value_loss"].as_f64().unwrap().is_finite(), "{m}");
    }
    let best = best_eval_by_incarnation(&run);
    assert_eq!(best.len(), 2, "{best:?}");
    assert!(
        best[1] >= 0.8 * best[0],
        "best evaluation before the kill {}, after {}",
        best[0],
        best[1]
    );
}
