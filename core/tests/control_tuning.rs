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
    control_space, control_space_with, evaluate_control, sanitise_names, split_config,
    tune_control, ControlJob, ControlTrialRecord, ControlTuningSpec, GoalRange, Init, Mode,
    ModelPart, SurrogateRef, SurrogateSet, Transformers, GAUSS_REG, GAUSS_REG_WEIGHT,
    INFEASIBLE_PENALTY, STATE_BOUNDS,
};
use mpcfolio_core::tune::worker::{DataRef, InProcess, Outcome};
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
        init: Init::Sobol,
        seed: 3,
        transformers: Default::default(),
        warm_start: Vec::new(),
        model_portfolio: Vec::new(),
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

#[test]
fn joint_space_structure_defaults_and_forbidden_pairs() {
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> =
        vec![Arc::new(Pd("PD")), Arc::new(LinGain), Arc::new(NanOpt)];
    let system = di_system();
    let space = control_space(ModelPart::Tuned(&classes), &system, &optimizers).unwrap();
    let mut names: Vec<&str> = space.names().collect();
    names.sort();
    assert_eq!(
        names,
        [
            "Lin:ridge",
            "LinGain:k",
            "PD:kd",
            "PD:kp",
            "Scaled:fail",
            "Scaled:gain",
            "model",
            "optimizer",
            "u_R",
            "v_F",
            "v_Q",
            "x_F",
            "x_Q"
        ]
    );
    assert_eq!(choices(&space, "model"), ["Lin", "Scaled"]);
    assert_eq!(choices(&space, "optimizer"), ["PD", "LinGain", "NaN"]);
    // Cost weights: log [1e-3, 1e4], default 1.
    for w in ["x_Q", "x_F", "v_Q", "v_F", "u_R"] {
        let hp = space.get(w).unwrap();
        assert!(
            matches!(hp.domain(), Domain::Float { lower, upper, log: true } if *lower == 1e-3 && *upper == 1e4),
            "{w}: {hp:?}"
        );
        assert_eq!(hp.default_value(), Value::Float(1.0));
    }
    // Defaults: the first class and (no iLQR here) the first optimizer.
    let default = space.default_configuration();
    assert_eq!(default["model"].as_str(), Some("Lin"));
    assert_eq!(default["optimizer"].as_str(), Some("PD"));
    // Sub-spaces are conditioned on their choice.
    assert!(space.is_active(&default, "PD:kp"));
    assert!(!space.is_active(&default, "LinGain:k"));
    assert!(!space.is_active(&default, "Scaled:gain"));
    // The one incompatible pair is forbidden, and never sampled; the compatible ones are.
    assert_eq!(space.forbiddens().len(), 1);
    let bad = default
        .clone()
        .with("model", "Scaled")
        .with("Scaled:gain", 1.0)
        .with("Scaled:fail", "no")
        .with("optimizer", "LinGain")
        .with("LinGain:k", 1.0);
    let mut bad = bad;
    bad.remove("Lin:ridge");
    bad.remove("PD:kp");
    bad.remove("PD:kd");
    let err = space.validate(&bad).unwrap_err().to_string();
    assert!(err.contains("forbidden"), "{err}");
    let mut rng = mpcfolio_core::rng::seeded(1);
    let mut seen = std::collections::BTreeSet::new();
    for c in space.sample_n(&mut rng, 2000) {
        let pair = (
            c["model"].as_str().unwrap().to_string(),
            c["optimizer"].as_str().unwrap().to_string(),
        );
        assert_ne!(pair, ("Scaled".to_string(), "LinGain".to_string()));
        seen.insert(pair);
    }
    assert_eq!(seen.len(), 5, "every allowed pair is sampled: {seen:?}");

    // split_config takes a configuration apart.
    let choice = split_config(&default, &system).unwrap();
    assert_eq!(choice.model.as_ref().unwrap().0, "Lin");
    assert_eq!(choice.optimizer, "PD");
    assert_eq!(
        (choice.q, choice.f, choice.r),
        (vec![1.0; 2], vec![1.0; 2], vec![1.0])
    );
    assert_eq!(choice.optimizer_config.len(), 2);

    // iLQR is the default optimizer when registered.
    let with_ilqr: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD")), Arc::new(Pd("iLQR"))];
    let s = control_space(ModelPart::Tuned(&classes), &system, &with_ilqr).unwrap();
    assert_eq!(
        s.default_configuration()["optimizer"].as_str(),
        Some("iLQR")
    );
    assert!(s.get("iLQR:horizon").is_none() && s.get("iLQR:kp").is_some());

    // A fixed model (two-stage): no model part; optimizers it cannot serve are left out.
    let fixed = control_space(ModelPart::Fixed(&Scaled), &system, &optimizers).unwrap();
    assert!(fixed.get("model").is_none() && fixed.get("Lin:ridge").is_none());
    assert_eq!(choices(&fixed, "optimizer"), ["PD", "NaN"]);
    let fixed = control_space(ModelPart::Fixed(&Lin), &system, &optimizers).unwrap();
    assert_eq!(choices(&fixed, "optimizer"), ["PD", "LinGain", "NaN"]);
    assert!(fixed.forbiddens().is_empty());

    // No usable optimizer is an error naming it; a first class the default optimizer cannot
    // serve moves the model's default.
    let only_linear: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(LinGain)];
    let nonlinear: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Scaled)];
    let err = control_space(ModelPart::Tuned(&nonlinear), &system, &only_linear)
        .unwrap_err()
        .to_string();
    assert!(err.contains("LinGain") && err.contains("linear"), "{err}");
    let reversed: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Scaled), Arc::new(Lin)];
    let s = control_space(ModelPart::Tuned(&reversed), &system, &only_linear).unwrap();
    assert_eq!(s.default_configuration()["model"].as_str(), Some("Lin"));

    // Dimension names that the space's conventions forbid are sanitised, deterministically.
    let odd = System::new(&["pos x", "vel:x", "θ"], &["force|N"], DT).unwrap();
    let s = control_space(ModelPart::Fixed(&Lin), &odd, &optimizers).unwrap();
    for n in ["pos_x_Q", "vel_x_F", "θ_Q", "force_N_R"] {
        assert!(
            s.get(n).is_some(),
            "{n} missing: {:?}",
            s.names().collect::<Vec<_>>()
        );
    }
    assert_eq!(
        sanitise_names(&["a b".into(), "a_b".into()]),
        ["a_b", "a_b_1"]
    );
    let c = s
        .default_configuration()
        .with("vel_x_Q", 7.0)
        .with("force_N_R", 0.5);
    let choice = split_config(&c, &odd).unwrap();
    assert_eq!((choice.q[1], choice.r[0]), (7.0, 0.5));
}

