//! `mpcfolio tune model`: find the best dynamics model for a dataset; `mpcfolio tune control`:
//! find the best controller (model, cost and optimizer) for a benchmark's task.

use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mpcfolio_core::bo::optimizer::InitialDesign;
use mpcfolio_core::control::controller_file::StateBound;
use mpcfolio_core::data::read_npz;
use mpcfolio_core::portfolio::warm_start::{portfolio_members, warm_start, PortfolioSource};
use mpcfolio_core::portfolio::Portfolio;
use mpcfolio_core::tune::autoselect::autoselect_space;
use mpcfolio_core::tune::control_tuner::portfolio::{resolve_warm_start, WarmStartSource};
use mpcfolio_core::tune::control_tuner::{
    check_system, select_optimizers, tune_control, ControlTuningSpec, Event, GoalRange, Init, Mode,
    Transformers,
};
use mpcfolio_core::tune::evaluate::Protocol;
use mpcfolio_core::tune::model_tuner::{select_classes, tune_models, ModelTuningSpec};
use mpcfolio_core::tune::worker::WorkerPool;
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum TuneCommand {
    /// Tune the model class and its hyperparameters by cross-validated one-step RMSE.
    Model(ModelArgs),
    /// Tune a controller (model, quadratic cost, optimizer) for a benchmark's task, scored in
    /// closed loop on surrogate models tuned on half of the data; writes RUN/controller.json
    /// for `mpcfolio control eval --controller RUN`.
    Control(ControlArgs),
}

/// How a model configuration is scored: `tune model`'s and `model score`'s evaluator.
#[derive(Args, Debug)]
pub(crate) struct EvaluatorArgs {
    /// k-fold cross-validation by trajectory.
    #[arg(long, default_value_t = 3, conflicts_with = "holdout")]
    pub folds: usize,
    /// Hold out this fraction of the trajectories instead of cross-validating.
    #[arg(long)]
    pub holdout: Option<f64>,
    /// Prediction horizon of the RMSE (1 = one-step).
    #[arg(long, default_value_t = 1)]
    pub horizon: usize,
}

impl EvaluatorArgs {
    pub(crate) fn protocol(&self, seed: u64) -> Protocol {
        match self.holdout {
            Some(fraction) => Protocol::Holdout { fraction, seed },
            None => Protocol::KFold {
                folds: self.folds,
                seed,
            },
        }
    }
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
    /// The warm start: `default` (the portfolio shipped in this binary), a portfolio file, or
    /// `none` (the --init design). Its first --portfolio-size members are evaluated first, in
    /// order, then BO continues (the paper's method).
    #[arg(long, default_value = "default")]
    portfolio: String,
    /// How many of the portfolio's members to evaluate first.
    #[arg(long, default_value_t = 10)]
    portfolio_size: usize,
    /// Refuse a portfolio member that does not fit the space instead of skipping it.
    #[arg(long)]
    strict: bool,
    /// Initial design when there is no portfolio: sobol (SMAC's size rule) or default.
    #[arg(long, default_value = "sobol")]
    init: String,
    #[command(flatten)]
    eval: EvaluatorArgs,
    /// Parallel evaluations (worker processes).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Seconds an evaluation may take before it is stopped and recorded as timed out.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The run directory.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out without repeating or losing a trial.
    #[arg(long)]
    resume: bool,
}

