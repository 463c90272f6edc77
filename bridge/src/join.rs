//! The join handshake between a joining actor host and the learner host: the joiner asks (its
//! protocol and frame versions, its name, how many actors), the learner host answers with the
//! run's resolved config, the joiner's host id and actor ids, or refuses by name. A host that
//! joins again under the same name gets the same host id and actor ids back, so its actors
//! rejoin as themselves after a lost link or a restart.

use navfleet_core::config::RunConfig;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What a joining host asks for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JoinRequest {
    /// The joiner's `PROTOCOL_VERSION`.
    pub protocol_version: u32,
    /// The joiner's frame format version.
    pub wire_version: u16,
    /// The joiner's name (its hostname unless given): the key of its allocation.
    pub name: String,
    /// Actors it will run.
    pub actors: u32,
    /// Its actors re-send one step (`launcher join --synthetic`): only a bench run takes them.
    #[serde(default)]
    pub synthetic: bool,
}

/// The learner host's answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JoinReply {
    /// The joiner's host id (1, 2, ...; 0 is the learner host).
    pub host: u32,
    /// The actor ids it must use (unique across the run's hosts).
    pub actor_ids: Vec<u32>,
    /// The run's resolved config (`config.toml` of the learner's run directory).
    pub config_toml: String,
    /// Its hash as the learner computed it: the joiner computes its own from `config_toml` and
    /// refuses on a difference (another navfleet build would hash, and behave, differently).
    pub config_hash: u64,
    /// The learner's observation size.
    pub obs_dim: u32,
    /// The run id frames carry ([`crate::frame::run_id`]).
    pub run: u64,
}

/// Why the learner host refuses `req` before allocating anything, if it does: synthetic actors
/// (`launcher join --synthetic`) re-send one step with stale actions and log-probabilities, so
/// only a run that does not train (`bench`, the learner host's `launcher bench`) takes them.
pub fn refuse_synthetic(req: &JoinRequest, bench: bool) -> Result<(), String> {
    if req.synthetic && !bench {
        return Err(format!(
            "host {:?} runs synthetic actors (launcher join --synthetic), which re-send one step: only a `launcher bench` run takes them, and this run trains",
            req.name
        ));
    }
    Ok(())
}

/// The learner host's side of the handshake on a request's bytes as they came off the network:
/// parsed, refused if synthetic actors ask to join a training run, then allocated. Every
/// refusal is a message for the joiner that names its values.
pub fn answer_request(
    bytes: &[u8],
    bench: bool,
    allocator: &mut Allocator,
) -> Result<(JoinRequest, u32, Vec<u32>), String> {
    let req = serde_json::from_slice::<JoinRequest>(bytes)
        .map_err(|e| format!("a join request that is not JSON: {e}"))?;
    refuse_synthetic(&req, bench)?;
    let (host, ids) = allocator.allocate(&req)?;
    Ok((req, host, ids))
}

/// The joiner's side: the learner host's reply as it came off the network, accepted only if it
/// is what this host asked for: a config that parses and validates and hashes as the learner
/// hashed it, exactly `asked` distinct actor ids below `run.max_actors`, a host id other than
/// the learner host's, and the config's observation size.
pub fn check_reply(bytes: &[u8], asked: u32) -> Result<(JoinReply, RunConfig), String> {
    let reply: JoinReply = serde_json::from_slice(bytes)
        .map_err(|e| format!("the learner host's join reply is not what this bridge reads: {e}"))?;
    let cfg = RunConfig::from_toml_str(&reply.config_toml, "the learner host's config")
        .and_then(|c| c.validate().map(|()| c))
        .map_err(|e| format!("the learner host's config: {e}"))?;
    if cfg.config_hash() != reply.config_hash {
        return Err(format!(
            "config hash mismatch: the learner host has {:#018x}, this host computes {:#018x} from the same config (another navfleet build?)",
            reply.config_hash,
            cfg.config_hash()
        ));
    }
    if reply.host == 0 {
        return Err("the learner host assigned host id 0, which is its own".into());
    }
    let mut ids = reply.actor_ids.clone();
    ids.sort_unstable();
    ids.dedup();
    if ids.len() != reply.actor_ids.len() || ids.len() as u32 != asked {
        return Err(format!(
            "the learner host assigned actor ids {:?} for {asked} actors",
            reply.actor_ids
        ));
    }
    if let Some(id) = ids.iter().find(|&&id| id >= cfg.run.max_actors) {
        return Err(format!(
            "the learner host assigned actor id {id}, not below run.max_actors = {}",
            cfg.run.max_actors
        ));
    }
    let obs_dim = cfg.env.obs_dim();
    if reply.obs_dim as usize != obs_dim {
        return Err(format!(
            "the learner host announced observations of {} values; its config builds {obs_dim}",
            reply.obs_dim
        ));
    }
    Ok((reply, cfg))
}

