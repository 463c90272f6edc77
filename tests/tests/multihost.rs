//! Actor hosts joining a learner host over the bridge, each "host" a network namespace of this
//! machine joined by veth pairs (`navfleet_tests::netns`): real launchers, bridges, learner and
//! actors, a unique run directory and iceoryx2 prefix per host, a watchdog per test. Where
//! network namespaces cannot be created (not root), each test says SKIP and why on stderr and
//! passes without asserting; `.ci/run` runs as root and reports which of these ran.

use navfleet_tests::fixtures::FAST_TRAIN;
use navfleet_tests::netns::Hosts;
use navfleet_tests::runs::{sum, ActorCounts};
use navfleet_tests::{assert_success, read_json, workspace_bin, KillOnDrop, TempDir, Watchdog};
use std::path::Path;
use std::time::Duration;

/// The TLS load test keeps both cores busy for 15 s: it takes this lock exclusively and the
/// other tests share it, so their waits (a 12 s link-down, a SIGSTOP, `eventually`) never run
/// under that load.
static CORES: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// A share of [`CORES`] (a poisoned lock only means another test failed).
fn shared_cores() -> std::sync::RwLockReadGuard<'static, ()> {
    CORES.read().unwrap_or_else(|e| e.into_inner())
}

/// The namespaces, or a printed SKIP (and `None`) where they cannot be made.
fn hosts(tag: &str, n: usize) -> Option<Hosts> {
    match Hosts::create(tag, n) {
        Ok(h) => Some(h),
        Err(why) => {
            eprintln!("SKIP {tag}: network namespaces cannot be created here ({why}); run as root");
            None
        }
    }
}

/// `launcher train --listen` in the learner namespace.
fn learner_host(wd: &Watchdog, h: &Hosts, run: &Path, port: u16, extra: &[&str]) -> KillOnDrop {
    let mut c = Hosts::command(&h.learner, &workspace_bin("launcher"));
    c.arg("train")
        .arg("--run-dir")
        .arg(run)
        .args(["--listen", &format!("tcp/0.0.0.0:{port}"), "--insecure-tcp"])
        .args(FAST_TRAIN)
        .args(extra);
    let child = KillOnDrop::spawn("learner host", &mut c);
    wd.watch(&child);
    child
}

/// `launcher join` in actor namespace `k`.
fn actor_host(
    wd: &Watchdog,
    h: &Hosts,
    k: usize,
    run: &Path,
    port: u16,
    actors: u32,
) -> KillOnDrop {
    actor_host_with(wd, h, k, run, port, actors, &[])
}

/// [`actor_host`] with more `launcher join` arguments.
fn actor_host_with(
    wd: &Watchdog,
    h: &Hosts,
    k: usize,
    run: &Path,
    port: u16,
    actors: u32,
    extra: &[&str],
) -> KillOnDrop {
    let mut c = Hosts::command(&h.actors[k - 1], &workspace_bin("launcher"));
    c.args([
        "join",
        &format!("tcp/{}:{port}", Hosts::learner_addr(k)),
        "--insecure-tcp",
        "--actors",
        &actors.to_string(),
        "--name",
        &format!("host{k}"),
        "--join-timeout-s",
        "60",
    ])
    .args(extra)
    .arg("--run-dir")
    .arg(run);
    let child = KillOnDrop::spawn(&format!("actor host {k}"), &mut c);
    wd.watch(&child);
    child
}

/// The run's accounting over every host ([`ActorCounts`]): every host's actors produced =
/// delivered + dropped, the learner received nothing twice or from nowhere, and nothing
/// vanished. Returns the learner host's summary.
fn reconcile(lrun: &Path, actor_runs: &[&Path]) -> serde_json::Value {
    let s = read_json(&lrun.join("summary.json"));
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    let mut counts = ActorCounts::of(&s["actor_summaries"], "learner host");
    for run in actor_runs {
        let j = read_json(&run.join("summary.json"));
        counts = counts.plus(ActorCounts::of(
            &j["actor_summaries"],
            &run.display().to_string(),
        ));
    }
    counts.assert_received(received, &s);
    s
}

