//! Resolving what `navfleet.make(config=, world=, lidar=, set=)` names into one validated run
//! config, and what gymnasium needs to know about its env (sizes, bounds, layout).
//!
//! Layering, in order: the run config (a file, or the embedded default that `launcher train`
//! uses), then the world, then the LiDAR spec, then `set` overrides (`env.lidar.max_range=5`, the
//! launcher's `--set` syntax), then validation. A world or LiDAR is a preset name (the files of
//! `configs/worlds/` and `configs/lidar/`, embedded so an installed wheel needs no checkout) or a
//! path to a fragment file; a world may also be a map YAML or a world set's folder, named
//! directly (a world of it alone, with uniform starts). Decision: a world replaces the config's
//! `[env.world]` table as a whole and layers the fragment's other tables (robot, reward,
//! episode) key by key, and a LiDAR spec replaces `[env.lidar]` as a whole. Key-by-key merging
//! of two worlds would mix them (a circular boundary with a rectangle's width, the previous
//! world's obstacles), and `launcher eval --world` replaces the world the same way.

use navfleet_core::config::{layer, RunConfig};
use navfleet_core::sim::{
    motion_axis, BoundaryConfig, EnvConfig, GoalEncoding, LidarOutput, MotionElement,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// The world presets: name, file text.
const WORLDS: &[(&str, &str)] = &[
    (
        "train_room",
        include_str!("../../configs/worlds/train_room.toml"),
    ),
    (
        "dynamic_room",
        include_str!("../../configs/worlds/dynamic_room.toml"),
    ),
    (
        "path_movers_room",
        include_str!("../../configs/worlds/path_movers_room.toml"),
    ),
    (
        "random_000",
        include_str!("../../configs/worlds/random_000.toml"),
    ),
    (
        "unseen_static",
        include_str!("../../configs/worlds/unseen_static.toml"),
    ),
    (
        "unseen_dynamic",
        include_str!("../../configs/worlds/unseen_dynamic.toml"),
    ),
];

/// The LiDAR-spec study's 15 specs (Table 4): label, file text.
const LIDARS: &[(&str, &str)] = &[
    ("A1", include_str!("../../configs/lidar/A1.toml")),
    ("A2", include_str!("../../configs/lidar/A2.toml")),
    ("A3", include_str!("../../configs/lidar/A3.toml")),
    ("A4", include_str!("../../configs/lidar/A4.toml")),
    ("A5", include_str!("../../configs/lidar/A5.toml")),
    ("B1", include_str!("../../configs/lidar/B1.toml")),
    ("B2", include_str!("../../configs/lidar/B2.toml")),
    ("B3", include_str!("../../configs/lidar/B3.toml")),
    ("B4", include_str!("../../configs/lidar/B4.toml")),
    ("B5", include_str!("../../configs/lidar/B5.toml")),
    ("C1", include_str!("../../configs/lidar/C1.toml")),
    ("C2", include_str!("../../configs/lidar/C2.toml")),
    ("C3", include_str!("../../configs/lidar/C3.toml")),
    ("C4", include_str!("../../configs/lidar/C4.toml")),
    ("C5", include_str!("../../configs/lidar/C5.toml")),
];

/// A world preset's name with the accepted spellings folded (`unseen-static`, `train`).
fn world_preset(name: &str) -> Option<(&'static str, &'static str)> {
    let n = name.replace('-', "_");
    let n = match n.as_str() {
        "train" | "room" | "001_room" => "train_room",
        "pointpairs" | "point_pairs" | "000_random" => "random_000",
        other => other,
    };
    WORLDS.iter().copied().find(|(k, _)| *k == n)
}

/// A fragment named by `what` (`world` or `lidar`): a preset, else a file. Returns (origin, text).
fn fragment(
    what: &str,
    value: &str,
    preset: Option<(&'static str, &'static str)>,
    names: &[&str],
) -> anyhow::Result<(String, String)> {
    if let Some((name, text)) = preset {
        return Ok((format!("{what} preset {name:?}"), text.to_string()));
    }
    let p = Path::new(value);
    // A map YAML or a world set's folder, named directly: a world of it alone, with starts drawn
    // from its free space (a fixed start at the origin may sit in a wall).
    let is_map = p.is_file()
        && p.extension()
            .is_some_and(|x| x.eq_ignore_ascii_case("yaml") || x.eq_ignore_ascii_case("yml"));
    if what == "world" && (is_map || p.is_dir()) {
        let abs = std::fs::canonicalize(p)
            .map_err(|e| anyhow::anyhow!("{what}={value:?}: {e}"))?
            .display()
            .to_string();
        let key = if is_map { "map" } else { "set" };
        let text = format!(
            "[world]\n{key} = {abs:?}\n\n[robot.start]\nkind = \"uniform\"\n{START_CLEARANCE}"
        );
        return Ok((format!("{what} {key} {abs}"), text));
    }
    if p.is_file() {
        let text = std::fs::read_to_string(p)
            .map_err(|e| anyhow::anyhow!("{what}={value:?}: reading {}: {e}", p.display()))?;
        return Ok((p.display().to_string(), text));
    }
    anyhow::bail!(
        "{what}={value:?} is neither a preset ({}) nor an existing file",
        names.join(", ")
    )
}

/// The start clearance of a world given as a bare map or set: a marker `apply_fragment`
/// replaces with the robot's radius plus 0.15 m.
const START_CLEARANCE: &str = "# clearance: robot radius + 0.15 m\n";

/// Lays `text` (a fragment of `[env]`) over `cfg`'s env, replacing the whole `replace` table
/// when the fragment has one.
fn apply_fragment(
    cfg: &RunConfig,
    origin: &str,
    text: &str,
    replace: &str,
) -> anyhow::Result<RunConfig> {
    let mut frag: toml::Table =
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {}", e.message()))?;
    let mut root = toml::Table::try_from(cfg)?;
    let env = root
        .get_mut("env")
        .and_then(toml::Value::as_table_mut)
        .ok_or_else(|| anyhow::anyhow!("the resolved config has no [env] table"))?;
    if let Some(mut t) = frag.remove(replace) {
        // A world file names its map or set relative to itself.
        if let (Some(w), true) = (t.as_table_mut(), Path::new(origin).is_file()) {
            navfleet_core::sim::config::world::prepare_world_layer(w, Path::new(origin).parent());
        }
        env.insert(replace.to_string(), t);
    }
    if text.contains(START_CLEARANCE) {
        let r = cfg.env.robot.radius as f64;
        if let Some(s) = frag
            .get_mut("robot")
            .and_then(|r| r.get_mut("start"))
            .and_then(toml::Value::as_table_mut)
        {
            s.insert("clearance".into(), toml::Value::Float(r + 0.15));
        }
    }
    layer(env, frag);
    let merged = toml::to_string(&root)?;
    Ok(RunConfig::from_toml_str(&merged, origin)?)
}

/// Resolves the layers (see the module docs) into a validated run config.
pub(crate) fn resolve_config(
    base: Option<&RunConfig>,
    config: Option<&Path>,
    world: Option<&str>,
    lidar: Option<&str>,
    sets: &[String],
) -> anyhow::Result<(RunConfig, String)> {
    let mut cfg = match config {
        _ if base.is_some() => base.cloned().unwrap_or_default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| anyhow::anyhow!("config={:?}: {e}", p.display().to_string()))?;
            RunConfig::from_layers(&[(p.display().to_string(), text, None)])?
        }
        None => RunConfig::embedded_default()?,
    };
    let mut label = Vec::new();
    if let Some(w) = world {
        let names: Vec<&str> = WORLDS.iter().map(|(k, _)| *k).collect();
        let (origin, text) = fragment("world", w, world_preset(w), &names)?;
        cfg = apply_fragment(&cfg, &origin, &text, "world")?;
        label.push(
            world_preset(w)
                .map(|(k, _)| k.to_string())
                .unwrap_or_else(|| w.into()),
        );
    }
    if let Some(l) = lidar {
        let names: Vec<&str> = LIDARS.iter().map(|(k, _)| *k).collect();
        let preset = LIDARS
            .iter()
            .copied()
            .find(|(k, _)| k.eq_ignore_ascii_case(l));
        let (origin, text) = fragment("lidar", l, preset, &names)?;
        cfg = apply_fragment(&cfg, &origin, &text, "lidar")?;
        label.push(
            preset
                .map(|(k, _)| k.to_string())
                .unwrap_or_else(|| l.into()),
        );
    }
    cfg.apply_overrides(sets)?;
    cfg.validate()?;
    // Builds one env, as the launcher does: a map or set that cannot load, or a world the robot
    // cannot start in, is an error here, naming its file, not at the first reset.
    cfg.check_world()?;
    Ok((cfg, label.join("+")))
}

