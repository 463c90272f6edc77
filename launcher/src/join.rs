//! `launcher join`: an actor host of a run whose learner runs on another host. It starts this
//! host's bridge (`bridge member`, which makes the join handshake and writes the run's resolved
//! config and this host's actor ids into the local run directory), then the actors with those
//! ids, restarts crashed children, prints a status line, and ends when the learner host ends
//! the run (or on Ctrl-C / SIGTERM). Actors talk iceoryx2 to the bridge only.

use crate::secret::RunSecret;
use crate::slot::{Role, Slot, Tended};
use crate::supervise::{append_line, describe, signal, spawn_child_secret, tail, wait_until};
use anyhow::{bail, Context, Result};
use navfleet_core::signals;
use navfleet_protocol::{CountersReader, Ipc};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// `launcher join` options.
#[derive(Debug, Clone)]
pub struct JoinOptions {
    /// The learner host's endpoint (`tls/10.0.0.1:7447`).
    pub endpoint: String,
    /// Actors on this host.
    pub actors: u32,
    /// This host's name on the learner host (default: the hostname).
    pub name: String,
    /// Where this host's run directory is created.
    pub runs_root: PathBuf,
    /// Use exactly this run directory.
    pub run_dir: Option<PathBuf>,
    /// Directory of the `bridge` and `actor` binaries.
    pub bin_dir: PathBuf,
    /// The bridge's link options, passed through (`--tls-ca F`, `--insecure-tcp`, ...).
    pub link_args: Vec<String>,
    /// Seconds to keep trying to reach the learner host.
    pub join_timeout_s: f64,
    /// Seconds the learner host may be gone after the join before this host gives up.
    pub learner_gone_timeout_s: f64,
    /// The actors re-send their first step instead of stepping (benchmarks of the bridges).
    pub synthetic: bool,
}

/// How long actors get to flush and collect their receipts after the run ends.
const ACTOR_STOP_DEADLINE: Duration = Duration::from_secs(15);

/// What this host's run directory says about the join (`join.json`, written by the bridge).
#[derive(Debug, serde::Deserialize)]
struct Joined {
    host: u32,
    actor_ids: Vec<u32>,
}

/// The bridge child and how often it was restarted (the actors are `Slot`s).
struct Kid {
    name: String,
    child: Option<Child>,
    restarts: u32,
}

