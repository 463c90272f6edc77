//! Which counters the launcher believes: only records of the processes it spawned itself (by
//! pid, in the role and actor id it spawned them for, one incarnation per pid) feed the live
//! display, `throughput.jsonl` and the stop conditions. The MAC already keeps out anyone without
//! the run's secret; this keeps out any other holder of it too, so a stray process can never end
//! a run with "target reached".

use navfleet_protocol::{role, Counters};
use std::collections::{HashMap, HashSet};

/// The launcher's children and the counters records they may publish.
#[derive(Debug, Default)]
pub(crate) struct ChildCounters {
    /// pid -> (role, actor id) the launcher spawned it as.
    spawned: HashMap<u32, (u32, u32)>,
    /// pid -> the incarnation its first record announced.
    incarnation: HashMap<u32, u64>,
    /// Distinct (role, id, incarnation, pid) records refused.
    refused: HashSet<(u32, u32, u64, u32)>,
    /// The bridge's pid (`--listen`): it relays remote actors' records under its own pid.
    bridge: Option<u32>,
}

impl ChildCounters {
    /// Notes that the launcher started `pid` as `role` (with actor id `id`; 0 for the learner).
    /// Pids stay known after the child exits: its last record still counts in the summary.
    pub(crate) fn spawned(&mut self, pid: u32, role: u32, id: u32) {
        if self.spawned.insert(pid, (role, id)) != Some((role, id)) {
            // A new process under a reused pid announces a new incarnation.
            self.incarnation.remove(&pid);
        }
    }

    /// Notes the bridge's pid: actor records it relays (remote actors, stamped with its pid)
    /// are believed, since only it carries them across hosts.
    pub(crate) fn bridge(&mut self, pid: u32) {
        self.bridge = Some(pid);
    }

    /// The records of `counters` that come from the launcher's children.
    pub(crate) fn filter(&mut self, counters: Vec<Counters>) -> Vec<Counters> {
        counters.into_iter().filter(|c| self.accept(c)).collect()
    }

    fn accept(&mut self, c: &Counters) -> bool {
        if self.bridge == Some(c.pid) && c.role == role::ACTOR {
            return true;
        }
        let ok = self.spawned.get(&c.pid)
            == Some(&(c.role, if c.role == role::ACTOR { c.id } else { 0 }))
            && *self.incarnation.entry(c.pid).or_insert(c.incarnation) == c.incarnation;
        if !ok {
            self.refused.insert((c.role, c.id, c.incarnation, c.pid));
        }
        ok
    }

    /// How many distinct foreign records were refused.
    pub(crate) fn refused(&self) -> usize {
        self.refused.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(role: u32, id: u32, pid: u32, incarnation: u64) -> Counters {
        Counters {
            role,
            id,
            pid,
            incarnation,
            ..Default::default()
        }
    }

    #[test]
    fn only_spawned_pids_in_their_role_and_first_incarnation_count() {
        let mut c = ChildCounters::default();
        c.spawned(100, role::LEARNER, 0);
        c.spawned(200, role::ACTOR, 3);
        let kept = c.filter(vec![
            rec(role::LEARNER, 0, 100, 7),
            rec(role::ACTOR, 3, 200, 9),
            // The forgery of the measured attack: a learner record with a huge incarnation
            // from a process the launcher never started.
            rec(role::LEARNER, 0, 999, u64::MAX),
            // A child's pid in another role or actor id.
            rec(role::LEARNER, 0, 200, 9),
            rec(role::ACTOR, 4, 200, 9),
            // The learner's pid with a second incarnation.
            rec(role::LEARNER, 0, 100, u64::MAX),
        ]);
        let kept: Vec<(u32, u64)> = kept.iter().map(|r| (r.pid, r.incarnation)).collect();
        assert_eq!(kept, vec![(100, 7), (200, 9)]);
        assert_eq!(c.refused(), 4);
        // Seen again next second: still four distinct refusals.
        c.filter(vec![rec(role::LEARNER, 0, 999, u64::MAX)]);
        assert_eq!(c.refused(), 4);
    }

    #[test]
    fn a_reused_pid_of_a_restarted_actor_gets_its_new_incarnation() {
        let mut c = ChildCounters::default();
        c.spawned(300, role::ACTOR, 1);
        assert_eq!(c.filter(vec![rec(role::ACTOR, 1, 300, 5)]).len(), 1);
        c.spawned(300, role::ACTOR, 2);
        assert_eq!(c.filter(vec![rec(role::ACTOR, 2, 300, 6)]).len(), 1);
        assert_eq!(c.filter(vec![rec(role::ACTOR, 1, 300, 5)]).len(), 0);
    }
}