#[derive(Args, Debug)]
pub struct ControlArgs {
    /// The benchmark whose task the controller is tuned for (its simulator gives the control
    /// bounds and the logged true-dynamics score).
    #[arg(long)]
    benchmark: String,
    /// The dataset (.npz), recorded on the benchmark's system.
    #[arg(long)]
    data: PathBuf,
    /// Number of controller trials.
    #[arg(long, default_value_t = 100)]
    iters: usize,
    /// end-to-end (one joint space of model, cost and optimizer) or two-stage (tune the model
    /// by one-step RMSE first, then fix it and tune cost and optimizer).
    #[arg(long, default_value = "end-to-end", value_parser = super::names_of::<Mode>())]
    mode: Mode,
    /// The controller's model classes: `auto` (MLP, ARX, Koopman, SINDy, ApproximateGP),
    /// `all`, or a comma-separated list.
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    models: Vec<String>,
    /// Optimizers: `auto` (every registered one but the Zero baseline), `all`, or a list.
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    optimizers: Vec<String>,
    /// The classes the surrogate model is tuned over (`auto`, `all` or a list).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    surrogate_models: Vec<String>,
    /// Trials of the surrogate's tuning (3-fold CV on the surrogate half, started from the
    /// model portfolio). 20 by default, not the reference's 100, so that a 50-trial cart-pole
    /// run stays within 15 minutes on 2 cores (BENCHMARKS.md, "Control tuning from its
    /// defaults").
    #[arg(long, default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_SURROGATE_ITERATIONS)]
    surrogate_iters: usize,
    /// The surrogate's tuning (and a two-stage model's) scores h-step open-loop RMSE instead
    /// of one-step (1, the reference's).
    #[arg(long = "surrogate-horizon", default_value_t = 1)]
    surrogate_horizon: usize,
    /// Two-stage: trials of the model's tuning on the SysID half (default: --surrogate-iters).
    #[arg(long)]
    model_iters: Option<usize>,
    /// Extra surrogates: the tuned surrogate's configuration fitted on this many bootstrap
    /// resamples of the surrogate half; the score is the median over all surrogates. 2 by
    /// default: one surrogate alone can be optimistic exactly where BO pushes it (cart-pole
    /// seed 1 crowned a trial that its surrogate scored 3.45 and the true dynamics 8.10); the
    /// median of three cut the worst of three seeds' incumbents from 8.10 to 4.20 s and their
    /// mean from 4.22 to 3.00 s, and a 50-trial run still fits in 15 minutes (BENCHMARKS.md,
    /// "Control tuning from its defaults"). 0 is the reference's single surrogate.
    #[arg(long, default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_BOOTSTRAPS)]
    bootstraps: usize,
    /// A trial's score over its surrogates: this quantile of their scores (numpy's, linear).
    /// 0.75 by default, halfway between the middle of three surrogates and the worst: on five
    /// cart-pole runs with three surrogates, selecting by it would have crowned 2.05–3.05 s on
    /// the true dynamics where the median crowned up to 4.55 (BENCHMARKS.md, "Control tuning
    /// from its defaults"). 0.5 is the reference's median; with one surrogate it does not
    /// matter.
    #[arg(long, default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_SURROGATE_QUANTILE)]
    surrogate_quantile: f64,
    /// Initial design of the controller's BO: sobol (SMAC's size rule) or default.
    #[arg(long, default_value = "sobol", value_parser = super::names_of::<Init>())]
    init: Init,
    /// λ of BO's objective, score + λ·progress, where progress is the time-integrated scaled
    /// distance to the task's goal set (README: "The objective"). The tables show the task
    /// score alone. 0 is the reference's objective. Default: 0.1 where the task has a goal set,
    /// 0 for reward-scored tasks (their reward is dense already).
    #[arg(long = "progress-weight")]
    progress_weight: Option<f64>,
    /// Parallel evaluations (worker processes).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Seconds an evaluation (a model trial, a fit or a controller trial) may take before it
    /// is stopped and recorded as timed out. A controller trial stops as soon as its
    /// episodes' pace says they cannot end in time, instead of holding a worker until then.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
    /// Offer the GaussRegTransformer (a tuned switch and weight: a pull towards the data's
    /// states, w·(x−μ)ᵀΣ⁻¹(x−μ)).
    #[arg(long)]
    gauss_reg: bool,
    /// Tune the goal of these states: NAME=LO:HI, comma-separated (default: the task's goal).
    #[arg(long, value_delimiter = ',', value_parser = parse_range, allow_hyphen_values = true)]
    tunable_goal: Vec<(String, f64, f64)>,
    /// State bounds of the task: NAME=LO:HI, comma-separated. Episodes that leave them end
    /// infeasible; a tuned `state_bounds` (delete | keep) chooses whether the optimizer's
    /// problem holds them (keep only with direct transcription).
    #[arg(long, value_delimiter = ',', value_parser = parse_range, allow_hyphen_values = true)]
    state_bounds: Vec<(String, f64, f64)>,
    /// Round every control to an integer (the Rounded wrapper).
    #[arg(long)]
    round_controls: bool,
    /// The controller's warm start, evaluated first, in order, instead of the --init design:
    /// `default` (the shipped control portfolio, built on pendulum, double integrator, acrobot
    /// and reacher, never on the run's own benchmark), `none` (the --init design alone: the
    /// reference's protocol), or a file: a control portfolio (`meta control`), a JSON array of
    /// (partial) joint configurations, or a portfolio file whose members are. A member that
    /// gives no model plans with the tuned surrogate's configuration; other missing
    /// hyperparameters take their defaults.
    #[arg(long, default_value = "default")]
    warm_start: String,
    /// How many control portfolio members to start from.
    #[arg(long = "warm-start-size", default_value_t = 8)]
    warm_start_size: usize,
    /// Refuse a control portfolio member that does not map onto this robot, instead of
    /// skipping it with a warning.
    #[arg(long)]
    strict: bool,
    /// The model portfolio: `default` (shipped in this binary), a portfolio file, or `none`.
    /// Its first --portfolio-size members start the surrogate's model tuning and give the
    /// models of the controller's initial design (unless --warm-start gives that design).
    #[arg(long, default_value = "default")]
    portfolio: String,
    /// How many of the portfolio's members to use.
    #[arg(long, default_value_t = 10)]
    portfolio_size: usize,
    /// Seeds the split, the surrogates, the BO and the controllers.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The run directory.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run in --out without repeating or losing a trial.
    #[arg(long)]
    resume: bool,
}

