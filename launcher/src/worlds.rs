//! `launcher worlds generate`: a set of generated cluttered worlds (`sim::generate`) written as
//! env fragments (`world_0000.toml`, ...) with an `index.json` of their seeds, starts, goals and
//! difficulty figures, and a `scenarios.toml` of their start-to-goal tasks. Training draws from such a set with `[env.world] set = "DIR"`; a held-out
//! evaluation set is the same generator with other seeds.

use anyhow::{bail, Context, Result};
use navfleet_core::config::InvalidValue;
use navfleet_core::seed::derive_seed;
use navfleet_core::sim::generate::{generate, GenerateError, Generated, GeneratorConfig};
use navfleet_core::sim::StartConfig;
use std::path::{Path, PathBuf};

/// Most worlds of one set.
pub const MAX_WORLDS: u32 = 100_000;

/// `launcher worlds generate` options.
#[derive(Debug, Clone, clap::Args)]
pub struct GenerateArgs {
    /// Worlds to write.
    #[arg(long)]
    pub count: u32,
    /// The set's seed: world i is generated from a seed derived from (seed, i), so a set with
    /// another seed is disjoint in practice (the held-out set).
    #[arg(long)]
    pub seed: u64,
    /// Folder to write (created; must be empty or absent).
    #[arg(long)]
    pub out: PathBuf,
    /// Cells across the field.
    #[arg(long, default_value_t = GeneratorConfig::default().cols)]
    pub cols: u32,
    /// Cells along the field.
    #[arg(long, default_value_t = GeneratorConfig::default().rows)]
    pub rows: u32,
    /// Cell size (= cylinder diameter), m.
    #[arg(long, default_value_t = GeneratorConfig::default().cell)]
    pub cell: f32,
    /// Initial fill probability of the cellular automaton.
    #[arg(long, default_value_t = GeneratorConfig::default().fill)]
    pub fill: f64,
    /// Smoothing iterations of the cellular automaton.
    #[arg(long, default_value_t = GeneratorConfig::default().smooth)]
    pub smooth: u32,
    /// Length of the start and goal areas, m.
    #[arg(long, default_value_t = GeneratorConfig::default().area)]
    pub area: f32,
    /// Radius of the footprint that must have a path, m.
    #[arg(long, default_value_t = GeneratorConfig::default().robot_radius)]
    pub robot_radius: f32,
    /// Layouts drawn per world before giving up.
    #[arg(long, default_value_t = GeneratorConfig::default().attempts)]
    pub attempts: u32,
}

impl GenerateArgs {
    fn generator(&self) -> GeneratorConfig {
        GeneratorConfig {
            cols: self.cols,
            rows: self.rows,
            cell: self.cell,
            fill: self.fill,
            smooth: self.smooth,
            area: self.area,
            robot_radius: self.robot_radius,
            attempts: self.attempts,
            ..GeneratorConfig::default()
        }
    }
}

/// What one world file holds: its world (the keys a world set takes) and a start in its start
/// area (for using the file alone; a set ignores it).
#[derive(serde::Serialize)]
struct WorldFile<'a> {
    world: WorldPart<'a>,
    robot: RobotPart,
}

#[derive(serde::Serialize)]
struct WorldPart<'a> {
    boundary: &'a navfleet_core::sim::BoundaryConfig,
    obstacles: &'a [navfleet_core::sim::ObstacleConfig],
}

#[derive(serde::Serialize)]
struct RobotPart {
    start: StartConfig,
}

/// The file name of world `i`.
pub fn world_file(i: u32) -> String {
    format!("world_{i:04}.toml")
}

