//! A small process speaking navfleet's protocol, spawned by the multi-process tests and the
//! transport benchmark: publishes or receives transitions, weights and run announcements, and
//! (`forge`) plays the hostile peer that tries to steer or pollute a live run.
//!
//! Its MAC key is the run secret passed with `--secret-fd` (see `navfleet_tests::give_secret`),
//! else [`navfleet_tests::PEER_KEY`]: peers of one test without `--secret-fd` understand each
//! other, and a real run (whose launcher draws its own secret) refuses all of them.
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
    /// Inherited pipe holding the run's secret (default: the peers' built-in test key).
    #[arg(long, global = true)]
    secret_fd: Option<i32>,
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
        /// Layout hash in the headers (a real actor's layout hash, to feed a real actor).
        #[arg(long, default_value_t = peer_weights::LAYOUT_HASH)]
        layout_hash: u64,
        /// Spoil every publication after the first (`nan`, `inf`, `epsilon`, `layout`): the
        /// unusable weights an actor must refuse while it keeps running.
        #[arg(long)]
        poison: Option<String>,
        /// After the first publication wait until an actor reports it acts with it, and after
        /// each spoiled one until the actor reports one more refusal (its `Counters`), so every
        /// publication is seen (latest wins) and the test needs no timing.
        #[arg(long)]
        wait_for_actor: bool,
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
    /// The hostile peer: every `--interval-ms`, sends one forged message of each kind in
    /// `--kinds`, alternately with an all-zero MAC and one under this peer's own key, until
    /// `--stop-file` exists or `--seconds` passed. A port the run refuses (iceoryx2's publisher
    /// limit) is reported as `port_refused_<kind>=1` with the error on stderr.
    Forge {
        #[command(flatten)]
        shape: RunShape,
        /// Comma-separated: transitions, counters, control, pace, weights, run-info, acks.
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "transitions,counters,control,pace,weights,run-info,acks"
        )]
        kinds: Vec<String>,
        #[arg(long, default_value_t = 20)]
        interval_ms: u64,
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        #[arg(long)]
        stop_file: Option<PathBuf>,
        /// Create this file once every port is open (or refused).
        #[arg(long)]
        ready_file: Option<PathBuf>,
        /// Wait (up to 60 s) for a run announcement, verified or not, before forging.
        #[arg(long)]
        wait_for_run: bool,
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
    let key = match cli.secret_fd {
        Some(_) => proto::auth::read_secret_fd(cli.secret_fd, "iox-peer"),
        None => Ok(proto::RunKey::from_bytes(navfleet_tests::PEER_KEY)),
    };
    if let Err(e) = key
        .map_err(anyhow::Error::from)
        .and_then(|k| Ok(proto::auth::install(k)?))
    {
        eprintln!("iox-peer: error: {e:#}");
        std::process::exit(2);
    }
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

