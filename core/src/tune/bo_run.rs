//! The one Bayesian-optimisation loop every tuner runs. It owns the run directory: `run.json`
//! (the tuner's manifest), the lock, `proposals.jsonl` and `trials.jsonl`; it restores a resumed
//! run, keeps the executor full, records every finished trial before it awaits the next, and
//! picks the incumbent. A tuner supplies its manifest (what must match on resume) and an
//! [`Objective`] (the job of a configuration and the record of its result).

use super::jobs::{DataRef, Job, JobResult, Outcome};
use super::store::{DirLock, JsonLog};
use super::worker::Executor;
use crate::bo::optimizer::{BoOptimizer, Origin, Status, Trial};
use crate::fsutil::write_atomic_bytes;
use crate::space::Configuration;
use crate::{Error, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

/// A configuration as it was proposed (`proposals.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Proposal {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
}

/// A finished trial as a tuner logs it (`trials.jsonl`).
pub trait LoggedTrial: Serialize + DeserializeOwned + Clone {
    fn id(&self) -> u64;
    fn status(&self) -> Status;
    fn score(&self) -> Option<f64>;
    fn wall_s(&self) -> f64;
}

/// A tuner's `run.json`.
pub trait Manifest: Serialize + DeserializeOwned + Clone {
    /// The format tag this tuner writes.
    const FORMAT: &'static str;
    fn format(&self) -> &str;
    fn iterations(&self) -> usize;
    /// The first field that must match on resume and does not, as an error.
    fn check_resume(&self, asked: &Self, same: &Same) -> Result<()>;
    /// What `run.json` becomes when a resume asks for another number of iterations.
    fn extended(&self, asked: &Self) -> Self {
        let _ = self;
        asked.clone()
    }
}

/// Compares a field of the manifest on disk with the one asked for, for [`Manifest::check_resume`].
pub struct Same {
    context: String,
}

impl Same {
    pub fn text(&self, field: &str, started: String, asked: String) -> Result<()> {
        if started == asked {
            return Ok(());
        }
        Err(Error::invalid(
            &self.context,
            field,
            format!(
                "the run was started with {started}, this command asks for {asked}; resume with \
                 the same arguments"
            ),
        ))
    }

    /// Compares the JSON text of two values.
    pub fn json<T: Serialize>(&self, field: &str, started: &T, asked: &T) -> Result<()> {
        let text = |v: &T| serde_json::to_string(v).expect("serialises");
        self.text(field, text(started), text(asked))
    }
}

/// An open run directory, locked until dropped.
pub struct RunDir<R> {
    /// Canonical path of the directory.
    pub path: PathBuf,
    _lock: DirLock,
    proposals: JsonLog,
    trials: JsonLog,
    old_proposals: Vec<Proposal>,
    old_trials: Vec<R>,
}

impl<R: LoggedTrial> RunDir<R> {
    /// Creates the directory (or, with `resume`, reopens it) and takes its lock before anything
    /// is read or written. Returns the manifest found on disk when resuming: the tuner keeps the
    /// choices it recorded (e.g. an initial design sized by the first `--iters`).
    pub fn open<M: Manifest>(dir: &Path, resume: bool, manifest: &M) -> Result<(Self, Option<M>)> {
        Self::open_with_log(dir, resume, manifest, "trials.jsonl")
    }

