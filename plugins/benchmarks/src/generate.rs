//! Dataset generation: roll a benchmark's simulator from its data initial-state distribution
//! under an excitation signal. Trajectory i draws from its own seeded stream, so the result is
//! the same whatever the thread count.

use crate::inputs::{self, InputKind};
use mpcfolio_core::data::{Dataset, Provenance, Trajectory};
use mpcfolio_core::plugin::{Benchmark, StepStatus};
use mpcfolio_core::rng;
use mpcfolio_core::{Error, Result};
use rayon::prelude::*;

#[derive(Clone, Debug)]
pub struct GenerateSpec {
    pub trajectories: usize,
    pub steps: usize,
    pub seed: u64,
    pub input: InputKind,
}

impl GenerateSpec {
    pub fn validate(&self) -> Result<()> {
        if self.trajectories == 0 {
            return Err(Error::invalid(
                "data generate",
                "--trajs",
                "must be at least 1, got 0",
            ));
        }
        if self.steps < 2 {
            return Err(Error::invalid(
                "data generate",
                "--steps",
                format!("must be at least 2, got {}", self.steps),
            ));
        }
        Ok(())
    }
}

/// Generates the dataset; `progress` is called once per finished trajectory (from any thread).
pub fn generate(
    benchmark: &dyn Benchmark,
    spec: &GenerateSpec,
    progress: &(dyn Fn() + Sync),
) -> Result<Dataset> {
    spec.validate()?;
    let sim = benchmark.simulator();
    let system = sim.system().clone();
    let (n, m) = (system.n(), system.m());
    let bounds = sim.control_bounds().to_vec();
    let trajectories = (0..spec.trajectories)
        .into_par_iter()
        .map(|i| -> Result<Trajectory> {
            let mut rng = rng::stream(spec.seed, i as u64);
            let mut states = vec![0.0; spec.steps * n];
            let mut controls = vec![0.0; spec.steps * m];
            benchmark.sample_data_initial_state(&mut rng, &mut states[..n]);
            inputs::fill(spec.input, &bounds, spec.steps, &mut rng, &mut controls);
            let mut session = sim.session()?;
            for t in 0..spec.steps - 1 {
                let (done, next) = states.split_at_mut((t + 1) * n);
                if let StepStatus::Unstable(why) = session.step(
                    &done[t * n..],
                    &controls[t * m..(t + 1) * m],
                    &mut next[..n],
                ) {
                    return Err(Error::invalid(
                        benchmark.name(),
                        format!("trajectory {i}, step {t}"),
                        format!("simulation became unstable: {why}"),
                    ));
                }
            }
            progress();
            Trajectory::new(&system, states, controls)
        })
        .collect::<Result<Vec<_>>>()?;
    let provenance = Provenance {
        benchmark: Some(benchmark.name().to_string()),
        variant: None,
        generator: Some(spec.input.name().to_string()),
        seed: Some(spec.seed),
        extra: Default::default(),
    };
    Dataset::new(system, trajectories, provenance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analytic;

    #[test]
    fn generated_data_follow_the_dynamics_and_the_seed() {
        let benches = analytic::all();
        for b in &benches {
            let spec = GenerateSpec {
                trajectories: 5,
                steps: 20,
                seed: 100,
                input: InputKind::Uniform,
            };
            let d = generate(b, &spec, &|| {}).unwrap();
            assert_eq!(d.trajectories().len(), 5);
            assert_eq!(d.total_steps(), 100);
            let again = generate(b, &spec, &|| {}).unwrap();
            assert_eq!(d.content_hash(), again.content_hash());
            let other = generate(
                b,
                &GenerateSpec {
                    seed: 101,
                    ..spec.clone()
                },
                &|| {},
            )
            .unwrap();
            assert_ne!(d.content_hash(), other.content_hash());
            // Re-simulate one step of every trajectory: the data are the simulator's.
            let mut s = b.simulator().session().unwrap();
            let n = d.system().n();
            for t in d.trajectories() {
                let mut x1 = vec![0.0; n];
                s.step(t.state(3), t.control(3), &mut x1);
                assert_eq!(x1, t.state(4));
                assert!(t.control(19).iter().all(|u| *u == 0.0));
            }
        }
    }

    #[test]
    fn cartpole_initial_states_follow_the_spec() {
        let b = analytic::all()
            .into_iter()
            .find(|b| b.name() == "cartpole-swingup")
            .unwrap();
        let spec = GenerateSpec {
            trajectories: 200,
            steps: 2,
            seed: 1,
            input: InputKind::Uniform,
        };
        let d = generate(&b, &spec, &|| {}).unwrap();
        for t in d.trajectories() {
            let x0 = t.state(0);
            assert!(x0[0].abs() <= 1.0 && x0[1..].iter().all(|v| *v == 0.0));
        }
    }

    #[test]
    fn zero_counts_are_rejected() {
        let b = &analytic::all()[0];
        let bad = GenerateSpec {
            trajectories: 0,
            steps: 10,
            seed: 0,
            input: InputKind::Uniform,
        };
        assert!(generate(b, &bad, &|| {})
            .unwrap_err()
            .to_string()
            .contains("--trajs"));
        let bad = GenerateSpec {
            trajectories: 1,
            steps: 1,
            ..bad
        };
        assert!(generate(b, &bad, &|| {})
            .unwrap_err()
            .to_string()
            .contains("--steps"));
    }
}
