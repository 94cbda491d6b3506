//! Job and result files: a unit of work as the run directory holds it, so that a task on any
//! node that sees the directory can run it, and a driver on any login node can read its result.
//!
//! A unit's key is the SHA-256 of its job's JSON: the same job (a trial re-queued on resume)
//! has the same key, so its result is found instead of being computed again.

use crate::fsutil::write_atomic_bytes;
use crate::tune::worker::{Job, JobResult};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

pub const JOB_FORMAT: &str = "mpcfolio-job";
pub const RESULT_FORMAT: &str = "mpcfolio-result";
pub const FILES_VERSION: u32 = 1;
/// The mpcfolio release that writes and runs these files; a worker refuses another's.
pub const MPCFOLIO_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The key of a job: hex SHA-256 of its JSON, shortened to 20 hex digits (80 bits).
pub fn job_key(job: &Job) -> String {
    let text = serde_json::to_vec(job).expect("jobs serialise");
    let digest = Sha256::digest(&text);
    digest[..10].iter().map(|b| format!("{b:02x}")).collect()
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobFile {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub key: String,
    /// The unit's own time limit inside its task (the trial's `--timeout`).
    pub timeout_s: f64,
    /// When the driver wrote it (just before submitting), for the scheduling overhead.
    pub written_unix: f64,
    pub job: Job,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResultFile {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub key: String,
    pub result: JobResult,
    pub host: String,
    /// `ARRAYJOB_TASK` of the Slurm task that ran it, and its node.
    pub slurm_task: Option<String>,
    #[serde(default)]
    pub node: Option<String>,
    /// When the task that ran it started, when the unit started, and when it ended.
    pub task_started_unix: f64,
    #[serde(default)]
    pub unit_started_unix: Option<f64>,
    pub finished_unix: f64,
}

pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Where the job and result files of a run live.
#[derive(Clone, Debug)]
pub struct JobDir {
    pub dir: PathBuf,
}

impl JobDir {
    pub fn new(dir: PathBuf) -> Self {
        JobDir { dir }
    }

    pub fn job_path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.job.json"))
    }

    pub fn result_path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.result.json"))
    }

    /// Writes a job's file (atomically) and returns its key.
    pub fn write_job(&self, job: &Job, timeout_s: f64) -> Result<String> {
        std::fs::create_dir_all(&self.dir).map_err(|e| Error::io(&self.dir, e))?;
        let key = job_key(job);
        let file = JobFile {
            format: JOB_FORMAT.into(),
            version: FILES_VERSION,
            mpcfolio_version: MPCFOLIO_VERSION.into(),
            key: key.clone(),
            timeout_s,
            written_unix: unix_now(),
            job: job.clone(),
        };
        let bytes = serde_json::to_vec_pretty(&file).expect("job files serialise");
        write_atomic_bytes(&self.job_path(&key), &bytes)?;
        Ok(key)
    }

    /// The result of `key`, if a complete one of this format is there (a missing file is
    /// `None`; a result for another key or format is an error naming the file).
    pub fn read_result(&self, key: &str) -> Result<Option<ResultFile>> {
        let path = self.result_path(key);
        let text = match std::fs::read(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Error::io(&path, e)),
        };
        let file: ResultFile = serde_json::from_slice(&text).map_err(|e| {
            Error::invalid(
                path.display().to_string(),
                "result",
                format!("unreadable: {e}"),
            )
        })?;
        if file.format != RESULT_FORMAT || file.version != FILES_VERSION || file.key != key {
            return Err(Error::invalid(
                path.display().to_string(),
                "format",
                format!(
                    "expected a {RESULT_FORMAT} version {FILES_VERSION} result for key {key}, \
                     got {} version {} for key {}",
                    file.format, file.version, file.key
                ),
            ));
        }
        Ok(Some(file))
    }
}

/// Reads a job file as a worker must: this format, and written by this mpcfolio release (a
/// job from another release could mean something else).
pub fn read_job(path: &Path) -> Result<JobFile> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let value: serde_json::Value = serde_json::from_slice(&text).map_err(|e| {
        Error::invalid(
            path.display().to_string(),
            "job",
            format!("unreadable: {e}"),
        )
    })?;
    let field = |name: &str| value.get(name).cloned().unwrap_or(serde_json::Value::Null);
    if field("format") != JOB_FORMAT {
        return Err(Error::invalid(
            path.display().to_string(),
            "format",
            format!("expected {JOB_FORMAT:?}, got {}", field("format")),
        ));
    }
    if field("mpcfolio_version") != MPCFOLIO_VERSION || field("version") != FILES_VERSION {
        return Err(Error::invalid(
            path.display().to_string(),
            "mpcfolio_version",
            format!(
                "the job was written by mpcfolio {} (job files version {}); this worker is \
                 mpcfolio {MPCFOLIO_VERSION} (version {FILES_VERSION}): run it with that release",
                field("mpcfolio_version"),
                field("version")
            ),
        ));
    }
    serde_json::from_value(value).map_err(|e| {
        Error::invalid(
            path.display().to_string(),
            "job",
            format!("unreadable: {e}"),
        )
    })
}

/// Writes a unit's result next to its job file (atomically: a reader sees all of it or none).
pub fn write_result(job_path: &Path, file: &ResultFile) -> Result<()> {
    let name = format!("{}.result.json", file.key);
    let path = job_path.with_file_name(name);
    let bytes = serde_json::to_vec_pretty(file).expect("results serialise");
    write_atomic_bytes(&path, &bytes)
}
