//! Integration tests of `launcher render`, `launcher plot` and `launcher plot-study`: the
//! figures exist, decode as images of the requested size and have ink on them; missing logs are
//! skipped with a note, malformed ones are errors naming file and line.

use navfleet_tests::fixtures::*;
use std::time::Duration;

const T: Duration = Duration::from_secs(120);

#[test]
fn render_writes_a_png_of_the_requested_size_and_an_svg() {
    let d = TempDir::new("render");
    let cfgs = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs");
    let out = d.path().join("sub").join("world.png");
    let o = launcher(
        d.path(),
        &[
            "render",
            "--env",
            &format!("{cfgs}/worlds/dynamic_room.toml"),
            "--env",
            &format!("{cfgs}/lidar/A3.toml"),
            "--steps",
            "10",
            "--seed",
            "3",
            "--width",
            "640",
            "--height",
            "480",
            "--out",
            out.to_str().unwrap(),
        ],
        T,
    );
    assert!(ok(&o).contains("RENDER out="));
    let (w, h, inked) = decode_png(&out);
    assert_eq!((w, h), (640, 480));
    assert!(inked > 5000, "only {inked} non-white pixels");
    // SVG by extension; the default config (embedded) when no --config is given.
    ok(&launcher(
        d.path(),
        &["render", "--out", "w.svg", "--set", "env.lidar.num_rays=9"],
        T,
    ));
    check_svg(&d.path().join("w.svg"));
    let svg = std::fs::read_to_string(d.path().join("w.svg")).unwrap();
    assert!(svg.contains("x (m)"), "axis labels are drawn as text");
}

#[test]
fn render_rejects_bad_input_cleanly() {
    let d = TempDir::new("render-bad");
    let e = fails(&launcher(
        d.path(),
        &["render", "--out", "w.png", "--set", "env.lidar.num_rayz=3"],
        T,
    ));
    assert!(e.contains("num_rayz"), "{e}");
    let e = fails(&launcher(d.path(), &["render", "--out", "w.jpg"], T));
    assert!(e.contains(".png or .svg"), "{e}");
    let e = fails(&launcher(
        d.path(),
        &["render", "--config", "missing.toml", "--out", "w.png"],
        T,
    ));
    assert!(e.contains("missing.toml"), "{e}");
    assert!(!d.path().join("w.png").exists());
}

fn write_logs(run: &std::path::Path) {
    let mut tp = String::new();
    for i in 0..40 {
        // A resumed run restarts its clock at line 25; ep stats unknown (null) at first.
        let t = if i < 25 { i as f64 } else { (i - 25) as f64 };
        let ep = if i < 3 {
            "null".to_string()
        } else {
            format!("{}", 100.0 + 10.0 * i as f64)
        };
        tp += &format!(
            "{{\"time_s\": {t}, \"env_steps_per_s\": {}, \"updates_per_s\": 30.0, \"recv_per_s\": 19000.0, \"actor_env_steps\": {}, \"received\": {}, \"ep_return\": {ep}, \"ep_len\": {ep}, \"eval_success\": null}}\n",
            20000.0 + 100.0 * i as f64,
            20000 * i,
            19000 * i
        );
    }
    std::fs::write(run.join("throughput.jsonl"), tp).unwrap();
    let mut ev = String::new();
    for i in 1..=6 {
        ev += &format!(
            "{{\"time_s\": {}, \"env_steps\": {}, \"version\": {i}, \"success_rate\": {}, \"total_score\": 1.0, \"targets_reached\": 100, \"attempts\": 120, \"collisions\": 20, \"timeouts\": 0, \"steps_per_target\": 30.0}}\n",
            10 * i,
            100000 * i,
            i as f64 / 6.0
        );
    }
    std::fs::write(run.join("evals.jsonl"), ev).unwrap();
    let mut m = String::new();
    for i in 1..=10 {
        m += &format!(
            "{{\"time_s\": {}, \"algo\": \"dqn\", \"env_steps\": {}, \"loss\": {}}}\n",
            5 * i,
            50000 * i,
            1.0 / i as f64
        );
    }
    std::fs::write(run.join("metrics.jsonl"), m).unwrap();
    // 1100 episodes: 1000 lines of one, then one block of 100.
    let mut log = navfleet_core::episode_log::EpisodeLog::open(run).unwrap();
    for i in 0..1100u64 {
        log.push(20, -50.0 + (i % 97) as f64, 20 * i).unwrap();
    }
    log.finish(22000).unwrap();
}

