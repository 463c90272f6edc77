//! Fixtures of the launcher's integration tests: running the built `launcher` binary under a
//! deadline (killed and reported on a hang), PNG, GIF and SVG checks, and a synthetic run directory
//! with a checkpoint written by the `safetensors` crate in the learner's naming scheme.
//!
//! `use navfleet_tests::fixtures::*;` brings these and [`TempDir`] into a test file.

use crate::{assert_clean_failure, assert_success, workspace_bin, KillOnDrop};
use navfleet_core::checkpoint_format::{
    model_checksum, CHECKPOINT_FORMAT, KEY_CHECKSUM, KEY_FORMAT, KEY_META,
};
use navfleet_core::config::RunConfig;
use navfleet_core::policy::NetworkLayout;
use navfleet_core::seed::SplitMix64;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

pub use crate::{read_json, TempDir};

/// `--set`s of a small, fast training run: tiny network and batch, short warm-up, few envs, no
/// periodic evaluation or target (`launcher train` and `launcher sweep` tests). The replay ratio
/// is pinned at 16 env steps per update (the default's before the fast regime): the tests' step budgets
/// are sized for that pace, and at the default's 64 a budget like hostile_peer's 150,000 steps
/// runs out in ~3 s, before the test has looked at the run.
pub const FAST_TRAIN: &[&str] = &[
    "--set",
    "learner.dqn.replay_ratio=0.0625",
    "--set",
    "learner.network.hidden=[32, 32]",
    "--set",
    "learner.dqn.batch_size=32",
    "--set",
    "learner.dqn.learning_starts=500",
    "--set",
    "learner.dqn.replay_capacity=20000",
    "--set",
    "actor.num_envs=4",
    "--set",
    "eval.interval_s=0",
    "--set",
    "run.target_success=0",
    "--set",
    "learner.metrics.interval_secs=0.5",
];

/// Runs `launcher args..` in `cwd`; kills it and panics after `timeout`.
pub fn launcher(cwd: &Path, args: &[&str], timeout: Duration) -> Output {
    let mut cmd = Command::new(workspace_bin("launcher"));
    cmd.args(args).current_dir(cwd);
    KillOnDrop::spawn(&format!("launcher {args:?}"), &mut cmd).wait_output(timeout)
}

/// Asserts the launcher succeeded and returns its stdout.
pub fn ok(o: &Output) -> String {
    assert_success(o, "launcher")
}

/// Asserts the launcher failed cleanly (non-zero exit, no panic) and returns its stderr.
pub fn fails(o: &Output) -> String {
    assert_clean_failure(o, "launcher")
}

