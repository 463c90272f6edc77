//! `launcher clean`: lists the iceoryx2 files of every navfleet run prefix and removes those of
//! dead runs (never a live one's), and the warning `launcher` prints at start when dead runs left
//! files. The scan and the liveness rule live in `navfleet_protocol::leftovers`.

use anyhow::Result;
use navfleet_protocol::leftovers::{self, Liveness, RunLeftovers};

/// What `launcher clean` did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct CleanReport {
    /// Dead runs found.
    pub dead: usize,
    /// Live (or undecidable) runs found and left alone.
    pub alive: usize,
    /// Files removed.
    pub removed_files: usize,
    /// Bytes removed.
    pub removed_bytes: u64,
    /// Dead runs whose removal failed.
    pub failed: usize,
}

/// `launcher clean [--dry-run]`: one line per run prefix on stdout (state, files, bytes, what
/// was done and why), then a `CLEAN` summary line. Failures to remove are reported on stderr and
/// make the exit status 1.
pub fn run(dry_run: bool) -> Result<i32> {
    let mut report = CleanReport::default();
    for l in leftovers::scan() {
        let (state, action) = match (&l.liveness, dry_run) {
            (Liveness::Alive(_), _) => ("alive", "kept".to_string()),
            (Liveness::Dead(_), true) => ("dead", "would remove".to_string()),
            (Liveness::Dead(_), false) => match leftovers::remove_dead(&l.prefix) {
                Ok((files, bytes)) => {
                    report.removed_files += files;
                    report.removed_bytes += bytes;
                    ("dead", "removed".to_string())
                }
                Err(e) => {
                    report.failed += 1;
                    navfleet_core::elog!("launcher: clean: {e:#}");
                    ("dead", "NOT removed (see stderr)".to_string())
                }
            },
        };
        if l.liveness.is_dead() {
            report.dead += 1;
        } else {
            report.alive += 1;
        }
        navfleet_core::out!(
            "{state} {} files={} bytes={} {action}: {}",
            l.prefix,
            l.files.len(),
            l.bytes,
            l.liveness.why()
        );
    }
    navfleet_core::out!(
        "CLEAN dead={} alive={} removed_files={} removed_bytes={} failed={} dry_run={dry_run}",
        report.dead,
        report.alive,
        report.removed_files,
        report.removed_bytes,
        report.failed
    );
    Ok(if report.failed > 0 { 1 } else { 0 })
}

/// The start-up warning: when dead runs left files, says how many, where, and to run
/// `launcher clean`. Silent otherwise.
pub fn warn_about_leftovers() {
    let dead: Vec<RunLeftovers> = leftovers::scan()
        .into_iter()
        .filter(|l| l.liveness.is_dead())
        .collect();
    if let Some(line) = leftover_warning(&dead) {
        navfleet_core::elog!("{line}");
    }
}

/// The warning line for these dead runs' leftovers (none for none).
fn leftover_warning(dead: &[RunLeftovers]) -> Option<String> {
    if dead.is_empty() {
        return None;
    }
    let files: usize = dead.iter().map(|l| l.files.len()).sum();
    let bytes: u64 = dead.iter().map(|l| l.bytes).sum();
    let prefixes: Vec<&str> = dead.iter().map(|l| l.prefix.as_str()).collect();
    Some(format!(
        "launcher: warning: {} dead run(s) left {files} iceoryx2 file(s) ({bytes} bytes) in {} and the iceoryx2 root directories: {}; remove them with `launcher clean` (`launcher clean --dry-run` lists them)",
        dead.len(),
        leftovers::SHM_DIR,
        prefixes.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warning_counts_files_and_bytes_and_names_every_dead_prefix() {
        assert_eq!(leftover_warning(&[]), None);
        let dead = |p: &str, n: usize, b: u64| RunLeftovers {
            prefix: p.into(),
            files: vec!["/dev/shm/x".into(); n],
            bytes: b,
            liveness: Liveness::Dead("gone".into()),
        };
        let w = leftover_warning(&[
            dead("nf_a_00000001_", 3, 100),
            dead("nf_b_00000002_", 2, 50),
        ])
        .unwrap();
        assert!(
            w.contains("2 dead run(s) left 5 iceoryx2 file(s) (150 bytes)")
                && w.contains("nf_a_00000001_, nf_b_00000002_")
                && w.contains("`launcher clean`"),
            "{w}"
        );
    }
}
