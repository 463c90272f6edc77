//! The trust boundary: a hostile peer that read a live run's files (`run.json`'s prefix and
//! config hash) cannot steer or pollute it. During a real short training run started by the
//! launcher, `iox-peer forge` sends forged transitions, a forged learner `Counters` record (huge
//! incarnation, eval success 1: the measured attack that stopped a run with "target reached"),
//! forged stop, pace, weights, run announcements and receipts, and `iox-peer actor` with the
//! run's config hash streams synthetic batches (the measured attack that had 59.8 M transitions
//! accepted). The run must end on its own stop condition with every forgery refused and counted,
//! and the run's secret must be nowhere a reader of files or `/proc` finds it.

use navfleet_core::config::RunConfig;
use navfleet_protocol::{self as proto, Counters, Ipc, Limits, RunKey};
use navfleet_tests::fixtures::FAST_TRAIN;
use navfleet_tests::{
    assert_success, parse_kv, read_json, workspace_bin, KillOnDrop, TempDir, Watchdog,
};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(240);
/// The run's budget: its one legitimate stop condition. It must outlast the attacks (about 8 s:
/// the joiner's 3 s timeout, the forgers, the intruder's 4 s), so the run also uses a slower
/// network than FAST_TRAIN's (see `SLOWER`): with FAST_TRAIN alone a quiet machine ran 150,000
/// env steps in 2.2 s (4,600 updates/s) and the launcher had exited before the test looked at
/// it. With `SLOWER` a quiet debug run takes about 38 s (7.7k env steps/s); `run.max_seconds`
/// (200 s) is only a backstop.
const MAX_ENV_STEPS: u64 = 300_000;
/// Overrides of FAST_TRAIN that make an update cost ~2 ms, so the budget lasts.
const SLOWER: &[&str] = &[
    "--set",
    "learner.network.hidden=[256, 256]",
    "--set",
    "learner.dqn.batch_size=128",
];

fn wait_for(what: &str, launcher: &mut KillOnDrop, mut ready: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ready() {
        if let Some(s) = launcher.try_status() {
            panic!("the launcher exited ({s}) before {what}");
        }
        assert!(start.elapsed() < WAIT, "watchdog: never saw {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn peer(prefix: &str, args: &[&str]) -> Command {
    let mut c = Command::new(workspace_bin("iox-peer"));
    c.arg("--prefix").arg(prefix).args(args);
    c
}

fn num(v: &serde_json::Value, k: &str) -> u64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("no number {k} in {v}")) as u64
}

/// The pids of `parent`'s children.
fn children(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{parent}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let text = std::fs::read_to_string(t.path().join("children")).unwrap_or_default();
        out.extend(
            text.split_whitespace()
                .filter_map(|p| p.parse::<u32>().ok()),
        );
    }
    out
}