/// Decodes a PNG; returns its size and how many pixels are not white.
pub fn decode_png(p: &Path) -> (u32, u32, usize) {
    let meta = std::fs::metadata(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(meta.len() > 0, "{} is empty", p.display());
    let img = image::open(p)
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", p.display()))
        .to_rgb8();
    let inked = img.pixels().filter(|px| px.0 != [255, 255, 255]).count();
    (img.width(), img.height(), inked)
}

/// A decoded GIF: screen size, every frame composited onto the screen as a viewer shows it
/// (palette indices; sub-rectangles drawn over the previous frame, transparent pixels skipped),
/// frame delays (centiseconds) and the loop setting.
#[derive(Debug)]
pub struct DecodedGif {
    /// Screen width, pixels.
    pub width: u16,
    /// Screen height, pixels.
    pub height: u16,
    /// The screen after each frame, row-major palette indices.
    pub screens: Vec<Vec<u8>>,
    /// Each frame's delay, centiseconds.
    pub delays: Vec<u16>,
    /// Loop setting.
    pub repeat: gif::Repeat,
}

/// Decodes every frame of a GIF with the `gif` crate; panics naming the file and the frame.
pub fn decode_gif(p: &Path) -> DecodedGif {
    let file = std::fs::File::open(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts
        .read_info(std::io::BufReader::new(file))
        .unwrap_or_else(|e| panic!("{} does not decode: {e}", p.display()));
    let (w, h) = (d.width(), d.height());
    let mut screen = vec![0u8; w as usize * h as usize];
    let (mut screens, mut delays) = (Vec::new(), Vec::new());
    while let Some(f) = d
        .read_next_frame()
        .unwrap_or_else(|e| panic!("{}: frame {}: {e}", p.display(), screens.len()))
    {
        assert!(
            f.left as usize + f.width as usize <= w as usize
                && f.top as usize + f.height as usize <= h as usize,
            "frame {} outside the screen",
            screens.len()
        );
        assert!(
            f.dispose == gif::DisposalMethod::Keep || f.dispose == gif::DisposalMethod::Any,
            "frame {} disposes {:?}",
            screens.len(),
            f.dispose
        );
        for y in 0..f.height as usize {
            let row = &f.buffer[y * f.width as usize..(y + 1) * f.width as usize];
            let at = (f.top as usize + y) * w as usize + f.left as usize;
            for (dst, &v) in screen[at..at + f.width as usize].iter_mut().zip(row) {
                if Some(v) != f.transparent {
                    *dst = v;
                }
            }
        }
        screens.push(screen.clone());
        delays.push(f.delay);
    }
    DecodedGif {
        width: w,
        height: h,
        repeat: d.repeat(),
        screens,
        delays,
    }
}
/// Checks an SVG file is non-empty and looks like SVG.
pub fn check_svg(p: &Path) {
    let s = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(
        s.contains("<svg") && s.trim_end().ends_with("</svg>"),
        "{} is not an SVG",
        p.display()
    );
}

/// Random weights uniform in [-1/sqrt(fan_in), 1/sqrt(fan_in)] (the learner's init), flat; a
/// Gaussian head's log-std uniform in [-0.5, 0.5].
pub fn random_flat(layout: &NetworkLayout, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed);
    let mut flat = Vec::with_capacity(layout.n_params());
    for l in &layout.layers {
        let bound = 1.0 / (l.in_dim() as f64).sqrt();
        let n = l.shape.iter().product::<usize>() + l.bias_shape().iter().product::<usize>();
        for _ in 0..n {
            flat.push(((2.0 * rng.next_f64() - 1.0) * bound) as f32);
        }
    }
    // A Gaussian head's log-std (its last tensor): random too, around the learner's 0.
    for _ in flat.len()..layout.n_params() {
        flat.push((rng.next_f64() - 0.5) as f32);
    }
    flat
}

/// Writes `<dir>/config.toml` and `<dir>/checkpoints/ckpt-.../model.safetensors` for `cfg`
/// with `flat` weights, named like the learner names them (`<layer>.weight`, `<layer>.bias`,
/// plus `target/<name>` and `optim/adam_m`, which evaluation must ignore) and with the
/// learner's format, metadata and checksum (`navfleet_core::checkpoint_format`). Returns the checkpoint directory.
pub fn write_run(dir: &Path, cfg: &RunConfig, flat: &[f32], with_meta: bool) -> PathBuf {
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .expect("layout");
    std::fs::write(dir.join("config.toml"), cfg.to_toml()).unwrap();
    let ck = dir
        .join("checkpoints")
        .join("ckpt-000000000007-000000000012345");
    std::fs::create_dir_all(&ck).unwrap();
    let specs = layout.tensors();
    let mut named: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for t in &specs {
        let bytes: Vec<u8> = flat[t.offset..t.offset + t.len]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        named.push((t.name.clone(), t.shape.clone(), bytes.clone()));
        // A target network with different values: must not be picked up.
        let neg: Vec<u8> = flat[t.offset..t.offset + t.len]
            .iter()
            .flat_map(|v| (-v).to_le_bytes())
            .collect();
        named.push((format!("target/{}", t.name), t.shape.clone(), neg));
    }
    named.push((
        "optim/adam_m".into(),
        vec![flat.len()],
        vec![0u8; 4 * flat.len()],
    ));
    let views: Vec<(String, TensorView<'_>)> = named
        .iter()
        .map(|(n, s, b)| {
            (
                n.clone(),
                TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
            )
        })
        .collect();
    let info = with_meta.then(|| {
        let meta = serde_json::json!({
            "format": CHECKPOINT_FORMAT,
            "layout": layout,
            "layout_hash": layout.layout_hash(),
            "counters": {"updates": 7, "version": 7, "env_steps": 12345, "samples_trained": 0,
                          "target_syncs": 0, "last_target_sync": 0, "adam_step": 7, "replay_rng": 1},
            "config": cfg.learner,
        });
        let meta = meta.to_string();
        let sum = model_checksum(
            &meta,
            named.iter().map(|(n, _, b)| (n.as_str(), b.as_slice())),
        );
        HashMap::from([
            (KEY_FORMAT.to_string(), CHECKPOINT_FORMAT.to_string()),
            (KEY_META.to_string(), meta),
            (KEY_CHECKSUM.to_string(), format!("{sum:016x}")),
        ])
    });
    let bytes = safetensors::tensor::serialize(views, info).unwrap();
    std::fs::write(ck.join("model.safetensors"), bytes).unwrap();
    ck
}