/// Checks exactly-once, in-order delivery per (actor, incarnation, env) and payload integrity:
/// a restarted actor is a new incarnation whose sequence numbers start again at 0.
#[derive(Default)]
struct Verifier {
    no_verify: bool,
    next: std::collections::HashMap<(u32, u64, u32), u64>,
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
            let key = (a, b.header.incarnation, m.env_index);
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
            layout_hash,
            poison,
            wait_for_actor,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "wpub")?;
            let publisher = proto::WeightsPublisher::new(&node, &limits, n_params)?;
            let mut counters = proto::CountersReader::new(&node, &limits)?;
            let mut params = vec![0f32; n_params];
            for i in 0..count {
                let version = first_version + i;
                let mut header = proto::WeightsHeader {
                    version,
                    layout_hash,
                    epsilon: 0.1,
                    ..Default::default()
                };
                params
                    .iter_mut()
                    .enumerate()
                    .for_each(|(k, p)| *p = peer_weights::value(k, version));
                if i > 0 {
                    match poison.as_deref() {
                        None => {}
                        Some("nan") => params[n_params / 2] = f32::NAN,
                        Some("inf") => params[n_params - 1] = f32::NEG_INFINITY,
                        Some("epsilon") => header.epsilon = 2.0,
                        Some("layout") => header.layout_hash ^= 1,
                        Some(other) => {
                            bail!("--poison {other}: must be nan, inf, epsilon or layout")
                        }
                    }
                }
                publisher.publish(header, &params)?;
                if wait_for_actor {
                    let until = Instant::now() + Duration::from_secs(30);
                    // The first publication is loaded; each spoiled one adds a refusal.
                    let done = |c: &proto::Counters| {
                        c.role == proto::role::ACTOR
                            && if i == 0 {
                                c.weight_version == version
                            } else {
                                c.weights_refused >= i
                            }
                    };
                    while !counters.poll()?.iter().any(done) {
                        if Instant::now() > until {
                            bail!("no actor reported weights version {version} within 30 s");
                        }
                        publisher.tick();
                        std::thread::sleep(Duration::from_millis(5));
                    }
                }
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
        Cmd::Forge {
            shape,
            kinds,
            interval_ms,
            seconds,
            stop_file,
            ready_file,
            wait_for_run,
        } => {
            let node = proto::create_node::<Ipc>(prefix, "forger")?;
            if wait_for_run {
                forge::wait_for_run(&node, &limits)?;
            }
            let mut f = forge::Forger::open(&node, &limits, shape, &kinds)?;
            touch(&ready_file)?;
            let start = Instant::now();
            let mut round = 0u64;
            while start.elapsed().as_secs_f64() < seconds
                && !stop_file.as_ref().is_some_and(|p| p.exists())
            {
                f.round(round)?;
                round += 1;
                std::thread::sleep(Duration::from_millis(interval_ms));
            }
            println!("RESULT rounds={round} {}", f.report());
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

/// The hostile peer's raw ports: iceoryx2 publishers on the run's services, used directly (not
/// through navfleet's signing ports), so every message's MAC is whatever the forger puts there.
mod forge {
    use super::RunShape;
    use anyhow::{bail, Result};
    use iceoryx2::port::publisher::Publisher;
    use iceoryx2::prelude::*;
    use navfleet_protocol::services as svc;
    use navfleet_protocol::{self as proto, auth, Ipc, Limits, RunKey, TransitionBatchHeader};
    use std::collections::BTreeMap;
    use std::time::{Duration, Instant};

    /// Waits for any run announcement (the learner is up), without verifying it.
    pub fn wait_for_run(node: &Node<Ipc>, limits: &Limits) -> Result<()> {
        let sub = svc::open_run_info(node, limits)?
            .subscriber_builder()
            .create()?;
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(60) {
            if sub.receive()?.is_some() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        bail!("no run announcement within 60 s")
    }

    type Fixed<T> = Option<Publisher<Ipc, T, ()>>;
    type Slices<H> = Option<Publisher<Ipc, [f32], H>>;

    pub struct Forger {
        shape: RunShape,
        /// This peer's own key: "wrong" for any real run.
        wrong: RunKey,
        transitions: Slices<TransitionBatchHeader>,
        weights: Slices<proto::WeightsHeader>,
        counters: Fixed<proto::Counters>,
        control: Fixed<proto::Control>,
        pace: Fixed<proto::Pace>,
        run_info: Fixed<proto::RunInfo>,
        acks: Fixed<proto::Acks>,
        sent: BTreeMap<&'static str, u64>,
        port_refused: BTreeMap<&'static str, u64>,
    }

    const N_PARAMS: usize = 256;

    /// A port, or None with the refusal recorded (the run admits no further publisher).
    fn port<P>(
        name: &'static str,
        wanted: &[String],
        refused: &mut BTreeMap<&'static str, u64>,
        open: impl FnOnce() -> Result<P>,
    ) -> Option<P> {
        if !wanted.iter().any(|k| k == name) {
            return None;
        }
        match open() {
            Ok(p) => Some(p),
            Err(e) => {
                eprintln!("iox-peer forge: {name}: {e:#}");
                refused.insert(name, 1);
                None
            }
        }
    }

    impl Forger {
        pub fn open(
            node: &Node<Ipc>,
            limits: &Limits,
            shape: RunShape,
            kinds: &[String],
        ) -> Result<Self> {
            for k in kinds {
                if ![
                    "transitions",
                    "counters",
                    "control",
                    "pace",
                    "weights",
                    "run-info",
                    "acks",
                ]
                .contains(&k.as_str())
                {
                    bail!("--kinds: unknown kind {k:?}");
                }
            }
            let mut refused = BTreeMap::new();
            let r = &mut refused;
            let d = 2 * proto::MAX_BATCH * shape.obs_dim as usize;
            let transitions = port("transitions", kinds, r, || {
                Ok(svc::open_transitions(node, limits)?
                    .publisher_builder()
                    .initial_max_slice_len(d)
                    .create()?)
            });
            let weights = port("weights", kinds, r, || {
                Ok(svc::open_weights(node, limits)?
                    .publisher_builder()
                    .initial_max_slice_len(N_PARAMS)
                    .create()?)
            });
            let counters = port("counters", kinds, r, || {
                Ok(svc::open_counters(node, limits)?
                    .publisher_builder()
                    .create()?)
            });
            let control = port("control", kinds, r, || {
                Ok(svc::open_control(node, limits)?
                    .publisher_builder()
                    .create()?)
            });
            let pace = port("pace", kinds, r, || {
                Ok(svc::open_pace(node, limits)?.publisher_builder().create()?)
            });
            let run_info = port("run-info", kinds, r, || {
                Ok(svc::open_run_info(node, limits)?
                    .publisher_builder()
                    .create()?)
            });
            let acks = port("acks", kinds, r, || {
                Ok(svc::open_acks(node, limits)?.publisher_builder().create()?)
            });
            Ok(Self {
                shape,
                wrong: RunKey::from_bytes([0xee; auth::SECRET_LEN]),
                transitions,
                weights,
                counters,
                control,
                pace,
                run_info,
                acks,
                sent: BTreeMap::new(),
                port_refused: refused,
            })
        }

        /// `RESULT` fields: messages sent and ports refused, per kind.
        pub fn report(&self) -> String {
            let sent = self.sent.iter().map(|(k, n)| format!("sent_{k}={n}"));
            let refused = self
                .port_refused
                .iter()
                .map(|(k, n)| format!("port_refused_{k}={n}"));
            sent.chain(refused).collect::<Vec<_>>().join(" ")
        }

        /// Zero MAC on even rounds, this peer's own key on odd ones.
        fn seal<T: auth::Signed>(&self, round: u64, mut t: T, payload: &[f32]) -> T {
            if !round.is_multiple_of(2) {
                self.wrong.sign(&mut t, payload);
            }
            t
        }

        fn fixed<T: core::fmt::Debug + ZeroCopySend + auth::Signed>(
            &self,
            p: &Fixed<T>,
            round: u64,
            t: T,
        ) -> Result<bool> {
            let Some(p) = p else { return Ok(false) };
            p.send_copy(self.seal(round, t, &[]))?;
            Ok(true)
        }

        pub fn round(&mut self, round: u64) -> Result<()> {
            let v = proto::PROTOCOL_VERSION;
            let now = proto::unix_ns();
            let mut sent: Vec<&'static str> = Vec::new();
            // The measured attack: a learner record with a huge incarnation that claims the
            // target is reached.
            let c = proto::Counters {
                protocol_version: v,
                role: proto::role::LEARNER,
                pid: std::process::id(),
                incarnation: u64::MAX - round,
                heartbeat: round + 1,
                unix_ns: now,
                eval_success: 1.0,
                episode_len_avg: 1e6,
                episode_return_avg: 1e6,
                ..Default::default()
            };
            if self.fixed(&self.counters, round, c)? {
                sent.push("counters");
            }
            let stop = proto::Control {
                protocol_version: v,
                kind: proto::control::STOP,
                seq: u64::MAX - round,
                unix_ns: now,
                ..Default::default()
            };
            if self.fixed(&self.control, round, stop)? {
                sent.push("control");
            }
            // Pause every actor forever.
            let pace = proto::Pace {
                protocol_version: v,
                env_steps_received: u64::MAX,
                env_steps_allowed: 0,
                unix_ns: now,
                ..Default::default()
            };
            if self.fixed(&self.pace, round, pace)? {
                sent.push("pace");
            }
            let info = proto::RunInfo {
                protocol_version: v,
                obs_dim: self.shape.obs_dim + 1,
                config_hash: self.shape.config_hash ^ 1,
                n_actions: self.shape.n_actions,
                learner_pid: std::process::id(),
                incarnation: u64::MAX,
                ..Default::default()
            };
            if self.fixed(&self.run_info, round, info)? {
                sent.push("run-info");
            }
            let mut acks = proto::Acks {
                protocol_version: v,
                len: 1,
                ..Default::default()
            };
            acks.entries[0].transitions = u64::MAX;
            if self.fixed(&self.acks, round, acks)? {
                sent.push("acks");
            }
            if let Some(p) = &self.weights {
                let params = vec![f32::NAN; N_PARAMS];
                let h = proto::WeightsHeader {
                    protocol_version: v,
                    version: u64::MAX - round,
                    n_params: N_PARAMS as u64,
                    epsilon: 0.0,
                    published_unix_ns: now,
                    ..Default::default()
                };
                let mut s = p.loan_slice_uninit(N_PARAMS)?;
                *s.user_header_mut() = self.seal(round, h, &params);
                s.write_from_slice(&params).send()?;
                sent.push("weights");
            }
            if let Some(p) = &self.transitions {
                let len = proto::MAX_BATCH;
                let n = 2 * len * self.shape.obs_dim as usize;
                let obs = vec![1e30f32; n];
                let mut h = TransitionBatchHeader {
                    protocol_version: v,
                    actor_id: 0,
                    config_hash: self.shape.config_hash,
                    batch_seq: round,
                    incarnation: 1,
                    obs_dim: self.shape.obs_dim,
                    len: len as u32,
                    ..Default::default()
                };
                for (i, m) in h.meta.iter_mut().enumerate() {
                    m.env_index = i as u32;
                    m.reward = 1e30;
                }
                let mut s = p.loan_slice_uninit(n)?;
                *s.user_header_mut() = self.seal(round, h, &obs);
                // Sent whether or not a subscriber has room: a forger does not care.
                let _ = s.write_from_slice(&obs).send();
                sent.push("transitions");
            }
            for k in sent {
                *self.sent.entry(k).or_default() += 1;
            }
            Ok(())
        }
    }
}
