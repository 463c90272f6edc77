//! `launcher stats`: attaches to a run from another terminal (no secret, so its counters are
//! shown unverified, for display only) and removes the iceoryx2 files the attach created once a
//! finished run is detached.

use crate::display::{self, CountersSnapshot, Screen};
use anyhow::{Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::signals;
use navfleet_protocol::{self as proto, CountersReader, Ipc};
use std::path::Path;
use std::time::{Duration, Instant};

/// How often `stats` drains the counters between two displays.
const POLL: Duration = Duration::from_millis(100);

/// `launcher stats`: attach to a running system and print its counters.
pub fn stats(dir: &Path, once: bool, interval: Duration) -> Result<()> {
    let (rec, cfg) = navfleet_offline::record::load(dir)?;
    let result = show_stats(dir, &rec, &cfg, once, interval);
    // Its node is dropped by now. Attaching created the run's iceoryx2 management file; a run
    // that is over (no live node, no launcher holding its claim) would keep it for ever, so
    // its files go as `launcher clean` would remove them. A live run refuses and keeps all.
    let _ = proto::leftovers::remove_dead(&rec.prefix);
    result
}

/// [`stats`] while attached to the run.
fn show_stats(
    dir: &Path,
    rec: &navfleet_offline::record::RunRecord,
    cfg: &RunConfig,
    once: bool,
    interval: Duration,
) -> Result<()> {
    let limits = proto::Limits::with_max_actors(cfg.run.max_actors as usize);
    let node =
        proto::create_node::<Ipc>(&rec.prefix, "stats").context("creating an iceoryx2 node")?;
    // `stats` was not started by the run's launcher, so it has no secret: it reads the counters
    // unverified, for display only (it decides nothing).
    let mut reader = CountersReader::new_unverified(&node, &limits)
        .context("subscribing to the run's counters")?;
    signals::install();
    let started = Instant::now();
    let mut prev: Option<CountersSnapshot> = None;
    let mut screen = Screen::new(display::live_block() && !once, &cfg.run);
    let mut title = format!("stats {}", rec.name);
    let mut precision_shown = false;
    loop {
        // Drain the counters often while waiting, not once per interval: records relayed from
        // other hosts arrive in bursts through one publisher, and its buffer holds only so many.
        let wake = Instant::now() + interval;
        while Instant::now() < wake {
            std::thread::sleep(POLL.min(wake.saturating_duration_since(Instant::now())));
            reader.poll().context("reading the run's counters")?;
        }
        if !precision_shown {
            if let Some(c) = navfleet_offline::record::precision_choice(dir) {
                title = format!("stats {} · learner {}", rec.name, c.chosen.name());
                precision_shown = true;
                // Once, above the counters: in the live block's title too, but plain output has
                // no title.
                if !display::live_block() || once {
                    navfleet_core::out!(
                        "stats: learner matmul precision {} ({})",
                        c.chosen.name(),
                        c.reason
                    );
                }
            }
        }
        let cur = CountersSnapshot::now(reader.poll().context("reading the run's counters")?);
        if cur.counters.is_empty() {
            if started.elapsed() > Duration::from_secs(5) {
                anyhow::bail!(
                    "no process of run {} (prefix {}) is publishing counters",
                    dir.display(),
                    rec.prefix
                );
            }
            continue;
        }
        if prev.is_some() {
            let s = display::summarize(prev.as_ref(), &cur);
            let t = proto::unix_ns() as f64 / 1e9 - rec.started_unix_s;
            screen.show(&s, t, &title);
            if once {
                return Ok(());
            }
        }
        prev = Some(cur);
        if signals::stop_requested() {
            return Ok(());
        }
    }
}