#[test]
fn plot_writes_every_training_figure_as_png_and_svg() {
    let d = TempDir::new("plot");
    write_logs(d.path());
    let o = launcher(d.path(), &["plot", "."], T);
    assert!(
        ok(&o).contains("PLOT figures=7 skipped=0"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    for f in [
        "episode_length",
        "episode_return",
        "throughput",
        "eval_success",
        "loss",
        "episode_return_per_episode",
        "episode_return_first_1000",
    ] {
        let (w, h, inked) = decode_png(&d.path().join("plots").join(format!("{f}.png")));
        assert_eq!((w, h), (900, 560), "{f}");
        assert!(inked > 3000, "{f}: only {inked} non-white pixels");
        check_svg(&d.path().join("plots").join(format!("{f}.svg")));
    }
}

#[test]
fn plot_skips_missing_logs_and_names_the_line_of_a_malformed_one() {
    let d = TempDir::new("plot-missing");
    write_logs(d.path());
    std::fs::remove_file(d.path().join("throughput.jsonl")).unwrap();
    std::fs::remove_file(d.path().join("metrics.jsonl")).unwrap();
    let o = launcher(d.path(), &["plot", ".", "--out", "figs"], T);
    assert!(ok(&o).contains("PLOT figures=3 skipped=4"));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("throughput.jsonl not found") && e.contains("metrics.jsonl not found"),
        "{e}"
    );
    decode_png(&d.path().join("figs").join("eval_success.png"));
    assert!(!d.path().join("figs").join("throughput.png").exists());
    // A malformed line (not the torn last line of a killed writer) is an error.
    std::fs::write(
        d.path().join("evals.jsonl"),
        "{\"env_steps\": 1, \"success_rate\": 0.5}\n{oops\n{\"env_steps\": 2}\n",
    )
    .unwrap();
    let e = fails(&launcher(d.path(), &["plot", "."], T));
    assert!(e.contains("evals.jsonl:2"), "{e}");
    let e = fails(&launcher(d.path(), &["plot", "no-such-run"], T));
    assert!(e.contains("no-such-run"), "{e}");
}

#[test]
fn plot_study_draws_success_rate_and_total_score_per_spec() {
    let d = TempDir::new("study");
    let specs = ["A1", "A2", "A3", "B1", "B4", "C5"];
    let list: Vec<serde_json::Value> = specs
        .iter()
        .enumerate()
        .map(|(i, s)| serde_json::json!({"spec": s, "success_rate": 0.5 + 0.08 * i as f64, "total_score": 20000.0 - 1500.0 * i as f64}))
        .collect();
    std::fs::write(
        d.path().join("study.json"),
        serde_json::to_string(&list).unwrap(),
    )
    .unwrap();
    let o = launcher(d.path(), &["plot-study", "study.json"], T);
    assert!(ok(&o).contains("PLOT-STUDY specs=6"));
    let (w, h, inked) = decode_png(&d.path().join("study.png"));
    assert!(w >= 700 && h == 520, "{w}x{h}");
    assert!(inked > 5000);
    check_svg(&d.path().join("study.svg"));
    assert!(std::fs::read_to_string(d.path().join("study.svg"))
        .unwrap()
        .contains("B4"));
    std::fs::write(
        d.path().join("bad.json"),
        "[{\"spec\": \"A1\", \"success_rate\": 1.5, \"total_score\": 3}]",
    )
    .unwrap();
    let e = fails(&launcher(d.path(), &["plot-study", "bad.json"], T));
    assert!(e.contains("A1") && e.contains("success_rate"), "{e}");
    std::fs::write(d.path().join("bad2.json"), "{\"spec\": 1}").unwrap();
    let e = fails(&launcher(d.path(), &["plot-study", "bad2.json"], T));
    assert!(e.contains("bad2.json") && e.contains("JSON list"), "{e}");
}

#[test]
fn every_figure_config_renders_in_every_world() {
    let d = TempDir::new("render-configs");
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/figures");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().and_then(|x| x.to_str()) != Some("toml") {
            continue;
        }
        n += 1;
        for world in ["train", "unseen-static", "unseen-dynamic"] {
            let out = d.path().join(format!(
                "{}-{world}.png",
                p.file_stem().unwrap().to_string_lossy()
            ));
            let o = launcher(
                d.path(),
                &[
                    "render",
                    "--config",
                    p.to_str().unwrap(),
                    "--world",
                    world,
                    "--steps",
                    "3",
                    "--out",
                    out.to_str().unwrap(),
                ],
                T,
            );
            ok(&o);
            let (w, h, inked) = decode_png(&out);
            assert_eq!((w, h), (800, 800));
            assert!(inked > 5000, "{}", out.display());
        }
    }
    assert!(n >= 2, "configs/figures has {n} configs");
}
