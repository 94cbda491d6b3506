//! What a job does: the code each kind of unit runs, inside a worker process (`serve`) or in
//! this one (`InProcess`). Above the tuners, so that the executor layer below them knows none.

use super::control_tuner::evaluate_control;
use super::evaluate::evaluate;
use super::jobs::{ControlMeasurements, DataRef, Job, JobResult, Outcome};
use super::model_file::{ModelFile, FORMAT};
use super::worker::{Executor, TestFault, JOB_TIME_LIMIT_VAR};
use crate::bo::optimizer::Status;
use crate::data::{read_npz, Dataset};
use crate::plugin::Registry;
use crate::space::Configuration;
use crate::{Error, Result};
use std::io::{BufRead, Write};
use std::sync::Arc;
use std::time::Instant;

/// Runs one job in this process. Errors and panics of the plugin become `Failed` outcomes.
pub fn run_job(
    registry: &Registry,
    job: &Job,
    cache: &mut Option<(DataRef, Arc<Dataset>)>,
) -> Outcome {
    run_job_measured(registry, job, cache, None).0
}

fn write_model(
    model_class: &dyn crate::plugin::ModelClass,
    model: &dyn crate::plugin::Model,
    config: &Configuration,
    data: &Dataset,
    dataset_hash: String,
    seed: u64,
    out: &std::path::Path,
) -> Result<()> {
    ModelFile {
        format: FORMAT.into(),
        version: 1,
        class: model_class.name().to_string(),
        class_version: model_class.version().to_string(),
        config: config.clone(),
        system: data.system().clone(),
        dataset_hash,
        seed,
        parameters: model.parameters(),
    }
    .write(out)
}

/// As `run_job`, with a control evaluation's measurements; a control evaluation stops early,
/// timed out, when its episodes cannot end by `deadline`.
pub fn run_job_measured(
    registry: &Registry,
    job: &Job,
    cache: &mut Option<(DataRef, Arc<Dataset>)>,
    deadline: Option<Instant>,
) -> (Outcome, Option<ControlMeasurements>) {
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(
        || -> Result<(Outcome, Option<ControlMeasurements>)> {
            let Some(data_ref) = job.data() else {
                // Only a controller that plans with the simulator needs no data.
                return match job {
                    Job::Control(control) => {
                        Ok(evaluate_control(registry, control, None, deadline))
                    }
                    _ => unreachable!("model jobs carry their data"),
                };
            };
            let data = match cache {
                Some((r, d)) if r == data_ref => d.clone(),
                _ => {
                    let d = Arc::new(read_npz(&data_ref.path)?);
                    if d.content_hash() != data_ref.hash {
                        return Err(Error::invalid(
                            data_ref.path.display().to_string(),
                            "content",
                            "changed since the run started (its hash differs)",
                        ));
                    }
                    *cache = Some((data_ref.clone(), d.clone()));
                    d
                }
            };
            match job {
                Job::Evaluate {
                    class,
                    config,
                    protocol,
                    horizon,
                    seed,
                    ..
                } => {
                    let class = registry.model_class(class)?;
                    let e = evaluate(class.as_ref(), config, &data, protocol, *horizon, *seed)?;
                    Ok((
                        Outcome::Scored {
                            score: e.score,
                            fold_scores: e.fold_scores,
                        },
                        None,
                    ))
                }
                Job::Fit {
                    class,
                    config,
                    seed,
                    out,
                    ..
                } => {
                    let model_class = registry.model_class(class)?;
                    let config = &model_class.space().check(config)?;
                    let model = model_class.fit(&data, config, *seed)?;
                    write_model(
                        model_class.as_ref(),
                        model.as_ref(),
                        config,
                        &data,
                        data_ref.hash.clone(),
                        *seed,
                        out,
                    )?;
                    Ok((Outcome::Fitted { path: out.clone() }, None))
                }
                Job::FitSubset {
                    class,
                    config,
                    trajectories,
                    seed,
                    out,
                    ..
                } => {
                    let count = data.trajectories().len();
                    if let Some(bad) = trajectories.iter().find(|&&i| i >= count) {
                        return Err(Error::invalid(
                            data_ref.path.display().to_string(),
                            "trajectories",
                            format!("index {bad} is out of range (the data have {count})"),
                        ));
                    }
                    let subset = data.subset(trajectories);
                    let model_class = registry.model_class(class)?;
                    let config = &model_class.space().check(config)?;
                    let model = model_class.fit(&subset, config, *seed)?;
                    let hash = subset.content_hash();
                    write_model(
                        model_class.as_ref(),
                        model.as_ref(),
                        config,
                        &subset,
                        hash,
                        *seed,
                        out,
                    )?;
                    Ok((Outcome::Fitted { path: out.clone() }, None))
                }
                Job::Control(control) => {
                    Ok(evaluate_control(registry, control, Some(&data), deadline))
                }
            }
        },
    ));
    match outcome {
        Ok(Ok(o)) => o,
        Ok(Err(e)) => (
            Outcome::Failed {
                status: Status::Crashed,
                message: e.to_string(),
            },
            None,
        ),
        Err(panic) => (
            Outcome::Failed {
                status: Status::Crashed,
                message: format!("panicked: {}", panic_text(&panic)),
            },
            None,
        ),
    }
}

fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The per-job time limit its pool gave this worker ([`JOB_TIME_LIMIT_VAR`]), if any.
fn job_time_limit() -> Result<Option<std::time::Duration>> {
    match std::env::var(JOB_TIME_LIMIT_VAR) {
        Err(_) => Ok(None),
        Ok(text) => text
            .parse::<f64>()
            .ok()
            .filter(|s| s.is_finite() && *s > 0.0)
            .map(|s| Some(std::time::Duration::from_secs_f64(s)))
            .ok_or_else(|| {
                Error::invalid(
                    "worker",
                    JOB_TIME_LIMIT_VAR,
                    format!("{text:?} is not a positive number of seconds"),
                )
            }),
    }
}

/// The worker process's loop: one job per input line, one result per output line.
pub fn serve(registry: &Registry, input: impl BufRead, mut output: impl Write) -> Result<()> {
    let fault = TestFault::from_env()?;
    let time_limit = job_time_limit()?;
    let mut cache = None;
    for line in input.lines() {
        let line = line.map_err(|e| Error::io("<worker stdin>", e))?;
        if line.trim().is_empty() {
            continue;
        }
        let job: Job = serde_json::from_str(&line).map_err(|e| {
            Error::invalid("worker", "job", format!("unreadable job ({e}): {line}"))
        })?;
        if let Some(fault) = &fault {
            fault.inject(&job);
        }
        let started = Instant::now();
        let deadline = time_limit.map(|limit| started + limit);
        let (outcome, control) = run_job_measured(registry, &job, &mut cache, deadline);
        let result = JobResult {
            id: job.id(),
            outcome,
            wall_s: started.elapsed().as_secs_f64(),
            worker: std::process::id(),
            control,
        };
        let mut text = serde_json::to_string(&result).expect("results serialise");
        text.push('\n');
        output
            .write_all(text.as_bytes())
            .and_then(|()| output.flush())
            .map_err(|e| Error::io("<worker stdout>", e))?;
    }
    Ok(())
}

/// Runs each job to completion inside `submit`: no isolation and no time limit.
pub struct InProcess<'a> {
    registry: &'a Registry,
    done: std::collections::VecDeque<JobResult>,
    cache: Option<(DataRef, Arc<Dataset>)>,
}

impl<'a> InProcess<'a> {
    pub fn new(registry: &'a Registry) -> Self {
        InProcess {
            registry,
            done: Default::default(),
            cache: None,
        }
    }
}

impl Executor for InProcess<'_> {
    fn capacity(&self) -> usize {
        1
    }
    fn submit(&mut self, job: Job) -> Result<()> {
        let started = Instant::now();
        let (outcome, control) = run_job_measured(self.registry, &job, &mut self.cache, None);
        self.done.push_back(JobResult {
            id: job.id(),
            outcome,
            wall_s: started.elapsed().as_secs_f64(),
            worker: 0,
            control,
        });
        Ok(())
    }
    fn wait(&mut self) -> Result<JobResult> {
        self.done
            .pop_front()
            .ok_or_else(|| Error::invalid("executor", "wait", "no job is running"))
    }
    fn running(&self) -> usize {
        self.done.len()
    }
}
