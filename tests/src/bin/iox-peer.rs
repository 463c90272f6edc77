//! A small process speaking navfleet's protocol, spawned by the multi-process tests and the
//! transport benchmark: publishes or receives transitions, weights and run announcements.
//!
//! Results go to stdout as one `RESULT key=value ...` line so the caller can assert on them.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use navfleet_protocol::{self as proto, Ipc, Limits, RunInfo, TransitionMeta};
use navfleet_tests::peer_weights;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser, Debug)]
#[command(about = "navfleet protocol peer for tests and benchmarks")]
struct Cli {
    /// iceoryx2 run prefix.
    #[arg(long)]
    prefix: String,
    #[command(subcommand)]
    cmd: Cmd,
}

/// What a peer's run looks like: the values the join handshake and the batch headers compare.
#[derive(Args, Debug, Clone, Copy)]
struct RunShape {
    #[arg(long, default_value_t = 20)]
    obs_dim: u32,
    #[arg(long, default_value_t = 5)]
    n_actions: u32,
    #[arg(long, default_value_t = 7)]
    config_hash: u64,
}

impl RunShape {
    fn expectation(&self) -> proto::JoinExpectation {
        proto::JoinExpectation {
            config_hash: self.config_hash,
            obs_dim: self.obs_dim,
            n_actions: self.n_actions,
        }
    }
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Announce a run (like the learner) and receive transitions until `--done-file` exists and
    /// the queue is empty, or `--expect` transitions arrived.
    Learner {
        #[command(flatten)]
        shape: RunShape,
        /// Announce this protocol version instead of the real one (to test refusal).
        #[arg(long)]
        announce_version: Option<u32>,
        /// Stop after this many transitions.
        #[arg(long)]
        expect: Option<u64>,
        /// Stop when this file exists and nothing more arrives.
        #[arg(long)]
        done_file: Option<PathBuf>,
        /// Sleep this long after each drained batch (a deliberately slow learner).
        #[arg(long, default_value_t = 0)]
        slow_us: u64,
        /// Do not verify payload contents (benchmark mode).
        #[arg(long)]
        no_verify: bool,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 60)]
        timeout_s: u64,
    },
    /// Join a run (like an actor) and publish `--batches` batches of `--batch-len` transitions.
    Actor {
        #[arg(long)]
        actor_id: u32,
        #[command(flatten)]
        shape: RunShape,
        #[arg(long, default_value_t = 100)]
        batches: u64,
        /// Publish for this many seconds instead of a fixed number of batches.
        #[arg(long)]
        seconds: Option<f64>,
        #[arg(long, default_value_t = 64)]
        batch_len: usize,
        #[arg(long, default_value_t = 4)]
        envs: u32,
        /// Give up on a batch after this many ms (then it counts as dropped).
        #[arg(long, default_value_t = 2000)]
        send_timeout_ms: u64,
        /// Put this protocol version into batch headers (to test refusal by the learner).
        #[arg(long)]
        header_version: Option<u32>,
        /// Skip the join handshake.
        #[arg(long)]
        no_join: bool,
    },
    /// Only perform the join handshake and report the result.
    Join {
        #[command(flatten)]
        shape: RunShape,
        #[arg(long, default_value_t = 5000)]
        timeout_ms: u64,
    },
    /// Publish `--count` weight vectors of `--n-params` values, `--interval-ms` apart.
    WeightsPub {
        #[arg(long)]
        n_params: usize,
        #[arg(long, default_value_t = 1)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        interval_ms: u64,
        /// Keep running (and updating connections for late joiners) this long after the last publication.
        #[arg(long, default_value_t = 0)]
        linger_ms: u64,
        #[arg(long, default_value_t = 1)]
        first_version: u64,
        /// Create this file once every publication was sent.
        #[arg(long)]
        published_file: Option<PathBuf>,
    },
    /// Receive weights; print a `SEEN version=.. latency_ns=..` line per new version; exit when
    /// `--until-version` was seen.
    WeightsSub {
        #[arg(long)]
        n_params: usize,
        #[arg(long)]
        until_version: u64,
        #[arg(long, default_value_t = 30)]
        timeout_s: u64,
        /// Create this file once the subscriber exists.
        #[arg(long)]
        ready_file: Option<PathBuf>,
    },
    /// Open every service with ports and then sleep (to be SIGKILLed by a test).
    Hold {
        #[arg(long, default_value_t = 20)]
        obs_dim: usize,
        #[arg(long)]
        ready_file: PathBuf,
    },
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("iox-peer: error: {e:#}");
        std::process::exit(2);
    }
}

