//! Trial isolation: every evaluation runs in a worker process with a time limit, so a model that
//! hangs, aborts or is killed by a signal becomes a failed trial, not the end of the run.
//!
//! Workers are long-lived: the host starts `jobs` of them (its own binary, `mpcfolio worker`),
//! sends one JSON job per line on stdin and reads one JSON result per line on stdout. A worker
//! that times out is killed and replaced; one that dies is replaced on the next job. Keeping
//! workers alive (with the dataset loaded once per worker) keeps the fixed cost of a trial to
//! one line of JSON each way.

use super::control_tuner::{evaluate_control, ControlJob, ControlMeasurements};
use super::evaluate::{evaluate, Protocol};
use super::model_file::{ModelFile, FORMAT};
use crate::bo::optimizer::Status;
use crate::data::{read_npz, Dataset};
use crate::plugin::Registry;
use crate::space::Configuration;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataRef {
    pub path: PathBuf,
    /// The content hash the host saw; a worker refuses data that changed since.
    pub hash: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "job")]
pub enum Job {
    /// Score a configuration under a protocol.
    Evaluate {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        protocol: Protocol,
        horizon: usize,
        seed: u64,
    },
    /// Fit on all the data and write a model file.
    Fit {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        seed: u64,
        out: PathBuf,
    },
    /// Fit on the trajectories at these indices (repeats allowed: a bootstrap resample) and
    /// write a model file.
    FitSubset {
        id: u64,
        class: String,
        config: Configuration,
        data: DataRef,
        trajectories: Vec<usize>,
        seed: u64,
        out: PathBuf,
    },
    /// Score a controller configuration in closed loop (control tuning); the result carries
    /// `JobResult::control`.
    Control(ControlJob),
}

impl Job {
    pub fn id(&self) -> u64 {
        match self {
            Job::Evaluate { id, .. } | Job::Fit { id, .. } | Job::FitSubset { id, .. } => *id,
            Job::Control(c) => c.id,
        }
    }

