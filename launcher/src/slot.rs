//! One supervised child process (the learner or one actor id): its current process, restarts
//! with backoff and budgets, and the heartbeat watchdog that kills a child whose counters stop.
//!
//! A *failure without progress* is an exit (or a hang) of a process that never published a
//! counters record: an actor that never joined the run, a learner that never finished its setup
//! (both publish from their main loop only). Delivered transitions are no measure: a healthy
//! actor paused by the learner's pacing delivers none for a while. `supervise.failures_in_a_row`
//! of those in a row fail the run, whatever restart budget is left, so a child that cannot start
//! never restarts forever; a failure after progress starts the backoff afresh.

use crate::display;
use navfleet_core::config::SuperviseConfig;
use navfleet_protocol::{role, Counters};
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// Which child a slot runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// The learner.
    Learner,
    /// Actor `id`.
    Actor(u32),
}

impl Role {
    /// "learner" or "actor N", as messages name it.
    pub(crate) fn name(self) -> String {
        match self {
            Role::Learner => "learner".into(),
            Role::Actor(id) => format!("actor {id}"),
        }
    }

    /// Base name of its log files (`learner.err`, `actor-3.err`).
    pub(crate) fn log_name(self) -> String {
        match self {
            Role::Learner => "learner".into(),
            Role::Actor(id) => format!("actor-{id}"),
        }
    }

    /// The config key of its restart budget.
    fn budget_key(self) -> &'static str {
        match self {
            Role::Learner => "supervise.learner_restarts",
            Role::Actor(_) => "supervise.actor_restarts",
        }
    }

    fn budget(self, sv: &SuperviseConfig) -> u32 {
        match self {
            Role::Learner => sv.learner_restarts,
            Role::Actor(_) => sv.actor_restarts,
        }
    }

    /// Whether counters record `c` is this child's.
    fn owns(self, c: &Counters) -> bool {
        match self {
            Role::Learner => c.role == role::LEARNER,
            Role::Actor(id) => c.role == role::ACTOR && c.id == id,
        }
    }
}

/// How one look at a slot went.
#[derive(Debug)]
pub(crate) enum Tended {
    /// Nothing changed (running, or waiting for its restart).
    Quiet,
    /// Its process ended (exited, or was killed as hung); a restart is scheduled.
    Died,
    /// It was restarted just now.
    Restarted,
    /// The run must fail: the message says why.
    GiveUp(String),
}

/// Why a process ended.
#[derive(Debug)]
pub(crate) enum Death {
    /// It exited on its own (or by a signal someone else sent).
    Exited(ExitStatus),
    /// The watchdog killed it: no new counters record for this long.
    Hung(Duration),
}

/// One supervised child.
#[derive(Debug)]
pub(crate) struct Slot {
    pub(crate) role: Role,
    pub(crate) child: Option<Child>,
    /// Restarts so far.
    pub(crate) restarts: u32,
    /// Processes the watchdog killed as hung.
    pub(crate) hung_kills: u32,
    started: Instant,
    restart_at: Option<Instant>,
    failures_in_a_row: u32,
    /// The last heartbeat seen in this process's counters, and when it changed.
    heartbeat: Option<(u64, Instant)>,
    /// Whether this process has published a counters record (it got through its setup).
    progressed: bool,
    /// The running process's latest counters record.
    last_record: Option<Counters>,
    /// What the last process that died said about itself, for `incarnations.jsonl`.
    pub(crate) obituary: Option<serde_json::Value>,
}

impl Slot {
    pub(crate) fn new(role: Role, child: Child) -> Self {
        Self {
            role,
            child: Some(child),
            restarts: 0,
            hung_kills: 0,
            started: Instant::now(),
            restart_at: None,
            failures_in_a_row: 0,
            heartbeat: None,
            progressed: false,
            last_record: None,
            obituary: None,
        }
    }

