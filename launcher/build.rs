//! Records build-time facts for `run.json` (launcher/src/provenance.rs): the versions of the core
//! dependencies as the workspace `Cargo.lock` pins them, `rustc -V`, and the libtorch that
//! `LIBTORCH` points the build (and so the learner's rpath) at. Nothing of that fails the build: an
//! unknown fact is recorded as "unknown (why)".

use std::path::Path;

/// The crates whose versions `run.json` records (each as `NAVFLEET_VERSION_<NAME>`).
const CORE_CRATES: [&str; 4] = ["iceoryx2", "rapier2d", "tch", "nalgebra"];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let manifest = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let lock = Path::new(&manifest).join("../Cargo.lock");
    println!("cargo:rerun-if-changed={}", lock.display());
    let lock_text = std::fs::read_to_string(&lock);
    for name in CORE_CRATES {
        let v = match &lock_text {
            Ok(text) => locked_versions(text, name)
                .unwrap_or_else(|| format!("unknown (not in {})", lock.display())),
            Err(e) => format!("unknown (reading {}: {e})", lock.display()),
        };
        println!(
            "cargo:rustc-env=NAVFLEET_VERSION_{}={v}",
            name.to_uppercase()
        );
    }

    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_v = std::process::Command::new(&rustc)
        .arg("-V")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| format!("unknown ({rustc} -V failed)"));
    println!("cargo:rustc-env=NAVFLEET_RUSTC_VERSION={rustc_v}");

    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let (version, stamp, dir) = match std::env::var("LIBTORCH") {
        Ok(dir) => {
            let root = Path::new(&dir);
            let root = root.canonicalize().unwrap_or(root.to_path_buf());
            let header = root.join("include/torch/headeronly/version.h");
            let stamp_file = root.join(".complete");
            // Only existing files: cargo reruns a script on every build for a missing one.
            for f in [&header, &stamp_file].into_iter().filter(|f| f.exists()) {
                println!("cargo:rerun-if-changed={}", f.display());
            }
            let version = std::fs::read_to_string(&header)
                .ok()
                .and_then(|h| torch_version(&h))
                .unwrap_or_else(|| format!("unknown (no version in {})", header.display()));
            let stamp = std::fs::read_to_string(&stamp_file)
                .map(|s| s.trim().to_string())
                .unwrap_or_else(|_| "none".into());
            (version, stamp, root.display().to_string())
        }
        Err(_) => (
            "unknown (LIBTORCH was not set at build time)".into(),
            "none".into(),
            String::new(),
        ),
    };
    println!("cargo:rustc-env=NAVFLEET_LIBTORCH_VERSION={version}");
    println!("cargo:rustc-env=NAVFLEET_LIBTORCH_STAMP={stamp}");
    println!("cargo:rustc-env=NAVFLEET_LIBTORCH_DIR={dir}");
}

/// Every version of package `name` in a `Cargo.lock` text, joined by ", " (None: not there).
fn locked_versions(lock: &str, name: &str) -> Option<String> {
    let mut found = Vec::new();
    for block in lock.split("[[package]]").skip(1) {
        let field = |key: &str| {
            block.lines().find_map(|l| {
                let (k, v) = l.split_once('=')?;
                (k.trim() == key).then(|| v.trim().trim_matches('"').to_string())
            })
        };
        if field("name").as_deref() == Some(name) {
            if let Some(v) = field("version") {
                found.push(v);
            }
        }
    }
    (!found.is_empty()).then(|| found.join(", "))
}

/// `MAJOR.MINOR.PATCH` from libtorch's `torch/headeronly/version.h`.
fn torch_version(header: &str) -> Option<String> {
    let num = |macro_name: &str| {
        header.lines().find_map(|l| {
            let rest = l
                .trim()
                .strip_prefix("#define ")?
                .strip_prefix(macro_name)?;
            rest.trim().parse::<u32>().ok()
        })
    };
    Some(format!(
        "{}.{}.{}",
        num("TORCH_VERSION_MAJOR")?,
        num("TORCH_VERSION_MINOR")?,
        num("TORCH_VERSION_PATCH")?
    ))
}
