//! Learner benchmark: DQN and A2C updates/s with 1 and 2 torch threads, standalone, while an
//! ingest thread pushes synthetic transitions at the rate of two actors, and with weight export
//! every 10 updates; plus a bare tch DQN loop (tch `nn::Linear` + built-in Adam) as the baseline.
//!
//! Every figure is the median over `--repeats` runs of `--updates` updates after a warm-up.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use navfleet_core::config::{Algo, Encoder, LearnerConfig, Precision, ReplayRatio, Unlimited};
use navfleet_core::policy::{Activation, NetworkLayout};
use navfleet_core::seed::SplitMix64;
use navfleet_learner::adam::{clip_grad_norm, FlatAdam};
use navfleet_learner::guard::check_weights;
use navfleet_learner::net::TchNet;
use navfleet_learner::{IngestHandle, Learner, TransitionRef};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Kind, Reduction, Tensor};

#[derive(Parser, Debug)]
#[command(about = "navfleet learner throughput benchmark")]
struct Args {
    /// Repeats per case (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Timed DQN updates per repeat.
    #[arg(long, default_value_t = 300)]
    updates: usize,
    /// Timed A2C updates per repeat (at most 1000: the standalone case prefills every segment
    /// it trains on, and learner.a2c.max_ready_batches allows 1024 batches waiting).
    #[arg(long, default_value_t = 300, value_parser = clap::value_parser!(u64).range(1..=1000))]
    a2c_updates: u64,
    /// Timed PPO updates (rollouts of T x B transitions, each `epochs x minibatches` steps) per
    /// repeat (at most 1000, as for A2C).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=1000))]
    ppo_updates: u64,
    /// Torch thread counts to test.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1, 2])]
    threads: Vec<usize>,
    /// Observation width (LiDAR-spec study: m + 2 with m = 10).
    #[arg(long, default_value_t = 12)]
    obs_dim: usize,
    /// Actions (LiDAR-spec study, Table 2: 5).
    #[arg(long, default_value_t = 5)]
    n_actions: usize,
    /// DQN batch size.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Hidden layers of the DQN MLP.
    #[arg(long, value_delimiter = ',', default_values_t = vec![256, 256, 256])]
    hidden: Vec<usize>,
    /// Synthetic ingest rate (transitions/s) of the "while ingesting" cases.
    #[arg(long, default_value_t = 130_000.0)]
    ingest_rate: f64,
    /// Period of the synthetic ingest thread's bursts (ms): every period it pushes the
    /// transitions due since the last burst, then sleeps.
    #[arg(long, default_value_t = 1)]
    ingest_period_ms: u64,
    /// Cases to run (comma list of: bare, bf16-mixed, bf16, flat, dqn, dqn-bf16, dqn-ingest,
    /// dqn-publish, a2c, a2c-bf16, a2c-ingest, a2c-ln, a2c-ln-ingest, ppo, ppo-ingest, ppo-continuous, guard), or "all". A ratio
    /// needs its base case in the list too (bare-loop bf16 cases: bare; Learner bf16 cases:
    /// their fp32 case).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["all".to_string()])]
    cases: Vec<String>,
}

