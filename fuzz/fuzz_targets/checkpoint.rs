//! Fuzzes checkpoint loading as `launcher eval`, `launcher export` and the Python `Policy.load`
//! do it: a `model.safetensors` from anywhere (a download, a torn copy) read against the run's
//! config, through the safetensors parser, the format and checksum checks, the metadata and the
//! layout comparison. Nothing may panic; an accepted file yields exactly the layout's weights.

#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use navfleet_core::checkpoint_format::{
    model_checksum, CHECKPOINT_FORMAT, KEY_CHECKSUM, KEY_FORMAT, KEY_META,
};
use navfleet_core::config::RunConfig;
use navfleet_fuzz::{floats, mode, mutate, Mode};
use navfleet_offline::checkpoint::parse_model;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::Path;
use std::sync::OnceLock;

fn config() -> &'static RunConfig {
    static CFG: OnceLock<RunConfig> = OnceLock::new();
    CFG.get_or_init(navfleet_fuzz::checkpoint_config)
}

fn check(bytes: &[u8]) {
    let cfg = config().clone();
    if let Ok(m) = parse_model(bytes, Path::new("fuzz/model.safetensors"), cfg) {
        let n: usize = m.layout.tensors().iter().map(|t| t.len).sum();
        assert_eq!(m.flat.len(), n);
    }
}

/// A checkpoint as the learner writes one (the layout's tensors, metadata, checksum), then
/// changed where the input says: a tensor dropped, reshaped or of another dtype, an extra
/// tensor, another format, edited metadata (re-checksummed, so the checks behind the checksum
/// are reached), a wrong checksum, or edited bytes.
fn build(u: &mut Unstructured<'_>) -> arbitrary::Result<Vec<u8>> {
    let cfg = config();
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .expect("the default layout builds");
    let specs = layout.tensors();
    let mut named: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    for t in &specs {
        if u.ratio(1, 16)? {
            continue;
        }
        let mut shape = t.shape.clone();
        if u.ratio(1, 16)? {
            shape = vec![u.int_in_range(0..=t.len + 1)?];
        }
        let n: usize = shape.iter().product();
        let data: Vec<u8> = floats(u, n.min(1 << 16))?
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let (dtype, data) = if u.ratio(1, 32)? {
            (Dtype::I32, data)
        } else if data.len() == 4 * n {
            (Dtype::F32, data)
        } else {
            continue;
        };
        named.push((t.name.clone(), dtype, shape, data));
    }
    if u.ratio(1, 8)? {
        named.push(("target/extra".into(), Dtype::F32, vec![1], vec![0; 4]));
    }
    let mut meta = serde_json::json!({
        "format": CHECKPOINT_FORMAT,
        "layout": layout,
        "layout_hash": layout.layout_hash(),
        "counters": {"env_steps": 1, "version": 1},
        "config": cfg.learner,
    })
    .to_string();
    if u.ratio(1, 4)? {
        let mut b = meta.into_bytes();
        mutate(u, &mut b)?;
        meta = String::from_utf8_lossy(&b).into_owned();
    }
    let mut sum = model_checksum(
        &meta,
        named.iter().map(|(n, _, _, b)| (n.as_str(), b.as_slice())),
    );
    if u.ratio(1, 16)? {
        sum ^= 1 << u.int_in_range(0..=63u32)?;
    }
    let mut info = HashMap::new();
    if u.ratio(15, 16)? {
        let format = if u.ratio(15, 16)? {
            CHECKPOINT_FORMAT.to_string()
        } else {
            u.arbitrary()?
        };
        info.insert(KEY_FORMAT.to_string(), format);
        info.insert(KEY_META.to_string(), meta);
        if u.ratio(15, 16)? {
            info.insert(KEY_CHECKSUM.to_string(), format!("{sum:016x}"));
        }
    }
    let views: Vec<(String, TensorView<'_>)> = named
        .iter()
        .filter_map(|(n, d, s, b)| Some((n.clone(), TensorView::new(*d, s.clone(), b).ok()?)))
        .collect();
    let mut bytes = safetensors::tensor::serialize(views, (!info.is_empty()).then_some(info))
        .expect("serialises");
    if u.ratio(1, 4)? {
        mutate(u, &mut bytes)?;
    }
    Ok(bytes)
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        Mode::Raw(bytes) => check(bytes),
        Mode::Built(mut u) => {
            if let Ok(bytes) = build(&mut u) {
                check(&bytes);
            }
        }
    }
});
