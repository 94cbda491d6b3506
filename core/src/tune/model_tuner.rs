//! Model tuning: Bayesian optimisation over the AutoSelect space (or a subset of classes), each
//! configuration scored by cross-validation in an isolated worker, every finished trial on disk
//! before the next result is awaited, and `--resume` continuing a run without repeating or
//! losing a trial.
//!
//! Run directory:
//! - `run.json`: what was asked (data path and hash, classes and versions, protocol, seed,
//!   iterations, initial design), the space, and the mpcfolio version;
//! - `proposals.jsonl`: each configuration as it was proposed (id, config, origin);
//! - `trials.jsonl`: one line per finished trial (config, score, folds, status, message,
//!   wall time, worker);
//! - `incumbent.json`, `model.json` (the incumbent retrained on all data) and `report.md`.

use super::autoselect::{self, autoselect_space};
use super::evaluate::Protocol;
use super::model_file::model_path;
use super::model_file::ModelFile;
use super::store::{DirLock, JsonLog};
use super::worker::{DataRef, Executor, Job, JobResult, Outcome};
use crate::bo::optimizer::{BoOptimizer, InitialDesign, Origin, Settings, Status, Trial};
use crate::data::Dataset;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::{ModelClass, Registry};
use crate::space::{ConfigSpace, Configuration};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub const RUN_FORMAT: &str = "mpcfolio-model-tuning";

/// What a tuning run was asked to do. Everything but `iterations` must match on `--resume`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelTuningSpec {
    pub iterations: usize,
    pub classes: Vec<String>,
    pub protocol: Protocol,
    pub horizon: usize,
    pub seed: u64,
    pub initial_design: InitialDesign,
    /// Where the initial design's members came from, if a portfolio.
    pub portfolio: Option<String>,
    /// Stop proposing once the finished trials' wall times sum to this many seconds (compute
    /// time, so the budget does not depend on `--jobs` and survives a resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_budget_s: Option<f64>,
    /// Retrain the incumbent on all data and write `model.json` at the end (the meta pipeline
    /// needs only the incumbent's configuration).
    #[serde(default = "yes")]
    pub retrain: bool,
}

fn yes() -> bool {
    true
}

impl ModelTuningSpec {
    /// A cold-started (Sobol) spec with the defaults of `tune model`.
    pub fn sobol(
        space: &ConfigSpace,
        classes: &[String],
        iterations: usize,
        protocol: Protocol,
        seed: u64,
    ) -> Self {
        ModelTuningSpec {
            iterations,
            classes: classes.to_vec(),
            protocol,
            horizon: 1,
            seed,
            initial_design: InitialDesign::smac_sobol(space, iterations),
            portfolio: None,
            time_budget_s: None,
            retrain: true,
        }
    }
}