/// A resolved run config and what gymnasium needs of its env. Immutable; every `Env`, `VecEnv`
/// and `evaluate` built from it sees the same config.
#[pyclass(frozen, module = "navfleet._native")]
#[derive(Debug, Clone)]
pub struct EnvSpec {
    pub(crate) cfg: RunConfig,
    label: String,
}

impl EnvSpec {
    pub(crate) fn new(cfg: RunConfig, label: String) -> Self {
        Self { cfg, label }
    }

    pub(crate) fn env(&self) -> &EnvConfig {
        &self.cfg.env
    }

    pub(crate) fn label_str(&self) -> &str {
        &self.label
    }
}

/// Largest distance between two points of the world's free space (the boundary's diameter or
/// diagonal; a map's diagonal; the largest over a world set's members): bounds goal distances
/// and offsets.
fn world_span(env: &EnvConfig) -> f32 {
    // A map or set that cannot load fails in `Env::new` with its reason; 0 here meanwhile.
    if env.world.set.is_some() {
        return match env.open_set() {
            Ok(Some(set)) => set
                .iter()
                .map(|m| span_of(&m.world.boundary, m.map.as_deref()))
                .fold(0.0, f32::max),
            _ => 0.0,
        };
    }
    let map = env.open_map().ok().flatten();
    span_of(&env.world.boundary, map.as_deref())
}

