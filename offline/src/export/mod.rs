//! `launcher export`: writes a checkpoint's policy as a standalone model file for deployment
//! (`--format onnx`, the only format for now), loaded exactly as `launcher eval` loads it
//! (`eval.rs`'s `load_checkpoint` through `open_checkpoint`: checkpoint or run directory, whose
//! kept checkpoint or else newest checkpoint is taken), without libtorch.
//!
//! - `onnx.rs`: the graph, the same math as `core/src/policy/forward.rs`;
//! - `metadata.rs`: the observation layout, actions, outputs and provenance written into the
//!   model's `metadata_props`.
//!
//! Per-sample Local Notion shuffles become a second input, `pair_order` (`metadata.rs`,
//! `pair_order_doc`, says what it means and how to draw it). Decision: a *required* input, not
//! one with a default. ONNX's only default is an initializer under the input's name, of one fixed
//! shape (`[1, pairs]`, which the graph would have to broadcast over the batch), and onnxruntime
//! treats such overridable initializers as non-constant; more to the point, a silent default would
//! hide that the network reads its pairs in a given order. The identity order is valid at
//! deployment (the network was trained on uniformly random orders), and the metadata says so and
//! gives the exact algorithm of navfleet's own orders, which tests/python/check_onnx.py follows.
//! `fixed` bakes its one permutation into the graph; `off` needs none.

pub(crate) mod metadata;
pub mod onnx;

use crate::checkpoint::open_checkpoint;
use anyhow::{bail, Context, Result};
use navfleet_core::policy::Policy;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A model file format `launcher export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// ONNX (IR 8, opset 17), for onnxruntime and the other ONNX runtimes.
    Onnx,
}

impl ExportFormat {
    /// Parses `--format`; an unknown value is an error naming it.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "onnx" => Ok(Self::Onnx),
            other => bail!("--format {other:?}: not a supported export format (supported: onnx)"),
        }
    }
}

/// Options of [`export`].
#[derive(Debug, Clone)]
pub struct ExportArgs {
    /// Checkpoint directory (with model.safetensors), or a run directory (its newest checkpoint).
    pub checkpoint: PathBuf,
    /// Run config override (default: the run directory's config.toml), as for `launcher eval`.
    pub config: Option<PathBuf>,
    /// Output format.
    pub format: ExportFormat,
    /// Output file.
    pub out: PathBuf,
}

/// What [`export`] wrote.
#[derive(Debug, Clone)]
pub struct ExportSummary {
    /// The file written.
    pub out: PathBuf,
    /// The checkpoint directory exported.
    pub checkpoint: PathBuf,
    /// Network kind (`mlp_q`, ...).
    pub kind: String,
    /// File size, bytes.
    pub bytes: usize,
    /// Number of weights.
    pub params: usize,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// Wall time of the whole export (load, build, write), seconds.
    pub seconds: f64,
}

impl ExportSummary {
    /// The one-line summary printed by `launcher export`.
    pub fn line(&self) -> String {
        format!(
            "EXPORT format=onnx out={} checkpoint={} kind={} params={} bytes={} inputs={} outputs={} ms={:.1}",
            self.out.display(),
            self.checkpoint.display(),
            self.kind,
            self.params,
            self.bytes,
            self.inputs.join(","),
            self.outputs.join(","),
            self.seconds * 1e3
        )
    }
}

/// Loads the checkpoint, builds the model and writes it atomically (a temporary file in the
/// output's directory, then a rename), so `out` is never a half-written file.
pub fn export(a: &ExportArgs) -> Result<ExportSummary> {
    let start = Instant::now();
    let ck = open_checkpoint(&a.checkpoint, a.config.as_deref())?;
    // The reference forward pass accepts these weights (finite, matching the layout), so the
    // exported graph computes what the actors compute.
    Policy::from_flat(&ck.layout, &ck.flat)
        .with_context(|| format!("building the policy from {}", ck.dir.display()))?;
    let from = metadata::Provenance {
        checkpoint: ck
            .dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default(),
        version: ck.version,
        env_steps: ck.env_steps,
        algo: metadata::serde_name(&ck.config.learner.algo),
    };
    // A Gaussian policy's log-std is the flat vector's last tensor (`policy.log_std`).
    let log_std = ck
        .layout
        .is_gaussian()
        .then(|| &ck.flat[ck.flat.len().saturating_sub(ck.layout.n_actions)..]);
    let info = onnx::ModelInfo {
        metadata: metadata::metadata_props(&ck.layout, &ck.config.env, &from, log_std),
        doc: format!(
            "navfleet policy {} exported by `launcher export` from {} (layout hash {:#018x}); \
see metadata_props navfleet.* for the observation layout, actions and outputs.",
            ck.layout.canonical_string(),
            from.checkpoint,
            ck.layout.layout_hash()
        ),
        version: from.version.and_then(|v| i64::try_from(v).ok()),
        command_box: ck.config.env.robot.model.command_box(),
    };
    let model = match a.format {
        ExportFormat::Onnx => onnx::policy_model(&ck.layout, &ck.flat, &info)
            .with_context(|| format!("building the ONNX graph of {}", ck.dir.display()))?,
    };
    let bytes = onnx::encode(&model);
    write_model(&a.out, &bytes)?;
    let graph = model.graph.unwrap_or_default();
    let names = |v: &[onnx::proto::ValueInfoProto]| {
        v.iter()
            .map(|i| i.name.clone().unwrap_or_default())
            .collect::<Vec<_>>()
    };
    Ok(ExportSummary {
        out: a.out.clone(),
        checkpoint: ck.dir.clone(),
        kind: metadata::serde_name(&ck.layout.kind),
        bytes: bytes.len(),
        params: ck.flat.len(),
        inputs: names(&graph.input),
        outputs: names(&graph.output),
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// Creates `out`'s directory if needed and writes `bytes` there atomically.
fn write_model(out: &Path, bytes: &[u8]) -> Result<()> {
    if out.is_dir() {
        bail!("--out {}: is a directory; give a file name", out.display());
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::write_atomic(out, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_onnx_is_a_format_and_the_error_names_the_value() {
        assert_eq!(ExportFormat::parse("onnx").unwrap(), ExportFormat::Onnx);
        let e = ExportFormat::parse("tflite").unwrap_err().to_string();
        assert!(e.contains("tflite") && e.contains("onnx"), "{e}");
    }
}
