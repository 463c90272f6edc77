//! What an exported model says about itself (ONNX `metadata_props`): the observation layout
//! element by element, the actions, the outputs, the network and where it came from, and for
//! per-sample Local Notion shuffles how to draw the `pair_order` input.
//!
//! Every key starts with `navfleet.`. Values are plain text, or JSON where a program should read
//! them (`navfleet.observation_layout`, `navfleet.actions`, `navfleet.lidar`, `navfleet.layout`,
//! ...). The meanings follow `core/src/sim/mod.rs` ("Observation") and the checkpoint's own
//! `EnvConfig`, so a deployment reads the layout from the model instead of from navfleet's docs.

use navfleet_core::policy::{NetworkLayout, ShuffleMode};
use navfleet_core::sim::{
    motion_axis, EnvConfig, GoalEncoding, LidarOutput, MotionElement, RobotModel,
};
use serde::Serialize;
use serde_json::json;

/// The serde (snake_case) name of a unit enum value: `mlp_q`, `a2c`, `points`, ...
pub(crate) fn serde_name<T: Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// One observation element: its index, a short name, its unit and what it means.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct ObsElement {
    /// Index in `obs[b, :]`.
    pub(crate) index: usize,
    /// Short name (`d_1`, `phi_1`, `r_3`, `x_7`, `goal_distance`, ...).
    pub(crate) name: String,
    /// `m`, `rad`, `m/s` or `rad/s`.
    pub(crate) unit: &'static str,
    /// The ray's angle in the robot frame, degrees, for elements tied to one ray.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) ray_angle_deg: Option<f32>,
    /// What the value is.
    pub(crate) meaning: String,
}

/// The observation of `env`, element by element (`core/src/sim/mod.rs`, "Observation"): the
/// LiDAR part, the two goal values, then the motion part. Its length is `env.obs_dim()`.
pub(crate) fn observation_layout(env: &EnvConfig) -> Vec<ObsElement> {
    let lidar = &env.lidar;
    let angles = lidar.ray_angles_deg();
    let range = format!("capped at max_range {} m", lidar.max_range);
    let holonomic = matches!(env.robot.model, RobotModel::Holonomic { .. });
    let mut v = Vec::with_capacity(env.obs_dim());
    let mut push = |name: String, unit, ray_angle_deg, meaning: String| {
        let index = v.len();
        v.push(ObsElement {
            index,
            name,
            unit,
            ray_angle_deg,
            meaning,
        });
    };
    match lidar.output {
        LidarOutput::Nearest => {
            for k in 1..=lidar.n_nearest {
                push(
                    format!("d_{k}"),
                    "m",
                    None,
                    format!(
                        "LiDAR approach A: the {k}-th smallest of the {} ray distances (k = 1: the nearest), from the robot centre, {range} (ties broken by ray index)",
                        angles.len()
                    ),
                );
                push(
                    format!("phi_{k}"),
                    "rad",
                    None,
                    format!(
                        "angle of the ray of d_{k} in the robot frame (CCW positive, 0 = ahead): one of navfleet.lidar's ray_angles_deg, in rad"
                    ),
                );
            }
        }
        LidarOutput::Distances => {
            for (i, &a) in angles.iter().enumerate() {
                push(
                    format!("r_{}", i + 1),
                    "m",
                    Some(a),
                    format!(
                        "LiDAR approaches B/C: distance along ray {} at {a} deg in the robot frame, from the robot centre, {range}",
                        i + 1
                    ),
                );
            }
        }
        LidarOutput::Points => {
            let frame = if holonomic {
                "robot frame, world-aligned (the holonomic robot has no heading)"
            } else {
                "robot frame (x ahead, y to the left)"
            };
            for (i, &a) in angles.iter().enumerate() {
                for (axis, f) in [("x", "cos"), ("y", "sin")] {
                    push(
                        format!("{axis}_{}", i + 1),
                        "m",
                        Some(a),
                        format!(
                            "LiDAR point of ray {} at {a} deg: d * {f}(angle), {frame}, d {range} (no return = the point at max range)",
                            i + 1
                        ),
                    );
                }
            }
        }
    }
    match env.observation.goal {
        GoalEncoding::DistanceHeading => {
            push(
                "goal_distance".into(),
                "m",
                None,
                "distance from the robot to the target".into(),
            );
            push(
                "goal_bearing".into(),
                "rad",
                None,
                "bearing of the target relative to the robot's heading, wrapped to (-pi, pi], positive = target to the left".into(),
            );
        }
        GoalEncoding::RobotMinusGoal => {
            for axis in ["x", "y"] {
                push(
                    format!("robot_minus_goal_{axis}"),
                    "m",
                    None,
                    format!("p_robot.{axis} - p_goal.{axis}, world frame"),
                );
            }
        }
    }
    // The motion part (`[env.observation]`, empty by default): earlier readings after the
    // LiDAR element they follow, then the last command and the velocity.
    for e in env.motion_elements() {
        let (name, unit, ray_angle_deg, meaning) = match e {
            MotionElement::Difference { index, lag } => {
                let src = &v[index];
                (
                    format!("{}_diff_{lag}", src.name),
                    src.unit,
                    src.ray_angle_deg,
                    format!("{0} now minus {0} {lag} steps ago (the reset's reading until {lag} steps have passed)", src.name),
                )
            }
            MotionElement::Frame { index, lag } => {
                let src = &v[index];
                (
                    format!("{}_t-{lag}", src.name),
                    src.unit,
                    src.ray_angle_deg,
                    format!("{} as it was {lag} steps ago (the reset's reading until {lag} steps have passed)", src.name),
                )
            }
            MotionElement::Command { axis, bound } => {
                let (a, unit) = motion_axis(&env.robot.model, axis);
                (
                    format!("last_command_{a}"),
                    unit,
                    None,
                    format!("the last step's command, {a} (|value| <= {bound}); 0 after a reset"),
                )
            }
            MotionElement::Velocity { axis, bound } => {
                let (a, unit) = motion_axis(&env.robot.model, axis);
                (
                    format!("velocity_{a}"),
                    unit,
                    None,
                    format!("the robot's velocity at the end of the last step, {a} (|value| <= {bound}); 0 after a reset"),
                )
            }
        };
        v.push(ObsElement {
            index: v.len(),
            name,
            unit,
            ray_angle_deg,
            meaning,
        });
    }
    v
}

