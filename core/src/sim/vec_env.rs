//! `VecEnv`: K envs stepped by one call, with flat reused buffers and auto-reset.

use super::config::EnvConfig;
use super::env::{Env, EnvStats};
use super::error::SimError;
use crate::config::InvalidValue;
use crate::seed::derive_seed;

/// K independent envs of one config. Env i is seeded with `derive_seed(root_seed, i)`, so env i
/// of a `VecEnv` is bit-identical to `Env::new(cfg, derive_seed(root_seed, i))`.
///
/// Buffers (row-major, env i at `i * obs_dim ..`), all rewritten by every `step`:
/// - `obs`: the observation to act on next. After an episode end it is the fresh reset
///   observation of the next episode (auto-reset).
/// - `next_obs`: the true successor of the previous `obs` under the action taken, i.e. the final
///   observation when the episode ended, so a learner can bootstrap truncated episodes.
/// - `rewards`, `terminated`, `truncated`, `reached`.
/// - `final_return`, `final_length`: return and length of the episode that ended at this step,
///   valid where `terminated[i] || truncated[i]` (NaN / 0 elsewhere).
#[derive(Debug)]
pub struct VecEnv {
    envs: Vec<Env>,
    obs_dim: usize,
    /// Observations to act on, K x obs_dim.
    pub obs: Vec<f32>,
    /// Successors of the previous `obs`, K x obs_dim.
    pub next_obs: Vec<f32>,
    /// Rewards of the last step, K.
    pub rewards: Vec<f32>,
    /// Terminal flags of the last step, K.
    pub terminated: Vec<bool>,
    /// Truncation flags of the last step, K.
    pub truncated: Vec<bool>,
    /// Target-reached flags of the last step, K.
    pub reached: Vec<bool>,
    /// Return of the episode that just ended, K (NaN if none ended).
    pub final_return: Vec<f32>,
    /// Length of the episode that just ended, K (0 if none ended).
    pub final_length: Vec<u32>,
}

impl VecEnv {
    /// Builds `k` envs (k >= 1) and resets them all.
    pub fn new(cfg: &EnvConfig, k: usize, root_seed: u64) -> Result<VecEnv, SimError> {
        if k == 0 {
            return Err(InvalidValue::new("num_envs", 0, "must be >= 1").into());
        }
        let envs = (0..k)
            .map(|i| Env::new(cfg, derive_seed(root_seed, i as u64)))
            .collect::<Result<Vec<_>, _>>()?;
        let obs_dim = cfg.obs_dim();
        let mut obs = vec![0.0; k * obs_dim];
        for (e, row) in envs.iter().zip(obs.chunks_exact_mut(obs_dim)) {
            row.copy_from_slice(e.observation());
        }
        Ok(VecEnv {
            envs,
            obs_dim,
            next_obs: obs.clone(),
            obs,
            rewards: vec![0.0; k],
            terminated: vec![false; k],
            truncated: vec![false; k],
            reached: vec![false; k],
            final_return: vec![f32::NAN; k],
            final_length: vec![0; k],
        })
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false (k >= 1); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// Observation length per env.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Number of discrete actions.
    pub fn num_actions(&self) -> u32 {
        self.envs[0].num_actions()
    }

    /// Resets every env (new episodes) and refills `obs`.
    pub fn reset(&mut self) -> &[f32] {
        for (e, row) in self
            .envs
            .iter_mut()
            .zip(self.obs.chunks_exact_mut(self.obs_dim))
        {
            row.copy_from_slice(e.reset());
        }
        &self.obs
    }

    /// Steps env i with `actions[i]`, auto-resetting ended episodes. Checks every action before
    /// stepping any env, so an error leaves all envs untouched.
    pub fn step(&mut self, actions: &[u32]) -> Result<(), SimError> {
        if actions.len() != self.envs.len() {
            return Err(SimError::ActionCount {
                got: actions.len(),
                expected: self.envs.len(),
            });
        }
        let num_actions = self.num_actions();
        if let Some(&action) = actions.iter().find(|&&a| a >= num_actions) {
            return Err(SimError::InvalidAction {
                action,
                num_actions,
            });
        }
        self.step_each(|env, i| env.step(actions[i]))
    }

    /// Steps env i with the continuous command `commands[i]` = (v m/s, w rad/s) of its
    /// differential-drive robot (`Env::step_command`), auto-resetting ended episodes. Checks
    /// every command before stepping any env.
    pub fn step_commands(&mut self, commands: &[(f64, f64)]) -> Result<(), SimError> {
        if commands.len() != self.envs.len() {
            return Err(SimError::ActionCount {
                got: commands.len(),
                expected: self.envs.len(),
            });
        }
        for (env, &(v, w)) in self.envs.iter().zip(commands) {
            env.check_command(v, w)?;
        }
        self.step_each(|env, i| env.step_command(commands[i].0, commands[i].1))
    }

    /// Steps env i with the unit-coordinate command `units[i]` (`Env::act` with
    /// `Action::Unit`: clipped to the box, then scaled), auto-resetting ended episodes. What a
    /// Gaussian policy's samples drive.
    pub fn step_units(&mut self, units: &[[f32; 2]]) -> Result<(), SimError> {
        if units.len() != self.envs.len() {
            return Err(SimError::ActionCount {
                got: units.len(),
                expected: self.envs.len(),
            });
        }
        if let Some(e) = self.envs.first() {
            e.unit_command([0.0; 2])?;
        }
        self.step_each(|env, i| env.act(super::Action::Unit(units[i])))
    }

    /// Steps every env with `step` and fills the buffers.
    fn step_each(
        &mut self,
        mut step: impl FnMut(&mut Env, usize) -> Result<super::StepInfo, SimError>,
    ) -> Result<(), SimError> {
        let d = self.obs_dim;
        for (i, env) in self.envs.iter_mut().enumerate() {
            let info = step(env, i)?;
            let rows = i * d..(i + 1) * d;
            self.next_obs[rows.clone()].copy_from_slice(env.observation());
            self.rewards[i] = info.reward;
            self.terminated[i] = info.terminated;
            self.truncated[i] = info.truncated;
            self.reached[i] = info.reached;
            if info.terminated || info.truncated {
                self.final_return[i] = env.episode_return() as f32;
                self.final_length[i] = env.episode_steps();
                self.obs[rows].copy_from_slice(env.reset());
            } else {
                self.final_return[i] = f32::NAN;
                self.final_length[i] = 0;
                self.obs[rows].copy_from_slice(env.observation());
            }
        }
        Ok(())
    }

    /// The envs (read-only: poses, targets, obstacles for renderers).
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Counters summed over all envs.
    pub fn stats(&self) -> EnvStats {
        self.envs
            .iter()
            .map(Env::stats)
            .fold(EnvStats::default(), |a, s| EnvStats {
                episodes: a.episodes + s.episodes,
                steps: a.steps + s.steps,
                targets_reached: a.targets_reached + s.targets_reached,
                collisions: a.collisions + s.collisions,
                nan_resets: a.nan_resets + s.nan_resets,
                sampling_failures: a.sampling_failures + s.sampling_failures,
                unguided_targets: a.unguided_targets + s.unguided_targets,
            })
    }
}
