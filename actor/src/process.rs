//! The actor process: K vectorized worlds, batched pure-Rust inference, epsilon-greedy (DQN) or
//! sampling (A2C), transitions out over iceoryx2, weights in whenever their version changes
//! (never waiting for the learner), counters out about twice a second.
//!
//! [`run`] goes through four phases: [`Setup::new`] (config, layout, worlds; no IPC),
//! [`Actor::join`] (the run's handshake and every port), [`Actor::run_loop`] and
//! [`Actor::shutdown`].

use crate::pacer::Pacer;
use anyhow::{bail, Context, Result};
use iceoryx2::node::Node;
use navfleet_core::config::{apex_epsilon, Algo, RunConfig};
use navfleet_core::policy::{
    epsilon_greedy, sample_from_logits, sample_gaussian, sample_key, standard_normal,
    NetworkLayout, Policy,
};
use navfleet_core::seed::{actor_seed, derive_seed, stream, SplitMix64};
use navfleet_core::signals;
use navfleet_core::sim::VecEnv;
use navfleet_protocol::{
    self as proto, role, Counters, Ipc, Limits, TransitionMeta, FLAG_TERMINATED, FLAG_TRUNCATED,
};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// One actor process's command line: steps K worlds with the latest policy and streams
/// transitions to the learner. Normally started by `launcher`, which passes these.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "actor", version)]
pub struct ActorArgs {
    /// Resolved run config (written by the launcher into the run directory).
    #[arg(long)]
    pub config: PathBuf,
    /// iceoryx2 run prefix.
    #[arg(long)]
    pub prefix: String,
    /// Actor id (0-based).
    #[arg(long)]
    pub actor_id: u32,
    /// Number of earlier restarts of this actor id (seeds differ per restart).
    #[arg(long, default_value_t = 0)]
    pub restart: u32,
    /// Stop after this many env steps (0 = until stopped). For benchmarks and tests.
    #[arg(long, default_value_t = 0)]
    pub max_steps: u64,
    /// Inherited pipe holding the run's secret (the launcher passes it; required).
    #[arg(long)]
    pub secret_fd: Option<i32>,
    /// Benchmark only (`launcher bench --synthetic`, `launcher join --synthetic`): after one
    /// real vector step, every further step re-sends that step's transitions (same
    /// observations, fresh sequence numbers, no episode ends) without the policy or the
    /// physics, so the transport is measured above the rate the worlds reach on this machine.
    #[arg(long, hide = true)]
    pub synthetic: bool,
}

/// Runs an actor until a stop (signal, control message, or `max_steps`).
pub fn run(args: ActorArgs) -> Result<()> {
    signals::install();
    let me = format!("actor {}", args.actor_id);
    proto::auth::install(proto::auth::read_secret_fd(args.secret_fd, &me)?)?;
    let setup = Setup::new(args)?;
    let node =
        proto::create_node::<Ipc>(&setup.args.prefix, &format!("actor{}", setup.args.actor_id))
            .with_context(|| format!("{}: creating iceoryx2 node", setup.me))?;
    let mut actor = Actor::join(setup, &node)?;
    let stop_reason = actor.run_loop()?;
    actor.shutdown(stop_reason)
}

/// Mean over the last `cap` values.
#[derive(Debug)]
struct Window {
    v: VecDeque<f32>,
    cap: usize,
}

impl Window {
    fn new(cap: usize) -> Self {
        Self {
            v: VecDeque::with_capacity(cap),
            cap,
        }
    }
    fn push(&mut self, x: f32) {
        if self.v.len() == self.cap {
            self.v.pop_front();
        }
        self.v.push_back(x);
    }
    fn mean(&self) -> f32 {
        if self.v.is_empty() {
            f32::NAN
        } else {
            self.v.iter().sum::<f32>() / self.v.len() as f32
        }
    }
}

/// Everything an actor derives from its arguments and the run config before any IPC.
struct Setup {
    args: ActorArgs,
    cfg: RunConfig,
    /// "actor N", the prefix of every message.
    me: String,
    limits: Limits,
    obs_dim: usize,
    n_actions: usize,
    layout: NetworkLayout,
    config_hash: u64,
    venv: VecEnv,
    /// Exploration and action sampling.
    rng: SplitMix64,
}