/// `navfleet.lidar`: the LiDAR of the checkpoint's env (a struct, not `json!`, so the f32
/// angles print as f32: `-81.81818`, not `-81.81818389892578`).
#[derive(Debug, Serialize)]
struct LidarSummary {
    output: LidarOutput,
    num_rays: usize,
    ray_angles_deg: Vec<f32>,
    n_nearest: u32,
    max_range_m: f32,
    obs_len: usize,
}

/// One line per action index: what the robot does for `robot.action_dt`.
pub(crate) fn action_meanings(env: &EnvConfig) -> Vec<String> {
    let dt = env.robot.action_dt;
    match &env.robot.model {
        RobotModel::Unicycle {
            speed,
            angular_speeds,
        } => angular_speeds
            .iter()
            .map(|w| {
                format!(
                    "unicycle: forward {speed} m/s with angular velocity {w} rad/s (CCW positive) for {dt} s"
                )
            })
            .collect(),
        RobotModel::Holonomic { speed } => ["up (+y)", "down (-y)", "left (-x)", "right (+x)"]
            .iter()
            .map(|d| format!("holonomic: move {d} at {speed} m/s, world frame, for {dt} s"))
            .collect(),
        RobotModel::DiffDrive {
            linear,
            angular,
            max_linear_accel,
            max_angular_accel,
            ..
        } => linear
            .iter()
            .flat_map(|v| {
                angular.iter().map(move |w| {
                    format!(
                        "differential drive: command {v} m/s and {w} rad/s (CCW positive) for {dt} s, reached within {max_linear_accel} m/s^2 and {max_angular_accel} rad/s^2"
                    )
                })
            })
            .collect(),
    }
}

/// One line per command axis of a Gaussian policy: what its unit coordinate means.
pub(crate) fn command_meanings(env: &EnvConfig) -> Vec<String> {
    let dt = env.robot.action_dt;
    let [v, w] = env.robot.model.command_box().unwrap_or_default();
    vec![
        format!("differential drive: linear velocity command, unit coordinate u0 in [-1, 1] = {v} * u0 m/s, for {dt} s"),
        format!("differential drive: angular velocity command, unit coordinate u1 in [-1, 1] = {w} * u1 rad/s (CCW positive), for {dt} s"),
    ]
}

/// Where the model came from (checkpoint directory name, its counters).
#[derive(Debug, Clone, Default)]
pub(crate) struct Provenance {
    /// The checkpoint directory's name (`ckpt-...`).
    pub(crate) checkpoint: String,
    /// The learner's weight version (update count), when the checkpoint says.
    pub(crate) version: Option<u64>,
    /// Env steps trained on, when the checkpoint says.
    pub(crate) env_steps: Option<u64>,
    /// The run's algorithm (`dqn`, `a2c`).
    pub(crate) algo: String,
}