/// The span of one world: its boundary's, or without one its map's diagonal.
fn span_of(b: &BoundaryConfig, map: Option<&navfleet_core::sim::map::OccupancyGrid>) -> f32 {
    match b {
        BoundaryConfig::Rect { width, height, .. } => (width * width + height * height).sqrt(),
        BoundaryConfig::Circle { radius, .. } => 2.0 * radius,
        BoundaryConfig::None => map.map_or(0.0, |m| {
            let [x0, y0, x1, y1] = m.bounds();
            (x1 - x0).hypot(y1 - y0) as f32
        }),
    }
}

/// Per element of the observation: (name, low, high), in order.
fn layout(env: &EnvConfig) -> Vec<(String, f32, f32)> {
    use std::f32::consts::PI;
    let r = env.lidar.max_range;
    let mut v = Vec::with_capacity(env.obs_dim());
    match env.lidar.output {
        LidarOutput::Nearest => {
            for i in 1..=env.lidar.obs_len() / 2 {
                v.push((format!("lidar_nearest_{i}_distance_m"), 0.0, r));
                v.push((format!("lidar_nearest_{i}_angle_rad"), -PI, PI));
            }
        }
        LidarOutput::Distances => {
            for i in 1..=env.lidar.obs_len() {
                v.push((format!("lidar_ray_{i}_distance_m"), 0.0, r));
            }
        }
        LidarOutput::Points => {
            for i in 1..=env.lidar.obs_len() / 2 {
                v.push((format!("lidar_point_{i}_x_m"), -r, r));
                v.push((format!("lidar_point_{i}_y_m"), -r, r));
            }
        }
    }
    let span = world_span(env);
    match env.observation.goal {
        GoalEncoding::DistanceHeading => {
            v.push(("goal_distance_m".into(), 0.0, span));
            v.push(("goal_bearing_rad".into(), -PI, PI));
        }
        GoalEncoding::RobotMinusGoal => {
            v.push(("robot_minus_goal_x_m".into(), -span, span));
            v.push(("robot_minus_goal_y_m".into(), -span, span));
        }
    }
    // The motion part: earlier readings named after the LiDAR element they follow, then the
    // robot's command and velocity (`[env.observation]`; empty by default).
    for e in env.motion_elements() {
        let unit = |u: &str| if u == "m/s" { "mps" } else { "radps" };
        v.push(match e {
            MotionElement::Difference { index, lag } => {
                let (name, lo, hi) = v[index].clone();
                (format!("{name}_diff_{lag}"), lo - hi, hi - lo)
            }
            MotionElement::Frame { index, lag } => {
                let (name, lo, hi) = v[index].clone();
                (format!("{name}_t-{lag}"), lo, hi)
            }
            MotionElement::Command { axis, bound } => {
                let (a, u) = motion_axis(&env.robot.model, axis);
                (format!("last_command_{a}_{}", unit(u)), -bound, bound)
            }
            MotionElement::Velocity { axis, bound } => {
                let (a, u) = motion_axis(&env.robot.model, axis);
                (format!("velocity_{a}_{}", unit(u)), -bound, bound)
            }
        });
    }
    debug_assert_eq!(v.len(), env.obs_dim());
    v
}

