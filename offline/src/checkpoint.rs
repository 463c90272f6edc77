//! Opening a checkpoint without libtorch: resolving a checkpoint or run directory to the weights
//! it stands for (the kept checkpoint of a run that met its target, else the newest), reading
//! `model.safetensors` with the `safetensors` crate, and checking its network layout against the
//! one its run's config builds, so a mismatched file is refused naming both layouts.

use anyhow::{anyhow, bail, Context, Result};
use navfleet_core::checkpoint_format::{
    model_checksum, CHECKPOINT_FORMAT, KEY_CHECKSUM, KEY_FORMAT, KEY_META,
};
use navfleet_core::config::{LearnerConfig, RunConfig};
use navfleet_core::policy::NetworkLayout;
use safetensors::tensor::{Dtype, SafeTensors};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The subset of the learner's `navfleet.meta` JSON that evaluation needs (the learner crate
/// owns the full `CheckpointMeta`; unknown fields are ignored here).
#[derive(Debug, Clone, Deserialize)]
pub(crate) struct MetaView {
    /// Network layout the weights were trained with.
    pub(crate) layout: NetworkLayout,
    /// Its hash.
    pub(crate) layout_hash: u64,
    /// Counters (`env_steps`, `version`, ...), kept as JSON.
    #[serde(default)]
    pub(crate) counters: serde_json::Value,
    /// The resolved learner config.
    #[serde(default)]
    pub(crate) config: Option<LearnerConfig>,
}

/// A loaded checkpoint: where it is, its metadata and the flat policy weights.
#[derive(Debug, Clone)]
pub(crate) struct LoadedCheckpoint {
    /// The checkpoint directory.
    pub(crate) dir: PathBuf,
    /// Metadata, when the file has `navfleet.meta`.
    pub(crate) meta: Option<MetaView>,
    /// The run config (from `--config` or the run directory's `config.toml`), with the
    /// learner section taken from the checkpoint's metadata when it has one.
    pub(crate) config: RunConfig,
    /// The policy layout.
    pub(crate) layout: NetworkLayout,
    /// Flat weights in `layout.tensors()` order.
    pub(crate) flat: Vec<f32>,
}

/// Resolves `path` to a checkpoint directory: a directory with `model.safetensors`, or a run
/// directory whose `summary.json` names a kept checkpoint (the weights that met its target),
/// or else a run directory (or its `checkpoints/`) whose newest `ckpt-*` is taken.
pub(crate) fn resolve_checkpoint(path: &Path) -> Result<PathBuf> {
    if path.join("model.safetensors").is_file() {
        return Ok(path.to_path_buf());
    }
    if let Some(kept) = kept_checkpoint(path) {
        return Ok(kept);
    }
    for dir in [path.join("checkpoints"), path.to_path_buf()] {
        if !dir.is_dir() {
            continue;
        }
        let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("listing {}", dir.display()))?
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with("ckpt-"))
            .map(|e| e.path())
            .filter(|p| p.join("model.safetensors").is_file())
            .collect();
        v.sort();
        if let Some(p) = v.pop() {
            return Ok(p);
        }
    }
    bail!(
        "{}: not a checkpoint (no model.safetensors) and no checkpoints/ckpt-*/model.safetensors under it",
        path.display()
    )
}

/// The checkpoint a run directory's `summary.json` names as kept (`kept.checkpoint`: the
/// weights whose evaluation met the run's target), if it names one that exists. A run that
/// stopped on its target is represented by those weights, not by the newest checkpoint,
/// which the learner wrote after training on.
pub(crate) fn kept_checkpoint(run: &Path) -> Option<PathBuf> {
    let v = crate::record::summary(run).ok().flatten()?;
    let dir = run.join(v["kept"]["checkpoint"].as_str()?);
    dir.join("model.safetensors").is_file().then_some(dir)
}

