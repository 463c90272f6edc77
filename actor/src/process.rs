//! The actor process: K vectorized worlds, batched pure-Rust inference, epsilon-greedy (DQN) or
//! sampling (A2C), transitions out over iceoryx2, weights in whenever their version changes
//! (never waiting for the learner), counters out about twice a second.

use anyhow::{bail, Context, Result};
use navfleet_core::config::Algo;
use navfleet_core::config::RunConfig;
use navfleet_core::policy::{epsilon_greedy, sample_from_logits, sample_key, Policy};
use navfleet_core::seed::{actor_seed, derive_seed, stream, SplitMix64};
use navfleet_core::signals;
use navfleet_core::sim::VecEnv;
use navfleet_protocol::{
    self as proto, control, role, Counters, Ipc, Limits, TransitionMeta, FLAG_TERMINATED,
    FLAG_TRUNCATED,
};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the launcher tells an actor.
#[derive(Debug, Clone)]
pub struct ActorArgs {
    /// Resolved run config file.
    pub config: PathBuf,
    /// iceoryx2 run prefix.
    pub prefix: String,
    /// Actor id, 0-based.
    pub actor_id: u32,
    /// How many times this actor id was restarted before (seeds differ per restart).
    pub restart: u32,
    /// Stop after this many env steps (0 = run until told to stop). For benchmarks and tests.
    pub max_steps: u64,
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

/// Runs an actor until a stop (signal, control message, or `max_steps`).
pub fn run(args: ActorArgs) -> Result<()> {
    signals::install();
    let cfg = RunConfig::load(&args.config)?;
    let limits = Limits::with_max_actors(cfg.run.max_actors as usize);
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
    let layout_hash = layout.layout_hash();
    let n_params = layout.n_params();
    let config_hash = cfg.config_hash();
    let k = cfg.actor.num_envs;
    let seed = actor_seed(cfg.run.seed, args.actor_id, args.restart);
    let mut venv = VecEnv::new(&cfg.env, k, seed).context("building the worlds")?;
    let mut rng = SplitMix64::new(derive_seed(seed, stream::EXPLORATION));

    let node = proto::create_node::<Ipc>(&args.prefix, &format!("actor{}", args.actor_id))
        .with_context(|| format!("{me}: creating iceoryx2 node"))?;
    let info = proto::wait_for_run_info(
        &node,
        &args.prefix,
        &limits,
        Duration::from_millis(cfg.actor.join_timeout_ms),
    )
    .with_context(|| format!("{me}: joining the run"))?;
    proto::check_join(
        &info,
        "actor",
        &proto::JoinExpectation {
            config_hash,
            obs_dim: obs_dim as u32,
            n_actions: n_actions as u32,
        },
    )
    .with_context(|| format!("{me}: refused by the run"))?;
    let incarnation = proto::unix_ns();
    let mut tx = proto::TransitionSender::new(
        &node,
        &limits,
        args.actor_id,
        incarnation,
        config_hash,
        obs_dim,
        cfg.actor.batch_len,
        Duration::from_millis(cfg.actor.send_timeout_ms),
    )
    .with_context(|| format!("{me}: creating the transition sender"))?;
    let weights = proto::WeightsSubscriber::new(&node, &limits)?;
    let control_sub = proto::services::open_control(&node, &limits)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{me}: control subscriber: {e:?}"))?;
    let mut counters = proto::CountersPublisher::new(&node, &limits)?;
    let pace = proto::services::open_pace(&node, &limits)?
        .subscriber_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("{me}: pace subscriber: {e:?}"))?;
    let mut pace_level = proto::Pace {
        env_steps_allowed: u64::MAX,
        ..Default::default()
    };
    let mut paused = Duration::ZERO;

    let mut policy: Option<Policy> = None;
    // None until the first weights arrive (the learner's initial weights have version 0).
    let mut loaded: Option<u64> = None;
    let mut version = 0u64;
    let mut epsilon = 1.0f32;
    let mut seqs = vec![0u64; k];
    let mut actions = vec![0u32; k];
    let mut logps = vec![0f32; k];
    let mut prev_obs = venv.obs.clone();
    let mut keys = vec![0u64; k];
    let mut returns = Window::new(100);
    let mut lengths = Window::new(100);
    let mut episodes = 0u64;
    let mut steps = 0u64;
    let mut busy = Duration::ZERO;
    let mut last_counters = Instant::now() - Duration::from_secs(10);
    let counters_every = Duration::from_millis(cfg.actor.counters_interval_ms);
    let uniform_logp = -(n_actions as f32).ln();
    let mut stop_reason = "signal";

    let publish = |counters: &mut proto::CountersPublisher<Ipc>,
                   tx: &proto::TransitionSender<Ipc>,
                   steps: u64,
                   episodes: u64,
                   version: u64,
                   busy: Duration,
                   returns: &Window,
                   lengths: &Window|
     -> Result<()> {
        let s = tx.stats();
        counters.publish(Counters {
            role: role::ACTOR,
            id: args.actor_id,
            pid: std::process::id(),
            incarnation,
            env_steps: steps,
            transitions: s.delivered,
            messages: s.batches,
            drops: s.dropped + s.unacknowledged,
            episodes,
            weight_version: version,
            busy_ns: busy.as_nanos() as u64,
            transport_ns: s.transport_ns,
            episode_return_avg: returns.mean(),
            episode_len_avg: lengths.mean(),
            eval_success: f32::NAN,
            loss: f32::NAN,
            policy_lag_min: f32::NAN,
            policy_lag_mean: f32::NAN,
            policy_lag_max: f32::NAN,
            ..Default::default()
        })?;
        Ok(())
    };

