//! Trial isolation: every evaluation runs in a worker process with a time limit, so a model that
//! hangs, aborts or is killed by a signal becomes a failed trial, not the end of the run.
//!
//! Workers are long-lived: the host starts `jobs` of them (its own binary, `mpcfolio worker`),
//! sends one JSON job per line on stdin and reads one JSON result per line on stdout. A worker
//! that times out is killed and replaced; one that dies is replaced on the next job. Keeping
//! workers alive (with the dataset loaded once per worker) keeps the fixed cost of a trial to
//! one line of JSON each way.

//!
//! This is the executor layer: it moves jobs and results (`super::jobs`) and knows no tuner;
//! what a job does is in `super::dispatch`.

pub use super::jobs::{DataRef, Job, JobResult, Outcome};
use crate::bo::optimizer::Status;
use crate::{Error, Result};
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::Arc;
use std::time::{Duration, Instant};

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

/// A worker process's time limit per job (seconds), set by the [`WorkerPool`] that starts it:
/// a control evaluation whose episodes cannot finish within it stops early as timed out
/// instead of running until the pool kills it.
pub const JOB_TIME_LIMIT_VAR: &str = "MPCFOLIO_JOB_TIME_LIMIT";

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
    pub(crate) fn from_env() -> Result<Option<TestFault>> {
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

    pub(crate) fn inject(&self, job: &Job) {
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
    /// A signal number a host's handler stores (0: none); `wait` then ends with
    /// `Error::Interrupted`, leaving the finished trials on disk.
    interrupt: Option<Arc<AtomicUsize>>,
}

/// How often `wait` looks at the interrupt flag.
const INTERRUPT_POLL: Duration = Duration::from_millis(100);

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
            interrupt: None,
        })
    }

    /// Ends `wait` with `Error::Interrupted` once `flag` holds a signal number (a host that
    /// keeps the process alive on Ctrl-C, such as the Python package, sets it).
    pub fn interrupt_on(mut self, flag: Arc<AtomicUsize>) -> Self {
        self.interrupt = Some(flag);
        self
    }

    fn start(&mut self, slot: usize) -> Result<()> {
        let mut command = (self.spawn)();
        command
            .env(JOB_TIME_LIMIT_VAR, self.timeout.as_secs_f64().to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped());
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
            let mut wait = next_deadline.saturating_duration_since(Instant::now());
            if let Some(flag) = &self.interrupt {
                let signal = flag.load(Ordering::Relaxed);
                if signal != 0 {
                    return Err(Error::Interrupted {
                        signal: signal as i32,
                        message: "the finished trials are on disk; resume the run".into(),
                    });
                }
                wait = wait.min(INTERRUPT_POLL);
            }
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
    use crate::space::Configuration;
    use crate::tune::evaluate::Protocol;
    use std::path::PathBuf;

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