/// Finds the run's `config.toml` for a checkpoint directory: in it, its parent, or its
/// grandparent (`<run>/checkpoints/ckpt-*`).
pub(crate) fn find_run_config(ckpt: &Path) -> Option<PathBuf> {
    ckpt.ancestors()
        .take(3)
        .map(|d| d.join("config.toml"))
        .find(|p| p.is_file())
}

/// Copies the tensors named by `layout.tensors()` out of `st` into one flat vector, checking
/// dtype and shape; other tensors (`target/...`, `optim/...`) are ignored.
pub(crate) fn flat_weights(
    layout: &NetworkLayout,
    st: &SafeTensors<'_>,
    file: &Path,
) -> Result<Vec<f32>> {
    let specs = layout.tensors();
    let mut flat = vec![0.0f32; specs.iter().map(|t| t.len).sum()];
    for t in &specs {
        let view = st.tensor(&t.name).map_err(|e| {
            anyhow!(
                "{}: tensor '{}' required by the network layout: {e}",
                file.display(),
                t.name
            )
        })?;
        if view.dtype() != Dtype::F32 {
            bail!(
                "{}: tensor '{}' has dtype {:?}, expected F32",
                file.display(),
                t.name,
                view.dtype()
            );
        }
        if view.shape() != t.shape.as_slice() {
            bail!(
                "{}: tensor '{}' has shape {:?}, the layout says {:?}",
                file.display(),
                t.name,
                view.shape(),
                t.shape
            );
        }
        for (dst, c) in flat[t.offset..t.offset + t.len]
            .iter_mut()
            .zip(view.data().chunks_exact(4))
        {
            *dst = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
    }
    Ok(flat)
}

/// The error for a file the `safetensors` crate cannot parse: the cause's text is part of the
/// message and not chained as well, so `{:#}` prints it once.
fn unreadable(file: &Path, e: safetensors::SafeTensorError) -> anyhow::Error {
    anyhow!("{}: not a readable safetensors file: {e}", file.display())
}

/// Loads a checkpoint (see [`resolve_checkpoint`]) and its run config (`config`, or the run
/// directory's `config.toml`), then checks the file as [`parse_model`] does.
pub(crate) fn load_checkpoint(path: &Path, config: Option<&Path>) -> Result<LoadedCheckpoint> {
    let dir = resolve_checkpoint(path)?;
    let file = dir.join("model.safetensors");
    let cfg_path = match config {
        Some(p) => p.to_path_buf(),
        None => find_run_config(&dir).with_context(|| {
            format!(
                "no config.toml in {} or the two directories above it; pass --config FILE",
                dir.display()
            )
        })?,
    };
    let text = std::fs::read_to_string(&cfg_path)
        .with_context(|| format!("reading {}", cfg_path.display()))?;
    let cfg = RunConfig::from_toml_str(&text, &cfg_path.display().to_string())?;
    let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
    let m = parse_model(&bytes, &file, cfg)?;
    Ok(LoadedCheckpoint {
        dir,
        meta: m.meta,
        config: m.config,
        layout: m.layout,
        flat: m.flat,
    })
}

/// A `model.safetensors` read and checked against a run config ([`parse_model`]).
#[derive(Debug, Clone)]
pub struct ParsedModel {
    /// Metadata, when the file is a navfleet checkpoint.
    pub(crate) meta: Option<MetaView>,
    /// The run config, with the learner section from the metadata when it has one.
    pub config: RunConfig,
    /// The policy layout that config builds.
    pub layout: NetworkLayout,
    /// Flat weights in `layout.tensors()` order.
    pub flat: Vec<f32>,
}

/// Reads the bytes of a `model.safetensors` (`file` names it in errors) for the run `cfg`.
///
/// A navfleet checkpoint (one with `navfleet.format` or `navfleet.meta` metadata) must be of
/// [`CHECKPOINT_FORMAT`], carry a checksum its contents match (a flipped bit or a torn copy is
/// refused, as the learner refuses it on resume), and a layout equal to the one the config
/// builds with the checkpoint's own learner section. A plain safetensors file without that
/// metadata is taken as weights for the config's layout, checked by name, dtype and shape.
/// Every refusal names the file and the reason; no input makes this panic (it is fuzzed).
pub fn parse_model(bytes: &[u8], file: &Path, mut cfg: RunConfig) -> Result<ParsedModel> {
    let (_, md) = SafeTensors::read_metadata(bytes).map_err(|e| unreadable(file, e))?;
    let info = md.metadata().clone().unwrap_or_default();
    let navfleet = info.contains_key(KEY_FORMAT) || info.contains_key(KEY_META);
    let meta: Option<MetaView> = if navfleet {
        let format = info
            .get(KEY_FORMAT)
            .map(String::as_str)
            .unwrap_or("missing");
        if format != CHECKPOINT_FORMAT.to_string() {
            bail!(
                "{}: checkpoint format {format:?}, this build reads {CHECKPOINT_FORMAT} (a checkpoint of another navfleet version?)",
                file.display()
            );
        }
        let json = info
            .get(KEY_META)
            .with_context(|| format!("{}: metadata key {KEY_META} missing", file.display()))?;
        Some(
            serde_json::from_str(json)
                .with_context(|| format!("{}: metadata {KEY_META}", file.display()))?,
        )
    } else {
        None
    };
    let st = SafeTensors::deserialize(bytes).map_err(|e| unreadable(file, e))?;
    if navfleet {
        let stored = info
            .get(KEY_CHECKSUM)
            .and_then(|c| u64::from_str_radix(c, 16).ok())
            .with_context(|| {
                format!(
                    "{}: metadata key {KEY_CHECKSUM} missing or not hexadecimal",
                    file.display()
                )
            })?;
        let views = st.tensors();
        let actual = model_checksum(
            &info[KEY_META],
            views.iter().map(|(n, v)| (n.as_str(), v.data())),
        );
        if actual != stored {
            bail!(
                "{}: checksum mismatch: stored {stored:#018x}, contents hash to {actual:#018x} (a damaged or partly copied file)",
                file.display()
            );
        }
    }
    if let Some(lc) = meta.as_ref().and_then(|m| m.config.clone()) {
        cfg.learner = lc;
    }
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .context("building the network layout from the run config")?;
    if let Some(m) = &meta {
        if m.layout != layout {
            bail!(
                "{}: the checkpoint's network layout (hash {:#018x}: {}) differs from the one its config builds (hash {:#018x}: {})",
                file.display(),
                m.layout_hash,
                m.layout.canonical_string(),
                layout.layout_hash(),
                layout.canonical_string()
            );
        }
    }
    let flat = flat_weights(&layout, &st, file)?;
    Ok(ParsedModel {
        meta,
        config: cfg,
        layout,
        flat,
    })
}

/// A checkpoint opened for tools outside this crate (the Python package): its directory, run
/// config, layout, flat weights and the env steps it had trained on.
#[derive(Debug, Clone)]
pub struct OpenedCheckpoint {
    /// The checkpoint directory.
    pub dir: PathBuf,
    /// The run config (learner section from the checkpoint's metadata when it has one).
    pub config: RunConfig,
    /// The policy layout.
    pub layout: NetworkLayout,
    /// Flat weights in `layout.tensors()` order.
    pub flat: Vec<f32>,
    /// Env steps the checkpoint had trained on, if its metadata says.
    pub env_steps: Option<u64>,
    /// Weight version, if its metadata says.
    pub version: Option<u64>,
}

/// Opens a checkpoint or run directory exactly as `launcher eval` does (same checks, same
/// errors).
pub fn open_checkpoint(path: &Path, config: Option<&Path>) -> Result<OpenedCheckpoint> {
    let ck = load_checkpoint(path, config)?;
    let counter = |k: &str| {
        ck.meta
            .as_ref()
            .and_then(|m| m.counters.get(k))
            .and_then(|v| v.as_u64())
    };
    Ok(OpenedCheckpoint {
        env_steps: counter("env_steps"),
        version: counter("version"),
        dir: ck.dir,
        config: ck.config,
        layout: ck.layout,
        flat: ck.flat,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use navfleet_core::policy::Activation;
    use safetensors::tensor::TensorView;

    fn layout() -> NetworkLayout {
        NetworkLayout::mlp_q(4, 5, &[8, 8], &[], Activation::Relu, false).unwrap()
    }

    #[test]
    fn a_run_directory_resolves_to_its_kept_checkpoint_when_its_summary_names_one() {
        let d = std::env::temp_dir().join(format!("nf-kept-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let ck = d.join("checkpoints");
        for name in [
            "ckpt-000000000010-000000000640",
            "target-000000000008-000000000512",
        ] {
            std::fs::create_dir_all(ck.join(name)).unwrap();
            std::fs::write(ck.join(name).join("model.safetensors"), b"x").unwrap();
        }
        let newest = ck.join("ckpt-000000000010-000000000640");
        let kept = ck.join("target-000000000008-000000000512");
        assert_eq!(
            resolve_checkpoint(&d).unwrap(),
            newest,
            "no summary: the newest"
        );
        let summary = |v: serde_json::Value| {
            std::fs::write(d.join("summary.json"), v.to_string()).unwrap();
        };
        summary(serde_json::json!({"reason": "run.max_seconds = 5 reached", "kept": null}));
        assert_eq!(
            resolve_checkpoint(&d).unwrap(),
            newest,
            "nothing kept: the newest"
        );
        summary(
            serde_json::json!({"kept": {"checkpoint": "checkpoints/target-000000000008-000000000512"}}),
        );
        assert_eq!(
            resolve_checkpoint(&d).unwrap(),
            kept,
            "the weights that met the target"
        );
        assert_eq!(
            resolve_checkpoint(&kept).unwrap(),
            kept,
            "a checkpoint directory as given"
        );
        summary(serde_json::json!({"kept": {"checkpoint": "checkpoints/target-gone"}}));
        assert_eq!(
            resolve_checkpoint(&d).unwrap(),
            newest,
            "a kept checkpoint that is gone"
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    fn st_bytes(l: &NetworkLayout, skip: Option<&str>, bad_shape: Option<&str>) -> Vec<u8> {
        let specs = l.tensors();
        let data: Vec<Vec<u8>> = specs
            .iter()
            .map(|t| {
                (0..t.len)
                    .flat_map(|i| ((t.offset + i) as f32).to_le_bytes())
                    .collect()
            })
            .collect();
        let mut views = Vec::new();
        for (t, d) in specs.iter().zip(&data) {
            if Some(t.name.as_str()) == skip {
                continue;
            }
            let shape = if Some(t.name.as_str()) == bad_shape {
                vec![t.len]
            } else {
                t.shape.clone()
            };
            views.push((
                t.name.clone(),
                TensorView::new(Dtype::F32, shape, d).unwrap(),
            ));
        }
        safetensors::tensor::serialize(views, None).unwrap()
    }

    #[test]
    fn flat_weights_follow_layout_offsets_and_name_bad_tensors() {
        let l = layout();
        let f = Path::new("m.safetensors");
        let b = st_bytes(&l, None, None);
        let flat = flat_weights(&l, &SafeTensors::deserialize(&b).unwrap(), f).unwrap();
        assert_eq!(flat.len(), l.n_params());
        assert!(flat.iter().enumerate().all(|(i, &v)| v == i as f32));
        let b = st_bytes(&l, Some("trunk.1.bias"), None);
        let e = flat_weights(&l, &SafeTensors::deserialize(&b).unwrap(), f)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("trunk.1.bias") && e.contains("m.safetensors"),
            "{e}"
        );
        let b = st_bytes(&l, None, Some("q.0.weight"));
        let e = flat_weights(&l, &SafeTensors::deserialize(&b).unwrap(), f)
            .unwrap_err()
            .to_string();
        assert!(e.contains("q.0.weight") && e.contains("shape"), "{e}");
    }

    /// A navfleet checkpoint as the learner writes one for `cfg`: the layout's tensors, the
    /// metadata, and the checksum (`edit` may change the metadata map before it is written).
    fn ckpt(
        cfg: &RunConfig,
        edit: impl Fn(&mut std::collections::HashMap<String, String>),
    ) -> Vec<u8> {
        let l = cfg
            .learner
            .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
            .unwrap();
        let data: Vec<(String, Vec<usize>, Vec<u8>)> = l
            .tensors()
            .iter()
            .map(|t| {
                let b = (0..t.len).flat_map(|i| (i as f32).to_le_bytes()).collect();
                (t.name.clone(), t.shape.clone(), b)
            })
            .collect();
        let meta = serde_json::json!({
            "format": CHECKPOINT_FORMAT,
            "layout": l,
            "layout_hash": l.layout_hash(),
            "counters": {"env_steps": 5, "version": 1},
            "config": cfg.learner,
        })
        .to_string();
        let sum = model_checksum(
            &meta,
            data.iter().map(|(n, _, b)| (n.as_str(), b.as_slice())),
        );
        let mut info = std::collections::HashMap::from([
            (KEY_FORMAT.to_string(), CHECKPOINT_FORMAT.to_string()),
            (KEY_META.to_string(), meta),
            (KEY_CHECKSUM.to_string(), format!("{sum:016x}")),
        ]);
        edit(&mut info);
        let views: Vec<(String, TensorView<'_>)> = data
            .iter()
            .map(|(n, s, b)| {
                (
                    n.clone(),
                    TensorView::new(Dtype::F32, s.clone(), b).unwrap(),
                )
            })
            .collect();
        safetensors::tensor::serialize(views, Some(info)).unwrap()
    }

    /// `launcher eval` and `Policy.load` refuse what the learner refuses on resume: a checkpoint
    /// whose contents no longer match its checksum (a flipped bit, a torn copy), one of another
    /// format, one without a checksum; each error names the file and the reason.
    #[test]
    fn a_damaged_or_foreign_checkpoint_is_refused_naming_the_file() {
        let mut cfg = RunConfig::embedded_default().unwrap();
        cfg.apply_overrides(&["learner.network.hidden=[8]".into()])
            .unwrap();
        let f = Path::new("run/model.safetensors");
        let good = ckpt(&cfg, |_| {});
        let m = parse_model(&good, f, cfg.clone()).expect("an intact checkpoint loads");
        assert_eq!(m.flat.len(), m.layout.n_params());
        let err = |b: &[u8]| format!("{:#}", parse_model(b, f, cfg.clone()).unwrap_err());
        // A flipped bit in the last weight.
        let mut flipped = good.clone();
        let n = flipped.len();
        flipped[n - 2] ^= 0x10;
        let e = err(&flipped);
        assert!(
            e.contains("checksum mismatch") && e.contains("run/model.safetensors"),
            "{e}"
        );
        let e = err(&ckpt(&cfg, |m| {
            m.insert(KEY_FORMAT.into(), "1".into());
        }));
        assert!(
            e.contains("checkpoint format \"1\"") && e.contains("reads 2"),
            "{e}"
        );
        let e = err(&ckpt(&cfg, |m| {
            m.remove(KEY_CHECKSUM);
        }));
        assert!(e.contains("navfleet.checksum missing"), "{e}");
        let e = err(&ckpt(&cfg, |m| {
            m.insert(KEY_CHECKSUM.into(), "zz".into());
        }));
        assert!(e.contains("not hexadecimal"), "{e}");
        let e = err(&good[..good.len() / 2]);
        assert!(e.contains("not a readable safetensors file"), "{e}");
    }
}
