//! The whole configuration of a training run (the run, env, actor, learner, eval and supervise
//! sections; the run-level ones are `sections.rs`'s), its `--set key=value` overrides,
//! validation that names the offending key, and the config hash that every process of the run
//! checks when it joins.
//!
//! The launcher resolves and validates it once, writes the resolved TOML into the run directory,
//! and passes that file's path to every child; children never re-derive defaults on their own.

use crate::config::invalid::{
    count, ensure, fits_memory, mem_available, millis, seconds_or_off, InvalidValue,
};
use crate::config::sections::{
    ActorConfig, EvalConfig, RunSection, SuperviseConfig, MAX_ACTORS, MAX_ACTOR_RESTARTS,
    MAX_EVAL_COUNT, MAX_LEARNER_RESTARTS, MAX_NUM_ENVS,
};
use crate::config::{layer, LearnerConfig};
use crate::sim::EnvConfig;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The default run (`launcher --actors 2`): the LiDAR-spec study's static training room, spec A1,
/// DQN with Table 3's settings. Kept as a file so users can copy it; embedded so nothing else is
/// needed.
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../configs/default.toml");

/// A run configuration error; the message names the key and the reason.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RunConfigError {
    /// The TOML did not parse or did not match the schema (unknown key, wrong type).
    #[error("{origin}: {message}")]
    Parse {
        /// File name or "--set key=value".
        origin: String,
        /// The parser's message (it names the key).
        message: String,
    },
    /// A `--set` override is malformed or names an unknown key.
    #[error("--set {assignment:?}: {reason}")]
    Override {
        /// The override as given.
        assignment: String,
        /// Why it was rejected.
        reason: String,
    },
    /// A value is out of range (`actor.num_envs = 0: must be in 1..=4096`).
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// The env section is invalid.
    // Not `#[from]`: that would also make the SimError the source, and `{:#}` printed the
    // message twice ("env: X: X").
    #[error("env: {0}")]
    Env(crate::sim::SimError),
    /// The learner section is invalid.
    #[error(transparent)]
    Learner(#[from] crate::config::ConfigError),
    /// A config file could not be read.
    #[error("reading config {}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl From<crate::sim::SimError> for RunConfigError {
    fn from(e: crate::sim::SimError) -> Self {
        Self::Env(e)
    }
}

/// A whole run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Run-level settings.
    pub run: RunSection,
    /// The world, robot, LiDAR, reward and episode settings.
    pub env: EnvConfig,
    /// Actor process settings.
    pub actor: ActorConfig,
    /// Learner hyperparameters.
    pub learner: LearnerConfig,
    /// Periodic evaluation.
    pub eval: EvalConfig,
    /// Supervision of the run's processes by the launcher.
    pub supervise: SuperviseConfig,
}

impl RunConfig {
    /// Loads and validates a resolved run config file (what every child process reads).
    pub fn load(path: &std::path::Path) -> Result<Self, RunConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| RunConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let cfg = Self::from_toml_str(&text, &path.display().to_string())?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The embedded default run ([`DEFAULT_CONFIG_TOML`] over the defaults).
    pub fn embedded_default() -> Result<Self, RunConfigError> {
        Self::from_layers(&[(
            "embedded default config".into(),
            DEFAULT_CONFIG_TOML.into(),
            None,
        )])
    }

