//! Generated cluttered worlds in the style of navigation benchmarks: a field of equal cylinders
//! on a grid whose occupied cells come from a cellular automaton, inside a corridor, with a
//! start area below the field and a goal area above it. A world is kept only if the robot's
//! footprint has a path from start to goal (A* over the configuration space, `sim::plan`), and
//! it comes with its difficulty figures along that path.
//!
//! Layout (world frame, metres): the field is `cols * cell` wide and `rows * cell` tall, centred
//! on the origin; the corridor (a rectangular boundary as wide as the field) extends `area`
//! beyond the field at both ends; the start is the centre of the lower area, the goal the
//! centre of the upper one. The automaton treats cells outside the field as free, so the field's
//! edges are not walled up by it.

use serde::{Deserialize, Serialize};

use super::config::{BoundaryConfig, ObstacleConfig, WorldConfig};
use super::plan::{difficulty, Difficulty, FreeGrid};
use super::world::World;
use crate::config::invalid::{ensure, InvalidValue};
use crate::seed::SplitMix64;

/// The generator's parameters (`launcher worlds generate`, one flag each).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeneratorConfig {
    /// Cells across the field (default 30).
    pub cols: u32,
    /// Cells along the field (default 30).
    pub rows: u32,
    /// Cell size, m; each occupied cell holds a cylinder of diameter `cell` (default 0.15).
    pub cell: f32,
    /// Probability that a cell starts occupied (default 0.45: with 2 smoothing rounds, about
    /// 250 of the 900 cells end occupied and the shortest path is about 1.2 times the straight
    /// line; 0.5 gives about 340).
    pub fill: f64,
    /// Smoothing iterations: a cell becomes occupied when more than 4 of its 8 neighbours are
    /// and free when fewer than 4 are (default 2).
    pub smooth: u32,
    /// Length of the start area below and the goal area above the field, m (default 1.5).
    pub area: f32,
    /// Radius of the footprint that must have a path, m (default 0.15, the papers' robots).
    pub robot_radius: f32,
    /// Layouts drawn per world before giving up (default 200).
    pub attempts: u32,
    /// Cell size of the path check's configuration-space grid, m (default 0.05).
    pub plan_resolution: f32,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            cols: 30,
            rows: 30,
            cell: 0.15,
            fill: 0.45,
            smooth: 2,
            area: 1.5,
            robot_radius: 0.15,
            attempts: 200,
            plan_resolution: 0.05,
        }
    }
}

/// One generated world.
#[derive(Debug, Clone, Serialize)]
pub struct Generated {
    /// The world (`[world]` of an env config).
    pub world: WorldConfig,
    /// The start, m (centre of the start area).
    pub start: [f64; 2],
    /// The goal, m (centre of the goal area).
    pub goal: [f64; 2],
    /// Cylinders in the field.
    pub cylinders: usize,
    /// Layouts drawn until this one had a path.
    pub attempts: u32,
    /// The difficulty figures along the shortest feasible path.
    pub difficulty: Difficulty,
}

/// Why no world was generated.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// A parameter is out of range (named as its flag's key).
    #[error(transparent)]
    Invalid(#[from] InvalidValue),
    /// Every layout drawn was blocked for the footprint.
    #[error("no layout of {attempts} drawn had a path for a robot of radius {radius} m (seed {seed}): lower the fill or the smoothing, or raise the attempts")]
    NoPath {
        /// Layouts drawn.
        attempts: u32,
        /// The footprint's radius, m.
        radius: f32,
        /// The world's seed.
        seed: u64,
    },
}

impl GeneratorConfig {
    /// Checks every parameter; the error names it (`generator.fill = 1.5: ...`).
    pub fn validate(&self) -> Result<(), InvalidValue> {
        ensure(
            (1..=200).contains(&self.cols),
            "generator.cols",
            self.cols,
            "must be 1..=200",
        )?;
        ensure(
            (1..=200).contains(&self.rows),
            "generator.rows",
            self.rows,
            "must be 1..=200",
        )?;
        ensure(
            self.cell.is_finite() && self.cell > 0.0 && self.cell <= 2.0,
            "generator.cell",
            self.cell,
            "must be in (0, 2] m",
        )?;
        ensure(
            (0.0..1.0).contains(&self.fill),
            "generator.fill",
            self.fill,
            "must be in [0, 1)",
        )?;
        ensure(
            self.smooth <= 20,
            "generator.smooth",
            self.smooth,
            "must be 0..=20",
        )?;
        ensure(
            self.robot_radius.is_finite() && self.robot_radius > 0.0 && self.robot_radius <= 2.0,
            "generator.robot_radius",
            self.robot_radius,
            "must be in (0, 2] m",
        )?;
        ensure(
            self.area.is_finite() && self.area > 2.0 * self.robot_radius && self.area <= 50.0,
            "generator.area",
            self.area,
            format!(
                "must exceed the robot's diameter ({} m) and be at most 50 m",
                2.0 * self.robot_radius
            ),
        )?;
        ensure(
            2.0 * self.robot_radius < self.cols as f32 * self.cell,
            "generator.robot_radius",
            self.robot_radius,
            "the robot must fit across the corridor (cols * cell)",
        )?;
        ensure(
            (1..=10_000).contains(&self.attempts),
            "generator.attempts",
            self.attempts,
            "must be 1..=10000",
        )?;
        ensure(
            self.plan_resolution.is_finite()
                && self.plan_resolution >= 0.005
                && self.plan_resolution <= self.cell.max(0.005),
            "generator.plan_resolution",
            self.plan_resolution,
            format!("must be in [0.005, cell = {}] m", self.cell),
        )
    }
}