/// A learner host with one local actor and two actor hosts with one actor each complete a run;
/// both hosts contributed, and every transition any actor produced is received by the learner,
/// counted dropped, or (the last ones, sent while the run ended) unacknowledged by its actor.
#[test]
fn two_actor_hosts_feed_one_learner_and_the_counts_reconcile() {
    let _cores = shared_cores();
    let Some(h) = hosts("two", 2) else { return };
    let wd = Watchdog::new("two_actor_hosts", Duration::from_secs(300));
    let dir = TempDir::new("multihost");
    let (lrun, a1, a2) = (
        dir.path().join("l"),
        dir.path().join("a1"),
        dir.path().join("a2"),
    );
    let port = 7447;
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &["--actors", "1", "--set", "run.max_env_steps=60000"],
    );
    let j1 = actor_host(&wd, &h, 1, &a1, port, 1);
    let j2 = actor_host(&wd, &h, 2, &a2, port, 1);
    assert_success(
        &learner.wait_output(Duration::from_secs(240)),
        "learner host",
    );
    let o1 = j1.wait_output(Duration::from_secs(60));
    let o2 = j2.wait_output(Duration::from_secs(60));
    assert_success(&o1, "actor host 1");
    assert_success(&o2, "actor host 2");
    let s = reconcile(&lrun, &[a1.as_path(), a2.as_path()]);
    let bridge = &s["bridge"]["hosts"];
    let received = s["learner_summary"][0]["received"].as_f64().unwrap();
    let mut relayed = 0.0;
    for (k, run) in [(1, &a1), (2, &a2)] {
        let j = read_json(&run.join("summary.json"));
        assert_eq!(j["actor_summaries"].as_array().unwrap().len(), 1, "{j:#}");
        let from_k = bridge[k.to_string()]["transitions"].as_f64().unwrap_or(0.0);
        assert!(
            from_k > 1000.0,
            "host {k} contributed {from_k} transitions: {s:#}"
        );
        assert_eq!(
            bridge[k.to_string()]["refused"]
                .as_object()
                .map(|m| m.len()),
            Some(0),
            "{s:#}"
        );
        relayed += from_k;
    }
    // The learner received the local actors' transitions and what the bridge relayed (a batch
    // relayed into its queue as it stopped may go unread: its remote actor counts it
    // unacknowledged).
    let local = &s["actor_summaries"];
    let local_received = sum(local, "delivered") - sum(local, "unacknowledged");
    assert!(received <= local_received + relayed, "{s:#}");
    assert!(received > local_received + 2000.0, "{s:#}");
}

/// The pid of the process named `comm` in namespace `ns`.
fn pid_in(ns: &str, comm: &str) -> Option<i32> {
    let o = std::process::Command::new("ip")
        .args(["netns", "pids", ns])
        .output()
        .ok()?;
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse::<i32>().ok())
        .find(|p| {
            std::fs::read_to_string(format!("/proc/{p}/comm")).is_ok_and(|c| c.trim() == comm)
        })
}

