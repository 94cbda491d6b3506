//! The inside of a Slurm array task: run the units listed for this task, each in its own
//! worker process with its own time limit (so a plugin that aborts or hangs costs one unit, as
//! locally), and write each result as soon as it exists. Then the task lingers: it takes the
//! units the driver sends to its inbox, so that a run pays Slurm's scheduling round trip once
//! per slot rather than once per batch.

use super::files::{read_job, unix_now, write_result, ResultFile, FILES_VERSION, RESULT_FORMAT};
use super::files::{JobFile, MPCFOLIO_VERSION};
use crate::bo::optimizer::Status;
use crate::tune::worker::{time_limit, Executor, JobResult, Outcome, WorkerPool};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The job files of task `index` in a task list (one line per task, paths separated by tabs).
pub fn task_units(list: &Path, index: usize) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(list).map_err(|e| Error::io(list, e))?;
    let line = text.lines().nth(index).ok_or_else(|| {
        Error::invalid(
            list.display().to_string(),
            "task",
            format!("has no line for task {index}"),
        )
    })?;
    Ok(line.split('\t').map(PathBuf::from).collect())
}

/// Where a lingering task takes more work: `slurm/inbox/ARRAYJOB_TASK/`, beside the task lists.
/// The driver drops lists of job files into it (`N.list`, by rename); whichever side gives up
/// first renames the directory to `….closed`, so a list is either seen by the task or refused
/// to the driver, never lost between them.
pub struct Inbox {
    pub dir: PathBuf,
    /// How long the task waits for work after its last unit before it ends.
    pub linger: Duration,
}

/// How often an idle task looks into its inbox: a `readdir` of a small directory.
const INBOX_POLL: Duration = Duration::from_millis(20);

impl Inbox {
    /// The inbox of this Slurm array task (from its environment), or `None` outside one or
    /// when lingering is off.
    pub fn of_this_task(list: &Path, linger: Duration) -> Option<Inbox> {
        let job = std::env::var("SLURM_ARRAY_JOB_ID").ok()?;
        let task = std::env::var("SLURM_ARRAY_TASK_ID").ok()?;
        let slurm_dir = list.parent()?;
        (!linger.is_zero()).then(|| Inbox {
            dir: inbox_dir(slurm_dir, &format!("{job}_{task}")),
            linger,
        })
    }
}

/// The inbox of task `id` (`ARRAYJOB_TASK`) of a run's Slurm directory.
pub fn inbox_dir(slurm_dir: &Path, id: &str) -> PathBuf {
    slurm_dir.join("inbox").join(id)
}

/// The name an inbox has once closed.
pub fn closed_inbox(dir: &Path) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(".closed");
    dir.with_file_name(name)
}

/// The lists waiting in an inbox, oldest first (`N.list`, by N).
fn lists_in(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut lists: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let n = name.strip_suffix(".list")?.parse().ok()?;
            Some((n, e.path()))
        })
        .collect();
    lists.sort();
    Ok(lists.into_iter().map(|(_, p)| p).collect())
}

fn read_list(path: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Ok(text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(PathBuf::from)
        .collect())
}

/// Runs every unit of a task, then, with an inbox, the units the driver sends to it until
/// it has waited `linger` for more. A unit whose job file this worker refuses (another
/// release's) gets a failed result saying why, and the task exits non-zero (`Err`) after the
/// others ran.
pub fn run_task(
    units: &[PathBuf],
    spawn: Arc<dyn Fn() -> Command + Send + Sync>,
    inbox: Option<Inbox>,
) -> Result<()> {
    let mut runner = TaskRunner::new(spawn);
    // Made before the first unit runs, so the driver can count on it once a unit is done.
    let inbox = inbox.filter(|i| std::fs::create_dir_all(&i.dir).is_ok());
    for path in units {
        runner.run(path)?;
    }
    if let Some(inbox) = inbox {
        let mut idle_since = Instant::now();
        loop {
            match lists_in(&inbox.dir) {
                Ok(lists) if !lists.is_empty() => {
                    for list in lists {
                        run_list(&list, &mut runner)?;
                    }
                    idle_since = Instant::now();
                }
                Ok(_) if idle_since.elapsed() < inbox.linger => std::thread::sleep(INBOX_POLL),
                Ok(_) => {
                    close_and_drain(&inbox.dir, &mut runner)?;
                    break;
                }
                // The driver closed it: what it sent before still runs.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    close_and_drain(&inbox.dir, &mut runner)?;
                    break;
                }
                Err(e) => return Err(Error::io(&inbox.dir, e)),
            }
        }
    }
    match runner.refused {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// Closes the inbox (unless the driver did) and runs what reached it before it closed.
fn close_and_drain(dir: &Path, runner: &mut TaskRunner) -> Result<()> {
    let closed = closed_inbox(dir);
    match std::fs::rename(dir, &closed) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(Error::io(dir, e)),
    }
    for list in lists_in(&closed).unwrap_or_default() {
        run_list(&list, runner)?;
    }
    Ok(())
}