/// The learner host's allocation of host ids and actor ids. Saved with every new host
/// ([`Allocator::save`]) and reloaded by a restarted bridge ([`Allocator::load_or_new`]), so the
/// hosts that joined its predecessor keep their ids and their frames are not refused.
#[derive(Debug, Serialize, Deserialize)]
pub struct Allocator {
    /// Ids `0..local_actors` belong to the learner host's own actors.
    next_actor: u32,
    max_actors: u32,
    protocol_version: u32,
    wire_version: u16,
    hosts: BTreeMap<String, (u32, Vec<u32>)>,
}

impl Allocator {
    /// An allocator for a run of `max_actors` actor ids whose first `local_actors` are taken.
    pub fn new(
        local_actors: u32,
        max_actors: u32,
        protocol_version: u32,
        wire_version: u16,
    ) -> Self {
        Self {
            next_actor: local_actors,
            max_actors,
            protocol_version,
            wire_version,
            hosts: BTreeMap::new(),
        }
    }

    /// The host id and actor ids for `req`, or why it is refused (naming values and peer).
    pub fn allocate(&mut self, req: &JoinRequest) -> Result<(u32, Vec<u32>), String> {
        let who = format!("host {:?}", req.name);
        if req.protocol_version != self.protocol_version {
            return Err(format!(
                "protocol version mismatch: the learner host has {}, {who} has {}",
                self.protocol_version, req.protocol_version
            ));
        }
        if req.wire_version != self.wire_version {
            return Err(format!(
                "bridge frame format mismatch: the learner host speaks {}, {who} speaks {}",
                self.wire_version, req.wire_version
            ));
        }
        if req.name.is_empty() || req.name.len() > 64 {
            return Err(format!("{who}: a host name must be 1..=64 characters"));
        }
        if let Some((host, ids)) = self.hosts.get(&req.name) {
            if ids.len() as u32 != req.actors {
                return Err(format!(
                    "{who} joined before with {} actors and now asks for {}: restart it with --actors {}",
                    ids.len(),
                    req.actors,
                    ids.len()
                ));
            }
            return Ok((*host, ids.clone()));
        }
        // A saved allocation is checked on load, so `next_actor <= max_actors`; saturating all
        // the same, so a bad one refuses joins instead of wrapping around.
        let free = self.max_actors.saturating_sub(self.next_actor);
        if req.actors == 0 || req.actors > free {
            return Err(format!(
                "{who} asks for {} actors; the run has {free} actor ids left of run.max_actors = {}",
                req.actors, self.max_actors
            ));
        }
        let host = self.hosts.len() as u32 + 1;
        let ids: Vec<u32> = (self.next_actor..self.next_actor + req.actors).collect();
        self.next_actor += req.actors;
        self.hosts.insert(req.name.clone(), (host, ids.clone()));
        Ok((host, ids))
    }

    /// The allocation saved in `path` if there is one of this run (same actor-id split,
    /// protocol and frame format), else a fresh one.
    pub fn load_or_new(
        path: Option<&std::path::Path>,
        local_actors: u32,
        max_actors: u32,
        protocol_version: u32,
        wire_version: u16,
    ) -> Self {
        let saved = path.and_then(|p| std::fs::read(p).ok()).unwrap_or_default();
        Self::from_saved(
            &saved,
            local_actors,
            max_actors,
            protocol_version,
            wire_version,
        )
    }

    /// The allocation `saved` holds (the bytes of a [`Self::save`]d file) if it is one of this
    /// run (same actor-id split, protocol and frame format) and consistent, else a fresh one.
    pub fn from_saved(
        saved: &[u8],
        local_actors: u32,
        max_actors: u32,
        protocol_version: u32,
        wire_version: u16,
    ) -> Self {
        let fresh = Self::new(local_actors, max_actors, protocol_version, wire_version);
        let saved: Option<Self> = serde_json::from_slice(saved).ok();
        match saved {
            Some(a)
                if a.max_actors == max_actors
                    && a.protocol_version == protocol_version
                    && a.wire_version == wire_version
                    && a.next_actor >= local_actors
                    && a.next_actor <= max_actors
                    && a.consistent(local_actors) =>
            {
                a
            }
            _ => fresh,
        }
    }

