//! `meta run`: candidates → matrix → portfolios, each stage resumable unit by unit.
//!
//! META directory:
//! - `plan.json` (see [`super::plan`]);
//! - `candidates/<dataset>/`: each dataset's tuning run (a `tune model` run directory, without
//!   the retrained model);
//! - `candidates.jsonl`: one line per finished candidate tuning (its incumbent, trials, time);
//! - `candidates.json`: the distinct candidates and the dropped duplicates;
//! - `matrix.jsonl`: one line per scored cell (dataset × candidate), failures with their reason;
//! - `matrix.csv` and `portfolio-<K>.json`: written when the matrix is complete.
//!
//! Every line is appended and synced before the next unit's result is awaited, so a kill loses
//! at most the units that were running.

use super::plan::{MetaDataset, MetaPlan};
use crate::bo::optimizer::Status;
use crate::data::{read_npz, Dataset};
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{ModelClass, Registry};
use crate::portfolio::matrix::first_of_each_config;
use crate::portfolio::{BuildOptions, Candidate, PerformanceMatrix, Portfolio};
use crate::space::Configuration;
use crate::tune::autoselect;
use crate::tune::model_tuner::{time_spent, tune_models, ModelTuningSpec, Progress, TrialRecord};
use crate::tune::store::{read_records, DirLock, JsonLog};
use crate::tune::worker::{DataRef, Executor, Job};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const CANDIDATES_LOG: &str = "candidates.jsonl";
pub const CANDIDATES_FILE: &str = "candidates.json";
pub const MATRIX_LOG: &str = "matrix.jsonl";
pub const MATRIX_CSV: &str = "matrix.csv";

/// A dataset's finished candidate tuning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateRecord {
    /// The candidate's name: its dataset's.
    pub name: String,
    pub class: String,
    pub config: Configuration,
    /// The incumbent's CV score on its own dataset (none when no trial succeeded).
    pub score: Option<f64>,
    pub trials: usize,
    pub failed_trials: usize,
    /// Seconds of trial time spent (Σ wall times).
    pub spent_s: f64,
    /// `iterations`, `time` or `space` (every configuration of a small space was tried).
    pub stopped_by: String,
    /// Why this dataset gave no candidate (no trial succeeded); its row stays in the matrix.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

pub use crate::portfolio::matrix::Duplicate;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateSet {
    pub candidates: Vec<CandidateRecord>,
    pub dropped_duplicates: Vec<Duplicate>,
    /// Datasets whose tuning found no working configuration (no candidate of theirs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed: Vec<String>,
}

/// One scored cell of the matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CellRecord {
    pub dataset: String,
    pub candidate: String,
    pub class: String,
    pub status: Status,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fold_scores: Vec<f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
    pub wall_s: f64,
}

/// What the host sees while a META directory is worked on.
pub enum Event<'a> {
    Stage(String),
    /// A finished trial of dataset `index` (of `count`)'s candidate tuning.
    Trial {
        dataset: &'a str,
        index: usize,
        count: usize,
        progress: Progress<'a>,
    },
    Cell {
        done: usize,
        total: usize,
        cell: &'a CellRecord,
    },
}

/// What `meta run` produced.
pub struct Outcome {
    pub candidates: CandidateSet,
    pub cells: Vec<CellRecord>,
    pub portfolios: Vec<(usize, PathBuf, Portfolio)>,
}

/// The datasets read and checked against the plan's hashes.
struct Checked {
    refs: Vec<DataRef>,
}

fn check_datasets(meta: &Path, plan: &MetaPlan) -> Result<Checked> {
    let mut refs = Vec::new();
    for d in &plan.datasets {
        let path = plan.dataset_path(meta, d);
        let data = read_npz(&path).map_err(|e| {
            Error::invalid(
                meta.join(super::plan::PLAN_FILE).display().to_string(),
                format!("dataset `{}`", d.name),
                format!("cannot be read: {e}"),
            )
        })?;
        let hash = data.content_hash();
        if hash != d.hash {
            return Err(Error::invalid(
                path.display().to_string(),
                format!("dataset `{}`", d.name),
                format!(
                    "its content changed since `meta init` (hash {} now, {} in the plan); \
                     restore the file or start a new META directory",
                    hash.get(..16).unwrap_or(&hash),
                    d.hash.get(..16).unwrap_or(&d.hash)
                ),
            ));
        }
        refs.push(DataRef {
            path: std::fs::canonicalize(&path).map_err(|e| Error::io(&path, e))?,
            hash,
        });
    }
    Ok(Checked { refs })
}

