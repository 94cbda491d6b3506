//! Running an experiment: every cell is a model-tuning run in its own directory, its trials on
//! the executor; a finished cell (done or failed) is never run again, an interrupted one
//! resumes.
//!
//! Experiment directory:
//! - `experiment.json`: the spec, the datasets (path, hash, split) and the mpcfolio version;
//! - `data/<dataset>/tuning.npz` (training then validation trajectories) and `test.npz`;
//! - `cells/<dataset>/<method>/seed-<s>/`: the tuning run, `cell.json` (its outcome) and, for
//!   a control table, `control.json`;
//! - `results.json` and `table.md`: the tables, rewritten after every cell.

use super::control::{check_control_methods, check_controls, control_cell, run_control_cell};
use super::spec::{CellKey, DatasetEntry, DatasetOverrides, ExperimentSpec, MethodKind};
use super::summary::{summarise, Summary};
use crate::bo::optimizer::{InitialDesign, Status};
use crate::control::controller_file::ControllerFile;
use crate::data::{read_npz, train_validation_test, write_npz, ThreeWaySplit};
use crate::plugin::Registry;
use crate::portfolio::warm_start::{warm_start, PortfolioSource};
use crate::portfolio::Portfolio;
use crate::space::Configuration;
use crate::tune::autoselect::autoselect_space;
use crate::tune::bo_run::{best_so_far, read_json, write_json, LoggedTrial};
use crate::tune::evaluate::{rmse, Protocol};
use crate::tune::model_tuner::{load_model, select_classes, tune_models, ModelTuningSpec};
use crate::tune::store::{read_records, DirLock};
use crate::tune::worker::Executor;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "mpcfolio-experiment";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExperimentManifest {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub spec: ExperimentSpec,
    pub datasets: Vec<DatasetInfo>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    pub name: String,
    pub path: PathBuf,
    pub hash: String,
    pub trajectories: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub benchmark: Option<String>,
    /// Trajectory indices of the input data.
    pub train: Vec<usize>,
    pub validation: Vec<usize>,
    pub test: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CellStatus {
    Done,
    Failed,
}

/// `cell.json`: what one tuning run gave.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellResult {
    pub dataset: String,
    pub method: String,
    pub seed: u64,
    pub iterations: usize,
    pub status: CellStatus,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// The incumbent's validation RMSE (what the tuner minimised).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_rmse: Option<f64>,
    /// The incumbent, refitted on training and validation data, on the test set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_rmse: Option<f64>,
    /// A control method's incumbent controller on the true dynamics (the task score, lower is
    /// better).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_score: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub test_rmse_per_dim: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<Configuration>,
    /// Best validation RMSE so far after each trial (`null` before the first success).
    #[serde(default)]
    pub curve: Vec<Option<f64>>,
    pub trials: usize,
    pub failed_trials: usize,
    /// Summed trial wall time.
    pub trial_seconds: f64,
}

/// A cell whose tuning failed, with the counts of the trials that finished: they stay in the
/// run directory, and the cell records why.
pub(super) fn failed_cell<R: LoggedTrial>(
    mut result: CellResult,
    run_dir: &Path,
) -> Result<CellResult> {
    let trials: Vec<R> = read_records(&run_dir.join("trials.jsonl"))?;
    result.status = CellStatus::Failed;
    result.trials = trials.len();
    result.failed_trials = trials
        .iter()
        .filter(|t| t.status() != Status::Success)
        .count();
    Ok(result)
}

impl CellResult {
    /// A cell with nothing measured yet.
    pub(super) fn empty(key: &CellKey, iterations: usize, status: CellStatus) -> Self {
        CellResult {
            dataset: key.dataset.clone(),
            method: key.method.clone(),
            seed: key.seed,
            iterations,
            status,
            reason: String::new(),
            validation_rmse: None,
            test_rmse: None,
            task_score: None,
            test_rmse_per_dim: Vec::new(),
            class: None,
            config: None,
            curve: Vec::new(),
            trials: 0,
            failed_trials: 0,
            trial_seconds: 0.0,
        }
    }
}

