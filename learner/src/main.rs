//! `learner`: the learner process of a navfleet run (started by the launcher); the process
//! itself is `navfleet_learner::process`.

use clap::Parser;
use std::path::PathBuf;

/// The learner process. Normally started by `launcher`, which passes these arguments.
#[derive(Parser, Debug)]
#[command(name = "learner", version)]
struct Cli {
    /// Resolved run config (written by the launcher into the run directory).
    #[arg(long)]
    config: PathBuf,
    /// iceoryx2 run prefix.
    #[arg(long)]
    prefix: String,
    /// Run directory (metrics, checkpoints, evaluations).
    #[arg(long)]
    run_dir: PathBuf,
    /// Resume from the latest checkpoint in `<run-dir>/checkpoints` if there is one.
    #[arg(long)]
    resume: bool,
    /// Consume and count transitions without training (the `launcher bench` fleet measurement).
    #[arg(long)]
    consume_only: bool,
}

fn main() {
    let cli = Cli::parse();
    let args = navfleet_learner::process::LearnerArgs {
        config: cli.config,
        prefix: cli.prefix,
        run_dir: cli.run_dir,
        resume: cli.resume,
        consume_only: cli.consume_only,
    };
    if let Err(e) = navfleet_learner::process::run(args) {
        eprintln!("learner: error: {e:#}");
        std::process::exit(1);
    }
}
