//! The learner host's bridge (`bridge serve`): listens for actor hosts, answers their join
//! handshake, republishes their transitions and counters into this host's iceoryx2 services
//! (after the frame checks, re-signed with this host's key), and sends the learner's run
//! announcement, pace, weights and receipts to every actor host.
//!
//! Threads: zenoh's callbacks only copy a frame into a bounded queue and return; the main thread
//! owns every iceoryx2 port (they are `!Send`). A full queue blocks zenoh's receive path, so a
//! learner that cannot keep up slows the link, then the actor hosts' `Block` puts, then their
//! actors: backpressure end to end, as on one host.

use crate::frame::{self, Kind, Outgoing, Shapes};
use crate::join::{Allocator, JoinReply};
use crate::link::{self, Qos, Role, Security};
use crate::stats::{write_json, HostStats, SeqTrack};
use anyhow::{Context, Result};
use navfleet_protocol::{self as proto, Ipc, Limits, RunInfo, PROTOCOL_VERSION};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// `bridge serve` options.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The run's resolved config file (sent to joining hosts).
    pub config: PathBuf,
    /// iceoryx2 run prefix.
    pub prefix: String,
    /// Endpoint to listen on (`tls/0.0.0.0:7447`).
    pub listen: String,
    /// TLS or plain TCP.
    pub security: Security,
    /// Actor ids `0..local_actors` are this host's.
    pub local_actors: u32,
    /// Where the per-host counts go (JSON, rewritten every second and at exit).
    pub stats: Option<PathBuf>,
    /// How long a batch may wait for the local learner before it is counted dropped.
    pub relay_timeout: Duration,
    /// zenoh's `wait_before_close` for `Block` streams, ms.
    pub close_after_ms: u64,
    /// The run does not train (`launcher bench`): hosts with synthetic actors may join.
    pub bench: bool,
}

/// The learner host's published counts.
#[derive(Debug, Default, Serialize)]
struct ServeStats {
    /// This bridge's pid (a restarted bridge counts afresh).
    pid: u32,
    /// Per remote host id.
    hosts: BTreeMap<u32, HostStats>,
    /// Frames that named no joined host or failed before their host was known.
    unknown: HostStats,
    /// The run's end was sent to the actor hosts.
    stopped: bool,
}

/// Longest wait for a frame before this host's ports are polled again.
const IDLE_POLL: Duration = Duration::from_micros(500);
/// How often the run's end is re-sent while actor hosts are still present.
const STOP_RESEND: Duration = Duration::from_millis(200);
/// How long the run's end is re-sent at most: inside the 3 s the launcher gives this bridge
/// before SIGTERM.
const STOP_LINGER: Duration = Duration::from_millis(2500);

/// Something zenoh's threads hand to the main thread.
enum Event {
    /// A frame from an actor host.
    Frame(Vec<u8>),
    /// An actor host (by id) appeared (true) or disappeared.
    Presence(u32, bool),
}