    fn data(&self) -> &DataRef {
        match self {
            Job::Evaluate { data, .. } | Job::Fit { data, .. } | Job::FitSubset { data, .. } => {
                data
            }
            Job::Control(c) => &c.sysid,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome")]
pub enum Outcome {
    Scored { score: f64, fold_scores: Vec<f64> },
    Fitted { path: PathBuf },
    Failed { status: Status, message: String },
}

impl Outcome {
    /// An evaluation's outcome as a trial records it: status, score, fold scores and message. A
    /// non-finite score is a crashed evaluation.
    pub fn as_score(&self) -> (Status, Option<f64>, Vec<f64>, String) {
        match self {
            Outcome::Scored { score, fold_scores } if score.is_finite() => (
                Status::Success,
                Some(*score),
                fold_scores.clone(),
                String::new(),
            ),
            Outcome::Scored { score, .. } => (
                Status::Crashed,
                None,
                vec![],
                format!("non-finite score {score}"),
            ),
            Outcome::Failed { status, message } => (*status, None, vec![], message.clone()),
            Outcome::Fitted { .. } => (
                Status::Crashed,
                None,
                vec![],
                "a fit result for an evaluation".into(),
            ),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobResult {
    pub id: u64,
    pub outcome: Outcome,
    pub wall_s: f64,
    /// Process id of the worker that ran it (0 in process).
    pub worker: u32,
    /// What a control evaluation measured (its episodes), also when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control: Option<ControlMeasurements>,
}

/// Runs one job in this process. Errors and panics of the plugin become `Failed` outcomes.
pub fn run_job(
    registry: &Registry,
    job: &Job,
    cache: &mut Option<(DataRef, Arc<Dataset>)>,
) -> Outcome {
    run_job_measured(registry, job, cache).0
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

/// As `run_job`, with a control evaluation's measurements.
pub fn run_job_measured(
    registry: &Registry,
    job: &Job,
    cache: &mut Option<(DataRef, Arc<Dataset>)>,
) -> (Outcome, Option<ControlMeasurements>) {
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(
        || -> Result<(Outcome, Option<ControlMeasurements>)> {
            let data_ref = job.data();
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
                Job::Control(control) => Ok(evaluate_control(registry, control, &data)),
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

/// The worker process's loop: one job per input line, one result per output line.
pub fn serve(registry: &Registry, input: impl BufRead, mut output: impl Write) -> Result<()> {
    let fault = TestFault::from_env()?;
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
        let (outcome, control) = run_job_measured(registry, &job, &mut cache);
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

/// Checks what a pool of workers is asked for: at least one worker (`jobs`) and a time limit
/// per unit as [`time_limit`] (`timeout`, in seconds).
pub fn check_pool(jobs: usize, timeout_s: f64) -> Result<Duration> {
    if jobs == 0 {
        return Err(Error::invalid("workers", "jobs", "must be at least 1"));
    }
    time_limit(timeout_s, "timeout")
}

/// The variable of [`TestFault`].
pub const TEST_FAULT_VAR: &str = "MPCFOLIO_TEST_FAULT";

/// Fault injection for end-to-end tests, so that none depends on timing: with
/// `MPCFOLIO_TEST_FAULT=ACTION:KIND:IDS` a worker makes the jobs of that kind (`evaluate`,
/// `fit`, `control`) with those ids (`3`, `1,4` or `2..` for 2 and after) hang until their
/// time-out (`hang`) or die of a signal (`abort`), as a slow trial or a crash would. Unset, it
/// costs one environment lookup per worker.
#[derive(Clone, Debug, PartialEq)]
pub struct TestFault {
    hang: bool,
    kind: String,
    ids: Vec<u64>,
    from: Option<u64>,
}

impl TestFault {
    fn from_env() -> Result<Option<TestFault>> {
        match std::env::var(TEST_FAULT_VAR) {
            Ok(text) => TestFault::parse(&text).map(Some),
            Err(_) => Ok(None),
        }
    }

    pub fn parse(text: &str) -> Result<TestFault> {
        let bad = || {
            Error::invalid(
                TEST_FAULT_VAR,
                text,
                "expected ACTION:KIND:IDS, e.g. hang:evaluate:2.. or abort:control:0,3",
            )
        };
        let mut parts = text.splitn(3, ':');
        let (Some(action), Some(kind), Some(ids)) = (parts.next(), parts.next(), parts.next())
        else {
            return Err(bad());
        };
        let hang = match action {
            "hang" => true,
            "abort" => false,
            _ => return Err(bad()),
        };
        if !["evaluate", "fit", "control"].contains(&kind) {
            return Err(bad());
        }
        let (ids, from) = match ids.strip_suffix("..") {
            Some(from) => (Vec::new(), Some(from.parse().map_err(|_| bad())?)),
            None => (
                ids.split(',')
                    .map(|id| id.parse().map_err(|_| bad()))
                    .collect::<Result<_>>()?,
                None,
            ),
        };
        Ok(TestFault {
            hang,
            kind: kind.to_string(),
            ids,
            from,
        })
    }

    fn applies(&self, job: &Job) -> bool {
        let kind = match job {
            Job::Evaluate { .. } => "evaluate",
            Job::Fit { .. } | Job::FitSubset { .. } => "fit",
            Job::Control(_) => "control",
        };
        let id = job.id();
        kind == self.kind && (self.ids.contains(&id) || self.from.is_some_and(|from| id >= from))
    }

    fn inject(&self, job: &Job) {
        if !self.applies(job) {
            return;
        }
        if self.hang {
            loop {
                std::thread::sleep(Duration::from_secs(3600));
            }
        }
        std::process::abort();
    }
}

/// The longest time limit a unit may have: a week (past it, deadlines overflow the clock).
pub const MAX_TIME_LIMIT_S: f64 = 7.0 * 24.0 * 3600.0;

/// A unit's time limit from seconds: finite, above 0 and at most [`MAX_TIME_LIMIT_S`]; the
/// error names `field`.
pub fn time_limit(seconds: f64, field: &str) -> Result<Duration> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_TIME_LIMIT_S) {
        return Err(Error::invalid(
            "time limit",
            field,
            format!(
                "must be a number of seconds in (0, {MAX_TIME_LIMIT_S}] (a week), got {seconds}"
            ),
        ));
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// Where jobs run: worker processes, or this process (tests, debugging).
pub trait Executor {
    /// How many jobs may run at once.
    fn capacity(&self) -> usize;
    /// Starts a job; there must be fewer than `capacity` jobs running.
    fn submit(&mut self, job: Job) -> Result<()>;
    /// Blocks until a running job ends, or its time limit does.
    fn wait(&mut self) -> Result<JobResult>;
    fn running(&self) -> usize;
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
        let (outcome, control) = run_job_measured(self.registry, &job, &mut self.cache);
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

struct Running {
    job_id: u64,
    deadline: Instant,
    started: Instant,
}

struct Worker {
    child: Child,
    stdin: ChildStdin,
    running: Option<Running>,
}

/// A pool of worker processes, each started by `spawn` (the host's `mpcfolio worker`).
pub struct WorkerPool {
    spawn: Box<dyn Fn() -> Command + Send>,
    slots: Vec<Option<Worker>>,
    timeout: Duration,
    lines: Receiver<(usize, u32, Option<String>)>,
    sender: Sender<(usize, u32, Option<String>)>,
}

impl WorkerPool {
    pub fn new(
        jobs: usize,
        timeout: Duration,
        spawn: Box<dyn Fn() -> Command + Send>,
    ) -> Result<Self> {
        check_pool(jobs, timeout.as_secs_f64())?;
        let (sender, lines) = channel();
        Ok(WorkerPool {
            spawn,
            slots: (0..jobs).map(|_| None).collect(),
            timeout,
            lines,
            sender,
        })
    }

    fn start(&mut self, slot: usize) -> Result<()> {
        let mut command = (self.spawn)();
        command.stdin(Stdio::piped()).stdout(Stdio::piped());
        let mut child = command
            .spawn()
            .map_err(|e| Error::io(format!("{:?}", command.get_program()), e))?;
        let stdin = child.stdin.take().expect("piped stdin");
        let stdout = child.stdout.take().expect("piped stdout");
        let pid = child.id();
        let sender = self.sender.clone();
        // One reader thread per worker turns its lines into messages; None marks its end.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                match line {
                    Ok(l) => {
                        if sender.send((slot, pid, Some(l))).is_err() {
                            return;
                        }
                    }
                    Err(_) => break,
                }
            }
            let _ = sender.send((slot, pid, None));
        });
        self.slots[slot] = Some(Worker {
            child,
            stdin,
            running: None,
        });
        Ok(())
    }

    fn failed(
        id: u64,
        started: Instant,
        worker: u32,
        status: Status,
        message: String,
    ) -> JobResult {
        JobResult {
            id,
            outcome: Outcome::Failed { status, message },
            wall_s: started.elapsed().as_secs_f64(),
            worker,
            control: None,
        }
    }

    /// Ends a worker (killed if still alive) and describes how it ended.
    fn retire(&mut self, slot: usize, kill: bool) -> String {
        let Some(mut w) = self.slots[slot].take() else {
            return "worker gone".into();
        };
        if kill {
            let _ = w.child.kill();
        }
        match w.child.wait() {
            Ok(status) => {
                #[cfg(unix)]
                {
                    use std::os::unix::process::ExitStatusExt;
                    if let Some(signal) = status.signal() {
                        return format!("worker {} was killed by signal {signal}", w.child.id());
                    }
                }
                format!("worker {} exited with {status}", w.child.id())
            }
            Err(e) => format!("worker {}: {e}", w.child.id()),
        }
    }
}

impl Executor for WorkerPool {
    fn capacity(&self) -> usize {
        self.slots.len()
    }

    fn running(&self) -> usize {
        self.slots
            .iter()
            .filter(|w| w.as_ref().is_some_and(|w| w.running.is_some()))
            .count()
    }

    fn submit(&mut self, job: Job) -> Result<()> {
        let slot = self
            .slots
            .iter()
            .position(|w| w.as_ref().is_none_or(|w| w.running.is_none()))
            .ok_or_else(|| Error::invalid("worker pool", "submit", "every worker is busy"))?;
        if self.slots[slot].is_none() {
            self.start(slot)?;
        }
        let mut line = serde_json::to_string(&job).expect("jobs serialise");
        line.push('\n');
        let now = Instant::now();
        let worker = self.slots[slot].as_mut().expect("started");
        worker.running = Some(Running {
            job_id: job.id(),
            deadline: now + self.timeout,
            started: now,
        });
        if worker
            .stdin
            .write_all(line.as_bytes())
            .and_then(|()| worker.stdin.flush())
            .is_err()
        {
            // The worker died between jobs; its reader reports the end and `wait` records
            // the job as crashed.
        }
        Ok(())
    }

    fn wait(&mut self) -> Result<JobResult> {
        loop {
            let next_deadline = self
                .slots
                .iter()
                .filter_map(|w| {
                    w.as_ref()
                        .and_then(|w| w.running.as_ref())
                        .map(|r| r.deadline)
                })
                .min()
                .ok_or_else(|| Error::invalid("worker pool", "wait", "no job is running"))?;
            let wait = next_deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(wait) {
                Ok((slot, pid, line)) => {
                    // Messages from a worker already retired (e.g. after a time-out) are stale.
                    let current = self.slots[slot]
                        .as_ref()
                        .is_some_and(|w| w.child.id() == pid);
                    if !current {
                        continue;
                    }
                    let running = self.slots[slot].as_mut().and_then(|w| w.running.take());
                    match (line, running) {
                        (Some(text), Some(r)) => {
                            return Ok(match serde_json::from_str::<JobResult>(&text) {
                                Ok(result) if result.id == r.job_id => result,
                                _ => Self::failed(
                                    r.job_id,
                                    r.started,
                                    pid,
                                    Status::Crashed,
                                    format!("worker {pid} wrote an unreadable result: {text}"),
                                ),
                            });
                        }
                        (None, Some(r)) => {
                            let how = self.retire(slot, false);
                            return Ok(Self::failed(
                                r.job_id,
                                r.started,
                                pid,
                                Status::Crashed,
                                how,
                            ));
                        }
                        (None, None) => {
                            self.retire(slot, false);
                        }
                        (Some(_), None) => {}
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    let now = Instant::now();
                    let expired = self.slots.iter().position(|w| {
                        w.as_ref()
                            .and_then(|w| w.running.as_ref())
                            .is_some_and(|r| r.deadline <= now)
                    });
                    if let Some(slot) = expired {
                        let w = self.slots[slot].as_mut().expect("busy worker");
                        let r = w.running.take().expect("running job");
                        let pid = w.child.id();
                        self.retire(slot, true);
                        return Ok(Self::failed(
                            r.job_id,
                            r.started,
                            pid,
                            Status::Timeout,
                            format!(
                                "no result within {:.1} s; worker {pid} was killed",
                                self.timeout.as_secs_f64()
                            ),
                        ));
                    }
                }
                Err(RecvTimeoutError::Disconnected) => unreachable!("the pool holds a sender"),
            }
        }
    }
}

impl Drop for WorkerPool {
    fn drop(&mut self) {
        for slot in 0..self.slots.len() {
            if self.slots[slot].is_some() {
                self.retire(slot, true);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_faults_parse_and_pick_their_jobs() {
        let job = |id| Job::Evaluate {
            id,
            class: "ARX".into(),
            config: Configuration::with_capacity(0),
            data: DataRef {
                path: PathBuf::from("d.npz"),
                hash: String::new(),
            },
            protocol: Protocol::Holdout {
                fraction: 0.5,
                seed: 0,
            },
            horizon: 1,
            seed: 0,
        };
        let from = TestFault::parse("hang:evaluate:2..").unwrap();
        assert!(!from.applies(&job(1)) && from.applies(&job(2)) && from.applies(&job(9)));
        let listed = TestFault::parse("abort:evaluate:0,3").unwrap();
        assert!(listed.applies(&job(3)) && !listed.applies(&job(2)));
        assert!(!TestFault::parse("abort:control:0")
            .unwrap()
            .applies(&job(0)));
        for bad in [
            "hang",
            "hang:evaluate",
            "explode:evaluate:1",
            "hang:train:1",
            "hang:fit:x",
        ] {
            let e = TestFault::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with(TEST_FAULT_VAR), "{e}");
        }
    }
}
