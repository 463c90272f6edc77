//! sim-bench: env steps per second of the simulation on one core (figures in docs/benchmarks.md,
//! "Simulation").
//!
//! Steps a `VecEnv` (auto-reset included, so reset cost is part of the figure) with uniformly
//! random actions from a seeded RNG, and reports steps/s and us/step per repeat plus the median.
//!
//! Examples:
//!   sim-bench --config configs/worlds/train_room.toml --config configs/lidar/A1.toml
//!   sim-bench --suite          # the cases of docs/benchmarks.md, "Simulation"
//!   sim-bench --suite --caster both   # the LiDAR's two ray casters, repeats interleaved

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use navfleet_core::seed::SplitMix64;
use navfleet_core::sim::config::Caster;
use navfleet_core::sim::{Env, EnvConfig, VecEnv};

/// `--caster`: which ray caster(s) to time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CasterArg {
    /// The config's own (`lidar.caster`, default `shapes`).
    Config,
    /// The primitive-shape caster.
    Shapes,
    /// rapier's query pipeline.
    Rapier,
    /// Both, each repeat timing shapes then rapier on twin VecEnvs (same seeds), so the ratio is
    /// taken under the same load.
    Both,
}

#[derive(Debug, Parser)]
#[command(about = "Simulation throughput: env steps/s on one core")]
struct Args {
    /// Env config files, deep-merged in order (e.g. a world then a LiDAR spec). Default: the
    /// built-in default (LiDAR-spec study training room, A1).
    #[arg(long = "config")]
    configs: Vec<PathBuf>,
    /// Run the standard cases instead: train_room+A1, dynamic_room+A3, unseen_dynamic+A3,
    /// random_000. Paths are relative to --configs-dir.
    #[arg(long)]
    suite: bool,
    /// Folder holding worlds/ and lidar/ (for --suite).
    #[arg(long, default_value = "configs")]
    configs_dir: PathBuf,
    /// Env steps per repeat (summed over envs).
    #[arg(long, default_value_t = 200_000)]
    steps: u64,
    /// Timed repeats (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Envs in the VecEnv, stepped round-robin on this one thread.
    #[arg(long, default_value_t = 1)]
    envs: usize,
    /// Root seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Instead of timing: write the trajectory of one `Env::new(cfg, seed)` under seeded random
    /// actions as JSON lines to FILE (`--steps` steps, reset after every episode end): the
    /// reference the Python package's determinism test replays step by step.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Which LiDAR ray caster to time (overrides `lidar.caster`).
    #[arg(long, value_enum, default_value_t = CasterArg::Config)]
    caster: CasterArg,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(&args) {
        navfleet_core::elog!("sim-bench: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> anyhow::Result<()> {
    let cases: Vec<(String, EnvConfig)> = if args.suite {
        let d = &args.configs_dir;
        let mut v = Vec::new();
        for (world, lidar) in [
            ("train_room", Some("A1")),
            ("dynamic_room", Some("A3")),
            ("unseen_dynamic", Some("A3")),
            ("random_000", None),
        ] {
            let mut files = vec![d.join("worlds").join(format!("{world}.toml"))];
            if let Some(l) = lidar {
                files.push(d.join("lidar").join(format!("{l}.toml")));
            }
            let cfg =
                EnvConfig::from_toml_files(&files).with_context(|| format!("loading {files:?}"))?;
            v.push((
                format!(
                    "{world}{}",
                    lidar.map(|l| format!(" + {l}")).unwrap_or_default()
                ),
                cfg,
            ));
        }
        v
    } else if args.configs.is_empty() {
        vec![("default (train_room + A1)".into(), EnvConfig::default())]
    } else {
        let cfg = EnvConfig::from_toml_files(&args.configs)
            .with_context(|| format!("loading {:?}", args.configs))?;
        vec![(format!("{:?}", args.configs), cfg)]
    };
    if let Some(path) = &args.trace {
        let [(_, cfg)] = cases.as_slice() else {
            anyhow::bail!("--trace takes one env (--config files), not --suite");
        };
        return trace(cfg, args.seed, args.steps, path);
    }
    navfleet_core::out!(
        "steps/repeat = {}, repeats = {}, envs = {}, seed = {}",
        args.steps,
        args.repeats,
        args.envs,
        args.seed
    );
    for (name, cfg) in cases {
        bench(&name, &cfg, args)?;
    }
    Ok(())
}

/// `--trace`: one env, seeded random actions, one JSON line per step (first line: the initial
/// observation). f32 values print in their shortest round-trip form, so a reader that parses
/// them back to f32 compares bit for bit.
fn trace(cfg: &EnvConfig, seed: u64, steps: u64, path: &std::path::Path) -> anyhow::Result<()> {
    use std::io::Write;
    let mut env = Env::new(cfg, seed).context("building the env")?;
    let mut rng = SplitMix64::new(seed ^ 0x7ACE);
    let n = u64::from(env.num_actions());
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    let obs = |o: &[f32]| {
        o.iter()
            .map(|v| format!("{v:?}"))
            .collect::<Vec<_>>()
            .join(",")
    };
    writeln!(w, "{{\"obs\":[{}]}}", obs(env.observation()))?;
    for _ in 0..steps {
        let a = rng.below(n) as u32;
        let info = env.step(a)?;
        let mut line = format!(
            "{{\"action\":{a},\"obs\":[{}],\"reward\":{:?},\"terminated\":{},\"truncated\":{},\"reached\":{}",
            obs(env.observation()),
            info.reward,
            info.terminated,
            info.truncated,
            info.reached
        );
        if info.terminated || info.truncated {
            line.push_str(&format!(",\"reset_obs\":[{}]", obs(env.reset())));
        }
        line.push('}');
        writeln!(w, "{line}")?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn bench(name: &str, cfg: &EnvConfig, args: &Args) -> anyhow::Result<()> {
    let casters: Vec<Option<Caster>> = match args.caster {
        CasterArg::Config => vec![None],
        CasterArg::Shapes => vec![Some(Caster::Shapes)],
        CasterArg::Rapier => vec![Some(Caster::Rapier)],
        CasterArg::Both => vec![Some(Caster::Shapes), Some(Caster::Rapier)],
    };
    let mut cases = Vec::with_capacity(casters.len());
    for caster in casters {
        let mut cfg = cfg.clone();
        let label = match caster {
            Some(c) => {
                cfg.lidar.caster = c;
                format!("{name} [{c:?}]")
            }
            None => name.to_string(),
        };
        let venv = VecEnv::new(&cfg, args.envs, args.seed).context("building the VecEnv")?;
        let rng = SplitMix64::new(args.seed ^ 0x5EED);
        cases.push(Case {
            label,
            venv,
            rng,
            rates: Vec::with_capacity(args.repeats),
            episodes: 0,
        });
    }
    let iters = (args.steps / args.envs as u64).max(1);
    // Warm-up: caches, first episodes.
    for c in &mut cases {
        c.round((iters / 10).max(1))?;
    }
    for r in 0..args.repeats {
        for c in &mut cases {
            let (secs, eps, checksum) = c.round(iters)?;
            let steps = (iters * args.envs as u64) as f64;
            let rate = steps / secs;
            c.episodes += eps;
            navfleet_core::out!(
                "  {}: repeat {r}: {:>9.0} steps/s  {:>6.2} us/step  ({eps} episodes, checksum {checksum:.1})",
                c.label,
                rate,
                1e6 / rate
            );
            c.rates.push(rate);
        }
    }
    let mut medians = Vec::new();
    for c in &mut cases {
        c.rates.sort_by(f64::total_cmp);
        let median = c.rates[c.rates.len() / 2];
        medians.push(median);
        let stats = c.venv.stats();
        navfleet_core::out!(
            "{}: median {:.0} steps/s, {:.2} us/step (min {:.0}, max {:.0}); obs_dim {}, mean episode length {:.0} steps, nan resets {}, sampling failures {}",
            c.label,
            median,
            1e6 / median,
            c.rates[0],
            c.rates[c.rates.len() - 1],
            c.venv.obs_dim(),
            (iters * args.envs as u64 * args.repeats as u64) as f64 / c.episodes.max(1) as f64,
            stats.nan_resets,
            stats.sampling_failures,
        );
    }
    if let [shapes, rapier] = medians[..] {
        navfleet_core::out!("{name}: shapes / rapier = {:.2}x", shapes / rapier);
    }
    Ok(())
}

/// One timed configuration: its VecEnv, action stream and results so far.
struct Case {
    label: String,
    venv: VecEnv,
    rng: SplitMix64,
    rates: Vec<f64>,
    episodes: u64,
}

impl Case {
    /// Steps `iters` rounds of random actions: (seconds, episodes ended, reward checksum).
    fn round(&mut self, iters: u64) -> anyhow::Result<(f64, u64, f64)> {
        let n_actions = self.venv.num_actions() as u64;
        let mut actions = vec![0u32; self.venv.rewards.len()];
        let mut episodes = 0u64;
        let mut checksum = 0.0f64;
        let t0 = Instant::now();
        for _ in 0..iters {
            for a in actions.iter_mut() {
                *a = self.rng.below(n_actions) as u32;
            }
            self.venv.step(&actions)?;
            episodes += self
                .venv
                .terminated
                .iter()
                .zip(&self.venv.truncated)
                .filter(|(a, b)| **a || **b)
                .count() as u64;
            checksum += self.venv.rewards[0] as f64;
        }
        Ok((t0.elapsed().as_secs_f64(), episodes, checksum))
    }
}