/// Writes the set; returns 0.
pub fn generate_set(a: &GenerateArgs) -> Result<i32> {
    if a.count == 0 || a.count > MAX_WORLDS {
        bail!("--count {}: must be 1..={MAX_WORLDS}", a.count);
    }
    let g = a.generator();
    g.validate()
        .map_err(|e| anyhow::anyhow!("{}", as_flag(&e)))?;
    prepare_out(&a.out)?;
    let mut entries = Vec::new();
    for i in 0..a.count {
        let seed = derive_seed(a.seed, u64::from(i));
        let w = generate(&g, seed).map_err(|e| match &e {
            GenerateError::Invalid(v) => anyhow::anyhow!("{}", as_flag(v)),
            _ => anyhow::anyhow!("world {i}: {e}"),
        })?;
        let file = world_file(i);
        write_world(&a.out.join(&file), &w, a.seed, i, seed)?;
        entries.push(serde_json::json!({
            "file": file,
            "seed": seed,
            "start": w.start,
            "goal": w.goal,
            "cylinders": w.cylinders,
            "attempts": w.attempts,
            "difficulty": w.difficulty,
        }));
    }
    // One task per world, start to goal, for `launcher eval --scenarios DIR/scenarios.toml`.
    let mut tasks = String::from(
        "# The start-to-goal task of every world of this set (docs/worlds.md, \"Scenarios\").\n",
    );
    for e in &entries {
        let (s, g) = (&e["start"], &e["goal"]);
        tasks += &format!(
            "\n[[task]]\nworld = {:?}\nstart = [{}, {}, 90.0]\ngoal = [{}, {}]\ngoal_radius = 0.3\ntime_limit_s = 60.0\n",
            e["file"].as_str().unwrap_or_default(),
            s[0], s[1], g[0], g[1]
        );
    }
    navfleet_core::fsutil::write_atomic(&a.out.join("scenarios.toml"), tasks.as_bytes())
        .with_context(|| format!("writing {}", a.out.join("scenarios.toml").display()))?;
    let index = serde_json::json!({
        "generator": g,
        "seed": a.seed,
        "count": a.count,
        "worlds": entries,
    });
    navfleet_core::fsutil::write_atomic(
        &a.out.join("index.json"),
        serde_json::to_string_pretty(&index)?.as_bytes(),
    )
    .with_context(|| format!("writing {}", a.out.join("index.json").display()))?;
    navfleet_core::out!(
        "WORLDS out={} count={} seed={}",
        a.out.display(),
        a.count,
        a.seed
    );
    Ok(0)
}

/// A generator parameter's error as its flag: `--robot-radius 3: must be ...`.
fn as_flag(e: &InvalidValue) -> String {
    let flag = e.key.trim_start_matches("generator.").replace('_', "-");
    format!("--{flag} {}: {}", e.value, e.reason)
}

/// Creates `out`, which must be absent or empty (a set is never mixed with another's files).
fn prepare_out(out: &Path) -> Result<()> {
    if out.exists() {
        let mut it = std::fs::read_dir(out)
            .with_context(|| format!("--out {}: not a readable folder", out.display()))?;
        if it.next().is_some() {
            bail!(
                "--out {}: not empty (a world set gets a folder of its own)",
                out.display()
            );
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating --out {}", out.display()))
}

fn write_world(path: &Path, w: &Generated, set_seed: u64, i: u32, seed: u64) -> Result<()> {
    let body = toml::to_string(&WorldFile {
        world: WorldPart {
            boundary: &w.world.boundary,
            obstacles: &w.world.obstacles,
        },
        robot: RobotPart {
            start: StartConfig::Fixed {
                x: w.start[0] as f32,
                y: w.start[1] as f32,
                heading_deg: Some(90.0),
            },
        },
    })?;
    let d = &w.difficulty;
    let text = format!(
        "# Generated by `launcher worlds generate` (set seed {set_seed}, world {i}, seed {seed}): \
         {} cylinders.\n# Start ({:.3}, {:.3}) facing the goal ({:.3}, {:.3}); shortest feasible \
         path {:.2} m, tortuosity {:.3},\n# mean clearance {:.3} m, narrowest gap {:.3} m.\n\n{body}",
        w.cylinders,
        w.start[0],
        w.start[1],
        w.goal[0],
        w.goal[1],
        d.path_length,
        d.tortuosity,
        d.mean_clearance,
        d.narrowest_gap
    );
    navfleet_core::fsutil::write_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