/// The text of `navfleet.pair_order` for a per-sample shuffle: what the input means, that the
/// identity is a valid order, and how to reproduce navfleet's own draws exactly.
pub(crate) fn pair_order_doc(n_pairs: usize, lidar_offset: usize, shuffle_seed: u64) -> String {
    format!(
        "Input pair_order (int64, [batch, {n_pairs}]): pair slot j (the j-th Local Notion mini \
layer) reads sensor pair k = pair_order[b, j], i.e. obs[b, {first}] and \
obs[b, {second}]. Every row must be a permutation of 0..{last}. The network was \
trained with a fresh uniformly random permutation per sample (shuffle = per_sample, the \
point-pairs paper's shuffle layer), so every permutation is in its training distribution: at \
deployment the identity order (0, 1, ..., {last} in every row) is valid, and so is a fresh \
random permutation per call. To reproduce navfleet's outputs bit for bit, draw row b as \
navfleet's permutation(shuffle_seed, key) (core/src/policy/shuffle.rs), with shuffle_seed = \
{shuffle_seed}: with mix64(z) = (z ^ z>>30) * 0xBF58476D1CE4E5B9, then (z ^ z>>27) * \
0x94D049BB133111EB, then z ^ z>>31 (u64, wrapping), state = mix64(shuffle_seed ^ \
mix64(key + 0x9E3779B97F4A7C15)); start from p = identity; for i = {last} down to 1: state += \
0x9E3779B97F4A7C15, u = mix64(state), j = (u * (i + 1)) >> 64 (128-bit product), swap p[i] and \
p[j]. The key is sample_key(actor, env, seq) = mix64(actor << 32 | env) ^ seq in training and \
the 1-based step index in `launcher eval`.",
        last = n_pairs.saturating_sub(1),
        first = if lidar_offset == 0 {
            "2k".to_string()
        } else {
            format!("{lidar_offset} + 2k")
        },
        second = if lidar_offset == 0 {
            "2k + 1".to_string()
        } else {
            format!("{lidar_offset} + 2k + 1")
        },
    )
}