impl Setup {
    /// Loads the run config, checks the actor id, builds the policy layout and the worlds.
    fn new(args: ActorArgs) -> Result<Self> {
        let cfg = RunConfig::load(&args.config)?;
        let me = format!("actor {}", args.actor_id);
        if args.actor_id >= cfg.run.max_actors {
            bail!(
                "{me}: actor id {} exceeds run.max_actors = {}",
                args.actor_id,
                cfg.run.max_actors
            );
        }
        let obs_dim = cfg.env.obs_dim();
        let n_actions = cfg.env.num_actions() as usize;
        let layout = cfg
            .learner
            .build_layout(obs_dim, n_actions)
            .context("building the policy layout")?;
        let seed = actor_seed(cfg.run.seed, args.actor_id, args.restart);
        let venv =
            VecEnv::new(&cfg.env, cfg.actor.num_envs, seed).context("building the worlds")?;
        Ok(Self {
            limits: Limits::with_max_actors(cfg.run.max_actors as usize),
            config_hash: cfg.config_hash(),
            rng: SplitMix64::new(derive_seed(seed, stream::EXPLORATION)),
            args,
            cfg,
            me,
            obs_dim,
            n_actions,
            layout,
            venv,
        })
    }
}

/// The actor's ports, opened once the run accepted it.
struct Ports {
    /// This process's start time, ns since the epoch: tells the learner a restarted actor id
    /// from its previous incarnation.
    incarnation: u64,
    tx: proto::TransitionSender<Ipc>,
    weights: proto::WeightsSubscriber<Ipc>,
    control: proto::ControlSubscriber<Ipc>,
    counters: proto::CountersPublisher<Ipc>,
    pace: proto::PaceSubscriber<Ipc>,
    /// The learner's announcements: a restarted learner is noticed here.
    run_info: proto::RunInfoWatcher<Ipc>,
    /// The learner the actor sends to (from its announcement).
    learner: proto::RunInfo,
    /// When the announcements were last checked.
    last_run_info_check: Instant,
    /// Learner incarnations this actor has sent to (1 + the restarts it followed).
    learners_seen: u64,
}

/// The policy the actor acts with.
struct Behaviour {
    /// None until the first weights arrive (the learner's initial weights have version 0).
    policy: Option<Policy>,
    /// Version of the loaded weights (0 before any).
    version: u64,
    /// Epsilon of this actor, from the weights header.
    epsilon: f32,
    /// Publication time of the loaded weights (tells a resumed learner's older version from
    /// a stale message).
    published_unix_ns: u64,
}

/// What the actor counts and reports.
struct Tally {
    steps: u64,
    episodes: u64,
    returns: Window,
    lengths: Window,
    /// Time spent choosing actions and stepping the worlds.
    busy: Duration,
    /// Time spent waiting for the learner to catch up with its replay ratio.
    paused: Duration,
    last_counters: Instant,
    /// Weight publications refused (the actor kept its previous weights).
    weights_refused: u64,
    /// When a refusal was last reported on stderr, and refusals not reported since.
    weights_refused_line: (Option<Instant>, u64),
}

/// An actor that has joined its run.
struct Actor {
    s: Setup,
    ports: Ports,
    behaviour: Behaviour,
    tally: Tally,
    /// The pacing level and what this actor stepped since it arrived.
    pacer: Pacer,
    /// Per-env transition sequence numbers.
    seqs: Vec<u64>,
    actions: Vec<u32>,
    /// A continuous policy's drawn commands (unit coordinates, unclipped).
    commands: Vec<[f32; 2]>,
    logps: Vec<f32>,
    keys: Vec<u64>,
    /// The observations the actions were chosen on.
    prev_obs: Vec<f32>,
}