    /// Parses a TOML document (`origin` names it in errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, RunConfigError> {
        toml::from_str(text).map_err(|e| RunConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })
    }

    /// Builds a run configuration from layers over [`RunConfig::default`]: each `(origin, text,
    /// section)` is a TOML document deep-merged in order, into the root (`section = None`) or
    /// under one section (`Some("env")` for world/LiDAR fragments such as
    /// `configs/lidar/A3.toml`). Unknown keys are rejected after merging, naming the key.
    pub fn from_layers(layers: &[(String, String, Option<&str>)]) -> Result<Self, RunConfigError> {
        let mut root =
            toml::Table::try_from(RunConfig::default()).map_err(|e| RunConfigError::Parse {
                origin: "defaults".into(),
                message: e.to_string(),
            })?;
        for (origin, text, section) in layers {
            let mut over: toml::Table =
                toml::from_str(text).map_err(|e| RunConfigError::Parse {
                    origin: origin.clone(),
                    message: e.to_string(),
                })?;
            // A layer read from a file names its map relative to that file.
            let file = std::path::Path::new(origin.as_str());
            let dir = file.is_file().then(|| file.parent()).flatten();
            let env = match section {
                Some(_) => Some(&mut over),
                None => over.get_mut("env").and_then(toml::Value::as_table_mut),
            };
            if let Some(toml::Value::Table(w)) = env.and_then(|e| e.get_mut("world")) {
                crate::sim::config::world::prepare_world_layer(w, dir);
            }
            let target = match section {
                None => &mut root,
                Some(s) => root
                    .get_mut(*s)
                    .and_then(toml::Value::as_table_mut)
                    .ok_or_else(|| RunConfigError::Parse {
                        origin: origin.clone(),
                        message: format!("no section {s:?}"),
                    })?,
            };
            layer(target, over);
            // Parse after every layer so an error names the file that introduced it.
            let text = toml::to_string(&root).map_err(|e| RunConfigError::Parse {
                origin: origin.clone(),
                message: e.to_string(),
            })?;
            toml::from_str::<RunConfig>(&text).map_err(|e: toml::de::Error| {
                // The merged document's line numbers mean nothing to the user: name the key.
                let at = e
                    .span()
                    .and_then(|s| key_at(&text, s.start))
                    .map(|k| format!("{k}: "))
                    .unwrap_or_default();
                RunConfigError::Parse {
                    origin: origin.clone(),
                    message: format!("{at}{}", first_line(e.message())),
                }
            })?;
        }
        let text = toml::to_string(&root).map_err(|e| RunConfigError::Parse {
            origin: "merged config".into(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, "merged config")
    }

    /// Serializes to TOML (the resolved form written into a run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# serialization failed: {e}\n"))
    }

    /// Applies `key=value` overrides in order. The value is a TOML literal (`0.5`, `true`,
    /// `[64, 64]`, `"text"`); a bare word is taken as a string. Unknown keys are rejected.
    pub fn apply_overrides(&mut self, assignments: &[String]) -> Result<(), RunConfigError> {
        for a in assignments {
            self.apply_override(a)?;
        }
        Ok(())
    }

    fn apply_override(&mut self, assignment: &str) -> Result<(), RunConfigError> {
        let bad = |reason: String| RunConfigError::Override {
            assignment: assignment.to_string(),
            reason,
        };
        let (key, raw) = assignment
            .split_once('=')
            .ok_or_else(|| bad("expected key=value".into()))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
            return Err(bad(format!("invalid key {key:?}")));
        }
        let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {}", raw.trim()))
        {
            Ok(mut t) => t
                .remove("v")
                .unwrap_or(toml::Value::String(raw.to_string())),
            Err(_) => toml::Value::String(raw.trim().to_string()),
        };
        let mut root = toml::Value::try_from(&*self).map_err(|e| bad(e.to_string()))?;
        let parts: Vec<&str> = key.split('.').collect();
        let mut node = &mut root;
        for (i, part) in parts.iter().enumerate() {
            let table = node
                .as_table_mut()
                .ok_or_else(|| bad(format!("{} is not a table", parts[..i].join("."))))?;
            if i + 1 == parts.len() {
                table.insert(part.to_string(), value.clone());
                break;
            }
            // Optional sub-tables that are absent in the serialized form are created.
            node = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        }
        let text = toml::to_string(&root).map_err(|e| bad(e.to_string()))?;
        // The error of the re-serialized document would quote a line of a document the user never
        // saw; name the user's key and value and keep only the parser's message.
        *self = toml::from_str(&text).map_err(|e: toml::de::Error| {
            let inner = e
                .span()
                .and_then(|s| key_at(&text, s.start))
                .filter(|k| k != key)
                .map(|k| format!(" (at {k})"))
                .unwrap_or_default();
            bad(format!(
                "{key} = {}: unknown key or wrong type{inner}: {}",
                raw.trim(),
                first_line(e.message())
            ))
        })?;
        Ok(())
    }

    /// Builds one env of the run (its world, robot, movers and first target) with the run's
    /// seed. Validation checks every value on its own; whether the world leaves room for the
    /// robot and a target at the configured clearances only placing them can tell, and a run
    /// whose actors cannot build their worlds would otherwise restart them until its restart
    /// budget runs out. `launcher` runs this before it starts any process.
    pub fn check_world(&self) -> Result<(), RunConfigError> {
        crate::sim::Env::new(&self.env, self.run.seed)
            .map(|_| ())
            .map_err(RunConfigError::Env)
    }

    /// Checks every section; the first problem is reported with its key. The run's memory
    /// needs are checked against this machine's `MemAvailable`.
    pub fn validate(&self) -> Result<(), RunConfigError> {
        self.validate_with_memory(mem_available())
    }

    /// [`RunConfig::validate`] with the memory check against `available` bytes (`None`: not
    /// checked), so a result can be independent of the machine (the configuration reference).
    pub fn validate_with_memory(&self, available: Option<u64>) -> Result<(), RunConfigError> {
        let r = &self.run;
        let name_ok = (1..=24).contains(&r.name.len())
            && r.name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        ensure(
            name_ok,
            "run.name",
            format!("{:?}", r.name),
            "1..=24 characters of A-Z, a-z, 0-9, '-', '_'",
        )?;
        seconds_or_off("run.max_seconds", r.max_seconds)?;
        ensure(
            (0.0..=1.0).contains(&r.target_success),
            "run.target_success",
            r.target_success,
            "must be in [0, 1]",
        )?;
        non_negative_finite("run.target_episode_len", r.target_episode_len)?;
        ensure(
            (1..=MAX_ACTORS).contains(&r.max_actors),
            "run.max_actors",
            r.max_actors,
            format!("must be in 1..={MAX_ACTORS} (the entries of one receipt record)"),
        )?;
        let a = &self.actor;
        count("actor.num_envs", a.num_envs as u64, 1, MAX_NUM_ENVS as u64)?;
        ensure(
            (1..=navfleet_protocol_max_batch()).contains(&a.batch_len),
            "actor.batch_len",
            a.batch_len,
            "must be in 1..=64",
        )?;
        millis("actor.send_timeout_ms", a.send_timeout_ms, 0)?;
        millis("actor.counters_interval_ms", a.counters_interval_ms, 1)?;
        millis("actor.join_timeout_ms", a.join_timeout_ms, 1)?;
        let e = &self.eval;
        seconds_or_off("eval.interval_s", e.interval_s)?;
        let max = MAX_EVAL_COUNT.into();
        count("eval.targets", e.targets.into(), 1, max)?;
        count(
            "eval.max_steps_per_target",
            e.max_steps_per_target.into(),
            1,
            max,
        )?;
        count("eval.max_attempts", e.max_attempts.into(), 1, max)?;
        count("eval.greedy_episodes", e.greedy_episodes.into(), 0, max)?;
        let sv = &self.supervise;
        if sv.heartbeat_timeout_s != 0.0 {
            ensure(
                sv.heartbeat_timeout_s >= 1.0,
                "supervise.heartbeat_timeout_s",
                sv.heartbeat_timeout_s,
                "must be 0 (off) or at least 1 s",
            )?;
        }
        seconds_or_off("supervise.heartbeat_timeout_s", sv.heartbeat_timeout_s)?;
        // An actor publishes its counters between world steps and after each send attempt, so
        // a silence of one counters interval plus one send timeout is normal.
        let quiet_ms = self.actor.counters_interval_ms + self.actor.send_timeout_ms;
        ensure(
            sv.heartbeat_timeout_s == 0.0 || sv.heartbeat_timeout_s * 1000.0 >= 2.0 * quiet_ms as f64,
            "supervise.heartbeat_timeout_s",
            sv.heartbeat_timeout_s,
            format!(
                "must be 0 (off) or at least twice actor.counters_interval_ms + actor.send_timeout_ms ({quiet_ms} ms)"
            ),
        )?;
        ensure(
            sv.startup_timeout_s >= 1.0,
            "supervise.startup_timeout_s",
            sv.startup_timeout_s,
            "must be at least 1 s",
        )?;
        seconds_or_off("supervise.startup_timeout_s", sv.startup_timeout_s)?;
        count(
            "supervise.learner_restarts",
            sv.learner_restarts.into(),
            0,
            MAX_LEARNER_RESTARTS,
        )?;
        count(
            "supervise.actor_restarts",
            sv.actor_restarts.into(),
            0,
            MAX_ACTOR_RESTARTS,
        )?;
        count(
            "supervise.failures_in_a_row",
            sv.failures_in_a_row.into(),
            1,
            1000,
        )?;
        if self.learner.lock_step() {
            let key = match self.learner.algo {
                crate::config::Algo::Ppo => "learner.ppo.lock_step",
                _ => "learner.a2c.lock_step",
            };
            ensure(
                self.learner.publish_every_updates == 1,
                "learner.publish_every_updates",
                self.learner.publish_every_updates,
                format!("must be 1 with {key} = true (actors wait for every update's weights)"),
            )?;
            ensure(
                self.actor.pace,
                "actor.pace",
                self.actor.pace,
                format!(
                    "must be true with {key} = true (lock-step is carried by the pacing signal)"
                ),
            )?;
        }
        let motion = self.env.observation.extra_len(self.env.lidar.obs_len());
        if motion > 0
            && self.learner.network.encoder == crate::config::Encoder::LocalNotion
            && self.learner.algo.is_actor_critic()
        {
            // The Local Notion encoder takes everything but its last goal_dim inputs as LiDAR
            // pairs, so a motion part must be counted there, or it would be read as points.
            let extra = 2 + motion;
            let ln = &self.learner.network.local_notion;
            ensure(
                ln.goal_dim == extra && ln.lidar_offset == 0,
                "learner.network.local_notion.goal_dim",
                ln.goal_dim,
                format!(
                    "must be {extra} for this observation (the goal's 2 values and the {} of \
                     env.observation's motion part after the LiDAR points), with lidar_offset 0",
                    extra - 2
                ),
            )?;
        }
        if self.learner.continuous() {
            ensure(
                self.env.robot.model.command_box().is_some(),
                "learner.ppo.actions",
                "\"continuous\"",
                "needs a robot with continuous commands: env.robot.model.kind = \"diff_drive\"",
            )?;
        }
        self.env.validate()?;
        let layout = self
            .learner
            .build_layout(self.env.obs_dim(), self.env.num_actions() as usize)?;
        self.check_memory(layout.n_params(), available)?;
        Ok(())
    }

    /// Checks that the learner's big allocations fit in `available` bytes (the machine's
    /// `MemAvailable`; `None` = unknown, not checked): the DQN replay buffer, `capacity * (8 *
    /// obs_dim + 20)` bytes (see the learner's `replay` module), and the network,
    /// `n_params * 4` bytes times [`NETWORK_COPIES`]. The error names the key that asks for the
    /// memory, the bytes needed and the bytes available.
    pub fn check_memory(
        &self,
        n_params: usize,
        available: Option<u64>,
    ) -> Result<(), InvalidValue> {
        let net = self.learner.network.hidden.clone();
        let net_bytes = n_params as u128 * 4 * NETWORK_COPIES;
        let net_value = format!("{net:?}");
        fits_memory(
            "learner.network.hidden",
            &net_value,
            net_bytes,
            available,
            &format!("the network ({n_params} parameters x 4 bytes x {NETWORK_COPIES} copies)"),
        )?;
        if self.learner.algo == crate::config::Algo::Dqn {
            let cap = self.learner.dqn.replay_capacity;
            let per = 8 * self.env.obs_dim() as u128 + 20;
            fits_memory(
                "learner.dqn.replay_capacity",
                cap,
                cap as u128 * per + net_bytes,
                available,
                &format!(
                    "the replay buffer ({cap} x {per} bytes at obs_dim {}) plus the network \
                     ({net_bytes} bytes)",
                    self.env.obs_dim()
                ),
            )?;
        }
        Ok(())
    }

    /// Hash of the resolved configuration (FNV-1a over its canonical TOML). Every process of a
    /// run computes it from the same file and compares it at join time.
    pub fn config_hash(&self) -> u64 {
        crate::seed::fnv1a64(self.to_toml().as_bytes())
    }
}

