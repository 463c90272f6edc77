//! Integration tests of worlds beyond the hand-written rooms through the CLI: `launcher worlds
//! generate` writes a set and its index (and refuses bad arguments by name, exit 2), a run
//! config takes the set (`world.set`) or one generated world as an env file, and a bad map is
//! refused before anything starts.

use navfleet_core::config::RunConfig;
use navfleet_tests::fixtures::*;
use std::time::Duration;

const T: Duration = Duration::from_secs(120);

#[test]
fn generate_writes_a_set_that_a_run_config_takes() {
    let d = TempDir::new("worlds-generate");
    let out = d.path().join("set");
    let o = out.display().to_string();
    ok(&launcher(
        d.path(),
        &[
            "worlds", "generate", "--count", "4", "--seed", "9", "--out", &o,
        ],
        T,
    ));
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("index.json")).unwrap()).unwrap();
    let worlds = index["worlds"].as_array().unwrap();
    assert_eq!(worlds.len(), 4);
    for w in worlds {
        let f = out.join(w["file"].as_str().unwrap());
        assert!(f.exists(), "{f:?}");
        let diff = &w["difficulty"];
        assert!(
            diff["path_length"].as_f64().unwrap()
                >= diff["straight_distance"].as_f64().unwrap() - 0.05
        );
        assert!(diff["tortuosity"].as_f64().unwrap() >= 0.99, "{w}");
        assert!(diff["narrowest_gap"].as_f64().unwrap() > 0.29, "{w}");
        assert!(w["cylinders"].as_u64().unwrap() > 0, "{w}");
    }
    // The same seed writes the same worlds; another seed others.
    let again = d.path().join("again");
    ok(&launcher(
        d.path(),
        &[
            "worlds",
            "generate",
            "--count",
            "4",
            "--seed",
            "9",
            "--out",
            &again.display().to_string(),
        ],
        T,
    ));
    let f0 = |dir: &std::path::Path| std::fs::read_to_string(dir.join("world_0000.toml")).unwrap();
    assert_eq!(f0(&out), f0(&again));
    // One world as an env file: starts in its start area.
    let one = out.join("world_0001.toml").display().to_string();
    let cfg = RunConfig::from_toml_str(
        &ok(&launcher(d.path(), &["config", "--env", &one], T)),
        "config",
    )
    .unwrap();
    assert!(cfg.env.world.obstacles.len() as u64 == worlds[1]["cylinders"].as_u64().unwrap());
    // The set as a run's worlds (relative to the env file that names it).
    std::fs::write(
        d.path().join("train_on_set.toml"),
        "[world]\nset = \"set\"\n\n[robot]\nstart = { kind = \"uniform\", clearance = 0.3 }\n",
    )
    .unwrap();
    let env = d.path().join("train_on_set.toml").display().to_string();
    let cfg = RunConfig::from_toml_str(
        &ok(&launcher(d.path(), &["config", "--env", &env], T)),
        "config",
    )
    .unwrap();
    let set = std::fs::canonicalize(&out).unwrap();
    assert_eq!(cfg.env.world.set.as_deref(), Some(set.to_str().unwrap()));
    assert!(cfg.env.world.obstacles.is_empty());
}

