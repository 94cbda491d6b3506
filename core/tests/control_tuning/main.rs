//! The control tuner end to end, in process, with a small test world: a double-integrator
//! benchmark, a linear and a "nonlinear" model class, and three optimizers (a PD law, a gain
//! that needs a linear model, and one that answers NaN). Covers the joint space (structure,
//! defaults, forbidden pairs, name sanitising), a run and its controller file, resume after a
//! kill, two-stage mode, failed trials and bad inputs.

use mpcfolio_core::bo::optimizer::Status;
use mpcfolio_core::control::closed_loop::{self, Episode, SimulatorPlant};
use mpcfolio_core::control::controller_file::{ControllerFile, StateBound};
use mpcfolio_core::control::{Ocp, Task, TaskScore};
use mpcfolio_core::data::{write_npz, Dataset, Provenance, System, Trajectory};
use mpcfolio_core::plugin::{
    Benchmark, ControlStep, Controller, LinearForm, Model, ModelCapabilities, ModelClass,
    OptimizerClass, OptimizerNeeds, Registry, SimSession, Simulator, SolveStatus, Source,
    StepStatus,
};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::space::{ConfigSpace, Domain, Hyperparameter, ValidConfig, Value};
use mpcfolio_core::tune::control_tuner::{
    control_space, control_space_with, evaluate_control, progress_cost, sanitise_names,
    split_config, tune_control, ControlJob, ControlTrialRecord, ControlTuningSpec, GoalRange, Init,
    Mode, ModelPart, SurrogateRef, SurrogateSet, Transformers, GAUSS_REG, GAUSS_REG_WEIGHT,
    INFEASIBLE_PENALTY, STATE_BOUNDS,
};
use mpcfolio_core::tune::dispatch::InProcess;
use mpcfolio_core::tune::worker::{DataRef, Outcome};
use mpcfolio_core::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

const DT: f64 = 0.1;

// ----- The benchmark: x⁺ = x + dt·v, v⁺ = v + dt·u, |u| ≤ 1. -----

fn di_system() -> System {
    System::new(&["x", "v"], &["u"], DT).unwrap()
}

struct DiSim {
    system: System,
    bounds: Vec<(f64, f64)>,
}

struct DiSession;

impl SimSession for DiSession {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        x_next[0] = x[0] + DT * x[1];
        x_next[1] = x[1] + DT * u[0];
        StepStatus::Ok
    }
}

impl Simulator for DiSim {
    fn name(&self) -> &str {
        "di"
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        Ok(Box::new(DiSession))
    }
}

struct Di {
    sim: DiSim,
}

impl Benchmark for Di {
    fn name(&self) -> &str {
        "di"
    }
    fn description(&self) -> &str {
        "test double integrator"
    }
    fn simulator(&self) -> Result<&dyn Simulator> {
        Ok(&self.sim)
    }
    fn task(&self) -> Task {
        Task {
            initial_state: vec![1.0, 0.0],
            steps: 40,
            score: TaskScore::ThresholdSeconds {
                dims: vec![0, 1],
                goal: vec![0.0, 0.0],
                threshold: 0.1,
            },
        }
    }
    fn sample_data_initial_state(&self, _rng: &mut Rng, x0: &mut [f64]) {
        x0.fill(0.0);
    }
}

// ----- Model classes. -----

/// Least squares x⁺ = A·x + B·u (linear).
struct Lin;

struct LinModel {
    system: System,
    /// Per output: [a0, a1, b].
    rows: [[f64; 3]; 2],
}

impl Model for LinModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        for ((x, u), y) in states.chunks(2).zip(controls).zip(out.chunks_mut(2)) {
            for (i, r) in self.rows.iter().enumerate() {
                y[i] = r[0] * x[0] + r[1] * x[1] + r[2] * u;
            }
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!(self.rows)
    }
    fn linear_form(&self) -> Option<LinearForm> {
        let r = &self.rows;
        Some(LinearForm {
            a: vec![r[0][0], r[0][1], r[1][0], r[1][1]],
            b: vec![r[0][2], r[1][2]],
            c: vec![0.0, 0.0],
        })
    }
}

fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> [f64; 3] {
    for c in 0..3 {
        let p = (c..3)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..3 {
            let f = a[r][c] / a[c][c];
            let pivot = a[c];
            for (x, p) in a[r].iter_mut().zip(pivot).skip(c) {
                *x -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 3];
    for r in (0..3).rev() {
        let s: f64 = (r + 1..3).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

impl ModelClass for Lin {
    fn name(&self) -> &str {
        "Lin"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test least squares"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(
                Hyperparameter::float("ridge", 1e-8, 1.0)
                    .log()
                    .default(1e-6),
            )
            .build()
            .unwrap()
    }
    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities {
            linear: true,
            ..Default::default()
        }
    }
    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        let ridge = config["ridge"].as_f64().unwrap();
        let mut g = [[0.0; 3]; 3];
        let mut h = [[0.0; 3]; 2];
        for t in train.trajectories() {
            for i in 0..t.len() - 1 {
                let z = [t.state(i)[0], t.state(i)[1], t.control(i)[0]];
                let y = t.state(i + 1);
                for a in 0..3 {
                    for b in 0..3 {
                        g[a][b] += z[a] * z[b];
                    }
                    for (o, yo) in y.iter().enumerate() {
                        h[o][a] += z[a] * yo;
                    }
                }
            }
        }
        for (i, row) in g.iter_mut().enumerate() {
            row[i] += ridge;
        }
        Ok(Box::new(LinModel {
            system: train.system().clone(),
            rows: [solve3(g, h[0]), solve3(g, h[1])],
        }))
    }
    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        p: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let rows: [[f64; 3]; 2] = serde_json::from_value(p.clone()).unwrap();
        Ok(Box::new(LinModel {
            system: system.clone(),
            rows,
        }))
    }
}

/// The known structure with a tuned control gain; declared nonlinear (no linear form), and
/// asked to fail with `fail = yes`.
struct Scaled;

struct ScaledModel {
    system: System,
    gain: f64,
}

impl Model for ScaledModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        2
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out.copy_from_slice(traj.state(t));
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        for ((x, u), y) in states.chunks(2).zip(controls).zip(out.chunks_mut(2)) {
            y[0] = x[0] + DT * x[1];
            y[1] = x[1] + DT * self.gain * u;
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!([self.gain])
    }
}

impl ModelClass for Scaled {
    fn name(&self) -> &str {
        "Scaled"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test structured model"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(Hyperparameter::float("gain", 0.5, 1.5).default(1.0))
            .add(Hyperparameter::categorical("fail", ["no", "yes"]))
            .build()
            .unwrap()
    }
    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities::default()
    }
    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        if config["fail"].as_str() == Some("yes") {
            return Err(Error::invalid("Scaled", "fail", "asked to fail"));
        }
        Ok(Box::new(ScaledModel {
            system: train.system().clone(),
            gain: config["gain"].as_f64().unwrap(),
        }))
    }
    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        p: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        Ok(Box::new(ScaledModel {
            system: system.clone(),
            gain: p[0].as_f64().unwrap(),
        }))
    }
}

// ----- Optimizers. -----

/// u = −(kp·x + kd·v), clamped; under any name (to test the iLQR default).
struct Pd(&'static str);

struct PdController {
    kp: f64,
    kd: f64,
    ocp: Ocp,
}

impl Controller for PdController {
    fn reset(&mut self) {}
    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        // The cost's weights matter: a larger R softens the law.
        let r = self.ocp.cost.stage(&[0.0, 0.0], &[1.0]).max(1e-3);
        u[0] = -(self.kp * z[0] + self.kd * z[1]) / r.sqrt();
        self.ocp.clamp_control(u);
        ControlStep {
            status: SolveStatus::Solved,
            iterations: 1,
        }
    }
}

impl OptimizerClass for Pd {
    fn name(&self) -> &str {
        self.0
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test PD law"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(Hyperparameter::float("kp", 0.1, 10.0).log().default(1.0))
            .add(Hyperparameter::float("kd", 0.1, 10.0).log().default(1.0))
            .build()
            .unwrap()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds::default()
    }
    fn build(
        &self,
        config: &ValidConfig,
        _model: Arc<dyn Model>,
        ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        Ok(Box::new(PdController {
            kp: config["kp"].as_f64().unwrap(),
            kd: config["kd"].as_f64().unwrap(),
            ocp,
        }))
    }
}

/// u = −k·(x + v) from a linear model only.
struct LinGain;

impl OptimizerClass for LinGain {
    fn name(&self) -> &str {
        "LinGain"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test optimizer that needs a linear model"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(Hyperparameter::float("k", 0.1, 10.0).log().default(1.0))
            .build()
            .unwrap()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds {
            linear_model: true,
            ..Default::default()
        }
    }
    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        model
            .linear_form()
            .ok_or_else(|| Error::invalid("LinGain", "model", "not linear"))?;
        let k = config["k"].as_f64().unwrap();
        Ok(Box::new(PdController { kp: k, kd: k, ocp }))
    }
}