    /// The pid of the running process, if one runs.
    pub(crate) fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Notes what the latest counters say about the running process (its heartbeat and
    /// progress). Records of other pids (earlier processes, foreign ones) are ignored.
    pub(crate) fn observe(&mut self, counters: &[Counters]) {
        let Some(pid) = self.pid() else { return };
        let Some(c) = counters
            .iter()
            .filter(|c| c.pid == pid && self.role.owns(c))
            .max_by_key(|c| c.heartbeat)
        else {
            return;
        };
        if self.heartbeat.is_none_or(|(h, _)| h != c.heartbeat) {
            self.heartbeat = Some((c.heartbeat, Instant::now()));
        }
        self.progressed = true;
        self.last_record = Some(*c);
    }

    /// Reaps an exited process, kills a hung one, or starts a dead one whose backoff is over.
    /// `spawn` starts a new process of this slot (its argument is the restart number).
    pub(crate) fn tend(
        &mut self,
        sv: &SuperviseConfig,
        log_tail: impl Fn(&str) -> String,
        spawn: impl FnOnce(u32) -> anyhow::Result<Child>,
    ) -> anyhow::Result<Tended> {
        let Some(child) = self.child.as_mut() else {
            if self.restart_at.is_none_or(|t| Instant::now() < t) {
                return Ok(Tended::Quiet);
            }
            self.restarts += 1;
            self.child = Some(spawn(self.restarts)?);
            self.started = Instant::now();
            self.restart_at = None;
            self.heartbeat = None;
            self.progressed = false;
            self.last_record = None;
            return Ok(Tended::Restarted);
        };
        let pid = child.id();
        let exited = child.try_wait();
        let death = match exited {
            Ok(Some(status)) => Death::Exited(status),
            _ => match self.silent_for(sv) {
                Some(silence) => {
                    if let Some(child) = self.child.as_mut() {
                        // SIGKILL also ends a stopped (SIGSTOPped) process.
                        let _ = child.kill();
                        let _ = child.wait();
                    }
                    self.hung_kills += 1;
                    Death::Hung(silence)
                }
                None => return Ok(Tended::Quiet),
            },
        };
        self.child = None;
        self.obituary = Some(self.obituary_of(pid, &death));
        Ok(match self.schedule_restart(sv, &death, &log_tail) {
            Ok(()) => Tended::Died,
            Err(why) => Tended::GiveUp(why),
        })
    }

    /// One line of `incarnations.jsonl`: who died, why, and its last counters (what it had
    /// produced, delivered and dropped by then; whatever it produced after that record died
    /// with it).
    fn obituary_of(&self, pid: u32, death: &Death) -> serde_json::Value {
        let cause = match death {
            Death::Exited(status) => crate::supervise::describe(status),
            Death::Hung(d) => format!("hung {:.1} s, killed", d.as_secs_f64()),
        };
        let last = self.last_record.map(|c| {
            serde_json::json!({
                "incarnation": c.incarnation,
                "env_steps": c.env_steps,
                "transitions": c.transitions,
                "drops": c.drops,
                "updates": c.updates,
                "weight_version": c.weight_version,
            })
        });
        serde_json::json!({
            "time_unix_s": navfleet_protocol::unix_ns() as f64 / 1e9,
            "process": self.role.name(),
            "pid": pid,
            "restarts_before": self.restarts,
            "cause": cause,
            "progressed": self.progressed,
            "last_counters": last,
        })
    }

    /// How long the running process has been silent, if longer than allowed: since its last new
    /// heartbeat (`supervise.heartbeat_timeout_s`), or since its start before the first one
    /// (`supervise.startup_timeout_s`). None while it is within its time, or with the watchdog
    /// off.
    fn silent_for(&self, sv: &SuperviseConfig) -> Option<Duration> {
        if sv.heartbeat_timeout_s <= 0.0 {
            return None;
        }
        let (since, limit) = match self.heartbeat {
            Some((_, t)) => (t, sv.heartbeat_timeout_s),
            None => (self.started, sv.startup_timeout_s),
        };
        let silence = since.elapsed();
        (silence.as_secs_f64() > limit).then_some(silence)
    }

    /// Counts the failure and schedules the restart, or says why the run must fail instead.
    fn schedule_restart(
        &mut self,
        sv: &SuperviseConfig,
        death: &Death,
        log_tail: &impl Fn(&str) -> String,
    ) -> Result<(), String> {
        let name = self.role.name();
        let cause = match death {
            Death::Exited(status) => format!("exited with {}", crate::supervise::describe(status)),
            Death::Hung(d) => format!(
                "was hung (no new counters record for {:.1} s) and was killed",
                d.as_secs_f64()
            ),
        };
        if let (Role::Learner, Death::Exited(status)) = (self.role, death) {
            if status.code() == Some(navfleet_core::EXIT_DIVERGED) {
                return Err(format!(
                    "the learner's training diverged (exit code {}); a learner resumed from its last checkpoint would diverge again, so it is not restarted. Last lines of its stderr:\n{}",
                    navfleet_core::EXIT_DIVERGED,
                    log_tail("learner.err")
                ));
            }
        }
        if self.progressed {
            self.failures_in_a_row = 0;
        }
        self.failures_in_a_row += 1;
        let tail = log_tail(&format!("{}.err", self.role.log_name()));
        if self.failures_in_a_row >= sv.failures_in_a_row {
            return Err(format!(
                "{name} {cause}: {} failures in a row without progress (supervise.failures_in_a_row = {}); last lines of its stderr:\n{tail}",
                self.failures_in_a_row, sv.failures_in_a_row
            ));
        }
        let budget = self.role.budget(sv);
        if self.restarts >= budget {
            return Err(format!(
                "{name} {cause}, and its restart budget is used up ({} = {budget}); last lines of its stderr:\n{tail}",
                self.role.budget_key()
            ));
        }
        let backoff = restart_backoff(self.failures_in_a_row);
        let how = match self.role {
            Role::Learner => " from its latest usable checkpoint",
            Role::Actor(_) => "",
        };
        display::notice(&format!(
            "launcher: {name} {cause}; restarting it{how} in {:.1} s (restart {} of {budget}). Last lines of its stderr:\n{tail}",
            backoff.as_secs_f64(),
            self.restarts + 1,
        ));
        self.restart_at = Some(Instant::now() + backoff);
        Ok(())
    }
}

/// How long to wait before restarting a child that failed `failures_in_a_row` times in a row:
/// 0.5 s, doubling, at most 30 s.
pub(crate) fn restart_backoff(failures_in_a_row: u32) -> Duration {
    let doublings = failures_in_a_row.saturating_sub(1).min(6);
    Duration::from_millis((500u64 << doublings).min(30_000))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restart_backoff_doubles_from_half_a_second_up_to_30_s() {
        let ms: Vec<u128> = (1..=9).map(|n| restart_backoff(n).as_millis()).collect();
        assert_eq!(
            ms,
            vec![500, 1000, 2000, 4000, 8000, 16000, 30000, 30000, 30000]
        );
    }

    fn sleeper() -> Child {
        std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap()
    }

    fn exiter(code: i32) -> Child {
        std::process::Command::new("sh")
            .args(["-c", &format!("exit {code}")])
            .spawn()
            .unwrap()
    }

    fn wait_dead(s: &mut Slot) {
        let _ = s.child.as_mut().unwrap().wait();
    }

    /// Restarts without progress in between fail the run at `failures_in_a_row`.
    #[test]
    fn failures_in_a_row_without_progress_give_up() {
        let sv = SuperviseConfig {
            failures_in_a_row: 2,
            ..Default::default()
        };
        let mut s = Slot::new(Role::Actor(3), exiter(1));
        wait_dead(&mut s);
        assert!(matches!(
            s.tend(&sv, |_| String::new(), |_| Ok(exiter(1))).unwrap(),
            Tended::Died
        ));
        s.restart_at = Some(Instant::now());
        assert!(matches!(
            s.tend(&sv, |_| String::new(), |_| Ok(exiter(1))).unwrap(),
            Tended::Restarted
        ));
        wait_dead(&mut s);
        match s.tend(&sv, |_| "boom".into(), |_| Ok(exiter(1))).unwrap() {
            Tended::GiveUp(why) => {
                assert!(why.contains("actor 3"), "{why}");
                assert!(why.contains("supervise.failures_in_a_row = 2"), "{why}");
                assert!(why.contains("boom"), "{why}");
            }
            other => panic!("expected GiveUp, got {other:?}"),
        }
    }

    /// Progress resets the failures in a row; the budget still ends the restarts.
    #[test]
    fn progress_resets_the_streak_but_not_the_budget() {
        let sv = SuperviseConfig {
            failures_in_a_row: 2,
            learner_restarts: 1,
            ..Default::default()
        };
        let progress = |pid: u32| Counters {
            role: role::LEARNER,
            pid,
            heartbeat: 1,
            transitions: 10,
            ..Default::default()
        };
        let mut s = Slot::new(Role::Learner, exiter(0));
        s.observe(&[progress(s.pid().unwrap())]);
        wait_dead(&mut s);
        assert!(matches!(
            s.tend(&sv, |_| String::new(), |_| Ok(exiter(0))).unwrap(),
            Tended::Died
        ));
        s.restart_at = Some(Instant::now());
        s.tend(&sv, |_| String::new(), |_| Ok(exiter(0))).unwrap();
        s.observe(&[progress(s.pid().unwrap())]);
        wait_dead(&mut s);
        match s.tend(&sv, |_| String::new(), |_| Ok(exiter(0))).unwrap() {
            Tended::GiveUp(why) => assert!(why.contains("supervise.learner_restarts = 1"), "{why}"),
            other => panic!("expected GiveUp, got {other:?}"),
        }
    }

    /// A process whose heartbeat stops is killed as hung; records of other pids do not count.
    #[test]
    fn a_silent_process_is_killed_as_hung() {
        let sv = SuperviseConfig {
            heartbeat_timeout_s: 1.0,
            startup_timeout_s: 1.0,
            ..Default::default()
        };
        let mut s = Slot::new(Role::Actor(0), sleeper());
        // A record of another process (a foreign pid) is no heartbeat of this one.
        s.observe(&[Counters {
            role: role::ACTOR,
            pid: s.pid().unwrap() + 1,
            heartbeat: 5,
            ..Default::default()
        }]);
        assert!(s.heartbeat.is_none());
        s.started = Instant::now() - Duration::from_secs(2);
        match s.tend(&sv, |_| String::new(), |_| Ok(sleeper())).unwrap() {
            Tended::Died => {}
            other => panic!("expected Died, got {other:?}"),
        }
        assert_eq!(s.hung_kills, 1);
        assert!(s.child.is_none());
    }

    /// A heartbeat that keeps changing keeps the process alive.
    #[test]
    fn a_beating_process_is_left_alone() {
        let sv = SuperviseConfig {
            heartbeat_timeout_s: 1.0,
            startup_timeout_s: 1.0,
            ..Default::default()
        };
        let mut s = Slot::new(Role::Actor(0), sleeper());
        s.started = Instant::now() - Duration::from_secs(2);
        let pid = s.pid().unwrap();
        s.observe(&[Counters {
            role: role::ACTOR,
            pid,
            heartbeat: 7,
            ..Default::default()
        }]);
        assert!(matches!(
            s.tend(&sv, |_| String::new(), |_| Ok(sleeper())).unwrap(),
            Tended::Quiet
        ));
        let _ = s.child.as_mut().unwrap().kill();
        let _ = s.child.as_mut().unwrap().wait();
    }
}