/// Transitions per message at most: `navfleet_protocol::MAX_BATCH`, repeated here because
/// `navfleet-core` does not depend on the protocol crate (the actor crate's tests pin the two
/// together).
pub const fn navfleet_protocol_max_batch() -> usize {
    64
}

/// Copies of the flat parameter vector the learner holds at once: the online network, its
/// gradients, Adam's two moments, the DQN target network (or A2C's rollout copy) and the published
/// weights.
pub const NETWORK_COPIES: u128 = 6;

/// A finite number >= 0, worded as the run sections have always worded it ("must be >= 0").
fn non_negative_finite(key: &str, v: f64) -> Result<(), InvalidValue> {
    ensure(v >= 0.0 && v.is_finite(), key, v, "must be >= 0")
}

/// The dotted key of the line holding byte `offset` of a TOML document as `toml::to_string`
/// writes it (`[a.b]` / `[[a.b]]` headers, then `key = value` lines), e.g. `learner.dqn.lr`.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let before = text.get(..offset.min(text.len()))?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let header = before[..line_start].lines().rev().find_map(|l| {
        let l = l.trim();
        l.starts_with('[')
            .then(|| l.trim_matches(|c| c == '[' || c == ']').to_string())
    });
    let leaf = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .filter(|k| !k.is_empty() && !line.starts_with('['));
    match (header, leaf) {
        (Some(h), Some(k)) => Some(format!("{h}.{k}")),
        (None, Some(k)) => Some(k),
        (Some(h), None) => Some(h),
        (None, None) => None,
    }
}