fn classes_of(plan: &MetaPlan, registry: &Registry) -> Result<Vec<Arc<dyn ModelClass>>> {
    plan.classes
        .iter()
        .map(|c| registry.model_class(&c.name))
        .collect()
}

/// The distinct candidates in dataset order; a candidate whose configuration equals an
/// earlier one's is dropped and listed.
pub fn distinct(records: &[CandidateRecord]) -> CandidateSet {
    let (failed, usable): (Vec<&CandidateRecord>, Vec<&CandidateRecord>) =
        records.iter().partition(|r| r.failure.is_some());
    let configs: Vec<serde_json::Value> = usable.iter().map(|r| r.config.to_json()).collect();
    let (keep, dropped_duplicates) = first_of_each_config(
        usable
            .iter()
            .zip(&configs)
            .map(|(r, c)| (r.name.as_str(), Some(c))),
    );
    CandidateSet {
        candidates: keep.into_iter().map(|i| usable[i].clone()).collect(),
        dropped_duplicates,
        failed: failed.into_iter().map(|r| r.name.clone()).collect(),
    }
}

/// The cells (dataset index, candidate index) of the plan, dataset-major so a worker keeps one
/// dataset loaded for a whole row.
fn all_cells(plan: &MetaPlan, set: &CandidateSet) -> Vec<(usize, usize)> {
    (0..plan.datasets.len())
        .flat_map(|d| (0..set.candidates.len()).map(move |c| (d, c)))
        .collect()
}

/// Checks the matrix log against the plan and the candidates; returns the finished cells.
pub fn read_cells(meta: &Path, plan: &MetaPlan, set: &CandidateSet) -> Result<Vec<CellRecord>> {
    let path = meta.join(MATRIX_LOG);
    let cells: Vec<CellRecord> = read_records(&path)?;
    let datasets: HashSet<&str> = plan.datasets.iter().map(|d| d.name.as_str()).collect();
    let candidates: HashSet<&str> = set.candidates.iter().map(|c| c.name.as_str()).collect();
    let mut seen = HashSet::new();
    for (i, c) in cells.iter().enumerate() {
        let at = format!("line {}", i + 1);
        if !datasets.contains(c.dataset.as_str()) {
            return Err(Error::invalid(
                path.display().to_string(),
                at,
                format!("dataset `{}` is not in the plan", c.dataset),
            ));
        }
        if !candidates.contains(c.candidate.as_str()) {
            return Err(Error::invalid(
                path.display().to_string(),
                at,
                format!("candidate `{}` is not among the candidates", c.candidate),
            ));
        }
        if !seen.insert((c.dataset.as_str(), c.candidate.as_str())) {
            return Err(Error::invalid(
                path.display().to_string(),
                at,
                format!("cell ({}, {}) appears twice", c.dataset, c.candidate),
            ));
        }
    }
    Ok(cells)
}

/// The spec of one dataset's candidate tuning: the plan's budget, a Sobol start, no retrain.
fn candidate_spec(plan: &MetaPlan, classes: &[Arc<dyn ModelClass>]) -> Result<ModelTuningSpec> {
    let space = autoselect::autoselect_space(classes)?;
    let mut spec = ModelTuningSpec::sobol(
        &space,
        &plan.class_names(),
        plan.budget.iterations,
        plan.protocol(),
        plan.seed,
    );
    spec.horizon = plan.horizon;
    spec.time_budget_s = plan.budget.time_per_dataset_s;
    spec.retrain = false;
    Ok(spec)
}

