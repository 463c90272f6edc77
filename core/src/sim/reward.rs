//! Reward functions of both papers as pure functions: LiDAR-spec study eqs. (4)-(7) and point-pairs
//! paper §2.1.

/// Smallest distance used in 1/d (m): a LiDAR reading is centre-to-surface, so it is at least the
/// robot radius until a collision; the floor only guards a degenerate 0 reading from giving inf.
pub(crate) const MIN_READING: f64 = 1e-3;

/// LiDAR-spec study eq. (7): potential-field penalty of one reading, given its previous and current
/// distance.
///
/// Both cases of the paper: approaching within d_col (difference of potentials, which is negative
/// when the robot moves away, i.e. a small reward), and entering the d_col disc (full potential).
/// Outside d_col the term is 0.
pub(crate) fn obstacle_term(d_prev: f64, d_now: f64, d_col: f64) -> f64 {
    let d_now = d_now.max(MIN_READING);
    let d_prev = d_prev.max(MIN_READING);
    if d_now > d_col {
        return 0.0;
    }
    let u_now = (1.0 / d_now - 1.0 / d_col).powi(2);
    if d_prev <= d_col {
        0.5 * (u_now - (1.0 / d_prev - 1.0 / d_col).powi(2))
    } else {
        0.5 * u_now
    }
}

/// Inputs of one step's reward.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RewardInput<'a> {
    /// Distance to the target before the action, m.
    pub d_goal_prev: f64,
    /// Distance to the target after the action, m.
    pub d_goal_now: f64,
    /// Target reached this step.
    pub reached: bool,
    /// Collided this step.
    pub collided: bool,
    /// Obstacle readings before the action, m (same layout as `readings`).
    pub readings_prev: &'a [f32],
    /// Obstacle readings after the action, m.
    pub readings: &'a [f32],
}

/// One step's reward split into its terms, each as it enters the sum (the obstacle term is
/// `-sum_i R_o,i`, so it is usually negative); `total()` is the reward. Summed over an
/// evaluation (`EvalReport::score_terms`) they say where a score comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RewardTerms {
    /// Progress toward the target: R_d (LiDAR-spec study), the distance term (point-pairs).
    pub progress: f64,
    /// Reaching the target: R_g, or the point-pairs reach reward.
    pub goal: f64,
    /// Obstacle potentials: -sum_i R_o,i (LiDAR-spec study; 0 for point-pairs).
    pub obstacle: f64,
    /// The collision step's reward (`collision_reward`).
    pub collision: f64,
}

impl RewardTerms {
    /// The reward these terms add up to.
    pub fn total(&self) -> f64 {
        self.progress + self.goal + self.obstacle + self.collision
    }

    /// Adds `other` term by term.
    pub fn add(&mut self, other: &RewardTerms) {
        self.progress += other.progress;
        self.goal += other.goal;
        self.obstacle += other.obstacle;
        self.collision += other.collision;
    }
}

/// LiDAR-spec study eq. (4): R = R_d + R_g - sum_i R_o,i (+ `collision_reward` on a collision step,
/// 0 in the paper). R_g is paid only when reached, and `reached` is never set on a collision step.
#[cfg(test)]
pub(crate) fn reward_001(
    inp: &RewardInput<'_>,
    progress_gain: f64,
    reach_bonus: f64,
    d_col: f64,
    collision_reward: f64,
) -> f64 {
    reward_001_terms(inp, progress_gain, reach_bonus, d_col, collision_reward).total()
}

/// [`reward_001`]'s terms.
pub(crate) fn reward_001_terms(
    inp: &RewardInput<'_>,
    progress_gain: f64,
    reach_bonus: f64,
    d_col: f64,
    collision_reward: f64,
) -> RewardTerms {
    let r_d = progress_gain * (inp.d_goal_prev - inp.d_goal_now);
    let r_g = if inp.reached { reach_bonus } else { 0.0 };
    let r_o: f64 = inp
        .readings_prev
        .iter()
        .zip(inp.readings)
        .map(|(&p, &n)| obstacle_term(p as f64, n as f64, d_col))
        .sum();
    let r_c = if inp.collided { collision_reward } else { 0.0 };
    RewardTerms {
        progress: r_d,
        goal: r_g,
        obstacle: -r_o,
        collision: r_c,
    }
}

/// Point-pairs paper §2.1: collision -> `collision_reward` (-10); reached -> `reach_reward` (+10);
/// otherwise `distance_gain` (K = -0.1) times the remaining distance. The paper's text swaps the
/// reach and navigation cases (it pays +10 while the robot is *farther* than 0.4 m from the goal,
/// which would reward staying away); this follows the evident intent.
#[cfg(test)]
pub(crate) fn reward_000(
    inp: &RewardInput<'_>,
    reach_reward: f64,
    distance_gain: f64,
    collision_reward: f64,
) -> f64 {
    reward_000_terms(inp, reach_reward, distance_gain, collision_reward).total()
}