    /// As [`RunDir::open`], with the finished trials logged in `trials_file`.
    pub fn open_with_log<M: Manifest>(
        dir: &Path,
        resume: bool,
        manifest: &M,
        trials_file: &str,
    ) -> Result<(Self, Option<M>)> {
        let run_path = dir.join("run.json");
        let context = run_path.display().to_string();
        let exists = run_path.exists();
        if exists && !resume {
            return Err(Error::invalid(
                &context,
                "resume",
                "this directory holds a run already: resume it to continue, or choose another \
                 run directory",
            ));
        }
        if !exists && resume && std::fs::read_dir(dir).is_ok_and(|mut d| d.next().is_some()) {
            return Err(Error::invalid(
                &context,
                "run",
                "missing: nothing to resume here",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let lock = DirLock::acquire(dir)?;
        let old = if exists {
            let text = std::fs::read_to_string(&run_path).map_err(|e| Error::io(&run_path, e))?;
            let old: M = serde_json::from_str(&text)
                .map_err(|e| Error::invalid(&context, "run", e.to_string()))?;
            if old.format() != M::FORMAT {
                return Err(Error::invalid(
                    &context,
                    "format",
                    format!(
                        "`{}` is not a run of this kind ({})",
                        old.format(),
                        M::FORMAT
                    ),
                ));
            }
            old.check_resume(manifest, &Same { context })?;
            if old.iterations() != manifest.iterations() {
                write_json(&run_path, &old.extended(manifest))?;
            }
            Some(old)
        } else {
            None
        };
        let (proposals, old_proposals) = JsonLog::open::<Proposal>(&dir.join("proposals.jsonl"))?;
        let (trials, old_trials) = JsonLog::open::<R>(&dir.join(trials_file))?;
        if !exists {
            // Written last: its presence marks a complete directory.
            write_json(&run_path, manifest)?;
        }
        let path = std::fs::canonicalize(dir).map_err(|e| Error::io(dir, e))?;
        Ok((
            RunDir {
                path,
                _lock: lock,
                proposals,
                trials,
                old_proposals,
                old_trials,
            },
            old,
        ))
    }
}

/// What a tuner evaluates.
pub trait Objective {
    type Record: LoggedTrial;
    /// The unit of work that scores `trial`'s configuration.
    fn job(&self, trial: &Trial) -> Result<Job>;
    /// The trial's record from its unit's result.
    fn record(&self, trial: &Trial, result: JobResult) -> Result<Self::Record>;
}

/// When a run stops proposing.
#[derive(Clone, Copy, Debug)]
pub struct Budget {
    pub iterations: usize,
    /// Stop once the finished trials' wall times sum to this (compute time, so the budget does
    /// not depend on `--jobs` and survives a resume).
    pub seconds: Option<f64>,
}

/// What the host sees after each finished trial.
pub struct TrialProgress<'a, R> {
    pub finished: usize,
    pub total: usize,
    pub last: &'a R,
    pub incumbent: Option<&'a R>,
}

/// A finished loop.
pub struct Finished<R> {
    /// Every trial, by id.
    pub records: Vec<R>,
    pub best: R,
    /// Trials found on disk when the run was resumed.
    pub resumed: usize,
}

/// Runs BO until `budget` is spent (or a small space is used up): proposals are logged before
/// they are submitted, each result is logged before the next is awaited, and the proposals of
/// a resumed run whose results were lost are evaluated again first.
pub fn run_bo<O: Objective>(
    run: &mut RunDir<O::Record>,
    opt: &mut BoOptimizer,
    budget: Budget,
    objective: &O,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(TrialProgress<O::Record>),
) -> Result<Finished<O::Record>> {
    let (mut records, mut requeue) = restore(run, opt)?;
    let resumed = records.len();
    let total = budget.iterations;
    let mut asked = opt.trials().len();
    let mut exhausted = false;
    let over_budget = |records: &BTreeMap<u64, O::Record>| {
        budget
            .seconds
            .is_some_and(|s| records.values().map(LoggedTrial::wall_s).sum::<f64>() >= s)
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
                    run.proposals.append(&Proposal {
                        id: t.id,
                        config: t.config.clone(),
                        origin: t.origin,
                    })?;
                    asked += 1;
                    t
                }
            };
            executor.submit(objective.job(&trial)?)?;
        }
        if executor.running() == 0 {
            break;
        }
        let result = executor.wait()?;
        let id = result.id;
        let trial = opt.trials().get(id as usize).cloned().ok_or_else(|| {
            Error::invalid(
                "tuner",
                format!("trial {id}"),
                "a result for an unknown trial",
            )
        })?;
        let record = objective.record(&trial, result)?;
        opt.tell(id, record.status(), record.score())?;
        run.trials.append(&record)?;
        records.insert(id, record);
        progress(TrialProgress {
            finished: records.len(),
            total,
            last: &records[&id],
            incumbent: best(records.values()),
        });
    }
    let records: Vec<O::Record> = records.into_values().collect();
    let best = best(records.iter()).cloned().ok_or_else(|| {
        Error::nothing_succeeded(
            run.path.display().to_string(),
            "trials",
            format!(
                "none of the {} trials succeeded; see trials.jsonl for their messages",
                records.len()
            ),
        )
    })?;
    Ok(Finished {
        records,
        best,
        resumed,
    })
}

