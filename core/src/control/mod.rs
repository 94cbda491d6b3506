//! Tasks and their scores, costs, optimal control problems and closed-loop simulation.

pub mod closed_loop;
pub mod controller_file;
pub mod cost;
mod ocp;
pub mod rounded;

pub use ocp::Ocp;

use crate::plugin::StepReward;
use serde::Serialize;

/// How a finished closed-loop trajectory is scored; lower is better.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum TaskScore {
    /// Seconds outside the goal: Σ_t dt·[max_i |x_t,i − g_i| > threshold] over the chosen dims
    /// (the reference's integrated threshold cost).
    ThresholdSeconds {
        dims: Vec<usize>,
        goal: Vec<f64>,
        threshold: f64,
    },
    /// One per step whose state leaves the box lower ≤ x ≤ upper.
    StepsOutsideBox { lower: Vec<f64>, upper: Vec<f64> },
    /// offset − Σ_t r(x_t, u_t, x_{t+1}) with the benchmark's `StepReward` (the Gym robots:
    /// offset 200 over 200 steps).
    RewardSum { offset: f64 },
}

impl TaskScore {
    /// Whether a visited state counts against the score: outside the threshold (seconds) or
    /// the box (steps). None for reward-scored tasks, whose stages need the controls and the
    /// next state (`Task::score_rollout`).
    pub fn outside(&self, x: &[f64]) -> Option<bool> {
        Some(match self {
            TaskScore::ThresholdSeconds {
                dims,
                goal,
                threshold,
            } => dims
                .iter()
                .zip(goal)
                .any(|(&i, g)| (x[i] - g).abs() > *threshold),
            TaskScore::StepsOutsideBox { lower, upper } => x
                .iter()
                .zip(lower.iter().zip(upper))
                .any(|(v, (lo, hi))| v < lo || v > hi),
            TaskScore::RewardSum { .. } => return None,
        })
    }

    /// Distance of a state to the goal set, each state dimension divided by its scale (its
    /// data range): ‖e‖₂ with e_i = (|x_i − g_i| − threshold)₊ / s_i over a threshold score's
    /// dims, or e_i = (lo_i − x_i)₊ + (x_i − hi_i)₊ over s_i for a box. 0 exactly when the
    /// state does not count against the score. None for reward-scored tasks (no goal set).
    pub fn goal_distance(&self, x: &[f64], scale: &[f64]) -> Option<f64> {
        let squared: f64 = match self {
            TaskScore::ThresholdSeconds {
                dims,
                goal,
                threshold,
            } => dims
                .iter()
                .zip(goal)
                .map(|(&i, g)| (((x[i] - g).abs() - threshold).max(0.0) / scale[i]).powi(2))
                .sum(),
            TaskScore::StepsOutsideBox { lower, upper } => x
                .iter()
                .zip(lower.iter().zip(upper))
                .zip(scale)
                .map(|((v, (lo, hi)), s)| (((lo - v).max(0.0) + (v - hi).max(0.0)) / s).powi(2))
                .sum(),
            TaskScore::RewardSum { .. } => return None,
        };
        Some(squared.sqrt())
    }

    pub fn describe(&self, state_names: &[String]) -> String {
        match self {
            TaskScore::ThresholdSeconds {
                dims,
                goal,
                threshold,
            } => {
                let terms: Vec<String> = dims
                    .iter()
                    .zip(goal)
                    .map(|(&i, g)| match *g {
                        0.0 => format!("|{}|", state_names[i]),
                        g => format!("|{} − {g:.4}|", state_names[i]),
                    })
                    .collect();
                format!("seconds with max {} > {threshold}", terms.join(", "))
            }
            TaskScore::StepsOutsideBox { lower, upper } => {
                let parts: Vec<String> = state_names
                    .iter()
                    .zip(lower.iter().zip(upper))
                    .filter(|(_, (lo, hi))| lo.is_finite() || hi.is_finite())
                    .map(|(n, (lo, hi))| format!("{n} ∈ [{lo}, {hi}]"))
                    .collect();
                format!("steps outside {}", parts.join(", "))
            }
            TaskScore::RewardSum { offset } => format!("{offset} − Σ reward"),
        }
    }
}