impl Actor {
    /// Waits for the learner's announcement, checks that this actor fits the run (config hash,
    /// observation and action sizes) and opens every port.
    fn join(s: Setup, node: &Node<Ipc>) -> Result<Self> {
        let me = &s.me;
        let info = proto::wait_for_run_info(
            node,
            &s.args.prefix,
            &s.limits,
            Duration::from_millis(s.cfg.actor.join_timeout_ms),
        )
        .with_context(|| format!("{me}: joining the run"))?;
        proto::check_join(
            &info,
            "actor",
            &proto::JoinExpectation {
                config_hash: s.config_hash,
                obs_dim: s.obs_dim as u32,
                n_actions: s.n_actions as u32,
            },
        )
        .with_context(|| format!("{me}: refused by the run"))?;
        let incarnation = proto::unix_ns();
        let mut tx = proto::TransitionSender::new(
            node,
            &s.limits,
            s.args.actor_id,
            incarnation,
            s.config_hash,
            s.obs_dim,
            s.cfg.actor.batch_len,
            Duration::from_millis(s.cfg.actor.send_timeout_ms),
        )
        .with_context(|| format!("{me}: creating the transition sender"))?;
        tx.address_learner(info.incarnation)?;
        let ports = Ports {
            incarnation,
            tx,
            weights: proto::WeightsSubscriber::new(node, &s.limits)?,
            control: proto::ControlSubscriber::new(node, &s.limits)?,
            counters: proto::CountersPublisher::new(node, &s.limits)?,
            pace: proto::PaceSubscriber::new(node, &s.limits)?,
            run_info: proto::RunInfoWatcher::new(node, &s.limits)?,
            learner: info,
            last_run_info_check: Instant::now(),
            learners_seen: 1,
        };
        let k = s.cfg.actor.num_envs;
        let pacer = Pacer::for_run(&s.cfg);
        Ok(Self {
            prev_obs: s.venv.obs.clone(),
            s,
            ports,
            behaviour: Behaviour {
                policy: None,
                version: 0,
                epsilon: 1.0,
                published_unix_ns: 0,
            },
            tally: Tally {
                steps: 0,
                episodes: 0,
                returns: Window::new(100),
                lengths: Window::new(100),
                busy: Duration::ZERO,
                paused: Duration::ZERO,
                // In the past, so the first loop turn publishes.
                last_counters: Instant::now() - Duration::from_secs(10),
                weights_refused: 0,
                weights_refused_line: (None, 0),
            },
            pacer,
            seqs: vec![0; k],
            actions: vec![0; k],
            commands: vec![[0.0; 2]; k],
            logps: vec![0.0; k],
            keys: vec![0; k],
        })
    }

