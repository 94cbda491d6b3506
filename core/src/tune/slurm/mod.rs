//! The Slurm executor: units of work go to Slurm as `sbatch --array` job arrays, each task runs
//! `mpcfolio worker --job-list LIST --index $SLURM_ARRAY_TASK_ID`, and results come back as
//! files in the run directory, which is the only state the driver and the tasks share.
//!
//! - Tiny units are batched, several to a task, so that Slurm's scheduling cost stays near 10 %
//!   of the compute (the batch size follows the measured overhead and unit times).
//! - The driver stays asynchronous: a result is handed to the tuner as soon as its file exists,
//!   and new units go out as task slots free (`--jobs` tasks in flight at most).
//! - A task that Slurm ends (time limit, cancel, node failure, preemption, a requeue) turns its
//!   unfinished units into failed trials with Slurm's state and reason; `retries` resubmits them
//!   first.
//! - A unit's key is its job's hash (`files::job_key`): a driver killed with -9 and restarted
//!   finds finished results by key, and adopts the tasks of its earlier life that are still
//!   queued or running (recorded in `slurm/submissions.jsonl`), so nothing is lost or duplicated.
//! - A signal (the host's `interrupted` flag) cancels this run's jobs with `scancel`; the run
//!   stays resumable.

pub mod commands;
pub mod files;
mod inbox;
mod probe;
pub mod task;

use self::commands::{FinalState, TaskState};
use self::files::{unix_now, JobDir};
use self::probe::Probe;
use crate::bo::optimizer::Status;
use crate::fsutil::write_atomic_bytes;
use crate::stats::try_median as median;
use crate::tune::store::JsonLog;
use crate::tune::worker::{Executor, Job, JobResult, Outcome};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the driver talks to Slurm for one run.
#[derive(Clone, Debug)]
pub struct SlurmSettings {
    /// The run directory; job files, task lists and logs go under `RUN/slurm/`.
    pub run_dir: PathBuf,
    /// Tasks in flight at most (`--jobs`; also the arrays' `%` throttle).
    pub jobs: usize,
    /// Each unit's own time limit inside its task (`--timeout`).
    pub timeout: Duration,
    /// Passed to `sbatch` after ours, so that they win (`--slurm-args`).
    pub slurm_args: Vec<String>,
    /// Resubmissions of a unit whose task Slurm ended (`--retries`).
    pub retries: u32,
    /// The mpcfolio binary the tasks run, and arguments before the command (a host other
    /// than the binary: `python -m mpcfolio`).
    pub exe: PathBuf,
    pub exe_args: Vec<String>,
    /// The tasks' working directory (the driver's), so relative paths mean the same.
    pub workdir: PathBuf,
    /// A signal number the host's handler stores (0: none).
    pub interrupted: Arc<AtomicUsize>,
    /// Units per task; `None` adapts it to the measured overhead.
    pub batch: Option<usize>,
    /// How long a task that ran out of units waits in its inbox for more (`--slurm-linger`;
    /// zero: tasks end with their list).
    pub linger: Duration,
}

/// Seconds a task may be gone from `squeue` before its missing results count as lost (a
/// shared file system may show a file late).
const GRACE_S: f64 = 3.0;
const SQUEUE_EVERY: Duration = Duration::from_secs(1);
const POLL: Duration = Duration::from_millis(20);
const MAX_BATCH: usize = 256;
/// Time a lingering task keeps in hand beyond its units' time-outs before it takes more.
const LINGER_MARGIN_S: f64 = 30.0;
/// The least time limit of a lingering task, in minutes.
const LINGER_TIME_MIN: u64 = 60;

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Submission {
    seq: usize,
    array_job: u64,
    list: PathBuf,
    /// The unit keys of each task, by task index.
    tasks: Vec<Vec<String>>,
    /// When `sbatch` was called (the start of the scheduling overhead).
    #[serde(default)]
    submitted_unix: f64,
    /// Units handed to a lingering task through its inbox (`tasks` holds them at the task's
    /// index), not an `sbatch`.
    #[serde(default)]
    inbox: bool,
    /// Whether the tasks linger for more units (`--slurm-linger` above zero).
    #[serde(default)]
    linger: bool,
}