    /// Whether a reloaded allocation could have been made by [`Self::allocate`]: host ids 1..=n,
    /// each actor id in `local_actors..next_actor` and given to one host only. Anything else (a
    /// file edited or torn) is replaced by a fresh allocation.
    fn consistent(&self, local_actors: u32) -> bool {
        let mut hosts: Vec<u32> = self.hosts.values().map(|(h, _)| *h).collect();
        hosts.sort_unstable();
        let mut ids: Vec<u32> = self.hosts.values().flat_map(|(_, v)| v.clone()).collect();
        let n = ids.len();
        ids.sort_unstable();
        ids.dedup();
        hosts.iter().enumerate().all(|(i, h)| *h == i as u32 + 1)
            && ids.len() == n
            && ids
                .iter()
                .all(|&id| id >= local_actors && id < self.next_actor)
    }

    /// Writes the allocation to `path` atomically.
    pub fn save(&self, path: &std::path::Path) -> std::io::Result<()> {
        crate::stats::write_json(path, self)
    }

    /// Every host that joined: its name, host id and actor ids.
    pub fn hosts(&self) -> impl Iterator<Item = (&str, u32, &[u32])> {
        self.hosts
            .iter()
            .map(|(n, (h, ids))| (n.as_str(), *h, ids.as_slice()))
    }

