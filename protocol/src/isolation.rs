//! Run isolation: the run prefix that keeps runs apart, the per-run iceoryx2 configuration,
//! node creation, and inspection and removal of the files a run leaves behind.
//!
//! Every process of a run creates its node with [`create_node`] and the run's prefix; two runs
//! with different prefixes never see each other's services.

use crate::error::{NodeError, PrefixError};
use iceoryx2::prelude::*;
use std::path::{Path as StdPath, PathBuf};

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
/// run's prefix on every shared-memory and file resource.
pub fn iox_config(prefix: &str) -> Result<Config, PrefixError> {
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
    Ok(config)
}

/// The `config/iceoryx2.toml` text that lets the official `iox2` CLI, started in the directory
/// holding `config/`, see this run's services (`iox2` has no `--prefix` flag).
pub fn iox2_cli_config_toml(prefix: &str) -> String {
    format!("# Written by navfleet: run `iox2 service list` from the directory above config/.\n[global]\nprefix = \"{prefix}\"\n")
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
}

/// Files that iceoryx2 resources of `prefix` occupy in `/dev/shm` and under the iceoryx2 root
/// (`/tmp/iceoryx2`). After a clean shutdown of a run (and after dead-node cleanup) this is empty
/// except for the 16-byte `*.global_mgmt` marker, which iceoryx2 keeps by design.
pub fn leftover_files(prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &StdPath, prefix: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if path.is_dir() {
                walk(&path, prefix, out);
            } else if name.starts_with(prefix) && !name.ends_with(".global_mgmt") {
                out.push(path);
            }
        }
    }
    let mut out = Vec::new();
    walk(StdPath::new("/dev/shm"), prefix, &mut out);
    walk(StdPath::new("/tmp/iceoryx2"), prefix, &mut out);
    out.sort();
    out
}

/// Removes every leftover file of `prefix`, including the `global_mgmt` marker. Only safe when no
/// process of the run is alive (the launcher calls it after all children have exited).
pub fn remove_run_files(prefix: &str) -> usize {
    let mut removed = 0;
    let mut files = leftover_files(prefix);
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                files.push(e.path());
            }
        }
    }
    files.sort();
    files.dedup();
    for f in files {
        if std::fs::remove_file(&f).is_ok() {
            removed += 1;
        }
    }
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
    }
}
