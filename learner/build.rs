//! Emits an rpath to `$LIBTORCH/lib` so learner binaries and tests find libtorch without
//! `LD_LIBRARY_PATH` (`LIBTORCH` comes from `.cargo/config.toml`; see scripts/bootstrap-libtorch.sh).

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-changed=build.rs");
    if let Ok(dir) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        // An rpath must be absolute: resolve relative values against the workspace root's
        // `.cargo` convention is already done by cargo (`relative = true`), but canonicalize
        // anyway in case a user exports a relative path.
        let lib = lib.canonicalize().unwrap_or(lib);
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