#[test]
fn a_run_writes_its_directory_and_a_controller_that_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let summary = run(&dir, false, &spec(6), &registry, &data, &data_path).unwrap();
    for f in [
        "run.json",
        "space.json",
        "surrogate-data.npz",
        "sysid-data.npz",
        "surrogate/run.json",
        "surrogate/model.json",
        "surrogates/bootstrap-1.json",
        "surrogates/bootstrap-2.json",
        "surrogates.json",
        "proposals.jsonl",
        "trials.jsonl",
        "incumbent.json",
        "controller.json",
        "controller-model.json",
        "report.md",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // The split: disjoint halves covering the data.
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    let half = |k: &str| -> Vec<u64> {
        manifest["split"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect()
    };
    let (s, i) = (half("surrogate"), half("sysid"));
    assert_eq!((s.len(), i.len()), (4, 4));
    let mut all: Vec<u64> = s.iter().chain(&i).copied().collect();
    all.sort();
    assert_eq!(all, (0..8).collect::<Vec<_>>());
    let set: SurrogateSet =
        serde_json::from_str(&std::fs::read_to_string(dir.join("surrogates.json")).unwrap())
            .unwrap();
    let names: Vec<&str> = set.surrogates.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["tuned", "bootstrap-1", "bootstrap-2"]);
    assert!(set.surrogates[1..]
        .iter()
        .all(|s| s.trajectories.len() == 4));
    assert_eq!(
        std::fs::read_to_string(dir.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );

    let records = trials(&dir);
    assert_eq!(records.len(), 6);
    assert_eq!(summary.trials.len(), 6);
    for r in &records {
        assert_eq!(r.status, Status::Success, "{r:?}");
        assert_eq!(r.surrogate_scores.len(), 3);
        let plants: Vec<&str> = r.surrogates.iter().map(|e| e.plant.as_str()).collect();
        assert_eq!(
            plants,
            [
                "surrogate:tuned",
                "surrogate:bootstrap-1",
                "surrogate:bootstrap-2"
            ]
        );
        let mut sorted = r.surrogate_scores.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(r.score, Some(sorted[1]), "the median of three");
        assert!(r.true_score.is_some() && r.true_dynamics.is_some());
        assert!(r.mean_solve_s.unwrap() >= 0.0 && r.wall_s > 0.0);
        assert!(!(r.model == "Scaled" && r.optimizer == "LinGain"));
        assert_eq!(r.config["model"].as_str(), Some(r.model.as_str()));
    }
    let best = records
        .iter()
        .filter_map(|r| r.score)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(summary.incumbent.score, best);

    // The controller file builds and, on the true dynamics, scores what its trial logged.
    let path = dir.join("controller.json");
    let file = ControllerFile::read(&path).unwrap();
    assert_eq!(file.optimizer.name, summary.incumbent.optimizer);
    let bench = registry.benchmark("di").unwrap();
    let mut built = file.build(&registry, bench.clone(), &path).unwrap();
    let sim = bench.simulator().unwrap();
    let mut plant = SimulatorPlant::new(di_system(), sim.session().unwrap());
    let task = bench.task();
    let rollout = closed_loop::run(
        &mut plant,
        built.controller.as_mut(),
        Episode {
            task: &task,
            model: built.model.as_ref(),
            state_bounds: None,
            reward: None,
        },
    )
    .unwrap();
    let penalty = if rollout.termination.infeasible() {
        INFEASIBLE_PENALTY
    } else {
        0.0
    };
    assert_eq!(Some(rollout.score + penalty), summary.incumbent.true_score);
}

#[test]
fn a_model_portfolio_starts_the_surrogate_and_the_controller_design() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    // 12 trials: a Sobol design of 3 points (SMAC's rule: a quarter of the budget).
    let mut spec = spec(12);
    let scaled = serde_json::json!({"model": "Scaled", "Scaled:gain": 0.75, "Scaled:fail": "no"});
    let lin = serde_json::json!({"model": "Lin", "Lin:ridge": 0.5});
    // Scaled is not a surrogate class: the surrogate's design keeps only the Lin member.
    spec.model_portfolio = vec![scaled.clone(), lin.clone()];
    run(&dir, false, &spec, &registry, &data, &data_path).unwrap();
    let surrogate: Vec<serde_json::Value> =
        std::fs::read_to_string(dir.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
    let first = surrogate.iter().find(|t| t["id"] == 0).unwrap();
    assert_eq!(first["config"], lin);
    // The controller's first design points take their models from the members, in order,
    // and their costs and optimizers from the Sobol design.
    let records = trials(&dir);
    let by_id = |id: u64| records.iter().find(|t| t.id == id).unwrap();
    for (id, member) in [(0, &scaled), (1, &lin)] {
        let config = by_id(id).config.to_json();
        for (name, value) in member.as_object().unwrap() {
            assert_eq!(&config[name], value, "trial {id}: {name}");
        }
    }
    assert_ne!(
        by_id(0).config.to_json()["x_Q"],
        by_id(1).config.to_json()["x_Q"],
        "the cost weights come from the Sobol points"
    );
}

#[test]
fn a_portfolio_model_forbidden_with_every_optimizer_leaves_its_design_point_as_it_was() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let mut spec = spec(12);
    // Scaled is forbidden with LinGain, the only optimizer here.
    spec.optimizers = vec!["LinGain".into()];
    let scaled = serde_json::json!({"model": "Scaled", "Scaled:gain": 0.75, "Scaled:fail": "no"});
    let lin = serde_json::json!({"model": "Lin", "Lin:ridge": 0.5});
    spec.model_portfolio = vec![scaled, lin.clone()];
    run(&dir, false, &spec, &registry, &data, &data_path).unwrap();
    let records = trials(&dir);
    let by_id = |id: u64| {
        records
            .iter()
            .find(|t| t.id == id)
            .unwrap()
            .config
            .to_json()
    };
    assert_ne!(
        by_id(0)["model"],
        "Scaled",
        "the forbidden member is not forced in"
    );
    assert_eq!(by_id(1)["model"], "Lin");
    assert_eq!(by_id(1)["Lin:ridge"], lin["Lin:ridge"]);
}

