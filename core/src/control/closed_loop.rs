//! Closed-loop simulation of a controller against a plant: a benchmark's true dynamics or a
//! learned model standing in for them (a surrogate).

use crate::control::Task;
use crate::data::{System, Trajectory};
use crate::plugin::{
    Controller, Model, SimSession, SolveStatus, StepReward, StepStatus, Workspace,
};
use crate::{Error, Result};
use std::time::Instant;

/// What the controller acts on: it takes u and moves to the next observation.
pub trait Plant {
    fn system(&self) -> &System;
    /// Starts an episode at observation x0.
    fn reset(&mut self, x0: &[f64]) -> Result<()>;
    fn step(&mut self, u: &[f64], x_next: &mut [f64]) -> StepStatus;
}

/// The true dynamics, through one simulator session.
pub struct SimulatorPlant<'a> {
    system: System,
    session: Box<dyn SimSession + 'a>,
    x: Vec<f64>,
}

impl<'a> SimulatorPlant<'a> {
    pub fn new(system: System, session: Box<dyn SimSession + 'a>) -> Self {
        let n = system.n();
        SimulatorPlant {
            system,
            session,
            x: vec![0.0; n],
        }
    }
}

impl Plant for SimulatorPlant<'_> {
    fn system(&self) -> &System {
        &self.system
    }
    fn reset(&mut self, x0: &[f64]) -> Result<()> {
        self.x.copy_from_slice(x0);
        Ok(())
    }
    fn step(&mut self, u: &[f64], x_next: &mut [f64]) -> StepStatus {
        let status = self.session.step(&self.x, u, x_next);
        self.x.copy_from_slice(x_next);
        status
    }
}

/// A learned model as the plant: its own model state z, observation = z's first n entries.
pub struct ModelPlant<'a> {
    model: &'a dyn Model,
    z: Vec<f64>,
    z_next: Vec<f64>,
    work: Workspace,
}

impl<'a> ModelPlant<'a> {
    pub fn new(model: &'a dyn Model) -> Self {
        let d = model.state_dim();
        ModelPlant {
            model,
            z: vec![0.0; d],
            z_next: vec![0.0; d],
            work: Workspace::new(model, 1),
        }
    }
}

/// A two-row trajectory at rest at x (the model-state constructor needs a trajectory).
fn at_rest(system: &System, x: &[f64]) -> Result<Trajectory> {
    let states: Vec<f64> = x.iter().chain(x).copied().collect();
    Trajectory::new(system, states, vec![0.0; 2 * system.m()])
}

impl Plant for ModelPlant<'_> {
    fn system(&self) -> &System {
        self.model.system()
    }
    fn reset(&mut self, x0: &[f64]) -> Result<()> {
        let traj = at_rest(self.model.system(), x0)?;
        self.model.state_at(&traj, 0, &mut self.z);
        Ok(())
    }
    fn step(&mut self, u: &[f64], x_next: &mut [f64]) -> StepStatus {
        self.model
            .predict_with(&self.z, u, &mut self.z_next, self.work.as_mut_slice());
        std::mem::swap(&mut self.z, &mut self.z_next);
        let n = x_next.len();
        x_next.copy_from_slice(&self.z[..n]);
        if self.z.iter().all(|v| v.is_finite()) {
            StepStatus::Ok
        } else {
            StepStatus::Unstable("the model predicted a non-finite state".into())
        }
    }
}

/// Why an episode ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Termination {
    /// All of the task's steps ran.
    Steps,
    /// The state left its bounds (or became non-finite) at this step.
    InfeasibleState { step: usize },
    /// The plant could not continue (simulator instability).
    Unstable { step: usize, reason: String },
    /// The controller produced no usable control.
    ControllerFailed { step: usize, reason: String },
    /// Stopped at this step: at its pace so far the episode would end after its deadline
    /// (`projected_s` from its start), so waiting for the time-out would only burn a worker.
    OverTime { step: usize, projected_s: f64 },
}

