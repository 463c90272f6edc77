//! `learner`: the learner process of a navfleet run (started by the launcher); the process
//! itself is `navfleet_learner::process`.

use clap::Parser;
use navfleet_learner::process::{run, LearnerArgs};

fn main() {
    if let Err(e) = run(LearnerArgs::parse()) {
        navfleet_core::elog!("learner: error: {e:#}");
        let diverged = e
            .downcast_ref::<navfleet_learner::process::Diverged>()
            .is_some();
        std::process::exit(if diverged {
            navfleet_core::EXIT_DIVERGED
        } else {
            1
        });
    }
}
