//! The directory of an ask/tell run (`mpcfolio opt`): `space.json`, `run.json` (the settings)
//! and `trials.jsonl`, a log of every ask and tell. The directory is the whole state: each
//! change takes its lock, replays the log and appends to it (applied first, so a refused tell
//! is never logged), so a kill between or during calls never loses or corrupts a trial.

use super::optimizer::{BoOptimizer, Origin, Settings, Status, Trial};
use crate::fsutil::write_atomic_bytes;
use crate::space::{ConfigSpace, Configuration};
use crate::tune::store::{read_records, DirLock, JsonLog};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const RUN_FORMAT: &str = "mpcfolio-opt-run";

#[derive(Serialize, Deserialize)]
struct RunFile {
    format: String,
    version: u32,
    mpcfolio_version: String,
    space_source: String,
    settings: Settings,
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
enum Event {
    Ask {
        id: u64,
        config: Configuration,
        origin: Origin,
        unix_time: f64,
    },
    Tell {
        id: u64,
        status: Status,
        #[serde(skip_serializing_if = "Option::is_none")]
        cost: Option<f64>,
        unix_time: f64,
    },
    Known {
        id: u64,
        config: Configuration,
        status: Status,
        #[serde(skip_serializing_if = "Option::is_none")]
        cost: Option<f64>,
        unix_time: f64,
    },
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::invalid(path.display().to_string(), "JSON", e.to_string()))
}

/// A space file in our format or ConfigSpace's; errors name the file.
pub fn read_space(path: &Path) -> Result<ConfigSpace> {
    ConfigSpace::from_any_json(&read_json(path)?).map_err(|e| e.in_file(path))
}

/// A run directory opened under its lock, with the optimiser rebuilt from the log.
pub struct OptRun {
    _lock: DirLock,
    log: JsonLog,
    optimizer: BoOptimizer,
}

impl OptRun {
    /// Creates the run directory `dir` (refused when it holds a run). `space_source` names
    /// where the space came from, for the record.
    pub fn create(
        dir: &Path,
        space: &ConfigSpace,
        settings: Settings,
        space_source: &str,
    ) -> Result<()> {
        // Building the optimiser checks the settings and the initial design against the space.
        BoOptimizer::new(space.clone(), settings.clone())?;
        if dir.join("run.json").exists() {
            return Err(Error::invalid(
                dir.display().to_string(),
                "run.json",
                "exists already: this directory holds a run",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let _lock = DirLock::acquire(dir)?;
        let pretty = |v: &serde_json::Value| serde_json::to_vec_pretty(v).expect("JSON serialises");
        write_atomic_bytes(&dir.join("space.json"), &pretty(&space.to_json()))?;
        std::fs::File::create(dir.join("trials.jsonl"))
            .map_err(|e| Error::io(dir.join("trials.jsonl"), e))?;
        // run.json last: its presence marks a complete directory.
        let run = RunFile {
            format: RUN_FORMAT.into(),
            version: 1,
            mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
            space_source: space_source.to_string(),
            settings,
        };
        write_atomic_bytes(
            &dir.join("run.json"),
            &pretty(&serde_json::to_value(&run).expect("run serialises")),
        )
    }

    /// Opens `dir` for changes, under its lock.
    pub fn open(dir: &Path) -> Result<OptRun> {
        check_run_dir(dir)?;
        let lock = DirLock::acquire(dir)?;
        let (log, events) = JsonLog::open::<Event>(&dir.join("trials.jsonl"))?;
        Ok(OptRun {
            optimizer: replay(dir, events)?,
            _lock: lock,
            log,
        })
    }

    /// The run's optimiser as its log stands, read without the lock: a reader never waits for,
    /// or needs write access next to, a running ask or tell (records are whole lines written
    /// at once, and a torn last one is skipped).
    pub fn read(dir: &Path) -> Result<BoOptimizer> {
        check_run_dir(dir)?;
        replay(dir, read_records::<Event>(&dir.join("trials.jsonl"))?)
    }

    pub fn optimizer(&self) -> &BoOptimizer {
        &self.optimizer
    }

    /// A new proposal, logged.
    pub fn ask(&mut self) -> Result<Trial> {
        let trial = self.optimizer.ask()?;
        self.log.append(&Event::Ask {
            id: trial.id,
            config: trial.config.clone(),
            origin: trial.origin,
            unix_time: now(),
        })?;
        Ok(trial)
    }

    /// The result of proposal `id`, logged once the optimiser has accepted it.
    pub fn tell(&mut self, id: u64, status: Status, cost: Option<f64>) -> Result<()> {
        self.optimizer.tell(id, status, cost)?;
        self.log.append(&Event::Tell {
            id,
            status,
            cost,
            unix_time: now(),
        })
    }

    /// The result of a configuration evaluated without being asked for (a warm start); its
    /// new trial id.
    pub fn tell_known(
        &mut self,
        config: Configuration,
        status: Status,
        cost: Option<f64>,
    ) -> Result<u64> {
        let id = self.optimizer.tell_known(&config, status, cost)?;
        self.log.append(&Event::Known {
            id,
            config,
            status,
            cost,
            unix_time: now(),
        })?;
        Ok(id)
    }
}

fn check_run_dir(dir: &Path) -> Result<()> {
    if dir.join("run.json").exists() {
        Ok(())
    } else {
        Err(Error::invalid(
            dir.display().to_string(),
            "run.json",
            "missing: not a run directory (create one with `mpcfolio opt init`)",
        ))
    }
}

/// The optimiser of a run directory, rebuilt from its settings and the events of its log.
fn replay(dir: &Path, events: Vec<Event>) -> Result<BoOptimizer> {
    let run_path = dir.join("run.json");
    let run: RunFile = serde_json::from_value(read_json(&run_path)?)
        .map_err(|e| Error::invalid(run_path.display().to_string(), "run", e.to_string()))?;
    if run.format != RUN_FORMAT {
        return Err(Error::invalid(
            run_path.display().to_string(),
            "format",
            format!("`{}` is not {RUN_FORMAT}", run.format),
        ));
    }
    let space = read_space(&dir.join("space.json"))?;
    let mut optimizer = BoOptimizer::new(space, run.settings)?;
    let log_path = dir.join("trials.jsonl");
    let at = |i: usize, e: Error| {
        Error::invalid(
            log_path.display().to_string(),
            format!("line {}", i + 1),
            e.to_string(),
        )
    };
    for (i, event) in events.into_iter().enumerate() {
        match event {
            Event::Ask {
                id, config, origin, ..
            } => optimizer.restore_proposal(id, &config, origin),
            Event::Tell {
                id, status, cost, ..
            } => optimizer.tell(id, status, cost),
            Event::Known {
                config,
                status,
                cost,
                ..
            } => optimizer.tell_known(&config, status, cost).map(|_| ()),
        }
        .map_err(|e| at(i, e))?;
    }
    Ok(optimizer)
}
