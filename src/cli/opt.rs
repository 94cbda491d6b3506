//! `mpcfolio opt`: ask/tell Bayesian optimisation of any external program. The run directory
//! is the whole state: every call takes its lock, replays its log and appends to it, so a kill
//! between (or during) calls never loses or corrupts a trial.

use clap::{Args, Subcommand};
use mpcfolio_core::bo::optimizer::{InitialDesign, Settings, Status};
use mpcfolio_core::bo::run_dir::read_space;
use mpcfolio_core::bo::run_dir::OptRun;
use mpcfolio_core::portfolio::Portfolio;
use mpcfolio_core::{number, Error, Result};
use std::path::{Path, PathBuf};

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
            let mut run = OptRun::open(&dir)?;
            for _ in 0..n {
                let trial = run.ask()?;
                println!(
                    "{}",
                    serde_json::json!({"id": trial.id, "config": trial.config.to_json()})
                );
            }
            Ok(())
        }
        OptCommand::Tell(a) => {
            let mut run = OptRun::open(&a.dir)?;
            match (a.id, &a.config) {
                (Some(id), None) => {
                    run.tell(id, a.status, a.cost)
                        .map_err(|e| e.in_file(&a.dir))?;
                }
                (None, Some(text)) => {
                    let json: serde_json::Value = serde_json::from_str(text)
                        .map_err(|e| Error::invalid("opt tell", "--config", e.to_string()))?;
                    let config = run
                        .optimizer()
                        .space()
                        .configuration_from_json(&json)
                        .map_err(|e| Error::invalid("opt tell", "--config", e.to_string()))?;
                    let id = run
                        .tell_known(config, a.status, a.cost)
                        .map_err(|e| e.in_file(&a.dir))?;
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
    OptRun::create(&a.dir, &space, settings, &a.space.display().to_string())?;
    println!(
        "created {} ({} hyperparameters, initial design {})",
        a.dir.display(),
        space.len(),
        a.init
    );
    Ok(())
}

/// Reads without the lock (see [`OptRun::read`]).
fn show(dir: &Path, json: bool) -> Result<()> {
    let opt = &OptRun::read(dir)?;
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
