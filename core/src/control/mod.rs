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
    /// The score's contribution of one visited state; None for reward-scored tasks, whose
    /// stages need the controls and the next state (`Task::score_rollout`).
    pub fn stage(&self, x: &[f64], dt: f64) -> Option<f64> {
        Some(match self {
            TaskScore::ThresholdSeconds {
                dims,
                goal,
                threshold,
            } => {
                let outside = dims
                    .iter()
                    .zip(goal)
                    .any(|(&i, g)| (x[i] - g).abs() > *threshold);
                if outside {
                    dt
                } else {
                    0.0
                }
            }
            TaskScore::StepsOutsideBox { lower, upper } => {
                let outside = x
                    .iter()
                    .zip(lower.iter().zip(upper))
                    .any(|(v, (lo, hi))| v < lo || v > hi);
                f64::from(u8::from(outside))
            }
            TaskScore::RewardSum { .. } => return None,
        })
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

/// Where a closed loop starts, how long it runs and how it is scored.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize)]
pub struct Task {
    pub initial_state: Vec<f64>,
    pub steps: usize,
    pub score: TaskScore,
}

impl Task {
    /// Score of visited states x_0..x_{steps−1} (row-major, n per row): the first `steps` rows.
    /// None for reward-scored tasks (use `score_rollout`).
    pub fn score_states(&self, states: &[f64], n: usize, dt: f64) -> Option<f64> {
        states
            .chunks(n)
            .take(self.steps)
            .map(|x| self.score.stage(x, dt))
            .sum()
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
        assert_eq!(s.stage(&[0.0, -100.0], 0.05), Some(0.0));
        assert_eq!(s.stage(&[0.3, 0.0], 0.05), Some(1.0));
        assert_eq!(s.stage(&[0.0, 1.5], 0.05), Some(1.0));
    }
}