/// Seconds of trial time spent: the sum of the finished trials' wall times.
pub fn time_spent<'a>(trials: impl IntoIterator<Item = &'a TrialRecord>) -> f64 {
    trials.into_iter().map(|t| t.wall_s).sum()
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassInfo {
    pub name: String,
    pub version: String,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelRunManifest {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub data: DataRef,
    pub trajectories: usize,
    pub rows: usize,
    pub spec: ModelTuningSpec,
    pub classes: Vec<ClassInfo>,
    pub space: serde_json::Value,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    pub class: String,
    pub status: Status,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fold_scores: Vec<f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
    pub wall_s: f64,
    pub worker: u32,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Incumbent {
    pub trial: u64,
    pub config: Configuration,
    pub class: String,
    pub score: f64,
    /// The incumbent retrained on all data (absent when the run was asked not to retrain).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
}

/// What the host sees after each finished trial.
pub struct Progress<'a> {
    pub finished: usize,
    pub total: usize,
    pub last: &'a TrialRecord,
    pub incumbent: Option<&'a TrialRecord>,
}

pub struct Summary {
    pub trials: Vec<TrialRecord>,
    pub incumbent: Incumbent,
    pub model_path: Option<PathBuf>,
    /// Trials found on disk when the run was resumed.
    pub resumed: usize,
}

/// The classes of the reference's AutoSelect space (28 hyperparameters), in its order: what
/// `--models auto` tunes, and the space reference portfolios live in.
pub const AUTO_CLASSES: [&str; 5] = ["MLP", "ARX", "Koopman", "SINDy", "ApproximateGP"];

/// Resolves `--models`: `auto` (the reference's AutoSelect classes), `all` (every registered
/// class) or a list of names (case-insensitive).
pub fn select_classes(registry: &Registry, names: &[String]) -> Result<Vec<Arc<dyn ModelClass>>> {
    match names {
        [one] if one == "auto" => AUTO_CLASSES
            .iter()
            .map(|n| registry.model_class(n))
            .collect(),
        [one] if one == "all" => Ok(registry.model_classes().map(|(c, _)| c.clone()).collect()),
        _ => names.iter().map(|n| registry.model_class(n)).collect(),
    }
}

/// The members of a portfolio's configurations that fit `space`; the others are returned as
/// (index, reason) so the host can say which were skipped.
pub fn fit_portfolio(
    space: &ConfigSpace,
    members: &[serde_json::Value],
) -> (Vec<Configuration>, Vec<(usize, String)>) {
    let mut fit = Vec::new();
    let mut skipped = Vec::new();
    for (i, json) in members.iter().enumerate() {
        match space.configuration_from_json(json) {
            Ok(c) => fit.push(c),
            Err(e) => skipped.push((i, e.to_string())),
        }
    }
    (fit, skipped)
}

struct RunFiles {
    _lock: DirLock,
    proposals: JsonLog,
    trials: JsonLog,
    old_proposals: Vec<Proposal>,
    old_trials: Vec<TrialRecord>,
    /// The initial design the run was started with (its size may follow the first --iters).
    initial_design: InitialDesign,
}

/// Creates (or, with `resume`, reopens) the run directory and tunes until `spec.iterations`
/// trials have finished.
#[allow(clippy::too_many_arguments)]
pub fn tune_models(
    dir: &Path,
    resume: bool,
    spec: &ModelTuningSpec,
    classes: &[Arc<dyn ModelClass>],
    data: &Dataset,
    data_path: &Path,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Progress),
) -> Result<Summary> {
    if spec.iterations == 0 {
        return Err(Error::invalid(
            "tune model",
            "iterations",
            "must be at least 1, got 0",
        ));
    }
    let space = autoselect_space(classes)?;
    let data_ref = DataRef {
        path: std::fs::canonicalize(data_path).map_err(|e| Error::io(data_path, e))?,
        hash: data.content_hash(),
    };
    let manifest = ModelRunManifest {
        format: RUN_FORMAT.into(),
        version: 1,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        data: data_ref.clone(),
        trajectories: data.trajectories().len(),
        rows: data.total_steps(),
        spec: spec.clone(),
        classes: classes
            .iter()
            .map(|c| ClassInfo {
                name: c.name().into(),
                version: c.version().into(),
            })
            .collect(),
        space: space.to_json(),
    };
    let RunFiles {
        _lock,
        mut proposals,
        mut trials,
        old_proposals,
        old_trials,
        initial_design,
    } = open_run(dir, resume, &manifest)?;

    let settings = Settings::new(spec.seed, initial_design);
    let mut opt = BoOptimizer::new(space, settings)?;
    let (records, mut requeue) =
        restore_run(&mut opt, &proposals, &old_proposals, &trials, old_trials)?;
    let mut records: BTreeMap<u64, TrialRecord> = records;
    let resumed = records.len();

    let total = spec.iterations;
    let mut asked = opt.trials().len();
    let mut exhausted = false;
    let over_budget = |records: &BTreeMap<u64, TrialRecord>| {
        spec.time_budget_s
            .is_some_and(|budget| time_spent(records.values()) >= budget)
    };
    while records.len() < total {
        while executor.running() < executor.capacity()
            && ((asked < total && !exhausted && !over_budget(&records)) || !requeue.is_empty())
        {
            let trial = match requeue.pop_front() {
                Some(t) => t,
                None => {
                    let Some(t) = opt.try_ask()? else {
                        // A small space is used up: every configuration has been proposed.
                        exhausted = true;
                        break;
                    };
                    proposals.append(&Proposal {
                        id: t.id,
                        config: t.config.clone(),
                        origin: t.origin,
                    })?;
                    asked += 1;
                    t
                }
            };
            let (class, own) = autoselect::split(&trial.config)?;
            executor.submit(Job::Evaluate {
                id: trial.id,
                class: class.to_string(),
                config: own,
                data: data_ref.clone(),
                protocol: spec.protocol,
                horizon: spec.horizon,
                seed: spec.seed,
            })?;
        }
        if executor.running() == 0 {
            break;
        }
        let result = executor.wait()?;
        let record = record_of(&opt, &result)?;
        opt.tell(record.id, record.status, record.score)?;
        trials.append(&record)?;
        records.insert(record.id, record);
        let last = &records[&result.id];
        let incumbent = best(records.values());
        progress(Progress {
            finished: records.len(),
            total,
            last,
            incumbent,
        });
    }

    let all: Vec<TrialRecord> = records.into_values().collect();
    let best = best(all.iter()).cloned().ok_or_else(|| {
        Error::nothing_succeeded(
            dir.display().to_string(),
            "trials",
            format!(
                "none of the {} trials succeeded; see trials.jsonl for their messages",
                all.len()
            ),
        )
    })?;
    let model_path = if spec.retrain {
        let model_path = dir.join("model.json");
        let (class, own) = autoselect::split(&best.config)?;
        executor.submit(Job::Fit {
            id: u64::MAX,
            class: class.to_string(),
            config: own,
            data: data_ref,
            seed: spec.seed,
            out: model_path.clone(),
        })?;
        let fitted = executor.wait()?;
        if let Outcome::Failed { message, .. } = fitted.outcome {
            return Err(Error::invalid(
                dir.display().to_string(),
                "model.json",
                format!(
                    "retraining the incumbent (trial {}) on all data failed: {message}",
                    best.id
                ),
            ));
        }
        Some(model_path)
    } else {
        None
    };
    let incumbent = Incumbent {
        trial: best.id,
        config: best.config.clone(),
        class: best.class.clone(),
        score: best.score.expect("the incumbent succeeded"),
        model: model_path.as_ref().map(|_| "model.json".to_string()),
    };
    write_atomic_bytes(
        &dir.join("incumbent.json"),
        &serde_json::to_vec_pretty(&incumbent).expect("serialises"),
    )?;
    write_atomic_bytes(
        &dir.join("report.md"),
        report(&manifest, &all, &incumbent).as_bytes(),
    )?;
    Ok(Summary {
        trials: all,
        incumbent,
        model_path,
        resumed,
    })
}

/// The incumbent of a run's trials: the lowest score among the successes, the earlier trial on
/// a tie.
pub fn best<'a>(records: impl Iterator<Item = &'a TrialRecord>) -> Option<&'a TrialRecord> {
    records
        .filter(|r| r.status == Status::Success)
        .min_by(|a, b| {
            a.score
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.score.unwrap_or(f64::INFINITY))
                .then(a.id.cmp(&b.id))
        })
}

