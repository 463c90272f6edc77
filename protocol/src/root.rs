//! The per-user iceoryx2 root directory: `/tmp/iceoryx2-navfleet-<uid>/`, created owner-only
//! (0700) and refused when it is not a directory of this user that only this user can write.
//!
//! iceoryx2's built-in root `/tmp/iceoryx2/` is shared by every user of the machine (the first
//! one creates it, mode 0750, and owns it), so another user could see, block or plant node and
//! service files there. Every navfleet process takes its root from [`ensure_root`] (through
//! [`crate::iox_config`]), and the `iox2` CLI config written into a run directory names the same
//! root. The shared-memory segments themselves stay in `/dev/shm` (iceoryx2 names them by the
//! run prefix alone, whatever the root).

use crate::error::RootError;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// iceoryx2's own root, where an older navfleet build (and every other iceoryx2 program) keeps
/// its node and service files; [`crate::leftovers`] still looks there.
pub const LEGACY_ROOT: &str = "/tmp/iceoryx2";

/// The effective user id of this process.
pub fn current_uid() -> u32 {
    // SAFETY: geteuid(2) has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// The per-user root of this process's user: `/tmp/iceoryx2-navfleet-<uid>` (it may not exist
/// yet; [`ensure_root`] creates and checks it).
pub fn iox_root() -> PathBuf {
    PathBuf::from(format!("/tmp/iceoryx2-navfleet-{}", current_uid()))
}

/// Creates the per-user root if it is missing (mode 0700) and checks it: a directory (not a
/// symlink) owned by this user and not writable by group or others. A root of this user that
/// others may only read is tightened to 0700. Returns its path.
pub fn ensure_root() -> Result<PathBuf, RootError> {
    let root = iox_root();
    match std::fs::DirBuilder::new().mode(0o700).create(&root) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(source) => {
            return Err(RootError::Io {
                path: root,
                action: "creating",
                source,
            })
        }
    }
    check_root(&root, current_uid())?;
    Ok(root)
}

/// [`ensure_root`]'s check of an existing `root` for the user `uid`.
pub fn check_root(root: &Path, uid: u32) -> Result<(), RootError> {
    let meta = std::fs::symlink_metadata(root).map_err(|source| RootError::Io {
        path: root.to_path_buf(),
        action: "inspecting",
        source,
    })?;
    let refuse = |reason: String| RootError::Unsafe {
        path: root.to_path_buf(),
        reason,
    };
    judge_root(meta.file_type().is_dir(), meta.uid(), meta.mode(), uid).map_err(refuse)?;
    if meta.mode() & 0o077 != 0 {
        std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o700)).map_err(
            |source| RootError::Io {
                path: root.to_path_buf(),
                action: "restricting to mode 0700",
                source,
            },
        )?;
    }
    Ok(())
}

/// Whether a root with this file type, owner and mode is acceptable for user `uid`; the reason
/// when it is not. Pure, so every refusal is unit-tested without another user account.
fn judge_root(is_dir: bool, owner: u32, mode: u32, uid: u32) -> Result<(), String> {
    if !is_dir {
        return Err("not a directory (a symlink or a file is never followed)".into());
    }
    if owner != uid {
        return Err(format!(
            "owned by uid {owner}, not by this user (uid {uid})"
        ));
    }
    if mode & 0o022 != 0 {
        return Err(format!(
            "mode {:04o} lets group or others write into it",
            mode & 0o7777
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_an_own_directory_that_only_its_owner_writes_is_accepted() {
        judge_root(true, 7, 0o40700, 7).unwrap();
        judge_root(true, 7, 0o40750, 7).unwrap();
        let e = judge_root(true, 8, 0o40700, 7).unwrap_err();
        assert_eq!(e, "owned by uid 8, not by this user (uid 7)");
        let e = judge_root(true, 7, 0o40770, 7).unwrap_err();
        assert_eq!(e, "mode 0770 lets group or others write into it");
        let e = judge_root(true, 7, 0o41777, 7).unwrap_err();
        assert_eq!(e, "mode 1777 lets group or others write into it");
        assert!(judge_root(false, 7, 0o40700, 7).is_err());
    }

    #[test]
    fn a_world_writable_or_symlinked_root_is_refused_naming_it() {
        let base = std::env::temp_dir().join(format!("nf-root-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        let open = base.join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_root(&open, current_uid()).unwrap_err().to_string();
        assert!(
            e.contains(&open.display().to_string()) && e.contains("mode 0777"),
            "{e}"
        );
        let link = base.join("link");
        std::os::unix::fs::symlink(&open, &link).unwrap();
        let e = check_root(&link, current_uid()).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        // A readable one of ours is tightened to 0700.
        let readable = base.join("readable");
        std::fs::create_dir(&readable).unwrap();
        std::fs::set_permissions(&readable, std::fs::Permissions::from_mode(0o755)).unwrap();
        check_root(&readable, current_uid()).unwrap();
        let mode = std::fs::metadata(&readable).unwrap().mode() & 0o7777;
        assert_eq!(mode, 0o700);
        std::fs::remove_dir_all(&base).unwrap();
    }

    #[test]
    fn ensure_root_leaves_an_owner_only_directory() {
        let root = ensure_root().unwrap();
        assert_eq!(root, iox_root());
        let meta = std::fs::symlink_metadata(&root).unwrap();
        assert!(meta.is_dir());
        assert_eq!(meta.uid(), current_uid());
        assert_eq!(meta.mode() & 0o7777, 0o700);
    }
}
