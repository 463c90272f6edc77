//! Integration tests of `launcher render --animate` and `launcher eval --animate`: the GIF
//! decodes with the `gif` crate, has the frame count and size the flags ask for, loops, shows
//! motion, leaves the evaluation's results unchanged, and bad flags fail cleanly naming the flag.

use navfleet_core::config::RunConfig;
use navfleet_tests::fixtures::*;
use navfleet_tests::parse_kv;
use std::time::Duration;

const T: Duration = Duration::from_secs(120);

fn distinct(screens: &[Vec<u8>]) -> usize {
    screens
        .iter()
        .collect::<std::collections::HashSet<_>>()
        .len()
}

fn configs() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../configs").to_string()
}

#[test]
fn render_animates_random_actions_with_the_asked_frames_and_size() {
    let d = TempDir::new("anim-render");
    let cfgs = configs();
    let o = launcher(
        d.path(),
        &[
            "render",
            "--env",
            &format!("{cfgs}/worlds/dynamic_room.toml"),
            "--steps",
            "42",
            "--seed",
            "3",
            "--animate",
            "sub/walk.gif",
            "--animate-every",
            "4",
            "--animate-size",
            "160",
            "--out",
            "last.png",
        ],
        T,
    );
    ok(&o);
    let kv = parse_kv(&o.stdout, "ANIMATE ");
    let gif_path = d.path().join("sub/walk.gif");
    let g = decode_gif(&gif_path);
    // The start, then one frame after every 4th of 42 actions.
    assert_eq!(g.screens.len(), 1 + 42 / 4);
    assert_eq!((g.width, g.height), (160, 160));
    assert_eq!(kv["frames"], g.screens.len().to_string());
    assert_eq!(kv["steps"], "42");
    assert_eq!(
        (kv["width"].as_str(), kv["height"].as_str()),
        ("160", "160")
    );
    assert_eq!(
        kv["bytes"],
        std::fs::metadata(&gif_path).unwrap().len().to_string()
    );
    assert_eq!(g.repeat, gif::Repeat::Infinite);
    assert!(g.delays.iter().all(|&c| c >= 2), "{:?}", g.delays);
    // The robot and the movers move: most frames differ.
    let n = distinct(&g.screens);
    assert!(
        n >= g.screens.len() - 2,
        "{n} distinct frames of {}",
        g.screens.len()
    );
    // A frame shows the world: background, boundary, obstacles, movers, robot, target, rays.
    let colours: std::collections::HashSet<u8> = g.screens[0].iter().copied().collect();
    assert!(
        colours.len() >= 7,
        "colours of the first frame: {colours:?}"
    );
    // --out still draws the final picture.
    let (w, h, _) = decode_png(&d.path().join("last.png"));
    assert_eq!((w, h), (800, 800));
}

#[test]
fn eval_animates_the_first_attempts_and_leaves_the_results_unchanged() {
    let d = TempDir::new("anim-eval");
    let mut cfg = RunConfig::embedded_default().unwrap();
    cfg.learner.network.hidden = vec![16, 16];
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .unwrap();
    write_run(d.path(), &cfg, &random_flat(&layout, 11), true);
    let common = [
        "eval",
        "--checkpoint",
        ".",
        "--world",
        "unseen-dynamic",
        "--targets",
        "2",
        "--max-attempts",
        "5",
        "--max-steps-per-target",
        "50",
        "--seed",
        "5",
    ];
    let mut with = common.to_vec();
    with.extend([
        "--out",
        "a",
        "--animate",
        "a/eval.gif",
        "--animate-every",
        "3",
        "--animate-targets",
        "2",
        "--animate-size",
        "128",
    ]);
    let o = launcher(d.path(), &with, T);
    ok(&o);
    let mut without = common.to_vec();
    without.extend(["--out", "b"]);
    ok(&launcher(d.path(), &without, T));
    let a = read_json(&d.path().join("a/eval-unseen-dynamic.json"));
    let b = read_json(&d.path().join("b/eval-unseen-dynamic.json"));
    assert_eq!(a, b, "animating changes nothing in the evaluation");
    let log = a["attempt_log"].as_array().unwrap();
    let steps: u64 = log
        .iter()
        .take(2)
        .map(|x| x["steps"].as_u64().unwrap())
        .sum();
    assert!(steps > 0);
    let g = decode_gif(&d.path().join("a/eval.gif"));
    assert_eq!(g.screens.len() as u64, 1 + steps / 3, "{steps} steps");
    assert_eq!((g.width, g.height), (128, 128));
    let kv = parse_kv(&o.stdout, "ANIMATE ");
    assert_eq!(kv["steps"], steps.to_string());
    assert_eq!(kv["frames"], g.screens.len().to_string());
    assert!(distinct(&g.screens) >= g.screens.len() / 2);
    assert!(String::from_utf8_lossy(&o.stderr).contains("eval.gif"));
}

#[test]
fn bad_animation_flags_fail_with_the_usage_code_naming_the_flag() {
    let d = TempDir::new("anim-bad");
    // (command line, what the error must name)
    let cases = [
        (
            "render --steps 5 --animate a.gif --animate-size 0",
            "--animate-size 0",
        ),
        (
            "render --steps 5 --animate a.gif --animate-size 100000",
            "--animate-size 100000",
        ),
        (
            "render --steps 5 --animate a.gif --animate-every 0",
            "--animate-every 0",
        ),
        ("render --steps 5 --animate a.png", ".gif"),
        ("render --animate a.gif", "--steps"),
        (
            "render --steps 1000000 --animate a.gif --animate-every 1",
            "--animate-every 1",
        ),
        ("render --out w.png --animate-every 3", "--animate"),
        (
            "render --steps 5 --animate a.gif --out w.jpg",
            ".png or .svg",
        ),
        (
            "eval --checkpoint . --animate a.gif --animate-targets 0",
            "--animate-targets 0",
        ),
        (
            "eval --checkpoint . --animate a.gif --animate-targets 100",
            "--animate-targets 100",
        ),
        (
            "eval --checkpoint . --animate a.gif --animate-size 9",
            "--animate-size 9",
        ),
    ];
    for (line, needle) in cases {
        let args: Vec<&str> = line.split_whitespace().collect();
        let o = launcher(d.path(), &args, T);
        let e = fails(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {needle:?} not in {e}");
    }
    // Nothing was written.
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
}
