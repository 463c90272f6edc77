//! The actor's side of the learner's pacing signal: how many more env steps this actor may take
//! before it waits, counting its own steps since the last level so a learner that stops
//! publishing cannot leave the actors running without limit, and strict lock-step.

use navfleet_protocol::Pace;

/// The actor's side of pacing. A level says the learner had received `R` env steps and allows
/// `A`; the actor also counts its own env steps since that level arrived, so a learner that stops
/// publishing (busy writing a checkpoint, starved of CPU, hung) with `R < A` lets each actor run
/// at most `A - R` env steps further (plus one vector step), not without limit: a level is
/// never taken as "the learner keeps up" for longer than it took to send.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Pacer {
    level: Pace,
    /// `Tally::steps` when `level` arrived.
    steps_at_level: u64,
    /// Strict lock-step: no step without weights.
    strict: bool,
}

impl Default for Pacer {
    /// Until the first level arrives: no limit (the learner's first message pauses or frees).
    fn default() -> Self {
        Self {
            level: Pace {
                env_steps_allowed: u64::MAX,
                ..Default::default()
            },
            steps_at_level: 0,
            strict: false,
        }
    }
}

impl Pacer {
    /// The pacer an actor of this run starts with (and restarts with when the learner does):
    /// no limit until the learner's first level, except under strict lock-step
    /// (`learner.a2c.lock_step` or `learner.ppo.lock_step`), where nothing is stepped before the learner has said which
    /// weights to act with (not even the uniform-random steps before the first weights).
    pub(crate) fn for_run(cfg: &navfleet_core::config::RunConfig) -> Self {
        let lock_step = cfg.learner.lock_step() && cfg.actor.pace;
        if !lock_step {
            return Self::default();
        }
        Self {
            level: Pace {
                env_steps_allowed: 0,
                ..Default::default()
            },
            steps_at_level: 0,
            strict: true,
        }
    }

    /// Takes a level, arriving when this actor had stepped `steps` env steps. The learner
    /// re-sends an unchanged level every 20 ms; a copy of the level in force keeps the count of
    /// this actor's steps since the first copy (otherwise each resend would grant the room
    /// again: under lock-step, a step acted with weights one update old).
    pub(crate) fn adopt(&mut self, level: Pace, steps: u64) {
        let same = level.env_steps_received == self.level.env_steps_received
            && level.env_steps_allowed == self.level.env_steps_allowed
            && level.min_weights_version == self.level.min_weights_version;
        if !same {
            self.steps_at_level = steps;
        }
        self.level = level;
    }

    /// True when the learner has (or, counting this actor's own env steps since the level,
    /// will have) all the env steps it allows, or when the weights this actor acts with
    /// (`weights_version`, `None` before the first) are older than the level asks for, or
    /// (strict lock-step) when it has none yet.
    pub(crate) fn must_wait(&self, steps: u64, weights_version: Option<u64>) -> bool {
        match weights_version {
            None if self.strict => return true,
            Some(v) if v < self.level.min_weights_version => return true,
            _ => {}
        }
        if self.level.env_steps_allowed == u64::MAX {
            return false;
        }
        let mine = steps.saturating_sub(self.steps_at_level);
        self.level.env_steps_received.saturating_add(mine) >= self.level.env_steps_allowed
    }
}

#[cfg(test)]
mod tests {
    use super::{Pace, Pacer};

    fn level(received: u64, allowed: u64) -> Pace {
        Pace {
            env_steps_received: received,
            env_steps_allowed: allowed,
            ..Default::default()
        }
    }

    /// A level with room left stops the actor once it has stepped that room itself, even when
    /// no newer level arrives (the learner stalled): the bug of a run whose actors went unpaced
    /// for the length of a checkpoint write.
    #[test]
    fn a_stale_level_allows_only_its_room() {
        let mut p = Pacer::default();
        assert!(!p.must_wait(0, Some(0)), "no level yet: no limit");
        p.adopt(level(10_000, 11_024), 500);
        assert!(!p.must_wait(500, Some(0)));
        assert!(!p.must_wait(500 + 1_023, Some(0)));
        assert!(p.must_wait(500 + 1_024, Some(0)), "the room is used up");
        assert!(p.must_wait(500 + 1_000_000, Some(0)));
        // The learner's periodic resend of the same level grants no new room.
        p.adopt(level(10_000, 11_024), 500 + 1_024);
        assert!(p.must_wait(500 + 1_024, Some(0)));
        // A newer level (the learner caught up) frees it again.
        p.adopt(level(11_024, 12_048), 1_524);
        assert!(!p.must_wait(1_524, Some(0)));
        // A level at or above its allowance pauses at once, as before.
        p.adopt(level(12_048, 12_048), 1_600);
        assert!(p.must_wait(1_600, Some(0)));
        // "No limit" stays no limit however far the actor steps.
        p.adopt(level(5, u64::MAX), 0);
        assert!(!p.must_wait(u64::MAX - 1, Some(0)));
    }

    /// Lock-step: weights older than the level's `min_weights_version` pause the actor, even
    /// with room left and even with no limit on env steps; the newest weights free it.
    #[test]
    fn lock_step_waits_for_the_newest_weights() {
        let mut p = Pacer::default();
        p.adopt(
            Pace {
                min_weights_version: 7,
                ..level(100, 200)
            },
            0,
        );
        assert!(
            p.must_wait(0, Some(6)),
            "acting with version 6 when 7 is out"
        );
        assert!(!p.must_wait(0, Some(7)));
        assert!(!p.must_wait(0, Some(8)));
        p.adopt(
            Pace {
                min_weights_version: 9,
                ..level(0, u64::MAX)
            },
            0,
        );
        assert!(p.must_wait(0, Some(8)));
        assert!(!p.must_wait(0, Some(9)));
        // Without lock-step an actor steps before its first weights (uniform random actions);
        // with it, not even then, and not before the learner's first level.
        assert!(!p.must_wait(0, None));
        let strict = Pacer {
            strict: true,
            ..Pacer::default()
        };
        assert!(strict.must_wait(0, None));
        assert!(!strict.must_wait(0, Some(0)));
    }

    /// `navfleet-core` repeats the protocol's batch limit because it does not depend on the
    /// protocol crate; the actor depends on both, so it checks they agree.
    #[test]
    fn core_batch_limit_is_the_protocol_one() {
        assert_eq!(
            navfleet_core::config::navfleet_protocol_max_batch(),
            navfleet_protocol::MAX_BATCH
        );
    }

    /// `run.max_actors` is bounded by what one receipt (acks) record carries.
    #[test]
    fn core_actor_limit_is_the_receipt_capacity() {
        assert_eq!(
            navfleet_core::config::MAX_ACTORS as usize,
            navfleet_protocol::MAX_ACKS
        );
    }
}
