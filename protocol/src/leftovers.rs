//! Leftovers of dead runs: the files a navfleet run prefix occupies in `/dev/shm` and under the
//! iceoryx2 roots, whether that run is still alive, and removing the files of dead runs only
//! (`launcher clean`); plus [`RunClaim`], the lock a launcher holds from before its run's first
//! iceoryx2 file exists until the run's files are gone.
//!
//! **The liveness rule.** A run prefix is *alive*, and its files are never touched, when any of
//! these holds:
//! - one of its iceoryx2 nodes is alive: iceoryx2's node listing for that prefix (under the
//!   per-user root and the legacy `/tmp/iceoryx2`) reports it `Alive`, i.e. its process still
//!   holds the node's monitoring lock (a file lock the kernel drops when the process dies, so a
//!   recycled pid never makes a dead node look alive);
//! - its launcher's claim file is locked (the launcher takes it before it creates any file of
//!   the run, so a run that is still starting up counts as alive);
//! - liveness cannot be decided: a node iceoryx2 reports `Inaccessible`, a node listing or a
//!   claim that cannot be read. Such a prefix is reported and left alone.
//!
//! Otherwise the run is *dead*: every node is `Dead` (its process ended without cleaning up) or
//! gone, and no launcher holds its claim. Only prefixes of launcher runs (`nf_<name>_<hex8>_`)
//! are scanned; the test suite's own prefixes clean up after themselves.

use crate::error::RootError;
use crate::root::{self, LEGACY_ROOT};
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use std::fs::{File, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Where iceoryx2 keeps a run's shared-memory segments (whatever the root).
pub const SHM_DIR: &str = "/dev/shm";

/// The launcher's claim file of a run prefix is named `<prefix>` + this, in the per-user root.
const CLAIM_SUFFIX: &str = "launcher.claim";

/// Inspecting or removing leftovers, or claiming a run prefix, failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum LeftoverError {
    /// The per-user iceoryx2 root is unusable.
    #[error(transparent)]
    Root(#[from] RootError),
    /// The run is alive; its files are left alone.
    #[error("run prefix {prefix:?} is alive ({why}); its files are left alone")]
    Alive {
        /// The run prefix.
        prefix: String,
        /// Why it counts as alive.
        why: String,
    },
    /// Another launcher already holds the claim of this prefix.
    #[error("run prefix {prefix:?} is already claimed by launcher pid {pid} ({})", path.display())]
    Claimed {
        /// The run prefix.
        prefix: String,
        /// The holder's pid as it wrote it into the claim file.
        pid: String,
        /// The claim file.
        path: PathBuf,
    },
    /// A file operation failed.
    #[error("{action} {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done ("removing", "locking", ...).
        action: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// The prefix of a launcher run at the start of an iceoryx2 file name: `nf_`, up to 8 ASCII
/// letters or digits, `_`, 8 lowercase hex digits, `_` (what the launcher's `run_prefix`
/// makes). `None` for every other file.
pub fn run_prefix_of(file_name: &str) -> Option<&str> {
    let rest = file_name.strip_prefix("nf_")?;
    let name_len = rest.find('_')?;
    if name_len > 8 || !rest[..name_len].bytes().all(|b| b.is_ascii_alphanumeric()) {
        return None;
    }
    let hex = rest.get(name_len + 1..name_len + 9)?;
    if !hex
        .bytes()
        .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
    {
        return None;
    }
    if rest.as_bytes().get(name_len + 9) != Some(&b'_') {
        return None;
    }
    Some(&file_name[..3 + name_len + 10])
}

/// The roots whose files and nodes belong to navfleet runs of this user: the per-user root,
/// and the legacy shared root when it exists (runs of older builds).
fn roots() -> Vec<PathBuf> {
    let mut v = vec![root::iox_root()];
    if Path::new(LEGACY_ROOT).is_dir() {
        v.push(PathBuf::from(LEGACY_ROOT));
    }
    v
}

/// Every file of `prefix`: in `/dev/shm` (flat) and anywhere under the roots, including the
/// `global_mgmt` segment and the launcher's claim, sorted.
pub fn run_files(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect(
        Path::new(SHM_DIR),
        false,
        &mut |name| name.starts_with(prefix),
        &mut out,
    );
    for r in roots() {
        collect(&r, true, &mut |name| name.starts_with(prefix), &mut out);
    }
    out.sort();
    out.dedup();
    out
}

/// Appends the files under `dir` whose name `keep` accepts (recursing into directories if
/// `deep`; symlinks are never followed).
fn collect(dir: &Path, deep: bool, keep: &mut dyn FnMut(&str) -> bool, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        let path = entry.path();
        if kind.is_dir() {
            if deep {
                collect(&path, deep, keep, out);
            }
        } else if keep(&entry.file_name().to_string_lossy()) {
            out.push(path);
        }
    }
}

/// The launcher run prefixes that own at least one file in `/dev/shm` or under the roots.
pub fn run_prefixes() -> Vec<String> {
    let mut files = Vec::new();
    let mut is_run = |name: &str| run_prefix_of(name).is_some();
    collect(Path::new(SHM_DIR), false, &mut is_run, &mut files);
    for r in roots() {
        collect(&r, true, &mut is_run, &mut files);
    }
    let mut prefixes: Vec<String> = files
        .iter()
        .filter_map(|p| p.file_name())
        .filter_map(|n| run_prefix_of(&n.to_string_lossy()).map(str::to_string))
        .collect();
    prefixes.sort();
    prefixes.dedup();
    prefixes
}

/// Whether a run is alive, and why (see the module doc for the rule).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Liveness {
    /// Alive or undecidable: never touched.
    Alive(String),
    /// Dead: its files may be removed.
    Dead(String),
}