/// Core's field names → this command's flags (core names its own fields; see
/// `Error::with_names`).
const MODEL_FLAGS: &[(&str, &str)] = &[
    ("iterations", "--iters"),
    ("classes", "--models"),
    ("horizon", "--horizon"),
    ("folds", "--folds"),
    ("jobs", "--jobs"),
    ("portfolio_size", "--portfolio-size"),
];

const CONTROL_FLAGS: &[(&str, &str)] = &[
    ("iterations", "--iters"),
    ("surrogate_iterations", "--surrogate-iters"),
    ("surrogate_horizon", "--surrogate-horizon"),
    ("surrogate_quantile", "--surrogate-quantile"),
    ("progress_weight", "--progress-weight"),
    ("model_iterations", "--model-iters"),
    ("classes", "--models"),
    ("optimizers", "--optimizers"),
    ("mode", "--mode"),
    ("init", "--init"),
    ("tunable_goal", "--tunable-goal"),
    ("state_bounds", "--state-bounds"),
    ("data", "--data"),
    ("horizon", "--horizon"),
    ("folds", "--folds"),
    ("jobs", "--jobs"),
    ("portfolio_size", "--portfolio-size"),
];

pub fn run(cmd: TuneCommand) -> Result<()> {
    match cmd {
        TuneCommand::Model(a) => tune_model(a).map_err(|e| {
            e.with_names(MODEL_FLAGS)
                .with_names_in_files(&[("resume", "--resume")])
        }),
        TuneCommand::Control(a) => tune_control_command(a).map_err(|e| {
            e.with_names(CONTROL_FLAGS)
                .with_names_in_files(&[("resume", "--resume")])
        }),
    }
}

/// `--jobs` and `--timeout` checked (once, in core) before anything starts.
pub(crate) fn check_workers(jobs: usize, timeout: f64) -> Result<std::time::Duration> {
    mpcfolio_core::tune::worker::check_pool(jobs, timeout)
        .map_err(|e| e.with_names(&[("jobs", "--jobs"), ("timeout", "--timeout")]))
}

/// Worker processes of this binary (`mpcfolio worker`), their stderr appended to
/// `out/workers.log`. Each gets cores / jobs threads for its own parallel work (a trial's
/// surrogates, MPPI's rollouts), so `--jobs` workers do not oversubscribe the cores; an
/// explicit `RAYON_NUM_THREADS` is passed on unchanged.
pub(crate) fn worker_pool(out: &std::path::Path, jobs: usize, timeout: f64) -> Result<WorkerPool> {
    worker_pool_sharing(out, jobs, jobs, timeout)
}

