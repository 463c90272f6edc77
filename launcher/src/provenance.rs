//! Gathers the reproducibility record of `run.json` (as Sample Factory keeps one; its types are
//! `navfleet_offline::record`'s): the git state of the checkout the launcher ran in (revision,
//! dirty, `git diff HEAD`), the versions of the core crates and of rustc (fixed at build time by
//! `launcher/build.rs` from the workspace `Cargo.lock`), the libtorch the build links, and the
//! CPU. Nothing here fails a launch: what cannot be found is recorded as unknown, with the
//! reason.

use navfleet_offline::record::{GitState, Libtorch, Versions};
use std::path::Path;

/// A diff longer than this is cut (with a note saying how much was kept) so run.json stays small
/// enough to read on every `launcher stats` attach.
const MAX_DIFF_BYTES: usize = 1 << 20;

/// Runs `git -C dir args`; stdout on success, else a message naming the command.
fn git(dir: &Path, args: &[&str]) -> Result<String, String> {
    let shown = format!("git {}", args.join(" "));
    let out = std::process::Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .map_err(|e| format!("{shown}: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "{shown}: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The state of the git checkout holding `dir`.
pub(crate) fn git_state(dir: &Path) -> GitState {
    let revision = match git(dir, &["rev-parse", "HEAD"]) {
        Ok(r) => r.trim().to_string(),
        Err(e) => {
            return GitState {
                revision: "unknown".into(),
                diff: "unknown".into(),
                error: Some(e),
                ..GitState::default()
            }
        }
    };
    let mut errors = Vec::new();
    let mut ok_or_note = |r: Result<String, String>| {
        r.unwrap_or_else(|e| {
            errors.push(e);
            String::new()
        })
    };
    let checkout = ok_or_note(git(dir, &["rev-parse", "--show-toplevel"]))
        .trim()
        .to_string();
    let dirty = !ok_or_note(git(dir, &["status", "--porcelain"]))
        .trim()
        .is_empty();
    let diff = ok_or_note(git(dir, &["diff", "HEAD", "--no-color", "--no-ext-diff"]));
    let untracked = ok_or_note(git(dir, &["ls-files", "--others", "--exclude-standard"]))
        .lines()
        .map(str::to_string)
        .collect();
    GitState {
        checkout,
        revision,
        dirty,
        diff: if diff.is_empty() {
            "clean".into()
        } else {
            truncated(diff, MAX_DIFF_BYTES)
        },
        untracked,
        error: (!errors.is_empty()).then(|| errors.join("; ")),
    }
}

/// `text` cut to at most `max` bytes (at a char boundary) plus a note, if it is longer.
fn truncated(mut text: String, max: usize) -> String {
    if text.len() <= max {
        return text;
    }
    let total = text.len();
    let mut cut = max;
    while !text.is_char_boundary(cut) {
        cut -= 1;
    }
    text.truncate(cut);
    text.push_str(&format!(
        "\n[navfleet: diff truncated, {cut} of {total} bytes kept]\n"
    ));
    text
}

/// The versions this binary was built with.
pub(crate) fn versions_of_build() -> Versions {
    Versions {
        navfleet: env!("CARGO_PKG_VERSION").into(),
        rustc: env!("NAVFLEET_RUSTC_VERSION").into(),
        iceoryx2: env!("NAVFLEET_VERSION_ICEORYX2").into(),
        rapier2d: env!("NAVFLEET_VERSION_RAPIER2D").into(),
        tch: env!("NAVFLEET_VERSION_TCH").into(),
        nalgebra: env!("NAVFLEET_VERSION_NALGEBRA").into(),
    }
}

/// The libtorch of this build: the one `LIBTORCH` named when the launcher was built (the
/// launcher itself links no libtorch; one `cargo build` builds both with the same environment,
/// and the learner's rpath points at the same directory).
pub(crate) fn libtorch_of_build() -> Libtorch {
    Libtorch {
        version: env!("NAVFLEET_LIBTORCH_VERSION").into(),
        bootstrap: env!("NAVFLEET_LIBTORCH_STAMP").into(),
        path: env!("NAVFLEET_LIBTORCH_DIR").into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_a_checkout_the_git_state_is_unknown_with_the_reason() {
        let dir = std::env::temp_dir().join(format!("navfleet-provenance-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = git_state(&dir);
        let _ = std::fs::remove_dir_all(&dir);
        // The temp dir lies outside any git checkout on our machines and CI's.
        assert_eq!(
            (g.revision.as_str(), g.diff.as_str()),
            ("unknown", "unknown")
        );
        assert!(!g.dirty);
        assert!(
            g.error
                .as_deref()
                .is_some_and(|e| e.contains("git rev-parse HEAD")),
            "{g:?}"
        );
    }

    #[test]
    fn the_launchers_own_checkout_has_a_revision_and_a_diff_or_clean() {
        let g = git_state(Path::new(env!("CARGO_MANIFEST_DIR")));
        assert_eq!(g.error, None, "{g:?}");
        assert!(
            g.revision.len() == 40 && g.revision.chars().all(|c| c.is_ascii_hexdigit()),
            "{g:?}"
        );
        assert!(!g.checkout.is_empty());
        assert!(!g.diff.is_empty());
        if !g.dirty {
            assert_eq!(g.diff, "clean");
        }
    }

    #[test]
    fn long_diffs_are_cut_at_a_char_boundary_with_a_note() {
        let t = truncated("ab\u{e9}cd".into(), 3);
        assert!(
            t.starts_with("ab\n[navfleet: diff truncated, 2 of 6 bytes kept]"),
            "{t}"
        );
        assert_eq!(truncated("short".into(), 10), "short");
    }

    #[test]
    fn versions_come_from_the_lock_file_and_the_build() {
        let v = versions_of_build();
        let lock = include_str!("../../Cargo.lock");
        for (name, got) in [("iceoryx2", &v.iceoryx2), ("tch", &v.tch)] {
            assert!(
                lock.contains(&format!("name = \"{name}\"\nversion = \"{got}\"")),
                "{name} {got}"
            );
        }
        assert!(v.rustc.starts_with("rustc "), "{v:?}");
    }
}