    /// The name of host `host`, if it joined.
    pub fn name_of(&self, host: u32) -> Option<&str> {
        self.hosts
            .iter()
            .find(|(_, (h, _))| *h == host)
            .map(|(n, _)| n.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(name: &str, actors: u32) -> JoinRequest {
        JoinRequest {
            protocol_version: 3,
            wire_version: 1,
            name: name.into(),
            actors,
            synthetic: false,
        }
    }

    #[test]
    fn synthetic_actors_join_only_a_bench_run() {
        let synthetic = JoinRequest {
            synthetic: true,
            ..req("s", 1)
        };
        let why = refuse_synthetic(&synthetic, false).unwrap_err();
        assert!(why.contains("host \"s\" runs synthetic actors"), "{why}");
        assert_eq!(refuse_synthetic(&synthetic, true), Ok(()));
        assert_eq!(refuse_synthetic(&req("r", 1), false), Ok(()));
        // A request of a build without the field reads as not synthetic.
        let old: JoinRequest = serde_json::from_str(
            r#"{"protocol_version":3,"wire_version":1,"name":"o","actors":1}"#,
        )
        .unwrap();
        assert!(!old.synthetic);
    }

    #[test]
    fn ids_are_unique_across_hosts_and_a_rejoin_gets_its_own_back() {
        let mut a = Allocator::new(2, 10, 3, 1);
        assert_eq!(a.allocate(&req("a", 3)), Ok((1, vec![2, 3, 4])));
        assert_eq!(a.allocate(&req("b", 2)), Ok((2, vec![5, 6])));
        assert_eq!(a.allocate(&req("a", 3)), Ok((1, vec![2, 3, 4])), "rejoin");
        assert_eq!(a.name_of(2), Some("b"));
        let e = a.allocate(&req("c", 4)).unwrap_err();
        assert!(
            e.contains("3 actor ids left") && e.contains("run.max_actors = 10"),
            "{e}"
        );
        let e = a.allocate(&req("a", 2)).unwrap_err();
        assert!(e.contains("--actors 3"), "{e}");
    }

    #[test]
    fn a_restarted_bridge_reloads_the_allocation() {
        let dir = std::env::temp_dir().join(format!("nf-alloc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bridge-hosts.json");
        let mut a = Allocator::new(1, 10, 3, 1);
        assert_eq!(a.allocate(&req("a", 2)), Ok((1, vec![1, 2])));
        a.save(&path).unwrap();
        let mut b = Allocator::load_or_new(Some(&path), 1, 10, 3, 1);
        assert_eq!(b.name_of(1), Some("a"));
        assert_eq!(
            b.allocate(&req("a", 2)),
            Ok((1, vec![1, 2])),
            "same ids again"
        );
        assert_eq!(
            b.allocate(&req("b", 1)),
            Ok((2, vec![3])),
            "no id handed out twice"
        );
        // Another run's split (here: another max_actors) is not reused.
        let c = Allocator::load_or_new(Some(&path), 1, 20, 3, 1);
        assert_eq!(c.name_of(1), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn another_version_is_refused_by_name() {
        let mut a = Allocator::new(0, 10, 3, 1);
        let mut r = req("old", 1);
        r.protocol_version = 2;
        let e = a.allocate(&r).unwrap_err();
        assert_eq!(
            e,
            "protocol version mismatch: the learner host has 3, host \"old\" has 2"
        );
        let mut r = req("odd", 1);
        r.wire_version = 9;
        assert!(a.allocate(&r).unwrap_err().contains("speaks 9"));
    }

    /// A saved allocation that `allocate` could not have made (ids given twice, ids of the
    /// learner host's own actors, ids beyond the run, host ids with holes) is not reused: a
    /// restarted bridge starts afresh instead of handing out an id twice.
    #[test]
    fn an_inconsistent_saved_allocation_is_replaced_by_a_fresh_one() {
        let mut a = Allocator::new(1, 10, 3, 1);
        a.allocate(&req("a", 2)).unwrap();
        let good = serde_json::to_string(&a).unwrap();
        let b = Allocator::from_saved(good.as_bytes(), 1, 10, 3, 1);
        assert_eq!(b.name_of(1), Some("a"), "a consistent file is reused");
        for (what, bad) in [
            ("an id given twice", good.replace("[1,2]", "[1,1]")),
            ("a local actor's id", good.replace("[1,2]", "[0,1]")),
            ("an id at next_actor", good.replace("[1,2]", "[1,3]")),
            ("a host id with a hole", good.replace("[1,[", "[2,[")),
            (
                "next_actor beyond the run",
                good.replace("\"next_actor\":3", "\"next_actor\":11"),
            ),
            ("not JSON", "{".to_string()),
        ] {
            assert_ne!(bad, good, "{what}: the edit did not apply");
            let c = Allocator::from_saved(bad.as_bytes(), 1, 10, 3, 1);
            assert_eq!(c.name_of(1), None, "{what}: reused");
            assert_eq!(c.hosts().count(), 0, "{what}");
        }
    }

    fn reply(cfg: &RunConfig) -> JoinReply {
        JoinReply {
            host: 1,
            actor_ids: vec![2, 3],
            config_toml: cfg.to_toml(),
            config_hash: cfg.config_hash(),
            obs_dim: cfg.env.obs_dim() as u32,
            run: 9,
        }
    }

    /// The joining host takes a reply only if it is what it asked for, and says what is wrong
    /// otherwise.
    #[test]
    fn a_join_reply_is_taken_only_if_it_is_what_was_asked_for() {
        let cfg = RunConfig::embedded_default().unwrap();
        let bytes = |r: &JoinReply| serde_json::to_vec(r).unwrap();
        let (got, c) = check_reply(&bytes(&reply(&cfg)), 2).expect("a valid reply");
        assert_eq!(
            (got.host, got.actor_ids, c.config_hash()),
            (1, vec![2, 3], cfg.config_hash())
        );
        let max = cfg.run.max_actors;
        type Edit = Box<dyn Fn(&mut JoinReply)>;
        let cases: Vec<(Edit, &str)> = vec![
            (
                Box::new(|r| r.actor_ids = vec![2]),
                "actor ids [2] for 2 actors",
            ),
            (
                Box::new(|r| r.actor_ids = vec![2, 2]),
                "actor ids [2, 2] for 2 actors",
            ),
            (
                Box::new(move |r| r.actor_ids = vec![2, max]),
                "not below run.max_actors",
            ),
            (Box::new(|r| r.host = 0), "host id 0"),
            (Box::new(|r| r.obs_dim += 1), "observations of"),
            (Box::new(|r| r.config_hash ^= 1), "config hash mismatch"),
            (
                Box::new(|r| r.config_toml.push_str("\n[nosuch]\n")),
                "the learner host's config",
            ),
        ];
        for (edit, want) in cases {
            let mut r = reply(&cfg);
            edit(&mut r);
            let e = check_reply(&bytes(&r), 2).unwrap_err();
            assert!(e.contains(want), "{want}: {e}");
        }
        let e = check_reply(b"{\"host\": 1", 2).unwrap_err();
        assert!(e.contains("not what this bridge reads"), "{e}");
    }
}
