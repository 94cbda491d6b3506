//! Slurm's own commands, run as they are (`sbatch`, `squeue`, `scontrol`, `scancel`, `sacct`),
//! and the parsing of what they print. Nothing here schedules: Slurm does.

use crate::{Error, Result};
use std::collections::HashMap;
use std::process::{Command, Output};

fn run(program: &str, args: &[String]) -> Result<Output> {
    Command::new(program).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::invalid(
                "--executor slurm",
                program,
                format!("{program} not found on PATH: install Slurm's client commands, or use --executor local"),
            )
        } else {
            Error::io(program, e)
        }
    })
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).trim().to_string()
}

/// Fails early, before anything is written or submitted: the client commands exist and a
/// controller answers.
pub fn preflight() -> Result<()> {
    let version = run("sbatch", &["--version".into()])?;
    if !version.status.success() {
        return Err(Error::invalid(
            "--executor slurm",
            "sbatch",
            format!("`sbatch --version` failed: {}", text(&version.stderr)),
        ));
    }
    let ping = run("scontrol", &["ping".into()])?;
    // The first line says UP or DOWN; the rest is a banner.
    let said = format!("{} {}", text(&ping.stdout), text(&ping.stderr));
    let said = said.lines().next().unwrap_or("").to_string();
    if !ping.status.success() || !said.contains("is UP") {
        return Err(Error::invalid(
            "--executor slurm",
            "controller",
            format!(
                "no Slurm controller is reachable (`scontrol ping`: {})",
                said.trim()
            ),
        ));
    }
    Ok(())
}

/// `sbatch --parsable ARGS`: the job id, or Slurm's own refusal verbatim.
pub fn sbatch(args: &[String]) -> Result<u64> {
    let out = run("sbatch", args)?;
    if !out.status.success() {
        return Err(Error::invalid(
            "sbatch",
            "submission",
            format!("Slurm refused the submission: {}", text(&out.stderr)),
        ));
    }
    let stdout = text(&out.stdout);
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    stdout
        .split(';')
        .next()
        .and_then(|id| id.trim().parse().ok())
        .ok_or_else(|| {
            Error::invalid(
                "sbatch",
                "output",
                format!("expected a job id, got {stdout:?}"),
            )
        })
}

/// One array task as `squeue` lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskState {
    pub state: String,
    pub reason: String,
    /// Seconds left before the task's time limit (`%L`; `None` before it runs, or unlimited
    /// as `f64::INFINITY`).
    pub time_left_s: Option<f64>,
}

/// The tasks of jobs named `name` that Slurm still lists, by `ARRAYJOB_TASK` (a job that is
/// not an array is listed under its plain id). A failing `squeue` (controller busy) is an
/// error the caller may retry.
pub fn squeue(name: &str) -> Result<HashMap<String, TaskState>> {
    let out = run(
        "squeue",
        &[
            "--noheader".into(),
            "--array".into(),
            format!("--name={name}"),
            "--format=%i|%T|%L|%r".into(),
        ],
    )?;
    if !out.status.success() {
        return Err(Error::invalid("squeue", "query", text(&out.stderr)));
    }
    Ok(parse_squeue(&text(&out.stdout)))
}

pub fn parse_squeue(stdout: &str) -> HashMap<String, TaskState> {
    stdout
        .lines()
        .filter_map(|line| {
            let mut parts = line.trim().splitn(4, '|');
            let id = parts.next()?.trim();
            let state = parts.next()?.trim().to_string();
            let time_left_s = parse_time_left(parts.next().unwrap_or(""));
            let reason = parts.next().unwrap_or("").trim().to_string();
            (!id.is_empty()).then(|| {
                let task = TaskState {
                    state,
                    reason,
                    time_left_s,
                };
                (id.to_string(), task)
            })
        })
        .collect()
}

/// Slurm's `[days-]hours:minutes:seconds` (or `minutes:seconds`) in seconds; `UNLIMITED` is
/// infinite, anything else (`INVALID`, `NOT_SET`) unknown.
pub fn parse_time_left(text: &str) -> Option<f64> {
    let text = text.trim();
    if text == "UNLIMITED" {
        return Some(f64::INFINITY);
    }
    let (days, clock) = match text.split_once('-') {
        Some((d, rest)) => (d.parse::<f64>().ok()?, rest),
        None => (0.0, text),
    };
    let mut seconds = 0.0;
    for part in clock.split(':') {
        seconds = seconds * 60.0 + part.parse::<f64>().ok()?;
    }
    Some(days * 86_400.0 + seconds)
}

/// What Slurm says about a task that has ended: its state, exit code and reason.
#[derive(Clone, Debug, PartialEq)]
pub struct FinalState {
    pub state: String,
    pub exit_code: String,
    pub reason: String,
    pub node: String,
    pub time_limit: String,
}

/// `KEY=VALUE KEY=VALUE…` as `scontrol show -o` and the jobcomp file write it.
fn fields(line: &str) -> HashMap<&str, &str> {
    line.split_whitespace()
        .filter_map(|kv| kv.split_once('='))
        .collect()
}