/// The numerical guard's weights check (finite, |w| <= max_abs_weight) on the DQN network's
/// exported weights: what every weight publication and checkpoint pays on top of the export.
fn guard_check_cost(a: &Args) {
    let mut l = Learner::new(dqn_cfg(a, 1), a.obs_dim, a.n_actions).expect("learner");
    let limit = l.config().guard.max_abs_weight as f32;
    let mut buf = Vec::new();
    l.export_weights(&mut buf).expect("finite initial weights");
    let per_call_us = |f: &mut dyn FnMut()| {
        median(
            (0..a.repeats.max(1))
                .map(|_| {
                    let t = Instant::now();
                    for _ in 0..200 {
                        f();
                    }
                    t.elapsed().as_secs_f64() * 1e6 / 200.0
                })
                .collect(),
        )
    };
    let n = buf.len();
    let check = per_call_us(&mut || {
        assert!(check_weights(std::hint::black_box(&buf), limit).is_ok());
    });
    let export = per_call_us(&mut || {
        l.export_weights(&mut buf).expect("finite weights");
    });
    navfleet_core::out!(
        "guard: weights check of {n} params: {check:.1} us per export (export including the check: {export:.1} us)"
    );
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Synthetic transitions at a fixed rate from 2 actors x 64 envs, in bursts every `period_ms`.
struct Ingestor {
    stop: Arc<AtomicBool>,
    pushed: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
    started: Instant,
}

impl Ingestor {
    fn start(h: IngestHandle, rate: f64, n_actions: usize, period_ms: u64) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let pushed = Arc::new(AtomicU64::new(0));
        let (s2, p2) = (stop.clone(), pushed.clone());
        let d = h.obs_dim();
        let thread = std::thread::spawn(move || {
            let mut rng = SplitMix64::new(5);
            let pool: Vec<f32> = (0..4096 * d).map(|_| rng.next_f32()).collect();
            let mut seq = vec![0u64; 128];
            let t0 = Instant::now();
            let mut sent = 0u64;
            let mut k = 0usize;
            let mut chunk: Vec<TransitionRef<'_>> = Vec::new();
            while !s2.load(Ordering::Relaxed) {
                let due = (t0.elapsed().as_secs_f64() * rate) as u64;
                chunk.clear();
                while sent < due {
                    let e = k % 128;
                    let i = k % 4095;
                    chunk.push(TransitionRef {
                        actor_id: (e / 64) as u32,
                        env_index: (e % 64) as u32,
                        seq: seq[e],
                        policy_version: 0,
                        obs: &pool[i * d..(i + 1) * d],
                        action: (k % n_actions) as u32,
                        command: [0.0; 2],
                        reward: 0.1,
                        terminated: k.is_multiple_of(499),
                        truncated: false,
                        next_obs: &pool[(i + 1) * d..(i + 2) * d],
                        behaviour_log_prob: -(n_actions as f32).ln(),
                    });
                    seq[e] += 1;
                    k += 1;
                    sent += 1;
                }
                h.push_many(chunk.iter().copied());
                std::thread::sleep(Duration::from_millis(period_ms));
            }
            p2.store(sent, Ordering::Relaxed);
        });
        Self {
            stop,
            pushed,
            thread: Some(thread),
            started: Instant::now(),
        }
    }

    /// Stops and returns the achieved rate.
    fn stop(mut self) -> f64 {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.pushed.load(Ordering::Relaxed) as f64 / self.started.elapsed().as_secs_f64()
    }
}

/// The baseline: the same DQN arithmetic with tch's own modules and optimizer, on a fixed batch.
fn bare_dqn(a: &Args) -> f64 {
    let vs = nn::VarStore::new(tch::Device::Cpu);
    let tvs = nn::VarStore::new(tch::Device::Cpu);
    let build = |p: nn::Path| {
        let mut s = nn::seq();
        let mut i = a.obs_dim as i64;
        for (k, &h) in a.hidden.iter().enumerate() {
            s = s
                .add(nn::linear(&p / k, i, h as i64, Default::default()))
                .add_fn(|x| x.relu());
            i = h as i64;
        }
        s.add(nn::linear(
            &p / "out",
            i,
            a.n_actions as i64,
            Default::default(),
        ))
    };
    let q = build(vs.root());
    let target = build(tvs.root());
    let mut opt = nn::Adam::default().build(&vs, 3e-4).unwrap();
    let b = FixedBatch::random(a);
    let mut one = || {
        let loss = b.loss(
            &q.forward(&b.obs),
            &tch::no_grad(|| target.forward(&b.next)),
        );
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(10.0);
        opt.step();
        let _ = loss.double_value(&[]);
    };
    time_updates(a.updates, &mut one)
}

/// The bare loop's layers as plain `nn::Linear`s (weights and biases reachable for casting).
fn linears(p: nn::Path, a: &Args) -> Vec<nn::Linear> {
    let mut dims: Vec<i64> = vec![a.obs_dim as i64];
    dims.extend(a.hidden.iter().map(|&h| h as i64));
    dims.push(a.n_actions as i64);
    dims.windows(2)
        .enumerate()
        .map(|(k, d)| nn::linear(&p / k, d[0], d[1], Default::default()))
        .collect()
}

/// Forward through `layers` (ReLU between them) with every matmul in `kind`: weights, biases and
/// input are cast to it (a cast that autograd differentiates back to the fp32 parameters), the
/// output is cast back to fp32 for the loss.
fn forward_as(layers: &[nn::Linear], x: &Tensor, kind: Kind) -> Tensor {
    let mut h = x.to_kind(kind);
    for (k, l) in layers.iter().enumerate() {
        let w = l.ws.to_kind(kind).tr();
        h = match &l.bs {
            // bias + h @ w^T in one op, as torch's own linear.
            Some(b) => b.to_kind(kind).addmm(&h, &w),
            None => h.matmul(&w),
        };
        if k + 1 < layers.len() {
            h = h.relu();
        }
    }
    h.to_kind(Kind::Float)
}

