//! `launcher`: starts and supervises a navfleet run, shows live counters, and attaches to a
//! running one. `launcher --actors 2` trains the embedded default config.

use clap::{Args, Parser, Subcommand};
use navfleet_launcher::supervise::{self, Mode, Options};
use navfleet_launcher::{resolve_config, rundir, ConfigArgs};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(name = "launcher", version, about = "Train robot-navigation policies with a learner and N actor processes over iceoryx2")]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    /// Without a subcommand: train (same options as `launcher train`).
    #[command(flatten)]
    train: TrainArgs,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Train: one learner and N actors until a stop condition, Ctrl-C or SIGTERM.
    Train(TrainArgs),
    /// Measure the rollout fleet alone: actors against a learner that only consumes and counts.
    Bench {
        #[command(flatten)]
        args: TrainArgs,
        /// Seconds to run.
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
    },
    /// Attach to a running system (by run directory or run name) and print its counters.
    Stats {
        /// Run directory, or run name (the newest `<runs-root>/<name>-*`).
        run: String,
        /// Print one snapshot and exit.
        #[arg(long)]
        once: bool,
        /// Refresh interval, seconds.
        #[arg(long, default_value_t = 1.0)]
        interval: f64,
        /// Where run directories live.
        #[arg(long, default_value = "runs")]
        runs_root: PathBuf,
    },
}

#[derive(Args, Debug, Clone)]
struct TrainArgs {
    /// Number of actor processes.
    #[arg(long, default_value_t = 2)]
    actors: u32,
    /// Run config file(s), layered in order over the defaults (default: the embedded default run).
    #[arg(long = "config", value_name = "FILE")]
    configs: Vec<PathBuf>,
    /// Env fragment(s) layered under [env], e.g. configs/worlds/dynamic_room.toml configs/lidar/A3.toml.
    #[arg(long = "env", value_name = "FILE")]
    envs: Vec<PathBuf>,
    /// Override a config value, e.g. --set learner.dqn.lr=1e-3 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
    /// Where run directories are created.
    #[arg(long, default_value = "runs")]
    runs_root: PathBuf,
    /// Use exactly this run directory.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Resume the learner from the run directory's latest checkpoint (with --run-dir).
    #[arg(long)]
    resume: bool,
}

fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    Ok(exe.parent().map(|p| p.to_path_buf()).unwrap_or_default())
}

fn train(args: &TrainArgs, mode: Mode, seconds: Option<f64>) -> anyhow::Result<i32> {
    let mut sets = args.sets.clone();
    if let Some(s) = seconds {
        sets.push(format!("run.max_seconds={s}"));
    }
    let cfg = resolve_config(&ConfigArgs {
        configs: args.configs.clone(),
        envs: args.envs.clone(),
        sets,
    })?;
    let opts = Options {
        actors: args.actors,
        mode,
        runs_root: args.runs_root.clone(),
        run_dir: args.run_dir.clone(),
        bin_dir: bin_dir()?,
        resume: args.resume,
    };
    let out = supervise::run(cfg, &opts)?;
    eprintln!("launcher: run {} ended: {}", out.run_dir.display(), out.reason);
    if mode == Mode::Bench {
        println!(
            "BENCH actors={} env_steps_per_s={:.0} received={} drops={}",
            args.actors, out.env_steps_per_s, out.last.received, out.last.drops
        );
    } else {
        println!(
            "TRAIN run_dir={} env_steps_per_s={:.0} updates_per_s={:.0} eval_success={} ep_len={}",
            out.run_dir.display(),
            out.env_steps_per_s,
            out.updates_per_s,
            out.last.eval_success,
            out.last.ep_len
        );
    }
    Ok(if out.failed { 1 } else { 0 })
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.cmd {
        None => train(&cli.train, Mode::Train, None),
        Some(Cmd::Train(a)) => train(a, Mode::Train, None),
        Some(Cmd::Bench { args, seconds }) => train(args, Mode::Bench, Some(*seconds)),
        Some(Cmd::Stats { run, once, interval, runs_root }) => rundir::find(run, runs_root)
            .and_then(|d| supervise::stats(&d, *once, Duration::from_secs_f64(interval.max(0.1))))
            .map(|_| 0),
    };
    match result {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("launcher: error: {e:#}");
            std::process::exit(2);
        }
    }
}
