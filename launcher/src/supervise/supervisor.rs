//! The supervise loop: every 100 ms it tends the children (reaps, kills the hung, restarts within
//! their budgets), restarts a dead bridge, and samples the counters against the stop
//! conditions; it ends on a stop condition, a signal or a failure, then walks the ordered stop
//! and the finish.

use super::child::append_line;
use super::child::{describe, signal, wait_until};
use super::{Launch, Outcome, Supervisor, CHILD_CHECK, COUNTERS_INTERVAL};
use crate::display::{self, Summary};
use crate::slot::{Role, Tended};
use anyhow::{Context, Result};
use navfleet_core::config::RunSection;
use navfleet_core::signals;
use navfleet_protocol::{self as proto, Counters, CountersReader, Ipc};
use std::path::Path;
use std::time::{Duration, Instant};

/// [`run`] after the setup.
pub(super) fn run_prepared(launch: Launch) -> Result<Outcome> {
    // The launcher's own ports live here rather than in the Supervisor: they must be dropped
    // before the run's files are removed, which `Supervisor::finish` does.
    let node = proto::create_node::<Ipc>(&launch.prefix, "launcher")
        .context("creating the launcher's iceoryx2 node")?;
    let mut reader =
        CountersReader::new(&node, &launch.limits).context("subscribing to the run's counters")?;
    let mut control = proto::ControlPublisher::new(&node, &launch.limits)
        .context("opening the control service")?;

    let mut sup = Supervisor::spawn(launch)?;
    // The bridge for actor hosts (`--listen`): restarted if it dies, like an actor.
    let mut bridge = match sup.launch.spawn_bridge() {
        Ok(b) => b,
        Err(e) => {
            sup.failed = true;
            sup.stop_actors();
            sup.stop_learner();
            return Err(e);
        }
    };
    if let Some(b) = &bridge {
        sup.children.bridge(b.id());
    }
    let mut bridge_restarts = 0u32;
    let mut hosts = HostWatch::default();
    let reason = loop {
        if let Some(reason) = sup.interruption() {
            break reason;
        }
        if bridge.is_some() {
            hosts.show_changes(&sup.launch.dir.join("bridge.json"));
        }
        if let Some(st) = bridge.as_mut().and_then(|c| c.try_wait().ok().flatten()) {
            if bridge_restarts >= sup.launch.cfg.supervise.learner_restarts {
                sup.failed = true;
                break format!(
                    "the bridge failed {} times ({})",
                    bridge_restarts + 1,
                    describe(&st)
                );
            }
            bridge_restarts += 1;
            navfleet_core::elog!(
                "launcher: the bridge exited ({}); restarting it:\n{}",
                describe(&st),
                sup.launch.log_tail("bridge.err", 10)
            );
            match sup.launch.spawn_bridge() {
                Ok(b) => {
                    if let Some(b) = &b {
                        sup.children.bridge(b.id());
                    }
                    bridge = b;
                }
                Err(e) => {
                    sup.failed = true;
                    break format!("error: restarting the bridge: {e:#}");
                }
            }
        }
        match sup.tend_children() {
            // Frees the dead process's ports at once (and unblocks anyone waiting on it).
            Ok(Ok(true)) => {
                let _ = node.try_cleanup_dead_nodes();
            }
            Ok(Ok(false)) => {}
            Ok(Err(why)) => {
                sup.failed = true;
                break why;
            }
            Err(e) => {
                sup.failed = true;
                break format!("error: {e:#}");
            }
        }
        match sup.sample_counters(&mut reader) {
            Ok(Some(reason)) => break reason,
            Ok(None) => {}
            Err(e) => {
                sup.failed = true;
                break format!("error: {e:#}");
            }
        }
        std::thread::sleep(CHILD_CHECK);
    };
    // The live block stays as last drawn; the shutdown's messages go below it.
    sup.meter.screen.close();
    navfleet_core::elog!(
        "launcher: stopping ({})",
        reason.lines().next().unwrap_or("")
    );

    // Ordered stop: actors first (they flush and wait for the learner's receipt), then the
    // learner (final checkpoint), each with a deadline after which it is killed.
    sup.stop_actors();
    // Best effort: a learner that misses it still gets SIGTERM next.
    let _ = control.send_stop();
    sup.stop_learner();
    // The bridge tells the actor hosts the run is over on the stop command; SIGTERM if not.
    if let Some(b) = bridge.as_mut() {
        if wait_until(b, Duration::from_secs(3)).is_none() {
            signal(b, libc::SIGTERM);
            if wait_until(b, Duration::from_secs(5)).is_none() {
                let _ = b.kill();
                let _ = b.wait();
            }
        }
    }

    let final_counters = reader.poll().unwrap_or_default();
    drop(reader);
    drop(control);
    drop(node);
    sup.finish(reason, final_counters)
}

/// Which actor hosts the bridge reports present (`--listen`): a change is shown under the live
/// block as it happens (a host is gone once its link's lease ran out, 10 s at most).
#[derive(Debug, Default)]
struct HostWatch {
    present: std::collections::BTreeMap<String, bool>,
    last: Option<Instant>,
}