fn record_of(opt: &BoOptimizer, result: &JobResult) -> Result<TrialRecord> {
    let trial = opt.trials().get(result.id as usize).ok_or_else(|| {
        Error::invalid(
            "tuner",
            format!("trial {}", result.id),
            "a result for an unknown trial",
        )
    })?;
    let class = autoselect::split(&trial.config)?.0.to_string();
    let (status, score, fold_scores, message) = result.outcome.as_score();
    Ok(TrialRecord {
        id: result.id,
        config: trial.config.clone(),
        origin: trial.origin,
        class,
        status,
        score,
        fold_scores,
        message,
        wall_s: result.wall_s,
        worker: result.worker,
    })
}

fn open_run(dir: &Path, resume: bool, manifest: &ModelRunManifest) -> Result<RunFiles> {
    let run_path = dir.join("run.json");
    let context = run_path.display().to_string();
    let mut initial_design = manifest.spec.initial_design.clone();
    if run_path.exists() {
        if !resume {
            return Err(Error::invalid(
                &context,
                "resume",
                "this directory holds a run already: resume it to continue, or choose another run directory",
            ));
        }
        let text = std::fs::read_to_string(&run_path).map_err(|e| Error::io(&run_path, e))?;
        let old: ModelRunManifest = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(&context, "run", e.to_string()))?;
        let same = |field: &str, a: String, b: String| -> Result<()> {
            if a == b {
                Ok(())
            } else {
                Err(Error::invalid(
                    &context,
                    field,
                    format!("the run was started with {a}, this command asks for {b}; resume with the same arguments"),
                ))
            }
        };
        let json = |v: serde_json::Result<serde_json::Value>| v.expect("serialises").to_string();
        same(
            "data.hash",
            old.data.hash.clone(),
            manifest.data.hash.clone(),
        )?;
        same(
            "classes",
            json(serde_json::to_value(&old.classes)),
            json(serde_json::to_value(&manifest.classes)),
        )?;
        same(
            "protocol",
            json(serde_json::to_value(old.spec.protocol)),
            json(serde_json::to_value(manifest.spec.protocol)),
        )?;
        same(
            "horizon",
            old.spec.horizon.to_string(),
            manifest.spec.horizon.to_string(),
        )?;
        same(
            "seed",
            old.spec.seed.to_string(),
            manifest.spec.seed.to_string(),
        )?;
        // The same kind of design; a Sobol or random design keeps the size it started with.
        let kind = |d: &InitialDesign| match d {
            InitialDesign::Sobol { .. } => "sobol".to_string(),
            InitialDesign::Random { .. } => "random".to_string(),
            other => serde_json::to_string(other).expect("serialises"),
        };
        same(
            "initial_design",
            kind(&old.spec.initial_design),
            kind(&manifest.spec.initial_design),
        )?;
        // A larger --iters extends the run: record the new target.
        if old.spec.iterations != manifest.spec.iterations {
            let mut updated = manifest.clone();
            updated.spec.initial_design = old.spec.initial_design.clone();
            write_atomic_bytes(
                &run_path,
                &serde_json::to_vec_pretty(&updated).expect("serialises"),
            )?;
        }
        initial_design = old.spec.initial_design;
    } else {
        if resume
            && dir.exists()
            && std::fs::read_dir(dir)
                .map(|mut d| d.next().is_some())
                .unwrap_or(false)
        {
            return Err(Error::invalid(
                &context,
                "run",
                "missing: nothing to resume here",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let lock = DirLock::acquire(dir)?;
    let (proposals, old_proposals) = JsonLog::open::<Proposal>(&dir.join("proposals.jsonl"))?;
    let (trials, old_trials) = JsonLog::open::<TrialRecord>(&dir.join("trials.jsonl"))?;
    if !run_path.exists() {
        // Written last: its presence marks a complete directory.
        write_atomic_bytes(
            &run_path,
            &serde_json::to_vec_pretty(manifest).expect("serialises"),
        )?;
    }
    Ok(RunFiles {
        _lock: lock,
        proposals,
        trials,
        old_proposals,
        old_trials,
        initial_design,
    })
}

fn report(manifest: &ModelRunManifest, trials: &[TrialRecord], incumbent: &Incumbent) -> String {
    let mut out = String::new();
    let spec = &manifest.spec;
    out.push_str("# Model tuning report\n\n");
    out.push_str(&format!(
        "- data: `{}` ({} trajectories, {} rows, hash {})\n- protocol: {:?}, horizon {}, seed {}\n- classes: {}\n- trials: {}\n\n",
        manifest.data.path.display(),
        manifest.trajectories,
        manifest.rows,
        &manifest.data.hash[..16],
        spec.protocol,
        spec.horizon,
        spec.seed,
        manifest.classes.iter().map(|c| format!("{} {}", c.name, c.version)).collect::<Vec<_>>().join(", "),
        trials.len()
    ));
    out.push_str(&format!(
        "**Incumbent**: trial {} ({}), score {:.6}\n\n```json\n{}\n```\n\n",
        incumbent.trial,
        incumbent.class,
        incumbent.score,
        serde_json::to_string_pretty(&incumbent.config).expect("serialises")
    ));
    out.push_str("| class | trials | succeeded | best score |\n|---|---|---|---|\n");
    let mut by_class: BTreeMap<&str, (usize, usize, f64)> = BTreeMap::new();
    for t in trials {
        let e = by_class.entry(&t.class).or_insert((0, 0, f64::INFINITY));
        e.0 += 1;
        if let Some(s) = t.score {
            e.1 += 1;
            e.2 = e.2.min(s);
        }
    }
    for (class, (n, ok, b)) in by_class {
        out.push_str(&format!("| {class} | {n} | {ok} | {b:.6} |\n"));
    }
    out.push_str("\nBest score so far by trial: ");
    let mut best = f64::INFINITY;
    let curve: Vec<String> = trials
        .iter()
        .map(|t| {
            best = best.min(t.score.unwrap_or(f64::INFINITY));
            format!("{best:.4}")
        })
        .collect();
    out.push_str(&curve.join(" "));
    out.push('\n');
    out
}

/// A finished trial as a tuner logs it.
pub(crate) trait LoggedTrial {
    fn id(&self) -> u64;
    fn status(&self) -> Status;
    fn score(&self) -> Option<f64>;
}

impl LoggedTrial for TrialRecord {
    fn id(&self) -> u64 {
        self.id
    }
    fn status(&self) -> Status {
        self.status
    }
    fn score(&self) -> Option<f64> {
        self.score
    }
}

/// Rebuilds the optimizer from a run's logs: every proposal restored in order, every finished
/// trial told. Returns the finished records by id and the proposals whose result was lost with
/// the last run, to be evaluated again first.
pub(crate) fn restore_run<R: LoggedTrial>(
    opt: &mut BoOptimizer,
    proposals: &JsonLog,
    old_proposals: &[Proposal],
    trials: &JsonLog,
    old_trials: Vec<R>,
) -> Result<(BTreeMap<u64, R>, VecDeque<Trial>)> {
    let at = |file: &Path, i: usize, e: Error| {
        Error::invalid(
            file.display().to_string(),
            format!("line {}", i + 1),
            e.to_string(),
        )
    };
    for (i, p) in old_proposals.iter().enumerate() {
        opt.restore_proposal(p.id, &p.config, p.origin)
            .map_err(|e| at(proposals.path(), i, e))?;
    }
    let mut records = BTreeMap::new();
    for (i, t) in old_trials.into_iter().enumerate() {
        opt.tell(t.id(), t.status(), t.score())
            .map_err(|e| at(trials.path(), i, e))?;
        records.insert(t.id(), t);
    }
    let requeue = opt
        .trials()
        .iter()
        .filter(|t| t.is_pending())
        .cloned()
        .collect();
    Ok((records, requeue))
}

/// The saved model of a run directory or file, checked against the data's system.
pub fn load_model(
    registry: &Registry,
    path: &Path,
    data: &Dataset,
) -> Result<(ModelFile, Box<dyn crate::plugin::Model>)> {
    let file_path = model_path(path);
    let file = ModelFile::read(&file_path)?;
    let model = file.load(registry, &file_path, Some(data.system()))?;
    Ok((file, model))
}