/// The cellular automaton: `fill` at random, then `smooth` rounds of the majority rule.
fn automaton(g: &GeneratorConfig, rng: &mut SplitMix64) -> Vec<bool> {
    let (w, h) = (g.cols as usize, g.rows as usize);
    let mut cells: Vec<bool> = (0..w * h).map(|_| rng.next_f64() < g.fill).collect();
    for _ in 0..g.smooth {
        let prev = cells.clone();
        for j in 0..h {
            for i in 0..w {
                let mut n = 0;
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let (a, b) = (i as i64 + di, j as i64 + dj);
                        if (di, dj) != (0, 0)
                            && a >= 0
                            && b >= 0
                            && (a as usize) < w
                            && (b as usize) < h
                            && prev[b as usize * w + a as usize]
                        {
                            n += 1;
                        }
                    }
                }
                if n > 4 {
                    cells[j * w + i] = true;
                } else if n < 4 {
                    cells[j * w + i] = false;
                }
            }
        }
    }
    cells
}

/// One world from `seed`: layouts are drawn until one has a path for the footprint.
pub fn generate(g: &GeneratorConfig, seed: u64) -> Result<Generated, GenerateError> {
    g.validate()?;
    let mut rng = SplitMix64::new(seed);
    let (fw, fh) = (g.cols as f32 * g.cell, g.rows as f32 * g.cell);
    let total = fh + 2.0 * g.area;
    let start = [0.0, -(fh / 2.0 + g.area / 2.0) as f64];
    let goal = [0.0, (fh / 2.0 + g.area / 2.0) as f64];
    for attempt in 1..=g.attempts {
        let cells = automaton(g, &mut rng);
        let mut obstacles = Vec::new();
        for j in 0..g.rows as usize {
            for i in 0..g.cols as usize {
                if cells[j * g.cols as usize + i] {
                    obstacles.push(ObstacleConfig::circle(
                        -fw / 2.0 + (i as f32 + 0.5) * g.cell,
                        -fh / 2.0 + (j as f32 + 0.5) * g.cell,
                        g.cell / 2.0,
                    ));
                }
            }
        }
        let world = WorldConfig {
            map: None,
            set: None,
            boundary: BoundaryConfig::Rect {
                width: fw,
                height: total,
                wall_thickness: 0.5,
            },
            obstacles,
            random_obstacles: None,
            movers: Default::default(),
        };
        let built = World::new(&world, 0.01, None);
        let grid = FreeGrid::of(&built, g.robot_radius as f64, g.plan_resolution as f64)
            .expect("a generated field is far below the planning grid's limit");
        if let Some(path) = grid.shortest_path(start, goal) {
            let difficulty = difficulty(&built, &path);
            return Ok(Generated {
                cylinders: world.obstacles.len(),
                world,
                start,
                goal,
                attempts: attempt,
                difficulty,
            });
        }
    }
    Err(GenerateError::NoPath {
        attempts: g.attempts,
        radius: g.robot_radius,
        seed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worlds_are_deterministic_passable_and_their_difficulty_grows_with_the_fill() {
        let g = GeneratorConfig::default();
        let a = generate(&g, 7).unwrap();
        let b = generate(&g, 7).unwrap();
        assert_eq!(a.world, b.world);
        assert_ne!(generate(&g, 8).unwrap().world, a.world);
        // Kept only with a path: the straight distance is the corridor's start-goal span.
        assert!((a.difficulty.straight_distance - (4.5 + 1.5)).abs() < 1e-9);
        assert!(a.difficulty.path_length >= a.difficulty.straight_distance - 0.05);
        assert!(
            a.difficulty.narrowest_gap >= 2.0 * 0.15 - 0.01,
            "{:?}",
            a.difficulty
        );
        // Averaged over seeds, a fuller field makes longer, tighter paths.
        let mean = |fill: f64| {
            let g = GeneratorConfig {
                fill,
                ..GeneratorConfig::default()
            };
            let ws: Vec<Generated> = (0..8).map(|s| generate(&g, s).unwrap()).collect();
            let n = ws.len() as f64;
            (
                ws.iter().map(|w| w.cylinders as f64).sum::<f64>() / n,
                ws.iter().map(|w| w.difficulty.tortuosity).sum::<f64>() / n,
                ws.iter().map(|w| w.difficulty.mean_clearance).sum::<f64>() / n,
            )
        };
        let (sparse, dense) = (mean(0.35), mean(0.5));
        assert!(dense.0 > sparse.0, "{sparse:?} {dense:?}");
        assert!(dense.1 > sparse.1, "{sparse:?} {dense:?}");
        assert!(dense.2 < sparse.2, "{sparse:?} {dense:?}");
    }

    #[test]
    fn a_blocked_field_and_bad_parameters_are_errors_naming_them() {
        let full = GeneratorConfig {
            fill: 0.95,
            smooth: 0,
            attempts: 3,
            ..GeneratorConfig::default()
        };
        let e = generate(&full, 1).unwrap_err().to_string();
        assert!(
            e.contains("no layout of 3") && e.contains("radius 0.15"),
            "{e}"
        );
        for (g, key) in [
            (
                GeneratorConfig {
                    fill: 1.5,
                    ..Default::default()
                },
                "generator.fill = 1.5",
            ),
            (
                GeneratorConfig {
                    cols: 0,
                    ..Default::default()
                },
                "generator.cols = 0",
            ),
            (
                GeneratorConfig {
                    area: 0.2,
                    ..Default::default()
                },
                "generator.area = 0.2",
            ),
            (
                GeneratorConfig {
                    robot_radius: 3.0,
                    ..Default::default()
                },
                "generator.robot_radius = 3",
            ),
        ] {
            let e = generate(&g, 1).unwrap_err().to_string();
            assert!(e.contains(key), "{e}");
        }
    }
}
