//! The sweep's plan, checked before any child starts: the grid points, seeds and cells, each
//! cell's resolved configuration (and its hash, which resuming compares), its stop conditions and
//! the worlds it is evaluated in (`--eval-world`, optionally only on some grid points).

use super::grid::{self, Assign, Axis};
use super::SweepArgs;
use crate::{resolve_config, ConfigArgs};
use anyhow::{bail, Context, Result};
use navfleet_offline::eval::WorldChoice;
use std::path::PathBuf;

/// One evaluation of a cell: the `--world` argument and its label (`eval-<label>.json`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct EvalWorld {
    pub(super) world: String,
    pub(super) label: String,
}

/// One cell: a grid point and a seed, with everything its child processes are given.
#[derive(Debug, Clone)]
pub(super) struct Cell {
    pub(super) name: String,
    pub(super) point: usize,
    pub(super) seed: u64,
    pub(super) actors: u32,
    pub(super) config: ConfigArgs,
    pub(super) config_hash: String,
    /// run.max_env_steps, run.max_episodes, run.max_seconds (for the progress bar).
    pub(super) stops: (u64, u64, f64),
    pub(super) evals: Vec<EvalWorld>,
    pub(super) dir: PathBuf,
}

/// The whole sweep, checked before any child starts.
#[derive(Debug)]
pub(super) struct Plan {
    pub(super) axes: Vec<Axis>,
    pub(super) points: Vec<Vec<usize>>,
    pub(super) point_names: Vec<String>,
    pub(super) seeds: Vec<u64>,
    pub(super) cells: Vec<Cell>,
    pub(super) parallel: usize,
    pub(super) eval_labels: Vec<String>,
}

/// A `--eval-world` spec: worlds, and the condition (axis key, labels) if any.
pub(super) type EvalSpec = (Vec<EvalWorld>, Option<(String, Vec<String>)>);

