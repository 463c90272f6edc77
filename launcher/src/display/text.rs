//! The counters as text: the plain line printed once per interval when the output is not a
//! terminal, the rows of the live block, and the suffixes that appear only when a guard count or
//! a learning signal is non-zero.

use super::summary::Summary;

pub(super) fn k(x: f64) -> String {
    if x >= 1e6 {
        format!("{:.2}M", x / 1e6)
    } else if x >= 1e3 {
        format!("{:.1}k", x / 1e3)
    } else {
        format!("{x:.0}")
    }
}

pub(super) fn f(x: f32, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "-".into()
    }
}

/// The numerical guards' counts that are non-zero (` invalid=3 skipped=12 ...`), or nothing:
/// a healthy run's line stays as it was.
pub(super) fn guard_suffix(s: &Summary) -> String {
    [
        ("invalid", s.refused_invalid),
        ("skipped", s.skipped_updates),
        ("rollbacks", s.rollbacks),
        ("weights_refused", s.weights_refused),
    ]
    .iter()
    .filter(|(_, n)| *n > 0)
    .map(|(name, n)| format!(" {name}={n}"))
    .collect()
}

/// The learning signals that hold (` warning: value_above_bound (mean value 3.5e6 > bound
/// 4.0e4)`), or nothing: a run that learns well keeps its line as it was.
pub(crate) fn learning_suffix(s: &Summary) -> String {
    if s.learning_flags == 0 {
        return String::new();
    }
    let names = navfleet_protocol::learning::names(s.learning_flags).join(",");
    let e = |x: f32| {
        if x.is_finite() {
            format!("{x:.3e}")
        } else {
            "-".into()
        }
    };
    format!(
        " warning={names} (mean value {} bound {})",
        e(s.mean_value),
        e(s.value_bound)
    )
}

/// One plain log line (for logs and non-terminal stdout).
pub(super) fn line(s: &Summary, elapsed_s: f64) -> String {
    let per: Vec<String> = s
        .actor_rates
        .iter()
        .map(|(i, r)| format!("a{i}={}", k(*r)))
        .collect();
    format!(
        "t={elapsed_s:.1}s env_steps/s={} [{}] recv/s={} drops={} refused={} updates/s={:.0} replay={} version={} lag={}/{} ep_return={} ep_len={} eval_success={} loss={}",
        k(s.env_per_s),
        per.join(" "),
        k(s.recv_per_s),
        s.drops,
        s.refused,
        s.updates_per_s,
        k(s.replay as f64),
        s.version,
        f(s.lag_mean, 1),
        f(s.lag_max, 0),
        f(s.ep_return, 1),
        f(s.ep_len, 0),
        f(s.eval_success, 3),
        f(s.loss, 4),
    ) + &guard_suffix(s)
        + &learning_suffix(s)
}

/// A multi-line block for a terminal.
pub(super) fn block(s: &Summary, elapsed_s: f64, title: &str) -> Vec<String> {
    let per: Vec<String> = s
        .actor_rates
        .iter()
        .map(|(i, r)| format!("actor {i}: {}/s", k(*r)))
        .collect();
    vec![
        format!(
            "navfleet {title}   t = {elapsed_s:.0} s   live actors: {}",
            s.live_actors
        ),
        format!(
            "  env steps/s   {:>9}   ({})",
            k(s.env_per_s),
            per.join(", ")
        ),
        format!(
            "  learner       recv {}/s   updates {:.0}/s   replay {}   weights v{}{}",
            k(s.recv_per_s),
            s.updates_per_s,
            k(s.replay as f64),
            s.version,
            match guard_suffix(s) {
                g if g.is_empty() => g,
                g => format!("   guard:{g}"),
            }
        ),
        format!(
            "  transport     received {}   drops {}   refused {}   policy lag mean {} max {}",
            s.received,
            s.drops,
            s.refused,
            f(s.lag_mean, 1),
            f(s.lag_max, 0)
        ),
        format!(
            "  episodes      return {} (mean of last 100)   length {}   eval success {}   loss {}",
            f(s.ep_return, 1),
            f(s.ep_len, 0),
            f(s.eval_success, 3),
            f(s.loss, 4)
        ),
        format!(
            "  values        mean {}   bound {}{}",
            f(s.mean_value, 1),
            f(s.value_bound, 0),
            match learning_suffix(s) {
                w if w.is_empty() => w,
                w => format!("   LEARNING{w}"),
            }
        ),
    ]
}
