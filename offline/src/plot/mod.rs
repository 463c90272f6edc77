//! `launcher plot RUN` and `launcher plot-study FILE`, plus eval's path figures. Every figure is
//! written as PNG and SVG.
//!
//! - [`training`]: training curves from a run directory's JSONL logs (the LiDAR-spec study's
//!   Figs. 3-4, the point-pairs paper's Fig. 2b, throughput), drawn as [`line`] charts.
//! - [`study`]: the LiDAR study's success-rate and total-score bars (the LiDAR-spec study's
//!   Fig. 5).
//! - [`paths`]: the agent's paths to 2, 10 and 100 targets of an evaluation (the LiDAR-spec
//!   study's Figs. 6-9).

use plotters::style::RGBColor;

mod line;
mod paths;
mod study;
mod training;

pub(crate) use paths::eval_path_figures;
pub use study::{plot_study, read_study};
pub use training::{plot_run, PlotOutcome};

/// Colours of successive series and bar panels.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Short number labels: 1.5k, 2M, 6.9M, 0.25.
fn si(v: f64) -> String {
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    let a = v.abs();
    if a >= 1e6 {
        format!("{}M", trim(format!("{:.3}", v / 1e6)))
    } else if a >= 1e4 {
        format!("{}k", trim(format!("{:.1}", v / 1e3)))
    } else if a >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn si_labels_are_short() {
        assert_eq!(si(1_500_000.0), "1.5M");
        assert_eq!(si(6_900_000.0), "6.9M");
        assert_eq!(si(7_213_120.0), "7.213M");
        assert_eq!(si(2_000_000.0), "2M");
        assert_eq!(si(25_000.0), "25k");
        assert_eq!(si(0.25), "0.25");
        assert_eq!(si(3.0), "3");
    }
}