impl Termination {
    /// Did the episode end early (infeasible: the score gets [`INFEASIBLE_PENALTY`])?
    pub fn infeasible(&self) -> bool {
        !matches!(self, Termination::Steps)
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Termination::Steps => write!(f, "ran all its steps"),
            Termination::InfeasibleState { step } => {
                write!(
                    f,
                    "left the state bounds (or became non-finite) at step {step}"
                )
            }
            Termination::Unstable { step, reason } => {
                write!(f, "the plant became unstable at step {step}: {reason}")
            }
            Termination::ControllerFailed { step, reason } => {
                write!(f, "the controller failed at step {step}: {reason}")
            }
            Termination::OverTime { step, projected_s } => write!(
                f,
                "stopped at step {step}: at its pace the episode would take {projected_s:.0} s, \
                 past its time limit"
            ),
        }
    }
}

/// Added to the task score of an episode that ends early (reference §4: "+100 if the run ends
/// infeasible"), so that no failed episode scores better than one that ran.
pub const INFEASIBLE_PENALTY: f64 = 100.0;

/// The fewest steps an episode runs before its pace may stop it ([`Episode::deadline`]).
const PACE_STEPS: usize = 5;

/// A finished episode.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Rollout {
    pub state_names: Vec<String>,
    pub control_names: Vec<String>,
    /// x_0 .. x_T, row-major.
    pub states: Vec<f64>,
    /// u_0 .. u_{T−1}.
    pub controls: Vec<f64>,
    pub score: f64,
    pub termination: Termination,
    /// Wall time of each control step, s.
    pub solve_seconds: Vec<f64>,
    /// Steps where the controller fell back to its previous plan, with the reason.
    pub fallbacks: Vec<(usize, String)>,
}

impl Rollout {
    /// The episode's score as every table shows it: the task's score, plus
    /// [`INFEASIBLE_PENALTY`] when the episode ended early.
    pub fn penalised_score(&self) -> f64 {
        self.score
            + if self.termination.infeasible() {
                INFEASIBLE_PENALTY
            } else {
                0.0
            }
    }

    pub fn steps(&self) -> usize {
        self.solve_seconds.len()
    }
    pub fn mean_solve_seconds(&self) -> f64 {
        self.solve_seconds.iter().sum::<f64>() / self.solve_seconds.len().max(1) as f64
    }
}

/// Everything a closed loop needs besides the controller and the plant.
pub struct Episode<'a, 'r> {
    pub task: &'a Task,
    /// The controller's model builds its state z from the observations so far.
    pub model: &'a dyn Model,
    /// Observation bounds; leaving them ends the episode as infeasible.
    pub state_bounds: Option<&'a [(f64, f64)]>,
    /// The reward of a reward-scored task.
    pub reward: Option<&'a mut (dyn StepReward + 'r)>,
    /// When the episode must be over (a trial's time-out): it stops early with
    /// [`Termination::OverTime`] once its pace says it cannot finish by then.
    pub deadline: Option<Instant>,
}

/// The model state z after the history x_0..x_t (`states`, t+1 rows) and u_0..u_{t−1}
/// (`controls`, t rows): what a controller is given at step t.
pub fn model_state_of_history(
    model: &dyn Model,
    states: &[f64],
    controls: &[f64],
    z: &mut [f64],
) -> Result<()> {
    let system = model.system();
    let (n, m) = (system.n(), system.m());
    let t = states.len() / n - 1;
    // One spare row: state_at looks back only.
    let mut rows = states.to_vec();
    rows.extend_from_slice(&states[t * n..]);
    let mut us = controls.to_vec();
    us.resize((t + 2) * m, 0.0);
    let traj = Trajectory::new(system, rows, us)?;
    model.state_at(&traj, t, z);
    Ok(())
}

