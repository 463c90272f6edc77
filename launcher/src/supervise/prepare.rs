//! Setup, before the first child starts: the checked options and binaries, the signal handlers,
//! the run directory (config.toml, run.json, the iceoryx2 config, logs/) and the run's secret.

use super::{Launch, Mode, Options};
use crate::rundir;
use crate::secret::RunSecret;
use anyhow::Result;
use navfleet_core::config::RunConfig;
use navfleet_core::signals;
use navfleet_protocol as proto;

impl Launch {
    /// Checks the options and the binaries, installs the signal handlers and creates the run
    /// directory (config.toml, run.json, the iceoryx2 config, logs/).
    pub(super) fn prepare(mut cfg: RunConfig, opts: &Options) -> Result<Self> {
        // With --listen every actor may be on other hosts (`--actors 0`).
        let min = if opts.listen.is_some() { 0 } else { 1 };
        if opts.actors < min || opts.actors > cfg.run.max_actors {
            anyhow::bail!(
                "--actors {}: must be in {min}..=run.max_actors ({}){}",
                opts.actors,
                cfg.run.max_actors,
                if min == 1 {
                    " (0 only with --listen)"
                } else {
                    ""
                }
            );
        }
        if opts.mode == Mode::Bench {
            // The fleet alone: no evaluation competes for the cores.
            cfg.eval.interval_s = 0.0;
        }
        let learner_bin = opts.bin_dir.join("learner");
        let actor_bin = opts.bin_dir.join("actor");
        let bridge_bin = opts.bin_dir.join("bridge");
        let needed = [&learner_bin, &actor_bin, &bridge_bin];
        for b in &needed[..if opts.listen.is_some() { 3 } else { 2 }] {
            if !b.exists() {
                anyhow::bail!(
                    "{} not found (build with `cargo build --release --workspace --bins`)",
                    b.display()
                );
            }
        }
        signals::install();
        crate::clean::warn_about_leftovers();
        let rundir::OpenedRun {
            dir,
            record,
            guards,
        } = rundir::open(rundir::LaunchSpec {
            cfg: &cfg,
            runs_root: &opts.runs_root,
            explicit: opts.run_dir.as_deref(),
            actors: opts.actors,
            mode: opts.mode.name(),
            resume: opts.resume,
        })?;
        navfleet_core::elog!(
            "launcher: run {} ({} actors, mode {}), prefix {}; inspect with `launcher stats {}`",
            dir.display(),
            opts.actors,
            opts.mode.name(),
            record.prefix,
            dir.display()
        );
        Ok(Self {
            secret: RunSecret::generate()?,
            limits: proto::Limits::with_max_actors(cfg.run.max_actors as usize),
            cfg,
            actors: opts.actors,
            mode: opts.mode,
            resume: opts.resume,
            synthetic: opts.synthetic,
            learner_bin,
            actor_bin,
            logs: dir.join("logs"),
            dir,
            prefix: record.prefix,
            _guards: guards,
            listen: opts.listen.clone(),
            bridge_bin,
        })
    }
}