struct Unit {
    key: String,
    job: Job,
    attempts: u32,
    submitted_unix: f64,
    /// Sent to a lingering task's inbox: its overhead runs to its own start.
    via_inbox: bool,
    /// The first of its task's list: its wait is the round trip's overhead (the others also
    /// wait for the units before them).
    first_in_list: bool,
}

struct Task {
    array_job: u64,
    index: usize,
    keys: Vec<String>,
    gone_since: Option<Instant>,
    /// Takes more units through its inbox once its own are done.
    lingers: bool,
    /// Seconds before its time limit, as `squeue` last said, and when.
    time_left: Option<(f64, Instant)>,
}

impl Task {
    fn id(&self) -> String {
        format!("{}_{}", self.array_job, self.index)
    }

    /// Done with its units and waiting in its inbox for more.
    fn idle(&self) -> bool {
        self.lingers && self.keys.is_empty()
    }
}

pub struct SlurmExecutor {
    settings: SlurmSettings,
    slurm_dir: PathBuf,
    files: JobDir,
    name: String,
    queued: VecDeque<Unit>,
    in_flight: HashMap<String, (Unit, String)>,
    tasks: HashMap<String, Task>,
    ready: VecDeque<JobResult>,
    /// Live tasks of an earlier driver of this run: key → (array job, task index, lingers).
    adoptable: HashMap<String, (u64, usize, bool)>,
    ledger: JsonLog,
    seq: usize,
    overheads: Vec<f64>,
    walls: Vec<f64>,
    last_squeue: Option<Instant>,
    /// When every unit in flight was last looked for (between, only each task's next one).
    last_scan: Option<Instant>,
    squeue_failures: u32,
    /// The shared-directory probe, until it is settled.
    probe: Option<Probe>,
    /// Whether the probe was sent: with the first unit, so that a driver refused by the run's
    /// lock has sent nothing.
    probe_sent: bool,
}

/// Is this a state in which a task may still write results?
fn is_active(state: &str) -> bool {
    matches!(
        state,
        "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING" | "SUSPENDED" | "RESIZING"
    )
}

impl SlurmExecutor {
    /// Checks that Slurm answers and adopts what an earlier driver of this run left queued or
    /// running. The probe that must show its tasks see the run directory goes with the first
    /// unit (settled while the first units run).
    pub fn new(settings: SlurmSettings) -> Result<Self> {
        commands::preflight()?;
        let slurm_dir = settings.run_dir.join("slurm");
        for dir in [slurm_dir.join("jobs"), slurm_dir.join("logs")] {
            std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        }
        let tag = run_tag(&slurm_dir)?;
        let name = format!("mpcfolio-{tag}");
        write_task_script(&slurm_dir, &settings.command_line(), settings.linger)?;
        let (ledger, submissions) =
            JsonLog::open::<Submission>(&slurm_dir.join("submissions.jsonl"))?;
        let lingers: HashMap<u64, bool> = submissions
            .iter()
            .filter(|s| !s.inbox)
            .map(|s| (s.array_job, s.linger))
            .collect();
        let mut executor = SlurmExecutor {
            files: JobDir::new(slurm_dir.join("jobs")),
            slurm_dir,
            name,
            queued: VecDeque::new(),
            in_flight: HashMap::new(),
            tasks: HashMap::new(),
            ready: VecDeque::new(),
            adoptable: HashMap::new(),
            ledger,
            seq: submissions.iter().map(|s| s.seq + 1).max().unwrap_or(0),
            overheads: Vec::new(),
            walls: Vec::new(),
            last_squeue: None,
            last_scan: None,
            squeue_failures: 0,
            probe: None,
            probe_sent: false,
            settings,
        };
        if !submissions.is_empty() {
            let live = commands::squeue(&executor.name)?;
            for s in &submissions {
                for (index, keys) in s.tasks.iter().enumerate() {
                    let id = format!("{}_{index}", s.array_job);
                    if live.get(&id).is_some_and(|t| is_active(&t.state)) {
                        let linger = lingers.get(&s.array_job).copied().unwrap_or(false);
                        for key in keys {
                            executor
                                .adoptable
                                .insert(key.clone(), (s.array_job, index, linger));
                        }
                    }
                }
            }
        }
        Ok(executor)
    }

    /// The run's job name (`mpcfolio-TAG`), the same across resumes.
    pub fn job_name(&self) -> &str {
        &self.name
    }