/// Runs `task.steps` control steps from the task's initial state.
pub fn run(
    plant: &mut dyn Plant,
    controller: &mut dyn Controller,
    episode: Episode<'_, '_>,
) -> Result<Rollout> {
    let system = plant.system().clone();
    let (n, m) = (system.n(), system.m());
    let task = episode.task;
    if task.initial_state.len() != n {
        return Err(Error::invalid(
            "closed loop",
            "initial state",
            format!("{} values for {n} states", task.initial_state.len()),
        ));
    }
    if episode.model.system().n() != n || episode.model.system().m() != m {
        return Err(Error::invalid(
            "closed loop",
            "model",
            format!(
                "the controller's model has {} states and {} controls, the plant {n} and {m}",
                episode.model.system().n(),
                episode.model.system().m()
            ),
        ));
    }
    plant.reset(&task.initial_state)?;
    controller.reset();
    let mut states = task.initial_state.clone();
    let mut controls: Vec<f64> = Vec::with_capacity(task.steps * m);
    let mut z = vec![0.0; episode.model.state_dim()];
    let mut u = vec![0.0; m];
    let mut x_next = vec![0.0; n];
    let mut solve_seconds = Vec::with_capacity(task.steps);
    let mut fallbacks = Vec::new();
    let mut termination = Termination::Steps;
    let episode_started = Instant::now();
    for t in 0..task.steps {
        model_state_of_history(episode.model, &states, &controls, &mut z)?;
        let started = Instant::now();
        let step = controller.control(&z, &mut u);
        solve_seconds.push(started.elapsed().as_secs_f64());
        match step.status {
            SolveStatus::Solved => {}
            SolveStatus::Fallback(reason) => fallbacks.push((t, reason)),
            SolveStatus::Failed(reason) => {
                termination = Termination::ControllerFailed { step: t, reason };
                break;
            }
        }
        if u.iter().any(|v| !v.is_finite()) {
            termination = Termination::ControllerFailed {
                step: t,
                reason: format!("non-finite control {u:?}"),
            };
            break;
        }
        controls.extend_from_slice(&u);
        if let StepStatus::Unstable(reason) = plant.step(&u, &mut x_next) {
            controls.truncate(t * m);
            termination = Termination::Unstable { step: t, reason };
            break;
        }
        states.extend_from_slice(&x_next);
        let feasible = match episode.state_bounds {
            None => x_next.iter().all(|v| v.is_finite()),
            Some(b) => x_next
                .iter()
                .zip(b)
                .all(|(v, (lo, hi))| v.is_finite() && v >= lo && v <= hi),
        };
        if !feasible {
            termination = Termination::InfeasibleState { step: t + 1 };
            break;
        }
        if let Some(deadline) = episode.deadline {
            let elapsed = episode_started.elapsed();
            let projected = elapsed.mul_f64(task.steps as f64 / (t + 1) as f64);
            // A pace from a few steps: a warm-started solver's first solves are its slowest.
            let paced = t + 1 >= PACE_STEPS.max(task.steps / 20);
            if paced && t + 1 < task.steps && episode_started + projected > deadline {
                termination = Termination::OverTime {
                    step: t + 1,
                    projected_s: projected.as_secs_f64(),
                };
                break;
            }
        }
    }
    let score = task
        .score_rollout(&states, &controls, (n, m), system.dt, episode.reward)
        .ok_or_else(|| {
            Error::invalid(
                "closed loop",
                "task score",
                "a reward-scored task needs the benchmark's reward",
            )
        })?;
    Ok(Rollout {
        state_names: system.state_names.clone(),
        control_names: system.control_names.clone(),
        states,
        controls,
        score,
        termination,
        solve_seconds,
        fallbacks,
    })
}

/// A benchmark's true dynamics as a `Model` (state = observation), so controllers can plan
/// with them: the "known good settings" tests and the reference's true-dynamics baselines.
pub struct TrueDynamics {
    benchmark: std::sync::Arc<dyn crate::plugin::Benchmark>,
    system: System,
}

impl TrueDynamics {
    pub fn new(benchmark: std::sync::Arc<dyn crate::plugin::Benchmark>) -> Result<Self> {
        let system = benchmark.simulator()?.system().clone();
        Ok(TrueDynamics { benchmark, system })
    }
}

impl Model for TrueDynamics {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        self.system.n()
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _: &mut [f64]) {
        let (n, m) = (self.system.n(), self.system.m());
        let sim = self
            .benchmark
            .simulator()
            .expect("the simulator was built in TrueDynamics::new");
        let mut session = sim.session().expect("a simulator session");
        for ((x, u), y) in states
            .chunks(n)
            .zip(controls.chunks(m))
            .zip(out.chunks_mut(n))
        {
            if let StepStatus::Unstable(_) = session.step(x, u, y) {
                y.fill(f64::NAN);
            }
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!({"true_dynamics": self.benchmark.name()})
    }
}