/// One genuine learner `Counters` record of the run (read without verifying: this test holds
/// no secret), to test candidate secrets against.
fn genuine_learner_record(prefix: &str, learner_pid: u32) -> Counters {
    let node = proto::create_node::<Ipc>(prefix, "test-tap").expect("node");
    let sub = proto::services::open_counters(&node, &Limits::default())
        .expect("counters service")
        .subscriber_builder()
        .create()
        .expect("subscriber");
    let start = Instant::now();
    loop {
        while let Some(s) = sub.receive().expect("receive") {
            if s.role == proto::role::LEARNER && s.pid == learner_pid {
                return *s;
            }
        }
        assert!(start.elapsed() < WAIT, "no counters from the learner");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every 32-byte window of `bytes`, and every 64-digit hex token in it decoded, that verifies
/// `record`'s MAC: a leaked secret.
fn secrets_in(bytes: &[u8], record: &Counters) -> usize {
    let mut found = 0;
    let mut try_key = |k: &[u8]| {
        let mut key = [0u8; 32];
        key.copy_from_slice(k);
        if RunKey::from_bytes(key).verify(record, &[]) {
            found += 1;
        }
    };
    for w in bytes.windows(32) {
        try_key(w);
    }
    let text = String::from_utf8_lossy(bytes);
    for token in text.split(|c: char| !c.is_ascii_hexdigit()) {
        for hex in token.as_bytes().windows(64) {
            let key: Vec<u8> = hex
                .chunks(2)
                .map(|p| u8::from_str_radix(std::str::from_utf8(p).unwrap(), 16).unwrap())
                .collect();
            try_key(&key);
        }
    }
    found
}

/// The secret is in none of the run's files, nor in a child's argv or environment; the fd the
/// child read it from is closed.
fn assert_secret_not_exposed(run: &Path, prefix: &str, learner: u32, actor: u32) {
    // The search itself finds a key in raw and in hex form.
    let known = RunKey::from_bytes([0x61; 32]);
    let mut probe = Counters::default();
    known.sign(&mut probe, &[]);
    let raw = format!("x{}y", "a".repeat(32));
    let hex = format!("key={}\n", "61".repeat(32));
    assert_eq!(secrets_in(raw.as_bytes(), &probe), 1);
    assert_eq!(secrets_in(hex.as_bytes(), &probe), 1);
    assert_eq!(secrets_in(b"aaaa", &probe), 0);

    let record = genuine_learner_record(prefix, learner);
    let mut places: Vec<(String, Vec<u8>)> = Vec::new();
    for name in ["run.json", "config.toml", "config/iceoryx2.toml"] {
        places.push((name.into(), std::fs::read(run.join(name)).expect(name)));
    }
    for e in std::fs::read_dir(run.join("logs")).expect("logs").flatten() {
        places.push((
            e.path().display().to_string(),
            std::fs::read(e.path()).unwrap(),
        ));
    }
    for pid in [learner, actor] {
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).expect("cmdline");
        let args: Vec<String> = cmdline
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let at = args
            .iter()
            .position(|a| a == "--secret-fd")
            .unwrap_or_else(|| panic!("pid {pid} got no --secret-fd: {args:?}"));
        // Closed after reading: the number may be reused by a later file, but not by a pipe
        // (neither process creates one).
        let fd = &args[at + 1];
        let target = std::fs::read_link(format!("/proc/{pid}/fd/{fd}"));
        assert!(
            !target
                .as_ref()
                .is_ok_and(|t| t.to_string_lossy().starts_with("pipe:")),
            "pid {pid} kept its secret pipe {fd} open: {target:?}"
        );
        places.push((format!("/proc/{pid}/cmdline"), cmdline));
        places.push((
            format!("/proc/{pid}/environ"),
            std::fs::read(format!("/proc/{pid}/environ")).expect("environ"),
        ));
    }
    for (place, bytes) in &places {
        assert_eq!(
            secrets_in(bytes, &record),
            0,
            "the run's secret is in {place}"
        );
    }
}

#[test]
fn forgeries_during_a_live_run_are_refused_and_counted_and_the_run_ends_on_its_own_terms() {
    let wd = Watchdog::new("hostile_peer", Duration::from_secs(420));
    let dir = TempDir::new("hostile");
    let run = dir.path().join("run");
    let steps = format!("run.max_env_steps={MAX_ENV_STEPS}");
    let mut args = vec!["train", "--actors", "1", "--run-dir", run.to_str().unwrap()];
    args.extend_from_slice(FAST_TRAIN);
    args.extend_from_slice(SLOWER);
    // A target the forged counters claim to meet (no evaluation runs, so only a forgery could),
    // the step budget that should end the run, and a time limit as a backstop.
    args.extend_from_slice(&[
        "--set",
        "run.target_success=0.5",
        "--set",
        &steps,
        "--set",
        "run.max_seconds=200",
    ]);
    let mut cmd = Command::new(workspace_bin("launcher"));
    cmd.args(&args).current_dir(dir.path());
    let mut launcher = KillOnDrop::spawn("launcher", &mut cmd);
    wd.watch(&launcher);

    // What a reader of the run's files knows.
    wait_for("run.json", &mut launcher, || run.join("run.json").exists());
    let record = read_json(&run.join("run.json"));
    let prefix = record["prefix"].as_str().expect("prefix").to_string();
    let hash = u64::from_str_radix(record["config_hash"].as_str().expect("hash"), 16).unwrap();
    let cfg = RunConfig::load(&run.join("config.toml")).expect("config.toml");
    let (obs_dim, hash_s) = (cfg.env.obs_dim().to_string(), hash.to_string());
    let n_actions = cfg.env.num_actions().to_string();
    let shape = [
        "--config-hash",
        hash_s.as_str(),
        "--obs-dim",
        obs_dim.as_str(),
        "--n-actions",
        n_actions.as_str(),
    ];

    // Joining with run.json's values: the announcement's MAC does not verify for the peer.
    let mut join = vec!["join", "--timeout-ms", "3000"];
    join.extend_from_slice(&shape);
    let out = KillOnDrop::spawn("joiner", &mut peer(&prefix, &join)).wait_output(WAIT);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a foreign peer joined the run");
    assert!(
        err.contains("run announcement(s)") && err.contains("bad MAC"),
        "{err}"
    );

    // The forger, then a second one that finds the learner-only services full.
    let ready = dir.path().join("forger-ready");
    let stop = dir.path().join("forger-stop");
    let (ready_s, stop_s) = (ready.display().to_string(), stop.display().to_string());
    let mut forge = vec![
        "forge",
        "--wait-for-run",
        "--ready-file",
        &ready_s,
        "--stop-file",
        &stop_s,
        "--seconds",
        "300",
    ];
    forge.extend_from_slice(&shape);
    let forger = KillOnDrop::spawn("forger", &mut peer(&prefix, &forge));
    wd.watch(&forger);
    wait_for("the forger's ports", &mut launcher, || ready.exists());
    let mut second = vec![
        "forge",
        "--seconds",
        "0",
        "--kinds",
        "weights,pace,run-info,acks,control",
    ];
    second.extend_from_slice(&shape);
    let out = KillOnDrop::spawn("second forger", &mut peer(&prefix, &second)).wait_output(WAIT);
    let kv = parse_kv(&out.stdout, "RESULT");
    for k in ["weights", "pace", "run-info", "acks", "control"] {
        assert_eq!(
            kv.get(&format!("port_refused_{k}")).map(String::as_str),
            Some("1"),
            "a third publisher got a {k} port: {kv:?}"
        );
    }
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("creating a publisher")
            || String::from_utf8_lossy(&out.stderr).contains("Publisher"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The measured attack (a): an actor peer with the run's config hash, no handshake.
    let mut actor = vec!["actor", "--actor-id", "0", "--no-join", "--seconds", "4"];
    actor.extend_from_slice(&["--send-timeout-ms", "50"]);
    actor.extend_from_slice(&shape);
    let intruder = KillOnDrop::spawn("intruder", &mut peer(&prefix, &actor));
    wd.watch(&intruder);

    // The secret, meanwhile: a reader of the files or of /proc does not find it.
    let comm = |pid: u32| std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default();
    let launcher_pid = launcher.pid();
    let child = |name: &str| {
        children(launcher_pid)
            .into_iter()
            .find(|p| comm(*p).trim() == name)
    };
    let (mut learner, mut actor_pid) = (None, None);
    wait_for("the learner and actor processes", &mut launcher, || {
        (learner, actor_pid) = (child("learner"), child("actor"));
        learner.is_some() && actor_pid.is_some()
    });
    let (learner, actor_pid) = (learner.unwrap(), actor_pid.unwrap());
    assert_secret_not_exposed(&run, &prefix, learner, actor_pid);

    let intruder_out = intruder.wait_output(WAIT);
    let intr = parse_kv(
        &assert_success(&intruder_out, "intruder").into_bytes(),
        "RESULT",
    );
    let out = launcher.wait_output(WAIT);
    let launcher_out = assert_success(&out, "launcher");
    std::fs::write(&stop, b"").unwrap();
    let f = parse_kv(
        &assert_success(&forger.wait_output(WAIT), "forger").into_bytes(),
        "RESULT",
    );

    // The run ended on its budget, not on a forged target, stop or pause.
    let summary = read_json(&run.join("summary.json"));
    let reason = summary["reason"].as_str().unwrap_or_default();
    assert!(
        reason.contains("run.max_env_steps"),
        "the run ended with {reason:?}; stdout:\n{launcher_out}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(summary["failed"], serde_json::json!(false));
    assert!(num(&summary["last_counters"], "learner_received") >= MAX_ENV_STEPS);

    // Each forgery was sent, and refused and counted where it landed.
    for k in [
        "transitions",
        "counters",
        "pace",
        "weights",
        "run-info",
        "acks",
    ] {
        let sent: u64 = f
            .get(&format!("sent_{k}"))
            .map_or(0, |v| v.parse().unwrap());
        assert!(sent > 0, "the forger sent no {k}: {f:?}");
    }
    assert_eq!(
        f.get("port_refused_control").map(String::as_str),
        Some("1"),
        "control admits one publisher, the launcher: {f:?}"
    );
    let refused = &summary["launcher_refused"];
    assert!(num(&refused["mac"], "counters") > 0, "{refused}");
    let l = &summary["learner_summary"][0];
    let mac_batches = num(l, "mac_refused_transitions");
    assert!(
        mac_batches > 0 && num(l, "refused") >= 64 * mac_batches,
        "learner: {l}"
    );
    // Every synthetic transition the intruder got into the queue was refused, none accepted.
    let delivered: u64 = intr["delivered"].parse().unwrap();
    assert!(delivered > 0, "the intruder delivered nothing: {intr:?}");
    assert!(
        num(l, "refused") >= delivered,
        "learner: {l}, intruder: {intr:?}"
    );
    let a = &summary["actor_summaries"][0];
    assert!(num(a, "mac_refused_weights") > 0, "actor: {a}");
    assert!(num(a, "mac_refused_pace") > 0, "actor: {a}");
    assert!(num(a, "delivered") > 0, "actor: {a}");
}