fn first_line(s: &str) -> String {
    s.lines()
        .filter(|l| !l.trim().is_empty())
        .collect::<Vec<_>>()
        .join(" ")
        .chars()
        .take(300)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_is_met_only_when_on_and_both_values_reach_it() {
        let mut r = RunSection::default();
        assert!(!r.target_met(1.0, 500.0), "off by default");
        r.target_success = 0.99;
        assert!(r.target_met(0.99, f64::NAN), "no episode-length half");
        assert!(!r.target_met(0.98, 500.0));
        assert!(!r.target_met(f64::NAN, 500.0));
        r.target_episode_len = 495.0;
        assert!(r.target_met(1.0, 495.0));
        assert!(!r.target_met(1.0, 494.9));
        assert!(!r.target_met(1.0, f64::NAN), "unknown length");
    }

    /// Every value valid, but no target can be placed 50 m from the robot in a 7 m room: the
    /// config fuzzer found such configs passing validation, and then every actor failed to
    /// build its worlds and was restarted until the run's restart budget ran out.
    /// `check_world` refuses them, naming why, before any process starts.
    #[test]
    fn a_world_without_room_for_a_target_is_refused_before_a_run_starts() {
        let mut c = RunConfig::embedded_default().unwrap();
        c.check_world().expect("the default world builds");
        c.apply_overrides(&["env.episode.target_min_distance=50".into()])
            .unwrap();
        c.validate().expect("each value is valid on its own");
        let e = c.check_world().unwrap_err().to_string();
        assert!(
            e.starts_with("env: ") && e.contains("could not place target"),
            "{e}"
        );
    }

    #[test]
    fn the_embedded_default_parses_validates_and_is_001_a1_dqn() {
        let c = RunConfig::embedded_default().unwrap();
        c.validate().unwrap();
        assert_eq!(
            c.env.obs_dim(),
            4,
            "spec A1: m = 2 LiDAR values + 2 goal values"
        );
        assert_eq!(c.env.num_actions(), 5);
        assert_eq!(c.learner.algo, crate::config::Algo::Dqn);
        assert_eq!(c.learner.network.hidden, vec![256, 256, 256]);
        // The fast regime (configs/default.toml): 64 env steps per update, lr 1e-3,
        // batch 128, an evaluation every 1.5 s.
        assert_eq!(c.learner.dqn.batch_size, 128);
        assert_eq!(c.learner.dqn.lr, 1e-3);
        assert_eq!(
            c.learner.dqn.replay_ratio,
            crate::config::ReplayRatio::Ratio(1.0 / 64.0)
        );
        assert_eq!(c.eval.interval_s, 1.5);
    }

    /// The study's own regime (configs/profiles/paper.toml) loads over the struct defaults,
    /// validates, and is what its comments say: one world, SB3's train_freq 4 and exploration.
    #[test]
    fn the_paper_profile_loads_and_is_sb3s_regime() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/profiles/paper.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let c = RunConfig::from_layers(&[("paper.toml".into(), text, None)]).unwrap();
        c.validate().unwrap();
        assert_eq!(c.actor.num_envs, 1);
        assert_eq!(
            c.learner.dqn.replay_ratio,
            crate::config::ReplayRatio::Ratio(0.25)
        );
        assert_eq!(c.learner.dqn.batch_size, 256);
        assert_eq!(c.learner.dqn.lr, 3e-4);
        assert_eq!(c.learner.dqn.learning_starts, 100);
        assert_eq!(c.learner.dqn.epsilon.end, 0.05);
        assert_eq!(c.learner.dqn.epsilon.fraction, 0.1);
        assert_eq!(c.run.max_env_steps, 180_000);
    }

    /// The agents' presets load and validate: the dynamic-worlds and sparse-LiDAR ones over the
    /// default run, the two PPO ones over the struct defaults, each with the values its comments
    /// name.
    #[test]
    fn the_agent_profiles_load_and_hold_what_they_say() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        // Layers the files in order, each named by its file name, and validates the result.
        let load = |files: &[&str]| {
            let layers: Vec<_> = files
                .iter()
                .map(|f| {
                    let name = std::path::Path::new(f).file_name().unwrap();
                    let text = std::fs::read_to_string(dir.join(f)).unwrap();
                    (name.to_string_lossy().into_owned(), text, None)
                })
                .collect();
            let c = RunConfig::from_layers(&layers).unwrap();
            c.validate().unwrap();
            c
        };
        let c = load(&["default.toml", "profiles/dynamic-history.toml"]);
        assert_eq!(c.env.observation.history, 1);
        assert_eq!(c.run.target_success, 0.97);
        assert_eq!(
            c.learner.dqn.lr_end,
            Some(1e-4),
            "the default run's DQN underneath"
        );
        let s = load(&["default.toml", "profiles/sparse-lidar.toml"]);
        assert_eq!(s.env.observation.history, 4);
        assert_eq!(s.env.observation.history_stride, 2);
        assert!(s.env.observation.last_command);
        assert_eq!(
            s.learner.dqn.replay_ratio,
            crate::config::dqn::ReplayRatio::Ratio(0.125)
        );
        assert_eq!(s.learner.dqn.lr_decay_updates, 20000);
        assert_eq!(
            s.learner.dqn.batch_size, 128,
            "the default run's DQN underneath"
        );
        let p = load(&["profiles/ppo.toml"]);
        assert_eq!(p.learner.algo, crate::config::Algo::Ppo);
        assert_eq!(p.learner.ppo.reward_scale, 0.01);
        assert_eq!(p.learner.ppo.epochs, 2);
        let g = load(&["profiles/ppo-continuous.toml"]);
        assert!(g.learner.continuous());
        assert!(g.env.observation.velocity);
        assert_eq!(g.env.robot.model.command_box(), Some([0.5, 1.5]));
        let l = g
            .learner
            .build_layout(g.env.obs_dim(), g.env.num_actions() as usize)
            .unwrap();
        assert!(l.is_gaussian());
    }

    #[test]
    fn overrides_set_nested_values_and_reject_unknown_keys() {
        let mut c = RunConfig::default();
        c.apply_overrides(&[
            "learner.dqn.lr=0.001".into(),
            "actor.num_envs=8".into(),
            "run.name=abc".into(),
        ])
        .unwrap();
        assert_eq!(c.learner.dqn.lr, 0.001);
        assert_eq!(c.actor.num_envs, 8);
        assert_eq!(c.run.name, "abc");
        let err = c
            .apply_overrides(&["actor.num_envz=8".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("num_envz"), "{err}");
        let err = c
            .apply_overrides(&["nonsense".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("expected key=value"), "{err}");
    }

    #[test]
    fn env_fragments_layer_under_the_env_section() {
        let a3 = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/lidar/A3.toml"
        ))
        .unwrap();
        let c = RunConfig::from_layers(&[("A3.toml".into(), a3, Some("env"))]).unwrap();
        c.validate().unwrap();
        assert_eq!(c.env.obs_dim(), 6 + 2);
        let err = RunConfig::from_layers(&[("typo.toml".into(), "[run]\nnmae = 1\n".into(), None)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("typo.toml") && err.contains("nmae"), "{err}");
    }

    #[test]
    fn every_world_fragment_layers_over_the_default_run() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/worlds");
        let mut n = 0;
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let text = std::fs::read_to_string(e.path()).unwrap();
            let origin = e.path().display().to_string();
            let c = RunConfig::from_layers(&[(origin.clone(), text, Some("env"))])
                .unwrap_or_else(|err| panic!("{origin}: {err}"));
            c.validate().unwrap_or_else(|err| panic!("{origin}: {err}"));
            n += 1;
        }
        assert!(n >= 5);
    }

    #[test]
    fn invalid_values_name_their_key() {
        let mut c = RunConfig::default();
        c.actor.num_envs = 0;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("actor.num_envs = 0"), "{err}");
        let mut c = RunConfig::default();
        c.run.target_success = 1.5;
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("run.target_success = 1.5"));
    }

    #[test]
    fn set_errors_name_the_users_key_and_value_not_an_internal_line() {
        let mut c = RunConfig::default();
        let err = c
            .apply_overrides(&["actor.num_envs=\"many\"".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("actor.num_envs = \"many\""), "{err}");
        assert!(!err.contains("line"), "{err}");
        let err = c
            .apply_overrides(&["learner.dqn.batchsize=3".into()])
            .unwrap_err()
            .to_string();
        assert!(err.contains("learner.dqn.batchsize = 3"), "{err}");
        assert!(!err.contains("line"), "{err}");
        let err = RunConfig::from_layers(&[(
            "f.toml".into(),
            "[learner.dqn]\nlr = \"fast\"\n".into(),
            None,
        )])
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("f.toml") && err.contains("learner.dqn.lr"),
            "{err}"
        );
        assert!(!err.contains("line"), "{err}");
    }

    #[test]
    fn every_bounded_key_rejects_values_past_its_maximum() {
        let cases: Vec<(&str, &str)> = vec![
            ("run.max_actors=161", "run.max_actors = 161"),
            ("run.max_seconds=1e20", "run.max_seconds = "),
            ("run.max_seconds=nan", "run.max_seconds = NaN"),
            ("actor.num_envs=4097", "actor.num_envs = 4097"),
            ("actor.join_timeout_ms=0", "actor.join_timeout_ms = 0"),
            (
                "actor.send_timeout_ms=18446744073709551615",
                "actor.send_timeout_ms",
            ),
            (
                "actor.counters_interval_ms=0",
                "actor.counters_interval_ms = 0",
            ),
            ("eval.interval_s=inf", "eval.interval_s = inf"),
            ("eval.max_attempts=0", "eval.max_attempts = 0"),
            (
                "eval.greedy_episodes=1000001",
                "eval.greedy_episodes = 1000001",
            ),
            (
                "learner.checkpoint.interval_secs=1e20",
                "learner.checkpoint.interval_secs",
            ),
            (
                "learner.metrics.interval_secs=-1",
                "learner.metrics.interval_secs = -1",
            ),
            (
                "learner.checkpoint.keep_last=100000",
                "learner.checkpoint.keep_last",
            ),
            (
                "learner.torch_threads=100000",
                "learner.torch_threads = 100000",
            ),
            ("learner.max_staged=1000000000", "learner.max_staged"),
            (
                "learner.dqn.batch_size=100000",
                "learner.dqn.batch_size = 100000",
            ),
            (
                "learner.dqn.replay_capacity=4000000000",
                "learner.dqn.replay_capacity",
            ),
            ("learner.dqn.replay_ratio=1e9", "learner.dqn.replay_ratio"),
            (
                "learner.network.hidden=[100000,100000]",
                "learner.network.hidden",
            ),
            (
                "learner.network.head_hidden=[0]",
                "learner.network.head_hidden",
            ),
            ("learner.a2c.n_steps=100000", "learner.a2c.n_steps = 100000"),
            (
                "env.episode.max_steps=5000000000",
                "env.episode.max_steps = 5000000000",
            ),
            ("env.lidar.num_rays=5000", "lidar.num_rays = 5000"),
        ];
        for (set, want) in cases {
            let mut c = RunConfig::embedded_default().unwrap();
            let err = c
                .apply_overrides(&[set.to_string()])
                .map_err(|e| e.to_string())
                .and_then(|()| c.validate().map_err(|e| e.to_string()))
                .unwrap_err();
            assert!(err.contains(want), "{set}: {err}");
        }
        let mut c = RunConfig::embedded_default().unwrap();
        c.apply_overrides(&["learner.network.hidden=[31]".into()])
            .unwrap();
        c.run.max_actors = MAX_ACTORS;
        c.validate().unwrap();
    }

    #[test]
    fn memory_check_names_the_key_and_both_byte_counts() {
        let c = RunConfig::embedded_default().unwrap();
        let layout = c
            .learner
            .build_layout(c.env.obs_dim(), c.env.num_actions() as usize)
            .unwrap();
        let n = layout.n_params();
        let net = n as u128 * 4 * NETWORK_COPIES;
        let replay = 1_000_000u128 * (8 * 4 + 20);
        // Exactly enough passes; a byte less fails on the replay, naming needed and available.
        c.check_memory(n, Some((net + replay) as u64)).unwrap();
        let e = c
            .check_memory(n, Some((net + replay - 1) as u64))
            .unwrap_err();
        assert_eq!(e.key, "learner.dqn.replay_capacity");
        assert_eq!(e.value, "1000000");
        assert!(
            e.reason.contains(&format!("needs {} bytes", net + replay)),
            "{e}"
        );
        assert!(
            e.reason
                .contains(&format!("only {} bytes", net + replay - 1)),
            "{e}"
        );
        // Too little for the network alone names the network.
        let e = c.check_memory(n, Some(1000)).unwrap_err();
        assert_eq!(e.key, "learner.network.hidden");
        // Unknown memory is not checked; A2C has no replay.
        c.check_memory(n, None).unwrap();
        let mut a = c.clone();
        a.learner.algo = crate::config::Algo::A2c;
        a.check_memory(n, Some(net as u64)).unwrap();
    }

    #[test]
    fn a_continuous_policy_needs_the_differential_drive_and_has_a_gaussian_head() {
        let mut c = RunConfig::embedded_default().unwrap();
        c.apply_overrides(&[
            "learner.algo=\"ppo\"".into(),
            "learner.ppo.actions=\"continuous\"".into(),
        ])
        .unwrap();
        let e = c.validate().unwrap_err().to_string();
        assert!(
            e.contains("learner.ppo.actions") && e.contains("diff_drive"),
            "{e}"
        );
        c.apply_overrides(&["env.robot.model={kind=\"diff_drive\"}".into()])
            .unwrap();
        c.validate().unwrap();
        let l = c
            .learner
            .build_layout(c.env.obs_dim(), c.env.num_actions() as usize)
            .unwrap();
        assert!(l.is_gaussian());
        assert_eq!(l.n_actions, c.env.policy_actions(true));
        // DQN and A2C stay discrete whatever learner.ppo says.
        c.learner.algo = crate::config::Algo::A2c;
        assert!(!c.learner.continuous());
    }

    #[test]
    fn the_hash_changes_with_the_config_and_survives_a_round_trip() {
        let a = RunConfig::default();
        let b = RunConfig::from_toml_str(&a.to_toml(), "round trip").unwrap();
        assert_eq!(a.config_hash(), b.config_hash());
        let mut c = a.clone();
        c.learner.dqn.gamma = 0.9;
        assert_ne!(a.config_hash(), c.config_hash());
    }
}
