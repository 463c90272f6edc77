//! The launcher's library: resolving a run's configuration, creating and locking its run
//! directory, starting and supervising the learner, the actors and the bridge, joining actor
//! hosts, sweeps, and showing (or attaching to) live counters.
//!
//! It owns the processes of a run. What only reads a run's files (checkpoints, evaluation, plots,
//! animation, TensorBoard, export) is `navfleet_offline`, which the CLI calls; the learner's
//! training and the actors' rollouts are their own crates, started here as child processes. It
//! never links libtorch, and nothing in it steps a world or reads a checkpoint's tensors: the
//! actors and the learner do, and `navfleet_offline` for the CLI's offline commands.

pub mod clean;
pub mod display;
pub mod join;
pub(crate) mod provenance;
pub mod rundir;
pub(crate) mod secret;
pub(crate) mod slot;
pub mod supervise;
pub mod sweep;
pub(crate) mod trusted;
pub mod worlds;

use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use std::path::PathBuf;

/// How the user described the run's configuration on the command line (the `--config`,
/// `--env` and `--set` flags that `train`, `bench` and `render` share).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ConfigArgs {
    /// Run config file(s), layered in order over the defaults (default: the embedded default run).
    #[arg(long = "config", value_name = "FILE")]
    pub configs: Vec<PathBuf>,
    /// Env fragment(s) layered under [env], e.g. configs/worlds/dynamic_room.toml configs/lidar/A3.toml.
    #[arg(long = "env", value_name = "FILE")]
    pub envs: Vec<PathBuf>,
    /// Override a config value, e.g. --set learner.dqn.lr=1e-3 (repeatable; applied last).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// Resolves and validates the configuration; errors name the file, key and reason.
pub fn resolve_config(args: &ConfigArgs) -> Result<RunConfig> {
    let mut layers: Vec<(String, String, Option<&str>)> = Vec::new();
    if args.configs.is_empty() {
        layers.push((
            "embedded default config".into(),
            navfleet_core::config::DEFAULT_CONFIG_TOML.into(),
            None,
        ));
    }
    for p in &args.configs {
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("reading config {}", p.display()))?;
        layers.push((p.display().to_string(), text, None));
    }
    for p in &args.envs {
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("reading env file {}", p.display()))?;
        layers.push((p.display().to_string(), text, Some("env")));
    }
    let mut cfg = RunConfig::from_layers(&layers)?;
    cfg.apply_overrides(&args.sets)?;
    // Every process of the run reads the map from the resolved config, whatever its folder.
    if let Some(m) = cfg.env.world.map.as_mut() {
        if let Ok(abs) = std::path::absolute(&*m) {
            *m = abs.display().to_string();
        }
    }
    cfg.validate()?;
    cfg.check_world()?;
    Ok(cfg)
}
