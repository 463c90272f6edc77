//! `actor`: one actor process of a navfleet run (started by the launcher); the process itself
//! is `navfleet_actor::process`.

use clap::Parser;
use navfleet_actor::process::{run, ActorArgs};

fn main() {
    if let Err(e) = run(ActorArgs::parse()) {
        navfleet_core::elog!("actor: error: {e:#}");
        std::process::exit(1);
    }
}
