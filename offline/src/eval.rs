//! `launcher eval`: the LiDAR-spec study's evaluation protocol (§3.2) on a checkpoint, without
//! libtorch: the checkpoint (opened by `checkpoint.rs`) is run by
//! the actors' pure-Rust policy (`Policy::from_flat`), greedy, in the training world or an unseen
//! one. With `--animate` the first attempts are also drawn into a GIF (`animate.rs`), from the
//! same run of the protocol.

use crate::animate::{AnimateRequest, AnimationSummary, Animator};
use crate::checkpoint::load_checkpoint;
use anyhow::{bail, Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::policy::Policy;
use navfleet_core::sim::{
    evaluate_observed, greedy_act, Action, Env, EnvConfig, EvalEvent, EvalOptions, EvalReport,
};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    pub fn label(&self) -> String {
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

/// The greedy action of `policy`: argmax of Q-values, or of the logits for actor-critics, or a
/// Gaussian policy's mean command (the shuffle key is the step index, which only matters for
/// `per_sample` shuffling).
pub(crate) fn greedy_action(policy: &Policy, obs: &[f32], step: u64) -> Result<Action> {
    Ok(greedy_act(policy, obs, step)?)
}

/// `None` if `policy` fits `env`'s observation and action widths (a Gaussian policy's actions
/// are the command's axes), else the sizes that differ, as "observation/action sizes (a / b) do
/// not fit the network (c / d)".
fn misfit(env: &EnvConfig, policy: &Policy) -> Option<String> {
    let l = policy.layout();
    let actions = env.policy_actions(l.is_gaussian());
    (env.obs_dim() != l.obs_dim || actions != l.n_actions).then(|| {
        format!(
            "observation/action sizes ({} / {actions}) do not fit the network ({} / {})",
            env.obs_dim(),
            l.obs_dim,
            l.n_actions
        )
    })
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
    if let Some(sizes) = misfit(env, policy) {
        bail!(
            "the world's {sizes}; an eval world may change the world only, not the LiDAR or the robot's actions"
        );
    }
    let mut err: Option<anyhow::Error> = None;
    let mut step = 0u64;
    let mut act = |obs: &[f32]| -> Action {
        step += 1;
        match greedy_action(policy, obs, step) {
            Ok(a) => a,
            Err(e) => {
                err.get_or_insert(e);
                Action::Index(0)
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
            "EVAL world={} success_rate={:.4} total_score={:.2} collisions={} mover_collisions={} timeouts={} steps_per_target={:.1} reached={} attempts={} completed={}",
            self.world,
            r.success_rate,
            r.total_score,
            r.collisions,
            r.mover_collisions,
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
    crate::write_atomic(&json_path, serde_json::to_string(&file)?.as_bytes())?;
    let mut written = vec![json_path];
    if a.plot {
        #[cfg(feature = "figures")]
        written.extend(crate::plot::eval_path_figures(&file, &env, &out_dir)?);
        #[cfg(not(feature = "figures"))]
        bail!(
            "--plot: this build of navfleet-offline has no figures (its `figures` feature is off)"
        );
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
        let rep = navfleet_core::sim::evaluate(&run.env, &mut |_| 4.into(), &opts, 9).unwrap();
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

/// Options of [`eval_scenarios`].
#[derive(Debug, Clone)]
pub struct ScenarioArgs {
    /// Checkpoint or run directory.
    pub checkpoint: PathBuf,
    /// Run config override (default: the run directory's config.toml).
    pub config: Option<PathBuf>,
    /// The scenario file (`navfleet_core::sim::scenario`).
    pub scenarios: PathBuf,
    /// Episodes per task and agent.
    pub repeats: u32,
    /// If set, a third agent, `policy_guided`: the policy driving to the waypoint this many
    /// metres along the baseline's A* path ([`navfleet_core::sim::scenario::run_guided`]).
    pub guide_lookahead: Option<f64>,
    /// Env seed (default: derived from the run's seed); repeat r of task i uses a seed derived
    /// from it, the same for every agent.
    pub seed: Option<u64>,
    /// Output directory (default: the checkpoint directory).
    pub out: Option<PathBuf>,
}

/// What `eval_scenarios` wrote: every agent's summary and the files.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioReport {
    /// The checkpoint evaluated.
    pub checkpoint: String,
    /// The scenario file.
    pub scenarios: String,
    /// Tasks in it.
    pub tasks: usize,
    /// Episodes per task and agent.
    pub repeats: u32,
    /// The root seed.
    pub seed: u64,
    /// The A* waypoint look-ahead of the `policy_guided` agent, m (absent: not run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub guide_lookahead_m: Option<f64>,
    /// The checkpoint's greedy policy, then the classical baseline (pure pursuit of the A* path),
    /// then, with a look-ahead, the policy guided along that path.
    pub summaries: Vec<navfleet_core::sim::scenario::Summary>,
}

/// Runs every task of the scenario file `repeats` times with the checkpoint's greedy policy, with
/// the baseline and, given a look-ahead, with the policy guided along the baseline's path;
/// writes `scenarios-<stem>.jsonl` (one line per episode) and `scenarios-<stem>.json` (the
/// summaries) into the output directory.
pub fn eval_scenarios(a: &ScenarioArgs) -> Result<(ScenarioReport, Vec<PathBuf>)> {
    use navfleet_core::sim::scenario::{self, Episode};
    if a.repeats == 0 || a.repeats > 10_000 {
        bail!("--repeats {}: must be 1..=10000", a.repeats);
    }
    let ck = load_checkpoint(&a.checkpoint, a.config.as_deref())?;
    let policy = Policy::from_flat(&ck.layout, &ck.flat)
        .with_context(|| format!("building the policy from {}", ck.dir.display()))?;
    let tasks = scenario::load(&a.scenarios, &ck.config.env)?;
    let seed = a.seed.unwrap_or_else(|| {
        navfleet_core::seed::derive_seed(
            ck.config.run.seed,
            navfleet_core::seed::stream::OFFLINE_EVAL,
        )
    });
    // One rule for the look-ahead, core's (it depends on each task's goal radius), checked for
    // every task before any runs.
    if let Some(m) = a.guide_lookahead {
        for t in &tasks {
            scenario::check_lookahead(m, t.task.goal_radius)
                .with_context(|| format!("--guide-lookahead, task {}", t.index))?;
        }
    }
    let mut episodes: Vec<Episode> = Vec::new();
    for t in &tasks {
        if let Some(sizes) = misfit(&t.env, &policy) {
            bail!(
                "{}: task {}: its world's {sizes}",
                a.scenarios.display(),
                t.index
            );
        }
        for r in 0..a.repeats {
            let s = navfleet_core::seed::derive_seed(seed, (t.index as u64) << 20 | u64::from(r));
            // The policy, unguided or as the local planner of the baseline's path.
            let run_policy = |guide: Option<f64>| -> Result<Episode> {
                let mut err: Option<anyhow::Error> = None;
                let mut step = 0u64;
                let mut act = |e: &Env| {
                    step += 1;
                    greedy_action(&policy, e.observation(), step).unwrap_or_else(|x| {
                        err.get_or_insert(x);
                        Action::Index(0)
                    })
                };
                let ep = match guide {
                    None => scenario::run(t, "policy", r, s, &mut act)?,
                    Some(m) => scenario::run_guided(t, "policy_guided", r, s, m, &mut act)?,
                };
                match err {
                    Some(e) => {
                        Err(e.context(format!("task {}: the policy's forward pass", t.index)))
                    }
                    None => Ok(ep),
                }
            };
            episodes.push(run_policy(None)?);
            if let Some(m) = a.guide_lookahead {
                episodes.push(run_policy(Some(m))?);
            }
            let path = t.pursuit.clone();
            episodes.push(scenario::run(t, "pure_pursuit", r, s, &mut |e| {
                scenario::pure_pursuit(e, &path).into()
            })?);
        }
    }
    let report = ScenarioReport {
        checkpoint: ck.dir.display().to_string(),
        scenarios: a.scenarios.display().to_string(),
        tasks: tasks.len(),
        repeats: a.repeats,
        seed,
        guide_lookahead_m: a.guide_lookahead,
        summaries: ["policy", "pure_pursuit"]
            .into_iter()
            .chain(a.guide_lookahead.map(|_| "policy_guided"))
            .map(|agent| scenario::summarize(agent, &episodes))
            .collect(),
    };
    let out_dir = a.out.clone().unwrap_or_else(|| ck.dir.clone());
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let stem = a
        .scenarios
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scenarios".into());
    let lines: String = episodes
        .iter()
        .map(|e| serde_json::to_string(e).map(|l| l + "\n"))
        .collect::<std::result::Result<_, _>>()?;
    let jsonl = out_dir.join(format!("scenarios-{stem}.jsonl"));
    crate::write_atomic(&jsonl, lines.as_bytes())?;
    let json = out_dir.join(format!("scenarios-{stem}.json"));
    crate::write_atomic(&json, serde_json::to_string_pretty(&report)?.as_bytes())?;
    Ok((report, vec![jsonl, json]))
}

impl ScenarioReport {
    /// One line per agent: success, collision, timeout (95% intervals), SPL, mean time.
    pub fn lines(&self) -> Vec<String> {
        let pct = |r: &navfleet_core::sim::scenario::Rate| {
            format!(
                "{:.1}% [{:.1}, {:.1}]",
                100.0 * r.rate,
                100.0 * r.low,
                100.0 * r.high
            )
        };
        self.summaries
            .iter()
            .map(|s| {
                format!(
                    "SCENARIOS agent={} episodes={} success={} collision={} timeout={} spl={:.3} mean_success_time_s={}",
                    s.agent,
                    s.episodes,
                    pct(&s.success),
                    pct(&s.collision),
                    pct(&s.timeout),
                    s.spl,
                    s.mean_success_time_s
                        .map_or("-".to_string(), |t| format!("{t:.2}"))
                )
            })
            .collect()
    }
}
