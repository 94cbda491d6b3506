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
    pub on_unstable: OnUnstable,
}

/// What to do with a trajectory whose simulation goes unstable. Whatever is chosen is recorded
/// in the dataset's provenance (`unstable`), never silent.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Default,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[strum(serialize_all = "kebab-case")]
pub enum OnUnstable {
    /// Stop with an error naming the trajectory and step.
    #[default]
    Fail,
    /// Leave the trajectory out.
    Drop,
    /// Keep the rows up to the last stable state (at least 2, else drop it).
    Truncate,
}

impl OnUnstable {
    pub fn name(self) -> &'static str {
        self.into()
    }
}

/// One trajectory that went unstable.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct UnstableTrajectory {
    pub trajectory: usize,
    pub step: usize,
    pub reason: String,
    pub action: &'static str,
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
) -> Result<GeneratedData> {
    spec.validate()?;
    let sim = benchmark.simulator()?;
    let system = sim.system().clone();
    let (n, m) = (system.n(), system.m());
    let bounds = sim.control_bounds().to_vec();
    let outcomes = (0..spec.trajectories)
        .into_par_iter()
        .map(|i| -> Result<Outcome> {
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
                    progress();
                    return unstable(benchmark.name(), spec, &system, i, t, why, states, controls);
                }
            }
            progress();
            Trajectory::new(&system, states, controls).map(|t| (Some(t), None))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut trajectories = Vec::with_capacity(outcomes.len());
    let mut unstable = Vec::new();
    for (trajectory, instability) in outcomes {
        trajectories.extend(trajectory);
        unstable.extend(instability);
    }
    if trajectories.is_empty() {
        return Err(Error::invalid(
            benchmark.name(),
            "--on-unstable",
            format!(
                "every one of the {} trajectories went unstable (first: trajectory {}, step {}: {})",
                spec.trajectories, unstable[0].trajectory, unstable[0].step, unstable[0].reason
            ),
        ));
    }
    let provenance = Provenance {
        benchmark: Some(benchmark.name().to_string()),
        variant: benchmark
            .variant_of()
            .map(|(base, change)| format!("{base}/{change}")),
        generator: Some(spec.input.name().to_string()),
        seed: Some(spec.seed),
        extra: Default::default(),
    };
    let mut dataset = Dataset::new(system, trajectories, provenance)?;
    if !unstable.is_empty() {
        dataset.provenance.extra.insert(
            "unstable".into(),
            serde_json::to_value(&unstable).expect("serialises"),
        );
    }
    Ok(GeneratedData { dataset, unstable })
}

/// A finished trajectory and/or the record of its instability.
type Outcome = (Option<Trajectory>, Option<UnstableTrajectory>);

#[derive(Debug)]
pub struct GeneratedData {
    pub dataset: Dataset,
    /// Trajectories that went unstable and were dropped or truncated (also in the provenance).
    pub unstable: Vec<UnstableTrajectory>,
}

#[allow(clippy::too_many_arguments)]
fn unstable(
    benchmark: &str,
    spec: &GenerateSpec,
    system: &mpcfolio_core::data::System,
    trajectory: usize,
    step: usize,
    reason: String,
    mut states: Vec<f64>,
    mut controls: Vec<f64>,
) -> Result<Outcome> {
    let (n, m) = (system.n(), system.m());
    let mut record = UnstableTrajectory {
        trajectory,
        step,
        reason,
        action: spec.on_unstable.name(),
    };
    match spec.on_unstable {
        OnUnstable::Fail => Err(Error::invalid(
            benchmark,
            format!("trajectory {trajectory}, step {step}"),
            format!(
                "simulation became unstable: {} (choose --on-unstable drop or truncate to keep \
                 the rest)",
                record.reason
            ),
        )),
        OnUnstable::Truncate if step + 1 >= 2 => {
            // Rows 0..=step are the states before the failed step.
            states.truncate((step + 1) * n);
            controls.truncate((step + 1) * m);
            Trajectory::new(system, states, controls).map(|t| (Some(t), Some(record)))
        }
        OnUnstable::Truncate | OnUnstable::Drop => {
            record.action = "drop";
            Ok((None, Some(record)))
        }
    }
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
                on_unstable: OnUnstable::Fail,
            };
            let d = generate(b, &spec, &|| {}).unwrap().dataset;
            assert_eq!(d.trajectories().len(), 5);
            assert_eq!(d.total_steps(), 100);
            let again = generate(b, &spec, &|| {}).unwrap().dataset;
            assert_eq!(d.content_hash(), again.content_hash());
            let other = generate(
                b,
                &GenerateSpec {
                    seed: 101,
                    ..spec.clone()
                },
                &|| {},
            )
            .unwrap()
            .dataset;
            assert_ne!(d.content_hash(), other.content_hash());
            // Re-simulate one step of every trajectory: the data are the simulator's.
            let mut s = b.simulator().unwrap().session().unwrap();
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
            on_unstable: OnUnstable::Fail,
        };
        let d = generate(&b, &spec, &|| {}).unwrap().dataset;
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
            on_unstable: OnUnstable::Fail,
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