impl Liveness {
    /// Whether the run counts as dead.
    pub fn is_dead(&self) -> bool {
        matches!(self, Liveness::Dead(_))
    }

    /// The reason.
    pub fn why(&self) -> &str {
        match self {
            Liveness::Alive(w) | Liveness::Dead(w) => w,
        }
    }
}

/// One run prefix's files and liveness.
#[derive(Debug, Clone)]
pub struct RunLeftovers {
    /// The run prefix.
    pub prefix: String,
    /// Its files ([`run_files`]).
    pub files: Vec<PathBuf>,
    /// Their total size in bytes.
    pub bytes: u64,
    /// Alive or dead, and why.
    pub liveness: Liveness,
}

/// Every launcher run prefix with files, with its liveness, sorted by prefix.
pub fn scan() -> Vec<RunLeftovers> {
    run_prefixes().iter().map(|p| inspect(p)).collect()
}

/// The files and liveness of one run prefix.
pub fn inspect(prefix: &str) -> RunLeftovers {
    let files = run_files(prefix);
    let bytes = files
        .iter()
        .filter_map(|f| std::fs::symlink_metadata(f).ok())
        .map(|m| m.len())
        .sum();
    RunLeftovers {
        prefix: prefix.to_string(),
        files,
        bytes,
        liveness: liveness(prefix),
    }
}

/// Decides whether the run of `prefix` is alive (the module doc's rule).
pub fn liveness(prefix: &str) -> Liveness {
    let mut alive = Vec::new();
    let mut dead = Vec::new();
    for r in roots() {
        nodes_under(&r, prefix, &mut alive, &mut dead);
    }
    let claim = claim_state(&claim_path(prefix));
    match &claim {
        ClaimState::Held(pid) => alive.push(format!("launcher pid {pid} holds the run's claim")),
        ClaimState::Unknown(e) => alive.push(format!("cannot read the run's claim: {e}")),
        ClaimState::Stale(_) | ClaimState::Absent => {}
    }
    if !alive.is_empty() {
        return Liveness::Alive(alive.join("; "));
    }
    let nodes = if dead.is_empty() {
        "no iceoryx2 node left".to_string()
    } else {
        format!(
            "no live iceoryx2 node ({} dead: {})",
            dead.len(),
            dead.join(", ")
        )
    };
    let launcher = match claim {
        ClaimState::Stale(pid) => format!("launcher pid {pid} no longer holds the run's claim"),
        _ => "no launcher claim".to_string(),
    };
    Liveness::Dead(format!("{nodes}; {launcher}"))
}