/// [`reward_000`]'s terms (exactly one is non-zero).
pub(crate) fn reward_000_terms(
    inp: &RewardInput<'_>,
    reach_reward: f64,
    distance_gain: f64,
    collision_reward: f64,
) -> RewardTerms {
    let mut t = RewardTerms::default();
    if inp.collided {
        t.collision = collision_reward;
    } else if inp.reached {
        t.goal = reach_reward;
    } else {
        t.progress = distance_gain * inp.d_goal_now;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inp<'a>(
        dp: f64,
        dn: f64,
        reached: bool,
        collided: bool,
        rp: &'a [f32],
        rn: &'a [f32],
    ) -> RewardInput<'a> {
        RewardInput {
            d_goal_prev: dp,
            d_goal_now: dn,
            reached,
            collided,
            readings_prev: rp,
            readings: rn,
        }
    }

    #[test]
    fn eq7_both_cases_and_outside() {
        // Case 1: 1.0 -> 0.5 within d_col = 2: 0.5 [(2 - 0.5)^2 - (1 - 0.5)^2] = 0.5 (2.25 - 0.25)
        // = 1.
        assert!((obstacle_term(1.0, 0.5, 2.0) - 1.0).abs() < 1e-12);
        // Moving away gives the negative of the same difference.
        assert!((obstacle_term(0.5, 1.0, 2.0) + 1.0).abs() < 1e-12);
        // Case 2: 2.5 -> 1.0 (entering): 0.5 (1 - 0.5)^2 = 0.125.
        assert!((obstacle_term(2.5, 1.0, 2.0) - 0.125).abs() < 1e-12);
        // Exactly at d_col counts as inside: 0.5 (0.5 - 0.5)^2 = 0.
        assert_eq!(obstacle_term(3.0, 2.0, 2.0), 0.0);
        // Outside d_col now: 0, whatever before.
        assert_eq!(obstacle_term(1.0, 2.01, 2.0), 0.0);
        assert_eq!(obstacle_term(3.0, 3.5, 2.0), 0.0);
        // Degenerate 0 reading stays finite.
        assert!(obstacle_term(0.0, 0.0, 2.0).is_finite());
    }

    #[test]
    fn reward_001_hand_computed() {
        let none: [f32; 0] = [];
        // Progress only: 20 (1.0 - 0.975) = 0.5.
        let r = reward_001(
            &inp(1.0, 0.975, false, false, &none, &none),
            20.0,
            200.0,
            2.0,
            0.0,
        );
        assert!((r - 0.5).abs() < 1e-12);
        // Reaching: 20 (0.21 - 0.19) + 200 = 200.4.
        let r = reward_001(
            &inp(0.21, 0.19, true, false, &none, &none),
            20.0,
            200.0,
            2.0,
            0.0,
        );
        assert!((r - 200.4).abs() < 1e-9);
        // Obstacle sum over two readings: 1.0 -> 0.5 (term 1) and 2.5 -> 1.0 (0.125); goal d
        // grows 1.0 -> 1.025 (R_d = -0.5): total -0.5 - 1.125 = -1.625.
        let r = reward_001(
            &inp(1.0, 1.025, false, false, &[1.0, 2.5], &[0.5, 1.0]),
            20.0,
            200.0,
            2.0,
            0.0,
        );
        assert!((r + 1.625).abs() < 1e-9, "{r}");
        // Collision step: no R_g, plus the (here -5) collision reward: 0.5 - 5 = -4.5.
        let r = reward_001(
            &inp(1.0, 0.975, false, true, &none, &none),
            20.0,
            200.0,
            2.0,
            -5.0,
        );
        assert!((r + 4.5).abs() < 1e-12);
    }

    #[test]
    fn reward_000_cases() {
        let none: [f32; 0] = [];
        assert_eq!(
            reward_000(&inp(1.0, 0.3, true, false, &none, &none), 10.0, -0.1, -10.0),
            10.0
        );
        assert_eq!(
            reward_000(&inp(1.0, 0.3, true, true, &none, &none), 10.0, -0.1, -10.0),
            -10.0
        );
        assert_eq!(
            reward_000(&inp(1.0, 2.5, false, true, &none, &none), 10.0, -0.1, -10.0),
            -10.0
        );
        let r = reward_000(
            &inp(1.0, 2.5, false, false, &none, &none),
            10.0,
            -0.1,
            -10.0,
        );
        assert!((r + 0.25).abs() < 1e-12);
    }
}
