//! `mpcfolio tune model`: find the best dynamics model for a dataset.

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mpcfolio_core::bo::optimizer::InitialDesign;
use mpcfolio_core::data::read_npz;
use mpcfolio_core::portfolio::Portfolio;
use mpcfolio_core::tune::autoselect::autoselect_space;
use mpcfolio_core::tune::evaluate::Protocol;
use mpcfolio_core::tune::model_tuner::{
    fit_portfolio, select_classes, tune_models, ModelTuningSpec,
};
use mpcfolio_core::tune::worker::WorkerPool;
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Subcommand, Debug)]
pub enum TuneCommand {
    /// Tune the model class and its hyperparameters by cross-validated one-step RMSE.
    Model(ModelArgs),
}

#[derive(Args, Debug)]
pub struct ModelArgs {
    /// The dataset (.npz).
    #[arg(long)]
    data: PathBuf,
    /// Number of trials (configurations evaluated).
    #[arg(long, default_value_t = 100)]
    iters: usize,
    /// `auto` (the reference's AutoSelect classes: MLP, ARX, Koopman, SINDy, ApproximateGP),
    /// `all` (every class, with ARMLP and the exact GP), or a comma-separated list (mlp,arx,…).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    models: Vec<String>,
    /// A portfolio whose members are evaluated first, in order (warm start), or `none`.
    #[arg(long, default_value = "none")]
    portfolio: String,
    /// Refuse a portfolio member that does not fit the space instead of skipping it.
    #[arg(long)]
    strict: bool,
    /// Initial design when there is no portfolio: sobol (SMAC's size rule) or default.
    #[arg(long, default_value = "sobol")]
    init: String,
    /// k-fold cross-validation by trajectory.
    #[arg(long, default_value_t = 3, conflicts_with = "holdout")]
    folds: usize,
    /// Hold out this fraction of the trajectories instead of cross-validating.
    #[arg(long)]
    holdout: Option<f64>,
    /// Prediction horizon of the RMSE (1 = one-step).
    #[arg(long, default_value_t = 1)]
    horizon: usize,
    /// Parallel evaluations (worker processes).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Seconds an evaluation may take before it is stopped and recorded as timed out.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The run directory.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out without repeating or losing a trial.
    #[arg(long)]
    resume: bool,
}

pub fn run(cmd: TuneCommand) -> Result<()> {
    match cmd {
        TuneCommand::Model(a) => tune_model(a),
    }
}

fn tune_model(a: ModelArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let classes = select_classes(&registry, &a.models)?;
    let space = autoselect_space(&classes)?;
    let data = read_npz(&a.data)?;
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(Error::invalid(
            "tune model",
            "--timeout",
            format!("must be > 0 seconds, got {}", a.timeout),
        ));
    }
    let protocol = match a.holdout {
        Some(fraction) => Protocol::Holdout {
            fraction,
            seed: a.seed,
        },
        None => Protocol::KFold {
            folds: a.folds,
            seed: a.seed,
        },
    };
    // Fold and history checks before any worker starts.
    mpcfolio_core::tune::evaluate::splits(&protocol, data.trajectories().len())
        .map_err(|e| e.in_file(&a.data))?;
    let (initial_design, portfolio) = if a.portfolio == "none" {
        let design = match a.init.as_str() {
            "sobol" => InitialDesign::smac_sobol(&space, a.iters),
            "default" => InitialDesign::Default,
            other => {
                return Err(Error::invalid(
                    "tune model",
                    "--init",
                    format!("`{other}` is not sobol or default"),
                ))
            }
        };
        (design, None)
    } else {
        let path = PathBuf::from(&a.portfolio);
        let p = Portfolio::read(&path)?;
        let members: Vec<serde_json::Value> =
            p.members.iter().filter_map(|m| m.config.clone()).collect();
        if members.len() < p.members.len() {
            return Err(Error::invalid(
                &a.portfolio,
                "members",
                "some members have no configuration",
            ));
        }
        let (fit, skipped) = fit_portfolio(&space, &members);
        for (i, why) in &skipped {
            if a.strict {
                return Err(Error::invalid(
                    &a.portfolio,
                    format!("member {i} (`{}`)", p.members[*i].name),
                    why.clone(),
                ));
            }
            eprintln!(
                "warning: {}: member {i} (`{}`) does not fit the space and is skipped: {why}",
                a.portfolio, p.members[*i].name
            );
        }
        (
            InitialDesign::List {
                configurations: fit,
            },
            Some(a.portfolio.clone()),
        )
    };
    let spec = ModelTuningSpec {
        iterations: a.iters,
        classes: classes.iter().map(|c| c.name().to_string()).collect(),
        protocol,
        horizon: a.horizon,
        seed: a.seed,
        initial_design,
        portfolio,
    };
    std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
    let log_path = a.out.join("workers.log");
    // /proc/self/exe names the running binary even after it was replaced on disk (a rebuild
    // or reinstall during a long run); elsewhere the path it was started from.
    let proc_exe = std::path::Path::new("/proc/self/exe");
    let exe = if proc_exe.exists() {
        proc_exe.to_path_buf()
    } else {
        std::env::current_exe().map_err(|e| Error::io("mpcfolio", e))?
    };
    let mut pool = WorkerPool::new(
        a.jobs,
        Duration::from_secs_f64(a.timeout),
        Box::new(move || {
            let mut c = std::process::Command::new(&exe);
            c.arg("worker");
            if let Ok(log) = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log_path)
            {
                c.stderr(log);
            }
            c
        }),
    )?;
    let bar = ProgressBar::new(a.iters as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} trials, {msg} ({elapsed})")
            .expect("template"),
    );
    bar.set_prefix("tuning");
    let started = std::time::Instant::now();
    let summary = tune_models(
        &a.out,
        a.resume,
        &spec,
        &classes,
        &data,
        &a.data,
        &mut pool,
        &mut |p| {
            bar.set_position(p.finished as u64);
            if let Some(best) = p.incumbent {
                bar.set_message(format!(
                    "best {:.6} ({})",
                    best.score.unwrap_or(f64::NAN),
                    best.class
                ));
            }
        },
    )?;
    bar.finish_and_clear();
    let failed = summary.trials.iter().filter(|t| t.score.is_none()).count();
    println!(
        "{} trials in {:.1} s ({} resumed from disk, {failed} failed)",
        summary.trials.len(),
        started.elapsed().as_secs_f64(),
        summary.resumed
    );
    println!(
        "incumbent: trial {} {} with CV RMSE {:.6}",
        summary.incumbent.trial, summary.incumbent.class, summary.incumbent.score
    );
    println!("  {}", summary.incumbent.config);
    println!("model saved to {}", summary.model_path.display());
    Ok(())
}
