//! `mpcfolio opt`: ask/tell Bayesian optimisation of any external program. The run directory
//! is the whole state: every call takes its lock, replays its log and appends to it, so a kill
//! between (or during) calls never loses or corrupts a trial.

use clap::{Args, Subcommand};
use mpcfolio_core::bo::optimizer::{BoOptimizer, InitialDesign, Origin, Settings, Status};
use mpcfolio_core::fsutil::write_atomic_bytes;
use mpcfolio_core::portfolio::Portfolio;
use mpcfolio_core::space::{ConfigSpace, Configuration};
use mpcfolio_core::tune::store::{read_records, DirLock, JsonLog};
use mpcfolio_core::{number, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

const RUN_FORMAT: &str = "mpcfolio-opt-run";

#[derive(Subcommand, Debug)]
pub enum OptCommand {
    /// Create a run directory for a configuration space.
    Init(InitArgs),
    /// Propose configurations to evaluate: one JSON line each, `{"id": …, "config": {…}}`.
    Ask {
        #[arg(long)]
        dir: PathBuf,
        /// How many proposals (for parallel workers).
        #[arg(long, default_value_t = 1)]
        n: usize,
    },
    /// Report the result of a proposal, or of a configuration evaluated elsewhere.
    Tell(TellArgs),
    /// Show the trials and the incumbent.
    Show {
        #[arg(long)]
        dir: PathBuf,
        /// Print the run as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Debug)]
pub struct InitArgs {
    /// The space: our JSON or ConfigSpace's (`ConfigurationSpace.to_json()`).
    #[arg(long)]
    space: PathBuf,
    /// The run directory to create.
    #[arg(long)]
    dir: PathBuf,
    /// Initial design: sobol, random, default, or portfolio=FILE.
    #[arg(long, default_value = "sobol")]
    init: String,
    /// Size of a Sobol or random initial design (default: SMAC's min(10·#hyperparameters,
    /// budget/4)).
    #[arg(long)]
    n_init: Option<usize>,
    /// The number of evaluations planned, for the initial-design size rule.
    #[arg(long, default_value_t = 100)]
    budget: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Args, Debug)]
pub struct TellArgs {
    #[arg(long)]
    dir: PathBuf,
    /// The proposal's id (from `opt ask`).
    #[arg(long, conflicts_with = "config", required_unless_present = "config")]
    id: Option<u64>,
    /// A configuration (JSON object) evaluated without being asked for: a warm start.
    #[arg(long)]
    config: Option<String>,
    /// The cost (lower is better); required for a successful trial.
    #[arg(long, allow_negative_numbers = true)]
    cost: Option<f64>,
    /// success, crashed, timeout or invalid.
    #[arg(long, default_value = "success", value_parser = super::names_of::<Status>())]
    status: Status,
}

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

pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::invalid(path.display().to_string(), "JSON", e.to_string()))
}

pub fn read_space(path: &Path) -> Result<ConfigSpace> {
    ConfigSpace::from_any_json(&read_json(path)?).map_err(|e| e.in_file(path))
}

/// A run directory opened under its lock, with the optimiser rebuilt from the log.
struct Run {
    _lock: DirLock,
    log: JsonLog,
    optimizer: BoOptimizer,
}

