//! The papers' fixed layouts: the LiDAR-spec study's training room obstacles and its 15 LiDAR
//! specifications (A1..A5, B1..B5, C1..C5).

use super::{LidarConfig, LidarOutput, ObstacleConfig};
use crate::sim::SimError;

/// The LiDAR-spec study's training room layout (§2.1, Fig. 1). The figure gives no coordinates, so
/// this layout is ours: 12 obstacles spread over the room with at least 0.85 m between their
/// bounding circles and 0.6 m to the walls (more than the robot's 0.3 m diameter, so free paths
/// exist everywhere; a test checks the gaps), and none within 0.8 m of the start at the room
/// centre.
pub fn paper001_room_obstacles() -> Vec<ObstacleConfig> {
    let c = |x, y| ObstacleConfig::circle(x, y, 0.15);
    let s = |x, y| ObstacleConfig::square(x, y, 0.15, 0.0);
    vec![
        c(-2.2, 2.3),
        c(0.3, 2.4),
        c(2.4, 1.0),
        c(-2.6, -0.4),
        c(-0.9, -2.3),
        c(1.6, -1.2),
        c(-0.9, 0.9),
        s(1.2, 1.4),
        s(-1.6, -1.2),
        s(2.5, -2.5),
        s(0.3, -1.1),
        s(-2.3, 1.0),
    ]
}

impl LidarConfig {
    /// The LiDAR-spec study's specs by label (Table 4): "A1".."A5", "B1".."B5", "C1".."C5", angle
    /// lists verbatim from §2.5.2-3 (B4's angles are the paper's rounded 180/7 multiples).
    pub fn paper_spec(label: &str) -> Result<LidarConfig, SimError> {
        let unknown = || SimError::UnknownSpec {
            label: label.to_string(),
        };
        let mut chars = label.chars();
        let (Some(approach), Some(digit), None) = (chars.next(), chars.next(), chars.next()) else {
            return Err(unknown());
        };
        let k = digit
            .to_digit(10)
            .filter(|k| (1..=5).contains(k))
            .ok_or_else(unknown)?;
        let base = LidarConfig::default();
        let list = |v: &[f32]| LidarConfig {
            output: LidarOutput::Distances,
            angles_deg: v.to_vec(),
            num_rays: v.len() as u32,
            ..base.clone()
        };
        let b: [&[f32]; 5] = [
            &[0.0],
            &[-60.0, 0.0, 60.0],
            &[-72.0, -36.0, 0.0, 36.0, 72.0],
            &[-77.14, -51.43, -25.71, 0.0, 25.71, 51.43, 77.14],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        let c: [&[f32]; 5] = [
            &[0.0],
            &[-20.0, 0.0, 20.0],
            &[-40.0, -20.0, 0.0, 20.0, 40.0],
            &[-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0],
            &[-80.0, -60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0, 80.0],
        ];
        match approach {
            'A' => Ok(LidarConfig {
                n_nearest: k,
                ..base
            }),
            'B' => Ok(list(b[k as usize - 1])),
            'C' => Ok(list(c[k as usize - 1])),
            _ => Err(unknown()),
        }
    }
}
