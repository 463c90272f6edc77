//! `launcher render`: one picture of a configured world (the LiDAR-spec study's Fig. 1, the
//! point-pairs paper's Fig. 2a): boundary, obstacles, movers, the robot with its heading, its
//! LiDAR rays and the target; with `--animate`, the same random actions as a GIF
//! (`animate_random`).

use crate::animate::{AnimateRequest, AnimationSummary, Animator};
use crate::draw::{self, Figure};
use crate::scene::WorldView;
use anyhow::{bail, Context, Result};
use navfleet_core::config::RunConfig;
use navfleet_core::sim::{Env, RobotPose};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Options of [`render`].
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Env seed.
    pub seed: u64,
    /// Random actions to take after the reset (the picture shows the state after them; an
    /// episode that ends is reset).
    pub steps: u32,
    /// Pixel size.
    pub size: (u32, u32),
}

/// One env state as a picture of the world: what [`render`] drew.
#[derive(Debug, Clone)]
pub struct WorldSnapshot {
    /// The world.
    pub(crate) world: WorldView,
    /// Robot pose.
    pub(crate) pose: RobotPose,
    /// Robot radius, m.
    pub(crate) radius: f64,
    /// Robot footprint.
    pub(crate) footprint: navfleet_core::sim::Footprint,
    /// LiDAR ray end points (world frame).
    pub(crate) rays: Vec<[f32; 2]>,
    /// Whether each ray hit something before its maximum range.
    pub(crate) hit: Vec<bool>,
    /// Target.
    pub(crate) target: [f64; 2],
    /// Reach distance, m.
    pub(crate) reach: f64,
    /// Caption.
    pub(crate) caption: String,
}

impl WorldSnapshot {
    /// Captures `env`'s current state.
    pub(crate) fn of(env: &Env, caption: String) -> Self {
        Self {
            world: WorldView::of(env),
            pose: env.robot_pose(),
            radius: env.config().robot.radius as f64,
            footprint: env.config().robot.footprint,
            rays: env.ray_endpoints(),
            hit: {
                let max = env.config().lidar.max_range;
                env.ranges().iter().map(|&r| r < max - 1e-4).collect()
            },
            target: env.target(),
            reach: env.config().episode.reach_distance as f64,
            caption,
        }
    }
}

impl Figure for WorldSnapshot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        root.fill(&WHITE).map_err(draw::de)?;
        let mut chart = draw::world_chart(root, &self.world, &self.caption)?;
        draw::world_mesh(&mut chart)?;
        draw::draw_world(&mut chart, &self.world, true)?;
        draw::draw_rays(
            &mut chart,
            (self.pose.x, self.pose.y),
            &self.rays,
            &self.hit,
        )?;
        draw::draw_target(
            &mut chart,
            (self.target[0], self.target[1]),
            self.reach,
            draw::TARGET,
        )?;
        draw::draw_robot(&mut chart, self.pose, self.radius, self.footprint)?;
        Ok(())
    }
}

/// Builds the run's env, resets it with `opts.seed`, takes `opts.steps` random actions and draws
/// the result into `out` (PNG or SVG by extension).
pub fn render(cfg: &RunConfig, opts: &RenderOptions, out: &Path) -> Result<WorldSnapshot> {
    draw::format_of(out)?;
    let mut env = Env::new(&cfg.env, opts.seed).context("building the env")?;
    random_walk(&mut env, opts, |_, _| Ok(()))?;
    let caption = format!(
        "{}: {} rays, seed {}, step {}",
        cfg.run.name,
        env.ray_angles().len(),
        opts.seed,
        opts.steps
    );
    let snap = WorldSnapshot::of(&env, caption);
    draw::save(&snap, out, opts.size)?;
    Ok(snap)
}

/// Checks that `out` names a picture format [`render`] writes (`.png` or `.svg`).
pub fn check_output(out: &Path) -> Result<()> {
    draw::format_of(out).map(|_| ())
}

/// Takes `opts.steps` random actions (seeded with `opts.seed ^ 0x5EED_0F4E`) in `env`, resetting
/// an episode that ends; calls `after(env, reset)` after every action, and again with `reset`
/// true after every reset.
fn random_walk(
    env: &mut Env,
    opts: &RenderOptions,
    mut after: impl FnMut(&Env, bool) -> Result<()>,
) -> Result<()> {
    let mut rng = navfleet_core::seed::SplitMix64::new(opts.seed ^ 0x5EED_0F4E);
    let n = env.num_actions() as u64;
    for _ in 0..opts.steps {
        let a = (rng.next_u64() % n) as u32;
        let info = env.step(a).context("stepping the env")?;
        after(env, false)?;
        if info.terminated || info.truncated {
            env.reset();
            after(env, true)?;
        }
    }
    Ok(())
}

/// Builds the run's env, resets it with `opts.seed` and animates `opts.steps` random actions
/// (the ones [`render`] takes; movers move, ended episodes restart) into `req.out`.
pub fn animate_random(
    cfg: &RunConfig,
    opts: &RenderOptions,
    req: &AnimateRequest,
) -> Result<AnimationSummary> {
    if opts.steps == 0 {
        bail!("--animate needs --steps > 0 (the random actions to animate)");
    }
    req.validate(opts.steps as u64, &format!("--steps {}", opts.steps))?;
    let mut env = Env::new(&cfg.env, opts.seed).context("building the env")?;
    let mut anim = Animator::new(req, &env)?;
    random_walk(&mut env, opts, |e, reset| {
        if reset {
            anim.restart(e);
            Ok(())
        } else {
            anim.step(e)
        }
    })?;
    anim.finish()
}
