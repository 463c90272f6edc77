//! Live throughput counters: rates from two snapshots of every process's counters
//! (`summary.rs`), rendered as text (`text.rs`) with progress toward each configured stop
//! condition (`progress.rs`), as a refreshed block on a terminal with an `indicatif` bar and ETA
//! per condition, or as one plain log line per interval otherwise (`screen.rs`).

mod progress;
mod screen;
mod summary;
mod text;

pub(crate) use screen::{live_block, notice, Screen};
pub use summary::Summary;
pub(crate) use summary::{summarize, CountersSnapshot};

#[cfg(test)]
mod tests {
    use super::progress::*;
    use super::screen::*;
    use super::summary::*;
    use super::text::*;
    use indicatif::ProgressDrawTarget;
    use navfleet_core::config::RunSection;
    use navfleet_protocol::{role, Counters};
    use std::time::Duration;
    use std::time::Instant;

    fn actor(id: u32, steps: u64) -> Counters {
        Counters {
            role: role::ACTOR,
            id,
            incarnation: 1,
            env_steps: steps,
            unix_ns: navfleet_protocol::unix_ns(),
            episode_return_avg: 10.0 * (id + 1) as f32,
            episode_len_avg: f32::NAN,
            ..Default::default()
        }
    }

    #[test]
    fn learning_signals_show_in_the_line_and_the_block_only_when_raised() {
        let mut s = Summary {
            mean_value: 450.0,
            value_bound: 40_000.0,
            ..Default::default()
        };
        assert_eq!(learning_suffix(&s), "");
        assert!(!line(&s, 1.0).contains("warning"));
        s.learning_flags = navfleet_protocol::learning::VALUE_ABOVE_BOUND
            | navfleet_protocol::learning::EVAL_COLLAPSE;
        s.mean_value = 3.5e6;
        let w = learning_suffix(&s);
        assert!(w.contains("value_above_bound,eval_collapse"), "{w}");
        assert!(w.contains("3.500e6") && w.contains("4.000e4"), "{w}");
        assert!(line(&s, 1.0).ends_with(&w));
        let b = block(&s, 1.0, "train").join("\n");
        assert!(b.contains("LEARNING warning=value_above_bound"), "{b}");
    }

    #[test]
    fn rates_come_from_deltas_per_actor() {
        let t0 = Instant::now();
        let a = CountersSnapshot {
            at: t0,
            counters: vec![actor(0, 1000), actor(1, 0)],
        };
        let b = CountersSnapshot {
            at: t0 + Duration::from_secs(2),
            counters: vec![actor(0, 5000), actor(1, 2000)],
        };
        let s = summarize(Some(&a), &b);
        assert_eq!(s.actor_rates, vec![(0, 2000.0), (1, 1000.0)]);
        assert_eq!(s.env_per_s, 3000.0);
        assert_eq!(s.actor_env_steps, 7000);
        assert_eq!(s.ep_return, 15.0);
        assert!(
            s.ep_len.is_nan(),
            "NaN averages stay unknown instead of becoming 0"
        );
        assert!(line(&s, 2.0).contains("env_steps/s=3.0k"));
        assert!(
            !line(&s, 2.0).contains("skipped"),
            "no guard counts when all are 0"
        );
    }

    #[test]
    fn guard_counts_show_only_when_non_zero() {
        let learner = Counters {
            role: role::LEARNER,
            incarnation: 1,
            skipped_updates: 12,
            rollbacks: 4,
            ..Default::default()
        };
        let a = Counters {
            weights_refused: 2,
            ..actor(0, 10)
        };
        let s = summarize(None, &CountersSnapshot::now(vec![learner, a]));
        let l = line(&s, 1.0);
        assert!(
            l.ends_with(" skipped=12 rollbacks=4 weights_refused=2"),
            "{l}"
        );
        assert!(!l.contains("invalid="), "{l}");
        assert!(block(&s, 1.0, "train")[2]
            .ends_with("   guard: skipped=12 rollbacks=4 weights_refused=2"));
    }

    fn run_with(f: impl FnOnce(&mut RunSection)) -> RunSection {
        let mut r = RunSection::default();
        f(&mut r);
        r
    }

