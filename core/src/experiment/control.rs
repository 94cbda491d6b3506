//! The control parts of an experiment: control methods (`tune control` in a cell, its
//! incumbent scored on the true dynamics) and the control tables (a cell's tuned model driving
//! a fixed controller).

use super::run::{failed_cell, CellResult, CellStatus, ControlResult, DatasetInfo, Event};
use super::spec::{CellKey, ControlTable, ExperimentSpec, Method, MethodKind};
use crate::bo::optimizer::Status;
use crate::control::controller_file::{ControllerFile, ModelSource};
use crate::data::read_npz;
use crate::plugin::Registry;
use crate::portfolio::warm_start::{portfolio_members, PortfolioSource};
use crate::tune::bo_run::LoggedTrial;
use crate::tune::control_tuner::{
    check_system, read_warm_start, select_optimizers, tune_control, ControlTrialRecord,
    ControlTuningSpec, Event as ControlEvent, Init, Mode, Transformers, DEFAULT_PROGRESS_WEIGHT,
    DEFAULT_SURROGATE_ITERATIONS, REFERENCE_SURROGATE_QUANTILE,
};
use crate::tune::model_tuner::select_classes;
use crate::tune::worker::Executor;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// A control method's `tune control` spec for one cell (`tune control`'s defaults where the
/// method is silent).
pub(super) fn control_spec(
    method: &Method,
    registry: &Registry,
    iterations: usize,
    seed: u64,
    model_portfolio: Vec<serde_json::Value>,
) -> Result<ControlTuningSpec> {
    let names = |v: &[String]| -> Vec<String> {
        if v.is_empty() {
            vec!["auto".into()]
        } else {
            v.to_vec()
        }
    };
    let bench = registry.benchmark(method.benchmark.as_deref().unwrap_or_default())?;
    let classes = select_classes(registry, &method.models)?;
    let surrogate_classes = select_classes(registry, &names(&method.surrogate_models))?;
    let optimizers = select_optimizers(registry, &names(&method.optimizers))?;
    let surrogate_iterations = method
        .surrogate_iterations
        .unwrap_or(DEFAULT_SURROGATE_ITERATIONS);
    Ok(ControlTuningSpec {
        benchmark: bench.name().to_string(),
        mode: Mode::EndToEnd,
        iterations,
        classes: classes.iter().map(|c| c.name().to_string()).collect(),
        optimizers: optimizers.iter().map(|o| o.name().to_string()).collect(),
        surrogate_classes: surrogate_classes
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
        surrogate_iterations,
        surrogate_horizon: 1,
        model_iterations: surrogate_iterations,
        bootstraps: 0,
        surrogate_quantile: REFERENCE_SURROGATE_QUANTILE,
        init: Init::Sobol,
        seed,
        transformers: Transformers::default(),
        warm_start: match &method.warm_start {
            Some(path) => read_warm_start(path)?,
            None => Vec::new(),
        },
        warm_start_source: method
            .warm_start
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        model_portfolio,
        progress_weight: method
            .progress_weight
            .unwrap_or(if bench.task().has_goal() {
                DEFAULT_PROGRESS_WEIGHT
            } else {
                0.0
            }),
    })
}

/// Control methods resolved before any cell: their benchmark, classes, optimizers and
/// warm-start file, and the system of every dataset they run on.
pub(super) fn check_control_methods(
    spec: &ExperimentSpec,
    registry: &Registry,
    datasets: &[(String, PathBuf)],
) -> Result<()> {
    for (i, m) in spec.methods.iter().enumerate() {
        if m.kind != MethodKind::Control {
            continue;
        }
        let field = |name: &str| format!("methods[{i}].{name}");
        let bench_name = m.benchmark.as_deref().unwrap_or_default();
        let bench = registry
            .benchmark(bench_name)
            .map_err(|e| e.context_as("benchmark", &field("benchmark")))?;
        control_spec(m, registry, 1, 0, Vec::new())
            .map_err(|e| Error::invalid(spec.context(), format!("methods[{i}]"), e.to_string()))?;
        let system = bench.simulator()?.system().clone();
        for d in spec
            .datasets
            .iter()
            .filter(|d| spec.methods_of(d).iter().any(|x| x.name == m.name))
        {
            let Some((_, path)) = datasets.iter().find(|(n, _)| n == d.name()) else {
                continue;
            };
            check_system(&read_npz(path)?, path, bench_name, &system)?;
        }
    }
    Ok(())
}

