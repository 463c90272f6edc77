//! The launcher's library: resolving a run's configuration, laying out its run directory,
//! supervising the learner and the actors, and showing (or attaching to) live counters.

pub mod display;
pub mod draw;
pub mod eval;
pub mod plot;
pub mod render;
pub mod rundir;
pub mod supervise;

use anyhow::{Context, Result};
use navfleet_actor::run_config::RunConfig;
use std::path::PathBuf;

/// How the user described the run's configuration on the command line.
#[derive(Debug, Clone, Default)]
pub struct ConfigArgs {
    /// Run config files, layered in order over the defaults (none: the embedded default run).
    pub configs: Vec<PathBuf>,
    /// Env fragments (world, LiDAR spec) layered under `[env]`, e.g. `configs/lidar/A3.toml`.
    pub envs: Vec<PathBuf>,
    /// `key=value` overrides applied last.
    pub sets: Vec<String>,
}

/// Resolves and validates the configuration; errors name the file, key and reason.
pub fn resolve_config(args: &ConfigArgs) -> Result<RunConfig> {
    let mut layers: Vec<(String, String, Option<&str>)> = Vec::new();
    if args.configs.is_empty() {
        layers.push((
            "embedded default config".into(),
            navfleet_actor::run_config::DEFAULT_CONFIG_TOML.into(),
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
    cfg.validate()?;
    Ok(cfg)
}