    fn batch(&self) -> usize {
        if let Some(b) = self.settings.batch {
            return b.clamp(1, MAX_BATCH);
        }
        // b = ⌈overhead / (0.1 · mean unit time)⌉: overhead at most a tenth of the compute. The
        // mean, not the median: unit times spread over orders of magnitude (an MLP trial takes
        // 0.3–40 s), and the total compute is what the overhead is weighed against. One slot's
        // worth of results first, so that one quick unit does not batch slow ones.
        if self.walls.len() < self.settings.jobs.max(2) {
            return 1;
        }
        let mean = self.walls.iter().sum::<f64>() / self.walls.len() as f64;
        let overhead = median(&self.overheads).unwrap_or(1.0).max(0.05);
        ((overhead / (0.1 * mean.max(1e-6))).ceil() as usize).clamp(1, MAX_BATCH)
    }

    /// A task's time limit: its units' time-outs and a minute; a lingering task asks for
    /// at least `LINGER_TIME_MIN`, room for the units it takes through its inbox (each counted
    /// at its full time-out, so that none is cut off by Slurm).
    fn time_minutes(&self, units: usize) -> u64 {
        let seconds = units as f64 * self.settings.timeout.as_secs_f64() + 60.0;
        let minutes = (seconds / 60.0).ceil() as u64;
        if self.lingers() {
            minutes.max(LINGER_TIME_MIN)
        } else {
            minutes
        }
    }

    /// Sends queued units to the idle lingering tasks, then the rest to Slurm as one array, as
    /// many tasks as there are free slots.
    fn flush(&mut self) -> Result<()> {
        self.send_to_idle()?;
        let free = self.settings.jobs.saturating_sub(self.tasks.len());
        if free == 0 || self.queued.is_empty() {
            return Ok(());
        }
        let per_task = self.per_task();
        let mut tasks: Vec<Vec<Unit>> = Vec::new();
        while !self.queued.is_empty() && tasks.len() < free {
            let n = per_task.min(self.queued.len());
            tasks.push(self.queued.drain(..n).collect());
        }
        let seq = self.seq;
        self.seq += 1;
        let list = self.slurm_dir.join(format!("tasks-{seq}.list"));
        let lines: Vec<String> = tasks
            .iter()
            .map(|units| {
                units
                    .iter()
                    .map(|u| self.files.job_path(&u.key).display().to_string())
                    .collect::<Vec<_>>()
                    .join("\t")
            })
            .collect();
        write_atomic_bytes(&list, (lines.join("\n") + "\n").as_bytes())?;
        let largest = tasks.iter().map(Vec::len).max().unwrap_or(1);
        let mut args = vec![
            "--parsable".to_string(),
            format!("--job-name={}", self.name),
            format!("--array=0-{}%{}", tasks.len() - 1, self.settings.jobs),
            format!(
                "--output={}",
                self.slurm_dir.join("logs").join("%A_%a.out").display()
            ),
            "--open-mode=append".into(),
            format!("--chdir={}", self.settings.workdir.display()),
            "--no-requeue".into(),
            format!("--time={}", self.time_minutes(largest)),
            "--export=ALL".into(),
        ];
        args.extend(self.settings.slurm_args.iter().cloned());
        args.push(self.slurm_dir.join("task.sh").display().to_string());
        args.push(list.display().to_string());
        let submitted = unix_now();
        let array_job = match commands::sbatch(&args) {
            Ok(id) => id,
            Err(e) => {
                // Nothing was submitted: the units stay queued for a resume.
                for units in tasks.into_iter().rev() {
                    for u in units.into_iter().rev() {
                        self.queued.push_front(u);
                    }
                }
                return Err(e);
            }
        };
        self.ledger.append(&Submission {
            seq,
            array_job,
            list,
            tasks: tasks
                .iter()
                .map(|units| units.iter().map(|u| u.key.clone()).collect())
                .collect(),
            submitted_unix: submitted,
            inbox: false,
            linger: self.lingers(),
        })?;
        for (index, units) in tasks.into_iter().enumerate() {
            let task = Task {
                array_job,
                index,
                keys: units.iter().map(|u| u.key.clone()).collect(),
                gone_since: None,
                lingers: self.lingers(),
                time_left: None,
            };
            let id = task.id();
            for (k, mut u) in units.into_iter().enumerate() {
                u.submitted_unix = submitted;
                u.first_in_list = k == 0;
                self.in_flight.insert(u.key.clone(), (u, id.clone()));
            }
            self.tasks.insert(id, task);
        }
        Ok(())
    }