#[test]
fn resume_after_a_kill_continues_like_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let whole = tmp.path().join("whole");
    run(&whole, false, &spec(7), &registry, &data, &data_path).unwrap();

    let cut = tmp.path().join("cut");
    run(&cut, false, &spec(4), &registry, &data, &data_path).unwrap();
    // The kill: the fourth trial's result was lost (its proposal stays) and a line was torn.
    let log = cut.join("trials.jsonl");
    let text = std::fs::read_to_string(&log).unwrap();
    let kept: Vec<&str> = text.lines().take(3).collect();
    std::fs::write(&log, format!("{}\n{{\"id\": 3, \"conf", kept.join("\n"))).unwrap();
    let bootstrap = cut.join("surrogates/bootstrap-1.json");
    let before = std::fs::metadata(&bootstrap).unwrap().modified().unwrap();

    let err = run(&cut, false, &spec(7), &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    // Core names its field; the host shows it as --resume.
    assert!(err.contains("resume"), "{err}");
    let mut other = spec(7);
    other.bootstraps = 1;
    let err = run(&cut, true, &other, &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("bootstraps"), "{err}");

    let resumed = run(&cut, true, &spec(7), &registry, &data, &data_path).unwrap();
    assert_eq!(resumed.resumed, 3);
    let (a, b) = (trials(&whole), trials(&cut));
    assert_eq!(b.len(), 7);
    let ids: std::collections::BTreeSet<u64> = b.iter().map(|t| t.id).collect();
    assert_eq!(ids.len(), 7, "no trial repeated");
    let key = |t: &ControlTrialRecord| {
        (
            t.id,
            t.config.clone(),
            t.status,
            t.score,
            t.surrogate_scores.clone(),
            t.true_score,
        )
    };
    let mut a: Vec<_> = a.iter().map(key).collect();
    let mut b: Vec<_> = b.iter().map(key).collect();
    a.sort_by_key(|k| k.0);
    b.sort_by_key(|k| k.0);
    assert_eq!(a, b, "the resumed run is the uninterrupted one");
    // The surrogates were reused, not refitted or retuned.
    assert_eq!(
        std::fs::metadata(&bootstrap).unwrap().modified().unwrap(),
        before
    );
    assert_eq!(
        std::fs::read_to_string(cut.join("surrogate/trials.jsonl"))
            .unwrap()
            .lines()
            .count(),
        2
    );
}