/// The bare loop in bfloat16: `mixed` keeps fp32 master weights, fp32 Adam and an fp32
/// loss, with the forward and backward matmuls in bf16 (autocast's recipe); otherwise everything
/// (weights, activations, gradients, Adam's moments) is bf16, the fastest it can be. On CPUs with
/// AVX-512 BF16 or AMX, oneDNN runs bf16 matmuls natively; elsewhere they are converted.
fn bare_dqn_bf16(a: &Args, mixed: bool) -> f64 {
    let mut vs = nn::VarStore::new(tch::Device::Cpu);
    let mut tvs = nn::VarStore::new(tch::Device::Cpu);
    let q = linears(vs.root(), a);
    let target = linears(tvs.root(), a);
    let bf = Kind::BFloat16;
    let b = FixedBatch::random(a);
    if mixed {
        let mut opt = nn::Adam::default().build(&vs, 3e-4).unwrap();
        let mut one = || {
            let q_next = tch::no_grad(|| forward_as(&target, &b.next, bf));
            let loss = b.loss(&forward_as(&q, &b.obs, bf), &q_next);
            opt.zero_grad();
            loss.backward();
            opt.clip_grad_norm(10.0);
            opt.step();
            let _ = loss.double_value(&[]);
        };
        return time_updates(a.updates, &mut one);
    }
    vs.bfloat16();
    tvs.bfloat16();
    let mut opt = nn::Adam::default().build(&vs, 3e-4).unwrap();
    let b = FixedBatch {
        obs: b.obs.to_kind(bf),
        next: b.next.to_kind(bf),
        act: b.act,
        rew: b.rew.to_kind(bf),
        disc: b.disc.to_kind(bf),
    };
    let fwd = |ls: &[nn::Linear], x: &Tensor| {
        let mut h = x.shallow_clone();
        for (k, l) in ls.iter().enumerate() {
            h = l.forward(&h);
            if k + 1 < ls.len() {
                h = h.relu();
            }
        }
        h
    };
    let mut one = || {
        let q_next = tch::no_grad(|| fwd(&target, &b.next));
        let loss = b.loss(&fwd(&q, &b.obs), &q_next);
        opt.zero_grad();
        loss.backward();
        opt.clip_grad_norm(10.0);
        opt.step();
        let _ = loss.double_value(&[]);
    };
    time_updates(a.updates, &mut one)
}

/// A random DQN batch reused by every update of the fixed-batch cases.
struct FixedBatch {
    obs: Tensor,
    next: Tensor,
    act: Tensor,
    rew: Tensor,
    disc: Tensor,
}

impl FixedBatch {
    fn random(a: &Args) -> Self {
        let b = a.batch as i64;
        let cpu = tch::Device::Cpu;
        Self {
            obs: Tensor::rand([b, a.obs_dim as i64], (Kind::Float, cpu)),
            next: Tensor::rand([b, a.obs_dim as i64], (Kind::Float, cpu)),
            act: Tensor::randint(a.n_actions as i64, [b, 1], (Kind::Int64, cpu)),
            rew: Tensor::rand([b], (Kind::Float, cpu)),
            disc: Tensor::full([b], 0.995, (Kind::Float, cpu)),
        }
    }

    /// DQN's Huber loss of `q` (`[B, A]`, with grad) against `r + discount * max_a q_next`.
    fn loss(&self, q: &Tensor, q_next: &Tensor) -> Tensor {
        let qsa = q.gather(1, &self.act, false).squeeze_dim(1);
        let y = &self.rew + &self.disc * q_next.amax(1, false);
        qsa.huber_loss(&y, Reduction::Mean, 1.0)
    }
}

