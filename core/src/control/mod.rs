//! Tasks and their scores. (Costs, OCPs and closed-loop simulation grow here.)

use serde::Serialize;

/// How a finished closed-loop trajectory is scored; lower is better.
#[derive(Clone, Debug, PartialEq, Serialize)]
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
}

impl TaskScore {
    /// The score's contribution of one visited state.
    pub fn stage(&self, x: &[f64], dt: f64) -> f64 {
        match self {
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
        }
    }

    pub fn describe(&self, state_names: &[String]) -> String {
        match self {
            TaskScore::ThresholdSeconds {
                dims, threshold, ..
            } => {
                let names: Vec<&str> = dims.iter().map(|&i| state_names[i].as_str()).collect();
                format!("seconds with max |{}| > {threshold}", names.join("|, |"))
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
        }
    }
}

/// Where a closed loop starts, how long it runs and how it is scored.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Task {
    pub initial_state: Vec<f64>,
    pub steps: usize,
    pub score: TaskScore,
}

impl Task {
    /// Score of visited states x_0..x_{steps−1} (row-major, n per row): the first `steps` rows.
    pub fn score_states(&self, states: &[f64], n: usize, dt: f64) -> f64 {
        states
            .chunks(n)
            .take(self.steps)
            .map(|x| self.score.stage(x, dt))
            .sum()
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
        assert!((task.score_states(&states, 2, 0.05) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn box_counts_steps() {
        let s = TaskScore::StepsOutsideBox {
            lower: vec![-0.2, f64::NEG_INFINITY],
            upper: vec![0.2, 1.0],
        };
        assert_eq!(s.stage(&[0.0, -100.0], 0.05), 0.0);
        assert_eq!(s.stage(&[0.3, 0.0], 0.05), 1.0);
        assert_eq!(s.stage(&[0.0, 1.5], 0.05), 1.0);
    }
}