/// As [`run_bo`] for units too large for one job (a co-design's design, whose inner tuning
/// uses the executor itself): one trial at a time, scored by `eval` in this process. Proposals
/// are logged before `eval` runs, so a resumed run evaluates a lost one again first (and `eval`
/// can resume its own work for it).
pub fn run_bo_serial<R: LoggedTrial>(
    run: &mut RunDir<R>,
    opt: &mut BoOptimizer,
    iterations: usize,
    eval: &mut dyn FnMut(&Trial) -> Result<R>,
    progress: &mut dyn FnMut(TrialProgress<R>),
) -> Result<Finished<R>> {
    let (mut records, mut requeue) = restore(run, opt)?;
    let resumed = records.len();
    while records.len() < iterations {
        let trial = match requeue.pop_front() {
            Some(t) => t,
            None => {
                let Some(t) = opt.try_ask()? else { break };
                run.proposals.append(&Proposal {
                    id: t.id,
                    config: t.config.clone(),
                    origin: t.origin,
                })?;
                t
            }
        };
        let record = eval(&trial)?;
        opt.tell(trial.id, record.status(), record.score())?;
        run.trials.append(&record)?;
        let id = trial.id;
        records.insert(id, record);
        progress(TrialProgress {
            finished: records.len(),
            total: iterations,
            last: &records[&id],
            incumbent: best(records.values()),
        });
    }
    let records: Vec<R> = records.into_values().collect();
    let best = best(records.iter()).cloned().ok_or_else(|| {
        Error::nothing_succeeded(
            run.path.display().to_string(),
            "trials",
            format!("none of the {} trials succeeded", records.len()),
        )
    })?;
    Ok(Finished {
        records,
        best,
        resumed,
    })
}

/// Rebuilds the optimizer from the run's logs: every proposal restored in order, every
/// finished trial told. Returns the finished records by id and the proposals whose result was
/// lost with the last run.
fn restore<R: LoggedTrial>(
    run: &mut RunDir<R>,
    opt: &mut BoOptimizer,
) -> Result<(BTreeMap<u64, R>, VecDeque<Trial>)> {
    let at = |file: &Path, i: usize, e: Error| {
        Error::invalid(
            file.display().to_string(),
            format!("line {}", i + 1),
            e.to_string(),
        )
    };
    for (i, p) in std::mem::take(&mut run.old_proposals).iter().enumerate() {
        opt.restore_proposal(p.id, &p.config, p.origin)
            .map_err(|e| at(run.proposals.path(), i, e))?;
    }
    let mut records = BTreeMap::new();
    for (i, t) in std::mem::take(&mut run.old_trials).into_iter().enumerate() {
        opt.tell(t.id(), t.status(), t.score())
            .map_err(|e| at(run.trials.path(), i, e))?;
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

/// The incumbent: the lowest score among the successes, the earlier trial on a tie.
pub fn best<'a, R: LoggedTrial>(records: impl Iterator<Item = &'a R>) -> Option<&'a R> {
    records
        .filter(|r| r.status() == Status::Success)
        .min_by(|a, b| {
            let score = |r: &R| r.score().unwrap_or(f64::INFINITY);
            score(a).total_cmp(&score(b)).then(a.id().cmp(&b.id()))
        })
}

/// The best score so far after each trial, in order (`None` until the first finite score).
pub fn best_so_far(scores: impl Iterator<Item = Option<f64>>) -> Vec<Option<f64>> {
    let mut best = f64::INFINITY;
    scores
        .map(|s| {
            if let Some(s) = s.filter(|s| s.is_finite()) {
                best = best.min(s);
            }
            best.is_finite().then_some(best)
        })
        .collect()
}

/// Seconds of trial time spent: the sum of the finished trials' wall times.
pub fn time_spent<'a, R: LoggedTrial + 'a>(trials: impl IntoIterator<Item = &'a R>) -> f64 {
    trials.into_iter().map(LoggedTrial::wall_s).sum()
}

/// Fits a model class's configuration on `data` into `out` through the executor (the
/// incumbent's refit); the error is the unit's message.
pub fn refit(
    executor: &mut dyn Executor,
    class: &str,
    config: Configuration,
    data: DataRef,
    seed: u64,
    out: &Path,
) -> Result<std::result::Result<(), String>> {
    executor.submit(Job::Fit {
        id: u64::MAX,
        class: class.to_string(),
        config,
        data,
        seed,
        out: out.to_path_buf(),
    })?;
    Ok(match executor.wait()?.outcome {
        Outcome::Failed { message, .. } => Err(message),
        _ => Ok(()),
    })
}

pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic_bytes(path, &serde_json::to_vec_pretty(value).expect("serialises"))
}

pub fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::invalid(path.display().to_string(), "contents", e.to_string()))
}