    /// Steps the worlds until a stop; returns why it stopped.
    fn run_loop(&mut self) -> Result<&'static str> {
        loop {
            if let Some(reason) = self.poll_stop()? {
                return Ok(reason);
            }
            self.refresh_weights()?;
            // Once per loop turn, whether the turn steps the worlds or waits for the learner.
            self.publish_counters_if_due()?;
            if self.follow_learner()? {
                // The learner is gone: keep the worlds as they are until its successor
                // announces itself (the launcher restarts it, or stops the run).
                self.wait_for_learner()?;
                continue;
            }
            if self.learner_is_behind()? {
                self.wait_for_learner()?;
                continue;
            }
            self.act()?;
            self.send_transitions()?;
        }
    }

    /// Flushes the transitions still held, publishes the final counters and prints the
    /// summaries.
    fn shutdown(mut self, stop_reason: &str) -> Result<()> {
        let s = self
            .ports
            .tx
            .finish(Duration::from_millis(self.s.cfg.actor.send_timeout_ms))
            .with_context(|| format!("{}: flushing transitions", self.s.me))?;
        self.publish_counters()?;
        let (me, t, version) = (&self.s.me, &self.tally, self.behaviour.version);
        navfleet_core::elog!(
            "{me}: stopped ({stop_reason}) after pausing {:.1} s for the learner: env_steps={} delivered={} dropped={} lost={} unacknowledged={} episodes={} weight_version={version}",
            t.paused.as_secs_f64(), t.steps, s.delivered, s.dropped, s.lost, s.unacknowledged, t.episodes
        );
        // Machine-readable summary for the launcher and tests.
        navfleet_core::out!(
            "ACTOR_SUMMARY actor_id={} env_steps={} produced={} delivered={} dropped={} lost={} unacknowledged={} acknowledged={} acknowledged_by_last_learner={} learner_restarts_seen={} episodes={} weights_refused={} {}",
            self.s.args.actor_id, t.steps, s.produced, s.delivered, s.dropped, s.lost, s.unacknowledged, s.acknowledged, s.acknowledged_by_current, self.ports.learners_seen - 1, t.episodes, t.weights_refused,
            proto::auth::refusals().key_values()
        );
        Ok(())
    }

    /// The reason to stop now, if any: a signal, `max_steps`, or a stop command (which also
    /// raises the process-wide stop flag).
    fn poll_stop(&mut self) -> Result<Option<&'static str>> {
        if signals::stop_requested() {
            return Ok(Some("signal"));
        }
        let max_steps = self.s.args.max_steps;
        if max_steps > 0 && self.tally.steps >= max_steps {
            return Ok(Some("max_steps"));
        }
        if self.ports.control.stop_requested()? {
            signals::request_stop();
            return Ok(Some("stop command"));
        }
        Ok(None)
    }

    /// Loads the newest weights if their version differs from the loaded one. Unusable weights
    /// (wrong layout or length, non-finite values, epsilon outside [0, 1], an older version
    /// than the loaded one) are refused: the actor keeps acting with what it has, counts the
    /// refusal (`weights_refused` in its counters) and says so on stderr at most once a second.
    fn refresh_weights(&mut self) -> Result<()> {
        let Some(sample) = self.ports.weights.latest()? else {
            return Ok(());
        };
        let h = *sample.user_header();
        if h.published_unix_ns < self.ports.learner.incarnation {
            // Published before the followed learner started: a dead learner's weights, which
            // iceoryx2 can still deliver as history to a restarted actor. Not a fault: ignored.
            return Ok(());
        }
        let b = &self.behaviour;
        if b.policy.is_some() && b.version == h.version {
            return Ok(());
        }
        match self.load_weights(&h, sample.payload()) {
            Ok(()) => Ok(()),
            Err(e) => {
                self.refused_weights(&e);
                Ok(())
            }
        }
    }

    fn load_weights(&mut self, h: &proto::WeightsHeader, payload: &[f32]) -> Result<()> {
        let layout = &self.s.layout;
        let b = &mut self.behaviour;
        // An older version is a stale message unless it was published later than the loaded
        // weights: then the learner was resumed from an older checkpoint, and its weights are
        // the run's weights now.
        if b.policy.is_some() && h.version < b.version && h.published_unix_ns <= b.published_unix_ns
        {
            bail!(
                "weights version {} is older than the loaded version {}",
                h.version,
                b.version
            );
        }
        proto::check_weights(h, payload.len(), layout.layout_hash(), layout.n_params())
            .with_context(|| format!("weights version {}", h.version))?;
        let policy = Policy::from_flat(layout, payload)
            .with_context(|| format!("loading weights version {}", h.version))?;
        b.policy = Some(policy);
        b.version = h.version;
        b.published_unix_ns = h.published_unix_ns;
        b.epsilon = if h.apex_actors > 1 {
            apex_epsilon(
                h.epsilon as f64,
                h.apex_alpha as f64,
                self.s.args.actor_id as usize,
                h.apex_actors as usize,
            ) as f32
        } else {
            h.epsilon
        };
        Ok(())
    }

    fn refused_weights(&mut self, e: &anyhow::Error) {
        let t = &mut self.tally;
        t.weights_refused += 1;
        let (last, unreported) = &mut t.weights_refused_line;
        *unreported += 1;
        if last.is_none_or(|l| l.elapsed() >= Duration::from_secs(1)) {
            let version = self.behaviour.version;
            let keeps = if self.behaviour.policy.is_some() {
                format!("keeps acting with version {version}")
            } else {
                "keeps acting uniformly at random".into()
            };
            navfleet_core::elog!(
                "{}: refused weights ({unreported} since the last report, {} in all): {e:#}; {keeps}",
                self.s.me,
                t.weights_refused
            );
            *last = Some(Instant::now());
            *unreported = 0;
        }
    }

    fn publish_counters_if_due(&mut self) -> Result<()> {
        let every = Duration::from_millis(self.s.cfg.actor.counters_interval_ms);
        if self.tally.last_counters.elapsed() >= every {
            // Keeps the current learner's receipt fresh: if that learner dies, what it had
            // acknowledged is known to within one counters interval.
            self.ports.tx.acknowledged()?;
            self.publish_counters()?;
            self.tally.last_counters = Instant::now();
        }
        Ok(())
    }

    fn publish_counters(&mut self) -> Result<()> {
        let s = self.ports.tx.stats();
        let t = &self.tally;
        self.ports.counters.publish(Counters {
            role: role::ACTOR,
            id: self.s.args.actor_id,
            pid: std::process::id(),
            incarnation: self.ports.incarnation,
            env_steps: t.steps,
            transitions: s.delivered,
            messages: s.batches,
            drops: s.dropped + s.unacknowledged + s.lost,
            episodes: t.episodes,
            weight_version: self.behaviour.version,
            busy_ns: t.busy.as_nanos() as u64,
            transport_ns: s.transport_ns,
            episode_return_avg: t.returns.mean(),
            episode_len_avg: t.lengths.mean(),
            eval_success: f32::NAN,
            loss: f32::NAN,
            policy_lag_min: f32::NAN,
            policy_lag_mean: f32::NAN,
            policy_lag_max: f32::NAN,
            weights_refused: t.weights_refused,
            ..Default::default()
        })?;
        Ok(())
    }

    /// Every 100 ms: readdresses the transitions to a restarted learner once it announces itself
    /// (what its predecessor never acknowledged is counted lost) and checks that the learner
    /// still lives. Returns true while no learner is alive to send to.
    fn follow_learner(&mut self) -> Result<bool> {
        let p = &mut self.ports;
        if p.last_run_info_check.elapsed() < Duration::from_millis(100) {
            return Ok(false);
        }
        p.last_run_info_check = Instant::now();
        if let Some(info) = p.run_info.newer_than(p.learner.incarnation)? {
            {
                let me = &self.s.me;
                proto::check_join(
                    &info,
                    "actor",
                    &proto::JoinExpectation {
                        config_hash: self.s.config_hash,
                        obs_dim: self.s.obs_dim as u32,
                        n_actions: self.s.n_actions as u32,
                    },
                )
                .with_context(|| format!("{me}: refused by the restarted learner"))?;
                let lost = p.tx.address_learner(info.incarnation)?;
                navfleet_core::elog!(
                    "{me}: the learner restarted (pid {} -> {}); {lost} transitions it had not acknowledged are counted lost",
                    p.learner.learner_pid, info.learner_pid
                );
                p.learner = info;
                p.learners_seen += 1;
                // The restarted learner paces afresh.
                self.pacer = Pacer::for_run(&self.s.cfg);
            }
        }
        Ok(!proto::process_alive(self.ports.learner.learner_pid))
    }

    /// With pacing on: reads the newest pacing messages and says whether the learner has
    /// received all the env steps its replay ratio allows for now.
    fn learner_is_behind(&mut self) -> Result<bool> {
        if !self.s.cfg.actor.pace {
            return Ok(false);
        }
        if let Some(p) = self.ports.pace.latest()? {
            // A pacing message sent before the followed learner started is a dead learner's
            // (iceoryx2 can still deliver its history to a restarted actor): ignored.
            if p.unix_ns >= self.ports.learner.incarnation {
                self.pacer.adopt(p, self.tally.steps);
            }
        }
        let weights = self
            .behaviour
            .policy
            .as_ref()
            .map(|_| self.behaviour.version);
        Ok(self.pacer.must_wait(self.tally.steps, weights))
    }

    /// Hands the learner what we have and waits a little.
    fn wait_for_learner(&mut self) -> Result<()> {
        let t = Instant::now();
        self.ports.tx.flush()?;
        std::thread::sleep(Duration::from_micros(500));
        self.tally.paused += t.elapsed();
        Ok(())
    }

    /// Chooses one action per world and steps every world once.
    fn act(&mut self) -> Result<()> {
        if self.replaying() {
            return Ok(());
        }
        let t0 = Instant::now();
        let (k, n_actions) = (self.s.cfg.actor.num_envs, self.s.n_actions);
        let continuous = self.s.layout.is_gaussian();
        let venv = &mut self.s.venv;
        let rng = &mut self.s.rng;
        self.prev_obs.copy_from_slice(&venv.obs);
        match &self.behaviour.policy {
            None if continuous => {
                // No weights yet: commands uniform over the box, whose density in unit
                // coordinates is 1/4 (each axis spans 2).
                for (c, lp) in self.commands.iter_mut().zip(self.logps.iter_mut()) {
                    *c = [2.0 * rng.next_f32() - 1.0, 2.0 * rng.next_f32() - 1.0];
                    *lp = -(4.0f32).ln();
                }
            }
            None => {
                // No weights yet: uniform random actions (DQN fills its replay buffer with them
                // anyway); never wait for the learner.
                let uniform_logp = -(n_actions as f32).ln();
                for (a, lp) in self.actions.iter_mut().zip(self.logps.iter_mut()) {
                    *a = rng.below(n_actions as u64) as u32;
                    *lp = uniform_logp;
                }
            }
            Some(p) => {
                for (i, key) in self.keys.iter_mut().enumerate() {
                    *key = sample_key(self.s.args.actor_id, i as u32, self.seqs[i]);
                }
                let out = p.forward_batch_keyed(&self.prev_obs, k, &self.keys)?;
                let width = p.layout().n_actions;
                let epsilon = self.behaviour.epsilon;
                for i in 0..k {
                    let row = &out.primary[i * width..(i + 1) * width];
                    if let Some(log_std) = p.log_std() {
                        // A Gaussian policy: mean + std * z, its density as drawn; the env
                        // clips the command to its box.
                        let z = [
                            standard_normal(rng.next_f32(), rng.next_f32()),
                            standard_normal(rng.next_f32(), rng.next_f32()),
                        ];
                        self.logps[i] = sample_gaussian(row, log_std, &z, &mut self.commands[i]);
                        continue;
                    }
                    let (a, lp) = match self.s.cfg.learner.algo {
                        Algo::Dqn => epsilon_greedy(row, epsilon, rng.next_f32(), rng.next_f32()),
                        Algo::A2c | Algo::Ppo => sample_from_logits(row, rng.next_f32()),
                    };
                    self.actions[i] = a;
                    self.logps[i] = lp;
                }
            }
        }
        if continuous {
            venv.step_units(&self.commands)
        } else {
            venv.step(&self.actions)
        }
        .context("stepping the worlds")?;
        self.tally.busy += t0.elapsed();
        Ok(())
    }

    /// Under `--synthetic`, whether this step re-sends the first one (it has been taken).
    fn replaying(&self) -> bool {
        self.s.args.synthetic && self.tally.steps > 0
    }

    /// Queues the transitions of the last step (and counts the episodes it ended).
    fn send_transitions(&mut self) -> Result<()> {
        let replay = self.replaying();
        let venv = &self.s.venv;
        let (k, obs_dim) = (self.s.cfg.actor.num_envs, self.s.obs_dim);
        for i in 0..k {
            let mut flags = 0;
            if venv.terminated[i] && !replay {
                flags |= FLAG_TERMINATED;
            }
            if venv.truncated[i] && !replay {
                flags |= FLAG_TRUNCATED;
            }
            if flags != 0 {
                self.tally.episodes += 1;
                self.tally.returns.push(venv.final_return[i]);
                self.tally.lengths.push(venv.final_length[i] as f32);
            }
            let meta = TransitionMeta {
                seq: self.seqs[i],
                policy_version: self.behaviour.version,
                env_index: i as u32,
                action: self.actions[i],
                reward: venv.rewards[i],
                behaviour_log_prob: self.logps[i],
                flags,
                _reserved: 0,
                command: self.commands[i],
            };
            self.seqs[i] += 1;
            let obs = i * obs_dim..(i + 1) * obs_dim;
            self.ports
                .tx
                .push(meta, &self.prev_obs[obs.clone()], &venv.next_obs[obs])?;
        }
        self.tally.steps += k as u64;
        Ok(())
    }
}
