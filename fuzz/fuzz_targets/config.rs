//! Fuzzes configuration as `launcher` resolves it: TOML layers (a config file, env fragments
//! under `[env]`), `--set KEY=VALUE` overrides and validation, then, for a config that passes,
//! everything a run builds from it first: the network layout, the policy's forward pass and a
//! few env steps. Nothing may panic or run away: a config either is refused with a message that
//! names a key or runs.

#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use navfleet_core::config::{reference, RunConfig, DEFAULT_CONFIG_TOML};
use navfleet_core::policy::{argmax, Policy};
use navfleet_core::sim::Env;
use navfleet_fuzz::{mode, mutate, Mode};
use std::sync::OnceLock;

/// Every config and fragment the repository ships, as layers to start from.
const CONFIGS: &[&str] = &[
    DEFAULT_CONFIG_TOML,
    include_str!("../../configs/profiles/paper.toml"),
    include_str!("../../configs/experiments/pointpairs_a2c.toml"),
    include_str!("../../configs/figures/000_fig2a.toml"),
];
const ENV_FRAGMENTS: &[&str] = &[
    include_str!("../../configs/worlds/dynamic_room.toml"),
    include_str!("../../configs/worlds/path_movers_room.toml"),
    include_str!("../../configs/worlds/pointpairs_author.toml"),
    include_str!("../../configs/worlds/unseen_static.toml"),
    include_str!("../../configs/lidar/A3.toml"),
    include_str!("../../configs/lidar/C5.toml"),
    include_str!("../../configs/geometry/gaps_050.toml"),
];

/// Every key of the configuration reference.
fn keys() -> &'static [String] {
    static KEYS: OnceLock<Vec<String>> = OnceLock::new();
    KEYS.get_or_init(|| {
        reference::rows()
            .into_iter()
            .map(|r| r.key)
            .filter(|k| !k.contains("[]"))
            .collect()
    })
}

/// Memory the validation may assume (it refuses runs that would not fit).
const MEMORY: u64 = 2 << 30;

fn resolve(layers: &[(String, String, Option<&str>)], sets: &[String]) {
    let Ok(mut cfg) = RunConfig::from_layers(layers) else {
        return;
    };
    // As `launcher` resolves a config: overrides, validation, then one env built.
    if cfg.apply_overrides(sets).is_err()
        || cfg.validate_with_memory(Some(MEMORY)).is_err()
        || cfg.check_world().is_err()
    {
        return;
    }
    // A valid config: what the processes build from it must not fail in ways validation missed.
    let obs_dim = cfg.env.obs_dim();
    let n_actions = cfg.env.num_actions() as usize;
    let layout = cfg
        .learner
        .build_layout(obs_dim, n_actions)
        .expect("a validated config builds its layout");
    let flat = vec![0.01f32; layout.tensors().iter().map(|t| t.len).sum()];
    let policy = Policy::from_flat(&layout, &flat).expect("the layout's own weights load");
    let mut env = Env::new(&cfg.env, cfg.run.seed).expect("a validated config builds its env");
    for _ in 0..4 {
        // Q-networks act greedily; actor-critics take their most likely action.
        let obs = env.observation();
        let a = match policy.greedy(obs) {
            Ok(a) => a,
            Err(_) => argmax(&policy.logits(obs, 0).expect("logits of the layout's width")) as u32,
        };
        assert!((a as usize) < n_actions);
        let info = env.step(a).expect("a valid action steps");
        if info.terminated || info.truncated {
            env.reset();
        }
    }
}

fn value(u: &mut Unstructured<'_>) -> arbitrary::Result<String> {
    Ok(match u.int_in_range(0..=7u8)? {
        0 => u.arbitrary::<i64>()?.to_string(),
        1 => u.int_in_range(-3i64..=1000)?.to_string(),
        2 => format!("{:e}", f64::from_bits(u.arbitrary()?)),
        3 => (u.int_in_range(-1000i32..=1000)? as f64 / 64.0).to_string(),
        4 => u.arbitrary::<bool>()?.to_string(),
        5 => format!(
            "[{}, {}]",
            u.int_in_range(0..=600u32)?,
            u.int_in_range(0..=600u32)?
        ),
        6 => format!("{:?}", u.arbitrary::<String>()?),
        _ => u.arbitrary()?,
    })
}

fn build(u: &mut Unstructured<'_>) -> arbitrary::Result<()> {
    let mut base = u.choose(CONFIGS)?.as_bytes().to_vec();
    if u.ratio(1, 4)? {
        mutate(u, &mut base)?;
    }
    let mut layers = vec![(
        "config".to_string(),
        String::from_utf8_lossy(&base).into_owned(),
        None,
    )];
    for _ in 0..u.int_in_range(0..=2u8)? {
        let mut f = u.choose(ENV_FRAGMENTS)?.as_bytes().to_vec();
        if u.ratio(1, 4)? {
            mutate(u, &mut f)?;
        }
        layers.push((
            "env fragment".into(),
            String::from_utf8_lossy(&f).into_owned(),
            Some("env"),
        ));
    }
    let mut sets = Vec::new();
    for _ in 0..u.int_in_range(0..=4u8)? {
        let key = if u.ratio(15, 16)? {
            u.choose(keys())?.clone()
        } else {
            u.arbitrary()?
        };
        sets.push(format!("{key}={}", value(u)?));
    }
    resolve(&layers, &sets);
    Ok(())
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        // Raw mode: the bytes are one config file over the defaults.
        Mode::Raw(bytes) => {
            let text = String::from_utf8_lossy(bytes).into_owned();
            resolve(&[("config".into(), text, None)], &[]);
        }
        Mode::Built(mut u) => {
            let _ = build(&mut u);
        }
    }
});
