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
//!   sim-bench --worlds   # beyond the rooms: 720 rays among 300 cylinders, a 100 m map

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
    /// Run the cases beyond the papers' rooms instead: the static room with A1 (for scale), a
    /// generated field of about 300 cylinders (radius 0.075 m, 4.5 m wide) seen by 720 rays over
    /// 270 degrees (30 m), and a 100 m x 100 m building map at 5 cm seen by 360 rays over 360
    /// degrees (30 m and 3.5 m). The map is written to a temporary folder and removed after.
    #[arg(long)]
    worlds: bool,
    /// With --worlds: also write each case's env config into DIR (case_N.toml; the map beside
    /// them), so that another build can time the same worlds with --config.
    #[arg(long, value_name = "DIR")]
    dump: Option<PathBuf>,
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
    let mut scratch = None;
    let cases: Vec<(String, EnvConfig)> = if args.worlds {
        let dir = match &args.dump {
            Some(d) => d.clone(),
            None => std::env::temp_dir().join(format!("navfleet-sim-bench-{}", std::process::id())),
        };
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let cases = worlds_cases(&args.configs_dir, &dir);
        if args.dump.is_none() {
            scratch = Some(dir.clone());
        }
        let cases = cases?;
        if args.dump.is_some() {
            for (i, (name, cfg)) in cases.iter().enumerate() {
                let text = format!(
                    "# sim-bench --worlds case {i}: {name}\n{}",
                    cfg.to_toml_string()?
                );
                let path = dir.join(format!("case_{i}.toml"));
                std::fs::write(&path, text)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        cases
    } else if args.suite {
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
    let result = cases
        .iter()
        .try_for_each(|(name, cfg)| bench(name, cfg, args));
    if let Some(d) = scratch {
        let _ = std::fs::remove_dir_all(d);
    }
    result
}

/// The `--worlds` cases (see the flag); the map is written into `dir`.
fn worlds_cases(
    configs: &std::path::Path,
    dir: &std::path::Path,
) -> anyhow::Result<Vec<(String, EnvConfig)>> {
    use navfleet_core::sim::generate::{generate, GeneratorConfig};
    use navfleet_core::sim::{LidarConfig, LidarOutput, StartConfig};
    let room = EnvConfig::from_toml_files(&[
        configs.join("worlds/train_room.toml"),
        configs.join("lidar/A1.toml"),
    ])?;
    let lidar = |rays: u32, fov: f32, range: f32| LidarConfig {
        output: LidarOutput::Distances,
        num_rays: rays,
        fov_deg: fov,
        max_range: range,
        ..LidarConfig::default()
    };
    let uniform = StartConfig::Uniform { clearance: 0.3 };
    // The first generated field of 295..=305 cylinders.
    let g = GeneratorConfig {
        fill: 0.47,
        ..GeneratorConfig::default()
    };
    let field = (0..1000)
        .map(|s| generate(&g, s))
        .find(|w| w.as_ref().is_ok_and(|w| (295..=305).contains(&w.cylinders)))
        .context("no generated field of about 300 cylinders in 1000 seeds")??;
    let mut cyl = EnvConfig {
        world: field.world.clone(),
        lidar: lidar(720, 270.0, 30.0),
        ..Default::default()
    };
    cyl.robot.start = uniform.clone();
    let map = dir.join("building.yaml");
    write_building(&map)?;
    let mut big = EnvConfig {
        world: navfleet_core::sim::WorldConfig {
            map: Some(map.display().to_string()),
            boundary: navfleet_core::sim::BoundaryConfig::None,
            obstacles: Vec::new(),
            ..Default::default()
        },
        lidar: lidar(360, 360.0, 30.0),
        ..Default::default()
    };
    big.robot.start = uniform;
    let mut near = big.clone();
    near.lidar.max_range = 3.5;
    Ok(vec![
        ("static room (train_room) + A1".into(), room),
        (
            format!(
                "cylinder field ({} cylinders) + 720 rays/270 deg, 30 m",
                field.cylinders
            ),
            cyl,
        ),
        ("100 m building map (5 cm) + 360 rays, 30 m".into(), big),
        ("100 m building map (5 cm) + 360 rays, 3.5 m".into(), near),
    ])
}

/// A 100 m x 100 m building at 5 cm (2000 x 2000 cells): outer walls, a 10 x 10 grid of 10 m
/// rooms whose 10 cm walls each have a 1.2 m doorway, and in every room three 0.4 m pillars and
/// a 1.6 x 0.8 m table at seeded places.
fn write_building(yaml: &std::path::Path) -> anyhow::Result<()> {
    const N: usize = 2000;
    let res = 0.05;
    let mut b = vec![false; N * N];
    let mut fill = |x0: f64, y0: f64, x1: f64, y1: f64| {
        let c = |v: f64| ((v / res).round().max(0.0) as usize).min(N);
        for j in c(y0)..c(y1) {
            for i in c(x0)..c(x1) {
                b[j * N + i] = true;
            }
        }
    };
    fill(0.0, 0.0, 100.0, 0.2);
    fill(0.0, 99.8, 100.0, 100.0);
    fill(0.0, 0.0, 0.2, 100.0);
    fill(99.8, 0.0, 100.0, 100.0);
    for k in 1..10 {
        let w = 10.0 * k as f64;
        for r in 0..10 {
            let (a, m) = (10.0 * r as f64, 10.0 * r as f64 + 5.0);
            // A wall along y at x = w and one along x at y = w, each with a door at mid-room.
            fill(w - 0.05, a, w + 0.05, m - 0.6);
            fill(w - 0.05, m + 0.6, w + 0.05, a + 10.0);
            fill(a, w - 0.05, m - 0.6, w + 0.05);
            fill(m + 0.6, w - 0.05, a + 10.0, w + 0.05);
        }
    }
    let mut rng = SplitMix64::new(0xB11D);
    for ry in 0..10 {
        for rx in 0..10 {
            let (x0, y0) = (10.0 * rx as f64, 10.0 * ry as f64);
            for _ in 0..3 {
                let (x, y) = (x0 + rng.uniform(1.5, 8.5), y0 + rng.uniform(1.5, 8.5));
                fill(x - 0.2, y - 0.2, x + 0.2, y + 0.2);
            }
            let (x, y) = (x0 + rng.uniform(2.0, 8.0), y0 + rng.uniform(2.0, 8.0));
            fill(x - 0.8, y - 0.4, x + 0.8, y + 0.4);
        }
    }
    navfleet_core::sim::map::write_map(yaml, N, N, res, [-50.0, -50.0], &b)
        .with_context(|| format!("writing {}", yaml.display()))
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
