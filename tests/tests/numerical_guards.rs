//! The numerical guards, with the real binaries: a NaN-inducing learning rate
//! (`learner.dqn.lr = 1e12`, which before the guards gave NaN weights from version ~500 on, 12
//! actor restarts in 25 s, zero env steps/s and a final checkpoint full of NaN) is guarded: no
//! actor restarts, env steps keep flowing, the run ends normally (or, with the default rollback
//! budget, fails cleanly naming the divergence), the final checkpoint is finite, and the
//! skipped/rollback counters are in the summary. And a real actor given unusable weights (NaN,
//! infinity, epsilon outside [0, 1], a foreign layout) keeps running with its previous ones.

use navfleet_core::config::RunConfig;
use navfleet_tests::fixtures::{fails, FAST_TRAIN};
use navfleet_tests::{
    assert_success, parse_kv, read_json, workspace_bin, KillOnDrop, TempDir, TestPrefix, Watchdog,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const PEER: &str = env!("CARGO_BIN_EXE_iox-peer");
const WAIT: Duration = Duration::from_secs(120);

fn launcher(wd: &Watchdog, run: &Path, extra: &[&str]) -> KillOnDrop {
    let mut c = Command::new(workspace_bin("launcher"));
    c.arg("train")
        .arg("--run-dir")
        .arg(run)
        .args(FAST_TRAIN)
        .args(["--actors", "2", "--set", "learner.dqn.lr=1e12"])
        .args(extra);
    let child = KillOnDrop::spawn("launcher", &mut c);
    wd.watch(&child);
    child
}

/// The `model.safetensors` of every complete checkpoint of the run.
fn checkpoints(run: &Path) -> Vec<PathBuf> {
    navfleet_tests::runs::checkpoints(run)
        .into_iter()
        .map(|c| c.join("model.safetensors"))
        .collect()
}

/// Every f32 of every tensor of the safetensors file at `path` is finite.
fn assert_finite_checkpoint(path: &Path) {
    let bytes = std::fs::read(path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut n = 0;
    for (name, t) in st.tensors() {
        assert_eq!(t.dtype(), safetensors::Dtype::F32, "{name}");
        for c in t.data().chunks_exact(4) {
            let v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
            assert!(v.is_finite(), "{}: {name} holds {v}", path.display());
            n += 1;
        }
    }
    assert!(n > 0, "{}: no values", path.display());
}

fn num(v: &serde_json::Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number {key} in {v:#}"))
}

#[test]
fn a_nan_inducing_learning_rate_is_guarded_and_the_run_ends_normally() {
    let wd = Watchdog::new("nan_lr_guarded", Duration::from_secs(240));
    let dir = TempDir::new("nan-lr");
    let run = dir.path().join("run");
    let child = launcher(
        &wd,
        &run,
        &[
            "--set",
            "run.max_seconds=12",
            "--set",
            "learner.guard.max_rollbacks=0",
        ],
    );
    let out = child.wait_output(WAIT);
    assert_success(&out, "launcher");
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["failed"], false, "{s:#}");
    let restarts = s["actor_restarts"].as_array().unwrap();
    assert!(
        restarts.iter().all(|r| r.as_u64() == Some(0)),
        "actors restarted: {s:#}"
    );
    let l = &s["learner_summary"][0];
    assert!(num(l, "skipped_updates") > 0.0, "{s:#}");
    assert!(num(l, "rollbacks") > 0.0, "{s:#}");
    // Env steps kept flowing past the warm-up (500), where the updates start diverging, and
    // every actor refused nothing: the learner never published unusable weights.
    assert!(num(l, "env_steps") > 2.0 * 500.0, "{s:#}");
    for a in s["actor_summaries"].as_array().unwrap() {
        assert_eq!(num(a, "weights_refused"), 0.0, "{s:#}");
    }
    let ckpts = checkpoints(&run);
    assert!(!ckpts.is_empty(), "no checkpoint");
    for c in &ckpts {
        assert_finite_checkpoint(c);
    }
    // metrics.jsonl carries the guard's counts too; its losses are the applied updates' ones.
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    let last: serde_json::Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
    assert!(num(&last, "skipped_updates") > 0.0, "{last:#}");
    assert!(num(&last, "rollbacks") > 0.0, "{last:#}");
    for line in metrics.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        if let Some(loss) = v["loss"].as_f64() {
            assert!(
                loss <= 1e10,
                "an applied update's loss above max_loss: {line}"
            );
        }
    }
    let learner_err = std::fs::read_to_string(run.join("logs/learner.err")).unwrap_or_default();
    assert!(
        learner_err.contains("rolled back to the last good weights"),
        "no rollback line in the learner's stderr:\n{learner_err}"
    );
}

#[test]
fn a_nan_inducing_learning_rate_with_the_default_rollback_budget_fails_cleanly() {
    let wd = Watchdog::new("nan_lr_budget", Duration::from_secs(240));
    let dir = TempDir::new("nan-lr-budget");
    let run = dir.path().join("run");
    // Long enough that the budget (100 rollbacks), not the clock, ends the run.
    let child = launcher(&wd, &run, &["--set", "run.max_seconds=120"]);
    let out = child.wait_output(WAIT);
    let err = fails(&out);
    assert!(err.contains("training diverged: 100 rollbacks"), "{err}");
    assert!(err.contains("learner.guard.max_rollbacks"), "{err}");
    // A diverged learner is not restarted into the same divergence.
    assert!(err.contains("it is not restarted"), "{err}");
    let s = read_json(&run.join("summary.json"));
    assert_eq!(s["learner_restarts"], 0, "{s:#}");
    let ckpts = checkpoints(&run);
    assert!(
        !ckpts.is_empty(),
        "no final checkpoint of the last good weights"
    );
    for c in &ckpts {
        assert_finite_checkpoint(c);
    }
}

/// The config of the actor in [`an_actor_given_unusable_weights_keeps_running`].
fn actor_config(dir: &Path) -> (PathBuf, RunConfig) {
    let mut cfg = RunConfig::default();
    cfg.learner.network.hidden = vec![8];
    cfg.actor.num_envs = 2;
    let path = dir.join("config.toml");
    std::fs::write(&path, cfg.to_toml()).unwrap();
    let back = RunConfig::load(&path).unwrap();
    (path, back)
}

#[test]
fn an_actor_given_unusable_weights_keeps_running_with_its_previous_ones() {
    let wd = Watchdog::new("actor_unusable_weights", Duration::from_secs(240));
    let dir = TempDir::new("bad-weights");
    let (config, cfg) = actor_config(dir.path());
    let (obs_dim, n_actions) = (cfg.env.obs_dim(), cfg.env.num_actions());
    let layout = cfg
        .learner
        .build_layout(obs_dim, n_actions as usize)
        .unwrap();
    for poison in ["nan", "inf", "epsilon", "layout"] {
        let prefix = TestPrefix::new(poison);
        let done = dir.path().join(format!("{poison}.done"));
        let mut learner = Command::new(PEER);
        learner.arg("--prefix").arg(&*prefix).args([
            "learner",
            "--no-verify",
            "--obs-dim",
            &obs_dim.to_string(),
            "--n-actions",
            &n_actions.to_string(),
            "--config-hash",
            &cfg.config_hash().to_string(),
            "--done-file",
            &done.to_string_lossy(),
        ]);
        let learner = KillOnDrop::spawn("learner peer", &mut learner);
        wd.watch(&learner);
        let mut actor = Command::new(workspace_bin("actor"));
        actor
            .arg("--config")
            .arg(&config)
            .args(["--prefix", &prefix, "--actor-id", "0"]);
        // The peers without --secret-fd sign with the test key; the actor gets the same one.
        navfleet_tests::give_secret(
            &mut actor,
            &navfleet_protocol::RunKey::from_bytes(navfleet_tests::PEER_KEY),
        );
        let actor = KillOnDrop::spawn("actor", &mut actor);
        wd.watch(&actor);
        // One good version, then three spoiled ones, each waited for in the actor's counters.
        let mut weights = Command::new(PEER);
        weights.arg("--prefix").arg(&*prefix).args([
            "weights-pub",
            "--n-params",
            &layout.n_params().to_string(),
            "--layout-hash",
            &layout.layout_hash().to_string(),
            "--count",
            "4",
            "--poison",
            poison,
            "--wait-for-actor",
        ]);
        let weights = KillOnDrop::spawn("weights peer", &mut weights);
        wd.watch(&weights);
        let w = weights.wait_output(WAIT);
        assert_success(&w, &format!("weights peer ({poison})"));
        // The actor is still alive and acting: stop it in order and read its summary.
        let start = Instant::now();
        let mut actor = actor;
        assert!(actor.try_status().is_none(), "{poison}: the actor exited");
        actor.signal(libc::SIGTERM);
        let a = actor.wait_output(WAIT.saturating_sub(start.elapsed()));
        let stdout = assert_success(&a, &format!("actor ({poison})"));
        let summary = parse_kv(stdout.as_bytes(), "ACTOR_SUMMARY");
        assert_eq!(summary["weights_refused"], "3", "{poison}: {summary:?}");
        assert!(summary["env_steps"].parse::<u64>().unwrap() > 0);
        let stderr = String::from_utf8_lossy(&a.stderr);
        assert!(stderr.contains("refused weights"), "{poison}: {stderr}");
        assert!(
            stderr.contains("keeps acting with version 1"),
            "{poison}: {stderr}"
        );
        assert!(stderr.contains("weight_version=1"), "{poison}: {stderr}");
        std::fs::write(&done, b"").unwrap();
        assert_success(&learner.wait_output(WAIT), "learner peer");
    }
}