/// `control.json`: a cell's tuned model driving the control table's fixed controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlResult {
    pub benchmark: String,
    pub controller: PathBuf,
    pub status: CellStatus,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
}

/// What the host sees while an experiment runs.
pub enum Event<'a> {
    Note(String),
    CellStarted {
        lane: usize,
        index: usize,
        total: usize,
        key: &'a CellKey,
        iterations: usize,
    },
    Trial {
        lane: usize,
        finished: usize,
        total: usize,
        best: Option<f64>,
    },
    CellFinished {
        lane: usize,
        key: &'a CellKey,
        result: &'a CellResult,
        resumed: bool,
    },
    ControlFinished {
        key: &'a CellKey,
        result: &'a ControlResult,
    },
}

/// The host's part: the plugins, the shipped portfolio, and the executors cells run on. Each
/// executor is a lane: as many cells run at once as there are lanes, each cell's trials on its
/// lane's executor. One worker per lane makes every cell's BO sequential, so its trials do
/// not depend on timing, and keeps both workers busy through a cell's refit and its tail.
pub struct Context<'a> {
    pub registry: &'a Registry,
    pub default_portfolio: Option<Portfolio>,
    pub lanes: Vec<Box<dyn Executor + Send + 'a>>,
}

pub fn cell_dir(exp: &Path, key: &CellKey) -> PathBuf {
    exp.join("cells")
        .join(&key.dataset)
        .join(&key.method)
        .join(format!("seed-{}", key.seed))
}

/// What every lane shares while the experiment runs.
struct Shared<'a, 'p> {
    exp: &'a Path,
    spec: &'a ExperimentSpec,
    registry: &'a Registry,
    manifest: &'a ExperimentManifest,
    split_files: &'a SplitFiles,
    portfolios: &'a Portfolios,
    controllers: &'a [(ControllerFile, String)],
    /// The host's callback; also serialises the tables' rewrites.
    progress: std::sync::Mutex<&'p mut (dyn FnMut(Event) + Send)>,
    total: usize,
}

/// Runs (or resumes) the experiment in `exp`; returns its summary.
pub fn run_experiment(
    exp: &Path,
    spec: &ExperimentSpec,
    cx: Context,
    progress: &mut (dyn FnMut(Event) + Send),
) -> Result<Summary> {
    spec.check()?;
    if cx.lanes.is_empty() {
        return Err(Error::invalid(
            "experiment",
            "lanes",
            "0: at least one executor",
        ));
    }
    let datasets = resolve_datasets(spec)?;
    let portfolios = check_portfolios(spec, cx.default_portfolio.as_ref())?;
    let controllers = check_controls(spec, cx.registry)?;
    check_control_methods(spec, cx.registry, &datasets)?;
    for (i, m) in spec.methods.iter().enumerate() {
        select_classes(cx.registry, &m.models).map_err(|e| {
            Error::invalid(
                spec.context(),
                format!("methods[{i}].models"),
                e.to_string(),
            )
        })?;
    }
    std::fs::create_dir_all(exp).map_err(|e| Error::io(exp, e))?;
    let _lock = DirLock::acquire(exp)?;
    let manifest = open_manifest(exp, spec, &datasets)?;
    let split_files = write_split_files(exp, &manifest)?;

    let cells = longest_first(spec.cells(), &split_files);
    let shared = Shared {
        exp,
        spec,
        registry: cx.registry,
        manifest: &manifest,
        split_files: &split_files,
        portfolios: &portfolios,
        controllers: &controllers,
        progress: std::sync::Mutex::new(progress),
        total: cells.len(),
    };
    // Lanes take the next cell in that order; the first error stops them taking more (a
    // cell already running finishes, and stays on disk).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let errors = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for (lane, mut executor) in cx.lanes.into_iter().enumerate() {
            let (shared, cells, next, stop, errors) = (&shared, &cells, &next, &stop, &errors);
            scope.spawn(move || loop {
                use std::sync::atomic::Ordering::SeqCst;
                let index = next.fetch_add(1, SeqCst);
                if index >= cells.len() || stop.load(SeqCst) {
                    break;
                }
                let (key, iterations) = &cells[index];
                if let Err(e) = shared.cell(lane, index, key, *iterations, executor.as_mut()) {
                    stop.store(true, SeqCst);
                    errors.lock().expect("no lane panics holding it").push(e);
                    break;
                }
            });
        }
    });
    // An interruption is the reason to report when one lane saw it and another failed after.
    let mut errors = errors.into_inner().expect("the lanes have ended");
    if let Some(i) = errors
        .iter()
        .position(|e| matches!(e, Error::Interrupted { .. }))
    {
        return Err(errors.swap_remove(i));
    }
    if let Some(e) = errors.into_iter().next() {
        return Err(e);
    }
    write_summary(exp, spec)
}

