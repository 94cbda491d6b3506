//! The model tuner end to end with a small linear model class: run directory, resume,
//! failures as data; and the worker pool's isolation with stand-in worker processes.

use mpcfolio_core::bo::optimizer::{InitialDesign, Status};
use mpcfolio_core::data::{write_npz, Dataset, Provenance, System, Trajectory};
use mpcfolio_core::plugin::{Model, ModelCapabilities, ModelClass, Registry, Source};
use mpcfolio_core::space::{ConfigSpace, Configuration, Hyperparameter, ValidConfig};
use mpcfolio_core::tune::dispatch::InProcess;
use mpcfolio_core::tune::evaluate::Protocol;
use mpcfolio_core::tune::model_tuner::{tune_models, ModelTuningSpec, TrialRecord};
use mpcfolio_core::tune::worker::{DataRef, Executor, Job, Outcome, WorkerPool};
use mpcfolio_core::{Error, Result};
use std::sync::Arc;
use std::time::Duration;

/// x⁺ = a·x + b·u with a, b fitted by ridge regression; `ridge` is tuned.
struct Ridge;

struct RidgeModel {
    system: System,
    a: f64,
    b: f64,
}

impl Model for RidgeModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        1
    }
    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        out[0] = traj.state(t)[0];
    }
    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], _work: &mut [f64]) {
        for i in 0..states.len() {
            out[i] = self.a * states[i] + self.b * controls[i];
        }
    }
    fn parameters(&self) -> serde_json::Value {
        serde_json::json!([self.a, self.b])
    }
}

impl ModelClass for Ridge {
    fn name(&self) -> &str {
        "Ridge"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "test ridge regression"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(Hyperparameter::float("ridge", 1e-6, 1e4).log())
            .add(Hyperparameter::categorical("fail", ["no", "yes"]))
            .build()
            .unwrap()
    }
    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities::default()
    }
    fn fit(&self, train: &Dataset, config: &ValidConfig, _seed: u64) -> Result<Box<dyn Model>> {
        if config["fail"].as_str() == Some("yes") {
            return Err(Error::invalid("Ridge", "fail", "asked to fail"));
        }
        let lambda = config["ridge"].as_f64().unwrap();
        let (mut sxx, mut sxu, mut suu, mut sxy, mut suy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for t in train.trajectories() {
            for i in 0..t.len() - 1 {
                let (x, u, y) = (t.state(i)[0], t.control(i)[0], t.state(i + 1)[0]);
                sxx += x * x;
                sxu += x * u;
                suu += u * u;
                sxy += x * y;
                suy += u * y;
            }
        }
        let (p, q, r) = (sxx + lambda, sxu, suu + lambda);
        let det = p * r - q * q;
        Ok(Box::new(RidgeModel {
            system: train.system().clone(),
            a: (r * sxy - q * suy) / det,
            b: (p * suy - q * sxy) / det,
        }))
    }
    fn load(
        &self,
        system: &System,
        _config: &ValidConfig,
        p: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        Ok(Box::new(RidgeModel {
            system: system.clone(),
            a: p[0].as_f64().unwrap(),
            b: p[1].as_f64().unwrap(),
        }))
    }
}

fn dataset() -> Dataset {
    let system = System::new(&["x"], &["u"], 0.1).unwrap();
    let trajs = (0..6)
        .map(|k| {
            let mut x = vec![k as f64 * 0.3 - 1.0];
            let u: Vec<f64> = (0..20)
                .map(|t| ((t * 7 + k * 3) % 11) as f64 / 5.0 - 1.0)
                .collect();
            for t in 0..19 {
                x.push(0.9 * x[t] + 0.5 * u[t]);
            }
            Trajectory::new(&system, x, u).unwrap()
        })
        .collect();
    Dataset::new(system, trajs, Provenance::default()).unwrap()
}