fn final_from_fields(f: &HashMap<&str, &str>) -> Option<FinalState> {
    let get = |k: &str| f.get(k).copied().unwrap_or("").to_string();
    let state = get("JobState");
    (!state.is_empty()).then(|| FinalState {
        state,
        exit_code: get("ExitCode"),
        reason: get("Reason"),
        node: get("NodeList"),
        time_limit: get("TimeLimit"),
    })
}

/// The final state of task `array_job`_`task`: from `scontrol show job` while the controller
/// remembers it, else `sacct` (sites with accounting), else the jobcomp file (the test cluster).
pub fn final_state(array_job: u64, task: usize) -> Option<FinalState> {
    let (job, task) = (array_job.to_string(), task.to_string());
    final_state_of(&format!("{job}_{task}"), |f| {
        f.get("ArrayJobId") == Some(&job.as_str()) && f.get("ArrayTaskId") == Some(&task.as_str())
    })
}

/// As [`final_state`], for a job that is not an array.
pub fn final_state_plain(job: u64) -> Option<FinalState> {
    let job = job.to_string();
    final_state_of(&job, |f| f.get("JobId") == Some(&job.as_str()))
}

fn final_state_of(id: &str, is_ours: impl Fn(&HashMap<&str, &str>) -> bool) -> Option<FinalState> {
    let id = id.to_string();
    if let Ok(out) = run(
        "scontrol",
        &["show".into(), "job".into(), "-o".into(), id.clone()],
    ) {
        if out.status.success() {
            if let Some(state) = final_from_fields(&fields(&text(&out.stdout))) {
                return Some(state);
            }
        }
    }
    if let Ok(out) = run(
        "sacct",
        &[
            "-n".into(),
            "-P".into(),
            "-X".into(),
            "-j".into(),
            id,
            "-o".into(),
            "State,ExitCode,Reason,NodeList,Timelimit".into(),
        ],
    ) {
        let stdout = text(&out.stdout);
        if out.status.success() && !stdout.is_empty() {
            let p: Vec<&str> = stdout.lines().next().unwrap_or("").split('|').collect();
            if p.len() >= 5 {
                return Some(FinalState {
                    state: p[0].split_whitespace().next().unwrap_or("").to_string(),
                    exit_code: p[1].into(),
                    reason: p[2].into(),
                    node: p[3].into(),
                    time_limit: p[4].into(),
                });
            }
        }
    }
    let location = config_value("JobCompLoc")?;
    let jobcomp = std::fs::read_to_string(location).ok()?;
    jobcomp.lines().rev().find_map(|line| {
        let f = fields(line);
        if is_ours(&f) {
            final_from_fields(&f)
        } else {
            None
        }
    })
}

/// One value of `scontrol show config`.
pub fn config_value(key: &str) -> Option<String> {
    let out = run("scontrol", &["show".into(), "config".into()]).ok()?;
    text(&out.stdout).lines().find_map(|line| {
        let (k, v) = line.split_once('=')?;
        (k.trim() == key).then(|| v.trim().to_string())
    })
}

/// `scancel` of whole jobs or single tasks (`ID` or `ID_T`); errors are reported, not fatal
/// (a job may have ended meanwhile).
pub fn scancel(ids: &[String]) -> Result<()> {
    if ids.is_empty() {
        return Ok(());
    }
    let out = run("scancel", ids)?;
    if !out.status.success() {
        eprintln!("mpcfolio: scancel {}: {}", ids.join(" "), text(&out.stderr));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_parse_into_task_states() {
        let tasks = parse_squeue(
            "12_0|RUNNING|9:57|None\n12_3|PENDING|INVALID|launch_failed_requeued_held\n\n",
        );
        assert_eq!(tasks.len(), 2);
        assert_eq!(tasks["12_0"].state, "RUNNING");
        assert_eq!(tasks["12_0"].time_left_s, Some(597.0));
        assert_eq!(tasks["12_3"].reason, "launch_failed_requeued_held");
        assert_eq!(tasks["12_3"].time_left_s, None);
    }

    #[test]
    fn time_left_parses_as_slurm_writes_it() {
        assert_eq!(parse_time_left("0:05"), Some(5.0));
        assert_eq!(parse_time_left("1:02:03"), Some(3723.0));
        assert_eq!(parse_time_left("2-01:00:00"), Some(2.0 * 86_400.0 + 3600.0));
        assert_eq!(parse_time_left("UNLIMITED"), Some(f64::INFINITY));
        assert_eq!(parse_time_left("NOT_SET"), None);
    }

    #[test]
    fn jobcomp_lines_give_the_final_state() {
        let line = "JobId=3 UserId=root(0) Name=mpcfolio-ab JobState=TIMEOUT Partition=debug \
                    TimeLimit=1 NodeList=localhost ArrayJobId=2 ArrayTaskId=1 ExitCode=0:15";
        let state = final_from_fields(&fields(line)).unwrap();
        assert_eq!(state.state, "TIMEOUT");
        assert_eq!(state.exit_code, "0:15");
        assert_eq!(state.time_limit, "1");
        assert_eq!(state.node, "localhost");
    }
}