/// Runs the units of one inbox list, then removes it.
fn run_list(list: &Path, runner: &mut TaskRunner) -> Result<()> {
    for path in read_list(list)? {
        runner.run(&path)?;
    }
    std::fs::remove_file(list).map_err(|e| Error::io(list, e))
}

/// One task's units, each in a worker process of its own time limit (one pool per limit).
struct TaskRunner {
    spawn: Arc<dyn Fn() -> Command + Send + Sync>,
    started: f64,
    host: String,
    slurm_task: Option<String>,
    node: Option<String>,
    pool: Option<(f64, WorkerPool)>,
    refused: Option<Error>,
}

impl TaskRunner {
    fn new(spawn: Arc<dyn Fn() -> Command + Send + Sync>) -> Self {
        let slurm_task = match (
            std::env::var("SLURM_ARRAY_JOB_ID"),
            std::env::var("SLURM_ARRAY_TASK_ID"),
        ) {
            (Ok(job), Ok(task)) => Some(format!("{job}_{task}")),
            _ => std::env::var("SLURM_JOB_ID").ok(),
        };
        TaskRunner {
            spawn,
            started: unix_now(),
            host: hostname(),
            slurm_task,
            node: std::env::var("SLURMD_NODENAME").ok(),
            pool: None,
            refused: None,
        }
    }

    fn run(&mut self, path: &Path) -> Result<()> {
        let key = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_suffix(".job.json"))
            .unwrap_or_default()
            .to_string();
        let unit_started = unix_now();
        let result_of = |result: JobResult| ResultFile {
            format: RESULT_FORMAT.into(),
            version: FILES_VERSION,
            mpcfolio_version: MPCFOLIO_VERSION.into(),
            key: key.clone(),
            result,
            host: self.host.clone(),
            slurm_task: self.slurm_task.clone(),
            node: self.node.clone(),
            task_started_unix: self.started,
            unit_started_unix: Some(unit_started),
            finished_unix: unix_now(),
        };
        let job: JobFile = match read_job(path) {
            Ok(job) => job,
            Err(e) => {
                eprintln!("mpcfolio worker: {e}");
                let failed = JobResult {
                    id: job_id_of(path).unwrap_or(0),
                    outcome: Outcome::Failed {
                        status: Status::Crashed,
                        message: e.to_string(),
                    },
                    wall_s: 0.0,
                    worker: std::process::id(),
                    control: None,
                };
                write_result(path, &result_of(failed))?;
                self.refused = Some(e);
                return Ok(());
            }
        };
        // A retried task skips what an earlier attempt finished.
        if path.with_file_name(format!("{key}.result.json")).exists() {
            return Ok(());
        }
        let timeout = time_limit(job.timeout_s, "timeout_s")?;
        if self.pool.as_ref().is_none_or(|(t, _)| *t != job.timeout_s) {
            let spawn = self.spawn.clone();
            let pool_spawn: Box<dyn Fn() -> Command + Send> = Box::new(move || spawn());
            self.pool = Some((job.timeout_s, WorkerPool::new(1, timeout, pool_spawn)?));
        }
        let (_, workers) = self.pool.as_mut().expect("made above");
        workers.submit(job.job.clone())?;
        let result = workers.wait()?;
        write_result(path, &result_of(result))
    }
}

/// The id inside a job file that is not readable as a job of this release, if it has one.
fn job_id_of(path: &Path) -> Option<u64> {
    let value: serde_json::Value = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    value.get("job")?.get("id")?.as_u64()
}

pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .or_else(|_| std::env::var("HOSTNAME"))
        .unwrap_or_else(|_| "unknown".into())
}