fn spec(iterations: usize) -> ModelTuningSpec {
    ModelTuningSpec {
        iterations,
        classes: vec!["Ridge".into()],
        protocol: Protocol::KFold { folds: 3, seed: 0 },
        horizon: 1,
        seed: 1,
        initial_design: InitialDesign::Sobol { n: 4 },
        portfolio: None,
        time_budget_s: None,
        retrain: true,
    }
}

#[test]
fn tuning_runs_records_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let data_path = tmp.path().join("d.npz");
    let data = dataset();
    write_npz(&data, &data_path).unwrap();
    let mut registry = Registry::new();
    registry
        .register_model_class(Arc::new(Ridge), Source::BuiltIn("test"))
        .unwrap();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Ridge)];
    let run = tmp.path().join("run");

    let mut seen = 0;
    let summary = tune_models(
        &run,
        false,
        &spec(8),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |p| seen = p.finished,
    )
    .unwrap();
    assert_eq!(seen, 8);
    assert_eq!(summary.trials.len(), 8);
    // Failures are recorded with their message, and successes fit the exact system well.
    let failed: Vec<&TrialRecord> = summary
        .trials
        .iter()
        .filter(|t| t.status != Status::Success)
        .collect();
    assert!(failed.iter().all(|t| t.message.contains("asked to fail")));
    assert!(
        summary.incumbent.score < 1e-3,
        "{}",
        summary.incumbent.score
    );
    for f in [
        "run.json",
        "proposals.jsonl",
        "trials.jsonl",
        "incumbent.json",
        "model.json",
        "report.md",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    let lines = std::fs::read_to_string(run.join("trials.jsonl"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(lines, 8);

    // Without --resume an existing run is refused; with it, a larger budget continues it.
    let err = tune_models(
        &run,
        false,
        &spec(8),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .err()
    .unwrap()
    .to_string();
    // Core names its field; the host shows it as --resume.
    assert!(err.contains("resume"), "{err}");
    let more = tune_models(
        &run,
        true,
        &spec(12),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((more.resumed, more.trials.len()), (8, 12));
    assert_eq!(
        &more.trials[..8],
        &summary.trials[..8],
        "resume keeps every finished trial"
    );

    // A run continued from a crash (a proposal without a result) evaluates it, once.
    let uninterrupted = tmp.path().join("straight");
    let full = tune_models(
        &uninterrupted,
        false,
        &spec(10),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .unwrap();
    let crashed = tmp.path().join("crashed");
    tune_models(
        &crashed,
        false,
        &spec(6),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .unwrap();
    // Drop the last finished trial as if the kill came between its proposal and its result.
    let trials = std::fs::read_to_string(crashed.join("trials.jsonl")).unwrap();
    let kept: Vec<&str> = trials.lines().take(5).collect();
    std::fs::write(crashed.join("trials.jsonl"), kept.join("\n") + "\n").unwrap();
    let resumed = tune_models(
        &crashed,
        true,
        &spec(10),
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(resumed.resumed, 5);
    let configs = |s: &[TrialRecord]| s.iter().map(|t| t.config.clone()).collect::<Vec<_>>();
    assert_eq!(
        configs(&resumed.trials),
        configs(&full.trials),
        "same proposals as an uninterrupted run"
    );

    // Resuming with other arguments is refused, naming the field.
    let mut other = spec(10);
    other.seed = 99;
    let err = tune_models(
        &run,
        true,
        &other,
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .err()
    .unwrap()
    .to_string();
    assert!(err.contains("seed"), "{err}");
}

fn sh(script: &'static str) -> Box<dyn Fn() -> std::process::Command + Send> {
    Box::new(move || {
        let mut c = std::process::Command::new("sh");
        c.arg("-c").arg(script);
        c
    })
}

fn job(id: u64) -> Job {
    Job::Evaluate {
        id,
        class: "Ridge".into(),
        config: Configuration::new(),
        data: DataRef {
            path: "d.npz".into(),
            hash: "h".into(),
        },
        protocol: Protocol::KFold { folds: 3, seed: 0 },
        horizon: 1,
        seed: 0,
    }
}

#[test]
fn worker_pool_turns_hangs_and_signals_into_failed_trials() {
    // Answers every job with score 1, echoing its id.
    let echo = r#"while read line; do id=$(printf '%s' "$line" | sed 's/.*"id":\([0-9]*\).*/\1/'); printf '{"id":%s,"outcome":{"outcome":"scored","score":1.0,"fold_scores":[1.0]},"wall_s":0.0,"worker":1}\n' "$id"; done"#;
    let mut pool = WorkerPool::new(2, Duration::from_secs(10), sh(echo)).unwrap();
    pool.submit(job(3)).unwrap();
    pool.submit(job(4)).unwrap();
    let mut ids = vec![pool.wait().unwrap().id, pool.wait().unwrap().id];
    ids.sort_unstable();
    assert_eq!(ids, vec![3, 4]);

    let mut hang =
        WorkerPool::new(1, Duration::from_millis(300), sh("read line; sleep 30")).unwrap();
    hang.submit(job(7)).unwrap();
    let r = hang.wait().unwrap();
    assert_eq!(r.id, 7);
    assert!(
        matches!(
            r.outcome,
            Outcome::Failed {
                status: Status::Timeout,
                ..
            }
        ),
        "{r:?}"
    );
    // The pool replaces the killed worker for the next job.
    hang.submit(job(8)).unwrap();
    assert!(matches!(
        hang.wait().unwrap().outcome,
        Outcome::Failed {
            status: Status::Timeout,
            ..
        }
    ));

    let mut killed =
        WorkerPool::new(1, Duration::from_secs(10), sh("read line; kill -9 $$")).unwrap();
    killed.submit(job(9)).unwrap();
    let r = killed.wait().unwrap();
    match r.outcome {
        Outcome::Failed {
            status: Status::Crashed,
            message,
        } => assert!(message.contains("signal 9"), "{message}"),
        other => panic!("{other:?}"),
    }
    let mut garbage = WorkerPool::new(
        1,
        Duration::from_secs(10),
        sh("read line; echo not-json; sleep 5"),
    )
    .unwrap();
    garbage.submit(job(2)).unwrap();
    match garbage.wait().unwrap().outcome {
        Outcome::Failed {
            status: Status::Crashed,
            message,
        } => assert!(message.contains("unreadable"), "{message}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_used_up_space_ends_the_run_early() {
    let tmp = tempfile::tempdir().unwrap();
    let data_path = tmp.path().join("d.npz");
    let data = dataset();
    write_npz(&data, &data_path).unwrap();
    let mut registry = Registry::new();
    registry
        .register_model_class(Arc::new(Tiny), Source::BuiltIn("test"))
        .unwrap();
    let classes: Vec<Arc<dyn ModelClass>> = vec![Arc::new(Tiny)];
    let mut s = spec(20);
    s.classes = vec!["Tiny".into()];
    s.initial_design = InitialDesign::Default;
    let summary = tune_models(
        &tmp.path().join("run"),
        false,
        &s,
        &classes,
        &data,
        &data_path,
        &mut InProcess::new(&registry),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(
        summary.trials.len(),
        3,
        "all three configurations, then stop"
    );
}

/// Ridge with only three configurations.
struct Tiny;

impl ModelClass for Tiny {
    fn name(&self) -> &str {
        "Tiny"
    }
    fn version(&self) -> &str {
        "1"
    }
    fn description(&self) -> &str {
        "three ridge strengths"
    }
    fn space(&self) -> ConfigSpace {
        ConfigSpace::builder()
            .add(Hyperparameter::int("ridge_exponent", -2, 0))
            .build()
            .unwrap()
    }
    fn capabilities(&self) -> ModelCapabilities {
        ModelCapabilities::default()
    }
    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>> {
        let ridge = 10f64.powi(config["ridge_exponent"].as_i64().unwrap() as i32);
        let c = Configuration::new().with("ridge", ridge).with("fail", "no");
        Ridge.fit(train, &Ridge.space().check(&c)?, seed)
    }
    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        p: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        Ridge.load(system, config, p)
    }
}
