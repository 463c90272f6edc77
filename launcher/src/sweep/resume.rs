//! Where a cell stands on disk: finished (trained with the same config hash and actors, every
//! requested evaluation present with the same protocol options), trained with evaluations
//! missing, or fresh (rerun from scratch).

use super::plan::Cell;
use super::summary::{self};
use super::SweepArgs;
use std::path::Path;

/// Where a cell stands on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Resume {
    /// Trained and every evaluation present: nothing to do.
    Finished,
    /// Trained; these evaluations (indices into `Cell::evals`) are missing.
    Evals(Vec<usize>),
    /// Not trained (or trained with another config): from scratch.
    Fresh,
}

/// The record a cell's successful training leaves: what it was trained with.
pub(super) fn marker(cell: &Cell) -> serde_json::Value {
    serde_json::json!({
        "name": cell.name, "seed": cell.seed, "actors": cell.actors,
        "config_hash": cell.config_hash, "status": "trained",
    })
}

pub(super) fn read_json(path: &Path) -> Option<serde_json::Value> {
    summary::read_json(path).ok()
}

pub(super) fn resume_state(cell: &Cell, a: &SweepArgs) -> Resume {
    if read_json(&cell.dir.join("sweep-cell.json")) != Some(marker(cell)) {
        return Resume::Fresh;
    }
    let want = (
        a.eval_targets,
        a.eval_max_steps_per_target,
        a.eval_max_attempts,
    );
    let missing: Vec<usize> = (0..cell.evals.len())
        .filter(|&i| {
            let got = read_json(&summary::eval_file(&cell.dir, &cell.evals[i].label)).map(|e| {
                let o = &e["options"];
                let u = |k: &str| o[k].as_u64().unwrap_or(0) as u32;
                (u("targets"), u("max_steps_per_target"), u("max_attempts"))
            });
            got != Some(want)
        })
        .collect();
    if missing.is_empty() {
        Resume::Finished
    } else {
        Resume::Evals(missing)
    }
}
