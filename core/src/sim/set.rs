//! World sets (`[env.world] set = "DIR"`): the worlds a generated set's `index.json` lists (as
//! `launcher worlds generate` writes them), or in a folder without an index every `*.toml`, are
//! the members, and each episode draws one uniformly from the env's own random stream.
//!
//! A member contributes its `[world]` table's `map`, `boundary` and `obstacles` (its other
//! sections, such as a generated world's `[robot] start`, are ignored in a set); the run's own
//! `world.random_obstacles` and `world.movers` apply in every member. The set is read once per
//! process and shared by its envs; an episode's world is built when it is drawn.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};

use super::config::world::prepare_world_layer;
use super::config::{EnvConfig, WorldConfig};
use super::map::OccupancyGrid;
use super::SimError;

/// Most worlds of one set.
pub const MAX_SET_WORLDS: usize = 100_000;

/// One member: its world (with the run's movers and random obstacles) and its map.
#[derive(Debug)]
pub struct Member {
    /// The file it came from.
    pub file: PathBuf,
    /// The world an episode in it is built from.
    pub world: WorldConfig,
    /// Its map, if any.
    pub map: Option<Arc<OccupancyGrid>>,
}

/// A loaded set.
pub type WorldSet = Arc<Vec<Member>>;

/// Why a set could not be used (each message names the folder or the member file).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SetError {
    /// The folder could not be listed.
    #[error("world set {}: {source}", dir.display())]
    Dir {
        /// The set's folder.
        dir: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The folder holds no `*.toml`, or too many.
    #[error("world set {}: {reason}", dir.display())]
    Size {
        /// The set's folder.
        dir: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A member did not read, parse or validate.
    #[error("world set member {}: {reason}", file.display())]
    Member {
        /// The member's file.
        file: PathBuf,
        /// Its error.
        reason: String,
    },
}

/// The members of `dir`: the files its `index.json` lists (a generated set's index: its
/// `worlds[].file`), or without an index every `*.toml` in it, sorted by name.
fn members_of(dir: &Path) -> Result<Vec<PathBuf>, SetError> {
    let index = dir.join("index.json");
    let files: Vec<PathBuf> = if index.exists() {
        let bad = |reason: String| SetError::Size {
            dir: dir.to_path_buf(),
            reason: format!("index.json: {reason}"),
        };
        let text = std::fs::read_to_string(&index).map_err(|e| bad(e.to_string()))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let worlds = v["worlds"]
            .as_array()
            .ok_or_else(|| bad("no \"worlds\" list".into()))?;
        worlds
            .iter()
            .map(|w| {
                w["file"]
                    .as_str()
                    .filter(|f| !f.contains('/') && !f.contains('\\') && f.ends_with(".toml"))
                    .map(|f| dir.join(f))
                    .ok_or_else(|| bad(format!("{w}: \"file\" must name a .toml in the folder")))
            })
            .collect::<Result<_, _>>()?
    } else {
        let rd = std::fs::read_dir(dir).map_err(|source| SetError::Dir {
            dir: dir.to_path_buf(),
            source,
        })?;
        let mut files: Vec<PathBuf> = rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        files
    };
    if files.is_empty() {
        return Err(SetError::Size {
            dir: dir.to_path_buf(),
            reason: "no *.toml world files".into(),
        });
    }
    if files.len() > MAX_SET_WORLDS {
        return Err(SetError::Size {
            dir: dir.to_path_buf(),
            reason: format!("{} worlds: at most {MAX_SET_WORLDS}", files.len()),
        });
    }
    Ok(files)
}

/// Loads and checks the set of `cfg.world.set` (cached per process and folder): every member,
/// with the run's movers and random obstacles, must make a valid env whose first episode can be
/// laid out.
pub fn open(cfg: &EnvConfig, dir: &Path) -> Result<WorldSet, SimError> {
    /// Loaded sets by (folder, the run settings their checks depended on).
    type Cache = HashMap<(PathBuf, String), Weak<Vec<Member>>>;
    static CACHE: Mutex<Option<Cache>> = Mutex::new(None);
    // The members depend on the run's movers, random obstacles and robot (the checks).
    let key = (
        std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf()),
        format!(
            "{:?}{:?}{:?}",
            cfg.world.movers, cfg.world.random_obstacles, cfg.robot
        ),
    );
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    let cache = cache.get_or_insert_with(HashMap::new);
    if let Some(s) = cache.get(&key).and_then(Weak::upgrade) {
        return Ok(s);
    }
    let mut members = Vec::new();
    for file in members_of(dir)? {
        let bad = |reason: String| SetError::Member {
            file: file.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&file).map_err(|e| bad(e.to_string()))?;
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        let mut w = match table.remove("world") {
            Some(toml::Value::Table(w)) => w,
            _ => return Err(bad("no [world] table".into()).into()),
        };
        prepare_world_layer(&mut w, file.parent());
        for k in w.keys() {
            if !matches!(k.as_str(), "map" | "boundary" | "obstacles") {
                return Err(bad(format!(
                    "world.{k}: a set member gives only map, boundary and obstacles"
                ))
                .into());
            }
        }
        // Key by key, so that a mistyped one is named.
        fn take<T: serde::de::DeserializeOwned>(
            w: &mut toml::Table,
            key: &str,
        ) -> Result<Option<T>, String> {
            w.remove(key)
                .map(|v| {
                    v.try_into()
                        .map_err(|e: toml::de::Error| format!("world.{key}: {}", e.message()))
                })
                .transpose()
        }
        let map: Option<String> = take(&mut w, "map").map_err(bad)?;
        let boundary = take(&mut w, "boundary").map_err(bad)?;
        let obstacles = take(&mut w, "obstacles").map_err(bad)?;
        let world = WorldConfig {
            boundary: boundary.unwrap_or(if map.is_some() {
                super::config::BoundaryConfig::None
            } else {
                super::config::BoundaryConfig::default()
            }),
            map,
            obstacles: obstacles.unwrap_or_default(),
            set: None,
            random_obstacles: cfg.world.random_obstacles.clone(),
            movers: cfg.world.movers.clone(),
        };
        let one = EnvConfig {
            world: world.clone(),
            ..cfg.clone()
        };
        // A full env of the member (validation, its map, a first episode laid out), so that a
        // member the robot cannot start in is refused here, by name.
        super::Env::new(&one, 0).map_err(|e| bad(e.to_string()))?;
        let map = one.open_map().map_err(|e| bad(e.to_string()))?;
        members.push(Member { file, world, map });
    }
    let set = Arc::new(members);
    cache.retain(|_, w| w.strong_count() > 0);
    cache.insert(key, Arc::downgrade(&set));
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::generate::{generate, GeneratorConfig};
    use crate::sim::{Env, StartConfig};

    fn tmp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("navfleet-set-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A run config over a set in `dir` (uniform starts: the generated starts are one point).
    fn over(dir: &Path) -> EnvConfig {
        let mut cfg: EnvConfig = toml::from_str(&format!(
            "[world]\nset = {:?}\n[robot]\nstart = {{ kind = \"uniform\", clearance = 0.3 }}\n",
            dir.display().to_string()
        ))
        .unwrap();
        cfg.episode.max_steps = 20;
        cfg
    }

    #[test]
    fn episodes_draw_their_world_from_the_set() {
        let d = tmp("draw");
        let mut worlds = Vec::new();
        for i in 0..3 {
            let w = generate(&GeneratorConfig::default(), 100 + i).unwrap();
            let mut world = toml::Table::new();
            world.insert(
                "boundary".into(),
                toml::Value::try_from(&w.world.boundary).unwrap(),
            );
            world.insert(
                "obstacles".into(),
                toml::Value::try_from(&w.world.obstacles).unwrap(),
            );
            let mut t = toml::Table::new();
            t.insert("world".into(), world.into());
            std::fs::write(d.join(format!("w{i}.toml")), toml::to_string(&t).unwrap()).unwrap();
            worlds.push(w.world);
        }
        let cfg = over(&d);
        let mut env = Env::new(&cfg, 3).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..30 {
            env.reset();
            let file = env.set_member().unwrap().to_path_buf();
            let k: usize = file.file_stem().unwrap().to_str().unwrap()[1..]
                .parse()
                .unwrap();
            // The episode's obstacles are that member's.
            assert_eq!(env.obstacles().len(), worlds[k].obstacles.len(), "{file:?}");
            seen.insert(k);
        }
        assert_eq!(seen.len(), 3, "every member drawn in 30 episodes");
        // Same seed, same members in the same order.
        let order = |seed| {
            let mut e = Env::new(&cfg, seed).unwrap();
            (0..10)
                .map(|_| {
                    e.reset();
                    e.set_member().unwrap().to_path_buf()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(order(5), order(5));
        assert_ne!(order(5), order(6));
        assert!(matches!(cfg.robot.start, StartConfig::Uniform { .. }));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_sets_are_errors_naming_the_folder_or_the_member() {
        let d = tmp("bad");
        let e = Env::new(&over(&d), 1).unwrap_err().to_string();
        assert!(
            e.contains("no *.toml") && e.contains(&d.display().to_string()),
            "{e}"
        );
        std::fs::write(d.join("a.toml"), "[world]\nobstacles = 3\n").unwrap();
        let e = Env::new(&over(&d), 1).unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("obstacles"), "{e}");
        std::fs::write(d.join("a.toml"), "[world]\nmovers = {}\n").unwrap();
        let e = Env::new(&over(&d), 1).unwrap_err().to_string();
        assert!(e.contains("a.toml") && e.contains("world.movers"), "{e}");
        std::fs::write(
            d.join("a.toml"),
            "[world]\nboundary = { kind = \"rect\", width = 0.2, height = 0.2 }\nobstacles = []\n",
        )
        .unwrap();
        let e = Env::new(&over(&d), 1).unwrap_err().to_string();
        assert!(e.contains("a.toml"), "{e}");
        let missing = over(&d.join("nope"));
        let e = Env::new(&missing, 1).unwrap_err().to_string();
        assert!(e.contains("nope"), "{e}");
        let mut both = over(&d);
        both.world.map = Some("x.yaml".into());
        let e = both.validate().unwrap_err().to_string();
        assert!(e.contains("world.map") && e.contains("not both"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