/// TchNet (flat parameters) + FlatAdam on a fixed batch: isolates the cost of our network and
/// optimizer from replay sampling.
fn flat_dqn(a: &Args) -> f64 {
    let layout = NetworkLayout::mlp_q(
        a.obs_dim,
        a.n_actions,
        &a.hidden,
        &[],
        Activation::Relu,
        false,
    )
    .expect("benchmark layout");
    let mut q = TchNet::new(&layout, 1).expect("net");
    let target = TchNet::new(&layout, 2).expect("net");
    let mut adam = FlatAdam::new(q.n_params(), 3e-4, 1e-8);
    let b = FixedBatch::random(a);
    let mut one = || {
        let q_next = tch::no_grad(|| target.forward(&b.next, &[]).primary);
        let loss = b.loss(&q.forward(&b.obs, &[]).primary, &q_next);
        q.params_mut().zero_grad();
        loss.backward();
        let mut g = q.params().grad();
        clip_grad_norm(&mut g, 10.0);
        adam.step(q.params_mut(), &g);
        let _ = loss.double_value(&[]);
    };
    time_updates(a.updates, &mut one)
}

fn time_updates(n: usize, one: &mut dyn FnMut()) -> f64 {
    for _ in 0..20 {
        one();
    }
    let t0 = Instant::now();
    for _ in 0..n {
        one();
    }
    n as f64 / t0.elapsed().as_secs_f64()
}

fn dqn_cfg(a: &Args, threads: usize) -> LearnerConfig {
    let mut c = LearnerConfig {
        torch_threads: threads,
        ..Default::default()
    };
    c.network.hidden = a.hidden.clone();
    c.dqn.batch_size = a.batch;
    c.dqn.replay_capacity = 200_000;
    c.dqn.learning_starts = 0;
    c.dqn.replay_ratio = ReplayRatio::Max(Unlimited::Max);
    c
}

fn a2c_cfg(threads: usize, encoder: Encoder) -> LearnerConfig {
    let mut c = LearnerConfig {
        algo: Algo::A2c,
        torch_threads: threads,
        ..Default::default()
    };
    c.network.encoder = encoder;
    // Standalone runs prefill every segment they will train on.
    c.a2c.max_ready_batches = 1_000;
    c
}

fn ppo_cfg(threads: usize) -> LearnerConfig {
    let mut c = LearnerConfig {
        algo: Algo::Ppo,
        torch_threads: threads,
        ..Default::default()
    };
    c.ppo.max_ready_batches = 1_000;
    c
}

/// Runs `updates` learner updates; `ingest` adds the synthetic ingest thread, `publish` exports
/// weights every 10 updates. Returns (updates/s, achieved ingest rate).
fn learner_case(
    a: &Args,
    cfg: LearnerConfig,
    updates: usize,
    ingest: bool,
    publish: bool,
) -> (f64, f64) {
    let precision = cfg.precision;
    let mut l = Learner::new(cfg, a.obs_dim, a.n_actions).expect("learner");
    // The learner process resolves `auto` before training; here a case names its precision.
    if precision != Precision::Auto {
        l.set_precision(precision);
    }
    let on_policy = l.config().rollout_len();
    let per_update = on_policy.unwrap_or(0);
    // Prefill: DQN replay with 100k transitions; A2C and PPO with segments for the whole run
    // when standalone (drained before timing).
    let prefill = if on_policy.is_some() {
        if ingest {
            20_000
        } else {
            (updates + 30) * per_update + 1000
        }
    } else {
        100_000
    };
    {
        let h = l.ingest_handle();
        let mut rng = SplitMix64::new(3);
        let d = a.obs_dim;
        let pool: Vec<f32> = (0..1024 * d).map(|_| rng.next_f32()).collect();
        let mut seq = vec![0u64; 128];
        for k in 0..prefill {
            let e = k % 128;
            let i = k % 1023;
            let _ = h.push(&TransitionRef {
                actor_id: (e / 64) as u32,
                env_index: (e % 64) as u32,
                seq: 1_000_000_000 + seq[e],
                policy_version: 0,
                obs: &pool[i * d..(i + 1) * d],
                action: (k % a.n_actions) as u32,
                command: [0.0; 2],
                reward: 0.1,
                terminated: k.is_multiple_of(499),
                truncated: false,
                next_obs: &pool[(i + 1) * d..(i + 2) * d],
                behaviour_log_prob: -(a.n_actions as f32).ln(),
            });
            seq[e] += 1;
            if k % 50_000 == 0 {
                l.drain();
            }
        }
        l.drain();
    }
    let ing = ingest.then(|| {
        Ingestor::start(
            l.ingest_handle(),
            a.ingest_rate,
            a.n_actions,
            a.ingest_period_ms,
        )
    });
    let mut buf = Vec::new();
    let mut run = |n: usize, l: &mut Learner| -> (usize, Duration) {
        let mut drain_time = Duration::ZERO;
        let mut done = 0;
        let mut last = Instant::now();
        while done < n {
            if last.elapsed() > Duration::from_secs(10) {
                navfleet_core::elog!("no update possible for 10 s (no data); stopping this case");
                break;
            }
            let td = Instant::now();
            l.drain();
            drain_time += td.elapsed();
            if l.update_now().is_some() {
                done += 1;
                last = Instant::now();
                if publish && l.publish_due() {
                    let _ = l.export_weights(&mut buf);
                }
            } else if on_policy.is_some() {
                // Standalone A2C or PPO ran out of prefilled segments: should not happen by design.
                std::thread::yield_now();
            }
        }
        (done, drain_time)
    };
    run(20, &mut l);
    let t0 = Instant::now();
    let (n, drain_time) = run(updates, &mut l);
    let total = t0.elapsed().as_secs_f64();
    let ups = n as f64 / total;
    if std::env::var_os("LEARNER_BENCH_VERBOSE").is_some() {
        navfleet_core::elog!(
            "  drain took {:.1}% of the timed loop",
            100.0 * drain_time.as_secs_f64() / total
        );
    }
    let rate = ing.map(|i| i.stop()).unwrap_or(0.0);
    (ups, rate)
}