/// Answers NaN: the controller "diverges".
struct NanOpt;

struct NanController;

impl Controller for NanController {
    fn reset(&mut self) {}
    fn control(&mut self, _z: &[f64], u: &mut [f64]) -> ControlStep {
        u.fill(f64::NAN);
        ControlStep {
            status: SolveStatus::Solved,
            iterations: 1,
        }
    }
}

impl OptimizerClass for NanOpt {
    fn name(&self) -> &str {
        "NaN"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test optimizer that diverges"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder().build().unwrap()
    }
    fn needs(&self) -> OptimizerNeeds {
        OptimizerNeeds::default()
    }
    fn build(
        &self,
        _config: &ValidConfig,
        _model: Arc<dyn Model>,
        _ocp: Ocp,
        _seed: u64,
    ) -> Result<Box<dyn Controller>> {
        Ok(Box::new(NanController))
    }
}

// ----- Wiring and data. -----

fn registry() -> Registry {
    let mut r = Registry::new();
    let src = || Source::BuiltIn("control_tuning test");
    r.register_benchmark(
        Arc::new(Di {
            sim: DiSim {
                system: di_system(),
                bounds: vec![(-1.0, 1.0)],
            },
        }),
        src(),
    )
    .unwrap();
    r.register_model_class(Arc::new(Lin), src()).unwrap();
    r.register_model_class(Arc::new(Scaled), src()).unwrap();
    r.register_optimizer(Arc::new(Pd("PD")), src()).unwrap();
    r.register_optimizer(Arc::new(LinGain), src()).unwrap();
    r.register_optimizer(Arc::new(NanOpt), src()).unwrap();
    r
}

fn dataset(trajectories: usize) -> Dataset {
    let system = di_system();
    let mut seed = 12345u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let trajs = (0..trajectories)
        .map(|_| {
            let steps = 30;
            let mut states = vec![uniform(), uniform()];
            let controls: Vec<f64> = (0..steps).map(|_| uniform()).collect();
            for t in 0..steps - 1 {
                let (x, v) = (states[2 * t], states[2 * t + 1]);
                states.push(x + DT * v);
                states.push(v + DT * controls[t]);
            }
            Trajectory::new(&system, states, controls).unwrap()
        })
        .collect();
    Dataset::new(system, trajs, Provenance::default()).unwrap()
}

fn spec(iterations: usize) -> ControlTuningSpec {
    ControlTuningSpec {
        benchmark: "di".into(),
        mode: Mode::EndToEnd,
        iterations,
        classes: vec!["Lin".into(), "Scaled".into()],
        optimizers: vec!["PD".into(), "LinGain".into()],
        surrogate_classes: vec!["Lin".into()],
        surrogate_iterations: 2,
        model_iterations: 2,
        bootstraps: 2,
        surrogate_quantile: 0.5,
        init: Init::Sobol,
        seed: 3,
        transformers: Default::default(),
        warm_start: Vec::new(),
        warm_start_source: String::new(),
        model_portfolio: Vec::new(),
        progress_weight: 0.0,
        surrogate_horizon: 1,
    }
}

fn write_data(dir: &Path, data: &Dataset) -> PathBuf {
    let path = dir.join("d.npz");
    write_npz(data, &path).unwrap();
    path
}

fn run(
    dir: &Path,
    resume: bool,
    spec: &ControlTuningSpec,
    registry: &Registry,
    data: &Dataset,
    data_path: &Path,
) -> Result<mpcfolio_core::tune::control_tuner::ControlSummary> {
    tune_control(
        dir,
        resume,
        spec,
        registry,
        data,
        data_path,
        &mut InProcess::new(registry),
        &mut |_| {},
    )
}

fn trials(dir: &Path) -> Vec<ControlTrialRecord> {
    std::fs::read_to_string(dir.join("trials.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn choices(space: &ConfigSpace, name: &str) -> Vec<String> {
    match space.get(name).unwrap().domain() {
        Domain::Categorical { choices, .. } => choices
            .iter()
            .map(|c| c.as_str().unwrap().to_string())
            .collect(),
        other => panic!("{name} is {other:?}"),
    }
}

// ----- Tests. -----

mod inputs;
mod runs;
mod space;