/// A control method's cell: `tune control` on the tuning set (training and validation data),
/// its incumbent's task score on the true dynamics, and the curve of the incumbent's true
/// score after each trial.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_control_cell(
    dir: &Path,
    method: &Method,
    key: &CellKey,
    iterations: usize,
    info: &DatasetInfo,
    tuning_path: &Path,
    portfolio: Option<PortfolioSource>,
    registry: &Registry,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
    lane: usize,
) -> Result<CellResult> {
    let members = match portfolio {
        Some(source) => {
            let (start, notes) = portfolio_members(source, method.portfolio_size, &info.hash)?;
            for n in notes {
                progress(Event::Note(format!("{}/{}: {n}", key.dataset, key.method)));
            }
            start
                .map(|p| p.members.into_iter().map(|(_, c)| c).collect())
                .unwrap_or_default()
        }
        None => Vec::new(),
    };
    let tune_spec = control_spec(method, registry, iterations, key.seed, members)?;
    let tuning = read_npz(tuning_path)?;
    let run_dir = dir.join("run");
    let resume = run_dir.join("run.json").exists();
    let mut result = CellResult::empty(key, iterations, CellStatus::Done);
    let summary = tune_control(
        &run_dir,
        resume,
        &tune_spec,
        registry,
        &tuning,
        tuning_path,
        executor,
        &mut |event| {
            if let ControlEvent::Trial {
                finished,
                total,
                incumbent,
                ..
            } = event
            {
                progress(Event::Trial {
                    lane,
                    finished,
                    total,
                    best: incumbent.and_then(|b| b.true_score),
                })
            }
        },
    );
    let summary = match summary {
        Ok(s) => s,
        Err(e @ Error::Interrupted { .. }) => return Err(e),
        Err(e) => {
            result.reason = e.to_string();
            return failed_cell::<ControlTrialRecord>(result, &run_dir);
        }
    };
    // The incumbent after each trial (BO's objective picks it) and its true score.
    let mut best: Option<(f64, Option<f64>)> = None;
    for t in &summary.trials {
        if let (Status::Success, Some(objective)) = (t.status, t.score()) {
            if best.is_none_or(|(b, _)| objective < b) {
                best = Some((objective, t.true_score));
            }
        }
        result.curve.push(best.and_then(|(_, s)| s));
    }
    result.task_score = summary.incumbent.true_score;
    if result.task_score.is_none() {
        result.status = CellStatus::Failed;
        result.reason = "the incumbent has no score on the true dynamics".into();
    }
    result.class = Some(summary.incumbent.model.clone());
    result.config = Some(summary.incumbent.config.clone());
    result.trials = summary.trials.len();
    result.failed_trials = summary
        .trials
        .iter()
        .filter(|t| t.status != Status::Success)
        .count();
    result.trial_seconds = summary.trials.iter().map(|t| t.wall_s).sum();
    Ok(result)
}

/// The control tables' controller files, read and their benchmarks resolved before any cell.
pub(super) fn check_controls(
    spec: &ExperimentSpec,
    registry: &Registry,
) -> Result<Vec<(ControllerFile, String)>> {
    spec.control
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let file = ControllerFile::read(&c.controller)?;
            let bench = c
                .benchmark
                .clone()
                .unwrap_or_else(|| file.benchmark.clone());
            registry
                .benchmark(&bench)
                .map_err(|e| e.context_as("benchmark", &format!("control[{i}].benchmark")))?;
            Ok((file, bench))
        })
        .collect()
}

/// The cell's tuned model driving the table's fixed controller for one episode on the true
/// dynamics; a failure is a failed control cell with its reason.
pub(super) fn control_cell(
    dir: &Path,
    cell: &CellResult,
    table: &ControlTable,
    (file, benchmark): &(ControllerFile, String),
    registry: &Registry,
) -> ControlResult {
    let mut result = ControlResult {
        benchmark: benchmark.clone(),
        controller: table.controller.clone(),
        status: CellStatus::Failed,
        score: None,
        reason: String::new(),
    };
    if cell.status != CellStatus::Done {
        result.reason = "the tuning cell failed".into();
        return result;
    }
    let score = (|| -> Result<f64> {
        let mut file = file.clone();
        let model = std::fs::canonicalize(dir.join("run").join("model.json"))
            .map_err(|e| Error::io(dir.join("run/model.json"), e))?;
        file.model = ModelSource::File { path: model };
        let bench = registry.benchmark(benchmark)?;
        let mut built = file.build(registry, bench.clone(), &table.controller)?;
        Ok(built
            .run_on(bench.as_ref(), &bench.task())?
            .penalised_score())
    })();
    match score {
        Ok(s) => {
            result.status = CellStatus::Done;
            result.score = Some(s);
        }
        Err(e) => result.reason = e.to_string(),
    }
    result
}