impl Shared<'_, '_> {
    fn emit(&self, event: Event) {
        let mut callback = self.progress.lock().expect("no callback panics holding it");
        (*callback)(event)
    }

    /// One cell on one lane: its tuning run (or its finished record), then its control cells,
    /// then the tables rewritten.
    fn cell(
        &self,
        lane: usize,
        index: usize,
        key: &CellKey,
        iterations: usize,
        executor: &mut dyn Executor,
    ) -> Result<()> {
        let dir = cell_dir(self.exp, key);
        let cell_file = dir.join("cell.json");
        let (tuning, test) = &self.split_files[&key.dataset];
        let result = if cell_file.exists() {
            let result: CellResult = read_json(&cell_file)?;
            self.emit(Event::CellFinished {
                lane,
                key,
                result: &result,
                resumed: true,
            });
            result
        } else {
            self.emit(Event::CellStarted {
                lane,
                index,
                total: self.total,
                key,
                iterations,
            });
            let info = self
                .manifest
                .datasets
                .iter()
                .find(|d| d.name == key.dataset)
                .expect("resolved");
            let result = run_cell(
                &dir,
                self.spec,
                key,
                iterations,
                info,
                tuning,
                test,
                self.portfolios.get(&key.method).cloned().flatten(),
                self.registry,
                executor,
                &mut |event| self.emit(event),
                lane,
            )?;
            std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            write_json(&cell_file, &result)?;
            self.emit(Event::CellFinished {
                lane,
                key,
                result: &result,
                resumed: false,
            });
            result
        };
        for (table, controller) in self.spec.control.iter().zip(self.controllers) {
            if table.dataset != key.dataset
                || !table
                    .methods
                    .as_ref()
                    .is_none_or(|m| m.contains(&key.method))
                || !table.seeds.as_ref().is_none_or(|s| s.contains(&key.seed))
            {
                continue;
            }
            let file = dir.join("control.json");
            if file.exists() {
                continue;
            }
            let control = control_cell(&dir, &result, table, controller, self.registry);
            write_json(&file, &control)?;
            self.emit(Event::ControlFinished {
                key,
                result: &control,
            });
        }
        // Under the callback's lock, so that two lanes never write the tables at once.
        let _tables = self.progress.lock().expect("no callback panics holding it");
        write_summary(self.exp, self.spec)?;
        Ok(())
    }
}

/// The cells in the order lanes take them: the most work first (longest-processing-time
/// order), so that the cells still running at the end are short ones and no lane idles long
/// while another finishes. A cell's work is estimated as its iterations times the size of its
/// tuning file (rows × dimensions); ties keep the spec's order.
fn longest_first(
    mut cells: Vec<(CellKey, usize)>,
    split_files: &SplitFiles,
) -> Vec<(CellKey, usize)> {
    let size = |dataset: &str| std::fs::metadata(&split_files[dataset].0).map_or(0, |m| m.len());
    cells.sort_by_cached_key(|(key, iterations)| {
        std::cmp::Reverse(size(&key.dataset).saturating_mul(*iterations as u64))
    });
    cells
}