    /// The queue shared among all slots, at most a batch each (the batch follows the mean unit
    /// time, so only units far shorter than a scheduling round trip share a task). All slots,
    /// not the free ones: a slot that frees a moment later gets its share too.
    fn per_task(&self) -> usize {
        self.queued
            .len()
            .div_ceil(self.settings.jobs.max(1))
            .clamp(1, self.batch())
    }

    /// A finished unit's result, if its file is there.
    fn collect(&mut self, key: &str) -> Result<Option<JobResult>> {
        let Some(file) = self.files.read_result(key)? else {
            return Ok(None);
        };
        let (unit, task_id) = self.in_flight.remove(key).expect("in flight");
        if let Some(probe) = self.probe.take() {
            // A task's result read here proves what the probe would.
            let _ = std::fs::remove_file(&probe.input);
        }
        if unit.first_in_list {
            // From the submission to the start, and from the end to this look.
            let started = match (unit.via_inbox, file.unit_started_unix) {
                (true, Some(unit_started)) => unit_started,
                _ => file.task_started_unix,
            };
            let dispatch = (started - unit.submitted_unix).max(0.0);
            let pickup = (unix_now() - file.finished_unix).max(0.0);
            self.overheads.push(dispatch + pickup);
        }
        self.walls.push(file.result.wall_s);
        if let Some(task) = self.tasks.get_mut(&task_id) {
            task.keys.retain(|k| k != key);
            if task.keys.is_empty() && !task.lingers {
                self.tasks.remove(&task_id);
            }
        }
        Ok(Some(file.result))
    }

    /// Looks at every task Slurm no longer runs: its units without a result have failed (or
    /// go again, with retries left).
    fn check_tasks(&mut self) -> Result<()> {
        let live = match commands::squeue(&self.name) {
            Ok(live) => {
                self.squeue_failures = 0;
                live
            }
            // A busy controller: try again at the next poll; give up after a minute.
            Err(e) => {
                self.squeue_failures += 1;
                if self.squeue_failures > 60 {
                    return Err(e);
                }
                return Ok(());
            }
        };
        self.check_probe(Some(&live))?;
        if self.probe.is_some() {
            // Until the run directory is known to be shared, a missing result proves nothing.
            return Ok(());
        }
        // An idle task that closed its own inbox is ending: its slot is free now.
        let closed: Vec<String> = self
            .tasks
            .iter()
            .filter(|(id, t)| t.idle() && !task::inbox_dir(&self.slurm_dir, id).exists())
            .map(|(id, _)| id.clone())
            .collect();
        for id in closed {
            self.tasks.remove(&id);
        }
        let now = Instant::now();
        let mut ended = Vec::new();
        for (id, task) in &mut self.tasks {
            match live.get(id) {
                Some(TaskState { state, reason, .. })
                    if state == "PENDING" && reason.contains("launch_failed_requeued_held") =>
                {
                    commands::scancel(std::slice::from_ref(id))?;
                    ended.push((
                        id.clone(),
                        Some(format!("Slurm requeued the task: {reason}")),
                    ));
                }
                Some(TaskState { state, reason, .. })
                    if matches!(state.as_str(), "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED") =>
                {
                    commands::scancel(std::slice::from_ref(id))?;
                    ended.push((id.clone(), Some(format!("Slurm {state}: {reason}"))));
                }
                Some(t) if is_active(&t.state) => {
                    task.gone_since = None;
                    if let (Some(left), "RUNNING") = (t.time_left_s, t.state.as_str()) {
                        task.time_left = Some((left, now));
                    }
                }
                _ => {
                    let since = *task.gone_since.get_or_insert(now);
                    if now.duration_since(since).as_secs_f64() >= GRACE_S {
                        ended.push((id.clone(), None));
                    }
                }
            }
        }
        for (id, why) in ended {
            self.task_ended(&id, why)?;
        }
        Ok(())
    }

