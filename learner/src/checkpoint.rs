//! Checkpoints: weights and optimizer state as safetensors with counters, layout and resolved
//! config as metadata; optionally the replay buffer (bincode 2 behind a versioned, checksummed
//! header). Written atomically, last K kept.
//!
//! On disk, one directory per checkpoint: `<dir>/ckpt-<version:012>-<env_steps:015>/` with
//! `model.safetensors` and optionally `replay.bin`. The whole directory is written under a
//! temporary name, every file and the directory are fsynced, then it is renamed into place and
//! the parent is fsynced: a crash leaves either the old set or the new one, never a torn file.
//!
//! `model.safetensors` holds the online network under PyTorch `nn.Linear`-style names
//! (`trunk.0.weight`, ...) plus `target/<name>` (DQN target network) and `optim/adam_m`,
//! `optim/adam_v` (flat Adam moments). From Python:
//! `from safetensors.torch import load_file; w = {k: v for k, v in load_file(p).items() if "/" not in k}`
//! gives the policy weights; `safetensors.safe_open(p, "pt").metadata()["navfleet.meta"]` is the
//! JSON of [`CheckpointMeta`].

use std::collections::HashMap;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use navfleet_core::config::LearnerConfig;
use navfleet_core::policy::NetworkLayout;
use navfleet_core::seed::fnv1a64;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::algo::TrainingProgress;
use crate::replay::ReplayBuffer;

pub use navfleet_core::checkpoint_format::CHECKPOINT_FORMAT;
use navfleet_core::checkpoint_format::{model_checksum, KEY_CHECKSUM, KEY_FORMAT, KEY_META};
/// Replay file magic.
pub const REPLAY_MAGIC: [u8; 8] = *b"NFREPLAY";
/// Replay file format version.
pub const REPLAY_FORMAT: u32 = 1;