/// `steps` steps of `dt` in seconds, rounded once: divided by the rate when 1/dt is a whole
/// number (28 steps of 0.05 s are 1.4, where 28 × 0.05 is 1.4000000000000001), else multiplied.
fn seconds(steps: usize, dt: f64) -> f64 {
    let rate = 1.0 / dt;
    if (rate - rate.round()).abs() < 1e-9 * rate {
        steps as f64 / rate.round()
    } else {
        steps as f64 * dt
    }
}

/// Where a closed loop starts, how long it runs and how it is scored.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Task {
    pub initial_state: Vec<f64>,
    pub steps: usize,
    pub score: TaskScore,
}

impl Task {
    /// Score of visited states x_0..x_{steps−1} (row-major, n per row): the first `steps` rows.
    /// The states outside are counted, then a threshold score multiplies the count by dt once,
    /// so that 200 steps of 0.05 s score exactly 10. None for reward-scored tasks (use
    /// `score_rollout`).
    pub fn score_states(&self, states: &[f64], n: usize, dt: f64) -> Option<f64> {
        let mut outside = 0usize;
        for x in states.chunks(n).take(self.steps) {
            outside += usize::from(self.score.outside(x)?);
        }
        Some(match self.score {
            TaskScore::ThresholdSeconds { .. } => seconds(outside, dt),
            _ => outside as f64,
        })
    }

    /// The dense companion of the score: the time-integrated scaled distance to the goal set,
    /// dt · Σ_{t<steps} d(x_t) with d = [`TaskScore::goal_distance`]. An episode that ended
    /// early counts its missing steps at its last state's distance, so that among episodes
    /// that all fail the one that came closer costs less. None for reward-scored tasks.
    pub fn progress(&self, states: &[f64], n: usize, dt: f64, scale: &[f64]) -> Option<f64> {
        if !self.has_goal() {
            return None;
        }
        let mut total = 0.0;
        let mut last = 0.0;
        let mut visited = 0;
        for x in states.chunks(n).take(self.steps) {
            last = self.score.goal_distance(x, scale)?;
            total += last;
            visited += 1;
        }
        Some(dt * (total + last * (self.steps - visited) as f64))
    }

    /// The score of an episode never in the goal set (every step outside it): what a
    /// controller that achieved nothing scores. None for reward-scored tasks.
    pub fn worst_score(&self, dt: f64) -> Option<f64> {
        match self.score {
            TaskScore::ThresholdSeconds { .. } => Some(seconds(self.steps, dt)),
            TaskScore::StepsOutsideBox { .. } => Some(self.steps as f64),
            TaskScore::RewardSum { .. } => None,
        }
    }

    /// Whether the task has a goal set for [`Task::progress`] to measure against.
    pub fn has_goal(&self) -> bool {
        !matches!(self.score, TaskScore::RewardSum { .. })
    }