impl Run {
    fn open(dir: &Path) -> Result<Run> {
        check_run_dir(dir)?;
        let lock = DirLock::acquire(dir)?;
        let (log, events) = JsonLog::open::<Event>(&dir.join("trials.jsonl"))?;
        Ok(Run {
            optimizer: replay(dir, events)?,
            _lock: lock,
            log,
        })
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

pub fn run(cmd: OptCommand) -> Result<()> {
    match cmd {
        OptCommand::Init(a) => init(a),
        OptCommand::Ask { dir, n } => {
            if n == 0 {
                return Err(Error::invalid(
                    "opt ask",
                    "--n",
                    "must be at least 1, got 0",
                ));
            }
            // Documented in the README: one call proposes at most this many.
            mpcfolio_core::fsutil::check_cap(n as u128, 100_000, "opt ask", "--n")?;
            let mut run = Run::open(&dir)?;
            for _ in 0..n {
                let trial = run.optimizer.ask()?;
                run.log.append(&Event::Ask {
                    id: trial.id,
                    config: trial.config.clone(),
                    origin: trial.origin,
                    unix_time: now(),
                })?;
                println!(
                    "{}",
                    serde_json::json!({"id": trial.id, "config": trial.config.to_json()})
                );
            }
            Ok(())
        }
        OptCommand::Tell(a) => {
            let mut run = Run::open(&a.dir)?;
            match (a.id, &a.config) {
                (Some(id), None) => {
                    run.optimizer
                        .tell(id, a.status, a.cost)
                        .map_err(|e| e.in_file(&a.dir))?;
                    run.log.append(&Event::Tell {
                        id,
                        status: a.status,
                        cost: a.cost,
                        unix_time: now(),
                    })?;
                }
                (None, Some(text)) => {
                    let json: serde_json::Value = serde_json::from_str(text)
                        .map_err(|e| Error::invalid("opt tell", "--config", e.to_string()))?;
                    let config = run
                        .optimizer
                        .space()
                        .configuration_from_json(&json)
                        .map_err(|e| Error::invalid("opt tell", "--config", e.to_string()))?;
                    let id = run
                        .optimizer
                        .tell_known(&config, a.status, a.cost)
                        .map_err(|e| e.in_file(&a.dir))?;
                    run.log.append(&Event::Known {
                        id,
                        config,
                        status: a.status,
                        cost: a.cost,
                        unix_time: now(),
                    })?;
                    println!("{}", serde_json::json!({"id": id}));
                }
                _ => unreachable!("clap requires exactly one of --id and --config"),
            }
            Ok(())
        }
        OptCommand::Show { dir, json } => show(&dir, json),
    }
}

fn init(a: InitArgs) -> Result<()> {
    let space = read_space(&a.space)?;
    if space.is_empty() {
        return Err(Error::invalid(
            a.space.display().to_string(),
            "hyperparameters",
            "the space has none: there is nothing to tune",
        ));
    }
    let design = match a.init.as_str() {
        "sobol" => match a.n_init {
            Some(n) => InitialDesign::Sobol { n },
            None => InitialDesign::smac_sobol(&space, a.budget),
        },
        "random" => InitialDesign::Random {
            n: a.n_init
                .unwrap_or_else(|| (10 * space.len()).min(a.budget / 4).max(1)),
        },
        "default" => InitialDesign::Default,
        other => match other.strip_prefix("portfolio=") {
            Some(file) => {
                let path = Path::new(file);
                let portfolio = Portfolio::read(path)?;
                let configurations = portfolio
                    .members
                    .iter()
                    .map(|m| {
                        let json = m.config.as_ref().ok_or_else(|| {
                            Error::invalid(
                                file,
                                format!("member `{}`", m.name),
                                "has no configuration (build the portfolio with --configs)",
                            )
                        })?;
                        space.configuration_from_json(json).map_err(|e| {
                            Error::invalid(file, format!("member `{}`", m.name), e.to_string())
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                InitialDesign::List { configurations }
            }
            None => {
                return Err(Error::invalid(
                    "opt init",
                    "--init",
                    format!("`{other}` is not sobol, random, default or portfolio=FILE"),
                ))
            }
        },
    };
    let settings = Settings::new(a.seed, design);
    // Building the optimiser checks the settings and the initial design against the space.
    BoOptimizer::new(space.clone(), settings.clone())?;
    if a.dir.join("run.json").exists() {
        return Err(Error::invalid(
            a.dir.display().to_string(),
            "run.json",
            "exists already: this directory holds a run",
        ));
    }
    std::fs::create_dir_all(&a.dir).map_err(|e| Error::io(&a.dir, e))?;
    let _lock = DirLock::acquire(&a.dir)?;
    let pretty = |v: &serde_json::Value| serde_json::to_vec_pretty(v).expect("JSON serialises");
    write_atomic_bytes(&a.dir.join("space.json"), &pretty(&space.to_json()))?;
    std::fs::File::create(a.dir.join("trials.jsonl"))
        .map_err(|e| Error::io(a.dir.join("trials.jsonl"), e))?;
    // run.json last: its presence marks a complete directory.
    let run = RunFile {
        format: RUN_FORMAT.into(),
        version: 1,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        space_source: a.space.display().to_string(),
        settings,
    };
    write_atomic_bytes(
        &a.dir.join("run.json"),
        &pretty(&serde_json::to_value(&run).expect("run serialises")),
    )?;
    println!(
        "created {} ({} hyperparameters, initial design {})",
        a.dir.display(),
        space.len(),
        a.init
    );
    Ok(())
}

/// Reads without the lock (a reader never waits for, or needs write access next to, a running
/// ask or tell): records are whole lines written at once, and a torn last one is skipped.
fn show(dir: &Path, json: bool) -> Result<()> {
    check_run_dir(dir)?;
    let events = read_records::<Event>(&dir.join("trials.jsonl"))?;
    let opt = &replay(dir, events)?;
    let trials = opt.trials();
    let count = |s: Option<Status>| trials.iter().filter(|t| t.status == s).count();
    if json {
        let v = serde_json::json!({
            "trials": trials,
            "incumbent": opt.incumbent(),
        });
        println!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        return Ok(());
    }
    println!(
        "{}: {} trials ({} succeeded, {} crashed, {} timed out, {} invalid, {} pending)",
        dir.display(),
        trials.len(),
        count(Some(Status::Success)),
        count(Some(Status::Crashed)),
        count(Some(Status::Timeout)),
        count(Some(Status::Invalid)),
        count(None),
    );
    for t in trials {
        let outcome = match (t.status, t.cost) {
            (None, _) => "pending".to_string(),
            (Some(Status::Success), Some(c)) => number::fixed6(c),
            (Some(s), _) => format!("{s:?}").to_lowercase(),
        };
        println!(
            "  {:>4}  {:<11} {:>14}  {}",
            t.id,
            format!("{:?}", t.origin).to_lowercase(),
            outcome,
            t.config
        );
    }
    match opt.incumbent() {
        Some(t) => println!(
            "incumbent: trial {} cost {} {}",
            t.id,
            number::short(t.cost.unwrap_or(f64::NAN)),
            t.config
        ),
        None => println!("incumbent: none yet"),
    }
    Ok(())
}
