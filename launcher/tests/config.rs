//! Integration tests of `launcher config`: it prints the resolved configuration with every
//! layer applied, refuses a bad key naming it (exit 2, no panic), and `--reference` prints the
//! reference that `docs/config.md` holds.

use navfleet_core::config::RunConfig;
use navfleet_tests::fixtures::*;
use std::time::Duration;

const T: Duration = Duration::from_secs(60);

#[test]
fn config_prints_the_resolved_configuration_with_the_layers_applied() {
    let d = TempDir::new("config-print");
    let lidar = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/lidar/A3.toml");
    let out = ok(&launcher(
        d.path(),
        &["config", "--env", lidar, "--set", "run.seed=77"],
        T,
    ));
    let cfg = RunConfig::from_toml_str(&out, "launcher config's output").unwrap();
    assert_eq!(cfg.run.seed, 77);
    // The embedded default run is the first layer: its name and target, then the LiDAR spec.
    let default = RunConfig::embedded_default().unwrap();
    assert_eq!(cfg.run.name, default.run.name);
    assert_eq!(cfg.run.target_success, default.run.target_success);
    assert_eq!(cfg.env.lidar.n_nearest, 3, "{out}");
}

#[test]
fn config_refuses_an_unknown_key_and_an_out_of_range_value_naming_them() {
    let d = TempDir::new("config-bad");
    let o = launcher(d.path(), &["config", "--set", "run.sed=5"], T);
    assert_eq!(o.status.code(), Some(2));
    let e = fails(&o);
    assert!(e.contains("run.sed"), "{e}");
    let o = launcher(d.path(), &["config", "--set", "actor.num_envs=0"], T);
    assert_eq!(o.status.code(), Some(2));
    let e = fails(&o);
    assert!(e.contains("actor.num_envs = 0"), "{e}");
}

#[test]
fn config_reference_is_what_docs_config_md_holds() {
    let d = TempDir::new("config-ref");
    let out = ok(&launcher(d.path(), &["config", "--reference"], T));
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/config.md")).unwrap();
    assert!(
        out == doc,
        "launcher config --reference differs from docs/config.md"
    );
    for key in [
        "`run.seed`",
        "`env.lidar.num_rays`",
        "`learner.dqn.lr`",
        "`supervise.heartbeat_timeout_s`",
    ] {
        assert!(out.contains(key), "{key} missing from the reference");
    }
}