/// Lists the nodes of `prefix` under `root`: live (or undecidable) ones into `alive`, dead ones
/// into `dead`, each as "name pid N".
fn nodes_under(root: &Path, prefix: &str, alive: &mut Vec<String>, dead: &mut Vec<String>) {
    if !root.join("nodes").is_dir() {
        return;
    }
    let config = match listing_config(root, prefix) {
        Ok(c) => c,
        Err(e) => {
            alive.push(format!("cannot list nodes under {}: {e}", root.display()));
            return;
        }
    };
    let describe = |v: &dyn NodeView| match v.details() {
        Some(d) => format!(
            "{} pid {}",
            if d.name().as_str().is_empty() {
                "node"
            } else {
                d.name().as_str()
            },
            d.process_id().value()
        ),
        None => format!("node {}", v.id()),
    };
    let listed = Node::<crate::Ipc>::list(&config, |state| {
        match &state {
            NodeState::Alive(v) => alive.push(format!("{} is alive", describe(v))),
            NodeState::Dead(v) => dead.push(describe(v)),
            NodeState::Inaccessible(id) => {
                alive.push(format!("node {id} is inaccessible (cannot tell)"))
            }
            // Missing or inconsistent node files: nothing can be alive behind them.
            NodeState::Undefined(id) => dead.push(format!("node {id} (undefined)")),
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        alive.push(format!("cannot list nodes under {}: {e}", root.display()));
    }
}

/// An iceoryx2 config that lists the nodes of `prefix` under `root` (no directory is created).
fn listing_config(root: &Path, prefix: &str) -> Result<Config, String> {
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| format!("prefix {prefix:?}: {e:?}"))?;
    config.global.set_root_path(&root_path(root)?);
    Ok(config)
}

/// `root` as an iceoryx2 path with the trailing slash iceoryx2's own default has.
pub(crate) fn root_path(root: &Path) -> Result<iceoryx2::prelude::Path, String> {
    let text = format!("{}/", root.display().to_string().trim_end_matches('/'));
    iceoryx2::prelude::Path::new(text.as_bytes()).map_err(|e| format!("path {text:?}: {e:?}"))
}

/// Removes every file of a dead run and the node directories that held only its files; refuses
/// (and removes nothing) when the run is alive, deciding liveness afresh. Returns the files
/// removed and their bytes.
pub fn remove_dead(prefix: &str) -> Result<(usize, u64), LeftoverError> {
    let now = inspect(prefix);
    if let Liveness::Alive(why) = now.liveness {
        return Err(LeftoverError::Alive {
            prefix: prefix.to_string(),
            why,
        });
    }
    let mut bytes = 0;
    for f in &now.files {
        let len = std::fs::symlink_metadata(f).map(|m| m.len()).unwrap_or(0);
        match std::fs::remove_file(f) {
            Ok(()) => bytes += len,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(LeftoverError::Io {
                    path: f.clone(),
                    action: "removing",
                    source,
                })
            }
        }
    }
    remove_empty_node_dirs(&now.files);
    Ok((now.files.len(), bytes))
}

