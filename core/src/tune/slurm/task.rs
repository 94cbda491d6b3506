//! The inside of a Slurm array task: run the units listed for this task, each in its own
//! worker process with its own time limit (so a plugin that aborts or hangs costs one unit, as
//! locally), and write each result as soon as it exists.

use super::files::{read_job, unix_now, write_result, ResultFile, FILES_VERSION, RESULT_FORMAT};
use super::files::{JobFile, MPCFOLIO_VERSION};
use crate::bo::optimizer::Status;
use crate::tune::worker::{time_limit, Executor, JobResult, Outcome, WorkerPool};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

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

/// Runs every unit of a task. A unit whose job file this worker refuses (another release's)
/// gets a failed result saying why, and the task exits non-zero (`Err`) after the others ran.
pub fn run_task(units: &[PathBuf], spawn: Arc<dyn Fn() -> Command + Send + Sync>) -> Result<()> {
    let started = unix_now();
    let host = hostname();
    let slurm_task = match (
        std::env::var("SLURM_ARRAY_JOB_ID"),
        std::env::var("SLURM_ARRAY_TASK_ID"),
    ) {
        (Ok(job), Ok(task)) => Some(format!("{job}_{task}")),
        _ => std::env::var("SLURM_JOB_ID").ok(),
    };
    let node = std::env::var("SLURMD_NODENAME").ok();
    let mut refused = None;
    let mut pool: Option<(f64, WorkerPool)> = None;
    for path in units {
        let key = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_suffix(".job.json"))
            .unwrap_or_default()
            .to_string();
        let result_of = |result: JobResult| ResultFile {
            format: RESULT_FORMAT.into(),
            version: FILES_VERSION,
            mpcfolio_version: MPCFOLIO_VERSION.into(),
            key: key.clone(),
            result,
            host: host.clone(),
            slurm_task: slurm_task.clone(),
            node: node.clone(),
            task_started_unix: started,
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
                refused = Some(e);
                continue;
            }
        };
        // A retried task skips what an earlier attempt finished.
        if path.with_file_name(format!("{key}.result.json")).exists() {
            continue;
        }
        let timeout = time_limit(job.timeout_s, "timeout_s")?;
        if pool.as_ref().is_none_or(|(t, _)| *t != job.timeout_s) {
            let spawn = spawn.clone();
            let pool_spawn: Box<dyn Fn() -> Command + Send> = Box::new(move || spawn());
            pool = Some((job.timeout_s, WorkerPool::new(1, timeout, pool_spawn)?));
        }
        let (_, workers) = pool.as_mut().expect("made above");
        workers.submit(job.job.clone())?;
        let result = workers.wait()?;
        write_result(path, &result_of(result))?;
    }
    match refused {
        Some(e) => Err(e),
        None => Ok(()),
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
