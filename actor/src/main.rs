//! `actor`: one actor process of a navfleet run (started by the launcher).

use clap::Parser;
use std::path::PathBuf;

/// One actor process: steps K worlds with the latest policy and streams transitions to the
/// learner. Normally started by `launcher`, which passes these arguments.
#[derive(Parser, Debug)]
#[command(name = "actor", version)]
struct Cli {
    /// Resolved run config (written by the launcher into the run directory).
    #[arg(long)]
    config: PathBuf,
    /// iceoryx2 run prefix.
    #[arg(long)]
    prefix: String,
    /// Actor id (0-based).
    #[arg(long)]
    actor_id: u32,
    /// Number of earlier restarts of this actor id.
    #[arg(long, default_value_t = 0)]
    restart: u32,
    /// Stop after this many env steps (0 = until stopped).
    #[arg(long, default_value_t = 0)]
    max_steps: u64,
}

fn main() {
    let cli = Cli::parse();
    let args = navfleet_actor::process::ActorArgs {
        config: cli.config,
        prefix: cli.prefix,
        actor_id: cli.actor_id,
        restart: cli.restart,
        max_steps: cli.max_steps,
    };
    if let Err(e) = navfleet_actor::process::run(args) {
        eprintln!("actor: error: {e:#}");
        std::process::exit(1);
    }
}
