//! Multi-process tests of the iceoryx2 protocol: real `iox-peer` processes, a unique run prefix
//! and temp dir per test, deadline waits and a watchdog so a hang fails instead of blocking CI.

use navfleet_tests::{assert_success, parse_kv, KillOnDrop, TempDir, TestPrefix, Watchdog};
use proptest::prelude::{Strategy, TestCaseError};
use proptest::{prop_assert, prop_assert_eq};
use std::process::Command;
use std::time::{Duration, Instant};

const PEER: &str = env!("CARGO_BIN_EXE_iox-peer");
const WAIT: Duration = Duration::from_secs(60);

fn peer(prefix: &str, args: &[&str]) -> Command {
    let mut c = Command::new(PEER);
    c.arg("--prefix").arg(prefix).args(args);
    c
}

fn spawn(wd: &Watchdog, name: &str, prefix: &str, args: &[&str]) -> KillOnDrop {
    let child = KillOnDrop::spawn(name, &mut peer(prefix, args));
    wd.watch(&child);
    child
}

fn num(map: &std::collections::HashMap<String, String>, k: &str) -> u64 {
    map.get(k)
        .unwrap_or_else(|| panic!("missing {k} in {map:?}"))
        .parse()
        .unwrap_or_else(|e| panic!("{k}: {e}"))
}

