//! End-to-end tests of `launcher sweep`: a 2 x 2 seeds grid of real (tiny) trainings with an
//! evaluation each, its sweep.json against the cells' own files, a rerun that skips every cell,
//! plot-study on the result, and bad grid specs refused before any training starts.

use navfleet_tests::fixtures::{decode_png, fails, launcher, ok, read_json, TempDir, FAST_TRAIN};
use navfleet_tests::parse_kv;
use std::path::Path;
use std::time::Duration;

/// One actor, 3000 env steps of [`FAST_TRAIN`] per cell, and a tiny evaluation.
const CHEAP: &[&str] = &[
    "--actors",
    "1",
    "--set",
    "run.max_env_steps=3000",
    "--eval-world",
    "train",
    "--eval-targets",
    "2",
    "--eval-max-attempts",
    "3",
    "--eval-max-steps-per-target",
    "50",
];

fn sweep(cwd: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["sweep", "--out", out.to_str().unwrap()];
    args.extend_from_slice(FAST_TRAIN);
    args.extend_from_slice(CHEAP);
    args.extend_from_slice(extra);
    launcher(cwd, &args, Duration::from_secs(400))
}

#[test]
fn a_two_by_two_seed_sweep_matches_its_cells_reruns_as_skips_and_plots() {
    let dir = TempDir::new("sweep");
    let out = dir.path().join("sw");
    let grid = [
        "--grid",
        "learner.dqn.lr=0.001,0.0003",
        "--seeds",
        "2",
        "--parallel",
        "2",
    ];
    let o = sweep(dir.path(), &out, &grid);
    let stdout = ok(&o);
    let kv = parse_kv(&o.stdout, "SWEEP");
    assert_eq!(
        (
            &kv["cells"][..],
            &kv["done"][..],
            &kv["ran"][..],
            &kv["skipped"][..]
        ),
        ("4", "4", "4", "0"),
        "{stdout}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    // Plain per-cell lines for logs (the bars hide themselves without a TTY).
    assert_eq!(stderr.matches("sweep: start ").count(), 4, "{stderr}");

    let s = read_json(&out.join("sweep.json"));
    assert_eq!(s["complete"], true);
    let cells = s["cells"].as_array().unwrap();
    let mut names: Vec<&str> = cells.iter().map(|c| c["name"].as_str().unwrap()).collect();
    names.sort();
    assert_eq!(
        names,
        [
            "learner.dqn.lr=0.0003__seed=1",
            "learner.dqn.lr=0.0003__seed=2",
            "learner.dqn.lr=0.001__seed=1",
            "learner.dqn.lr=0.001__seed=2"
        ]
    );
    for c in cells {
        assert_eq!(c["status"], "done", "{c:#}");
        let run = out.join(c["run_dir"].as_str().unwrap());
        let summary = read_json(&run.join("summary.json"));
        let eval = read_json(&run.join("eval").join("eval-train.json"));
        let m = &c["metrics"];
        assert_eq!(m["elapsed_s"].as_f64(), summary["elapsed_s"].as_f64());
        assert_eq!(
            m["env_steps"].as_f64(),
            summary["learner_summary"][0]["env_steps"].as_f64()
        );
        assert!(m["env_steps"].as_f64().unwrap() >= 3000.0, "{m:#}");
        assert_eq!(
            m["train.success_rate"].as_f64(),
            eval["success_rate"].as_f64()
        );
        assert_eq!(
            m["train.total_score"].as_f64(),
            eval["total_score"].as_f64()
        );
        assert_eq!(m["train.attempts"].as_f64(), eval["attempts"].as_f64());
        // The cell trained with its own seed and grid value.
        assert_eq!(read_json(&run.join("run.json"))["seed"], c["seed"]);
    }
    let points = s["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for p in points {
        assert_eq!(p["n"], 2);
        let name = p["name"].as_str().unwrap();
        for metric in ["train.total_score", "elapsed_s"] {
            let stat = &p["metrics"][metric];
            let vals: Vec<f64> = cells
                .iter()
                .filter(|c| c["point"] == name)
                .map(|c| c["metrics"][metric].as_f64().unwrap())
                .collect();
            assert_eq!(stat["values"].as_array().unwrap().len(), 2);
            let mean = (vals[0] + vals[1]) / 2.0;
            assert!(
                (stat["mean"].as_f64().unwrap() - mean).abs() < 1e-9,
                "{stat:#}"
            );
            // t(0.975, 1) * sd / sqrt(2) = 12.706 * |a - b| / 2.
            let ci = 12.706 * (vals[0] - vals[1]).abs() / 2.0;
            assert!(
                (stat["ci95"].as_f64().unwrap() - ci).abs() < 1e-9,
                "{stat:#}"
            );
        }
    }
    assert!(out.join("sweep.md").exists());
    assert!(stdout.contains("| point | n |"), "{stdout}");

    // A rerun finds every cell finished and runs nothing.
    let before =
        std::fs::read(out.join("cells/learner.dqn.lr=0.001__seed=1/summary.json")).unwrap();
    let o = sweep(dir.path(), &out, &grid);
    ok(&o);
    let kv = parse_kv(&o.stdout, "SWEEP");
    assert_eq!(
        (&kv["ran"][..], &kv["skipped"][..], &kv["done"][..]),
        ("0", "4", "4")
    );
    let after = std::fs::read(out.join("cells/learner.dqn.lr=0.001__seed=1/summary.json")).unwrap();
    assert_eq!(before, after, "a skipped cell's files were rewritten");
    assert_eq!(read_json(&out.join("sweep.json"))["points"], s["points"]);

    // plot-study draws one bar group per grid point from the sweep.
    let stem = dir.path().join("fig5");
    let o = launcher(
        dir.path(),
        &[
            "plot-study",
            out.join("sweep.json").to_str().unwrap(),
            "--out",
            stem.to_str().unwrap(),
        ],
        Duration::from_secs(60),
    );
    assert_eq!(
        parse_kv(&o.stdout, "PLOT-STUDY")["specs"],
        "2",
        "{}",
        ok(&o)
    );
    let (w, h, inked) = decode_png(&stem.with_extension("png"));
    assert!(w > 0 && h > 0 && inked > 0);
}

#[test]
fn bad_grid_specs_exit_with_an_error_naming_them_before_any_training() {
    let dir = TempDir::new("sweepbad");
    for (spec, want) in [
        ("learner.dqn.lr", "no '='"),
        ("learner.dqn.nosuch=1,2", "nosuch"),
        ("learner.dqn.lr=", "empty value"),
        ("learner.dqn.lr=0.1,,0.2", "empty value"),
        ("actor.num_envs=4,0", "actor.num_envs = 0"),
        ("env=configs/lidar/NOPE.toml", "NOPE.toml"),
    ] {
        let out = dir.path().join("never");
        let o = launcher(
            dir.path(),
            &["sweep", "--out", out.to_str().unwrap(), "--grid", spec],
            Duration::from_secs(30),
        );
        let stderr = fails(&o);
        assert_eq!(o.status.code(), Some(2), "{spec}: {stderr}");
        assert!(
            stderr.contains(want) && stderr.contains("--grid"),
            "{spec}: stderr should name --grid and {want:?}: {stderr}"
        );
        assert!(!out.exists(), "{spec}: the sweep directory was created");
    }
    // An --eval-world condition must name a grid key and its labels.
    let out = dir.path().join("never");
    let o = launcher(
        dir.path(),
        &[
            "sweep",
            "--out",
            out.to_str().unwrap(),
            "--grid",
            "learner.dqn.lr=0.1,0.2",
            "--eval-world",
            "unseen-static@learner.dqn.lr=0.3",
        ],
        Duration::from_secs(30),
    );
    let stderr = fails(&o);
    assert!(stderr.contains("\"0.3\" is not a label"), "{stderr}");
    assert!(!out.exists());
}
