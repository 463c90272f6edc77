//! Tests of the env config: every file under `configs/` parses, defaults, unknown keys,
//! validation messages, layering and the LiDAR presets.

use std::path::Path;

use super::*;
use crate::config::layer;

/// Every file under `configs/` parses, validates, and (for LiDAR specs) equals the preset.
#[test]
fn every_config_file_parses() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut seen = 0;
    for sub in ["worlds", "lidar", "robots", "sensors", "rewards"] {
        let dir = root.join(sub);
        let mut entries: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.expect("dir entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        entries.sort();
        for p in entries {
            let cfg = EnvConfig::from_toml_files(&[&p])
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            let text = cfg.to_toml_string().expect("serialise");
            let back = EnvConfig::from_toml_str(&text)
                .unwrap_or_else(|e| panic!("{}: {e}\n{text}", p.display()));
            assert_eq!(back, cfg, "{}: TOML roundtrip", p.display());
            if sub == "lidar" {
                let label = p.file_stem().and_then(|s| s.to_str()).expect("utf-8 name");
                let preset = LidarConfig::paper_spec(label).expect("file name is a spec label");
                assert_eq!(cfg.lidar, preset, "{label}");
            }
            seen += 1;
        }
    }
    assert!(seen >= 6 + 15, "only {seen} config files");
}

#[test]
fn default_is_valid_and_roundtrips() {
    let cfg = EnvConfig::default();
    cfg.validate().expect("default valid");
    let back = EnvConfig::from_toml_str(&cfg.to_toml_string().expect("ser")).expect("roundtrip");
    assert_eq!(back, cfg);
    assert_eq!(cfg.obs_dim(), 4);
    assert_eq!(cfg.num_actions(), 5);
}

#[test]
fn unknown_key_rejected() {
    let err = EnvConfig::from_toml_str("[lidar]\nn_neares = 2\n").expect_err("typo must fail");
    assert!(err.to_string().contains("n_neares"), "{err}");
    let err = EnvConfig::from_toml_str("[reward]\nkind = \"paper001\"\nd_coll = 2.0\n")
        .expect_err("typo");
    assert!(err.to_string().contains("d_coll"), "{err}");
}

#[test]
fn validation_names_key_and_value() {
    let mut cfg = EnvConfig::default();
    cfg.lidar.n_nearest = 24;
    let msg = cfg.validate().expect_err("24 > 23").to_string();
    assert_eq!(msg, "lidar.n_nearest = 24: must be 1..=23");
    let mut cfg = EnvConfig::default();
    cfg.robot.substeps = 0;
    assert!(cfg
        .validate()
        .expect_err("0 substeps")
        .to_string()
        .starts_with("robot.substeps = 0"));
    let mut cfg = EnvConfig::default();
    cfg.world.obstacles[3].x = 9.0;
    assert!(cfg
        .validate()
        .expect_err("outside")
        .to_string()
        .starts_with("world.obstacles[3].(x, y) = (9, "));
}

#[test]
fn merge_overrides_tables_not_siblings() {
    let mut a: toml::Table =
        toml::from_str("[lidar]\nmax_range = 5.0\nn_nearest = 2\n").expect("toml");
    let b: toml::Table = toml::from_str("[lidar]\nn_nearest = 3\n").expect("toml");
    layer(&mut a, b);
    let cfg: EnvConfig = a.try_into().expect("schema");
    assert_eq!(cfg.lidar.max_range, 5.0);
    assert_eq!(cfg.lidar.n_nearest, 3);
}