    /// Score of a rollout: states x_0..x_T (T+1 rows) and controls u_0..u_{T−1}. A reward-scored
    /// task needs the benchmark's reward; it sums the first `steps` transitions.
    pub fn score_rollout(
        &self,
        states: &[f64],
        controls: &[f64],
        (n, m): (usize, usize),
        dt: f64,
        reward: Option<&mut (dyn StepReward + '_)>,
    ) -> Option<f64> {
        match (&self.score, reward) {
            (TaskScore::RewardSum { offset }, Some(r)) => {
                let total: f64 = states
                    .chunks(n)
                    .zip(states.chunks(n).skip(1))
                    .zip(controls.chunks(m))
                    .take(self.steps)
                    .map(|((x, x_next), u)| r.reward(x, u, x_next))
                    .sum();
                Some(offset - total)
            }
            (TaskScore::RewardSum { .. }, None) => None,
            _ => self.score_states(states, n, dt),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_seconds_counts_visited_states() {
        let task = Task {
            initial_state: vec![3.1, 0.0],
            steps: 3,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0, 1],
                goal: vec![0.0, 0.0],
                threshold: 0.2,
            },
        };
        // Outside, inside, outside (second dim), then a fourth row beyond `steps`.
        let states = [3.1, 0.0, 0.1, -0.1, 0.0, 0.3, 9.0, 9.0];
        assert!((task.score_states(&states, 2, 0.05).unwrap() - 0.1).abs() < 1e-12);
    }

    #[test]
    fn the_worst_score_is_every_step_outside() {
        let mut task = Task {
            initial_state: vec![3.0, 0.0],
            steps: 200,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0],
                goal: vec![0.0],
                threshold: 0.2,
            },
        };
        // An episode that never enters the goal set scores exactly the worst.
        let far: Vec<f64> = [3.0, 0.0].repeat(200);
        assert_eq!(task.score_states(&far, 2, 0.05), Some(10.0));
        assert_eq!(task.worst_score(0.05), Some(10.0));
        task.score = TaskScore::StepsOutsideBox {
            lower: vec![-1.0, -1.0],
            upper: vec![1.0, 1.0],
        };
        assert_eq!(task.score_states(&far, 2, 0.05), task.worst_score(0.05));
        task.score = TaskScore::RewardSum { offset: 200.0 };
        assert_eq!(task.worst_score(0.05), None);
    }

    struct Progress;
    impl StepReward for Progress {
        fn reward(&mut self, x: &[f64], u: &[f64], x_next: &[f64]) -> f64 {
            x_next[0] - x[0] - u[0] * u[0]
        }
    }

    #[test]
    fn reward_sum_scores_transitions() {
        let task = Task {
            initial_state: vec![0.0],
            steps: 2,
            score: TaskScore::RewardSum { offset: 200.0 },
        };
        let states = [0.0, 1.0, 3.0, 10.0];
        let controls = [1.0, 0.5, 7.0];
        // (1 − 1) + (2 − 0.25); the third transition is beyond `steps`.
        let score = task.score_rollout(&states, &controls, (1, 1), 0.05, Some(&mut Progress));
        assert_eq!(score, Some(200.0 - 1.75));
        assert_eq!(
            task.score_rollout(&states, &controls, (1, 1), 0.05, None),
            None
        );
        assert_eq!(task.score_states(&states, 1, 0.05), None);
    }

    #[test]
    fn box_counts_steps() {
        let s = TaskScore::StepsOutsideBox {
            lower: vec![-0.2, f64::NEG_INFINITY],
            upper: vec![0.2, 1.0],
        };
        assert_eq!(s.outside(&[0.0, -100.0]), Some(false));
        assert_eq!(s.outside(&[0.3, 0.0]), Some(true));
        assert_eq!(s.outside(&[0.0, 1.5]), Some(true));
        // Scaled distance outside the box: 0.1 / 0.5 in the first dimension, 0.5 / 2 in the
        // second.
        let d = s.goal_distance(&[0.3, 1.5], &[0.5, 2.0]).unwrap();
        assert!((d - (0.2f64.powi(2) + 0.25f64.powi(2)).sqrt()).abs() < 1e-12);
        assert_eq!(s.goal_distance(&[0.1, 0.0], &[0.5, 2.0]), Some(0.0));
    }

    #[test]
    fn a_threshold_score_is_a_step_count_times_dt() {
        let task = Task {
            initial_state: vec![1.0],
            steps: 200,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0],
                goal: vec![0.0],
                threshold: 0.1,
            },
        };
        let states = vec![1.0; 201];
        // Summing 0.05 two hundred times gives 10.000000000000007.
        assert_eq!(task.score_states(&states, 1, 0.05), Some(10.0));
        // 28 × 0.05 is 1.4000000000000001; 28 / 20 is 1.4.
        let mut inside = vec![0.0; 201];
        inside[..28].fill(1.0);
        assert_eq!(task.score_states(&inside, 1, 0.05), Some(1.4));
        assert_eq!(seconds(3, 0.3), 3.0 * 0.3);
    }

    #[test]
    fn progress_integrates_the_scaled_distance_to_the_goal_set() {
        let task = Task {
            initial_state: vec![0.0, 0.0],
            steps: 4,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0],
                goal: vec![1.0],
                threshold: 0.5,
            },
        };
        let scale = [2.0, 1.0];
        // Distances (|x − 1| − 0.5)₊ / 2: 0.25, 0.0 (inside), 0.5; the episode ended after
        // three states, so the fourth step counts the last distance again.
        let states = [-0.0, 9.0, 1.2, 9.0, 2.5, 9.0];
        let p = task.progress(&states, 2, 0.1, &scale).unwrap();
        assert!((p - 0.1 * (0.25 + 0.0 + 0.5 + 0.5)).abs() < 1e-12);
        let reward = Task {
            score: TaskScore::RewardSum { offset: 1.0 },
            ..task
        };
        assert_eq!(reward.progress(&states, 2, 0.1, &scale), None);
        assert!(!reward.has_goal());
    }
}
