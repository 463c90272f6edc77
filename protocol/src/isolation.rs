//! Run isolation: the run prefix that keeps runs apart, the per-run iceoryx2 configuration,
//! node creation, and inspection and removal of the files a run leaves behind.
//!
//! Every process of a run creates its node with [`create_node`] and the run's prefix; two runs
//! with different prefixes never see each other's services.

use crate::error::{NodeError, PrefixError, RootError};
use iceoryx2::prelude::*;
use std::path::PathBuf;

/// Longest accepted run prefix: iceoryx2 file names are limited to 255 bytes and carry the
/// prefix plus a service hash and suffixes.
pub const MAX_PREFIX_LEN: usize = 40;

/// Checks a run prefix: 1..=40 chars of `[A-Za-z0-9_.-]`.
pub fn validate_prefix(prefix: &str) -> Result<(), PrefixError> {
    let bad = |reason| PrefixError {
        prefix: prefix.to_string(),
        reason,
        source: None,
    };
    if prefix.is_empty() {
        return Err(bad("must not be empty"));
    }
    if prefix.len() > MAX_PREFIX_LEN {
        return Err(bad("must be at most 40 characters"));
    }
    if !prefix
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    {
        return Err(bad("only A-Z, a-z, 0-9, '_', '-' and '.' are allowed"));
    }
    Ok(())
}

/// The iceoryx2 configuration of a run: built-in defaults (never a config file from the working
/// directory or home, which would make behaviour depend on where a process starts) with the
/// run's prefix on every shared-memory and file resource, and the per-user root
/// ([`crate::root::ensure_root`], created 0700 if missing) instead of the shared `/tmp/iceoryx2`.
pub fn iox_config(prefix: &str) -> Result<Config, NodeError> {
    validate_prefix(prefix)?;
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| PrefixError {
        prefix: prefix.to_string(),
        reason: if matches!(e, SemanticStringError::ExceedsMaximumLength) {
            "too long for iceoryx2"
        } else {
            "rejected by iceoryx2"
        },
        source: Some(e),
    })?;
    let root = crate::root::ensure_root()?;
    let path = crate::leftovers::root_path(&root).map_err(|reason| RootError::Unsafe {
        path: root.clone(),
        reason: format!("not usable as an iceoryx2 path: {reason}"),
    })?;
    config.global.set_root_path(&path);
    Ok(config)
}

/// The `config/iceoryx2.toml` text that lets the official `iox2` CLI, started in the directory
/// holding `config/`, see this run's services (`iox2` has no `--prefix` flag): the run's prefix
/// and the per-user root its nodes use.
pub fn iox2_cli_config_toml(prefix: &str) -> String {
    format!(
        "# Written by navfleet: run `iox2 service list` from the directory above config/.\n[global]\nprefix = \"{prefix}\"\nroot-path = \"{}/\"\n",
        crate::root::iox_root().display()
    )
}

/// Creates a node for this run. Signal handling is left to the process (iceoryx2 would otherwise
/// swallow SIGTERM/SIGINT after a wait), and creating a node also cleans up resources of dead
/// nodes of the same prefix, which is what makes a restart after SIGKILL work.
pub fn create_node<S: Service>(prefix: &str, name: &str) -> Result<Node<S>, NodeError> {
    let config = iox_config(prefix)?;
    let node_name = NodeName::new(name).map_err(|source| NodeError::Name {
        name: name.to_string(),
        source,
    })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|source| NodeError::Create {
            name: name.to_string(),
            prefix: prefix.to_string(),
            source,
        })
        .inspect(|_| {
            restrict_global_mgmt(prefix);
        })
}

/// Takes other users' access to the run's `*.global_mgmt` segment: iceoryx2 creates it mode
/// 0666 on purpose (one node counter shared by every user of a prefix), but a run's processes
/// are all one user's, and a file in `/dev/shm` that any user can write is one more way in. The
/// first node of a run (the launcher's) creates it, so this runs after every node creation and
/// changes only a file of ours that others can read or write, to 0600; the run's later nodes
/// open it as its owner. Returns how many files it restricted.
pub fn restrict_global_mgmt(prefix: &str) -> usize {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let me = crate::root::current_uid();
    crate::leftovers::run_files(prefix)
        .into_iter()
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".global_mgmt"))
        })
        .filter(|p| {
            std::fs::symlink_metadata(p)
                .is_ok_and(|m| m.is_file() && m.uid() == me && m.mode() & 0o077 != 0)
        })
        .filter(|p| std::fs::set_permissions(p, std::fs::Permissions::from_mode(0o600)).is_ok())
        .count()
}

/// Files that iceoryx2 resources of `prefix` occupy in `/dev/shm` and under the iceoryx2 roots
/// (the per-user root and the legacy `/tmp/iceoryx2`). After a clean shutdown of a run (and after
/// dead-node cleanup) this is empty except for the 16-byte `*.global_mgmt` marker, which
/// iceoryx2 keeps by design.
pub fn leftover_files(prefix: &str) -> Vec<PathBuf> {
    crate::leftovers::run_files(prefix)
        .into_iter()
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().ends_with(".global_mgmt"))
        })
        .collect()
}

/// Removes every file of `prefix`, including the `global_mgmt` marker, and the node directories
/// left empty. Only safe when no process of the run is alive (the launcher calls it after all
/// children have exited; `launcher clean` uses [`crate::leftovers::remove_dead`], which checks).
pub fn remove_run_files(prefix: &str) -> usize {
    let files = crate::leftovers::run_files(prefix);
    let removed = files
        .iter()
        .filter(|f| std::fs::remove_file(f).is_ok())
        .count();
    crate::leftovers::remove_empty_node_dirs(&files);
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_checked_before_iceoryx2_sees_them() {
        validate_prefix("nf_run-1.a").unwrap();
        for bad in ["", "a/b", "with space", &"x".repeat(MAX_PREFIX_LEN + 1)] {
            let e = validate_prefix(bad).unwrap_err();
            assert!(e
                .to_string()
                .starts_with(&format!("invalid run prefix {bad:?}: ")));
        }
        assert!(matches!(
            create_node::<iceoryx2::service::local::Service>("a/b", "t"),
            Err(NodeError::Prefix(_))
        ));
    }

    #[test]
    fn the_config_carries_the_prefix() {
        let c = iox_config("nf_run").unwrap();
        assert_eq!(c.global.prefix.as_bytes(), b"nf_run");
        let root = format!("{}/", crate::root::iox_root().display());
        assert_eq!(c.global.root_path().as_bytes(), root.as_bytes());
        assert!(iox2_cli_config_toml("nf_run").contains(&format!("root-path = \"{root}\"")));
    }
}