/// Reads every finished cell and writes `results.json` and `table.md`.
pub fn write_summary(exp: &Path, spec: &ExperimentSpec) -> Result<Summary> {
    let summary = summarise(spec, &read_cells(exp, spec)?);
    write_json(&exp.join("results.json"), &summary)?;
    crate::fsutil::write_atomic_bytes(&exp.join("table.md"), summary.markdown().as_bytes())?;
    Ok(summary)
}

/// The finished cells on disk (and their control results), in the spec's order.
pub fn read_cells(
    exp: &Path,
    spec: &ExperimentSpec,
) -> Result<Vec<(CellResult, Option<ControlResult>)>> {
    let mut out = Vec::new();
    for (key, _) in spec.cells() {
        let dir = cell_dir(exp, &key);
        let cell = dir.join("cell.json");
        if !cell.exists() {
            continue;
        }
        let control = dir.join("control.json");
        let control = if control.exists() {
            Some(read_json(&control)?)
        } else {
            None
        };
        out.push((read_json(&cell)?, control));
    }
    Ok(out)
}

/// Reads `experiment.json`.
pub fn read_manifest(exp: &Path) -> Result<ExperimentManifest> {
    let path = exp.join("experiment.json");
    if !path.exists() {
        return Err(Error::invalid(
            exp.display().to_string(),
            "experiment.json",
            "missing: not an experiment directory",
        ));
    }
    let m: ExperimentManifest = read_json(&path)?;
    if m.format != FORMAT {
        return Err(Error::invalid(
            path.display().to_string(),
            "format",
            format!("`{}` is not an experiment ({FORMAT})", m.format),
        ));
    }
    Ok(m)
}

fn resolve_datasets(spec: &ExperimentSpec) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for (i, d) in spec.datasets.iter().enumerate() {
        let path = match d {
            DatasetEntry::Detailed(DatasetOverrides { path: Some(p), .. }) => p.clone(),
            _ => spec.data_dir.join(format!("{}.npz", d.name())),
        };
        if !path.exists() {
            let hint = if spec.data_dir.join("manifest.json").exists() {
                format!(" (not in {})", spec.data_dir.display())
            } else {
                format!(
                    " (write the paper's datasets with `mpcfolio data paper --out {}`)",
                    spec.data_dir.display()
                )
            };
            return Err(Error::invalid(
                spec.context(),
                format!("datasets[{i}]"),
                format!("`{}`: no dataset at {}{hint}", d.name(), path.display()),
            ));
        }
        out.push((d.name().to_string(), path));
    }
    Ok(out)
}

type Portfolios = std::collections::BTreeMap<String, Option<PortfolioSource>>;

fn check_portfolios(spec: &ExperimentSpec, default: Option<&Portfolio>) -> Result<Portfolios> {
    let mut out = Portfolios::new();
    for (i, m) in spec.methods.iter().enumerate() {
        if m.portfolio_size == 0 || m.portfolio == "none" {
            out.insert(m.name.clone(), None);
            continue;
        }
        let (p, source) = match m.portfolio.as_str() {
            "default" => match default {
                Some(p) => (
                    p.clone(),
                    PortfolioSource::Default(Some(Box::new(p.clone()))),
                ),
                None => {
                    return Err(Error::invalid(
                        spec.context(),
                        format!("methods[{i}].portfolio"),
                        "this build ships no default portfolio",
                    ))
                }
            },
            file => {
                let path = PathBuf::from(file);
                (Portfolio::read(&path)?, PortfolioSource::File(path))
            }
        };
        if m.portfolio_size > p.members.len() {
            return Err(Error::invalid(
                spec.context(),
                format!("methods[{i}].portfolio_size"),
                format!(
                    "{} is larger than the portfolio `{}` ({} members)",
                    m.portfolio_size,
                    m.portfolio,
                    p.members.len()
                ),
            ));
        }
        out.insert(m.name.clone(), Some(source));
    }
    Ok(out)
}

