//! `launcher eval`: the LiDAR-spec study's evaluation protocol (§3.2) on a checkpoint, without
//! libtorch: the checkpoint's `model.safetensors` is read with the `safetensors` crate and run by
//! the actors' pure-Rust policy (`Policy::from_flat`), greedy, in the training world or an unseen
//! one. With `--animate` the first attempts are also drawn into a GIF (`animate.rs`), from the
//! same run of the protocol.

use crate::animate::{AnimateRequest, AnimationSummary, Animator};
use anyhow::{anyhow, bail, Context, Result};
use navfleet_core::config::LearnerConfig;
use navfleet_core::config::RunConfig;
use navfleet_core::policy::{NetworkLayout, Policy};
use navfleet_core::sim::{evaluate_observed, Env, EnvConfig, EvalEvent, EvalOptions, EvalReport};
use safetensors::tensor::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The LiDAR-spec study's unseen static world (Fig. 10(a)), embedded so the binary works from
/// any directory.
pub(crate) const UNSEEN_STATIC_TOML: &str = include_str!("../../configs/worlds/unseen_static.toml");
/// The LiDAR-spec study's unseen dynamic world (Fig. 10(b)), embedded.
pub(crate) const UNSEEN_DYNAMIC_TOML: &str =
    include_str!("../../configs/worlds/unseen_dynamic.toml");

/// Which world to evaluate in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldChoice {
    /// The run's own env.
    Train,
    /// The LiDAR-spec study's Fig. 10(a): its `[world]` replaces the run's (LiDAR, robot,
    /// reward, episode kept).
    UnseenStatic,
    /// The LiDAR-spec study's Fig. 10(b): likewise.
    UnseenDynamic,
    /// An env fragment file deep-merged over the run's env (like `launcher train --env FILE`).
    File(PathBuf),
}

impl WorldChoice {
    /// Parses `train`, `unseen-static`, `unseen-dynamic` or a file path.
    pub fn parse(s: &str) -> Self {
        match s {
            "train" => Self::Train,
            "unseen-static" | "unseen_static" => Self::UnseenStatic,
            "unseen-dynamic" | "unseen_dynamic" => Self::UnseenDynamic,
            p => Self::File(PathBuf::from(p)),
        }
    }

