//! `mpcfolio control eval`: run a controller in closed loop on a benchmark's true dynamics.

use clap::Subcommand;
use mpcfolio_core::control::closed_loop::{Rollout, INFEASIBLE_PENALTY};
use mpcfolio_core::control::controller_file::{controller_path, ControllerFile};
use mpcfolio_core::control::Task;
use mpcfolio_core::data::{self, Dataset, Provenance, Trajectory};
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum ControlCommand {
    /// Score a controller in closed loop on the benchmark's true dynamics: score, termination,
    /// solve time per step, and the trajectories written to a file.
    Eval {
        /// A controller file, or a control-tuning run directory (its controller.json).
        #[arg(long)]
        controller: PathBuf,
        /// Benchmark to run on (default: the controller file's).
        #[arg(long)]
        benchmark: Option<String>,
        /// Plan with this saved model (a model file or a tuning run) instead of the file's.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Episode 0 starts at the task's initial state; the others at initial states drawn from
        /// the benchmark's data distribution (seeded by --seed).
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Where to write the visited trajectories (.npz; default: next to the controller).
        #[arg(short, long)]
        out: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

/// The rollout as a dataset trajectory (its last control row is zero, as generated data's).
fn as_trajectory(r: &Rollout, system: &data::System) -> Result<Trajectory> {
    let rows = r.states.len() / system.n();
    let mut controls = r.controls.clone();
    controls.resize(rows * system.m(), 0.0);
    Trajectory::new(system, r.states.clone(), controls)
}

/// The most episodes one `control eval` runs (documented in the README).
const MAX_EPISODES: u128 = 100_000;

pub fn run(cmd: ControlCommand) -> Result<()> {
    match cmd {
        ControlCommand::Eval {
            controller,
            benchmark,
            model,
            episodes,
            seed,
            out,
            json,
        } => {
            if episodes == 0 {
                return Err(Error::invalid(
                    "control eval",
                    "--episodes",
                    "must be at least 1",
                ));
            }
            mpcfolio_core::fsutil::check_cap(
                episodes as u128,
                MAX_EPISODES,
                "control eval",
                "--episodes",
            )?;
            let path = controller_path(&controller);
            let out_path = out
                .clone()
                .unwrap_or_else(|| path.with_extension("eval.npz"));
            let mut inputs = vec![path.as_path()];
            inputs.extend(model.as_deref());
            mpcfolio_core::fsutil::refuse_overwriting_inputs(&out_path, &inputs, "control eval")?;
            let mut file = ControllerFile::read(&path)?;
            if let Some(m) = model {
                let absolute = std::env::current_dir().map(|d| d.join(&m)).unwrap_or(m);
                file.model =
                    mpcfolio_core::control::controller_file::ModelSource::File { path: absolute };
            }
            let registry = crate::wiring::registry()?;
            // The benchmark comes from --benchmark, or else from the controller file: the
            // error names where.
            let bench = match &benchmark {
                Some(name) => registry
                    .benchmark(name)
                    .map_err(|e| e.context_as("benchmark", "--benchmark"))?,
                None => registry.benchmark(&file.benchmark).map_err(|e| {
                    e.context_as("benchmark", &format!("{} (benchmark)", path.display()))
                })?,
            };
            let name = bench.name().to_string();
            let sim = bench.simulator()?;
            let system = sim.system().clone();
            let mut built = file.build(&registry, bench.clone(), &path)?;
            for left_out in file.unweighted(&system) {
                eprintln!("note: {}: {left_out} not given, weight 0", path.display());
            }
            let base_task = bench.task();
            let mut rng = mpcfolio_core::rng::seeded(seed);
            let mut rollouts = Vec::new();
            for e in 0..episodes {
                let mut task: Task = base_task.clone();
                if e > 0 {
                    bench.sample_data_initial_state(&mut rng, &mut task.initial_state);
                }
                let r = built.run_on(bench.as_ref(), &task)?;
                rollouts.push(r);
            }
            let out = out_path;
            // An episode that failed at its first step has one state: no trajectory to keep,
            // but its score and reason are reported like any other's.
            let kept: Vec<&Rollout> = rollouts
                .iter()
                .filter(|r| r.states.len() >= 2 * system.n())
                .collect();
            let written = if kept.is_empty() {
                None
            } else {
                let trajectories = kept
                    .iter()
                    .map(|r| as_trajectory(r, &system))
                    .collect::<Result<Vec<_>>>()?;
                let mut provenance = Provenance {
                    benchmark: Some(name.clone()),
                    generator: Some(format!("control eval of {}", path.display())),
                    seed: Some(seed),
                    ..Provenance::default()
                };
                provenance.extra.insert(
                    "scores".into(),
                    kept.iter()
                        .map(|r| r.penalised_score())
                        .collect::<Vec<_>>()
                        .into(),
                );
                let dataset = Dataset::new(system.clone(), trajectories, provenance)?;
                data::write_npz(&dataset, &out)?;
                Some(out)
            };
            let scores: Vec<f64> = rollouts.iter().map(Rollout::penalised_score).collect();
            if json {
                let episodes: Vec<_> = rollouts
                    .iter()
                    .map(|r| {
                        serde_json::json!({
                            "score": r.penalised_score(), "task_score": r.score,
                            "infeasible": r.termination.infeasible(),
                            "termination": r.termination, "reason": r.termination.to_string(),
                            "steps": r.steps(), "mean_solve_seconds": r.mean_solve_seconds(),
                            "max_solve_seconds": r.solve_seconds.iter().cloned().fold(0.0, f64::max),
                            "fallbacks": r.fallbacks.len(),
                        })
                    })
                    .collect();
                println!(
                    "{}",
                    serde_json::json!({"benchmark": name, "controller": path, "episodes": episodes, "trajectories": written})
                );
            } else {
                println!(
                    "{}: {} on {name} ({}; an episode that ends early scores +{INFEASIBLE_PENALTY})",
                    path.display(),
                    file.optimizer.name,
                    bench.task().score.describe(&system.state_names)
                );
                for (i, r) in rollouts.iter().enumerate() {
                    let task = if r.termination.infeasible() {
                        format!(" (task {:.4})", r.score)
                    } else {
                        String::new()
                    };
                    println!(
                        "  episode {i}: score {:.4}{task}, {}, {} steps, solve {:.3} ms/step \
                         (max {:.3}), {} fallbacks",
                        r.penalised_score(),
                        r.termination,
                        r.steps(),
                        1e3 * r.mean_solve_seconds(),
                        1e3 * r.solve_seconds.iter().cloned().fold(0.0, f64::max),
                        r.fallbacks.len()
                    );
                }
                if scores.len() > 1 {
                    let mut s = scores.clone();
                    s.sort_by(f64::total_cmp);
                    println!("  median score {:.4}", s[s.len() / 2]);
                }
                match &written {
                    Some(out) => println!("  trajectories: {}", out.display()),
                    None => {
                        println!("  no trajectory to write: every episode failed at its first step")
                    }
                }
            }
        }
    }
    Ok(())
}
