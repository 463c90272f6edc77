//! Writes the committed seed corpus of every fuzz target (`fuzz/corpus/<target>/`): valid
//! inputs in raw mode (a mode byte of 0, then the bytes a peer or a file really sends), so that
//! libFuzzer starts from inputs that pass every check, plus one long input of the structured
//! mode. Run from the repository: `cargo run --manifest-path fuzz/Cargo.toml --example make_seeds`.

use navfleet_bridge::frame::{self, Head, Kind};
use navfleet_bridge::join::{JoinReply, JoinRequest};
use navfleet_core::checkpoint_format::{
    model_checksum, CHECKPOINT_FORMAT, KEY_CHECKSUM, KEY_FORMAT, KEY_META,
};
use navfleet_core::config::RunConfig;
use navfleet_fuzz::{key, BOUNDS, CONFIG_HASH, RUN, SHAPES};
use navfleet_protocol::{
    Acks, Counters, Pace, RunInfo, TransitionBatchHeader, TransitionMeta, WeightsHeader,
    PROTOCOL_VERSION,
};
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::Path;
use zerocopy::IntoBytes;

fn write(target: &str, name: &str, raw: &[u8]) {
    let dir = Path::new("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).expect("corpus directory");
    let mut bytes = vec![0u8];
    bytes.extend_from_slice(raw);
    std::fs::write(dir.join(name), bytes).expect("seed written");
}

/// A structured-mode seed: a mode byte of 1 and `len` bytes of a fixed pseudo-random pattern.
fn built(target: &str, len: usize) {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut bytes = vec![1u8];
    for _ in 0..len {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        bytes.push(x as u8);
    }
    let dir = Path::new("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir).expect("corpus directory");
    std::fs::write(dir.join(format!("built-{len}")), bytes).expect("seed written");
}

fn head(kind: Kind) -> Head {
    Head {
        kind,
        protocol_version: PROTOCOL_VERSION,
        host: 1,
        run: RUN,
        seq: 3,
    }
}

fn frames() {
    let mut t = TransitionBatchHeader {
        actor_id: 1,
        obs_dim: SHAPES.obs_dim,
        len: 2,
        ..Default::default()
    };
    t.meta[0].action = 1;
    let p: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
    let f = |k, parts: &[&[u8]]| frame::encode(&head(k), parts);
    write(
        "bridge_frame",
        "transitions",
        &f(
            Kind::Transitions,
            &[frame::record_bytes(&t), frame::float_bytes(&p)],
        ),
    );
    let w = WeightsHeader {
        version: 4,
        n_params: SHAPES.n_params,
        ..Default::default()
    };
    write(
        "bridge_frame",
        "weights",
        &f(
            Kind::Weights,
            &[
                frame::record_bytes(&w),
                frame::float_bytes(&[1.0, 2.0, 3.0, 4.0, 5.0]),
            ],
        ),
    );
    write(
        "bridge_frame",
        "counters",
        &f(Kind::Counters, &[frame::record_bytes(&Counters::default())]),
    );
    write(
        "bridge_frame",
        "pace",
        &f(Kind::Pace, &[frame::record_bytes(&Pace::default())]),
    );
    let acks = Acks {
        len: 1,
        ..Acks::default()
    };
    write(
        "bridge_frame",
        "acks",
        &f(Kind::Acks, &[frame::record_bytes(&acks)]),
    );
    write(
        "bridge_frame",
        "run_info",
        &f(Kind::RunInfo, &[frame::record_bytes(&RunInfo::default())]),
    );
    write("bridge_frame", "stop", &f(Kind::Stop, &[]));
    built("bridge_frame", 512);
}

fn join(cfg: &RunConfig) {
    let req = JoinRequest {
        protocol_version: PROTOCOL_VERSION,
        wire_version: frame::WIRE_VERSION,
        name: "host-b".into(),
        actors: 2,
        synthetic: false,
    };
    write(
        "join_request",
        "request",
        &serde_json::to_vec(&req).unwrap(),
    );
    built("join_request", 256);
    let reply = JoinReply {
        host: 1,
        actor_ids: vec![2, 3],
        config_toml: cfg.to_toml(),
        config_hash: cfg.config_hash(),
        obs_dim: cfg.env.obs_dim() as u32,
        run: RUN,
    };
    write("join_reply", "reply", &serde_json::to_vec(&reply).unwrap());
    built("join_reply", 256);
}

fn checkpoints(cfg: &RunConfig) {
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .unwrap();
    let named: Vec<(String, Vec<usize>, Vec<u8>)> = layout
        .tensors()
        .iter()
        .map(|t| {
            let b = (0..t.len)
                .flat_map(|i| (i as f32 * 1e-3).to_le_bytes())
                .collect();
            (t.name.clone(), t.shape.clone(), b)
        })
        .collect();
    let views = || -> Vec<(String, TensorView<'_>)> {
        named
            .iter()
            .map(|(n, s, b)| {
                (
                    n.clone(),
                    TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
                )
            })
            .collect()
    };
    let meta = serde_json::json!({
        "format": CHECKPOINT_FORMAT,
        "layout": layout,
        "layout_hash": layout.layout_hash(),
        "counters": {"env_steps": 640, "version": 10},
        "config": cfg.learner,
    })
    .to_string();
    let sum = model_checksum(
        &meta,
        named.iter().map(|(n, _, b)| (n.as_str(), b.as_slice())),
    );
    let info = HashMap::from([
        (KEY_FORMAT.to_string(), CHECKPOINT_FORMAT.to_string()),
        (KEY_META.to_string(), meta),
        (KEY_CHECKSUM.to_string(), format!("{sum:016x}")),
    ]);
    write(
        "checkpoint",
        "navfleet",
        &safetensors::tensor::serialize(views(), Some(info)).unwrap(),
    );
    write(
        "checkpoint",
        "plain",
        &safetensors::tensor::serialize(views(), None).unwrap(),
    );
    built("checkpoint", 1024);
}

fn batches() {
    let mut h = TransitionBatchHeader {
        protocol_version: PROTOCOL_VERSION,
        actor_id: 1,
        config_hash: CONFIG_HASH,
        obs_dim: BOUNDS.obs_dim as u32,
        len: 3,
        ..Default::default()
    };
    for (i, m) in h.meta.iter_mut().take(3).enumerate() {
        *m = TransitionMeta {
            seq: i as u64,
            env_index: 1,
            action: 2,
            reward: 0.25,
            behaviour_log_prob: -0.5,
            flags: if i == 2 { 1 } else { 0 },
            ..Default::default()
        };
    }
    let p: Vec<f32> = (0..24).map(|i| i as f32 * 0.1).collect();
    key().sign(&mut h, &p);
    let mut raw = h.as_bytes().to_vec();
    raw.extend_from_slice(p.as_bytes());
    write("transition_batch", "signed", &raw);
    built("transition_batch", 512);
}

fn configs() {
    for f in [
        "configs/default.toml",
        "configs/profiles/paper.toml",
        "configs/experiments/pointpairs_a2c.toml",
    ] {
        let text = std::fs::read(f).expect("run from the repository root");
        let name = Path::new(f)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        write("config", &name, &text);
    }
    built("config", 256);
}

fn main() {
    let cfg = RunConfig::embedded_default().unwrap();
    frames();
    join(&cfg);
    checkpoints(&navfleet_fuzz::checkpoint_config());
    batches();
    configs();
}
