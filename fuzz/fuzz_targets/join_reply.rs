//! Fuzzes the joining host's side of the handshake: the learner host's reply as it comes off the
//! network (JSON carrying the run's whole config). Nothing may panic, and an accepted reply must
//! be what was asked for: `asked` distinct actor ids below `run.max_actors`, a config that
//! validates and hashes to the announced hash, and its observation size.

#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use navfleet_bridge::join::{check_reply, JoinReply};
use navfleet_core::config::RunConfig;
use navfleet_fuzz::{mode, mostly, mostly_in, mutate, Mode};
use std::sync::OnceLock;

fn default_config() -> &'static (RunConfig, String) {
    static CFG: OnceLock<(RunConfig, String)> = OnceLock::new();
    CFG.get_or_init(|| {
        let c = RunConfig::embedded_default().expect("the embedded default parses");
        let t = c.to_toml();
        (c, t)
    })
}

fn check(bytes: &[u8], asked: u32) {
    if let Ok((reply, cfg)) = check_reply(bytes, asked) {
        let mut ids = reply.actor_ids.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len() as u32, asked);
        assert!(ids.iter().all(|&i| i < cfg.run.max_actors));
        assert_eq!(cfg.config_hash(), reply.config_hash);
        assert_eq!(cfg.env.obs_dim(), reply.obs_dim as usize);
        assert_ne!(reply.host, 0);
    }
}

fn build(u: &mut Unstructured<'_>) -> arbitrary::Result<(Vec<u8>, u32)> {
    let (cfg, text) = default_config();
    let mut config_toml = text.clone();
    let mut hash = cfg.config_hash();
    if u.ratio(1, 3)? {
        // A changed config, rehashed when it still parses, so validation is reached.
        let mut b = config_toml.into_bytes();
        mutate(u, &mut b)?;
        config_toml = String::from_utf8_lossy(&b).into_owned();
        if let Ok(c) = RunConfig::from_toml_str(&config_toml, "fuzz") {
            hash = mostly(u, c.config_hash())?;
        }
    }
    let asked = u.int_in_range(1..=4u32)?;
    let max = cfg.run.max_actors;
    let actor_ids = if u.ratio(3, 4)? {
        let first = u.int_in_range(0..=max.saturating_sub(asked))?;
        (first..first + asked).collect()
    } else {
        u.arbitrary()?
    };
    let reply = JoinReply {
        host: mostly_in(u, 1..=3)?,
        actor_ids,
        config_toml,
        config_hash: mostly(u, hash)?,
        obs_dim: mostly(u, cfg.env.obs_dim() as u32)?,
        run: u.arbitrary()?,
    };
    let mut bytes = serde_json::to_vec(&reply).expect("serialises");
    if u.ratio(1, 4)? {
        mutate(u, &mut bytes)?;
    }
    Ok((bytes, asked))
}

fuzz_target!(|data: &[u8]| {
    match mode(data) {
        Mode::Raw(bytes) => check(bytes, 2),
        Mode::Built(mut u) => {
            if let Ok((bytes, asked)) = build(&mut u) {
                check(&bytes, asked);
            }
        }
    }
});