pub(super) fn parse_eval_spec(spec: &str, axes: &[Axis]) -> Result<EvalSpec> {
    let (worlds, cond) = match spec.rsplit_once('@') {
        Some((w, c)) => (w, Some(c)),
        None => (spec, None),
    };
    let worlds: Vec<EvalWorld> = worlds
        .split(',')
        .map(str::trim)
        .filter(|w| !w.is_empty())
        .map(|w| EvalWorld {
            world: w.to_string(),
            label: WorldChoice::parse(w).label(),
        })
        .collect();
    if worlds.is_empty() {
        bail!("--eval-world {spec:?}: no world given");
    }
    let cond = match cond {
        None => None,
        Some(c) => {
            let (key, labels) = c.split_once('=').with_context(|| {
                format!("--eval-world {spec:?}: expected W1,W2@KEY=L1,L2 after '@'")
            })?;
            let axis = axes
                .iter()
                .find(|a| a.key == key)
                .with_context(|| format!("--eval-world {spec:?}: {key:?} is not a --grid key"))?;
            let labels: Vec<String> = labels.split(',').map(|l| l.trim().to_string()).collect();
            for l in &labels {
                if !axis.choices.iter().any(|c| &c.label == l) {
                    bail!(
                        "--eval-world {spec:?}: {l:?} is not a label of --grid {} (labels: {})",
                        axis.key,
                        axis.choices
                            .iter()
                            .map(|c| c.label.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
            }
            Some((key.to_string(), labels))
        }
    };
    Ok((worlds, cond))
}

/// The base config args plus what a point's choices assign, and the cell's actor count.
pub(super) fn cell_config(
    base: &ConfigArgs,
    actors: u32,
    assigns: &[&Assign],
) -> (ConfigArgs, u32) {
    let mut c = base.clone();
    let mut n = actors;
    for a in assigns {
        match a {
            Assign::Set(s) => c.sets.push(s.clone()),
            Assign::Env(p) => c.envs.push(p.clone()),
            Assign::Config(p) => c.configs.push(p.clone()),
            Assign::Actors(k) => n = *k,
        }
    }
    (c, n)
}

impl Plan {
    /// Parses the grid and the eval specs and resolves every cell's config, so a bad spec, key
    /// or value stops the sweep before any training.
    pub(super) fn new(a: &SweepArgs) -> Result<Self> {
        if a.seeds == 0 {
            bail!("--seeds 0: must be >= 1");
        }
        if a.parallel == Some(0) {
            bail!("--parallel 0: must be >= 1");
        }
        if a.eval_targets == 0 || a.eval_max_steps_per_target == 0 || a.eval_max_attempts == 0 {
            bail!(
                "--eval-targets, --eval-max-steps-per-target and --eval-max-attempts must be > 0"
            );
        }
        if a.config
            .sets
            .iter()
            .any(|s| s.trim_start().starts_with("run.seed="))
        {
            bail!("--set run.seed=..: a sweep sets run.seed per cell; use --seed-base and --seeds");
        }
        let axes = grid::parse_grid(&a.grid)?;
        // Each value alone over the base: a bad key or value is named with its --grid spec.
        for axis in &axes {
            for ch in &axis.choices {
                let (c, n) =
                    cell_config(&a.config, a.actors, &ch.assigns.iter().collect::<Vec<_>>());
                let cfg = resolve_config(&c)
                    .with_context(|| format!("--grid {}: value {}", axis.spec, ch.raw))?;
                if n > cfg.run.max_actors {
                    bail!(
                        "--grid {}: value {}: actors {n} > run.max_actors ({})",
                        axis.spec,
                        ch.raw,
                        cfg.run.max_actors
                    );
                }
            }
        }
        let evals: Vec<EvalSpec> = a
            .eval_worlds
            .iter()
            .map(|s| parse_eval_spec(s, &axes))
            .collect::<Result<_>>()?;
        let points = grid::points(&axes);
        let point_names: Vec<String> = points.iter().map(|p| grid::point_name(&axes, p)).collect();
        let seeds: Vec<u64> = (0..a.seeds as u64).map(|i| a.seed_base + i).collect();
        let mut cells = Vec::new();
        let mut eval_labels: Vec<String> = Vec::new();
        // Seed-major: every point's first seed comes before any second seed.
        for &seed in &seeds {
            for (pi, p) in points.iter().enumerate() {
                let assigns: Vec<&Assign> = axes
                    .iter()
                    .zip(p)
                    .flat_map(|(ax, &i)| ax.choices[i].assigns.iter())
                    .collect();
                let (mut config, actors) = cell_config(&a.config, a.actors, &assigns);
                config.sets.push(format!("run.seed={seed}"));
                let name = grid::cell_name(&point_names[pi], seed);
                let cfg = resolve_config(&config).with_context(|| format!("cell {name}"))?;
                if actors == 0 || actors > cfg.run.max_actors {
                    bail!(
                        "cell {name}: actors {actors} must be in 1..=run.max_actors ({})",
                        cfg.run.max_actors
                    );
                }
                let mut cell_evals: Vec<EvalWorld> = Vec::new();
                for (worlds, cond) in &evals {
                    let applies = cond.as_ref().is_none_or(|(key, labels)| {
                        axes.iter()
                            .zip(p)
                            .any(|(ax, &i)| &ax.key == key && labels.contains(&ax.choices[i].label))
                    });
                    for w in worlds.iter().filter(|_| applies) {
                        if !cell_evals.iter().any(|e| e.label == w.label) {
                            cell_evals.push(w.clone());
                        }
                    }
                }
                for w in &cell_evals {
                    let env = WorldChoice::parse(&w.world)
                        .env_config(&cfg)
                        .with_context(|| format!("cell {name}: --eval-world {}", w.world))?;
                    if env.obs_dim() != cfg.env.obs_dim()
                        || env.num_actions() != cfg.env.num_actions()
                    {
                        bail!(
                            "cell {name}: --eval-world {}: changes the observation or action sizes; an eval world may change the world only",
                            w.world
                        );
                    }
                    if !eval_labels.contains(&w.label) {
                        eval_labels.push(w.label.clone());
                    }
                }
                if name.len() > 200 {
                    bail!("cell {name}: the name is longer than 200 characters; use shorter labels (file stems or NAME=LABEL{{..}} bundles)");
                }
                cells.push(Cell {
                    dir: a.out.join("cells").join(&name),
                    name,
                    point: pi,
                    seed,
                    actors,
                    config_hash: format!("{:016x}", cfg.config_hash()),
                    stops: (
                        cfg.run.max_env_steps,
                        cfg.run.max_episodes,
                        cfg.run.max_seconds,
                    ),
                    config,
                    evals: cell_evals,
                });
            }
        }
        let mut names: Vec<&str> = cells.iter().map(|c| c.name.as_str()).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            bail!(
                "two cells are named {:?} (labels that differ only in characters outside [A-Za-z0-9._+-]); use NAME=LABEL{{..}} bundles",
                w[0]
            );
        }
        let max_actors = cells.iter().map(|c| c.actors).max().unwrap_or(a.actors) as usize;
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let parallel = a.parallel.unwrap_or((cores / (max_actors + 1)).max(1));
        Ok(Self {
            axes,
            points,
            point_names,
            seeds,
            cells,
            parallel,
            eval_labels,
        })
    }
}
