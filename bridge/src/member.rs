//! An actor host's bridge (`bridge member`): joins the learner host (handshake: the run's config
//! and this host's actor ids, written into the local run directory for the launcher), stands in
//! for the learner on this host (it republishes the run announcement with its own pid, the pace,
//! weights and receipts), and forwards this host's transitions and actor counters.
//!
//! Transitions leave only while the learner host's bridge is matched; while it is not (link
//! down, learner host gone), they stay in iceoryx2's queues and the actors' own retry-then-count
//! rule applies. Frames put just before a link dies are lost in flight: the learner host counts
//! them as sequence gaps, the actors as unacknowledged.

use crate::frame::{self, Kind, Outgoing, Shapes};
use crate::join::{JoinReply, JoinRequest};
use crate::link::{self, Role, Security};
use crate::stats::{write_atomic, write_json, HostStats};
use anyhow::{bail, Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_protocol::{self as proto, role, Ipc, Limits, RunInfo, PROTOCOL_VERSION};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// `bridge member` options.
#[derive(Debug, Clone)]
pub struct MemberOptions {
    /// The learner host's endpoint (`tls/10.0.0.1:7447`).
    pub connect: String,
    /// TLS or plain TCP.
    pub security: Security,
    /// This host's run directory: `config.toml`, `join.json` and `bridge.json` are written here.
    pub run_dir: PathBuf,
    /// This host's iceoryx2 run prefix.
    pub prefix: String,
    /// This host's name (the key of its allocation on the learner host).
    pub name: String,
    /// Actors this host runs.
    pub actors: u32,
    /// How long to keep trying to reach the learner host.
    pub join_timeout: Duration,
    /// How long the learner host may be gone after the join before this host gives up.
    pub learner_gone_timeout: Duration,
    /// zenoh's `wait_before_close` for `Block` streams, ms.
    pub close_after_ms: u64,
    /// The protocol version this host announces in the handshake: `PROTOCOL_VERSION`, except in
    /// the test of the learner host's refusal of another version.
    pub protocol_version: u32,
    /// This host's actors run `--synthetic` (said in the handshake: only a bench run takes them).
    pub synthetic: bool,
}

/// What `join.json` says: this host's place in the run.
#[derive(Debug, Clone, Serialize)]
pub struct Joined {
    /// Host id.
    pub host: u32,
    /// Actor ids to start.
    pub actor_ids: Vec<u32>,
    /// The run id.
    pub run: u64,
}

/// The learner host's refusal of this host, or a mismatch found here: the run cannot go on.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

/// The learner host was gone longer than `MemberOptions::learner_gone_timeout`: it may have
/// ended the run while the link was down (its stop never arrived) or died for good; waiting
/// longer would keep this host's actors stepping for nobody.
#[derive(Debug, thiserror::Error)]
#[error("the learner host has been gone for {0:.0} s (--learner-gone-timeout-s); giving up")]
pub struct LearnerGone(pub f64);

/// Asks the learner host to join, until `timeout` (the link may not be up yet).
fn handshake(session: &zenoh::Session, opts: &MemberOptions) -> Result<(JoinReply, RunConfig)> {
    let req = JoinRequest {
        protocol_version: opts.protocol_version,
        wire_version: frame::WIRE_VERSION,
        name: opts.name.clone(),
        actors: opts.actors,
        synthetic: opts.synthetic,
    };
    let body = serde_json::to_vec(&req).expect("a request serialises");
    let start = Instant::now();
    loop {
        let replies = session
            .get(link::join_key())
            .payload(body.clone())
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(|e| anyhow::anyhow!("sending the join request: {e}"))?;
        // The first reply decides (one learner host answers).
        if let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => {
                    return crate::join::check_reply(&sample.payload().to_bytes(), opts.actors)
                        .map_err(|why| Refused(why).into());
                }
                Err(e) => {
                    let why = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                    return Err(Refused(format!(
                        "the learner host at {} refused this host: {why}",
                        opts.connect
                    ))
                    .into());
                }
            }
        }
        if start.elapsed() >= opts.join_timeout {
            bail!(
                "no learner host answered at {} within {:.0} s (is `launcher train --listen` running there, and do the certificates match?)",
                opts.connect,
                opts.join_timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// Runs an actor host's bridge until the learner host says the run is over, or a signal.
pub fn run(opts: MemberOptions) -> Result<()> {
    let zcfg = link::config(
        Role::Connect,
        &opts.connect,
        &opts.security,
        opts.close_after_ms,
    )?;
    let session = zenoh::open(zcfg)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the zenoh session to {}: {e}", opts.connect))?;
    let (reply, cfg) = handshake(&session, &opts)?;
    // The config as the learner resolved it (checked by the handshake): this host's processes
    // read it from the run directory.
    let cfg_path = opts.run_dir.join("config.toml");
    write_atomic(&cfg_path, reply.config_toml.as_bytes())
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    let joined = Joined {
        host: reply.host,
        actor_ids: reply.actor_ids.clone(),
        run: reply.run,
    };
    write_json(&opts.run_dir.join("join.json"), &joined).context("writing join.json")?;
    let host = reply.host;
    let run_id = reply.run;
    let _token = session
        .liveliness()
        .declare_token(link::alive(host))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring presence: {e}"))?;
    let learner_present = Arc::new(AtomicBool::new(true));
    let _presence = {
        let flag = Arc::clone(&learner_present);
        session
            .liveliness()
            .declare_subscriber(link::alive(0))
            .callback(move |s| {
                let put = s.kind() == zenoh::sample::SampleKind::Put;
                if flag.swap(put, Ordering::Relaxed) != put {
                    navfleet_core::elog!(
                        "bridge: the learner host is {}",
                        if put {
                            "back"
                        } else {
                            "gone (its lease ran out or its bridge closed)"
                        }
                    );
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("watching the learner host's presence: {e}"))?
    };
    // Learner host -> this host: latest-wins data, so a full queue drops (and counts).
    let (down_tx, down_rx) = mpsc::sync_channel::<Vec<u8>>(256);
    let down_dropped = Arc::new(AtomicU64::new(0));
    let _down = {
        let dropped = Arc::clone(&down_dropped);
        session
            .declare_subscriber(format!("{}/down/*", link::ROOT))
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes().into_owned();
                // The run's end is never dropped here: it waits for room (the main loop drains
                // the queue continually), whatever else is latest-wins.
                if bytes.get(6) == Some(&(Kind::Stop as u8)) {
                    let _ = down_tx.send(bytes);
                } else if let Err(TrySendError::Full(_)) = down_tx.try_send(bytes) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to the learner host: {e}"))?
    };
    // This host -> learner host: transitions on their own thread (a `Block` put may wait for
    // `wait_before_close` on a stuck link without holding up the weights coming in).
    let pub_t = link::publisher(&session, link::up_transitions(host), link::TRANSITIONS)
        .map_err(|e| anyhow::anyhow!("declaring the transitions publisher: {e}"))?;
    let pub_c = link::publisher(&session, link::up_counters(host), link::COUNTERS)
        .map_err(|e| anyhow::anyhow!("declaring the counters publisher: {e}"))?;
    let (up_tx, up_rx) = mpsc::sync_channel::<(Vec<u8>, u64)>(32);
    let sent = Arc::new(AtomicU64::new(0));
    let lost = Arc::new(AtomicU64::new(0));
    let sender = {
        let (sent, lost) = (Arc::clone(&sent), Arc::clone(&lost));
        std::thread::Builder::new()
            .name("bridge-up".into())
            .spawn(move || {
                for (f, n) in up_rx {
                    match pub_t.put(f).wait() {
                        Ok(()) => sent.fetch_add(n, Ordering::Relaxed),
                        Err(_) => lost.fetch_add(n, Ordering::Relaxed),
                    };
                }
                pub_t
            })
            .context("starting the sender thread")?
    };
    let limits = Limits::with_max_actors(cfg.run.max_actors as usize);
    let node =
        proto::create_node::<Ipc>(&opts.prefix, "bridge").context("creating iceoryx2 node")?;
    let mut tap = proto::TransitionTap::<Ipc>::new(&node, &limits)?;
    let pace_pub = proto::PacePublisher::<Ipc>::new(&node, &limits)?;
    let acks_relay = proto::AcksRelay::<Ipc>::new(&node, &limits)?;
    let mut counters = proto::CountersReader::<Ipc>::new(&node, &limits)?;
    let mut weights_pub: Option<proto::WeightsPublisher<Ipc>> = None;
    let mut announcer: Option<proto::RunAnnouncer<Ipc>> = None;
    let mut shapes: Option<Shapes> = None;
    let mut stats = HostStats {
        present: true,
        ..Default::default()
    };
    let mut out = Outgoing::new(host, run_id);
    let mut latency = Latency::default();
    let mut pending: Option<(Vec<u8>, u64)> = None;
    let mut last_counters = Instant::now();
    let mut last_stats = Instant::now();
    let mut ended = false;
    let stats_path = opts.run_dir.join("bridge.json");
    let save = |stats: &HostStats, ended: bool, latency: &Latency, shapes: Option<Shapes>| {
        let n_params = shapes.map_or(0, |s| s.n_params);
        write_json(
            &stats_path,
            &MemberStats::of(stats, &sent, ended, latency, n_params),
        )
        .context("writing bridge.json")
    };
    navfleet_core::elog!(
        "bridge: joined the run at {} as host {host} ({:?}), actor ids {:?}",
        opts.connect,
        opts.name,
        reply.actor_ids
    );
    let mut gone_since: Option<Instant> = None;
    while !ended && !navfleet_core::signals::stop_requested() {
        let mut busy = false;
        if learner_present.load(Ordering::Relaxed) {
            gone_since = None;
        } else if gone_since.get_or_insert_with(Instant::now).elapsed() > opts.learner_gone_timeout
        {
            stats.lost = lost.load(Ordering::Relaxed);
            save(&stats, ended, &latency, shapes)?;
            return Err(LearnerGone(opts.learner_gone_timeout.as_secs_f64()).into());
        }
        for f in down_rx.try_iter().take(64) {
            busy = true;
            stats.frames_in += 1;
            stats.bytes_in += f.len() as u64;
            let (h, body) = match frame::decode(&f, run_id, PROTOCOL_VERSION) {
                Ok(x) => x,
                Err(e) => {
                    stats.refuse(&e.to_string());
                    continue;
                }
            };
            match h.kind {
                Kind::RunInfo => match frame::fixed::<RunInfo>(body, Kind::RunInfo) {
                    Ok(mut info) if frame::run_id(&info) == run_id => {
                        // This bridge is the learner's stand-in here: actors watch its pid.
                        info.learner_pid = std::process::id();
                        let newer = announcer
                            .as_ref()
                            .is_none_or(|a| a.info().incarnation != info.incarnation);
                        if newer {
                            // Frees the publisher slot before the new announcement takes one.
                            drop(announcer.take());
                            announcer = Some(proto::RunAnnouncer::new(&node, &limits, info)?);
                            shapes = Some(Shapes {
                                obs_dim: info.obs_dim,
                                n_params: info.n_params,
                                max_actors: cfg.run.max_actors,
                            });
                            if weights_pub.is_none() {
                                weights_pub = Some(proto::WeightsPublisher::new(
                                    &node,
                                    &limits,
                                    info.n_params as usize,
                                )?);
                            }
                        }
                    }
                    Ok(_) => stats.refuse("run_info of another run"),
                    Err(e) => stats.refuse(&e.to_string()),
                },
                Kind::Pace => match frame::pace(body) {
                    Ok(p) => pace_pub.publish(p)?,
                    Err(e) => stats.refuse(&e.to_string()),
                },
                Kind::Acks => match frame::acks(body) {
                    Ok(a) => acks_relay.publish(a)?,
                    Err(e) => stats.refuse(&e.to_string()),
                },
                Kind::Weights => match (&shapes, &weights_pub) {
                    (Some(s), Some(w)) => match frame::weights(body, s) {
                        Ok((wh, params)) => {
                            // One clock on both ends only in tests and benchmarks on one
                            // machine; across real hosts this includes their clock offset.
                            latency.see(&wh, proto::unix_ns());
                            w.relay(wh, &params)?
                        }
                        Err(e) => stats.refuse(&e.to_string()),
                    },
                    _ => stats.refuse("weights before the run announcement"),
                },
                Kind::Stop => match frame::stop(body) {
                    Ok(()) => ended = true,
                    Err(e) => stats.refuse(&e.to_string()),
                },
                other => stats.refuse(&format!("{} frame from the learner host", other.name())),
            }
        }
        if let Some(a) = &announcer {
            a.tick();
        }
        // Transitions: only while the learner host is there; otherwise they wait in iceoryx2.
        if learner_present.load(Ordering::Relaxed) {
            loop {
                if let Some((f, n)) = pending.take() {
                    match up_tx.try_send((f, n)) {
                        Ok(()) => {
                            stats.frames_out += 1;
                            busy = true;
                        }
                        Err(TrySendError::Full(x)) => {
                            pending = Some(x);
                            break;
                        }
                        Err(TrySendError::Disconnected(_)) => bail!("the sender thread ended"),
                    }
                }
                let mut next = None;
                tap.drain(1, |h, p| {
                    next = Some((
                        out.frame(
                            Kind::Transitions,
                            &[frame::record_bytes(h), frame::float_bytes(p)],
                        ),
                        h.len as u64,
                    ));
                })?;
                match next {
                    Some((f, n)) => {
                        stats.batches += 1;
                        stats.transitions += n;
                        pending = Some((f, n));
                    }
                    None => break,
                }
            }
        }
        if last_counters.elapsed() >= Duration::from_millis(500) {
            last_counters = Instant::now();
            for c in counters.poll()? {
                if c.role == role::ACTOR && reply.actor_ids.contains(&c.id) {
                    let _ = pub_c
                        .put(out.frame(Kind::Counters, &[frame::record_bytes(&c)]))
                        .wait();
                }
            }
        }
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = Instant::now();
            stats.present = learner_present.load(Ordering::Relaxed);
            stats.lost = lost.load(Ordering::Relaxed);
            stats.refused.insert(
                "down queue full".into(),
                down_dropped.load(Ordering::Relaxed),
            );
            save(&stats, ended, &latency, shapes)?;
        }
        if !busy {
            let _ = tap.wait(Duration::from_millis(1));
        }
    }
    // Hand the last frames to the sender and let it finish.
    if let Some(x) = pending.take() {
        let _ = up_tx.send(x);
    }
    drop(up_tx);
    let _ = sender.join();
    stats.lost = lost.load(Ordering::Relaxed);
    save(&stats, ended, &latency, shapes)?;
    if ended {
        navfleet_core::elog!("bridge: the learner host ended the run");
    }
    Ok(())
}

/// Weights latency, learner's publication to this bridge's republication: the last 4096
/// versions, each at its first arrival (the learner host's bridge re-sends the newest weights
/// every second; a resend's age is not a latency).
#[derive(Debug, Default)]
struct Latency {
    ns: std::collections::VecDeque<u64>,
    /// (version, published_unix_ns) of the newest weights seen.
    last: Option<(u64, u64)>,
}

impl Latency {
    /// Weights `h` arrived at `now_ns`.
    fn see(&mut self, h: &proto::WeightsHeader, now_ns: u64) {
        let id = (h.version, h.published_unix_ns);
        if self.last == Some(id) {
            return;
        }
        self.last = Some(id);
        let ns = now_ns.saturating_sub(h.published_unix_ns);
        if self.ns.len() == 4096 {
            self.ns.pop_front();
        }
        self.ns.push_back(ns);
    }

    /// (versions, p50 us, p99 us, max us).
    fn summary(&self) -> serde_json::Value {
        if self.ns.is_empty() {
            return serde_json::Value::Null;
        }
        let mut v: Vec<u64> = self.ns.iter().copied().collect();
        v.sort_unstable();
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0;
        serde_json::json!({"versions": v.len(), "p50_us": q(0.5), "p99_us": q(0.99), "max_us": q(1.0)})
    }
}

/// `bridge.json` of an actor host.
#[derive(Debug, Serialize)]
struct MemberStats<'a> {
    #[serde(flatten)]
    link: &'a HostStats,
    /// Transitions handed to zenoh without error.
    sent: u64,
    /// The learner host said the run is over.
    ended: bool,
    /// Weights latency from the learner's publication to this host's republication.
    weights_latency: serde_json::Value,
    /// The policy's parameter count (0 before the run announcement).
    n_params: u64,
}

impl<'a> MemberStats<'a> {
    fn of(
        link: &'a HostStats,
        sent: &AtomicU64,
        ended: bool,
        latency: &Latency,
        n_params: u64,
    ) -> Self {
        Self {
            link,
            sent: sent.load(Ordering::Relaxed),
            ended,
            weights_latency: latency.summary(),
            n_params,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resent_version_is_not_a_latency_sample() {
        let mut l = Latency::default();
        let h = |version, published_unix_ns| proto::WeightsHeader {
            version,
            published_unix_ns,
            ..Default::default()
        };
        l.see(&h(1, 1_000), 3_000);
        // The learner host's bridge re-sends version 1 a second later.
        l.see(&h(1, 1_000), 1_000_003_000);
        l.see(&h(2, 5_000), 9_000);
        let s = l.summary();
        assert_eq!(s["versions"], 2, "{s}");
        assert_eq!(s["max_us"], 4.0, "{s}");
        // A restarted learner may publish the same version number again, later: a new sample.
        l.see(&h(2, 20_000), 21_000);
        assert_eq!(l.summary()["versions"], 3);
    }
}
