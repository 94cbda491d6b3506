//! The shared-directory probe: one task that must write a file the driver then reads, before a
//! missing result can mean anything.

use super::commands::{self, TaskState};
use super::{is_active, shell_quote, SlurmExecutor, GRACE_S};
use crate::fsutil::write_atomic_bytes;
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub(super) struct Probe {
    pub(super) job: u64,
    pub(super) nonce: String,
    pub(super) input: PathBuf,
    pub(super) output: PathBuf,
    pub(super) started: Instant,
    pub(super) gone: Option<Instant>,
}

impl SlurmExecutor {
    /// Sends one probe task that must write a file the driver then reads: proof that the
    /// nodes run this binary and share the run directory. It runs beside the first units;
    /// `check_probe` settles it.
    pub(super) fn submit_probe(&mut self) -> Result<()> {
        let dir = self.slurm_dir.join("probe");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let nonce = format!("{:016x}", rand::random::<u64>());
        let input = dir.join(format!("{nonce}.in"));
        let output = dir.join(format!("{nonce}.out"));
        write_atomic_bytes(&input, nonce.as_bytes())?;
        let mut args = vec![
            "--parsable".to_string(),
            format!("--job-name={}", self.name),
            format!("--output={}", dir.join("%j.log").display()),
            format!("--chdir={}", self.settings.workdir.display()),
            "--time=2".into(),
            "--export=ALL".into(),
        ];
        args.extend(self.settings.slurm_args.iter().cloned());
        args.push(format!(
            "--wrap={} worker --probe {}",
            self.settings.command_line(),
            shell_quote(&input.display().to_string())
        ));
        let job = commands::sbatch(&args)?;
        self.probe = Some(Probe {
            job,
            nonce,
            input,
            output,
            started: Instant::now(),
            gone: None,
        });
        Ok(())
    }

    /// Settles the probe when its file is there (or any unit's result is: that proves the same),
    /// or fails the run when the probe job ended without it. `live`: this poll's `squeue`.
    pub(super) fn check_probe(&mut self, live: Option<&HashMap<String, TaskState>>) -> Result<()> {
        let Some(probe) = &mut self.probe else {
            return Ok(());
        };
        if std::fs::read_to_string(&probe.output).is_ok_and(|t| t.starts_with(&probe.nonce)) {
            let _ = std::fs::remove_file(&probe.input);
            let _ = std::fs::remove_file(&probe.output);
            self.probe = None;
            return Ok(());
        }
        let Some(live) = live else {
            return Ok(());
        };
        let job = probe.job;
        if live
            .get(&job.to_string())
            .is_some_and(|t| is_active(&t.state))
        {
            probe.gone = None;
            if probe.started.elapsed() > Duration::from_secs(600) {
                self.cancel_all()?;
                commands::scancel(&[job.to_string()])?;
                return Err(Error::invalid(
                    "--executor slurm",
                    "probe",
                    format!(
                        "the probe job {job} did not run within 10 minutes; is the partition \
                         busy? (its state: {:?})",
                        live.get(&job.to_string())
                    ),
                ));
            }
            return Ok(());
        }
        let since = *probe.gone.get_or_insert_with(Instant::now);
        if since.elapsed().as_secs_f64() <= GRACE_S {
            return Ok(());
        }
        let output = probe.output.clone();
        self.cancel_all()?;
        let state = commands::final_state(job, 0)
            .or_else(|| commands::final_state_plain(job))
            .map_or("unknown".to_string(), |s| {
                format!("{} on {} (exit code {})", s.state, s.node, s.exit_code)
            });
        Err(Error::invalid(
            self.settings.run_dir.display().to_string(),
            "shared file system",
            format!(
                "the run directory is not visible to Slurm tasks: probe job {job} ended {state} \
                 and was to write {}, which this host cannot read; put the run directory on a \
                 file system the nodes share",
                output.display()
            ),
        ))
    }
}
