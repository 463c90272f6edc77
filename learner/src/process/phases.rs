//! Where the learner's time goes: wall time of the main thread per phase of the
//! training loop, and CPU time per thread, over each metrics window, as `time_*` and `cpu_*`
//! fields of `metrics.jsonl` (docs/metrics.md).
//!
//! Wall time says what the update thread did; CPU time says whether it got a core to do it on:
//! `cpu_main` well below the sum of the busy phases means the thread was runnable but descheduled
//! (on two cores, by actors or the evaluation thread).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// One phase of the main loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Phase {
    /// Moving staged transitions into replay or segments (`Learner::drain`).
    Drain,
    /// Gradient updates (`Learner::update_now`: batch sampling, forward, backward, Adam).
    Update,
    /// Exporting and publishing weights.
    Weights,
    /// Polling and starting periodic evaluations (the evaluation itself runs on its own thread).
    Eval,
    /// Writing `metrics.jsonl`.
    Metrics,
    /// Writing checkpoints.
    Checkpoint,
    /// Pace, counters, control and weight-service ticks.
    Ipc,
    /// Sleeping because there was nothing to do.
    Idle,
}

const PHASES: [(Phase, &str); 8] = [
    (Phase::Drain, "time_drain"),
    (Phase::Update, "time_update"),
    (Phase::Weights, "time_weights"),
    (Phase::Eval, "time_eval"),
    (Phase::Metrics, "time_metrics"),
    (Phase::Checkpoint, "time_checkpoint"),
    (Phase::Ipc, "time_ipc"),
    (Phase::Idle, "time_idle"),
];

/// CPU time consumed so far by the calling thread (`CLOCK_THREAD_CPUTIME_ID`) or by the whole
/// process (`CLOCK_PROCESS_CPUTIME_ID`), ns.
pub(crate) fn cpu_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clock ids exist on Linux.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The calling thread's CPU time, ns.
pub(crate) fn thread_cpu_ns() -> u64 {
    cpu_ns(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// Accumulates the main thread's phases over one metrics window.
#[derive(Debug)]
pub(crate) struct PhaseClock {
    spent: [Duration; PHASES.len()],
    window_start: Instant,
    main_cpu_start: u64,
    process_cpu_start: u64,
    ingest_cpu_start: u64,
}

impl PhaseClock {
    pub(crate) fn new(ingest_cpu: &AtomicU64) -> Self {
        Self {
            spent: [Duration::ZERO; PHASES.len()],
            window_start: Instant::now(),
            main_cpu_start: thread_cpu_ns(),
            process_cpu_start: cpu_ns(libc::CLOCK_PROCESS_CPUTIME_ID),
            ingest_cpu_start: ingest_cpu.load(Ordering::Relaxed),
        }
    }

    /// Adds the time since `since` to `phase`; returns now, so calls chain.
    pub(crate) fn add(&mut self, phase: Phase, since: Instant) -> Instant {
        let now = Instant::now();
        let i = PHASES.iter().position(|(p, _)| *p == phase).unwrap_or(0);
        self.spent[i] += now - since;
        now
    }

    /// The window's fields (fractions of its wall time; CPU as cores busy) and a fresh window.
    /// Called on the main thread; `ingest_cpu` is the ingest thread's own CPU clock, ns.
    pub(crate) fn take(&mut self, ingest_cpu: &AtomicU64) -> BTreeMap<String, f64> {
        let wall = self.window_start.elapsed().as_secs_f64().max(1e-9);
        let mut out = BTreeMap::new();
        for ((_, name), d) in PHASES.iter().zip(&self.spent) {
            out.insert((*name).to_string(), d.as_secs_f64() / wall);
        }
        let main = thread_cpu_ns().saturating_sub(self.main_cpu_start);
        let process = cpu_ns(libc::CLOCK_PROCESS_CPUTIME_ID).saturating_sub(self.process_cpu_start);
        let ingest = ingest_cpu
            .load(Ordering::Relaxed)
            .saturating_sub(self.ingest_cpu_start);
        let cores = |ns: u64| ns as f64 / 1e9 / wall;
        out.insert("cpu_main".into(), cores(main));
        out.insert("cpu_ingest".into(), cores(ingest));
        // Everything else in the process: the periodic evaluation thread, libtorch's and
        // iceoryx2's own threads.
        out.insert(
            "cpu_other".into(),
            cores(process.saturating_sub(main).saturating_sub(ingest)),
        );
        *self = Self::new(ingest_cpu);
        out
    }
}