    #[test]
    fn one_goal_per_configured_stop_condition_with_etas_from_the_recent_rate() {
        let run = run_with(|r| {
            r.max_seconds = 100.0;
            r.max_env_steps = 10_000;
            r.max_episodes = 50;
            r.target_success = 0.9;
            r.target_episode_len = 400.0;
        });
        let mut p = StopProgress::new(&run);
        let mut s = Summary {
            eval_success: f32::NAN,
            ep_len: f32::NAN,
            ..Default::default()
        };
        let first = p.update(&s, 1.0);
        let kinds: Vec<GoalKind> = first.iter().map(|g| g.kind).collect();
        use GoalKind::*;
        assert_eq!(
            kinds,
            vec![Seconds, EnvSteps, Episodes, EvalSuccess, EpisodeLen]
        );
        assert_eq!(first[0].eta_s, Some(99.0));
        assert_eq!(first[1].eta_s, None, "no rate from one sample");
        assert!(
            first[3].text().contains("no evaluation yet"),
            "{}",
            first[3].text()
        );

        // 2000 env steps and 10 episodes in 2 s: 1000 steps/s and 5 episodes/s.
        s.learner_env_steps = 2000;
        s.learner_episodes = 10;
        s.eval_success = 0.5;
        s.ep_len = 450.0;
        let g = p.update(&s, 3.0);
        assert_eq!(g[1].value, 2000.0);
        assert_eq!(g[1].eta_s, Some(8.0));
        assert_eq!(g[2].eta_s, Some(8.0));
        assert!((g[1].fraction() - 0.2).abs() < 1e-12);
        assert_eq!(g[1].text(), "2.0k / 10.0k   20%  ETA 8 s");
        assert_eq!(g[0].text(), "3 s / 100 s    3%  ETA 1 min 37 s");
        assert_eq!(g[3].eta_s, None, "targets have no ETA");
        assert_eq!(g[3].text(), "0.500 / 0.900   56%  (now < target)");
        assert_eq!(g[4].text(), "450 / 400  100%  (now >= target)");

        let none = StopProgress::new(&RunSection::default()).update(&s, 3.0);
        assert!(none.is_empty());
        let ep_len_alone = run_with(|r| r.target_episode_len = 400.0);
        assert!(
            StopProgress::new(&ep_len_alone).update(&s, 3.0).is_empty(),
            "target_episode_len only qualifies target_success"
        );
    }

    #[test]
    fn the_recent_rate_forgets_old_samples_and_a_reset_count() {
        let mut r = RecentRate::default();
        assert_eq!(r.push(0.0, 0.0), None);
        assert_eq!(r.push(1.0, 100.0), Some(100.0));
        // 100/s for 20 s, then 10/s: after 10 s more, the window holds only the slow part.
        for t in 2..=20 {
            r.push(t as f64, 100.0 * t as f64);
        }
        let mut last = None;
        for t in 21..=40 {
            last = r.push(t as f64, 2000.0 + 10.0 * (t - 20) as f64);
        }
        assert_eq!(last, Some(10.0));
        // A new learner incarnation counts from 0 again.
        assert_eq!(r.push(41.0, 5.0), None);
        assert_eq!(r.push(42.0, 25.0), Some(20.0));
        assert_eq!(eta(100.0, 100.0, None), Some(0.0));
        assert_eq!(eta(0.0, 100.0, Some(0.0)), None);
        assert_eq!(duration(7322.0), "2 h 02 min");
    }

    #[test]
    fn the_live_block_draws_a_bar_per_stop_condition_on_a_terminal() {
        let term = indicatif::InMemoryTerm::new(20, 120);
        let run = run_with(|r| {
            r.max_env_steps = 4000;
            r.max_seconds = 60.0;
        });
        let mut screen = Screen::with_target(
            Some(ProgressDrawTarget::term_like(Box::new(term.clone()))),
            &run,
        );
        let mut s = Summary::default();
        screen.show(&s, 1.0, "train");
        s.learner_env_steps = 1000;
        screen.show(&s, 2.0, "train");
        let text = term.contents();
        assert!(text.contains("navfleet train   t = 2 s"), "{text}");
        assert!(text.contains("stop at the first of:"), "{text}");
        let bar = |label: &str| {
            text.lines()
                .find(|l| l.trim_start().starts_with(label))
                .unwrap_or_else(|| panic!("no {label:?} bar in:\n{text}"))
                .to_string()
        };
        let steps = bar("env steps ");
        assert!(
            steps.contains("[#######>") && steps.contains("1.0k / 4.0k   25%  ETA 3 s"),
            "{steps}"
        );
        assert!(
            bar("seconds").contains("2 s / 60 s    3%  ETA 58 s"),
            "{text}"
        );
        // Redrawn in place: one block, not one per sample.
        assert_eq!(text.matches("navfleet train").count(), 1, "{text}");
        screen.close();
        assert!(
            LIVE.lock().unwrap().is_none(),
            "notice() prints plainly again"
        );
    }
}