fn wait_file(path: &std::path::Path, child: &mut KillOnDrop) {
    let start = Instant::now();
    while !path.exists() {
        if let Some(s) = child.try_status() {
            panic!("{} exited early with {s}", child.name);
        }
        assert!(
            start.elapsed() < WAIT,
            "watchdog: {} never became ready",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Runs one learner peer and `n` actor peers; returns the learner's and the actors' results.
#[allow(clippy::type_complexity)]
fn exchange(
    wd: &Watchdog,
    prefix: &str,
    dir: &TempDir,
    n: u32,
    actor_args: &[&str],
    learner_args: &[&str],
) -> (
    std::collections::HashMap<String, String>,
    Vec<std::collections::HashMap<String, String>>,
) {
    let done = dir.path().join(format!("{prefix}done"));
    let done_s = done.to_string_lossy().to_string();
    let mut largs = vec!["learner", "--done-file", &done_s];
    largs.extend_from_slice(learner_args);
    let learner = spawn(wd, "learner", prefix, &largs);
    let ids: Vec<String> = (0..n).map(|i| i.to_string()).collect();
    let actors: Vec<KillOnDrop> = ids
        .iter()
        .map(|id| {
            let mut a = vec!["actor", "--actor-id", id.as_str()];
            a.extend_from_slice(actor_args);
            spawn(wd, &format!("actor {id}"), prefix, &a)
        })
        .collect();
    let actor_results: Vec<_> = actors
        .into_iter()
        .map(|a| {
            let name = a.name.clone();
            let out = a.wait_output(WAIT);
            assert_success(&out, &name);
            parse_kv(&out.stdout, "RESULT")
        })
        .collect();
    std::fs::write(&done, b"").unwrap();
    let out = learner.wait_output(WAIT);
    assert_success(&out, "learner");
    (parse_kv(&out.stdout, "RESULT"), actor_results)
}

#[test]
fn several_publishers_deliver_every_transition_exactly_once() {
    let wd = Watchdog::new("several_publishers", Duration::from_secs(120));
    let dir = TempDir::new("exactly-once");
    let prefix = TestPrefix::new("once");
    let (l, actors) = exchange(
        &wd,
        &prefix,
        &dir,
        3,
        &["--batches", "300", "--batch-len", "50"],
        &[],
    );
    let mut delivered = 0;
    for (i, a) in actors.iter().enumerate() {
        let (p, d, x) = (num(a, "produced"), num(a, "delivered"), num(a, "dropped"));
        assert_eq!(p, 300 * 50);
        assert_eq!(
            num(a, "unacknowledged"),
            0,
            "actor {i}: the learner did not receipt everything"
        );
        assert_eq!(p, d + x, "actor {i}: produced != delivered + dropped");
        assert_eq!(
            num(&l, &format!("a{i}")),
            d,
            "actor {i}: received != delivered"
        );
        delivered += d;
    }
    assert_eq!(num(&l, "total"), delivered);
    assert_eq!(
        num(&l, "bad"),
        0,
        "duplicated, reordered or corrupted transitions"
    );
    assert_eq!(num(&l, "refused"), 0);
}

#[test]
fn a_slow_learner_causes_counted_drops_never_silent_loss() {
    let wd = Watchdog::new("slow_learner", Duration::from_secs(120));
    let dir = TempDir::new("drops");
    let prefix = TestPrefix::new("drops");
    let (l, actors) = exchange(
        &wd,
        &prefix,
        &dir,
        2,
        &["--batches", "400", "--send-timeout-ms", "1"],
        &["--slow-us", "20000"],
    );
    let mut dropped = 0;
    let mut dropped_batches = 0;
    for (i, a) in actors.iter().enumerate() {
        let (p, d, x) = (num(a, "produced"), num(a, "delivered"), num(a, "dropped"));
        assert_eq!(p, d + x, "actor {i}: produced != delivered + dropped");
        assert_eq!(
            num(&l, &format!("a{i}")),
            d,
            "actor {i}: received != delivered"
        );
        dropped += x;
        dropped_batches += num(a, "dropped_batches");
    }
    assert!(
        dropped > 0,
        "the learner was slow on purpose: drops were expected and must be counted"
    );
    // The receiver sees the dropped batches as sequence gaps (all but trailing ones).
    assert!(num(&l, "missing_batches") <= dropped_batches);
    assert_eq!(num(&l, "bad"), 0);
}

#[test]
fn a_late_subscriber_gets_the_latest_weights_at_once() {
    let wd = Watchdog::new("late_weights", Duration::from_secs(60));
    let dir = TempDir::new("weights");
    let prefix = TestPrefix::new("weights");
    let published = dir.path().join("published");
    let mut publisher = spawn(
        &wd,
        "weights publisher",
        &prefix,
        &[
            "weights-pub",
            "--n-params",
            "262144",
            "--count",
            "5",
            "--linger-ms",
            "20000",
            "--published-file",
            &published.to_string_lossy(),
        ],
    );
    wait_file(&published, &mut publisher);
    let sub = spawn(
        &wd,
        "late subscriber",
        &prefix,
        &[
            "weights-sub",
            "--n-params",
            "262144",
            "--until-version",
            "5",
            "--timeout-s",
            "20",
        ],
    );
    let out = sub.wait_output(WAIT);
    assert_success(&out, "late subscriber");
    let text = String::from_utf8_lossy(&out.stdout);
    let first = text
        .lines()
        .find(|l| l.starts_with("SEEN"))
        .expect("a SEEN line");
    assert!(
        first.starts_with("SEEN version=5 ") && first.ends_with("intact=1"),
        "the first weights a late subscriber sees must be the latest, intact: {first}"
    );
    drop(publisher);
}

/// Starts a learner peer with `learner_args`, lets a joiner with `join_args` try to join, and
/// asserts that the joiner exits with code 2 naming the learner's pid and `mismatch` (the text
/// after "learner (pid N) ").
fn assert_join_refused(
    tag: &'static str,
    learner_args: &[&str],
    join_args: &[&str],
    what: &str,
    mismatch: &str,
) {
    let wd = Watchdog::new(tag, Duration::from_secs(60));
    let prefix = TestPrefix::new(tag);
    let dir = TempDir::new(tag);
    let done = dir.path().join("done");
    let done_s = done.to_string_lossy().to_string();
    let mut largs = vec!["learner", "--done-file", &done_s];
    largs.extend_from_slice(learner_args);
    let learner = spawn(&wd, "learner", &prefix, &largs);
    let mut jargs = vec!["join"];
    jargs.extend_from_slice(join_args);
    let out = spawn(&wd, "joiner", &prefix, &jargs).wait_output(WAIT);
    assert_eq!(
        out.status.code(),
        Some(2),
        "a mismatched actor must exit non-zero"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    let want = format!(
        "{what} mismatch: learner (pid {}) {mismatch}",
        learner.pid()
    );
    assert!(
        err.contains(&want),
        "stderr should contain {want:?}, got:\n{err}"
    );
    std::fs::write(&done, b"").unwrap();
    assert_success(&learner.wait_output(WAIT), "learner");
}

#[test]
fn a_peer_with_another_protocol_version_is_refused_by_name() {
    assert_join_refused(
        "version",
        &["--announce-version", "999"],
        &[],
        "protocol version",
        &format!(
            "has 999, this actor has {}",
            navfleet_protocol::PROTOCOL_VERSION
        ),
    );
}

#[test]
fn a_peer_with_another_observation_size_is_refused_by_name() {
    assert_join_refused(
        "obsdim",
        &["--obs-dim", "20"],
        &["--obs-dim", "12"],
        "observation size",
        "has 20, this actor has 12",
    );
}

#[test]
fn the_learner_refuses_and_counts_batches_of_another_protocol_version() {
    let wd = Watchdog::new("learner_refuses", Duration::from_secs(60));
    let dir = TempDir::new("refuse");
    let prefix = TestPrefix::new("refuse");
    let (l, actors) = exchange(
        &wd,
        &prefix,
        &dir,
        1,
        &["--batches", "10", "--header-version", "9"],
        &[],
    );
    assert_eq!(num(&actors[0], "delivered"), 640);
    assert_eq!(num(&l, "total"), 0, "foreign batches must not be accepted");
    assert_eq!(num(&l, "refused"), 640);
    assert_eq!(num(&l, "refused_batches"), 10);
}

#[test]
fn two_prefixes_never_see_each_other() {
    let wd = Watchdog::new("isolation", Duration::from_secs(120));
    let dir = TempDir::new("iso");
    let a = TestPrefix::new("isoA");
    let b = TestPrefix::new("isoB");
    // A joiner on prefix B finds no learner while a learner runs on prefix A.
    let done_a = dir.path().join("doneA");
    let learner_a = spawn(
        &wd,
        "learner A",
        &a,
        &["learner", "--done-file", &done_a.to_string_lossy()],
    );
    let out = spawn(&wd, "joiner B", &b, &["join", "--timeout-ms", "300"]).wait_output(WAIT);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr)
        .contains(&format!("no learner announced run prefix \"{b}\"")));
    std::fs::write(&done_a, b"").unwrap();
    assert_success(&learner_a.wait_output(WAIT), "learner A");
    // Two complete runs at once, same service names, different config hashes: each learner
    // gets exactly its own actors' transitions and refuses nothing.
    let (ra, rb) = std::thread::scope(|s| {
        let ha = s.spawn(|| {
            exchange(
                &wd,
                &a,
                &dir,
                2,
                &["--batches", "50", "--config-hash", "1"],
                &["--config-hash", "1"],
            )
        });
        let hb = s.spawn(|| {
            exchange(
                &wd,
                &b,
                &dir,
                2,
                &["--batches", "70", "--config-hash", "2"],
                &["--config-hash", "2"],
            )
        });
        (ha.join().unwrap(), hb.join().unwrap())
    });
    assert_eq!(num(&ra.0, "total"), 2 * 50 * 64);
    assert_eq!(num(&rb.0, "total"), 2 * 70 * 64);
    assert_eq!(num(&ra.0, "refused") + num(&rb.0, "refused"), 0);
}

#[test]
fn a_sigkilled_process_leaves_nothing_that_blocks_the_next_run() {
    let wd = Watchdog::new("sigkill", Duration::from_secs(120));
    let dir = TempDir::new("kill");
    let prefix = TestPrefix::new("kill");
    let ready = dir.path().join("ready");
    let mut holder = spawn(
        &wd,
        "holder",
        &prefix,
        &["hold", "--ready-file", &ready.to_string_lossy()],
    );
    wait_file(&ready, &mut holder);
    assert!(
        !navfleet_protocol::leftover_files(&prefix).is_empty(),
        "the holder should own shared-memory resources"
    );
    holder.signal(libc::SIGKILL);
    let out = holder.wait_output(WAIT);
    assert!(!out.status.success());
    // The next run with the same prefix (same service names, same settings) works in full.
    let (l, actors) = exchange(&wd, &prefix, &dir, 2, &["--batches", "100"], &[]);
    assert_eq!(num(&l, "total"), 2 * 100 * 64);
    for a in &actors {
        assert_eq!(num(a, "dropped"), 0);
    }
    // And once everything has exited, no resource of the run is left behind.
    let left = navfleet_protocol::leftover_files(&prefix);
    assert!(
        left.is_empty(),
        "leftover iceoryx2 files after the run: {left:?}"
    );
}

/// Who a kill schedule kills: the learner (a new one is started at once, as the launcher
/// restarts it) or actor `i` (a new process of the same id replaces it).
#[derive(Debug, Clone, Copy)]
enum Victim {
    Learner,
    Actor(u32),
}

/// One schedule: after every actor and the first learner started, each `(delay, victim)` in
/// turn. Every actor process that runs to its end must account for every transition it
/// produced as delivered or dropped, whoever was killed around it. From an actor id that was
/// never killed the last learner received exactly what was delivered if no learner was killed,
/// and no more than that if one was; nothing it took may be duplicated or corrupted.
fn accounting_under(kills: &[(u64, Victim)], actors: u32) -> Result<(), TestCaseError> {
    let wd = Watchdog::new("accounting_under_kills", Duration::from_secs(300));
    let dir = TempDir::new("killsched");
    let prefix = TestPrefix::new("ksched");
    let done = dir.path().join("done");
    let done_s = done.to_string_lossy().to_string();
    let learner_args = ["learner", "--done-file", done_s.as_str()];
    let actor = |id: u32| {
        let ids = id.to_string();
        spawn(
            &wd,
            &format!("actor {id}"),
            &prefix,
            &[
                "actor",
                "--actor-id",
                &ids,
                "--batches",
                "150",
                "--batch-len",
                "16",
                "--send-timeout-ms",
                "20",
            ],
        )
    };
    let mut learner = spawn(&wd, "learner", &prefix, &learner_args);
    let mut running: Vec<KillOnDrop> = (0..actors).map(actor).collect();
    let mut finished = Vec::new();
    let mut killed_actor = vec![false; actors as usize];
    let mut killed_learner = false;
    for &(delay, victim) in kills {
        std::thread::sleep(Duration::from_millis(delay));
        match victim {
            Victim::Learner => {
                learner.signal(libc::SIGKILL);
                let _ = learner.wait_output(WAIT);
                killed_learner = true;
                learner = spawn(&wd, "learner", &prefix, &learner_args);
            }
            Victim::Actor(i) => {
                let i = i % actors;
                killed_actor[i as usize] = true;
                let a = &mut running[i as usize];
                if a.try_status().is_none() {
                    a.signal(libc::SIGKILL);
                }
                let old = std::mem::replace(a, actor(i));
                let out = old.wait_output(WAIT);
                // An actor that had finished before the kill still reports.
                if out.status.success() {
                    finished.push((i, parse_kv(&out.stdout, "RESULT")));
                }
            }
        }
    }
    for (i, a) in running.into_iter().enumerate() {
        let name = a.name.clone();
        let out = a.wait_output(WAIT);
        assert_success(&out, &name);
        finished.push((i as u32, parse_kv(&out.stdout, "RESULT")));
    }
    std::fs::write(&done, b"").unwrap();
    let out = learner.wait_output(WAIT);
    assert_success(&out, "learner");
    let l = parse_kv(&out.stdout, "RESULT");
    for (i, a) in &finished {
        let (p, d, x) = (num(a, "produced"), num(a, "delivered"), num(a, "dropped"));
        prop_assert_eq!(p, 150 * 16, "actor {}: {:?}", i, a);
        prop_assert_eq!(p, d + x, "actor {}: produced != delivered + dropped", i);
        if !killed_actor[*i as usize] {
            let got = l
                .get(&format!("a{i}"))
                .map_or(0, |v| v.parse::<u64>().unwrap());
            if killed_learner {
                prop_assert!(
                    got <= d,
                    "actor {}: the learner received {} of {} delivered",
                    i,
                    got,
                    d
                );
            } else {
                prop_assert_eq!(got, d, "actor {}: received != delivered", i);
            }
        }
    }
    prop_assert_eq!(
        num(&l, "bad"),
        0,
        "duplicated, reordered or corrupted transitions"
    );
    Ok(())
}

proptest::proptest! {
    // Each case spawns real processes (a few seconds): few cases, no persistence file.
    #![proptest_config(proptest::prelude::ProptestConfig {
        cases: 4,
        failure_persistence: None,
        ..proptest::prelude::ProptestConfig::default()
    })]

    #[test]
    fn every_transition_is_delivered_or_counted_dropped_under_random_kill_schedules(
        kills in proptest::collection::vec(
            (20u64..300, proptest::prop_oneof![
                proptest::prelude::Just(Victim::Learner),
                (0u32..3).prop_map(Victim::Actor),
            ]),
            0..4,
        ),
        actors in 1u32..=3,
    ) {
        accounting_under(&kills, actors)?;
    }
}