    loop {
        if signals::stop_requested() {
            break;
        }
        if args.max_steps > 0 && steps >= args.max_steps {
            stop_reason = "max_steps";
            break;
        }
        while let Some(c) = control_sub
            .receive()
            .map_err(|e| anyhow::anyhow!("{me}: control receive: {e:?}"))?
        {
            if c.kind == control::STOP {
                signals::request_stop();
                stop_reason = "stop command";
            }
        }
        if signals::stop_requested() {
            break;
        }
        if let Some(sample) = weights.latest()? {
            let h = *sample.user_header();
            if loaded != Some(h.version) {
                proto::check_weights(&h, sample.payload().len(), layout_hash, n_params)
                    .with_context(|| format!("{me}: weights version {}", h.version))?;
                policy = Some(
                    Policy::from_flat(&layout, sample.payload())
                        .with_context(|| format!("{me}: loading weights version {}", h.version))?,
                );
                version = h.version;
                loaded = Some(h.version);
                epsilon = if h.apex_actors > 1 {
                    navfleet_core::config::apex_epsilon(
                        h.epsilon as f64,
                        h.apex_alpha as f64,
                        args.actor_id as usize,
                        h.apex_actors as usize,
                    ) as f32
                } else {
                    h.epsilon
                };
            }
        }
        // Once per loop turn, whether the turn steps the worlds or waits for the learner.
        if last_counters.elapsed() >= counters_every {
            publish(
                &mut counters,
                &tx,
                steps,
                episodes,
                version,
                busy,
                &returns,
                &lengths,
            )?;
            last_counters = Instant::now();
        }
        if cfg.actor.pace {
            while let Some(p) = pace
                .receive()
                .map_err(|e| anyhow::anyhow!("{me}: pace receive: {e:?}"))?
            {
                pace_level = *p;
            }
            if pace_level.env_steps_received >= pace_level.env_steps_allowed {
                // The learner is behind its replay ratio: hand it what we have and wait.
                let t = Instant::now();
                tx.flush()?;
                std::thread::sleep(Duration::from_micros(500));
                paused += t.elapsed();
                continue;
            }
        }
        let t0 = Instant::now();
        prev_obs.copy_from_slice(&venv.obs);
        match &policy {
            None => {
                // No weights yet: uniform random actions (DQN fills its replay buffer with them
                // anyway); never wait for the learner.
                for (a, lp) in actions.iter_mut().zip(logps.iter_mut()) {
                    *a = rng.below(n_actions as u64) as u32;
                    *lp = uniform_logp;
                }
            }
            Some(p) => {
                for (i, key) in keys.iter_mut().enumerate() {
                    *key = sample_key(args.actor_id, i as u32, seqs[i]);
                }
                let out = p.forward_batch_keyed(&prev_obs, k, &keys)?;
                for i in 0..k {
                    let row = &out.primary[i * n_actions..(i + 1) * n_actions];
                    let (a, lp) = match cfg.learner.algo {
                        Algo::Dqn => epsilon_greedy(row, epsilon, rng.next_f32(), rng.next_f32()),
                        Algo::A2c => sample_from_logits(row, rng.next_f32()),
                    };
                    actions[i] = a;
                    logps[i] = lp;
                }
            }
        }
        venv.step(&actions).context("stepping the worlds")?;
        busy += t0.elapsed();
        for i in 0..k {
            let mut flags = 0;
            if venv.terminated[i] {
                flags |= FLAG_TERMINATED;
            }
            if venv.truncated[i] {
                flags |= FLAG_TRUNCATED;
            }
            if flags != 0 {
                episodes += 1;
                returns.push(venv.final_return[i]);
                lengths.push(venv.final_length[i] as f32);
            }
            let meta = TransitionMeta {
                seq: seqs[i],
                policy_version: version,
                env_index: i as u32,
                action: actions[i],
                reward: venv.rewards[i],
                behaviour_log_prob: logps[i],
                flags,
                _reserved: 0,
            };
            seqs[i] += 1;
            tx.push(
                meta,
                &prev_obs[i * obs_dim..(i + 1) * obs_dim],
                &venv.next_obs[i * obs_dim..(i + 1) * obs_dim],
            )?;
        }
        steps += k as u64;
    }
    let s = tx
        .finish(Duration::from_millis(cfg.actor.send_timeout_ms))
        .with_context(|| format!("{me}: flushing transitions"))?;
    publish(
        &mut counters,
        &tx,
        steps,
        episodes,
        version,
        busy,
        &returns,
        &lengths,
    )?;
    eprintln!(
        "{me}: stopped ({stop_reason}) after pausing {:.1} s for the learner: env_steps={steps} delivered={} dropped={} unacknowledged={} episodes={episodes} weight_version={version}",
        paused.as_secs_f64(), s.delivered, s.dropped, s.unacknowledged
    );
    // Machine-readable summary for the launcher and tests.
    println!(
        "ACTOR_SUMMARY actor_id={} env_steps={steps} produced={} delivered={} dropped={} unacknowledged={} episodes={episodes}",
        args.actor_id, s.produced, s.delivered, s.dropped, s.unacknowledged
    );
    Ok(())
}