#[test]
fn two_stage_tunes_the_model_first_and_fixes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("run");
    let mut s = spec(3);
    s.mode = Mode::TwoStage;
    s.bootstraps = 0;
    let summary = run(&dir, false, &s, &registry, &data, &data_path).unwrap();
    let fixed =
        mpcfolio_core::tune::model_file::ModelFile::read(&dir.join("sysid-model/model.json"))
            .unwrap();
    let records = trials(&dir);
    assert_eq!(records.len(), 3);
    for r in &records {
        assert!(!r.config.contains("model"), "{:?}", r.config);
        assert_eq!(r.model, fixed.class);
        assert_eq!(r.surrogate_scores.len(), 1);
    }
    assert_eq!(
        std::fs::read(dir.join("controller-model.json")).unwrap(),
        std::fs::read(dir.join("sysid-model/model.json")).unwrap()
    );
    assert_eq!(summary.incumbent.model, fixed.class);
    let path = dir.join("controller.json");
    ControllerFile::read(&path)
        .unwrap()
        .build(&registry, registry.benchmark("di").unwrap(), &path)
        .unwrap();
}

#[test]
fn failing_controllers_and_fits_are_failed_trials_with_reasons() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let dir = tmp.path().join("nan");
    let mut s = spec(2);
    s.optimizers = vec!["NaN".into()];
    let err = run(&dir, false, &s, &registry, &data, &data_path)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("none of the 2 trials succeeded"), "{err}");
    let records = trials(&dir);
    assert_eq!(records.len(), 2);
    for r in &records {
        assert_eq!(r.status, Status::Crashed, "{r:?}");
        assert!(r.score.is_none());
        assert!(
            r.message.contains("controller failed on surrogate:tuned")
                && r.message.contains("non-finite control"),
            "{}",
            r.message
        );
        // What was measured is kept: the episodes ended at step 0.
        assert_eq!(r.surrogates.len(), 3);
        assert!(r.surrogates.iter().all(|e| e.infeasible && e.steps == 1));
    }

    // A model that cannot be fitted is a failed trial naming the class and the reason.
    let system = di_system();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD"))];
    let space = control_space(ModelPart::Tuned(&classes), &system, &optimizers).unwrap();
    let mut config = space
        .default_configuration()
        .with("model", "Scaled")
        .with("Scaled:gain", 1.0)
        .with("Scaled:fail", "yes");
    config.remove("Lin:ridge");
    space.validate(&config).unwrap();
    let surrogate = dir.join("surrogate/model.json");
    let job = ControlJob {
        id: 0,
        benchmark: "di".into(),
        config: config.clone(),
        sysid: DataRef {
            path: data_path.clone(),
            hash: data.content_hash(),
        },
        fixed_model: None,
        surrogates: vec![SurrogateRef {
            name: "tuned".into(),
            path: surrogate.clone(),
        }],
        true_dynamics: true,
        seed: 0,
        transformers: Default::default(),
    };
    let (outcome, measured) = evaluate_control(&registry, &job, &data);
    match outcome {
        Outcome::Failed { status, message } => {
            assert_eq!(status, Status::Crashed);
            assert!(
                message.contains("fitting Scaled on the SysID half failed")
                    && message.contains("asked to fail"),
                "{message}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(measured.unwrap().model, "Scaled");
    // The same configuration without the failure scores.
    let job = ControlJob {
        config: config.with("Scaled:fail", "no"),
        ..job
    };
    let (outcome, measured) = evaluate_control(&registry, &job, &data);
    assert!(matches!(outcome, Outcome::Scored { .. }), "{outcome:?}");
    let m = measured.unwrap();
    assert_eq!(m.surrogates.len(), 1);
    assert_eq!(m.true_dynamics.unwrap().plant, "true-dynamics");
}

#[test]
fn bad_inputs_are_refused_before_any_trial() {
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(8);
    let data_path = write_data(tmp.path(), &data);
    let err = |s: &ControlTuningSpec, d: &Dataset, name: &str| {
        let dir = tmp.path().join(name);
        let e = run(&dir, false, s, &registry, d, &data_path)
            .err()
            .unwrap()
            .to_string();
        assert!(!dir.join("trials.jsonl").exists(), "{name}: {e}");
        e
    };
    // Data of another system: the message names both.
    let other_system = System::new(&["p", "q"], &["u"], DT).unwrap();
    let other = Dataset::new(
        other_system.clone(),
        data.trajectories()
            .iter()
            .map(|t| {
                Trajectory::new(
                    &other_system,
                    (0..t.len()).flat_map(|i| t.state(i).to_vec()).collect(),
                    (0..t.len()).flat_map(|i| t.control(i).to_vec()).collect(),
                )
                .unwrap()
            })
            .collect(),
        Provenance::default(),
    )
    .unwrap();
    let e = err(&spec(2), &other, "system");
    assert!(
        e.contains("\"p\"") && e.contains("\"x\"") && e.contains("di"),
        "{e}"
    );
    let e = err(&spec(0), &data, "iters");
    // Core names the spec's fields (the host maps them to --iters, --surrogate-iters).
    assert!(e.contains("iterations"), "{e}");
    let mut s = spec(2);
    s.surrogate_iterations = 0;
    assert!(err(&s, &data, "siters").contains("surrogate_iterations"));
    let mut s = spec(2);
    s.benchmark = "nope".into();
    assert!(err(&s, &data, "bench").contains("unknown benchmark"));
    let mut s = spec(2);
    s.optimizers = vec!["Quantum".into()];
    assert!(err(&s, &data, "opt").contains("unknown optimizer"));
    let mut s = spec(2);
    s.optimizers = vec!["LinGain".into()];
    s.classes = vec!["Scaled".into()];
    assert!(err(&s, &data, "pair").contains("needs a linear model"));
    let e = err(&spec(2), &dataset(4), "few");
    assert!(e.contains("at least 6 trajectories"), "{e}");
}

fn all_transformers() -> Transformers {
    Transformers {
        gauss_reg: true,
        tunable_goal: vec![GoalRange {
            state: "x".into(),
            lower: -0.5,
            upper: 0.5,
        }],
        state_bounds: vec![StateBound {
            state: "x".into(),
            lower: -10.0,
            upper: 10.0,
        }],
        round: true,
    }
}

#[test]
fn transformers_extend_the_space_and_reach_the_controller_file() {
    let system = di_system();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Lin), Arc::new(Scaled)];
    let optimizers: Vec<Arc<dyn OptimizerClass>> = vec![Arc::new(Pd("PD"))];
    let t = all_transformers();
    let space = control_space_with(
        ModelPart::Tuned(&classes),
        &system,
        &optimizers,
        &t,
        &[0.2, 0.0],
    )
    .unwrap();
    for name in [GAUSS_REG, GAUSS_REG_WEIGHT, "x_goal", STATE_BOUNDS] {
        assert!(space.get(name).is_some(), "{name} missing");
    }
    assert!(space.get("v_goal").is_none());
    let default = space.default_configuration();
    assert_eq!(default["x_goal"].as_f64(), Some(0.2));
    assert!(
        !default.contains(GAUSS_REG_WEIGHT),
        "inactive while gauss_reg is false"
    );
    // PD does not enforce state bounds: keeping them in its problem is forbidden.
    let keep = default.clone().with(STATE_BOUNDS, "keep");
    assert!(space.validate(&keep).is_err());
    let on = default
        .clone()
        .with(GAUSS_REG, "true")
        .with(GAUSS_REG_WEIGHT, 3.0)
        .with("x_goal", -0.25);
    space.validate(&on).unwrap();
    let choice = split_config(&on, &system).unwrap();
    assert_eq!(choice.gauss_reg, Some(3.0));
    assert_eq!(choice.goal, [(0, -0.25)]);
    assert_eq!(choice.goal(&[0.2, 0.0]), [-0.25, 0.0]);
    assert!(!choice.bounds_in_ocp);
    // A goal range or a bound on a state that does not exist is named.
    let mut bad = all_transformers();
    bad.tunable_goal[0].state = "y".into();
    let err = control_space_with(
        ModelPart::Tuned(&classes),
        &system,
        &optimizers,
        &bad,
        &[0.0; 2],
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("tunable_goal y") && err.contains("x, v"),
        "{err}"
    );

    // A whole run: every trial leaves the bounds out of PD's problem; the controller file
    // holds the fitted GaussReg term, the bounds and the rounding, and builds.
    let tmp = tempfile::tempdir().unwrap();
    let registry = registry();
    let data = dataset(12);
    let data_path = write_data(tmp.path(), &data);
    let mut s = spec(6);
    s.optimizers = vec!["PD".into()];
    s.bootstraps = 0;
    s.transformers = all_transformers();
    let dir = tmp.path().join("run");
    run(&dir, false, &s, &registry, &data, &data_path).unwrap();
    let records = trials(&dir);
    assert_eq!(records.len(), 6);
    assert!(records
        .iter()
        .all(|r| r.config.get(STATE_BOUNDS).and_then(|v| v.as_str()) == Some("delete")));
    // A trial with the GaussReg term on fits it on the SysID data and scores.
    let job = ControlJob {
        id: 99,
        benchmark: "di".into(),
        config: on.clone(),
        sysid: DataRef {
            path: data_path.clone(),
            hash: data.content_hash(),
        },
        fixed_model: None,
        surrogates: vec![SurrogateRef {
            name: "tuned".into(),
            path: dir.join("surrogate/model.json"),
        }],
        true_dynamics: true,
        seed: 0,
        transformers: all_transformers(),
    };
    let (outcome, _) = evaluate_control(&registry, &job, &data);
    assert!(matches!(outcome, Outcome::Scored { .. }), "{outcome:?}");
    let path = dir.join("controller.json");
    let file = ControllerFile::read(&path).unwrap();
    assert!(file.round && !file.bounds_in_ocp);
    assert_eq!(file.state_bounds, all_transformers().state_bounds);
    let incumbent = records
        .iter()
        .filter(|r| r.score.is_some())
        .min_by(|a, b| a.score.partial_cmp(&b.score).unwrap())
        .unwrap();
    let gauss_on = incumbent.config.get(GAUSS_REG).and_then(|v| v.as_str()) == Some("true");
    assert_eq!(file.cost.gauss_reg.is_some(), gauss_on);
    let bench = registry.benchmark("di").unwrap();
    let mut built = file.build(&registry, bench, &path).unwrap();
    assert_eq!(
        built.state_bounds,
        Some(vec![(-10.0, 10.0), (f64::NEG_INFINITY, f64::INFINITY)])
    );
    let mut u = [0.5];
    built.controller.control(&[1.3, -0.2], &mut u);
    assert_eq!(u[0], u[0].round(), "rounded: {u:?}");
}