/// One benchmark case: name, the case it is compared with (ratio per repeat), and the runner.
type Runner<'a> = Box<dyn FnMut() -> (f64, f64) + 'a>;

fn main() {
    let a = Args::parse();
    let all = a.cases.iter().any(|c| c == "all");
    let want = |c: &str| all || a.cases.iter().any(|x| x == c);
    navfleet_core::out!(
        "learner-bench: obs_dim {} actions {} DQN batch {} hidden {:?}; A2C T=5 B=16; PPO T=32 B=32, 4 epochs x 4 minibatches; \
         ingest {} transitions/s; median of {} repeats (cases interleaved within each repeat, \
         ratios are medians of per-repeat ratios)",
        a.obs_dim,
        a.n_actions,
        a.batch,
        a.hidden,
        a.ingest_rate,
        a.repeats
    );
    if want("guard") {
        guard_check_cost(&a);
    }
    for &th in &a.threads {
        tch::set_num_threads(th as i32);
        let mut cases: Vec<(&str, Option<&str>, Runner<'_>)> = Vec::new();
        let ar = &a;
        const BARE: &str = "bare tch DQN loop (nn::Linear + nn::Adam), fixed batch";
        if want("bare") {
            cases.push((BARE, None, Box::new(move || (bare_dqn(ar), 0.0))));
        }
        if want("bf16-mixed") {
            cases.push((
                "bare loop, bf16 matmuls, fp32 master weights",
                Some(BARE),
                Box::new(move || (bare_dqn_bf16(ar, true), 0.0)),
            ));
        }
        if want("bf16") {
            cases.push((
                "bare loop, all bf16 (weights, grads, Adam)",
                Some(BARE),
                Box::new(move || (bare_dqn_bf16(ar, false), 0.0)),
            ));
        }
        if want("flat") {
            cases.push((
                "TchNet + FlatAdam DQN, fixed batch",
                Some("bare tch DQN loop (nn::Linear + nn::Adam), fixed batch"),
                Box::new(move || (flat_dqn(ar), 0.0)),
            ));
        }
        const DQN: &str = "Learner DQN standalone (replay sampling)";
        if want("dqn") {
            cases.push((
                DQN,
                Some("bare tch DQN loop (nn::Linear + nn::Adam), fixed batch"),
                Box::new(move || learner_case(ar, dqn_cfg(ar, th), ar.updates, false, false)),
            ));
        }
        if want("dqn-bf16") {
            cases.push((
                "Learner DQN standalone, bf16 mixed",
                Some(DQN),
                Box::new(move || {
                    let mut c = dqn_cfg(ar, th);
                    c.precision = Precision::Bf16Mixed;
                    learner_case(ar, c, ar.updates, false, false)
                }),
            ));
        }
        if want("dqn-ingest") {
            cases.push((
                "Learner DQN + ingest thread",
                Some(DQN),
                Box::new(move || learner_case(ar, dqn_cfg(ar, th), ar.updates, true, false)),
            ));
        }
        if want("dqn-publish") {
            cases.push((
                "Learner DQN + export every 10 updates",
                Some(DQN),
                Box::new(move || learner_case(ar, dqn_cfg(ar, th), ar.updates, false, true)),
            ));
        }
        if want("dqn-ingest") && want("dqn-publish") {
            cases.push((
                "Learner DQN + ingest + export/10",
                Some(DQN),
                Box::new(move || learner_case(ar, dqn_cfg(ar, th), ar.updates, true, true)),
            ));
        }
        const A2C: &str = "Learner A2C MLP 3x256 standalone";
        const A2C_LN: &str = "Learner A2C Local Notion standalone";
        if want("a2c") {
            cases.push((
                A2C,
                None,
                Box::new(move || {
                    learner_case(
                        ar,
                        a2c_cfg(th, Encoder::Mlp),
                        ar.a2c_updates as usize,
                        false,
                        false,
                    )
                }),
            ));
        }
        if want("a2c-bf16") {
            cases.push((
                "Learner A2C MLP 3x256 standalone, bf16 mixed",
                Some(A2C),
                Box::new(move || {
                    let mut c = a2c_cfg(th, Encoder::Mlp);
                    c.precision = Precision::Bf16Mixed;
                    learner_case(ar, c, ar.a2c_updates as usize, false, false)
                }),
            ));
        }
        if want("a2c-ingest") {
            cases.push((
                "Learner A2C MLP + ingest + export/10",
                Some(A2C),
                Box::new(move || {
                    learner_case(
                        ar,
                        a2c_cfg(th, Encoder::Mlp),
                        ar.a2c_updates as usize,
                        true,
                        true,
                    )
                }),
            ));
        }
        if want("a2c-ln") {
            cases.push((
                A2C_LN,
                None,
                Box::new(move || {
                    learner_case(
                        ar,
                        a2c_cfg(th, Encoder::LocalNotion),
                        ar.a2c_updates as usize,
                        false,
                        false,
                    )
                }),
            ));
        }
        if want("a2c-ln-ingest") {
            cases.push((
                "Learner A2C Local Notion + ingest + export/10",
                Some(A2C_LN),
                Box::new(move || {
                    learner_case(
                        ar,
                        a2c_cfg(th, Encoder::LocalNotion),
                        ar.a2c_updates as usize,
                        true,
                        true,
                    )
                }),
            ));
        }
        const PPO: &str = "Learner PPO MLP 3x256 standalone (1024/rollout, 4x4 steps)";
        if want("ppo") {
            cases.push((
                PPO,
                None,
                Box::new(move || {
                    learner_case(ar, ppo_cfg(th), ar.ppo_updates as usize, false, false)
                }),
            ));
        }
        if want("ppo-ingest") {
            cases.push((
                "Learner PPO MLP + ingest + export/10",
                Some(PPO),
                Box::new(move || {
                    learner_case(ar, ppo_cfg(th), ar.ppo_updates as usize, true, true)
                }),
            ));
        }
        if want("ppo-continuous") {
            cases.push((
                "Learner PPO MLP, Gaussian (v, omega) head",
                Some(PPO),
                Box::new(move || {
                    let mut c = ppo_cfg(th);
                    c.ppo.actions = navfleet_core::config::PpoActions::Continuous;
                    learner_case(ar, c, ar.ppo_updates as usize, false, false)
                }),
            ));
        }
        let names: Vec<&str> = cases.iter().map(|c| c.0).collect();
        let mut ups: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
        let mut rates: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
        for _ in 0..a.repeats {
            for (k, c) in cases.iter_mut().enumerate() {
                let (u, r) = (c.2)();
                ups[k].push(u);
                rates[k].push(r);
            }
        }
        for (k, c) in cases.iter().enumerate() {
            let mut line = format!(
                "threads {th} | {:<52} | {:8.1} updates/s",
                c.0,
                median(ups[k].clone())
            );
            let r = median(rates[k].clone());
            if r > 0.0 {
                line += &format!(" | ingest {r:.0}/s");
            }
            if let Some(base) = c.1.and_then(|b| names.iter().position(|n| *n == b)) {
                let ratios: Vec<f64> = ups[k].iter().zip(&ups[base]).map(|(x, y)| x / y).collect();
                line += &format!(" | {:.1}% of '{}'", 100.0 * median(ratios), names[base]);
            }
            navfleet_core::out!("{line}");
        }
    }
}