/// A dataset's candidate: its best trial, or a failed record when none succeeded.
fn candidate_of(name: &str, plan: &MetaPlan, trials: &[TrialRecord]) -> CandidateRecord {
    let best = crate::tune::model_tuner::best(trials.iter());
    let spent = time_spent(trials);
    let stopped_by = if trials.len() >= plan.budget.iterations {
        "iterations"
    } else if plan.budget.time_per_dataset_s.is_some_and(|b| spent >= b) {
        "time"
    } else {
        "space"
    };
    CandidateRecord {
        name: name.to_string(),
        class: best.map_or(String::new(), |b| b.class.clone()),
        config: best.map_or_else(Configuration::new, |b| b.config.clone()),
        score: best.and_then(|b| b.score),
        trials: trials.len(),
        failed_trials: trials.iter().filter(|t| t.score.is_none()).count(),
        spent_s: spent,
        stopped_by: stopped_by.to_string(),
        failure: best.is_none().then(|| {
            format!(
                "none of its {} trials succeeded (see candidates/{name}/trials.jsonl)",
                trials.len()
            )
        }),
    }
}

/// Runs whatever is left of the plan in `meta`.
pub fn run(
    meta: &Path,
    registry: &Registry,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<Outcome> {
    let plan = MetaPlan::read(meta)?;
    plan.check_versions(meta, registry)?;
    let _lock = DirLock::acquire(meta)?;
    let checked = check_datasets(meta, &plan)?;
    let classes = classes_of(&plan, registry)?;

    // Stage 1: candidates.
    let (mut log, mut records) = JsonLog::open::<CandidateRecord>(&meta.join(CANDIDATES_LOG))?;
    for (i, r) in records.iter().enumerate() {
        if !plan.datasets.iter().any(|d| d.name == r.name) {
            return Err(Error::invalid(
                log.path().display().to_string(),
                format!("line {}", i + 1),
                format!("candidate `{}` is not a dataset of the plan", r.name),
            ));
        }
    }
    let spec = candidate_spec(&plan, &classes)?;
    let count = plan.datasets.len();
    for (index, d) in plan.datasets.iter().enumerate() {
        if records.iter().any(|r| r.name == d.name) {
            continue;
        }
        progress(Event::Stage(format!(
            "candidates: tuning {} ({}/{count}; {} trials{})",
            d.name,
            index + 1,
            plan.budget.iterations,
            plan.budget
                .time_per_dataset_s
                .map_or(String::new(), |s| format!(" or {s:.0} s of trial time")),
        )));
        let record = tune_candidate(
            meta,
            &plan,
            d,
            &checked.refs[index],
            &spec,
            &classes,
            executor,
            &mut |p| {
                progress(Event::Trial {
                    dataset: &d.name,
                    index,
                    count,
                    progress: p,
                })
            },
        )?;
        log.append(&record)?;
        records.push(record);
    }
    drop(log);
    // Plan order, whatever order they finished in.
    records.sort_by_key(|r| plan.datasets.iter().position(|d| d.name == r.name));
    let set = distinct(&records);
    write_atomic_bytes(
        &meta.join(CANDIDATES_FILE),
        &serde_json::to_vec_pretty(&set).expect("serialises"),
    )?;
    if !set.failed.is_empty() {
        progress(Event::Stage(format!(
            "candidates: no trial succeeded on {}: no candidate of theirs (their rows stay)",
            set.failed.join(", ")
        )));
    }
    if !set.dropped_duplicates.is_empty() {
        progress(Event::Stage(format!(
            "candidates: {} distinct; dropped as duplicates: {}",
            set.candidates.len(),
            set.dropped_duplicates
                .iter()
                .map(|d| format!("{} (= {})", d.name, d.duplicate_of))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }

    // Stage 2: the matrix.
    let mut cells = read_cells(meta, &plan, &set)?;
    let done: HashSet<(String, String)> = cells
        .iter()
        .map(|c| (c.dataset.clone(), c.candidate.clone()))
        .collect();
    let todo: Vec<(usize, usize)> = all_cells(&plan, &set)
        .into_iter()
        .filter(|&(d, c)| {
            !done.contains(&(
                plan.datasets[d].name.clone(),
                set.candidates[c].name.clone(),
            ))
        })
        .collect();
    let total = plan.datasets.len() * set.candidates.len();
    if !todo.is_empty() {
        progress(Event::Stage(format!(
            "matrix: {} of {total} cells to score ({} datasets × {} candidates)",
            todo.len(),
            plan.datasets.len(),
            set.candidates.len()
        )));
    }
    let (mut log, _) = JsonLog::open::<CellRecord>(&meta.join(MATRIX_LOG))?;
    let mut next = 0;
    while next < todo.len() || executor.running() > 0 {
        while next < todo.len() && executor.running() < executor.capacity() {
            let (d, c) = todo[next];
            // A cell's id is its place in the whole matrix, the same on every resume (so an
            // executor that keys units by their job finds a cell it already ran).
            executor.submit(cell_job(
                (d * set.candidates.len() + c) as u64,
                &set.candidates[c].config,
                &checked.refs[d],
                &plan,
            )?)?;
            next += 1;
        }
        let result = executor.wait()?;
        let cell = result.id as usize;
        let (d, c) = (cell / set.candidates.len(), cell % set.candidates.len());
        let (status, score, fold_scores, message) = result.outcome.as_score();
        let cell = CellRecord {
            dataset: plan.datasets[d].name.clone(),
            candidate: set.candidates[c].name.clone(),
            class: set.candidates[c].class.clone(),
            status,
            score,
            fold_scores,
            message,
            wall_s: result.wall_s,
        };
        log.append(&cell)?;
        cells.push(cell);
        progress(Event::Cell {
            done: cells.len(),
            total,
            cell: cells.last().expect("just pushed"),
        });
    }
    drop(log);

    // Stage 3: portfolios.
    let full = performance_matrix(&plan, &set, &cells)?;
    write_atomic_bytes(&meta.join(MATRIX_CSV), &matrix_csv(&full)?)?;
    let (matrix, unusable) = usable_rows(&full)?;
    if !unusable.is_empty() {
        progress(Event::Stage(format!(
            "portfolios: every candidate failed on {}; those rows are left out",
            unusable.join(", ")
        )));
    }
    let mut portfolios = Vec::new();
    for &size in &plan.sizes {
        let mut portfolio = Portfolio::build(&matrix, &BuildOptions::new(size, plan.seed))?;
        portfolio.provenance.meta = Some(provenance(&plan, &records, &set));
        let path = meta.join(format!("portfolio-{size}.json"));
        portfolio.write(&path)?;
        portfolios.push((size, path, portfolio));
    }
    progress(Event::Stage(format!(
        "portfolios: sizes {} written to {}",
        plan.sizes
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        meta.display()
    )));
    Ok(Outcome {
        candidates: set,
        cells,
        portfolios,
    })
}

#[allow(clippy::too_many_arguments)]
fn tune_candidate(
    meta: &Path,
    plan: &MetaPlan,
    d: &MetaDataset,
    data_ref: &DataRef,
    spec: &ModelTuningSpec,
    classes: &[Arc<dyn ModelClass>],
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Progress),
) -> Result<CandidateRecord> {
    let dir = meta.join("candidates").join(&d.name);
    // A second read (`check_datasets` read every dataset once, to refuse a changed one before
    // any work): seconds, against the minutes of tuning, and no dataset is held in memory
    // for the whole pipeline.
    let data: Dataset = read_npz(&data_ref.path)?;
    match tune_models(
        &dir,
        dir.join("run.json").exists(),
        spec,
        classes,
        &data,
        &data_ref.path,
        executor,
        progress,
    ) {
        Ok(summary) => Ok(candidate_of(&d.name, plan, &summary.trials)),
        // No trial succeeded (the tuner's one error about its trials): a failed candidate, so
        // the pipeline goes on without it instead of failing on every resume.
        Err(Error::NothingSucceeded { .. }) => {
            let trials: Vec<TrialRecord> = read_records(&dir.join("trials.jsonl"))?;
            Ok(candidate_of(&d.name, plan, &trials))
        }
        Err(e) => Err(e),
    }
}

/// The job that scores one candidate on one dataset: `model score`'s evaluator.
pub fn cell_job(id: u64, config: &Configuration, data: &DataRef, plan: &MetaPlan) -> Result<Job> {
    let (class, own) = autoselect::split(config)?;
    Ok(Job::Evaluate {
        id,
        class: class.to_string(),
        config: own,
        data: data.clone(),
        protocol: plan.protocol(),
        horizon: plan.horizon,
        seed: plan.seed,
    })
}

/// The raw matrix (datasets × distinct candidates, NaN = failed) with the configurations.
pub fn performance_matrix(
    plan: &MetaPlan,
    set: &CandidateSet,
    cells: &[CellRecord],
) -> Result<PerformanceMatrix> {
    let mut at: HashMap<(&str, &str), f64> = HashMap::new();
    for c in cells {
        at.insert(
            (c.dataset.as_str(), c.candidate.as_str()),
            c.score.unwrap_or(f64::NAN),
        );
    }
    let mut rows = Vec::new();
    for d in &plan.datasets {
        let mut row = Vec::new();
        for c in &set.candidates {
            let v = at.get(&(d.name.as_str(), c.name.as_str())).ok_or_else(|| {
                Error::invalid(
                    MATRIX_LOG,
                    format!("cell ({}, {})", d.name, c.name),
                    "not scored yet: run `mpcfolio meta run` to finish the matrix",
                )
            })?;
            row.push(*v);
        }
        rows.push(row);
    }
    PerformanceMatrix::new(
        plan.datasets.iter().map(|d| d.name.clone()).collect(),
        set.candidates
            .iter()
            .map(|c| Candidate {
                name: c.name.clone(),
                config: Some(c.config.to_json()),
            })
            .collect(),
        rows,
    )
}

/// The matrix without the rows where every candidate failed (no finite score to normalise
/// by), and their names.
pub fn usable_rows(m: &PerformanceMatrix) -> Result<(PerformanceMatrix, Vec<String>)> {
    let keep: Vec<usize> = (0..m.n_datasets())
        .filter(|&d| m.row(d).iter().any(|v| v.is_finite()))
        .collect();
    let dropped = (0..m.n_datasets())
        .filter(|d| !keep.contains(d))
        .map(|d| m.datasets()[d].clone())
        .collect();
    let usable = PerformanceMatrix::new(
        keep.iter().map(|&d| m.datasets()[d].clone()).collect(),
        m.candidates().to_vec(),
        keep.iter().map(|&d| m.row(d).to_vec()).collect(),
    )?;
    Ok((usable, dropped))
}

fn matrix_csv(m: &PerformanceMatrix) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let bad = |e: csv::Error| Error::invalid(MATRIX_CSV, "csv", e.to_string());
    let header = std::iter::once("dataset").chain(m.candidates().iter().map(|c| c.name.as_str()));
    w.write_record(header).map_err(bad)?;
    for (d, name) in m.datasets().iter().enumerate() {
        // Shortest round-trip form: the CSV reads back to the same f64.
        let cells = m.row(d).iter().map(|&v| {
            if v.is_finite() {
                format!("{v:?}")
            } else {
                "failed".to_string()
            }
        });
        w.write_record(std::iter::once(name.clone()).chain(cells))
            .map_err(bad)?;
    }
    w.into_inner()
        .map_err(|e| Error::invalid(MATRIX_CSV, "csv", e.to_string()))
}

/// What a portfolio built here records of its META directory: the budget asked for and the
/// budget each dataset's tuning actually spent.
fn provenance(
    plan: &MetaPlan,
    records: &[CandidateRecord],
    set: &CandidateSet,
) -> serde_json::Value {
    serde_json::json!({
        "plan": {
            "budget": plan.budget,
            "folds": plan.folds,
            "horizon": plan.horizon,
            "seed": plan.seed,
            "timeout_s": plan.timeout_s,
            "classes": plan.classes,
            "datasets": plan.datasets.iter().map(|d| serde_json::json!({"name": d.name, "hash": d.hash})).collect::<Vec<_>>(),
        },
        "spent": records.iter().map(|r| serde_json::json!({
            "dataset": r.name, "trials": r.trials, "spent_s": r.spent_s, "stopped_by": r.stopped_by,
        })).collect::<Vec<_>>(),
        "dropped_duplicates": set.dropped_duplicates,
    })
}