fn open_manifest(
    exp: &Path,
    spec: &ExperimentSpec,
    datasets: &[(String, PathBuf)],
) -> Result<ExperimentManifest> {
    let path = exp.join("experiment.json");
    let old = if path.exists() {
        let old = read_manifest(exp)?;
        compare_specs(&path, &old.spec, spec)?;
        Some(old)
    } else {
        None
    };
    let mut infos = Vec::new();
    for (name, file) in datasets {
        let data = read_npz(file)?;
        let hash = data.content_hash();
        if let Some(o) = old
            .as_ref()
            .and_then(|o| o.datasets.iter().find(|d| &d.name == name))
        {
            if o.hash != hash {
                return Err(Error::invalid(
                    path.display().to_string(),
                    format!("datasets.{name}.hash"),
                    format!(
                        "{} changed since the experiment started (hash {} then, {} now): start \
                         a new experiment directory",
                        file.display(),
                        &o.hash[..16.min(o.hash.len())],
                        &hash[..16]
                    ),
                ));
            }
            infos.push(o.clone());
            continue;
        }
        let n = data.trajectories().len();
        let ThreeWaySplit {
            train,
            validation,
            test,
        } = train_validation_test(n, spec.split.validation, spec.split.test, spec.split.seed)
            .map_err(|e| e.in_file(file))?;
        infos.push(DatasetInfo {
            name: name.clone(),
            path: std::fs::canonicalize(file).map_err(|e| Error::io(file, e))?,
            hash,
            trajectories: n,
            benchmark: data.provenance.benchmark.clone(),
            train,
            validation,
            test,
        });
    }
    let manifest = ExperimentManifest {
        format: FORMAT.into(),
        version: 1,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        spec: spec.clone(),
        datasets: infos,
    };
    write_json(&path, &manifest)?;
    Ok(manifest)
}

/// A resumed experiment must have the spec it started with; the error names the first field
/// that differs.
fn compare_specs(path: &Path, old: &ExperimentSpec, new: &ExperimentSpec) -> Result<()> {
    let (a, b) = (
        serde_json::to_value(old).expect("serialises"),
        serde_json::to_value(new).expect("serialises"),
    );
    if a == b {
        return Ok(());
    }
    let (serde_json::Value::Object(a), serde_json::Value::Object(b)) = (&a, &b) else {
        unreachable!("a spec is an object")
    };
    let field = a
        .keys()
        .chain(b.keys())
        .find(|k| a.get(*k) != b.get(*k))
        .cloned()
        .unwrap_or_default();
    let show = |v: Option<&serde_json::Value>| v.map_or("nothing".to_string(), |v| v.to_string());
    Err(Error::invalid(
        path.display().to_string(),
        format!("spec.{field}"),
        format!(
            "this directory holds an experiment of another spec ({} there, {} now): use another \
             directory, or the spec it was started with",
            show(a.get(&field)),
            show(b.get(&field))
        ),
    ))
}

type SplitFiles = std::collections::BTreeMap<String, (PathBuf, PathBuf)>;

/// `tuning.npz` (training then validation trajectories) and `test.npz` of each dataset.
fn write_split_files(exp: &Path, manifest: &ExperimentManifest) -> Result<SplitFiles> {
    let mut out = SplitFiles::new();
    for d in &manifest.datasets {
        let dir = exp.join("data").join(&d.name);
        let (tuning, test) = (dir.join("tuning.npz"), dir.join("test.npz"));
        if !(tuning.exists() && test.exists()) {
            std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            let data = read_npz(&d.path)?;
            let order: Vec<usize> = d.train.iter().chain(&d.validation).copied().collect();
            write_npz(&data.subset(&order), &tuning)?;
            write_npz(&data.subset(&d.test), &test)?;
        }
        out.insert(d.name.clone(), (tuning, test));
    }
    Ok(out)
}

