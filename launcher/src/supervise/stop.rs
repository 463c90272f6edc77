//! The ordered stop: actors first (SIGTERM; they flush and wait for the learner's receipt), then
//! the learner (its final checkpoint), each killed after its deadline; a learner that fails or
//! has to be killed marks the run failed.

use super::child::{describe, signal, wait_until};
use super::{Supervisor, ACTOR_STOP_DEADLINE, LEARNER_STOP_DEADLINE};

impl Supervisor {
    /// SIGTERMs every running actor, then waits for each (killing it after the deadline).
    pub(super) fn stop_actors(&mut self) {
        for c in self.actors.iter().filter_map(|s| s.child.as_ref()) {
            signal(c, libc::SIGTERM);
        }
        for s in &mut self.actors {
            let Some(c) = &mut s.child else { continue };
            if wait_until(c, ACTOR_STOP_DEADLINE).is_none() {
                navfleet_core::elog!(
                    "launcher: {} did not stop within {} s; killing it",
                    s.role.name(),
                    ACTOR_STOP_DEADLINE.as_secs()
                );
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }

    /// SIGTERMs a learner that is still running and waits for its final checkpoint; a failure
    /// or a kill after the deadline marks the run failed.
    pub(super) fn stop_learner(&mut self) {
        // A learner that waits for its restart has nothing to write.
        let Some(learner) = self.learner.child.as_mut() else {
            return;
        };
        if self.failed {
            let _ = learner.kill();
            let _ = learner.wait();
            return;
        }
        signal(learner, libc::SIGTERM);
        match wait_until(learner, LEARNER_STOP_DEADLINE) {
            Some(st) if !st.success() => {
                self.failed = true;
                navfleet_core::elog!(
                    "launcher: the learner failed while stopping ({}):\n{}",
                    describe(&st),
                    self.launch.log_tail("learner.err", 20)
                );
            }
            Some(_) => {}
            None => {
                self.failed = true;
                navfleet_core::elog!(
                    "launcher: the learner did not stop within {} s; killing it",
                    LEARNER_STOP_DEADLINE.as_secs()
                );
                let _ = learner.kill();
                let _ = learner.wait();
            }
        }
    }
}