    /// The label used in file names and output (`train`, `unseen-static`, ..., or the file stem).
    pub(crate) fn label(&self) -> String {
        match self {
            Self::Train => "train".into(),
            Self::UnseenStatic => "unseen-static".into(),
            Self::UnseenDynamic => "unseen-dynamic".into(),
            Self::File(p) => p
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "file".into()),
        }
    }

    /// The env to evaluate in, derived from the run's config.
    pub fn env_config(&self, run: &RunConfig) -> Result<EnvConfig> {
        let world_only = |text: &str, name: &str| -> Result<EnvConfig> {
            let frag = EnvConfig::from_toml_str(text)
                .with_context(|| format!("parsing the embedded {name} world"))?;
            let mut env = run.env.clone();
            env.world = frag.world;
            Ok(env)
        };
        let env = match self {
            Self::Train => run.env.clone(),
            Self::UnseenStatic => world_only(UNSEEN_STATIC_TOML, "unseen_static")?,
            Self::UnseenDynamic => world_only(UNSEEN_DYNAMIC_TOML, "unseen_dynamic")?,
            Self::File(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading world file {}", p.display()))?;
                RunConfig::from_layers(&[
                    ("the run's config".into(), run.to_toml(), None),
                    (p.display().to_string(), text, Some("env")),
                ])?
                .env
            }
        };
        env.validate()
            .with_context(|| format!("env of world {:?}", self.label()))?;
        Ok(env)
    }
}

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
    let text = std::fs::read_to_string(run.join("summary.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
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
/// directory's `config.toml`). The layout is built with the learner config's `build_layout` for
/// the run's env and must equal the layout stored in the checkpoint.
pub(crate) fn load_checkpoint(path: &Path, config: Option<&Path>) -> Result<LoadedCheckpoint> {
    let dir = resolve_checkpoint(path)?;
    let file = dir.join("model.safetensors");
    let bytes = std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?;
    let (_, md) = SafeTensors::read_metadata(&bytes).map_err(|e| unreadable(&file, e))?;
    let meta: Option<MetaView> = match md.metadata().as_ref().and_then(|m| m.get("navfleet.meta")) {
        Some(s) => Some(
            serde_json::from_str(s)
                .with_context(|| format!("{}: metadata navfleet.meta", file.display()))?,
        ),
        None => None,
    };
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
    let mut cfg = RunConfig::from_toml_str(&text, &cfg_path.display().to_string())?;
    if let Some(lc) = meta.as_ref().and_then(|m| m.config.clone()) {
        cfg.learner = lc;
    }
    let layout = cfg
        .learner
        .build_layout(cfg.env.obs_dim(), cfg.env.num_actions() as usize)
        .with_context(|| format!("building the network layout from {}", cfg_path.display()))?;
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
    let st = SafeTensors::deserialize(&bytes).map_err(|e| unreadable(&file, e))?;
    let flat = flat_weights(&layout, &st, &file)?;
    Ok(LoadedCheckpoint {
        dir,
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

/// The greedy action of `policy`: argmax of Q-values, or of the logits for actor-critics (the
/// shuffle key is the step index, which only matters for `per_sample` shuffling).
pub(crate) fn greedy_action(policy: &Policy, obs: &[f32], step: u64) -> Result<u32> {
    Ok(policy.greedy_action(obs, step)?)
}

/// Runs the LiDAR-spec study's protocol (§3.2) with the checkpoint's greedy policy in `env`,
/// showing every state to `observer` (see `evaluate_observed`).
pub(crate) fn run_protocol(
    policy: &Policy,
    env: &EnvConfig,
    opts: &EvalOptions,
    seed: u64,
    observer: &mut dyn FnMut(&Env, EvalEvent),
) -> Result<EvalReport> {
    if env.obs_dim() != policy.layout().obs_dim
        || env.num_actions() as usize != policy.layout().n_actions
    {
        bail!(
            "the world's observation/action sizes ({} / {}) do not fit the network ({} / {}); an eval world may change the world only, not the LiDAR or the robot's actions",
            env.obs_dim(),
            env.num_actions(),
            policy.layout().obs_dim,
            policy.layout().n_actions
        );
    }
    let mut err: Option<anyhow::Error> = None;
    let mut step = 0u64;
    let mut act = |obs: &[f32]| -> u32 {
        step += 1;
        match greedy_action(policy, obs, step) {
            Ok(a) => a,
            Err(e) => {
                err.get_or_insert(e);
                0
            }
        }
    };
    let rep =
        evaluate_observed(env, &mut act, opts, seed, observer).context("running the evaluation")?;
    if let Some(e) = err {
        return Err(e.context("policy forward pass"));
    }
    Ok(rep)
}

/// What `eval-<world>.json` holds: the run context, then the `EvalReport` fields.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalFile {
    /// Checkpoint directory evaluated (null for a policy that is not a checkpoint: the Python
    /// package's `navfleet.evaluate` with any callable).
    pub(crate) checkpoint: Option<String>,
    /// World label.
    pub(crate) world: String,
    /// Env seed of the evaluation.
    pub(crate) seed: u64,
    /// Protocol options.
    pub(crate) options: EvalOptions,
    /// Env steps the checkpoint had trained on (from its metadata), if known.
    pub(crate) env_steps: Option<u64>,
    /// The report (flattened).
    #[serde(flatten)]
    pub(crate) report: EvalReport,
}

impl EvalFile {
    /// The file of `report`, for evaluations outside `launcher eval` (the Python package), so
    /// both write the same layout.
    pub fn new(
        checkpoint: Option<String>,
        world: String,
        seed: u64,
        options: EvalOptions,
        env_steps: Option<u64>,
        report: EvalReport,
    ) -> Self {
        Self {
            checkpoint,
            world,
            seed,
            options,
            env_steps,
            report,
        }
    }

    /// The one-line summary printed by `launcher eval`.
    pub fn summary(&self) -> String {
        let r = &self.report;
        format!(
            "EVAL world={} success_rate={:.4} total_score={:.2} collisions={} timeouts={} steps_per_target={:.1} reached={} attempts={} completed={}",
            self.world,
            r.success_rate,
            r.total_score,
            r.collisions,
            r.timeouts,
            r.steps_per_target,
            r.targets_reached,
            r.attempts,
            r.completed
        )
    }
}

/// Options of [`eval_checkpoint`].
#[derive(Debug, Clone)]
pub struct EvalArgs {
    /// Checkpoint or run directory.
    pub checkpoint: PathBuf,
    /// Run config override (default: the run directory's config.toml).
    pub config: Option<PathBuf>,
    /// World.
    pub world: WorldChoice,
    /// Protocol options.
    pub options: EvalOptions,
    /// Env seed (default: derived from the run's seed).
    pub seed: Option<u64>,
    /// Output directory (default: the checkpoint directory).
    pub out: Option<PathBuf>,
    /// Also draw the path figures.
    pub plot: bool,
}

/// Loads, evaluates, writes `eval-<world>.json` (and with `plot` the path figures); returns the
/// file's content and the paths written.
pub fn eval_checkpoint(a: &EvalArgs) -> Result<(EvalFile, Vec<PathBuf>)> {
    let (file, written, _) = eval_checkpoint_animated(a, None)?;
    Ok((file, written))
}

/// The animation of an evaluation: `request`'s file, of the first `attempts` attempts.
#[derive(Debug, Clone)]
pub struct EvalAnimation {
    /// File, frame step and size.
    pub request: AnimateRequest,
    /// Attempts (targets the robot goes for: reached, collided or timed out) to animate.
    pub attempts: u32,
}

impl EvalAnimation {
    /// Checks the flags (errors name them) against the protocol options: the animated attempts
    /// may take up to `attempts` x `max_steps_per_target` steps.
    pub fn validate(&self, opts: &EvalOptions) -> Result<()> {
        if self.attempts == 0 || self.attempts > crate::animate::MAX_TARGETS {
            bail!(
                "--animate-targets {}: must be in 1..={}",
                self.attempts,
                crate::animate::MAX_TARGETS
            );
        }
        let what = format!(
            "--animate-targets {} x --max-steps-per-target {}",
            self.attempts, opts.max_steps_per_target
        );
        self.request.validate(
            self.attempts as u64 * opts.max_steps_per_target as u64,
            &what,
        )
    }
}

/// [`eval_checkpoint`], with `animation` also drawing the first attempts of the same run into a
/// GIF (its summary is returned, and its path is among the paths written).
pub fn eval_checkpoint_animated(
    a: &EvalArgs,
    animation: Option<&EvalAnimation>,
) -> Result<(EvalFile, Vec<PathBuf>, Option<AnimationSummary>)> {
    if let Some(anim) = animation {
        anim.validate(&a.options)?;
    }
    let ck = load_checkpoint(&a.checkpoint, a.config.as_deref())?;
    let env = a.world.env_config(&ck.config)?;
    let policy = Policy::from_flat(&ck.layout, &ck.flat)
        .with_context(|| format!("building the policy from {}", ck.dir.display()))?;
    let seed = a.seed.unwrap_or_else(|| {
        navfleet_core::seed::derive_seed(
            ck.config.run.seed,
            navfleet_core::seed::stream::OFFLINE_EVAL,
        )
    });
    let mut animator: Option<Animator> = None;
    let mut anim_err: Option<anyhow::Error> = None;
    let mut observe = |e: &Env, ev: EvalEvent| {
        let Some(anim) = animation else { return };
        let res = match ev {
            EvalEvent::Start => Animator::new(&anim.request, e).map(|a| animator = Some(a)),
            EvalEvent::Step { attempt, .. } if attempt < anim.attempts => {
                animator.as_mut().map_or(Ok(()), |a| a.step(e))
            }
            EvalEvent::Restart => {
                if let Some(a) = animator.as_mut() {
                    a.restart(e);
                }
                Ok(())
            }
            EvalEvent::Step { .. } => Ok(()),
        };
        if let Err(err) = res {
            anim_err.get_or_insert(err);
        }
    };
    let report = run_protocol(&policy, &env, &a.options, seed, &mut observe)?;
    if let Some(e) = anim_err {
        return Err(e.context("drawing the animation"));
    }
    let file = EvalFile {
        checkpoint: Some(ck.dir.display().to_string()),
        world: a.world.label(),
        seed,
        options: a.options.clone(),
        env_steps: ck
            .meta
            .as_ref()
            .and_then(|m| m.counters.get("env_steps"))
            .and_then(|v| v.as_u64()),
        report,
    };
    let out_dir = a.out.clone().unwrap_or_else(|| ck.dir.clone());
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let json_path = out_dir.join(format!("eval-{}.json", file.world));
    crate::rundir::write_atomic(&json_path, serde_json::to_string(&file)?.as_bytes())?;
    let mut written = vec![json_path];
    if a.plot {
        written.extend(crate::plot::eval_path_figures(&file, &env, &out_dir)?);
    }
    let summary = match animator {
        Some(anim) => {
            let s = anim.finish()?;
            written.push(s.out.clone());
            Some(s)
        }
        None => None,
    };
    Ok((file, written, summary))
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

    #[test]
    fn unseen_worlds_replace_only_the_world() {
        let mut run = RunConfig::embedded_default().unwrap();
        run.env.lidar = navfleet_core::sim::LidarConfig::paper_spec("B4").unwrap();
        let e = WorldChoice::UnseenDynamic.env_config(&run).unwrap();
        assert_eq!(e.lidar, run.env.lidar);
        assert_eq!(e.reward, run.env.reward);
        assert_ne!(e.world, run.env.world);
        assert_eq!(e.world.movers.bouncers.count, 4);
        let s = WorldChoice::UnseenStatic.env_config(&run).unwrap();
        assert_eq!(s.world.obstacles.len(), 12);
        assert_eq!(WorldChoice::parse("x/y/room.toml").label(), "room");
    }

    #[test]
    fn spinning_in_place_times_out_after_600_steps_and_restarts_at_the_origin() {
        // Default protocol options (600 steps per target): a robot turning on the spot never
        // collides and never reaches, so every attempt is a time-out of exactly 600 steps.
        let run = RunConfig::embedded_default().unwrap();
        let opts = EvalOptions {
            targets: 1,
            max_attempts: 3,
            ..EvalOptions::default()
        };
        assert_eq!(opts.max_steps_per_target, 600);
        let rep = navfleet_core::sim::evaluate(&run.env, &mut |_| 4, &opts, 9).unwrap();
        assert_eq!(
            (
                rep.attempts,
                rep.timeouts,
                rep.collisions,
                rep.targets_reached
            ),
            (3, 3, 0, 0)
        );
        assert!(!rep.completed);
        assert_eq!(rep.success_rate, 0.0);
        assert_eq!(rep.total_steps, 1800);
        assert!(rep.attempt_log.iter().all(|a| a.steps == 600));
        // The start, then per attempt 600 poses and the restart pose.
        assert_eq!(rep.trajectory.len(), 1 + 3 * 600 + 3);
        for a in &rep.attempt_log {
            let p = rep.trajectory[a.first_point];
            assert!(
                p[0].hypot(p[1]) < 1e-6,
                "attempt starts at the origin, got {p:?}"
            );
        }
    }
}