/// Every `navfleet.*` metadata entry of a model exported from `layout` trained on `env`.
pub(crate) fn metadata_props(
    layout: &NetworkLayout,
    env: &EnvConfig,
    from: &Provenance,
    gaussian_log_std: Option<&[f32]>,
) -> Vec<(String, String)> {
    let obs = observation_layout(env);
    let kind = serde_name(&layout.kind);
    let opt = |v: Option<u64>| v.map_or_else(|| "unknown".to_string(), |n| n.to_string());
    let mut m: Vec<(String, String)> = vec![
        ("navfleet.version".into(), env!("CARGO_PKG_VERSION").into()),
        ("navfleet.network_kind".into(), kind),
        ("navfleet.algo".into(), from.algo.clone()),
        (
            "navfleet.layout_hash".into(),
            format!("{:#018x}", layout.layout_hash()),
        ),
        ("navfleet.layout".into(), layout.canonical_string()),
        ("navfleet.checkpoint".into(), from.checkpoint.clone()),
        ("navfleet.checkpoint.version".into(), opt(from.version)),
        ("navfleet.checkpoint.env_steps".into(), opt(from.env_steps)),
        ("navfleet.obs_dim".into(), layout.obs_dim.to_string()),
        ("navfleet.n_actions".into(), layout.n_actions.to_string()),
        (
            "navfleet.observation".into(),
            format!(
                "obs[b, :] is one observation of {} float32 values in raw SI units (m, rad), \
unnormalised: the LiDAR part ({} values, output = {}), then the goal part (2 values, goal = {}). \
navfleet.observation_layout lists every element.",
                obs.len(),
                env.lidar.obs_len(),
                serde_name(&env.lidar.output),
                serde_name(&env.observation.goal),
            ),
        ),
        (
            "navfleet.observation_layout".into(),
            serde_json::to_string(&obs).unwrap_or_default(),
        ),
        (
            "navfleet.lidar".into(),
            serde_json::to_string(&LidarSummary {
                output: env.lidar.output,
                num_rays: env.lidar.num_cast_rays(),
                ray_angles_deg: env.lidar.ray_angles_deg(),
                n_nearest: env.lidar.n_nearest,
                max_range_m: env.lidar.max_range,
                obs_len: env.lidar.obs_len(),
            })
            .unwrap_or_default(),
        ),
        (
            "navfleet.goal_encoding".into(),
            serde_name(&env.observation.goal),
        ),
        (
            "navfleet.actions".into(),
            if layout.is_gaussian() {
                serde_json::to_string(&command_meanings(env)).unwrap_or_default()
            } else {
                serde_json::to_string(&action_meanings(env)).unwrap_or_default()
            },
        ),
        (
            "navfleet.outputs".into(),
            if layout.is_gaussian() {
                "action [batch, 2]: the greedy command (v m/s, omega rad/s), the Gaussian's mean \
clipped to the command box, as `launcher eval` drives; mean [batch, 2]: the Gaussian's mean in \
unit coordinates (each axis's [-1, 1] spans the box), unclipped, with navfleet.log_std its whole \
distribution; value [batch, 1]: the critic's state value V(s)."
                    .to_string()
            } else if layout.kind.is_q() {
                "q_values [batch, n_actions]: Q(s, a) per action; the greedy action is the first \
index of the maximum (argmax), as navfleet's actors and `launcher eval` pick it."
                    .to_string()
            } else {
                "logits [batch, n_actions]: unnormalised log-probabilities, the policy is \
softmax(logits) and the greedy action (`launcher eval`) the first index of the maximum; \
value [batch, 1]: the critic's state value V(s)."
                    .to_string()
            },
        ),
    ];
    if let Some(log_std) = gaussian_log_std {
        m.push((
            "navfleet.log_std".into(),
            serde_json::to_string(log_std).unwrap_or_default(),
        ));
    }
    if let Some(ln) = &layout.local_notion {
        m.push((
            "navfleet.local_notion".into(),
            json!({
                "lidar_offset": ln.lidar_offset,
                "n_pairs": ln.n_pairs,
                "shuffle": ln.shuffle,
                "shuffle_seed": ln.shuffle_seed,
            })
            .to_string(),
        ));
        match ln.shuffle {
            ShuffleMode::Off => {}
            ShuffleMode::Fixed => {
                let mut p = vec![0; ln.n_pairs];
                navfleet_core::policy::permutation(ln.shuffle_seed, 0, &mut p);
                m.push((
                    "navfleet.fixed_pair_order".into(),
                    format!(
                        "Baked into the graph (a Gather on the pairs axis): pair slot j reads sensor pair {}[j]",
                        json!(p)
                    ),
                ));
            }
            ShuffleMode::PerSample => m.push((
                "navfleet.pair_order".into(),
                pair_order_doc(ln.n_pairs, ln.lidar_offset, ln.shuffle_seed),
            )),
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observation_layout_has_one_element_per_obs_value() {
        let mut env = EnvConfig::default();
        for (output, rays) in [
            (LidarOutput::Nearest, 23),
            (LidarOutput::Distances, 7),
            (LidarOutput::Points, 36),
        ] {
            env.lidar.output = output;
            env.lidar.num_rays = rays;
            env.lidar.n_nearest = 3;
            let obs = observation_layout(&env);
            assert_eq!(obs.len(), env.obs_dim(), "{output:?}");
            assert!(obs.iter().enumerate().all(|(i, e)| e.index == i));
            assert_eq!(obs[obs.len() - 2].name, "goal_distance");
        }
        env.observation.goal = GoalEncoding::RobotMinusGoal;
        let obs = observation_layout(&env);
        assert_eq!(obs[0].name, "x_1");
        assert_eq!(obs[0].ray_angle_deg, Some(-90.0));
        assert_eq!(
            obs.last().map(|e| e.name.as_str()),
            Some("robot_minus_goal_y")
        );
        assert_eq!(action_meanings(&env).len(), env.num_actions() as usize);
    }

    #[test]
    fn the_motion_part_is_named_after_the_elements_it_follows() {
        let mut env = EnvConfig::default();
        env.lidar.output = LidarOutput::Distances;
        env.lidar.num_rays = 4;
        env.observation.history = 2;
        env.observation.history_stride = 3;
        env.observation.last_command = true;
        env.observation.velocity = true;
        let obs = observation_layout(&env);
        assert_eq!(obs.len(), env.obs_dim());
        assert!(obs.iter().enumerate().all(|(i, e)| e.index == i));
        let names: Vec<&str> = obs[6..].iter().map(|e| e.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "r_1_diff_3",
                "r_2_diff_3",
                "r_3_diff_3",
                "r_4_diff_3",
                "r_1_diff_6",
                "r_2_diff_6",
                "r_3_diff_6",
                "r_4_diff_6",
                "last_command_v",
                "last_command_omega",
                "velocity_v",
                "velocity_omega"
            ]
        );
        assert_eq!(obs[6].ray_angle_deg, obs[0].ray_angle_deg);
        assert_eq!((obs[15].unit, obs[17].unit), ("rad/s", "rad/s"));
        env.observation.history_kind = navfleet_core::sim::HistoryKind::Frames;
        assert_eq!(observation_layout(&env)[6].name, "r_1_t-3");
    }
}