/// Runs this host's part of the run; returns the exit code (0: the run ended; 2: refused).
pub fn run(opts: &JoinOptions) -> Result<i32> {
    if opts.actors == 0 {
        bail!("--actors {}: must be at least 1", opts.actors);
    }
    if !(1.0..=86_400.0).contains(&opts.learner_gone_timeout_s) {
        bail!(
            "--learner-gone-timeout-s {}: must be between 1 and 86400 seconds",
            opts.learner_gone_timeout_s
        );
    }
    let bridge_bin = opts.bin_dir.join("bridge");
    let actor_bin = opts.bin_dir.join("actor");
    for b in [&bridge_bin, &actor_bin] {
        if !b.exists() {
            bail!(
                "{} not found (build with `cargo build --release --workspace --bins`)",
                b.display()
            );
        }
    }
    signals::install();
    let dir = match &opts.run_dir {
        Some(d) => d.clone(),
        None => opts.runs_root.join(format!(
            "join-{}-{}",
            sanitize(&opts.name),
            navfleet_protocol::unix_ns() / 1_000_000_000
        )),
    };
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let prefix = format!(
        "nf_join_{:08x}_",
        navfleet_core::seed::fnv1a64(
            format!("{}:{}", dir.display(), navfleet_protocol::unix_ns()).as_bytes()
        ) as u32
    );
    let _claim = navfleet_protocol::leftovers::RunClaim::acquire(&prefix)
        .context("claiming this host's iceoryx2 prefix")?;
    let secret = RunSecret::generate()?;
    navfleet_core::elog!(
        "launcher: joining the run at {} as {:?} with {} actors; this host's run directory is {}",
        opts.endpoint,
        opts.name,
        opts.actors,
        dir.display()
    );
    let bridge_args = {
        let mut a: Vec<String> = vec![
            "member".into(),
            "--connect".into(),
            opts.endpoint.clone(),
            "--run-dir".into(),
            dir.display().to_string(),
            "--prefix".into(),
            prefix.clone(),
            "--name".into(),
            opts.name.clone(),
            "--actors".into(),
            opts.actors.to_string(),
            "--join-timeout-s".into(),
            opts.join_timeout_s.to_string(),
            "--learner-gone-timeout-s".into(),
            opts.learner_gone_timeout_s.to_string(),
        ];
        if opts.synthetic {
            a.push("--synthetic".into());
        }
        a.extend(opts.link_args.iter().cloned());
        a
    };
    let spawn_bridge = || spawn_child_secret(&bridge_bin, &bridge_args, &logs, "bridge", &secret);
    let mut bridge = Kid {
        name: "bridge".into(),
        child: Some(spawn_bridge()?),
        restarts: 0,
    };
    // The handshake: join.json appears, or the bridge exits (refused: 2).
    let join_path = dir.join("join.json");
    let start = Instant::now();
    let joined: Joined = loop {
        if let Ok(text) = std::fs::read_to_string(&join_path) {
            break serde_json::from_str(&text).context("reading join.json")?;
        }
        if let Some(st) = bridge
            .child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
        {
            navfleet_core::elog!(
                "launcher: the bridge ended before joining ({}):\n{}",
                describe(&st),
                tail(&logs.join("bridge.err"), 10)
            );
            return Ok(if st.code() == Some(2) { 2 } else { 1 });
        }
        if signals::stop_requested() {
            stop(&mut bridge, Duration::from_secs(2));
            return Ok(1);
        }
        if start.elapsed().as_secs_f64() > opts.join_timeout_s + 10.0 {
            stop(&mut bridge, Duration::from_secs(2));
            bail!(
                "the bridge did not join within {:.0} s",
                opts.join_timeout_s
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    navfleet_core::elog!(
        "launcher: joined as host {} with actor ids {:?}",
        joined.host,
        joined.actor_ids
    );
    let cfg_path = dir.join("config.toml");
    let actor_args = |id: u32, restart: u32| -> Vec<String> {
        let mut args = vec![
            "--config".into(),
            cfg_path.display().to_string(),
            "--prefix".into(),
            prefix.clone(),
            "--actor-id".into(),
            id.to_string(),
            "--restart".into(),
            restart.to_string(),
        ];
        if opts.synthetic {
            args.push("--synthetic".into());
        }
        args
    };
    // The actors are supervised as on the learner host (`crate::slot`): restart backoff and
    // budget (`[supervise]` of the run's config), and the heartbeat watchdog, fed by this
    // host's counters.
    let cfg = navfleet_core::config::RunConfig::load(&cfg_path)
        .with_context(|| format!("the run's config ({})", cfg_path.display()))?;
    let limits = navfleet_protocol::Limits::with_max_actors(cfg.run.max_actors as usize);
    let node = navfleet_protocol::create_node::<Ipc>(&prefix, "launcher")
        .context("creating the launcher's iceoryx2 node")?;
    let mut reader = CountersReader::<Ipc>::new(&node, &limits)
        .context("subscribing to this host's counters")?;
    let spawn_actor = |id: u32, restart: u32| {
        spawn_child_secret(
            &actor_bin,
            &actor_args(id, restart),
            &logs,
            &Role::Actor(id).log_name(),
            &secret,
        )
    };
    let mut actors = Vec::new();
    for &id in &joined.actor_ids {
        actors.push(Slot::new(Role::Actor(id), spawn_actor(id, 0)?));
    }
    let log_tail = |name: &str| tail(&logs.join(name), 20);
    let mut failed = false;
    let stats_path = dir.join("bridge.json");
    let mut last_line = Instant::now();
    let reason = loop {
        if signals::stop_requested() {
            break format!("signal {}", signals::last_signal());
        }
        let stats: serde_json::Value = std::fs::read_to_string(&stats_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        if stats["ended"].as_bool() == Some(true) {
            break "the learner host ended the run".into();
        }
        // A crashed bridge rejoins under the same name (same host id and actor ids).
        if let Some(st) = bridge
            .child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
        {
            if st.code() == Some(0) {
                break "the bridge ended".into();
            }
            // A bridge that gave up on a vanished learner host is not restarted: a new one
            // would only wait for it again.
            if st.code() == Some(3) {
                failed = true;
                break format!(
                    "the learner host was gone for {} s (--learner-gone-timeout-s)",
                    opts.learner_gone_timeout_s
                );
            }
            if bridge.restarts >= 5 {
                break format!("the bridge failed 5 times ({})", describe(&st));
            }
            bridge.restarts += 1;
            navfleet_core::elog!(
                "launcher: the bridge died ({}); restarting it ({} of 5)",
                describe(&st),
                bridge.restarts
            );
            bridge.child = Some(spawn_bridge()?);
        }
        let counters = reader.poll().context("reading this host's counters")?;
        let mut give_up = None;
        for (s, &id) in actors.iter_mut().zip(&joined.actor_ids) {
            s.observe(&counters);
            match s.tend(&cfg.supervise, log_tail, |restart| spawn_actor(id, restart))? {
                Tended::GiveUp(why) => give_up = Some(why),
                // Frees the dead process's ports at once.
                Tended::Died => {
                    let _ = node.try_cleanup_dead_nodes();
                }
                Tended::Quiet | Tended::Restarted => {}
            }
            if let Some(line) = s.obituary.take() {
                append_line(&dir.join("incarnations.jsonl"), &line.to_string())
                    .context("writing incarnations.jsonl")?;
            }
        }
        if let Some(why) = give_up {
            failed = true;
            break why;
        }
        if last_line.elapsed() >= Duration::from_secs(2) {
            last_line = Instant::now();
            navfleet_core::elog!(
                "launcher: host {}: {} transitions sent, learner host {}",
                joined.host,
                stats["sent"].as_u64().unwrap_or(0),
                if stats["present"].as_bool() == Some(false) {
                    "gone"
                } else {
                    "present"
                }
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    navfleet_core::elog!("launcher: stopping ({reason})");
    // Actors first (they flush and wait for their receipts through the bridge), then the bridge.
    for s in &actors {
        if let Some(c) = &s.child {
            signal(c, libc::SIGTERM);
        }
    }
    for s in &mut actors {
        // Signalled above: a second SIGTERM would make it exit at once, without its summary.
        await_exit(&mut s.child, &s.role.name(), ACTOR_STOP_DEADLINE);
    }
    stop(&mut bridge, Duration::from_secs(5));
    // Every iceoryx2 port of this process goes before the run's files are removed.
    drop(reader);
    drop(node);
    let summary = serde_json::json!({
        "reason": reason,
        "failed": failed,
        "host": joined.host,
        "actor_ids": joined.actor_ids,
        "actor_restarts": actors.iter().map(|s| s.restarts).collect::<Vec<_>>(),
        "hung_kills": actors.iter().map(|s| s.hung_kills).collect::<Vec<_>>(),
        "bridge_restarts": bridge.restarts,
        "actor_summaries": crate::supervise::collect_tagged(&logs, "ACTOR_SUMMARY"),
        "bridge": std::fs::read_to_string(&stats_path).ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()),
        "iceoryx2_files_removed": navfleet_protocol::remove_run_files(&prefix),
    });
    crate::rundir::write_atomic(
        &dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    navfleet_core::out!(
        "JOIN run_dir={} host={} reason={reason:?}",
        dir.display(),
        joined.host
    );
    Ok(if failed { 1 } else { 0 })
}

/// SIGTERMs a child and waits up to `deadline`, then kills it.
fn stop(kid: &mut Kid, deadline: Duration) {
    if let Some(c) = kid.child.as_ref() {
        signal(c, libc::SIGTERM);
    }
    await_exit(&mut kid.child, &kid.name, deadline);
}

/// Waits up to `deadline` for a signalled child, then kills it.
fn await_exit(child: &mut Option<Child>, name: &str, deadline: Duration) {
    let Some(c) = child.as_mut() else { return };
    if wait_until(c, deadline).is_none() {
        navfleet_core::elog!("launcher: {name} did not stop; killing it");
        let _ = c.kill();
        let _ = c.wait();
    }
    *child = None;
}

/// A host name as a directory-name part.
fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .take(32)
        .collect()
}

/// This host's name (`/etc/hostname`, else "host").
pub fn default_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "host".into())
}

/// The bridge's link options from the launcher's.
pub fn link_args(
    tls_ca: Option<&Path>,
    tls_cert: Option<&Path>,
    tls_key: Option<&Path>,
    insecure_tcp: bool,
) -> Vec<String> {
    let mut a = Vec::new();
    for (flag, p) in [
        ("--tls-ca", tls_ca),
        ("--tls-cert", tls_cert),
        ("--tls-key", tls_key),
    ] {
        if let Some(p) = p {
            a.push(flag.to_string());
            a.push(p.display().to_string());
        }
    }
    if insecure_tcp {
        a.push("--insecure-tcp".into());
    }
    a
}