/// Removes the now empty per-node directories (`<root>/nodes/<node id>/`) that held `files`.
pub(crate) fn remove_empty_node_dirs(files: &[PathBuf]) {
    for f in files {
        let Some(dir) = f.parent() else { continue };
        let in_nodes = dir
            .parent()
            .and_then(Path::file_name)
            .is_some_and(|n| n == "nodes");
        if in_nodes {
            // Fails (and is left) unless empty: another prefix's node files keep it.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// The claim file of a run prefix: `<per-user root>/<prefix>launcher.claim`.
pub fn claim_path(prefix: &str) -> PathBuf {
    root::iox_root().join(format!("{prefix}{CLAIM_SUFFIX}"))
}

/// What a claim file says about its launcher.
enum ClaimState {
    Absent,
    /// Locked by the launcher with this pid.
    Held(String),
    /// Not locked: the launcher with this pid is gone.
    Stale(String),
    /// Could not be opened or locked.
    Unknown(String),
}

fn claim_state(path: &Path) -> ClaimState {
    let mut file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return ClaimState::Absent,
        Err(e) => return ClaimState::Unknown(format!("{}: {e}", path.display())),
    };
    let mut pid = String::new();
    let _ = file.read_to_string(&mut pid);
    let pid = pid.trim().to_string();
    match file.try_lock() {
        // Dropping the file at the end of this function releases the probe's lock.
        Ok(()) => ClaimState::Stale(pid),
        Err(TryLockError::WouldBlock) => ClaimState::Held(pid),
        Err(TryLockError::Error(e)) => ClaimState::Unknown(format!("{}: {e}", path.display())),
    }
}

/// A launcher's claim of its run prefix: an exclusively locked file in the per-user root that
/// holds the launcher's pid. While it is held the run counts as alive whatever its nodes say;
/// the kernel drops the lock when the launcher dies. Dropping it removes the file.
#[derive(Debug)]
pub struct RunClaim {
    file: Option<File>,
    path: PathBuf,
}

impl RunClaim {
    /// Claims `prefix` for this process (creating the per-user root if needed).
    pub fn acquire(prefix: &str) -> Result<Self, LeftoverError> {
        crate::validate_prefix(prefix).map_err(|e| LeftoverError::Io {
            path: claim_path(prefix),
            action: "claiming",
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()),
        })?;
        root::ensure_root()?;
        let path = claim_path(prefix);
        let io = |action| {
            let path = path.clone();
            move |source| LeftoverError::Io {
                path,
                action,
                source,
            }
        };
        let mut file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io("creating"))?;
        // A `launcher clean` probing the claim holds its lock for a moment: retry briefly
        // before calling it taken (prefixes are unique per launch, so a real holder is rare).
        let mut attempts = 0;
        loop {
            match file.try_lock() {
                Ok(()) => break,
                Err(TryLockError::WouldBlock) if attempts < 50 => {
                    attempts += 1;
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                Err(TryLockError::WouldBlock) => {
                    let mut pid = String::new();
                    let _ = file.read_to_string(&mut pid);
                    return Err(LeftoverError::Claimed {
                        prefix: prefix.to_string(),
                        pid: pid.trim().to_string(),
                        path,
                    });
                }
                Err(TryLockError::Error(e)) => return Err(io("locking")(e)),
            }
        }
        file.set_len(0).map_err(io("writing"))?;
        writeln!(file, "{}", std::process::id()).map_err(io("writing"))?;
        Ok(Self {
            file: Some(file),
            path,
        })
    }

    /// The claim file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RunClaim {
    fn drop(&mut self) {
        // Unlink while still holding the lock, then release it.
        let _ = std::fs::remove_file(&self.path);
        self.file.take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn launcher_run_prefixes_are_recognised_at_the_start_of_file_names() {
        assert_eq!(
            run_prefix_of("nf_navfleet_0a1b2c3d_abcdef.dynamic"),
            Some("nf_navfleet_0a1b2c3d_")
        );
        assert_eq!(run_prefix_of("nf__0a1b2c3d_x"), Some("nf__0a1b2c3d_"));
        assert_eq!(
            run_prefix_of("nf_x_deadbeef_launcher.claim"),
            Some("nf_x_deadbeef_")
        );
        for other in [
            "nft123_1a_tag_x",         // a test prefix
            "nf_navfleet9_0a1b2c3d_x", // name longer than 8
            "nf_x_0A1B2C3D_y",         // upper-case hex
            "nf_x_0a1b2c3_y",          // 7 hex digits
            "nf_x_0a1b2c3d",           // no closing underscore
            "iox2_abc",
        ] {
            assert_eq!(run_prefix_of(other), None, "{other}");
        }
    }

    #[test]
    fn a_claim_is_exclusive_names_its_holder_and_marks_the_run_alive() {
        let prefix = format!("nf_t{}_{:08x}_", std::process::id() % 10000, 0x0c1a_1e00u32);
        let claim = RunClaim::acquire(&prefix).unwrap();
        let again = RunClaim::acquire(&prefix).unwrap_err().to_string();
        assert!(
            again.contains(&prefix) && again.contains(&std::process::id().to_string()),
            "{again}"
        );
        let live = liveness(&prefix);
        assert!(
            !live.is_dead() && live.why().contains("holds the run's claim"),
            "{live:?}"
        );
        assert!(matches!(
            remove_dead(&prefix),
            Err(LeftoverError::Alive { .. })
        ));
        assert!(claim.path().exists());
        drop(claim);
        assert!(!claim_path(&prefix).exists());
        assert!(liveness(&prefix).is_dead());
    }

    #[test]
    fn a_stale_claim_makes_a_dead_run_that_clean_removes() {
        let prefix = format!("nf_s{}_{:08x}_", std::process::id() % 10000, 0x5a1e_0000u32);
        root::ensure_root().unwrap();
        let path = claim_path(&prefix);
        std::fs::write(&path, "4242\n").unwrap();
        let shm = Path::new(SHM_DIR).join(format!("{prefix}probe.dynamic"));
        std::fs::write(&shm, [0u8; 100]).unwrap();
        let l = inspect(&prefix);
        assert_eq!(l.files, {
            let mut v = vec![path.clone(), shm.clone()];
            v.sort();
            v
        });
        assert_eq!(l.bytes, 105);
        assert_eq!(
            l.liveness,
            Liveness::Dead(
                "no iceoryx2 node left; launcher pid 4242 no longer holds the run's claim".into()
            )
        );
        assert!(run_prefixes().contains(&prefix));
        assert_eq!(remove_dead(&prefix).unwrap(), (2, 105));
        assert!(!path.exists() && !shm.exists());
    }
}
