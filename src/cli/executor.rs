//! `--executor local|slurm` and its options, shared by every command that runs units of work.

use crate::cli::tune::{worker_pool, worker_pool_sharing};
use clap::Args;
use mpcfolio_core::tune::slurm::{SlurmExecutor, SlurmSettings};
use mpcfolio_core::tune::worker::Executor;
use mpcfolio_core::{Error, Result};
use std::path::Path;
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExecutorKind {
    /// Isolated worker processes on this machine (`--jobs` of them).
    Local,
    /// Slurm job arrays; the run directory must be on a file system the nodes share.
    Slurm,
}

#[derive(Args, Debug, Clone)]
pub struct ExecutorArgs {
    /// Where units of work run: `local` worker processes or `slurm` job arrays (README: "On a
    /// cluster").
    #[arg(long, value_enum, default_value = "local")]
    pub executor: ExecutorKind,
    /// Arguments for every `sbatch` (partition, time, CPUs, account), as one string, e.g.
    /// "--partition=short --account=lab". They come after mpcfolio's own, so they win.
    #[arg(long = "slurm-args", default_value = "", allow_hyphen_values = true)]
    pub slurm_args: String,
    /// Resubmissions of a unit whose Slurm task ended without its result (time limit, node
    /// failure, preemption, cancel) before it counts as failed.
    #[arg(long, default_value_t = 0)]
    pub retries: u32,
    /// Units per Slurm task; by default it adapts so that scheduling costs stay near a tenth
    /// of the compute.
    #[arg(long = "slurm-batch")]
    pub slurm_batch: Option<usize>,
    /// Seconds a Slurm task that ran out of units waits for more before it ends, so that new
    /// units skip the scheduler's round trip (0: tasks end with their own units).
    #[arg(long = "slurm-linger", default_value_t = 5.0)]
    pub slurm_linger: f64,
}

/// The executor a command's units go to. For Slurm, a signal (Ctrl-C, SIGTERM) cancels the
/// run's jobs and the command ends resumable.
pub fn executor(
    out: &Path,
    jobs: usize,
    timeout: f64,
    args: &ExecutorArgs,
) -> Result<Box<dyn Executor + Send>> {
    match args.executor {
        ExecutorKind::Local => Ok(Box::new(worker_pool(out, jobs, timeout)?)),
        ExecutorKind::Slurm => {
            let limit = crate::cli::tune::check_workers(jobs, timeout)?;
            let slurm_args = shlex::split(&args.slurm_args).ok_or_else(|| {
                Error::invalid("--slurm-args", &args.slurm_args, "unbalanced quotes")
            })?;
            if args.slurm_batch == Some(0) {
                return Err(Error::invalid("--slurm-batch", "0", "must be at least 1"));
            }
            if !(args.slurm_linger.is_finite() && args.slurm_linger >= 0.0) {
                return Err(Error::invalid(
                    "--slurm-linger",
                    args.slurm_linger.to_string(),
                    "must be a number of seconds, 0 or more",
                ));
            }
            let interrupted = Arc::new(AtomicUsize::new(0));
            for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register_usize(signal, interrupted.clone(), signal as usize)
                    .map_err(|e| Error::io("signal handler", e))?;
            }
            std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
            let absolute = |p: &Path| std::fs::canonicalize(p).map_err(|e| Error::io(p, e));
            let (exe, leading) = crate::self_command()?;
            let exe_args: Vec<String> = leading
                .iter()
                .map(|a| a.to_string_lossy().into_owned())
                .collect();
            Ok(Box::new(SlurmExecutor::new(SlurmSettings {
                run_dir: absolute(out)?,
                jobs,
                timeout: limit,
                slurm_args,
                retries: args.retries,
                // The binary's own path is resolved (tasks cannot use /proc/self/exe); a
                // host's command (a venv's python) must stay as given, links and all.
                exe: if exe_args.is_empty() {
                    absolute(&exe)?
                } else {
                    exe
                },
                exe_args,
                workdir: absolute(Path::new("."))?,
                interrupted,
                batch: args.slurm_batch,
                linger: std::time::Duration::from_secs_f64(args.slurm_linger),
            })?))
        }
    }
}

/// The executors of an experiment's lanes: `lanes` cells at once, `jobs` workers in all, shared
/// out evenly. On Slurm each lane is a driver of its own (`EXP/lanes/lane-K/slurm`, its own
/// ledger and job name), so that a lane's cells run one trial at a time as locally, each
/// lane's trials flowing through its lingering task.
pub fn lane_executors(
    out: &Path,
    jobs: usize,
    lanes: usize,
    timeout: f64,
    args: &ExecutorArgs,
) -> Result<Vec<Box<dyn Executor + Send>>> {
    if lanes == 0 || lanes > jobs.max(1) {
        return Err(Error::invalid(
            "--parallel-cells",
            lanes.to_string(),
            format!("must be between 1 and --jobs ({jobs})"),
        ));
    }
    (0..lanes)
        .map(|lane| {
            // The first lanes take the remainder, so that all `jobs` workers run.
            let own = jobs / lanes + usize::from(lane < jobs % lanes);
            match args.executor {
                ExecutorKind::Local => Ok(Box::new(worker_pool_sharing(out, own, jobs, timeout)?)
                    as Box<dyn Executor + Send>),
                ExecutorKind::Slurm => {
                    // One unit per hand-off unless asked otherwise: a batch would let BO ask
                    // ahead of its results, and the cell would differ from the local one.
                    let mut args = args.clone();
                    args.slurm_batch = args.slurm_batch.or(Some(1));
                    let dir = out.join("lanes").join(format!("lane-{lane}"));
                    executor(&dir, own, timeout, &args)
                }
            }
        })
        .collect()
}