/// A pool of `jobs` workers, one of several that run `all_workers` in all on this machine:
/// the cores are shared out over all of them.
pub(crate) fn worker_pool_sharing(
    out: &std::path::Path,
    jobs: usize,
    all_workers: usize,
    timeout: f64,
) -> Result<WorkerPool> {
    let limit = check_workers(jobs, timeout)?;
    // Only now, with the arguments checked, is anything created.
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let log_path = out.join("workers.log");
    let (exe, leading) = crate::self_command()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / all_workers.max(jobs).max(1)).max(1);
    let pool = WorkerPool::new(
        jobs,
        limit,
        Box::new(move || {
            let mut c = std::process::Command::new(&exe);
            c.args(&leading)
                .arg("worker")
                .env(crate::cli::WORKER_PARENT, std::process::id().to_string());
            if std::env::var_os("RAYON_NUM_THREADS").is_none() {
                c.env("RAYON_NUM_THREADS", threads.to_string());
            }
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
    Ok(match crate::host_interrupt() {
        Some(flag) => pool.interrupt_on(flag),
        None => pool,
    })
}

fn tune_control_command(a: ControlArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let (mode, init) = (a.mode, a.init);
    check_workers(a.jobs, a.timeout)?;
    // Each bootstrap surrogate is a model fit (documented in the README).
    mpcfolio_core::fsutil::check_cap(a.bootstraps as u128, 1000, "tune control", "--bootstraps")?;
    let bench = registry
        .benchmark(&a.benchmark)
        .map_err(|e| e.context_as("benchmark", "--benchmark"))?;
    let system = bench.simulator()?.system().clone();
    let classes = select_classes(&registry, &a.models)?;
    let surrogate_classes = select_classes(&registry, &a.surrogate_models)?;
    let optimizers = select_optimizers(&registry, &a.optimizers)?;
    let data = read_npz(&a.data)?;
    check_system(&data, &a.data, &a.benchmark, &system)?;
    let (portfolio, mut notes) = portfolio_members(
        PortfolioSource::named(&a.portfolio, default_portfolio)?,
        a.portfolio_size,
        &data.content_hash(),
    )?;
    let control_start = resolve_warm_start(
        &WarmStartSource::parse(&a.warm_start),
        bench.name(),
        &registry,
        &data,
        &a.optimizers,
        a.warm_start_size,
        a.strict,
    )?;
    if !control_start.names.is_empty() {
        notes.push(format!(
            "warm start: {} ({})",
            control_start.names.join(", "),
            a.warm_start
        ));
    }
    notes.extend(
        control_start
            .notes
            .iter()
            .map(|n| format!("warm start: {n}")),
    );
    let spec = ControlTuningSpec {
        benchmark: bench.name().to_string(),
        mode,
        iterations: a.iters,
        classes: classes.iter().map(|c| c.name().to_string()).collect(),
        optimizers: optimizers.iter().map(|o| o.name().to_string()).collect(),
        surrogate_classes: surrogate_classes
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
        surrogate_iterations: a.surrogate_iters,
        surrogate_horizon: a.surrogate_horizon,
        model_iterations: a.model_iters.unwrap_or(a.surrogate_iters),
        bootstraps: a.bootstraps,
        surrogate_quantile: a.surrogate_quantile,
        init,
        seed: a.seed,
        transformers: Transformers {
            gauss_reg: a.gauss_reg,
            tunable_goal: a
                .tunable_goal
                .iter()
                .map(|(state, lower, upper)| GoalRange {
                    state: state.clone(),
                    lower: *lower,
                    upper: *upper,
                })
                .collect(),
            state_bounds: a
                .state_bounds
                .iter()
                .map(|(state, lower, upper)| StateBound {
                    state: state.clone(),
                    lower: *lower,
                    upper: *upper,
                })
                .collect(),
            round: a.round_controls,
        },
        warm_start: control_start.members,
        warm_start_source: control_start.source,
        model_portfolio: portfolio
            .map(|p| p.members.into_iter().map(|(_, c)| c).collect())
            .unwrap_or_default(),
        progress_weight: a.progress_weight.unwrap_or(if bench.task().has_goal() {
            mpcfolio_core::tune::control_tuner::DEFAULT_PROGRESS_WEIGHT
        } else {
            0.0
        }),
    };
    let mut pool = crate::cli::executor::executor(&a.out, a.jobs, a.timeout, &a.executor)?;
    let style =
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} trials, {msg} ({elapsed})")
            .expect("template");
    let mut bar: Option<(&'static str, ProgressBar)> = None;
    let started = std::time::Instant::now();
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{s:.4}"));
    let summary = tune_control(
        &a.out,
        a.resume,
        &spec,
        &registry,
        &data,
        &a.data,
        &mut *pool,
        &mut |event| match event {
            Event::Stage(line) => {
                if let Some((_, b)) = bar.take() {
                    b.finish_and_clear();
                }
                // The portfolio's notes, once the run has passed its checks.
                for note in notes.drain(..) {
                    eprintln!("{note}");
                }
                eprintln!("{line}");
            }
            Event::ModelTrial { stage, progress } => {
                let b = match &bar {
                    Some((s, b)) if *s == stage => b,
                    _ => {
                        if let Some((_, b)) = bar.take() {
                            b.finish_and_clear();
                        }
                        let b = ProgressBar::new(progress.total as u64).with_style(style.clone());
                        b.set_prefix(stage);
                        &bar.insert((stage, b)).1
                    }
                };
                b.set_position(progress.finished as u64);
                if let Some(best) = progress.incumbent {
                    b.set_message(format!(
                        "best CV RMSE {:.6} ({})",
                        best.score.unwrap_or(f64::NAN),
                        best.class
                    ));
                }
            }
            Event::Trial {
                finished,
                total,
                last,
                incumbent,
            } => {
                let b = match &bar {
                    Some(("controller", b)) => b,
                    _ => {
                        if let Some((_, b)) = bar.take() {
                            b.finish_and_clear();
                        }
                        let b = ProgressBar::new(total as u64).with_style(style.clone());
                        b.set_prefix("controller");
                        &bar.insert(("controller", b)).1
                    }
                };
                let what = match last.status {
                    mpcfolio_core::bo::optimizer::Status::Success => format!(
                        "score {} (true dynamics {}), {:.2} ms/step",
                        fmt(last.score),
                        fmt(last.true_score),
                        1e3 * last.mean_solve_s.unwrap_or(0.0)
                    ),
                    status => format!("{status:?}: {}", last.message),
                };
                b.suspend(|| {
                    eprintln!(
                        "trial {finished}/{total} (#{}) {} + {}: {what} [{:.1} s]",
                        last.id, last.model, last.optimizer, last.wall_s
                    )
                });
                b.set_position(finished as u64);
                if let Some(best) = incumbent {
                    b.set_message(format!(
                        "best {} ({} + {})",
                        fmt(best.score),
                        best.model,
                        best.optimizer
                    ));
                }
            }
        },
    )?;
    if let Some((_, b)) = bar.take() {
        b.finish_and_clear();
    }
    let failed = summary.trials.iter().filter(|t| t.score.is_none()).count();
    println!(
        "{} trials in {:.1} s ({} resumed from disk, {failed} failed; {} surrogate{}, {} hyperparameters)",
        summary.trials.len(),
        started.elapsed().as_secs_f64(),
        summary.resumed,
        summary.surrogates.len(),
        if summary.surrogates.len() == 1 { "" } else { "s" },
        summary.space_size
    );
    println!(
        "incumbent: trial {} {} + {} with surrogate score {:.4} (true dynamics {})",
        summary.incumbent.trial,
        summary.incumbent.model,
        summary.incumbent.optimizer,
        summary.incumbent.score,
        fmt(summary.incumbent.true_score)
    );
    println!("  {}", summary.incumbent.config);
    println!(
        "controller saved to {} (run it with `mpcfolio control eval --controller {}`)",
        summary.controller_path.display(),
        a.out.display()
    );
    crate::cli::write_report(&a.out);
    Ok(())
}

fn tune_model(a: ModelArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let classes = select_classes(&registry, &a.models)?;
    let space = autoselect_space(&classes)?;
    let data = read_npz(&a.data)?;
    check_workers(a.jobs, a.timeout)?;
    let protocol = a.eval.protocol(a.seed);
    // Fold and horizon checks before any worker starts.
    mpcfolio_core::tune::evaluate::splits(&protocol, data.trajectories().len())
        .map_err(|e| e.in_file(&a.data))?;
    let longest = data
        .trajectories()
        .iter()
        .map(|t| t.len())
        .max()
        .unwrap_or(0);
    if a.eval.horizon == 0 || a.eval.horizon >= longest {
        return Err(Error::invalid(
            a.data.display().to_string(),
            "--horizon",
            format!(
                "{} is not in 1..{longest}: the longest trajectory has {longest} states",
                a.eval.horizon
            ),
        ));
    }
    let cold = || match a.init.as_str() {
        "sobol" => Ok(InitialDesign::smac_sobol(&space, a.iters)),
        "default" => Ok(InitialDesign::Default),
        other => Err(Error::invalid(
            "tune model",
            "--init",
            format!("`{other}` is not sobol or default"),
        )),
    };
    let (start, notes) = warm_start(
        PortfolioSource::named(&a.portfolio, default_portfolio)?,
        a.portfolio_size,
        a.strict,
        &space,
        &data.content_hash(),
    )?;
    let (initial_design, portfolio) = match start {
        Some((configurations, source, offered)) => (
            InitialDesign::portfolio(configurations, offered, cold()?, &space, a.seed)?,
            Some(source),
        ),
        None => (cold()?, None),
    };
    if a.iters == 0 {
        return Err(Error::invalid(
            "tune model",
            "--iters",
            "must be at least 1, got 0",
        ));
    }
    let spec = ModelTuningSpec {
        iterations: a.iters,
        classes: classes.iter().map(|c| c.name().to_string()).collect(),
        protocol,
        horizon: a.eval.horizon,
        seed: a.seed,
        initial_design,
        portfolio,
        time_budget_s: None,
        retrain: true,
    };
    let mut pool = crate::cli::executor::executor(&a.out, a.jobs, a.timeout, &a.executor)?;
    for note in &notes {
        eprintln!("{note}");
    }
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
        &mut *pool,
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
    if let Some(path) = &summary.model_path {
        println!("model saved to {}", path.display());
    }
    crate::cli::write_report(&a.out);
    Ok(())
}

/// NAME=LO:HI with finite LO ≤ HI (run and controller files are JSON, which has no ±inf).
fn parse_range(text: &str) -> std::result::Result<(String, f64, f64), String> {
    let (name, range) = text
        .split_once('=')
        .ok_or_else(|| format!("`{text}`: expected NAME=LO:HI"))?;
    let (lo, hi) = range
        .split_once(':')
        .ok_or_else(|| format!("`{text}`: expected NAME=LO:HI"))?;
    let number = |v: &str| {
        v.trim()
            .parse::<f64>()
            .map_err(|_| format!("`{text}`: `{v}` is not a number"))
    };
    let (lo, hi) = (number(lo)?, number(hi)?);
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(format!(
            "`{text}`: LO and HI must be finite (for a one-sided bound give a large number)"
        ));
    }
    if lo > hi {
        return Err(format!("`{text}`: need LO ≤ HI"));
    }
    Ok((name.trim().to_string(), lo, hi))
}

/// A duration: seconds, or a number with `s`, `m`, `min` or `h` (`30m`, `1.5h`, `90s`).
pub(crate) fn parse_duration(text: &str) -> std::result::Result<f64, String> {
    let t = text.trim();
    let (number, scale) = if let Some(n) = t.strip_suffix("min") {
        (n, 60.0)
    } else if let Some(n) = t.strip_suffix('h') {
        (n, 3600.0)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60.0)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else {
        (t, 1.0)
    };
    match number.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
        _ => Err(format!(
            "`{text}` is not a positive duration (e.g. 30m, 1.5h, 90s)"
        )),
    }
}

/// The shipped default portfolio, when this build has one (`portfolios/default/portfolio.json`).
pub(crate) fn default_portfolio() -> Result<Option<Portfolio>> {
    mod embedded {
        include!(concat!(env!("OUT_DIR"), "/default_portfolio.rs"));
    }
    embedded::DEFAULT_PORTFOLIO
        .map(|text| Portfolio::from_json_str(text, "the default portfolio"))
        .transpose()
}