/// Angle lists of every spec, typed from LiDAR-spec study §2.5.1-2.5.3 and Table 4.
#[test]
fn spec_angles_match_paper() {
    let step = 180.0f64 / 22.0;
    for n in 1..=5u32 {
        let s = LidarConfig::paper_spec(&format!("A{n}")).expect("spec");
        let a = s.ray_angles_deg();
        assert_eq!(a.len(), 23);
        for (i, v) in a.iter().enumerate() {
            assert!(
                (*v as f64 - (-90.0 + step * i as f64)).abs() < 1e-4,
                "A{n} ray {i}: {v}"
            );
        }
        assert!((a[1] - a[0] - 8.18).abs() < 0.01);
        assert_eq!(s.obs_len(), 2 * n as usize, "A{n}: m = 2n");
    }
    let paper_b: [&[f32]; 5] = [
        &[0.0],
        &[-60.0, 0.0, 60.0],
        &[-72.0, -36.0, 0.0, 36.0, 72.0],
        &[-77.14, -51.43, -25.71, 0.0, 25.71, 51.43, 77.14],
        &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
    ];
    let paper_c: [&[f32]; 5] = [
        &[0.0],
        &[-20.0, 0.0, 20.0],
        &[-40.0, -20.0, 0.0, 20.0, 40.0],
        &[-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0],
        &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
    ];
    for k in 0..5 {
        let b = LidarConfig::paper_spec(&format!("B{}", k + 1)).expect("spec");
        assert_eq!(b.ray_angles_deg(), paper_b[k].to_vec());
        assert_eq!(b.obs_len(), 2 * k + 1);
        let c = LidarConfig::paper_spec(&format!("C{}", k + 1)).expect("spec");
        assert_eq!(c.ray_angles_deg(), paper_c[k].to_vec());
        // Table 4: B1 = C1 and B5 = C5.
        if k == 0 || k == 4 {
            assert_eq!(b, c);
        }
    }
    // B's lists are the centres of m equal sectors of 180 degrees (to the paper's rounding).
    for (k, list) in paper_b.iter().enumerate() {
        let m = 2 * k + 1;
        for (i, v) in list.iter().enumerate() {
            let centre = -90.0 + 180.0 * (i as f64 + 0.5) / m as f64;
            assert!(
                (*v as f64 - centre).abs() < 0.006,
                "B{} {v} vs {centre}",
                k + 1
            );
        }
    }
    assert!(LidarConfig::paper_spec("A6").is_err());
    assert!(LidarConfig::paper_spec("D1").is_err());
    assert!(LidarConfig::paper_spec("A10").is_err());
}

#[test]
fn fan_360_has_no_duplicate_ray() {
    let l = LidarConfig {
        num_rays: 36,
        fov_deg: 360.0,
        ..LidarConfig::default()
    };
    let a = l.ray_angles_deg();
    assert_eq!(a.len(), 36);
    assert_eq!(a[0], -180.0);
    assert!((a[35] - 170.0).abs() < 1e-4);
}

/// A world file that names a map (relative to itself) and no boundary or obstacles replaces the
/// default room's walls and obstacles, layered as a run's `--env` or as an env file.
#[test]
fn a_map_layer_replaces_the_default_room_and_resolves_its_path() {
    let world =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/worlds/office_map.toml");
    let map = std::fs::canonicalize(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/maps/office.yaml"),
    )
    .unwrap();
    let env = EnvConfig::from_toml_files(&[&world]).unwrap();
    assert_eq!(env.world.map.as_deref(), Some(map.to_str().unwrap()));
    assert_eq!(env.world.boundary, BoundaryConfig::None);
    assert!(env.world.obstacles.is_empty());
    let text = std::fs::read_to_string(&world).unwrap();
    let run =
        crate::config::RunConfig::from_layers(&[(world.display().to_string(), text, Some("env"))])
            .unwrap();
    assert_eq!(run.env.world, env.world);
    // Written out and read back (a run directory's config), it stays the same world.
    let back = EnvConfig::from_toml_str(&env.to_toml_string().unwrap()).unwrap();
    assert_eq!(back.world, env.world);
    // A boundary without a map is refused by name.
    let mut bad = EnvConfig::default();
    bad.world.boundary = BoundaryConfig::None;
    let e = bad.validate().unwrap_err().to_string();
    assert!(
        e.contains("world.boundary.kind") && e.contains("needs world.map"),
        "{e}"
    );
}
