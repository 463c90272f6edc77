//! Reading an [`EnvConfig`] from TOML (one document, or several files layered in order) and
//! writing it back; the sizes the env config implies.

use std::path::Path;

use super::EnvConfig;
use crate::config::layer;
use crate::sim::SimError;

impl EnvConfig {
    /// Parses one TOML document (missing keys take their defaults; unknown keys are errors).
    pub fn from_toml_str(s: &str) -> Result<EnvConfig, SimError> {
        toml::from_str(s).map_err(|error| SimError::Toml {
            origin: None,
            error,
        })
    }

    /// Reads several TOML files and lays each over the ones before it with
    /// [`crate::config::layer`] (tables merge key by key, arrays and scalars are replaced, a
    /// table whose `kind` changes is replaced whole), then parses and validates the result. This
    /// is how a world file and a LiDAR spec file combine: `[world.toml, lidar/A3.toml]`.
    pub fn from_toml_files<P: AsRef<Path>>(paths: &[P]) -> Result<EnvConfig, SimError> {
        let mut merged = toml::Table::new();
        for p in paths {
            let path = p.as_ref();
            let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
                path: path.to_path_buf(),
                source,
            })?;
            let mut table: toml::Table = toml::from_str(&text).map_err(|error| SimError::Toml {
                origin: Some(path.to_path_buf()),
                error,
            })?;
            if let Some(toml::Value::Table(w)) = table.get_mut("world") {
                super::world::prepare_world_layer(w, path.parent());
            }
            layer(&mut merged, table);
        }
        let cfg: EnvConfig = merged.try_into().map_err(|error| SimError::Toml {
            origin: paths.last().map(|p| p.as_ref().to_path_buf()),
            error,
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config as TOML (for writing the resolved config into a run directory).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Observation length: LiDAR part (the LiDAR-spec study's m) + 2 goal values + what
    /// `observation` appends (history, last command, velocity; none by default).
    pub fn obs_dim(&self) -> usize {
        let m = self.lidar.obs_len();
        m + 2 + self.observation.extra_len(m)
    }

    /// Number of discrete actions.
    pub fn num_actions(&self) -> u32 {
        self.robot.model.num_actions()
    }

    /// The width of a policy's action on this env: the discrete action count, or for a
    /// continuous (Gaussian) policy the command's two axes (0 if the robot takes no continuous
    /// commands, so no Gaussian network fits it).
    pub fn policy_actions(&self, continuous: bool) -> usize {
        if continuous {
            self.robot.model.command_box().map_or(0, |_| 2)
        } else {
            self.num_actions() as usize
        }
    }
}
