//! The finish, once every iceoryx2 port of the launcher is dropped: the run's shared-memory files
//! are removed and `summary.json` is written atomically (the reason, restarts, mean rates, the
//! children's summaries, learning signals, the kept checkpoint, refusals).

use super::meter::finite;
use super::{Outcome, Supervisor};
use crate::rundir::write_atomic;
use anyhow::{Context, Result};
use navfleet_protocol::{self as proto, Counters};
use std::path::{Path, PathBuf};

impl Supervisor {
    /// Cleanup, once every iceoryx2 port of the launcher is dropped: removes the run's files,
    /// writes `summary.json` and returns the outcome. `final_counters` is the last poll, taken
    /// after the children stopped.
    pub(super) fn finish(
        mut self,
        reason: String,
        final_counters: Vec<Counters>,
    ) -> Result<Outcome> {
        let final_counters = self.children.filter(final_counters);
        let final_summary = self.meter.summarize_final(final_counters);
        self.tb.finish(self.failed);
        let removed = remove_run_files(&self.launch.prefix);
        let (env_steps_per_s, updates_per_s) = self.meter.mean_rates();
        let last = &self.meter.last;
        let logs = &self.launch.logs;
        let summary = serde_json::json!({
            "reason": reason,
            "failed": self.failed,
            "elapsed_s": self.meter.start.elapsed().as_secs_f64(),
            "actors": self.launch.actors,
            "mode": self.launch.mode.name(),
            "actor_restarts": self.actors.iter().map(|s| s.restarts).collect::<Vec<_>>(),
            "learner_restarts": self.learner.restarts,
            "hung_kills": {
                "learner": self.learner.hung_kills,
                "actors": self.actors.iter().map(|s| s.hung_kills).collect::<Vec<_>>(),
            },
            "env_steps_per_s_mean": env_steps_per_s,
            "updates_per_s_mean": updates_per_s,
            "actor_summaries": collect_tagged(logs, "ACTOR_SUMMARY"),
            "learner_summary": collect_tagged(logs, "LEARNER_SUMMARY"),
            "last_counters": {
                "learner_received": last.received.max(final_summary.received),
                "eval_success": finite(last.eval_success),
                "ep_len": finite(last.ep_len),
                "ep_return": finite(last.ep_return),
                "version": last.version.max(final_summary.version),
            },
            // The learning signals (docs/metrics.md, "Learning signals"): those that held at the
            // end, every one raised during the run with when it was first seen, and the values.
            "learning": {
                "flags_at_end": proto::learning::names(last.learning_flags),
                "raised": self.meter.learning_seen.iter().map(|(name, t)| serde_json::json!({
                    "signal": name,
                    "first_seen_s": t,
                })).collect::<Vec<_>>(),
                "mean_value": finite(last.mean_value),
                "value_bound": finite(last.value_bound),
            },
            // The weights that met the target (the learner's target.json) when the run stopped
            // on it: what `launcher eval --checkpoint RUN`, `launcher export` and Python's
            // `Policy.load(RUN)` take.
            "kept": kept_record(&self.launch.dir, &reason),
            "iceoryx2_files_removed": removed,
            // `--listen`: what the bridge relayed, refused and dropped per actor host.
            "bridge": std::fs::read_to_string(self.launch.dir.join("bridge.json")).ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()),
            // Forgeries the launcher itself refused (ARCHITECTURE.md, "Trust boundary"); the
            // children's refusals are in their summaries (mac_refused_*).
            "launcher_refused": {
                "mac": proto::auth::refusals().per_channel.iter().zip(proto::Channel::ALL)
                    .map(|(n, c)| (c.short().to_string(), serde_json::json!(n)))
                    .collect::<serde_json::Map<_, _>>(),
                "counters_not_from_children": self.children.refused(),
            },
        });
        let summary_path = self.launch.dir.join("summary.json");
        write_atomic(
            &summary_path,
            serde_json::to_string_pretty(&summary)?.as_bytes(),
        )
        .with_context(|| {
            format!(
                "writing {} (the run ended: {reason})",
                summary_path.display()
            )
        })?;
        Ok(Outcome {
            run_dir: self.launch.dir,
            reason,
            failed: self.failed,
            last: self.meter.last,
            env_steps_per_s,
            updates_per_s,
        })
    }
}

/// Removes the run's iceoryx2 files and warns about any left behind; returns how many were
/// removed.
pub(super) fn remove_run_files(prefix: &str) -> usize {
    let removed = proto::remove_run_files(prefix);
    let left = proto::leftover_files(prefix);
    if !left.is_empty() {
        navfleet_core::elog!("launcher: warning: iceoryx2 files of the run left behind: {left:?}");
    }
    removed
}

/// The learner's record of the weights that met the target (`target.json`, with the path of the
/// kept checkpoint), for a run that stopped on its target and whose kept checkpoint exists;
/// `null` otherwise.
pub(super) fn kept_record(dir: &Path, reason: &str) -> serde_json::Value {
    if !reason.starts_with("target reached") {
        return serde_json::Value::Null;
    }
    let Some(v) = std::fs::read_to_string(dir.join("target.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
    else {
        return serde_json::Value::Null;
    };
    match v["checkpoint"].as_str() {
        Some(c) if dir.join(c).join("model.safetensors").is_file() => v,
        _ => serde_json::Value::Null,
    }
}

/// Collects `TAG key=value ...` lines from the children's stdout logs as JSON objects.
pub(crate) fn collect_tagged(logs: &Path, tag: &str) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(logs)
        .map(|d| {
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|e| e == "out"))
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    for f in files {
        for l in std::fs::read_to_string(&f).unwrap_or_default().lines() {
            if let Some(rest) = l.strip_prefix(tag) {
                out.push(serde_json::Value::Object(parse_key_values(rest)));
            }
        }
    }
    out
}

/// `key=value key2="text"` as a JSON object; numbers become JSON numbers.
fn parse_key_values(text: &str) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    for kv in text.split_whitespace() {
        if let Some((k, v)) = kv.split_once('=') {
            let v = v.trim_matches('"');
            let val = v
                .parse::<f64>()
                .map(serde_json::Value::from)
                .unwrap_or_else(|_| v.into());
            m.insert(k.into(), val);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tagged_lines_become_objects_with_numbers() {
        let m = parse_key_values(r#" actor=3 steps=1200 world="room" rate=1.5e3 stray"#);
        assert_eq!(m.len(), 4);
        assert_eq!(m["actor"], serde_json::json!(3.0));
        assert_eq!(m["steps"], serde_json::json!(1200.0));
        assert_eq!(m["world"], serde_json::json!("room"));
        assert_eq!(m["rate"], serde_json::json!(1500.0));
    }
}