#[test]
fn bad_generator_arguments_and_bad_maps_are_refused_by_name() {
    let d = TempDir::new("worlds-bad");
    let o = d.path().join("x").display().to_string();
    for (args, expect) in [
        (vec!["--count", "0"], "--count 0"),
        (vec!["--count", "2", "--fill", "1.5"], "--fill 1.5"),
        (
            vec!["--count", "2", "--robot-radius", "3"],
            "--robot-radius 3",
        ),
        (vec!["--count", "2", "--cols", "0"], "--cols 0"),
    ] {
        let mut a = vec!["worlds", "generate", "--seed", "1", "--out", &o];
        a.extend(args);
        let out = launcher(d.path(), &a, T);
        assert_eq!(out.status.code(), Some(2), "{a:?}");
        let e = fails(&out);
        assert!(e.contains(expect), "{a:?}: {e}");
    }
    // A folder that already holds files is not written into.
    std::fs::create_dir_all(d.path().join("used")).unwrap();
    std::fs::write(d.path().join("used/keep.txt"), "x").unwrap();
    let used = d.path().join("used").display().to_string();
    let out = launcher(
        d.path(),
        &[
            "worlds", "generate", "--count", "1", "--seed", "1", "--out", &used,
        ],
        T,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(fails(&out).contains("not empty"));
    // A map whose image is missing: refused before the run starts, naming the image.
    std::fs::write(
        d.path().join("m.yaml"),
        "image: gone.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    std::fs::write(d.path().join("w.toml"), "[world]\nmap = \"m.yaml\"\n").unwrap();
    let w = d.path().join("w.toml").display().to_string();
    let out = launcher(d.path(), &["config", "--env", &w], T);
    assert_eq!(out.status.code(), Some(2));
    let e = fails(&out);
    assert!(e.contains("m.yaml") && e.contains("gone.pgm"), "{e}");
}

/// `launcher eval --scenarios`: a generated set's own scenarios, a random-weights policy and the
/// baseline; one line per episode and agent, summaries whose counts add up, and the baseline
/// (which knows the map) reaching goals the random policy does not.
#[test]
fn eval_scenarios_scores_the_policy_and_the_baseline_on_the_same_tasks() {
    let d = TempDir::new("worlds-scenarios");
    let set = d.path().join("set").display().to_string();
    ok(&launcher(
        d.path(),
        &[
            "worlds", "generate", "--count", "3", "--seed", "4", "--out", &set, "--fill", "0.35",
        ],
        T,
    ));
    let mut cfg = RunConfig::embedded_default().unwrap();
    cfg.learner.network.hidden = vec![16, 16];
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .unwrap();
    write_run(d.path(), &cfg, &random_flat(&layout, 3), true);
    // `launcher eval` of this run's checkpoint on the generated set, with `extra` arguments.
    let eval = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--checkpoint",
            ".",
            "--scenarios",
            "set/scenarios.toml",
        ];
        args.extend_from_slice(extra);
        launcher(d.path(), &args, T)
    };
    let stdout = ok(&eval(&["--repeats", "2", "--out", "out"]));
    let lines: Vec<serde_json::Value> =
        std::fs::read_to_string(d.path().join("out/scenarios-scenarios.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    assert_eq!(lines.len(), 3 * 2 * 2, "3 tasks x 2 repeats x 2 agents");
    for l in &lines {
        assert!(
            ["reached", "collided", "timed_out"].contains(&l["outcome"].as_str().unwrap()),
            "{l}"
        );
        assert!(
            l["shortest_path_length"].as_f64().unwrap() >= 6.0 - 0.05,
            "{l}"
        );
        assert!(l["time_s"].as_f64().unwrap() <= 60.0 + 0.1, "{l}");
    }
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("out/scenarios-scenarios.json")).unwrap(),
    )
    .unwrap();
    let s = report["summaries"].as_array().unwrap();
    assert_eq!(s[0]["agent"], "policy");
    assert_eq!(s[1]["agent"], "pure_pursuit");
    for a in s {
        assert_eq!(a["episodes"].as_u64(), Some(6));
        let sum: f64 = ["success", "collision", "timeout"]
            .iter()
            .map(|k| a[*k]["rate"].as_f64().unwrap())
            .sum();
        assert!((sum - 1.0).abs() < 1e-9, "{a}");
        assert!(a["success"]["low"].as_f64().unwrap() <= a["success"]["rate"].as_f64().unwrap());
    }
    // The baseline follows a planned path through a sparse field: it reaches most goals.
    assert!(s[1]["success"]["rate"].as_f64().unwrap() >= 0.5, "{}", s[1]);
    assert!(stdout.contains("SCENARIOS agent=pure_pursuit"), "{stdout}");
    eprintln!("{stdout}");
    // With a look-ahead, the same policy also drives as the local planner of the baseline's
    // path: a third agent over the same tasks and repeats, the look-ahead in the report.
    let stdout = ok(&eval(&[
        "--repeats",
        "2",
        "--guide-lookahead",
        "0.8",
        "--out",
        "guided",
    ]));
    let guided: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("guided/scenarios-scenarios.json")).unwrap(),
    )
    .unwrap();
    let g = guided["summaries"].as_array().unwrap();
    let agents: Vec<&str> = g.iter().map(|a| a["agent"].as_str().unwrap()).collect();
    assert_eq!(agents, ["policy", "pure_pursuit", "policy_guided"]);
    assert_eq!(guided["guide_lookahead_m"].as_f64(), Some(0.8));
    assert_eq!(g[2]["episodes"].as_u64(), Some(6));
    // The unguided agents' episodes are those of the run without a look-ahead.
    assert_eq!(g[0], s[0]);
    assert_eq!(g[1], s[1]);
    assert!(stdout.contains("SCENARIOS agent=policy_guided"), "{stdout}");
    let jsonl = std::fs::read_to_string(d.path().join("guided/scenarios-scenarios.jsonl")).unwrap();
    assert_eq!(
        jsonl.lines().count(),
        3 * 2 * 3,
        "3 tasks x 2 repeats x 3 agents"
    );
    for bad in ["0", "-1", "11", "nan"] {
        let arg = format!("--guide-lookahead={bad}");
        let o = eval(&[&arg]);
        assert_ne!(o.status.code(), Some(0), "--guide-lookahead {bad}");
        let e = fails(&o);
        assert!(e.contains("--guide-lookahead"), "{bad}: {e}");
    }
    // A bad scenario file is refused by name, exit 2.
    std::fs::write(d.path().join("bad.toml"), "[[task]]\nworld = \"set/world_0000.toml\"\nstart = [0.0, -3.0, 90.0]\ngoal = [0.0, 3.0]\ngoal_radius = -1.0\n").unwrap();
    let o = launcher(
        d.path(),
        &["eval", "--checkpoint", ".", "--scenarios", "bad.toml"],
        T,
    );
    assert_eq!(o.status.code(), Some(2));
    let e = fails(&o);
    assert!(
        e.contains("bad.toml") && e.contains("task 0 (goal_radius)"),
        "{e}"
    );
}