#[pymethods]
impl EnvSpec {
    /// Observation length.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.cfg.env.obs_dim()
    }

    /// Number of discrete actions.
    #[getter]
    fn num_actions(&self) -> u32 {
        self.cfg.env.num_actions()
    }

    /// The continuous command box (max |v| m/s, max |w| rad/s) of a differential-drive robot,
    /// or None for the robots without continuous commands.
    #[getter]
    fn command_box(&self) -> Option<(f32, f32)> {
        let [v, w] = self.cfg.env.robot.model.command_box()?;
        Some((v, w))
    }

    /// The run's root seed (`run.seed`).
    #[getter]
    fn run_seed(&self) -> u64 {
        self.cfg.run.seed
    }

    /// `world+lidar` labels of what was layered (empty for the plain config).
    #[getter]
    fn label(&self) -> String {
        self.label.clone()
    }

    /// Episode step limit (`env.episode.max_steps`).
    #[getter]
    fn max_steps(&self) -> u32 {
        self.cfg.env.episode.max_steps
    }

    /// Lower and upper bound of every observation element (float32 arrays).
    fn bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        let l = layout(&self.cfg.env);
        let lo: Vec<f32> = l.iter().map(|e| e.1).collect();
        let hi: Vec<f32> = l.iter().map(|e| e.2).collect();
        (PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi))
    }

    /// The name of every observation element, in order (units in the name).
    fn observation_names(&self) -> Vec<String> {
        layout(&self.cfg.env).into_iter().map(|e| e.0).collect()
    }

    /// The whole resolved run config as TOML (what a run directory's config.toml holds).
    fn config_toml(&self) -> String {
        self.cfg.to_toml()
    }

    /// The resolved run config as JSON text (`json.loads` gives nested dicts).
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.cfg).map_err(crate::value_error)
    }

    fn __repr__(&self) -> String {
        format!(
            "EnvSpec(label={:?}, obs_dim={}, num_actions={})",
            self.label,
            self.cfg.env.obs_dim(),
            self.cfg.env.num_actions()
        )
    }
}

/// Resolves `config` (a path, an [`EnvSpec`] to start from, or None for the embedded default),
/// `world` and `lidar` (preset names or fragment files) and `set` overrides into an
/// [`EnvSpec`]; errors name the key or value.
#[pyfunction]
#[pyo3(signature = (config=None, world=None, lidar=None, set=Vec::new()))]
pub fn resolve(
    config: Option<&Bound<'_, PyAny>>,
    world: Option<String>,
    lidar: Option<String>,
    set: Vec<String>,
) -> PyResult<EnvSpec> {
    let (base, path): (Option<RunConfig>, Option<PathBuf>) = match config {
        None => (None, None),
        Some(c) => match c.cast::<EnvSpec>() {
            Ok(s) => (Some(s.get().cfg.clone()), None),
            Err(_) => (None, Some(c.extract::<PathBuf>()?)),
        },
    };
    let (cfg, label) = resolve_config(
        base.as_ref(),
        path.as_deref(),
        world.as_deref(),
        lidar.as_deref(),
        &set,
    )
    .map_err(crate::anyhow_error)?;
    Ok(EnvSpec::new(cfg, label))
}

/// Names of the embedded world presets.
#[pyfunction]
pub fn world_presets() -> Vec<&'static str> {
    WORLDS.iter().map(|(k, _)| *k).collect()
}

/// Labels of the embedded LiDAR specs (the LiDAR-spec study's Table 4).
#[pyfunction]
pub fn lidar_presets() -> Vec<&'static str> {
    LIDARS.iter().map(|(k, _)| *k).collect()
}

/// TOML text as JSON text (Python < 3.11 has no tomllib): for `Run.config`.
#[pyfunction]
pub fn toml_to_json(text: &str) -> PyResult<String> {
    let v: toml::Value = toml::from_str(text).map_err(|e| crate::value_error(e.message()))?;
    serde_json::to_string(&v).map_err(crate::value_error)
}