    fn task_ended(&mut self, id: &str, why: Option<String>) -> Result<()> {
        let Some(task) = self.tasks.remove(id) else {
            return Ok(());
        };
        let mut lost = Vec::new();
        for key in &task.keys {
            if let Some(file) = self.files.read_result(key)? {
                self.in_flight.remove(key);
                self.ready.push_back(file.result);
            } else {
                lost.push(key.clone());
            }
        }
        if lost.is_empty() {
            return Ok(());
        }
        let state = commands::final_state(task.array_job, task.index);
        let (status, message, retry) = self.describe(id, state.as_ref(), why);
        for key in lost {
            let Some((mut unit, _)) = self.in_flight.remove(&key) else {
                continue;
            };
            if retry && unit.attempts < self.settings.retries {
                unit.attempts += 1;
                self.queued.push_back(unit);
                continue;
            }
            let message = match unit.attempts {
                0 => message.clone(),
                k => format!("{message} (after {} attempts)", k + 1),
            };
            self.ready.push_back(JobResult {
                id: unit.job.id(),
                outcome: Outcome::Failed { status, message },
                wall_s: (unix_now() - unit.submitted_unix).max(0.0),
                worker: 0,
                control: None,
            });
        }
        Ok(())
    }

    /// A failed unit's status and message from Slurm's final state, and whether a retry may
    /// help (not when the task completed without writing the result).
    fn describe(
        &self,
        id: &str,
        state: Option<&FinalState>,
        why: Option<String>,
    ) -> (Status, String, bool) {
        let log = self.log_tail(id);
        let with_log = |m: String| match &log {
            Some(tail) => format!("{m}; task log ends: {tail}"),
            None => m,
        };
        if let Some(why) = why {
            return (Status::Crashed, with_log(why), true);
        }
        let Some(s) = state else {
            return (
                Status::Crashed,
                with_log(format!(
                    "Slurm task {id} ended and its state is no longer known; no result was written"
                )),
                true,
            );
        };
        let reason = if s.reason.is_empty() || s.reason == "None" {
            String::new()
        } else {
            format!(" ({})", s.reason)
        };
        match s.state.as_str() {
            "TIMEOUT" | "DEADLINE" => (
                Status::Timeout,
                with_log(format!(
                    "Slurm {}: task {id} hit its time limit ({} min)",
                    s.state, s.time_limit
                )),
                true,
            ),
            "COMPLETED" => (
                Status::Crashed,
                with_log(format!(
                    "Slurm task {id} completed without writing the unit's result (is the run \
                     directory shared with the node {}?)",
                    s.node
                )),
                false,
            ),
            other => (
                Status::Crashed,
                with_log(format!(
                    "Slurm {other}: task {id} on {} ended with exit code {}{reason}",
                    if s.node.is_empty() {
                        "no node"
                    } else {
                        &s.node
                    },
                    s.exit_code
                )),
                true,
            ),
        }
    }

    /// The last line of a task's log, if it wrote one.
    fn log_tail(&self, id: &str) -> Option<String> {
        let text =
            std::fs::read_to_string(self.slurm_dir.join("logs").join(format!("{id}.out"))).ok()?;
        text.lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .map(|l| l.trim().chars().take(300).collect())
    }

    /// Cancels every task of this run still in Slurm's queue. The run stays resumable.
    pub fn cancel_all(&mut self) -> Result<()> {
        let mut arrays: Vec<String> = self
            .tasks
            .values()
            .map(|t| t.array_job.to_string())
            .collect();
        arrays.sort();
        arrays.dedup();
        commands::scancel(&arrays)?;
        self.tasks.clear();
        Ok(())
    }

    fn check_interrupted(&mut self) -> Result<()> {
        let signal = self.settings.interrupted.load(Ordering::SeqCst);
        if signal == 0 {
            return Ok(());
        }
        self.cancel_all()?;
        Err(Error::Interrupted {
            signal: signal as i32,
            message: format!(
                "cancelled this run's Slurm jobs ({}); finished units are kept in {}, resume \
                 with --resume",
                self.name,
                self.settings.run_dir.display()
            ),
        })
    }
}

impl Executor for SlurmExecutor {
    fn capacity(&self) -> usize {
        self.settings.jobs * self.batch()
    }

    fn running(&self) -> usize {
        self.queued.len() + self.in_flight.len() + self.ready.len()
    }