/// Runs the learner host's bridge until the run stops (launcher's stop command or a signal).
pub fn run(opts: ServeOptions) -> Result<()> {
    let cfg = navfleet_core::config::RunConfig::load(&opts.config)
        .with_context(|| format!("loading {}", opts.config.display()))?;
    let config_toml = std::fs::read_to_string(&opts.config)
        .with_context(|| format!("reading {}", opts.config.display()))?;
    let limits = Limits::with_max_actors(cfg.run.max_actors as usize);
    let node =
        proto::create_node::<Ipc>(&opts.prefix, "bridge").context("creating iceoryx2 node")?;
    let info = proto::wait_for_run_info(&node, &opts.prefix, &limits, Duration::from_secs(60))
        .context("waiting for the learner's run announcement")?;
    let shapes = Shapes {
        obs_dim: info.obs_dim,
        n_params: info.n_params,
        max_actors: cfg.run.max_actors,
    };
    let run_id = frame::run_id(&info);

    let zcfg = link::config(
        Role::Listen,
        &opts.listen,
        &opts.security,
        opts.close_after_ms,
    )?;
    let session = zenoh::open(zcfg)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the zenoh session on {}: {e}", opts.listen))?;
    let _token = session
        .liveliness()
        .declare_token(link::alive(0))
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring presence: {e}"))?;

    let (tx, rx): (SyncSender<Event>, Receiver<Event>) = mpsc::sync_channel(1024);
    // Next to the stats file (the run directory): a restarted bridge takes over its
    // predecessor's hosts.
    let hosts_file = opts
        .stats
        .as_ref()
        .map(|p| p.with_file_name("bridge-hosts.json"));
    let allocator = Arc::new(Mutex::new(Allocator::load_or_new(
        hosts_file.as_deref(),
        opts.local_actors,
        cfg.run.max_actors,
        PROTOCOL_VERSION,
        frame::WIRE_VERSION,
    )));
    // The join handshake, answered on zenoh's thread (no iceoryx2 involved).
    let _queryable = {
        let allocator = Arc::clone(&allocator);
        let bench = opts.bench;
        session
            .declare_queryable(link::join_key())
            .callback(move |query| {
                let answer = query
                    .payload()
                    .ok_or_else(|| "a join request without a body".to_string())
                    .and_then(|p| {
                        let mut a = allocator.lock().expect("allocator");
                        let (req, host, actor_ids) =
                            crate::join::answer_request(&p.to_bytes(), bench, &mut a)?;
                        if let Some(p) = &hosts_file {
                            a.save(p).map_err(|e| {
                                format!("the learner host could not record the join: {e}")
                            })?;
                        }
                        drop(a);
                        navfleet_core::elog!(
                            "bridge: host {:?} joined as host {host} with actor ids {:?}",
                            req.name,
                            actor_ids
                        );
                        Ok(JoinReply {
                            host,
                            actor_ids,
                            config_toml: config_toml.clone(),
                            config_hash: info.config_hash,
                            obs_dim: info.obs_dim,
                            run: run_id,
                        })
                    });
                let r = match answer {
                    Ok(reply) => query
                        .reply(
                            query.key_expr().clone(),
                            serde_json::to_vec(&reply).expect("a reply serialises"),
                        )
                        .wait(),
                    Err(why) => {
                        navfleet_core::elog!("bridge: join refused: {why}");
                        query.reply_err(why.into_bytes()).wait()
                    }
                };
                if let Err(e) = r {
                    navfleet_core::elog!("bridge: answering a join request: {e}");
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the join handshake: {e}"))?
    };
    let up = |key: String, tx: SyncSender<Event>| {
        session
            .declare_subscriber(key)
            .callback(move |sample| {
                // Blocks when the main thread is behind: backpressure to the sender.
                let _ = tx.send(Event::Frame(sample.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to actor hosts: {e}"))
    };
    let _sub_t = up(format!("{}/up/*/transitions", link::ROOT), tx.clone())?;
    let _sub_c = up(format!("{}/up/*/counters", link::ROOT), tx.clone())?;
    let _presence = {
        let tx = tx.clone();
        session
            .liveliness()
            .declare_subscriber(format!("{}/alive/*", link::ROOT))
            .callback(move |sample| {
                let host = sample
                    .key_expr()
                    .as_str()
                    .rsplit('/')
                    .next()
                    .and_then(|h| h.parse::<u32>().ok());
                if let Some(h) = host.filter(|h| *h != 0) {
                    let put = sample.kind() == zenoh::sample::SampleKind::Put;
                    let _ = tx.send(Event::Presence(h, put));
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("watching actor hosts' presence: {e}"))?
    };
    let publisher = |kind: &str, q: Qos| {
        link::publisher(&session, link::down(kind), q)
            .map_err(|e| anyhow::anyhow!("declaring the {kind} publisher: {e}"))
    };
    let pub_weights = publisher("weights", link::WEIGHTS)?;
    let pub_pace = publisher("pace", link::CONTROL)?;
    let pub_acks = publisher("acks", link::CONTROL)?;
    let pub_info = publisher("run_info", link::CONTROL)?;
    let pub_stop = publisher("stop", link::STOP)?;
    navfleet_core::elog!(
        "bridge: serving run {run_id:#018x} on {} (actor ids from {} on, run.max_actors = {})",
        opts.listen,
        opts.local_actors,
        cfg.run.max_actors
    );

    // iceoryx2 ports, all on this thread.
    let relay = proto::TransitionRelay::<Ipc>::new(&node, &limits, info.obs_dim as usize)?;
    let counters_relay = proto::CountersRelay::<Ipc>::new(&node, &limits)?;
    let pace_sub = proto::PaceSubscriber::<Ipc>::new(&node, &limits)?;
    let weights_sub = proto::WeightsSubscriber::<Ipc>::new(&node, &limits)?;
    let acks_tap = proto::AcksTap::<Ipc>::new(&node, &limits)?;
    let run_info = proto::RunInfoWatcher::<Ipc>::new(&node, &limits)?;
    let control = proto::ControlSubscriber::<Ipc>::new(&node, &limits)?;

    // Frames count only from hosts the handshake admitted (their ids are the allocator's).
    let joined = |host: u32| allocator.lock().expect("allocator").name_of(host).is_some();
    let up = Up {
        run_id,
        shapes,
        relay: &relay,
        counters: &counters_relay,
        relay_timeout: opts.relay_timeout,
        joined: &joined,
    };
    let mut stats = ServeStats {
        pid: std::process::id(),
        ..Default::default()
    };
    let mut seqs = SeqTrack::default();
    let mut out = Outgoing::new(0, run_id);
    let mut info: RunInfo = info;
    let mut last_weights: Option<Vec<u8>> = None;
    let mut last_pace: Option<Vec<u8>> = None;
    // The announcement and the newest pace and weights go out now, then every second, and at
    // once again when a host appears (it needs them to start) or the learner restarts.
    let mut next_resend = Instant::now();
    let mut last_stats = Instant::now();
    let put = |p: &zenoh::pubsub::Publisher<'_>, f: Vec<u8>| {
        // A put fails only when the session is closed; the streams below are all droppable.
        let _ = p.put(f).wait();
    };
    let save_stats = |stats: &ServeStats| match &opts.stats {
        Some(path) => {
            write_json(path, stats).with_context(|| format!("writing {}", path.display()))
        }
        None => Ok(()),
    };
    let mut busy = true;
    loop {
        if navfleet_core::signals::stop_requested() || control.stop_requested()? {
            break;
        }
        // After an idle turn, wait for the next frame (woken by zenoh's thread) up to
        // IDLE_POLL, then poll this host's ports: no busy loop while the links are quiet, and the
        // learner's pace and weights leave at most IDLE_POLL late.
        let first = if busy {
            None
        } else {
            rx.recv_timeout(IDLE_POLL).ok()
        };
        busy = false;
        // Actor hosts -> this host.
        for ev in first.into_iter().chain(rx.try_iter().take(512)) {
            busy = true;
            match ev {
                Event::Frame(f) => handle_up(&f, &up, &mut stats, &mut seqs)?,
                Event::Presence(h, true) => {
                    let s = stats.hosts.entry(h).or_default();
                    s.joined += 1;
                    s.present = true;
                    navfleet_core::elog!("bridge: host {h} is present");
                    next_resend = Instant::now();
                }
                Event::Presence(h, false) => {
                    let s = stats.hosts.entry(h).or_default();
                    s.gone += 1;
                    s.present = false;
                    let name = allocator
                        .lock()
                        .expect("allocator")
                        .name_of(h)
                        .map(str::to_owned);
                    navfleet_core::elog!(
                        "bridge: host {h} ({}) is gone; its in-flight transitions are lost and counted by its actors",
                        name.unwrap_or_else(|| "?".into())
                    );
                }
            }
        }
        // This host -> actor hosts.
        if let Some(newer) = run_info.newer_than(info.incarnation)? {
            info = newer;
            next_resend = Instant::now();
        }
        if let Some(p) = pace_sub.latest()? {
            let f = out.frame(Kind::Pace, &[frame::record_bytes(&p)]);
            last_pace = Some(f.clone());
            put(&pub_pace, f);
            busy = true;
        }
        if let Some(w) = weights_sub.latest()? {
            let f = out.frame(
                Kind::Weights,
                &[
                    frame::record_bytes(w.user_header()),
                    frame::float_bytes(w.payload()),
                ],
            );
            drop(w);
            last_weights = Some(f.clone());
            put(&pub_weights, f);
            busy = true;
        }
        if let Some(a) = acks_tap.latest()? {
            put(&pub_acks, out.frame(Kind::Acks, &[frame::record_bytes(&a)]));
        }
        if Instant::now() >= next_resend {
            next_resend = Instant::now() + Duration::from_secs(1);
            put(
                &pub_info,
                out.frame(Kind::RunInfo, &[frame::record_bytes(&info)]),
            );
            if let Some(p) = &last_pace {
                put(&pub_pace, p.clone());
            }
            // A host that missed the newest weights (it joined, or its link was down) gets
            // them within a second even if the learner publishes rarely.
            if let Some(w) = &last_weights {
                put(&pub_weights, w.clone());
            }
        }
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = Instant::now();
            save_stats(&stats)?;
        }
    }
    // The run is over: actor hosts stop their actors. A host that got the stop ends, and its
    // presence token goes with it; until every present host is gone (or STOP_LINGER passed,
    // inside the launcher's grace before SIGTERM) the stop is re-sent, so a stop that a
    // closing session never flushed, or that a congested link held back, cannot leave a
    // host waiting for a run that has ended. Frames still arriving reach the learner if it
    // still runs.
    let until = Instant::now() + STOP_LINGER;
    loop {
        put(&pub_stop, out.frame(Kind::Stop, &[]));
        let resend = Instant::now() + STOP_RESEND;
        while let Some(left) = resend.checked_duration_since(Instant::now()) {
            match rx.recv_timeout(left) {
                Ok(Event::Frame(f)) => handle_up(&f, &up, &mut stats, &mut seqs)?,
                // Leaving now is the expected end, not a host gone mid-run: not counted.
                Ok(Event::Presence(h, present)) => {
                    stats.hosts.entry(h).or_default().present = present
                }
                Err(_) => break,
            }
        }
        if stats.hosts.values().all(|h| !h.present) || Instant::now() >= until {
            break;
        }
    }
    let left: Vec<u32> = (stats.hosts.iter())
        .filter(|(_, h)| h.present)
        .map(|(&k, _)| k)
        .collect();
    if !left.is_empty() {
        navfleet_core::elog!(
            "bridge: hosts {left:?} were still present {:.1} s after the stop; each gives up once the learner host has been gone for its --learner-gone-timeout-s",
            STOP_LINGER.as_secs_f64()
        );
    }
    stats.stopped = true;
    save_stats(&stats)
}

/// What every frame from an actor host is checked against and published with.
struct Up<'a> {
    run_id: u64,
    shapes: Shapes,
    relay: &'a proto::TransitionRelay<Ipc>,
    counters: &'a proto::CountersRelay<Ipc>,
    relay_timeout: Duration,
    /// Whether a host id was admitted by the handshake.
    joined: &'a dyn Fn(u32) -> bool,
}

/// One frame from an actor host: checked, then published into iceoryx2 or refused and counted.
fn handle_up(f: &[u8], up: &Up<'_>, stats: &mut ServeStats, seqs: &mut SeqTrack) -> Result<()> {
    let Up {
        run_id,
        ref shapes,
        relay,
        counters,
        relay_timeout,
        joined,
    } = *up;
    let (head, body) = match frame::decode(f, run_id, PROTOCOL_VERSION) {
        Ok(x) => x,
        Err(e) => {
            stats.unknown.frames_in += 1;
            stats.unknown.refuse(&e.to_string());
            return Ok(());
        }
    };
    if !joined(head.host) {
        stats.unknown.frames_in += 1;
        stats.unknown.refuse(&format!(
            "frame from host {}, which did not join",
            head.host
        ));
        return Ok(());
    }
    let s = stats.hosts.entry(head.host).or_default();
    s.frames_in += 1;
    s.bytes_in += f.len() as u64;
    s.seq_gaps += seqs.see(head.host, head.kind as u8, head.seq);
    match head.kind {
        Kind::Transitions => match frame::transitions(body, shapes) {
            Ok((h, payload)) => {
                let n = h.len as u64;
                if relay.send(&h, &payload, relay_timeout)? {
                    s.batches += 1;
                    s.transitions += n;
                } else {
                    s.dropped += n;
                }
            }
            Err(e) => s.refuse(&e.to_string()),
        },
        Kind::Counters => match frame::counters(body, shapes) {
            Ok(mut c) => {
                // Under the bridge's pid: the launcher believes remote actors' records only as
                // relayed by its own bridge.
                c.pid = std::process::id();
                counters.publish(c)?
            }
            Err(e) => s.refuse(&e.to_string()),
        },
        other => s.refuse(&format!("{} frame from an actor host", other.name())),
    }
    Ok(())
}
