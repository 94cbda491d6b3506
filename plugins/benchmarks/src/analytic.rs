//! The analytic benchmarks of `spec/benchmarks.md` §1.

use mpcfolio_core::control::{Task, TaskScore};
use mpcfolio_core::plugin::{Benchmark, Simulator};
use mpcfolio_core::rng::Rng;
use rand::Rng as _;

pub struct AnalyticBenchmark {
    name: &'static str,
    description: &'static str,
    simulator: Box<dyn Simulator>,
    task: Task,
    /// Per-dimension uniform ranges of a data trajectory's initial state.
    data_initial_ranges: Vec<(f64, f64)>,
}

impl Benchmark for AnalyticBenchmark {
    fn name(&self) -> &str {
        self.name
    }
    fn description(&self) -> &str {
        self.description
    }
    fn simulator(&self) -> mpcfolio_core::Result<&dyn Simulator> {
        Ok(self.simulator.as_ref())
    }
    fn task(&self) -> Task {
        self.task.clone()
    }
    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        for (x, (lo, hi)) in x0.iter_mut().zip(&self.data_initial_ranges) {
            *x = if lo == hi {
                *lo
            } else {
                rng.random_range(*lo..*hi)
            };
        }
    }
}

fn threshold(dims: &[usize], threshold: f64) -> TaskScore {
    TaskScore::ThresholdSeconds {
        dims: dims.to_vec(),
        goal: vec![0.0; dims.len()],
        threshold,
    }
}

pub fn all() -> Vec<AnalyticBenchmark> {
    vec![
        AnalyticBenchmark {
            name: "cartpole-swingup",
            description: "cart-pole swing-up, u = cart acceleration, Euler dt 0.05",
            simulator: Box::new(mpcfolio_sim_analytic::cartpole()),
            task: Task {
                initial_state: vec![3.1, 0.0, 0.0, 0.0],
                steps: 200,
                score: threshold(&[0, 1, 2], 0.2),
            },
            data_initial_ranges: vec![(-1.0, 1.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
        },
        AnalyticBenchmark {
            name: "cartpole-swingup-v2",
            description:
                "cart-pole swing-up scored per step outside θ, ω ∈ [−0.2, 0.2], x ∈ [−10, 10]",
            simulator: Box::new(mpcfolio_sim_analytic::cartpole()),
            task: Task {
                initial_state: vec![3.1, 0.0, 0.0, 0.0],
                steps: 200,
                score: TaskScore::StepsOutsideBox {
                    lower: vec![-0.2, -0.2, -10.0, f64::NEG_INFINITY],
                    upper: vec![0.2, 0.2, 10.0, f64::INFINITY],
                },
            },
            data_initial_ranges: vec![(-1.0, 1.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)],
        },
        AnalyticBenchmark {
            name: "pendulum-swingup",
            description: "torque-limited pendulum swing-up, RK4 (10 substeps) per 0.05 s",
            simulator: Box::new(mpcfolio_sim_analytic::pendulum()),
            task: Task {
                initial_state: vec![3.1, 0.0],
                steps: 200,
                score: threshold(&[0, 1], 0.1),
            },
            data_initial_ranges: vec![(-1.0, 1.0), (-3.0, 3.0)],
        },
        AnalyticBenchmark {
            name: "double-integrator",
            description: "double integrator ẍ = u, Euler dt 0.05 (fast tests)",
            simulator: Box::new(mpcfolio_sim_analytic::double_integrator()),
            task: Task {
                initial_state: vec![10.0, 0.0],
                steps: 200,
                score: threshold(&[0, 1], 0.1),
            },
            data_initial_ranges: vec![(-10.0, 10.0), (-5.0, 5.0)],
        },
    ]
}
