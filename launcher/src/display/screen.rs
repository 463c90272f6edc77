//! Where the counters go: on a terminal, a block redrawn in place on stderr with one `indicatif`
//! bar per stop condition (and [`notice`] for messages printed above it); otherwise one plain
//! line per sample on stdout.

use super::progress::{Goal, StopProgress};
use super::summary::Summary;
use super::text::{block, line};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressFinish, ProgressStyle};
use navfleet_core::config::RunSection;
use std::sync::Mutex;

/// Whether the live block is drawn: stdout and stderr are both terminals (the bars go to stderr,
/// and with stdout redirected the plain lines go there, as before).
pub(crate) fn live_block() -> bool {
    use std::io::IsTerminal;
    std::io::stdout().is_terminal() && std::io::stderr().is_terminal()
}

/// Positions of a goal's bar: its fraction in thousandths.
pub(super) const BAR_LEN: u64 = 1000;

/// The live block on a terminal: one text line per [`block`] line, a heading, and one
/// `indicatif` bar per stop condition, redrawn in place on stderr.
#[derive(Debug)]
pub(super) struct Live {
    multi: MultiProgress,
    lines: Vec<ProgressBar>,
    goals: Vec<ProgressBar>,
}

/// The multi-progress of the live screen, if one is drawn: [`notice`] prints above it.
pub(super) static LIVE: Mutex<Option<MultiProgress>> = Mutex::new(None);

/// Prints `msg` on stderr; while a live block is drawn, above it (so neither garbles the
/// other). Messages printed while the block is up must go through here.
pub(crate) fn notice(msg: &str) {
    let live = LIVE.lock().ok().and_then(|l| l.clone());
    match live {
        Some(m) => m.suspend(|| navfleet_core::elog!("{msg}")),
        None => navfleet_core::elog!("{msg}"),
    };
}

impl Live {
    pub(super) fn new(target: ProgressDrawTarget) -> Self {
        let multi = MultiProgress::with_draw_target(target);
        if let Ok(mut l) = LIVE.lock() {
            *l = Some(multi.clone());
        }
        Self {
            multi,
            lines: Vec::new(),
            goals: Vec::new(),
        }
    }

    pub(super) fn bar(&self, template: &str) -> ProgressBar {
        let style = ProgressStyle::with_template(template)
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("#>-");
        // Abandon: a dropped bar stays as last drawn instead of jumping to 100%.
        self.multi.add(
            ProgressBar::new(BAR_LEN)
                .with_style(style)
                .with_finish(ProgressFinish::Abandon),
        )
    }

    pub(super) fn show(&mut self, lines: &[String], goals: &[Goal]) {
        while self.lines.len() < lines.len() {
            let b = self.bar("{msg}");
            self.lines.push(b);
        }
        for (b, l) in self.lines.iter().zip(lines) {
            b.set_message(l.clone());
        }
        while self.goals.len() < goals.len() {
            let b = self.bar("    {prefix:<13} [{bar:30}] {msg}");
            self.goals.push(b);
        }
        for (b, g) in self.goals.iter().zip(goals) {
            b.set_prefix(g.kind.label());
            b.set_position((g.fraction() * BAR_LEN as f64).round() as u64);
            b.set_message(g.text());
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        for b in self.lines.iter().chain(&self.goals) {
            b.abandon();
        }
        if let Ok(mut l) = LIVE.lock() {
            *l = None;
        }
    }
}

/// Where the live counters go: a block with one progress bar per stop condition, redrawn in
/// place on a terminal (stderr), or one [`line`] per sample on stdout otherwise.
#[derive(Debug)]
pub(crate) struct Screen {
    live: Option<Live>,
    progress: StopProgress,
}

impl Screen {
    /// A screen that draws the live block when `live`, and prints lines otherwise; `run` holds
    /// the stop conditions whose progress the block shows.
    pub(crate) fn new(live: bool, run: &RunSection) -> Self {
        Self::with_target(live.then(ProgressDrawTarget::stderr), run)
    }

    /// A screen drawing the live block on `target` (None: plain lines on stdout).
    pub(super) fn with_target(target: Option<ProgressDrawTarget>, run: &RunSection) -> Self {
        Self {
            live: target.map(Live::new),
            progress: StopProgress::new(run),
        }
    }

    /// Shows `s`, taken `elapsed_s` into the run, under `title`.
    pub(crate) fn show(&mut self, s: &Summary, elapsed_s: f64, title: &str) {
        let goals = self.progress.update(s, elapsed_s);
        match &mut self.live {
            Some(live) => {
                let mut lines = block(s, elapsed_s, title);
                lines.push(if goals.is_empty() {
                    "  stop          no stop condition configured: Ctrl-C or SIGTERM stops the run"
                        .into()
                } else {
                    "  stop at the first of:".into()
                });
                live.show(&lines, &goals);
            }
            // Stdout gone (e.g. `| head` exited): the line is dropped and the run goes on.
            None => {
                navfleet_core::out!("{}", line(s, elapsed_s));
            }
        }
    }

    /// Leaves the block as last drawn and stops drawing it, so what is printed next stays.
    pub(crate) fn close(&mut self) {
        self.live = None;
    }
}