#[allow(clippy::too_many_arguments)]
fn run_cell(
    dir: &Path,
    spec: &ExperimentSpec,
    key: &CellKey,
    iterations: usize,
    info: &DatasetInfo,
    tuning_path: &Path,
    test_path: &Path,
    portfolio: Option<PortfolioSource>,
    registry: &Registry,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
    lane: usize,
) -> Result<CellResult> {
    let method = spec.method(&key.method);
    if method.kind == MethodKind::Control {
        return run_control_cell(
            dir,
            method,
            key,
            iterations,
            info,
            tuning_path,
            portfolio,
            registry,
            executor,
            progress,
            lane,
        );
    }
    let failed = |reason: String| CellResult {
        reason,
        ..CellResult::empty(key, iterations, CellStatus::Failed)
    };
    let classes = select_classes(registry, &method.models)?;
    let space = autoselect_space(&classes)?;
    let tuning = read_npz(tuning_path)?;
    let test = read_npz(test_path)?;
    let cold = InitialDesign::smac_sobol(&space, iterations);
    let (initial_design, label) = match portfolio {
        None => (cold, None),
        Some(source) => {
            let (start, notes) =
                warm_start(source, method.portfolio_size, false, &space, &info.hash)?;
            for n in notes {
                progress(Event::Note(format!("{}/{}: {n}", key.dataset, key.method)));
            }
            match start {
                Some((configs, label, offered)) => (
                    InitialDesign::portfolio(configs, offered, cold, &space, key.seed)?,
                    Some(label),
                ),
                None => (cold, None),
            }
        }
    };
    let tune_spec = ModelTuningSpec {
        iterations,
        classes: classes.iter().map(|c| c.name().to_string()).collect(),
        protocol: Protocol::Validation {
            trajectories: info.validation.len(),
        },
        horizon: spec.horizon,
        seed: key.seed,
        initial_design,
        portfolio: label,
        time_budget_s: None,
        retrain: true,
    };
    let run_dir = dir.join("run");
    let resume = run_dir.join("run.json").exists();
    let summary = tune_models(
        &run_dir,
        resume,
        &tune_spec,
        &classes,
        &tuning,
        tuning_path,
        executor,
        &mut |p| {
            progress(Event::Trial {
                lane,
                finished: p.finished,
                total: p.total,
                best: p.incumbent.and_then(|b| b.score),
            })
        },
    );
    let summary = match summary {
        Ok(s) => s,
        Err(e @ Error::Interrupted { .. }) => return Err(e),
        Err(e) => {
            return failed_cell::<crate::tune::model_tuner::TrialRecord>(
                failed(e.to_string()),
                &run_dir,
            )
        }
    };
    let curve = best_so_far(summary.trials.iter().map(|t| t.score));
    let model_rmse = load_model(registry, &run_dir, &tuning)
        .and_then(|(_, model)| rmse(model.as_ref(), &test, spec.horizon));
    let (test_rmse, per_dim, reason, status) = match model_rmse {
        Ok(r) => (Some(r.total), r.per_dim, String::new(), CellStatus::Done),
        Err(e) => (
            None,
            Vec::new(),
            format!("the incumbent on the test set: {e}"),
            CellStatus::Failed,
        ),
    };
    Ok(CellResult {
        dataset: key.dataset.clone(),
        method: key.method.clone(),
        seed: key.seed,
        iterations,
        status,
        reason,
        validation_rmse: Some(summary.incumbent.score),
        test_rmse,
        task_score: None,
        test_rmse_per_dim: per_dim,
        class: Some(summary.incumbent.class.clone()),
        config: Some(summary.incumbent.config.clone()),
        curve,
        trials: summary.trials.len(),
        failed_trials: summary
            .trials
            .iter()
            .filter(|t| t.status != Status::Success)
            .count(),
        trial_seconds: summary.trials.iter().map(|t| t.wall_s).sum(),
    })
}