impl HostWatch {
    /// Reads the bridge's counts (at most once a second) and shows hosts that came or went.
    fn show_changes(&mut self, path: &Path) {
        if self.last.is_some_and(|t| t.elapsed() < COUNTERS_INTERVAL) {
            return;
        }
        self.last = Some(Instant::now());
        let Some(v) = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        else {
            return;
        };
        let Some(hosts) = v["hosts"].as_object() else {
            return;
        };
        for (k, h) in hosts {
            let now = h["present"].as_bool().unwrap_or(false);
            if self.present.insert(k.clone(), now) != Some(now) {
                let what = if now {
                    "joined"
                } else {
                    "is gone (its in-flight data is counted lost)"
                };
                display::notice(&format!(
                    "launcher: actor host {k} {what}; relayed {} transitions so far",
                    h["transitions"].as_u64().unwrap_or(0)
                ));
            }
        }
    }
}

impl Supervisor {
    /// Why the run must end regardless of its counters, if it must: a stop signal.
    pub(super) fn interruption(&mut self) -> Option<String> {
        signals::stop_requested().then(|| format!("signal {}", signals::last_signal()))
    }

    /// Reaps exited children, kills hung ones (no new counters record within
    /// `supervise.heartbeat_timeout_s`), and restarts those whose backoff is over: the learner
    /// from its latest checkpoint, actors with the next restart number. Returns whether one
    /// died, or why the run must fail (a budget used up).
    pub(super) fn tend_children(&mut self) -> Result<Result<bool, String>> {
        let sv = &self.launch.cfg.supervise;
        let launch = &self.launch;
        let log_tail = |name: &str| launch.log_tail(name, 20);
        let mut someone_died = false;
        let slots = std::iter::once(&mut self.learner).chain(self.actors.iter_mut());
        for s in slots {
            let role = s.role;
            let tended = s.tend(sv, log_tail, |restart| match role {
                Role::Learner => launch.spawn_learner(restart),
                Role::Actor(id) => launch.spawn_actor(id, restart),
            })?;
            if let Some(line) = s.obituary.take() {
                append_line(&launch.dir.join("incarnations.jsonl"), &line.to_string())
                    .context("writing incarnations.jsonl")?;
            }
            match tended {
                Tended::Quiet | Tended::Restarted => {}
                Tended::Died => someone_died = true,
                Tended::GiveUp(why) => return Ok(Err(why)),
            }
        }
        Ok(Ok(someone_died))
    }

    /// Once per [`COUNTERS_INTERVAL`]: samples, shows and logs the counters (and mirrors the
    /// logs into tb/); returns the stop condition they meet, if any. Between samples, every
    /// loop turn ([`CHILD_CHECK`]) still checks the stop conditions on fresh counters, so a run
    /// stops within about 0.35 s (the learner publishes every 250 ms) of meeting its target
    /// instead of up to a second later (a solved run's time to solve counts it).
    pub(super) fn sample_counters(
        &mut self,
        reader: &mut CountersReader<Ipc>,
    ) -> Result<Option<String>> {
        let counters = reader.poll().context("reading the run's counters")?;
        let counters = self.trusted(counters);
        if !self.meter.due() {
            let s = self.meter.summarize_final(counters.clone());
            let t = self.meter.start.elapsed().as_secs_f64();
            if stop_condition(&self.launch.cfg.run, &s, t).is_none() {
                return Ok(None);
            }
            // A stop between samples takes a full sample first, so the summary, the TRAIN line,
            // throughput.jsonl and tb/ all show the counters that met the condition.
        }
        for slot in std::iter::once(&mut self.learner).chain(self.actors.iter_mut()) {
            slot.observe(&counters);
        }
        let (s, t) = self.meter.sample(counters);
        self.tb.tick();
        Ok(stop_condition(&self.launch.cfg.run, &s, t))
    }

    /// The records of `counters` from this launcher's children (learner and current actors).
    pub(super) fn trusted(&mut self, counters: Vec<Counters>) -> Vec<Counters> {
        for s in std::iter::once(&self.learner).chain(&self.actors) {
            if let Some(pid) = s.pid() {
                match s.role {
                    Role::Learner => self.children.spawned(pid, proto::role::LEARNER, 0),
                    Role::Actor(id) => self.children.spawned(pid, proto::role::ACTOR, id),
                }
            }
        }
        self.children.filter(counters)
    }
}

/// The configured stop condition that summary `s`, taken `t` seconds into the run, meets.
fn stop_condition(r: &RunSection, s: &Summary, t: f64) -> Option<String> {
    if r.max_seconds > 0.0 && t >= r.max_seconds {
        return Some(format!("run.max_seconds = {} reached", r.max_seconds));
    }
    if r.max_env_steps > 0 && s.learner_env_steps >= r.max_env_steps {
        return Some(format!("run.max_env_steps = {} reached", r.max_env_steps));
    }
    if r.max_episodes > 0 && s.learner_episodes >= r.max_episodes {
        return Some(format!("run.max_episodes = {} reached", r.max_episodes));
    }
    if r.target_met(s.eval_success as f64, s.ep_len as f64) {
        return Some(format!(
            "target reached: eval success {:.3} >= {} and mean episode length {:.1} >= {} after {t:.1} s",
            s.eval_success, r.target_success, s.ep_len, r.target_episode_len
        ));
    }
    None
}