fn touch(p: &Option<PathBuf>) -> Result<()> {
    if let Some(p) = p {
        std::fs::write(p, b"ready").with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn fill(obs: &mut [f32], actor: u32, env: u32, seq: u64, sign: f32) {
    obs.iter_mut()
        .enumerate()
        .for_each(|(k, v)| *v = k as f32 * 0.5);
    obs[0] = sign * actor as f32;
    if obs.len() > 1 {
        obs[1] = env as f32;
    }
    if obs.len() > 2 {
        obs[2] = seq as f32;
    }
}

/// Checks exactly-once, in-order delivery per (actor, env) and payload integrity.
#[derive(Default)]
struct Verifier {
    no_verify: bool,
    next: std::collections::HashMap<(u32, u32), u64>,
    per_actor: std::collections::BTreeMap<u32, u64>,
    bad: u64,
}

impl Verifier {
    fn batch(&mut self, b: proto::BatchView<'_>) {
        let a = b.header.actor_id;
        *self.per_actor.entry(a).or_default() += b.len() as u64;
        if self.no_verify {
            return;
        }
        for i in 0..b.len() {
            let (m, o, no) = b.get(i);
            let key = (a, m.env_index);
            let want = self.next.get(&key).copied().unwrap_or(0);
            let ok_obs = o[0] == a as f32
                && no[0] == -(a as f32)
                && o[1] == m.env_index as f32
                && o[2] == m.seq as f32;
            // A seq below the expected one is a duplicate or a reordering.
            if m.seq < want || !ok_obs {
                self.bad += 1;
            }
            self.next.insert(key, m.seq + 1);
        }
    }
}

/// Waits for the learner's announcement and checks it against `expect`, as an actor does.
fn join(
    node: &iceoryx2::prelude::Node<Ipc>,
    prefix: &str,
    limits: &Limits,
    timeout: Duration,
    expect: &proto::JoinExpectation,
) -> Result<RunInfo> {
    let info = proto::wait_for_run_info(node, prefix, limits, timeout)?;
    proto::check_join(&info, "actor", expect)?;
    Ok(info)
}

fn run(cli: Cli) -> Result<()> {
    let limits = Limits::default();
    let prefix = cli.prefix.as_str();
    match cli.cmd {
        Cmd::Learner {
            shape:
                RunShape {
                    obs_dim,
                    n_actions,
                    config_hash,
                },
            announce_version,
            expect,
            done_file,
            slow_us,
            no_verify,
            timeout_s,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "learner").context("creating node")?;
            let mut rx = proto::TransitionReceiver::new(&node, &limits, config_hash, obs_dim, 0)
                .context("subscribing to transitions")?;
            let info = RunInfo {
                protocol_version: announce_version.unwrap_or(proto::PROTOCOL_VERSION),
                obs_dim,
                config_hash,
                n_actions,
                learner_pid: std::process::id(),
                ..Default::default()
            };
            let announcer =
                proto::RunAnnouncer::new(&node, &limits, info).context("announcing run")?;
            let mut v = Verifier {
                no_verify,
                ..Default::default()
            };
            let start = Instant::now();
            let mut first: Option<Instant> = None;
            let mut total = 0u64;
            let mut tick = Instant::now();
            loop {
                let n = rx.drain(|b| v.batch(b))?;
                if n > 0 {
                    first.get_or_insert_with(Instant::now);
                    total += n;
                    if slow_us > 0 {
                        std::thread::sleep(Duration::from_micros(slow_us));
                    }
                }
                if let Some(r) = rx.take_last_refusal() {
                    eprintln!("iox-peer learner: {r}");
                }
                if tick.elapsed() > Duration::from_millis(20) {
                    announcer.tick();
                    tick = Instant::now();
                }
                if expect.is_some_and(|e| total >= e) {
                    break;
                }
                if n == 0 {
                    if let Some(f) = &done_file {
                        if f.exists() {
                            // One more drain after the flag, then finish.
                            let n2 = rx.drain(|b| v.batch(b))?;
                            total += n2;
                            if n2 == 0 {
                                break;
                            }
                            continue;
                        }
                    }
                    if start.elapsed() > Duration::from_secs(timeout_s) {
                        bail!("timed out after {timeout_s} s with {total} transitions");
                    }
                    rx.wait(Duration::from_millis(10))?;
                }
            }
            let secs = first.map(|f| f.elapsed().as_secs_f64()).unwrap_or(0.0);
            let s = rx.stats();
            let bad = v.bad;
            let actors: Vec<String> = v
                .per_actor
                .iter()
                .map(|(a, n)| format!("a{a}={n}"))
                .collect();
            println!(
                "RESULT total={total} bad={bad} refused={} refused_batches={} missing_batches={} secs={secs:.6} rate={:.0} {}",
                s.refused,
                s.refused_batches,
                s.missing_batches,
                if secs > 0.0 { total as f64 / secs } else { 0.0 },
                actors.join(" ")
            );
        }
        Cmd::Actor {
            actor_id,
            shape,
            batches,
            seconds,
            batch_len,
            envs,
            send_timeout_ms,
            header_version,
            no_join,
        } => {
            let node = proto::create_node::<Ipc>(prefix, &format!("actor{actor_id}"))?;
            // Without the handshake the batches are addressed to learner incarnation 0.
            let learner_incarnation = if no_join {
                0
            } else {
                join(
                    &node,
                    prefix,
                    &limits,
                    Duration::from_secs(10),
                    &shape.expectation(),
                )?
                .incarnation
            };
            let RunShape {
                obs_dim,
                n_actions,
                config_hash,
            } = shape;
            let mut tx = proto::TransitionSender::new(
                &node,
                &limits,
                actor_id,
                std::process::id() as u64,
                config_hash,
                obs_dim as usize,
                batch_len,
                Duration::from_millis(send_timeout_ms),
            )?;
            tx.address_learner(learner_incarnation)?;
            if let Some(v) = header_version {
                tx.override_protocol_version(v);
            }
            let d = obs_dim as usize;
            let mut obs = vec![0f32; d];
            let mut next_obs = vec![0f32; d];
            let mut seqs = vec![0u64; envs as usize];
            let start = Instant::now();
            let total = batches * batch_len as u64;
            let mut produced = 0u64;
            loop {
                match seconds {
                    Some(s)
                        if produced.is_multiple_of(4096) && start.elapsed().as_secs_f64() >= s =>
                    {
                        break
                    }
                    None if produced >= total => break,
                    _ => {}
                }
                let env = (produced % envs as u64) as u32;
                let seq = seqs[env as usize];
                seqs[env as usize] += 1;
                fill(&mut obs, actor_id, env, seq, 1.0);
                fill(&mut next_obs, actor_id, env, seq, -1.0);
                let meta = TransitionMeta {
                    seq,
                    env_index: env,
                    action: (seq % n_actions as u64) as u32,
                    reward: 0.5,
                    ..Default::default()
                };
                tx.push(meta, &obs, &next_obs)?;
                produced += 1;
            }
            tx.flush()?;
            let secs = start.elapsed().as_secs_f64();
            let s = tx.finish(Duration::from_secs(10))?;
            println!(
                "RESULT produced={} delivered={} dropped={} batches={} dropped_batches={} retries={} unacknowledged={} secs={secs:.6}",
                s.produced, s.delivered, s.dropped, s.batches, s.dropped_batches, s.retries, s.unacknowledged
            );
        }
        Cmd::Join { shape, timeout_ms } => {
            let node = proto::create_node::<Ipc>(prefix, "joiner")?;
            let info = join(
                &node,
                prefix,
                &limits,
                Duration::from_millis(timeout_ms),
                &shape.expectation(),
            )?;
            println!("RESULT joined=1 learner_pid={}", info.learner_pid);
        }
        Cmd::WeightsPub {
            n_params,
            count,
            interval_ms,
            linger_ms,
            first_version,
            published_file,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "wpub")?;
            let publisher = proto::WeightsPublisher::new(&node, &limits, n_params)?;
            let mut params = vec![0f32; n_params];
            for i in 0..count {
                peer_weights::publish(&publisher, &mut params, first_version + i)?;
                if interval_ms > 0 {
                    std::thread::sleep(Duration::from_millis(interval_ms));
                }
            }
            touch(&published_file)?;
            let end = Instant::now() + Duration::from_millis(linger_ms);
            while Instant::now() < end {
                publisher.tick();
                std::thread::sleep(Duration::from_millis(5));
            }
            println!("RESULT published={count}");
        }
        Cmd::WeightsSub {
            n_params,
            until_version,
            timeout_s,
            ready_file,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "wsub")?;
            let sub = proto::WeightsSubscriber::new(&node, &limits)?;
            touch(&ready_file)?;
            let start = Instant::now();
            let mut last = 0u64;
            loop {
                if let Some(s) = sub.latest()? {
                    let now = proto::unix_ns();
                    let h = *s.user_header();
                    proto::check_weights(
                        &h,
                        s.payload().len(),
                        peer_weights::LAYOUT_HASH,
                        n_params,
                    )?;
                    if h.version > last {
                        last = h.version;
                        let ok = peer_weights::intact(s.payload(), h.version);
                        println!(
                            "SEEN version={} latency_ns={} intact={}",
                            h.version,
                            now.saturating_sub(h.published_unix_ns),
                            ok as u8
                        );
                    }
                }
                if last >= until_version {
                    break;
                }
                if start.elapsed() > Duration::from_secs(timeout_s) {
                    bail!(
                        "timed out waiting for weights version {until_version} (last seen {last})"
                    );
                }
                sub.wait(Duration::from_millis(5))?;
            }
            println!("RESULT last_version={last}");
        }
        Cmd::Hold {
            obs_dim,
            ready_file,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "holder")?;
            let _rx = proto::TransitionReceiver::new(&node, &limits, 7, obs_dim as u32, 0)?;
            let mut tx = proto::TransitionSender::new(
                &node,
                &limits,
                0,
                1,
                7,
                obs_dim,
                64,
                Duration::from_millis(10),
            )?;
            let obs = vec![0f32; obs_dim];
            for _ in 0..10 {
                tx.push(TransitionMeta::default(), &obs, &obs)?;
            }
            tx.flush()?;
            let _w = proto::WeightsPublisher::new(&node, &limits, 1000)?;
            let _ws = proto::WeightsSubscriber::new(&node, &limits)?;
            let _c = proto::CountersPublisher::new(&node, &limits)?;
            touch(&Some(ready_file))?;
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
    }
    Ok(())
}