/// Checkpoint failures; every message names the file.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// File-system error.
    #[error("checkpoint I/O on {path}")]
    Io {
        /// File or directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a safetensors file, or a truncated one.
    #[error("{path}: not a readable safetensors file (truncated or foreign?): {reason}")]
    Safetensors {
        /// File.
        path: PathBuf,
        /// Parser message.
        reason: String,
    },
    /// A safetensors file that is not a navfleet checkpoint.
    #[error("{path}: not a navfleet checkpoint: {reason}")]
    Foreign {
        /// File.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// Written by an incompatible version.
    #[error("{path}: checkpoint format {found}, this build reads {expected}")]
    Format {
        /// File.
        path: PathBuf,
        /// Found.
        found: String,
        /// Supported.
        expected: u32,
    },
    /// Does not fit the configured network.
    #[error("{path}: checkpoint is for a different network: {reason}")]
    Mismatch {
        /// File.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
    /// Corrupted or truncated replay file.
    #[error("{path}: replay buffer file is corrupted or truncated: {reason}")]
    Replay {
        /// File.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// No checkpoint in a directory.
    #[error("{path}: no checkpoint found")]
    NotFound {
        /// Directory searched.
        path: PathBuf,
    },
    /// The stored checksum does not match the file's contents (a flipped bit, a torn copy).
    #[error("{path}: checksum mismatch: stored {stored:#018x}, contents hash to {actual:#018x}")]
    Checksum {
        /// File.
        path: PathBuf,
        /// Checksum in the metadata.
        stored: u64,
        /// Checksum of what was read.
        actual: u64,
    },
}

/// Removes what an interrupted [`write_checkpoint`] left under `dir` (`.tmp-*` directories of
/// a checkpoint being written, `.old-*` of one being replaced); returns what it removed. Only
/// one learner writes a run's checkpoints at a time (the launcher holds the run directory), so
/// anything of that kind is stale when a learner starts.
pub fn remove_stale_temps(dir: &Path) -> Result<Vec<PathBuf>, CheckpointError> {
    let mut removed = Vec::new();
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(removed),
        Err(e) => return Err(io(dir)(e)),
    };
    for e in entries {
        let e = e.map_err(io(dir))?;
        let name = e.file_name().to_string_lossy().to_string();
        let temp = [".tmp-", ".old-"].iter().any(|t| {
            name.strip_prefix(t)
                .is_some_and(|n| n.starts_with("ckpt-") || n.starts_with(KEPT_PREFIX))
        });
        if temp {
            let p = e.path();
            fs::remove_dir_all(&p).map_err(io(&p))?;
            removed.push(p);
        }
    }
    Ok(removed)
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// JSON metadata stored under `navfleet.meta`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// [`CHECKPOINT_FORMAT`].
    pub format: u32,
    /// Network layout.
    pub layout: NetworkLayout,
    /// Its hash (checked on load).
    pub layout_hash: u64,
    /// Progress counters (named `counters` in the file).
    #[serde(rename = "counters")]
    pub progress: TrainingProgress,
    /// The resolved learner config of the run.
    pub config: LearnerConfig,
}

/// Everything a checkpoint holds, in memory.
#[derive(Debug, Clone)]
pub struct CheckpointData {
    /// Metadata.
    pub meta: CheckpointMeta,
    /// Named f32 tensors: `(name, shape, values)`.
    pub tensors: Vec<(String, Vec<usize>, Vec<f32>)>,
    /// Replay buffer, if saved.
    pub replay: Option<ReplayBuffer>,
}

impl CheckpointData {
    /// Looks up a tensor's values.
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        self.tensors
            .iter()
            .find(|t| t.0 == name)
            .map(|t| t.2.as_slice())
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct ReplayHeader {
    magic: [u8; 8],
    format: u32,
    body_len: u64,
    body_fnv1a64: u64,
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let mut f = File::create(path).map_err(io(path))?;
    f.write_all(bytes).map_err(io(path))?;
    f.sync_all().map_err(io(path))
}

fn sync_dir(path: &Path) -> Result<(), CheckpointError> {
    File::open(path)
        .and_then(|d| d.sync_all())
        .map_err(io(path))
}

/// Serialises the replay file (header + bincode body).
pub fn encode_replay(r: &ReplayBuffer) -> Vec<u8> {
    let cfg = bincode::config::standard();
    // Encoding plain Vecs of numbers cannot fail; an empty body would fail the checksum on load.
    let body = bincode::serde::encode_to_vec(r, cfg).unwrap_or_default();
    let header = ReplayHeader {
        magic: REPLAY_MAGIC,
        format: REPLAY_FORMAT,
        body_len: body.len() as u64,
        body_fnv1a64: fnv1a64(&body),
    };
    let mut out = bincode::serde::encode_to_vec(&header, cfg).unwrap_or_default();
    out.extend_from_slice(&body);
    out
}

/// Parses a replay file, checking magic, version, length and checksum before decoding.
pub fn decode_replay(path: &Path, bytes: &[u8]) -> Result<ReplayBuffer, CheckpointError> {
    let bad = |reason: String| CheckpointError::Replay {
        path: path.to_path_buf(),
        reason,
    };
    let cfg = bincode::config::standard().with_limit::<4096>();
    let (h, used): (ReplayHeader, usize) =
        bincode::serde::decode_from_slice(bytes, cfg).map_err(|e| bad(format!("header: {e}")))?;
    if h.magic != REPLAY_MAGIC {
        return Err(bad(format!(
            "magic {:?} is not {:?}",
            h.magic, REPLAY_MAGIC
        )));
    }
    if h.format != REPLAY_FORMAT {
        return Err(bad(format!(
            "format {} (this build reads {REPLAY_FORMAT})",
            h.format
        )));
    }
    let body = &bytes[used..];
    if body.len() as u64 != h.body_len {
        return Err(bad(format!(
            "body has {} bytes, header says {}",
            body.len(),
            h.body_len
        )));
    }
    let sum = fnv1a64(body);
    if sum != h.body_fnv1a64 {
        return Err(bad(format!(
            "checksum {sum:#018x} != {:#018x}",
            h.body_fnv1a64
        )));
    }
    let cfg = bincode::config::standard().with_limit::<{ 1 << 34 }>();
    let (r, _): (ReplayBuffer, usize) =
        bincode::serde::decode_from_slice(body, cfg).map_err(|e| bad(format!("body: {e}")))?;
    r.check().map_err(bad)?;
    Ok(r)
}

/// Writes `data` as a new checkpoint under `dir` and deletes all but the newest `keep_last`.
pub fn write_checkpoint(
    dir: &Path,
    data: &CheckpointData,
    keep_last: usize,
) -> Result<PathBuf, CheckpointError> {
    let c = &data.meta.progress;
    let final_path = write_checkpoint_named(
        dir,
        &format!("ckpt-{:012}-{:015}", c.version, c.env_steps),
        data,
    )?;
    let all = list_checkpoints(dir)?;
    if all.len() > keep_last {
        for old in &all[..all.len() - keep_last] {
            fs::remove_dir_all(old).map_err(io(old))?;
        }
    }
    Ok(final_path)
}

/// Name prefix of a run's kept checkpoint: the weights whose evaluation met the run's target
/// (`target-<version>-<env steps>`, next to the `ckpt-*` ones). Resume never takes it (it
/// holds the policy only, no target network, optimizer or replay) and `keep_last` never
/// deletes it; `launcher eval`, `launcher export` and Python's `Policy.load` take it for a run
/// whose summary names it.
pub const KEPT_PREFIX: &str = "target-";

/// Writes `data` (a policy: the online network's tensors) as the run's kept checkpoint under
/// `dir`, atomically, and removes any older kept checkpoint there. Returns its path.
pub fn write_kept_checkpoint(
    dir: &Path,
    data: &CheckpointData,
) -> Result<PathBuf, CheckpointError> {
    let c = &data.meta.progress;
    let name = format!("{KEPT_PREFIX}{:012}-{:015}", c.version, c.env_steps);
    let path = write_checkpoint_named(dir, &name, data)?;
    for e in fs::read_dir(dir).map_err(io(dir))?.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with(KEPT_PREFIX) && n != name && e.path().is_dir() {
            fs::remove_dir_all(e.path()).map_err(io(&e.path()))?;
        }
    }
    Ok(path)
}

/// Writes `data` as the checkpoint directory `dir/name`: into a temporary directory, synced,
/// then renamed into place, so a reader sees the old directory or the complete new one.
fn write_checkpoint_named(
    dir: &Path,
    name: &str,
    data: &CheckpointData,
) -> Result<PathBuf, CheckpointError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let final_path = dir.join(name);
    let tmp = dir.join(format!(".tmp-{name}-{}", std::process::id()));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    fs::create_dir_all(&tmp).map_err(io(&tmp))?;

    let bytes: Vec<Vec<u8>> = data.tensors.iter().map(|t| f32_bytes(&t.2)).collect();
    let mut views = Vec::with_capacity(data.tensors.len());
    for ((n, shape, _), b) in data.tensors.iter().zip(&bytes) {
        let v = TensorView::new(Dtype::F32, shape.clone(), b).map_err(|e| {
            CheckpointError::Safetensors {
                path: tmp.clone(),
                reason: format!("tensor {n}: {e}"),
            }
        })?;
        views.push((n.clone(), v));
    }
    let meta_json = serde_json::to_string(&data.meta).map_err(|e| CheckpointError::Foreign {
        path: tmp.clone(),
        reason: format!("metadata does not serialise: {e}"),
    })?;
    let checksum = model_checksum(
        &meta_json,
        data.tensors
            .iter()
            .zip(&bytes)
            .map(|((n, _, _), b)| (n.as_str(), b.as_slice())),
    );
    let mut info = HashMap::new();
    info.insert(KEY_FORMAT.to_string(), CHECKPOINT_FORMAT.to_string());
    info.insert(KEY_CHECKSUM.to_string(), format!("{checksum:016x}"));
    info.insert(KEY_META.to_string(), meta_json);
    let model = safetensors::tensor::serialize(views, Some(info)).map_err(|e| {
        CheckpointError::Safetensors {
            path: tmp.clone(),
            reason: e.to_string(),
        }
    })?;
    write_synced(&tmp.join("model.safetensors"), &model)?;
    if let Some(r) = &data.replay {
        write_synced(&tmp.join("replay.bin"), &encode_replay(r))?;
    }
    sync_dir(&tmp)?;
    // A checkpoint of the same version and env steps (no progress since the last one) is
    // moved aside, not deleted, before the new one takes its name: a kill at any point leaves
    // a complete checkpoint under the final name or under `.old-*` next to it.
    let old = dir.join(format!(".old-{name}-{}", std::process::id()));
    let replacing = final_path.exists();
    if replacing {
        fs::rename(&final_path, &old).map_err(io(&final_path))?;
    }
    fs::rename(&tmp, &final_path).map_err(io(&final_path))?;
    sync_dir(dir)?;
    if replacing {
        fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    Ok(final_path)
}

/// Checkpoint directories under `dir`, oldest first (names sort by version, then env steps).
pub fn list_checkpoints(dir: &Path) -> Result<Vec<PathBuf>, CheckpointError> {
    let mut v = Vec::new();
    for e in fs::read_dir(dir).map_err(io(dir))? {
        let e = e.map_err(io(dir))?;
        if e.file_name().to_string_lossy().starts_with("ckpt-") && e.path().is_dir() {
            v.push(e.path());
        }
    }
    v.sort();
    Ok(v)
}

/// The newest checkpoint under `dir`.
pub fn latest_checkpoint(dir: &Path) -> Result<PathBuf, CheckpointError> {
    list_checkpoints(dir)?
        .pop()
        .ok_or_else(|| CheckpointError::NotFound {
            path: dir.to_path_buf(),
        })
}

/// Reads a checkpoint directory (as written by [`write_checkpoint`]).
pub fn read_checkpoint(path: &Path) -> Result<CheckpointData, CheckpointError> {
    let model_path = path.join("model.safetensors");
    let bytes = fs::read(&model_path).map_err(io(&model_path))?;
    let st_err = |e: safetensors::SafeTensorError| CheckpointError::Safetensors {
        path: model_path.clone(),
        reason: e.to_string(),
    };
    let (_, md) = SafeTensors::read_metadata(&bytes).map_err(st_err)?;
    let info = md.metadata().clone().unwrap_or_default();
    let format = info
        .get(KEY_FORMAT)
        .ok_or_else(|| CheckpointError::Foreign {
            path: model_path.clone(),
            reason: "metadata key 'navfleet.format' missing".into(),
        })?;
    if format != &CHECKPOINT_FORMAT.to_string() {
        return Err(CheckpointError::Format {
            path: model_path.clone(),
            found: format.clone(),
            expected: CHECKPOINT_FORMAT,
        });
    }
    let meta: CheckpointMeta = info
        .get(KEY_META)
        .ok_or_else(|| CheckpointError::Foreign {
            path: model_path.clone(),
            reason: "metadata key 'navfleet.meta' missing".into(),
        })
        .and_then(|s| {
            serde_json::from_str(s).map_err(|e| CheckpointError::Foreign {
                path: model_path.clone(),
                reason: format!("navfleet.meta: {e}"),
            })
        })?;
    meta.layout
        .validate()
        .map_err(|e| CheckpointError::Mismatch {
            path: model_path.clone(),
            reason: e.to_string(),
        })?;
    if meta.layout.layout_hash() != meta.layout_hash {
        return Err(CheckpointError::Mismatch {
            path: model_path.clone(),
            reason: format!(
                "stored layout hash {:#018x} does not match its layout ({:#018x})",
                meta.layout_hash,
                meta.layout.layout_hash()
            ),
        });
    }
    let st = SafeTensors::deserialize(&bytes).map_err(st_err)?;
    let stored = info
        .get(KEY_CHECKSUM)
        .and_then(|c| u64::from_str_radix(c, 16).ok())
        .ok_or_else(|| CheckpointError::Foreign {
            path: model_path.clone(),
            reason: "metadata key 'navfleet.checksum' missing or not hexadecimal".into(),
        })?;
    let views = st.tensors();
    let actual = model_checksum(
        &info[KEY_META],
        views.iter().map(|(n, v)| (n.as_str(), v.data())),
    );
    if actual != stored {
        return Err(CheckpointError::Checksum {
            path: model_path.clone(),
            stored,
            actual,
        });
    }
    let mut tensors = Vec::new();
    for (name, view) in views {
        if view.dtype() != Dtype::F32 {
            return Err(CheckpointError::Foreign {
                path: model_path.clone(),
                reason: format!("tensor {name} has dtype {:?}, expected F32", view.dtype()),
            });
        }
        let vals: Vec<f32> = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        tensors.push((name, view.shape().to_vec(), vals));
    }
    let replay_path = path.join("replay.bin");
    let replay = if replay_path.exists() {
        let b = fs::read(&replay_path).map_err(io(&replay_path))?;
        Some(decode_replay(&replay_path, &b)?)
    } else {
        None
    };
    Ok(CheckpointData {
        meta,
        tensors,
        replay,
    })
}