    fn submit(&mut self, job: Job) -> Result<()> {
        if !self.probe_sent {
            self.probe_sent = true;
            self.submit_probe()?;
        }
        let key = self
            .files
            .write_job(&job, self.settings.timeout.as_secs_f64())?;
        if let Some(file) = self.files.read_result(&key)? {
            self.ready.push_back(file.result);
            return Ok(());
        }
        let unit = Unit {
            key: key.clone(),
            job,
            attempts: 0,
            submitted_unix: unix_now(),
            via_inbox: false,
            first_in_list: false,
        };
        if let Some((array_job, index, lingers)) = self.adoptable.remove(&key) {
            let id = format!("{array_job}_{index}");
            let task = self.tasks.entry(id.clone()).or_insert(Task {
                array_job,
                index,
                keys: Vec::new(),
                gone_since: None,
                lingers,
                time_left: None,
            });
            task.keys.push(key.clone());
            self.in_flight.insert(key, (unit, id));
            return Ok(());
        }
        self.queued.push_back(unit);
        Ok(())
    }

    fn wait(&mut self) -> Result<JobResult> {
        loop {
            if let Some(result) = self.ready.pop_front() {
                return Ok(result);
            }
            self.check_interrupted()?;
            self.flush()?;
            if self.in_flight.is_empty() && self.queued.is_empty() {
                return Err(Error::invalid(
                    "slurm executor",
                    "wait",
                    "no job is running",
                ));
            }
            // A task runs its units in order: its first unfinished one is the next to look for.
            // Every unit is looked for each second (an adopted task's order is its own).
            let full = self.last_scan.is_none_or(|t| t.elapsed() >= SQUEUE_EVERY);
            let keys: Vec<String> = if full {
                self.last_scan = Some(Instant::now());
                self.in_flight.keys().cloned().collect()
            } else {
                self.tasks
                    .values()
                    .filter_map(|t| t.keys.first().cloned())
                    .collect()
            };
            for key in keys {
                if let Some(result) = self.collect(&key)? {
                    return Ok(result);
                }
            }
            if self.last_squeue.is_none_or(|t| t.elapsed() >= SQUEUE_EVERY) {
                self.last_squeue = Some(Instant::now());
                self.check_tasks()?;
                if !self.ready.is_empty() {
                    continue;
                }
            }
            std::thread::sleep(POLL);
        }
    }
}

impl Drop for SlurmExecutor {
    /// Idle tasks are told to end; a driver that stops early (an error) leaves nothing
    /// computing for nobody.
    fn drop(&mut self) {
        let idle: Vec<String> = self
            .tasks
            .iter()
            .filter(|(_, t)| t.idle())
            .map(|(id, _)| id.clone())
            .collect();
        for id in idle {
            self.close_idle(&id);
        }
        if !self.tasks.is_empty() {
            let _ = self.cancel_all();
        }
    }
}

/// The run's tag, kept in `slurm/tag` so a resumed driver finds its earlier jobs by name.
fn run_tag(slurm_dir: &Path) -> Result<String> {
    let path = slurm_dir.join("tag");
    if let Ok(tag) = std::fs::read_to_string(&path) {
        let tag = tag.trim().to_string();
        if !tag.is_empty() {
            return Ok(tag);
        }
    }
    let seed = format!(
        "{} {} {}",
        slurm_dir.display(),
        std::process::id(),
        unix_now()
    );
    let tag: String = Sha256::digest(seed.as_bytes())[..4]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    write_atomic_bytes(&path, format!("{tag}\n").as_bytes())?;
    Ok(tag)
}

impl SlurmSettings {
    /// The program and its leading arguments, quoted for sh.
    fn command_line(&self) -> String {
        std::iter::once(self.exe.display().to_string())
            .chain(self.exe_args.iter().cloned())
            .map(|a| shell_quote(&a))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

fn write_task_script(slurm_dir: &Path, command: &str, linger: Duration) -> Result<()> {
    let script = format!(
        "#!/bin/sh\n\
         # One array task of an mpcfolio run: the units on line $SLURM_ARRAY_TASK_ID of the list.\n\
         export RAYON_NUM_THREADS=\"${{RAYON_NUM_THREADS:-${{SLURM_CPUS_PER_TASK:-1}}}}\"\n\
         exec {command} worker --job-list \"$1\" --index \"$SLURM_ARRAY_TASK_ID\" --linger {linger}\n",
        linger = linger.as_secs_f64()
    );
    let path = slurm_dir.join("task.sh");
    write_atomic_bytes(&path, script.as_bytes())?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755))
            .map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}

fn shell_quote(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}