/// `launcher render` draws a map's blocked cells: the office map shows far more ink than an
/// all-free map of the same extent (whose only ink is its frame, robot, rays and target).
#[test]
fn render_draws_the_maps_cells() {
    let d = TempDir::new("worlds-render");
    let office = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/worlds/office_map.toml"
    );
    ok(&launcher(
        d.path(),
        &["render", "--env", office, "--out", "office.png"],
        T,
    ));
    // The same extent, every cell free.
    navfleet_core::sim::map::write_map(
        &d.path().join("empty.yaml"),
        160,
        120,
        0.05,
        [-4.0, -3.0],
        &vec![false; 160 * 120],
    )
    .unwrap();
    std::fs::write(
        d.path().join("empty.toml"),
        "[world]\nmap = \"empty.yaml\"\n\n[robot]\nstart = { kind = \"uniform\", clearance = 0.3 }\n",
    )
    .unwrap();
    ok(&launcher(
        d.path(),
        &["render", "--env", "empty.toml", "--out", "empty.png"],
        T,
    ));
    let (_, _, ink_office) = decode_png(&d.path().join("office.png"));
    let (_, _, ink_empty) = decode_png(&d.path().join("empty.png"));
    assert!(
        ink_office > ink_empty + 20_000,
        "office {ink_office} vs empty {ink_empty} non-white pixels"
    );
}