/// Waits until `f` holds, up to `limit`; false if it never did.
fn eventually(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let start = std::time::Instant::now();
    while start.elapsed() < limit {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// What the learner host's bridge has relayed from host `k` so far (its bridge.json).
fn relayed_from(run: &Path, k: usize) -> f64 {
    std::fs::read_to_string(run.join("bridge.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["hosts"][k.to_string()]["transitions"].as_f64())
        .unwrap_or(0.0)
}

/// Faults on one actor host while another keeps working: its bridge killed (the launcher
/// restarts it and it rejoins with the same actor ids), its link taken down and up again (it is
/// shown gone, then back), and its bridge stopped (SIGSTOP) for longer than the link's close
/// time, during which the other host's transitions keep arriving; then the learner host's own
/// bridge is killed, and its replacement takes over both hosts. The run completes; every
/// transition is received or counted.
#[test]
fn an_actor_host_that_dies_or_hangs_costs_only_its_own_data_and_rejoins() {
    let _cores = shared_cores();
    let Some(h) = hosts("fault", 2) else { return };
    let wd = Watchdog::new("actor_host_faults", Duration::from_secs(360));
    let dir = TempDir::new("multihost-faults");
    let (lrun, a1, a2) = (
        dir.path().join("l"),
        dir.path().join("a1"),
        dir.path().join("a2"),
    );
    let port = 7447;
    // A long run, ended by the test with SIGINT once the faults are done.
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &["--actors", "1", "--set", "run.max_seconds=300"],
    );
    let j1 = actor_host(&wd, &h, 1, &a1, port, 1);
    let j2 = actor_host(&wd, &h, 2, &a2, port, 1);
    assert!(
        eventually(Duration::from_secs(90), || relayed_from(&lrun, 1) > 0.0
            && relayed_from(&lrun, 2) > 0.0),
        "both hosts should contribute: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    // Host ids follow the order of joining; ask the hosts which they got.
    let id_of = |run: &Path| read_json(&run.join("join.json"))["host"].as_u64().unwrap() as usize;
    let (id1, id2) = (id_of(&a1), id_of(&a2));
    assert_ne!(id1, id2);
    // The learner host's `launcher stats` shows every host's actors: its own (id 0) and the
    // ones the handshake gave the actor hosts.
    let remote: Vec<u64> = [&a1, &a2]
        .iter()
        .flat_map(|r| {
            read_json(&r.join("join.json"))["actor_ids"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect::<Vec<_>>()
        })
        .collect();
    let mut last = String::new();
    assert!(
        eventually(Duration::from_secs(30), || {
            let mut c = Hosts::command(&h.learner, &workspace_bin("launcher"));
            c.arg("stats").arg(&lrun).arg("--once");
            let stats = KillOnDrop::spawn("launcher stats", &mut c);
            wd.watch(&stats);
            let o = stats.wait_output(Duration::from_secs(20));
            last = String::from_utf8_lossy(&o.stdout).into_owned();
            std::iter::once(0)
                .chain(remote.iter().copied())
                .all(|id| last.contains(&format!("a{id}=")))
        }),
        "`launcher stats` on the learner host should list actors 0 and {remote:?}: {last}"
    );
    // 1. Kill host 2's bridge: its launcher restarts it, it rejoins with the same host id, and
    // it contributes again.
    let b2 = pid_in(&h.actors[1], "bridge").expect("host 2's bridge");
    navfleet_tests::signal_pid(b2, libc::SIGKILL);
    let before = relayed_from(&lrun, id2);
    assert!(
        eventually(Duration::from_secs(60), || relayed_from(&lrun, id2)
            > before + 500.0),
        "host 2 did not contribute again after its bridge was killed"
    );
    assert_ne!(
        pid_in(&h.actors[1], "bridge"),
        Some(b2),
        "the bridge was not restarted"
    );
    assert_eq!(id_of(&a2), id2, "the rejoin got another host id");
    // 2. Host 2's link down for 12 s (longer than the 10 s lease), then up: shown gone, back.
    let gone = || {
        read_json(&lrun.join("bridge.json"))["hosts"][id2.to_string()]["gone"]
            .as_u64()
            .unwrap_or(0)
    };
    let gone_before = gone();
    h.set_link(2, false).unwrap();
    assert!(
        eventually(Duration::from_secs(20), || gone() > gone_before),
        "host 2 was not shown gone: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    h.set_link(2, true).unwrap();
    let before = relayed_from(&lrun, id2);
    assert!(
        eventually(Duration::from_secs(60), || relayed_from(&lrun, id2)
            > before + 500.0),
        "host 2 did not rejoin after its link came back"
    );
    // 3. Host 2's bridge hung (SIGSTOP) for 5 s, longer than the 1 s close time: host 1's
    // transitions keep arriving while it hangs.
    let b2 = pid_in(&h.actors[1], "bridge").expect("host 2's bridge");
    navfleet_tests::signal_pid(b2, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    let before = relayed_from(&lrun, id1);
    std::thread::sleep(Duration::from_secs(3));
    let during = relayed_from(&lrun, id1);
    navfleet_tests::signal_pid(b2, libc::SIGCONT);
    assert!(
        during > before,
        "host 1 stalled while host 2 hung: {before} -> {during}"
    );
    let joined = read_json(&lrun.join("bridge.json"))["hosts"][id2.to_string()]["joined"]
        .as_u64()
        .unwrap_or(0);
    assert!(joined >= 2, "host 2 should have joined again: {joined}");
    // 4. Kill the learner host's bridge: its launcher restarts it, the new one takes over the
    // hosts that joined (same ids, from its saved allocation) and both contribute again.
    let serve = pid_in(&h.learner, "bridge").expect("the learner host's bridge");
    navfleet_tests::signal_pid(serve, libc::SIGKILL);
    let fresh = |k: usize| {
        let v = read_json(&lrun.join("bridge.json"));
        v["pid"].as_i64() != Some(serve as i64)
            && v["hosts"][k.to_string()]["transitions"]
                .as_f64()
                .unwrap_or(0.0)
                > 500.0
    };
    assert!(
        eventually(Duration::from_secs(60), || fresh(id1) && fresh(id2)),
        "the restarted bridge did not take over both hosts: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    // End the run; both actor hosts follow.
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
    assert_success(&j1.wait_output(Duration::from_secs(60)), "actor host 1");
    assert_success(&j2.wait_output(Duration::from_secs(60)), "actor host 2");
    reconcile(&lrun, &[a1.as_path(), a2.as_path()]);
}

/// An actor killed on an actor host is restarted by that host's launcher under the run's
/// supervision rules (`[supervise]`, as on the learner host): the dead incarnation is recorded
/// in the host's `incarnations.jsonl`, the new one contributes, and the host ends cleanly.
#[test]
fn a_killed_actor_on_an_actor_host_is_restarted() {
    let _cores = shared_cores();
    let Some(h) = hosts("actor", 1) else { return };
    let wd = Watchdog::new("actor_host_actor_killed", Duration::from_secs(240));
    let dir = TempDir::new("multihost-actor");
    let (lrun, arun) = (dir.path().join("l"), dir.path().join("a"));
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        7447,
        &["--actors", "1", "--set", "run.max_seconds=120"],
    );
    let join = actor_host(&wd, &h, 1, &arun, 7447, 1);
    assert!(
        eventually(Duration::from_secs(60), || relayed_from(&lrun, 1) > 1000.0),
        "the actor host did not contribute"
    );
    let a = pid_in(&h.actors[0], "actor").expect("the actor host's actor");
    navfleet_tests::signal_pid(a, libc::SIGKILL);
    assert!(
        eventually(Duration::from_secs(30), || pid_in(&h.actors[0], "actor")
            .is_some_and(|p| p != a)),
        "the actor was not restarted"
    );
    let before = relayed_from(&lrun, 1);
    assert!(
        eventually(Duration::from_secs(60), || relayed_from(&lrun, 1)
            > before + 500.0),
        "the restarted actor did not contribute"
    );
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
    assert_success(&join.wait_output(Duration::from_secs(60)), "actor host");
    let j = read_json(&arun.join("summary.json"));
    assert_eq!(j["actor_restarts"][0], 1, "{j:#}");
    assert_eq!(j["failed"], false, "{j:#}");
    let deaths = std::fs::read_to_string(arun.join("incarnations.jsonl")).unwrap();
    assert_eq!(deaths.lines().count(), 1, "{deaths}");
    assert!(deaths.contains("signal 9"), "{deaths}");
    // The restarted incarnation finished cleanly and says so.
    assert_eq!(j["actor_summaries"].as_array().unwrap().len(), 1, "{j:#}");
}

/// A host of another protocol version, one with synthetic actors (a training run), or one asking
/// for more actors than the run has ids left, is refused by name and its bridge exits with
/// status 2.
#[test]
fn a_mismatched_host_is_refused_by_name() {
    let _cores = shared_cores();
    let Some(h) = hosts("refuse", 1) else { return };
    let wd = Watchdog::new("mismatched_host", Duration::from_secs(240));
    let dir = TempDir::new("multihost-refuse");
    let lrun = dir.path().join("l");
    let port = 7447;
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &[
            "--actors",
            "1",
            "--set",
            "run.max_seconds=120",
            "--set",
            "run.max_actors=4",
        ],
    );
    let endpoint = format!("tcp/{}:{port}", Hosts::learner_addr(1));
    let member = |name: &str, actors: &str, extra: &[&str]| {
        let run = dir.path().join(name);
        std::fs::create_dir_all(&run).unwrap();
        let mut c = Hosts::command(&h.actors[0], &workspace_bin("bridge"));
        c.args([
            "member",
            "--connect",
            &endpoint,
            "--insecure-tcp",
            "--name",
            name,
        ])
        .args([
            "--actors",
            actors,
            "--prefix",
            &navfleet_tests::unique_prefix("ref"),
        ])
        .arg("--run-dir")
        .arg(&run)
        .args(["--join-timeout-s", "60"])
        .args(extra);
        navfleet_tests::give_secret(&mut c, &navfleet_protocol::RunKey::from_bytes([5; 32]));
        let child = KillOnDrop::spawn(name, &mut c);
        wd.watch(&child);
        child.wait_output(Duration::from_secs(90))
    };
    let o = member("old", "1", &["--test-protocol-version", "2"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("protocol version mismatch: the learner host has")
            && err.contains("host \"old\" has 2"),
        "{err}"
    );
    // Synthetic actors re-send one step: a training run refuses them by name.
    let o = member("synth", "1", &["--synthetic"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("host \"synth\" runs synthetic actors") && err.contains("this run trains"),
        "{err}"
    );
    let o = member("greedy", "9", &[]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("host \"greedy\" asks for 9 actors") && err.contains("run.max_actors = 4"),
        "{err}"
    );
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
}

/// Mutual TLS with generated certificates: an actor host with a certificate of the run's CA
/// joins and contributes; one whose certificate another CA signed is refused (its handshake
/// never completes, `launcher join` gives up and fails) and contributes nothing.
#[test]
fn tls_with_the_runs_certificates_works_and_a_foreign_certificate_is_refused() {
    let _cores = shared_cores();
    let Some(h) = hosts("tls", 1) else { return };
    let wd = Watchdog::new("tls", Duration::from_secs(300));
    let dir = TempDir::new("multihost-tls");
    let certs = navfleet_tests::netns::make_certs(dir.path(), &[Hosts::learner_addr(1)]);
    let (lrun, arun, rrun) = (
        dir.path().join("l"),
        dir.path().join("a"),
        dir.path().join("r"),
    );
    let p = |x: &std::path::PathBuf| x.display().to_string();
    let mut c = Hosts::command(&h.learner, &workspace_bin("launcher"));
    c.arg("train")
        .arg("--run-dir")
        .arg(&lrun)
        .args(["--listen", "tls/0.0.0.0:7447", "--tls-ca", &p(&certs.ca)])
        .args([
            "--tls-cert",
            &p(&certs.learner.0),
            "--tls-key",
            &p(&certs.learner.1),
        ])
        .args(FAST_TRAIN)
        .args(["--actors", "1", "--set", "run.max_seconds=200"]);
    let learner = KillOnDrop::spawn("learner host", &mut c);
    wd.watch(&learner);
    let join =
        |run: &Path, name: &str, cert: &(std::path::PathBuf, std::path::PathBuf), t: &str| {
            let mut c = Hosts::command(&h.actors[0], &workspace_bin("launcher"));
            c.args(["join", &format!("tls/{}:7447", Hosts::learner_addr(1))])
                .args([
                    "--tls-ca",
                    &p(&certs.ca),
                    "--tls-cert",
                    &p(&cert.0),
                    "--tls-key",
                    &p(&cert.1),
                ])
                .args(["--actors", "1", "--name", name, "--join-timeout-s", t])
                .arg("--run-dir")
                .arg(run);
            let child = KillOnDrop::spawn(name, &mut c);
            wd.watch(&child);
            child
        };
    // The foreign certificate first: refused for as long as it tries.
    let o = join(&rrun, "rogue", &certs.rogue, "8").wait_output(Duration::from_secs(60));
    assert!(!o.status.success(), "a foreign certificate joined: {o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no learner host answered"), "{err}");
    assert!(
        !rrun.join("join.json").exists(),
        "the rogue host got a place in the run"
    );
    // The run's own certificate joins and contributes.
    let good = join(&arun, "good", &certs.actor, "60");
    assert!(
        eventually(Duration::from_secs(90), || relayed_from(&lrun, 1) > 1000.0),
        "the host with the run's certificate did not contribute: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
    assert_success(&good.wait_output(Duration::from_secs(60)), "actor host");
    let s = read_json(&lrun.join("summary.json"));
    let hosts = s["bridge"]["hosts"].as_object().unwrap();
    assert_eq!(hosts.len(), 1, "only the good host was ever present: {s:#}");
}

/// Mutual TLS under load in both directions: synthetic actors (`--synthetic`, re-sending their
/// first step) push transitions as fast as the bridges carry them while receipts, pace and
/// weights come back. zenoh 1.10.2's TLS link read and wrote one rustls stream from two tasks
/// at once (eclipse-zenoh/zenoh#2557); under this load its links closed and reopened 8-74 times in
/// 12-15 s and a bridge aborted on corrupted memory. With the patched link
/// (vendor/README.md) the link stays up: the host joined once and was never gone, no frame went
/// missing, no bridge restarted, and every transition is received or counted.
#[test]
fn tls_under_load_both_ways_keeps_its_link_and_loses_nothing() {
    let _cores = CORES.write().unwrap_or_else(|e| e.into_inner());
    let Some(h) = hosts("tlsload", 1) else { return };
    let wd = Watchdog::new("tls_load", Duration::from_secs(240));
    let dir = TempDir::new("multihost-tlsload");
    let certs = navfleet_tests::netns::make_certs(dir.path(), &[Hosts::learner_addr(1)]);
    let (lrun, arun) = (dir.path().join("l"), dir.path().join("a"));
    let p = |x: &std::path::PathBuf| x.display().to_string();
    let tls = |cert: &(std::path::PathBuf, std::path::PathBuf)| {
        vec![
            "--tls-ca".to_string(),
            p(&certs.ca),
            "--tls-cert".into(),
            p(&cert.0),
            "--tls-key".into(),
            p(&cert.1),
        ]
    };
    let mut c = Hosts::command(&h.learner, &workspace_bin("launcher"));
    c.args(["bench", "--synthetic", "--actors", "0", "--seconds", "15"])
        .arg("--run-dir")
        .arg(&lrun)
        .args(["--listen", "tls/0.0.0.0:7447"])
        .args(tls(&certs.learner));
    let learner = KillOnDrop::spawn("learner host", &mut c);
    wd.watch(&learner);
    let mut c = Hosts::command(&h.actors[0], &workspace_bin("launcher"));
    c.args(["join", &format!("tls/{}:7447", Hosts::learner_addr(1))])
        .args(tls(&certs.actor))
        .args(["--synthetic", "--actors", "1", "--name", "load"])
        .args(["--join-timeout-s", "60"])
        .arg("--run-dir")
        .arg(&arun);
    let join = KillOnDrop::spawn("actor host", &mut c);
    wd.watch(&join);
    assert_success(
        &learner.wait_output(Duration::from_secs(150)),
        "learner host",
    );
    assert_success(&join.wait_output(Duration::from_secs(60)), "actor host");
    let s = reconcile(&lrun, &[arun.as_path()]);
    let host = &s["bridge"]["hosts"]["1"];
    assert_eq!(host["joined"].as_f64(), Some(1.0), "{s:#}");
    assert_eq!(host["gone"].as_f64(), Some(0.0), "{s:#}");
    assert_eq!(host["seq_gaps"].as_f64(), Some(0.0), "{s:#}");
    // Sustained traffic, not a trickle: the case that broke the unpatched link (a debug build
    // relays about 9 M in these 15 s on an idle machine).
    assert!(host["transitions"].as_f64().unwrap() > 300_000.0, "{s:#}");
    let a = read_json(&arun.join("summary.json"));
    assert_eq!(a["bridge_restarts"].as_f64(), Some(0.0), "{a:#}");
    assert_eq!(a["bridge"]["lost"].as_f64(), Some(0.0), "{a:#}");
}

/// `chaos-relay` in the learner namespace: listens on the learner host's address for actor host
/// `k` at `relay_port` and forwards to its bridge at `port`, with the faults in `args`. It exits
/// on its own after 10 minutes whatever happens.
fn chaos_relay(
    wd: &Watchdog,
    h: &Hosts,
    k: usize,
    relay_port: u16,
    port: u16,
    ready: &Path,
    args: &[&str],
) -> KillOnDrop {
    let mut c = Hosts::command(&h.learner, &workspace_bin("chaos-relay"));
    c.args([
        "--listen",
        &format!("{}:{relay_port}", Hosts::learner_addr(k)),
        "--to",
        &format!("127.0.0.1:{port}"),
        "--max-seconds",
        "600",
    ])
    .arg("--ready-file")
    .arg(ready)
    .args(args);
    let mut child = KillOnDrop::spawn("chaos relay", &mut c);
    wd.watch(&child);
    assert!(
        eventually(Duration::from_secs(10), || ready.exists()
            || child.try_status().is_some()),
        "the relay did not start"
    );
    assert!(child.try_status().is_none(), "the relay exited at once");
    child
}

/// An actor host behind 100 ms of delay each way and 5% loss (each lost chunk held back 200 ms,
/// as a TCP retransmission would stall the stream): the run completes, the host contributes,
/// and every transition is received, dropped or unacknowledged by count.
#[test]
fn a_slow_lossy_link_completes_the_run_and_every_transition_is_accounted_for() {
    let _cores = shared_cores();
    let Some(h) = hosts("lossy", 1) else { return };
    let wd = Watchdog::new("slow_lossy_link", Duration::from_secs(300));
    let dir = TempDir::new("multihost-lossy");
    let (lrun, a1) = (dir.path().join("l"), dir.path().join("a1"));
    let (port, relay_port) = (7447, 7550);
    let _relay = chaos_relay(
        &wd,
        &h,
        1,
        relay_port,
        port,
        &dir.path().join("relay-ready"),
        &["--delay-ms", "100", "--loss", "0.05", "--seed", "7"],
    );
    // No actor on the learner host: the run's env steps all come over the slow link, so it
    // cannot end before the actor host (whose handshake takes many slow round trips) joined.
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &["--actors", "0", "--set", "run.max_env_steps=30000"],
    );
    let j1 = actor_host(&wd, &h, 1, &a1, relay_port, 1);
    assert_success(
        &learner.wait_output(Duration::from_secs(240)),
        "learner host",
    );
    assert_success(&j1.wait_output(Duration::from_secs(90)), "actor host 1");
    let s = reconcile(&lrun, &[a1.as_path()]);
    let from_1 = s["bridge"]["hosts"]["1"]["transitions"]
        .as_f64()
        .unwrap_or(0.0);
    assert!(
        from_1 > 1000.0,
        "the lossy host contributed {from_1}: {s:#}"
    );
}

/// A 30 s partition between an actor host and the learner host, then the link heals: the host
/// is shown gone, rejoins as itself and contributes again, the run completes, and every
/// transition is accounted for.
#[test]
fn a_30_second_partition_heals_and_the_host_rejoins_as_itself() {
    let _cores = shared_cores();
    let Some(h) = hosts("part", 1) else { return };
    let wd = Watchdog::new("partition_heals", Duration::from_secs(360));
    let dir = TempDir::new("multihost-partition");
    let (lrun, a1) = (dir.path().join("l"), dir.path().join("a1"));
    let (port, relay_port) = (7447, 7551);
    let cut = dir.path().join("cut");
    let _relay = chaos_relay(
        &wd,
        &h,
        1,
        relay_port,
        port,
        &dir.path().join("relay-ready"),
        &["--cut-file", &cut.display().to_string()],
    );
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &["--actors", "1", "--set", "run.max_seconds=300"],
    );
    let j1 = actor_host(&wd, &h, 1, &a1, relay_port, 1);
    assert!(
        eventually(Duration::from_secs(90), || relayed_from(&lrun, 1) > 500.0),
        "the host never contributed: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    let host_field = |f: &str| {
        read_json(&lrun.join("bridge.json"))["hosts"]["1"][f]
            .as_u64()
            .unwrap_or(0)
    };
    let (gone_before, joined_before) = (host_field("gone"), host_field("joined"));
    std::fs::write(&cut, b"").unwrap();
    std::thread::sleep(Duration::from_secs(30));
    assert!(
        host_field("gone") > gone_before,
        "the host was not shown gone during the partition: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    let during = relayed_from(&lrun, 1);
    std::fs::remove_file(&cut).unwrap();
    assert!(
        eventually(Duration::from_secs(90), || relayed_from(&lrun, 1)
            > during + 500.0),
        "the host did not contribute again after the link healed: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    assert!(host_field("joined") > joined_before, "it did not rejoin");
    assert_eq!(
        read_json(&a1.join("join.json"))["host"].as_u64(),
        Some(1),
        "it rejoined as another host"
    );
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
    assert_success(&j1.wait_output(Duration::from_secs(90)), "actor host 1");
    reconcile(&lrun, &[a1.as_path()]);
}

/// The run ends while an actor host is cut off, so the stop cannot reach it: once the learner
/// host has been gone for the host's `--learner-gone-timeout-s` it stops its actors and exits
/// non-zero, saying why, instead of waiting for ever; its actors' transitions are still all
/// accounted for.
#[test]
fn a_host_cut_off_when_the_run_ends_gives_up_after_its_timeout() {
    let _cores = shared_cores();
    let Some(h) = hosts("orphan", 1) else { return };
    let wd = Watchdog::new("orphan", Duration::from_secs(240));
    let dir = TempDir::new("multihost-orphan");
    let (lrun, a1) = (dir.path().join("l"), dir.path().join("a1"));
    let (port, relay_port) = (7447, 7552);
    let cut = dir.path().join("cut");
    let _relay = chaos_relay(
        &wd,
        &h,
        1,
        relay_port,
        port,
        &dir.path().join("relay-ready"),
        &["--cut-file", &cut.display().to_string()],
    );
    let learner = learner_host(
        &wd,
        &h,
        &lrun,
        port,
        &["--actors", "1", "--set", "run.max_seconds=300"],
    );
    let j1 = actor_host_with(
        &wd,
        &h,
        1,
        &a1,
        relay_port,
        1,
        &["--learner-gone-timeout-s", "5"],
    );
    assert!(
        eventually(Duration::from_secs(90), || relayed_from(&lrun, 1) > 500.0),
        "the host never contributed: {:?}",
        std::fs::read_to_string(lrun.join("bridge.json"))
    );
    std::fs::write(&cut, b"").unwrap();
    learner.signal(libc::SIGINT);
    assert_success(
        &learner.wait_output(Duration::from_secs(120)),
        "learner host",
    );
    // The link's lease (10 s) runs out, then the 5 s: well inside this wait.
    let out = j1.wait_output(Duration::from_secs(90));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the cut-off host exited 0:\n{err}");
    assert!(
        err.contains("gone for 5 s (--learner-gone-timeout-s)"),
        "the host did not say why it gave up:\n{err}"
    );
    assert_eq!(read_json(&a1.join("summary.json"))["failed"], true);
    reconcile(&lrun, &[a1.as_path()]);
}
