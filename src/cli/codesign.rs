//! `mpcfolio codesign`: tune a robot's morphology and its controller together.

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mpcfolio_core::codesign::{
    run_codesign, BaseFile, CodesignEvent, CodesignMode, CodesignSpec, DataDrivenInner, DesignFile,
    DesignStatus, Inner,
};
use mpcfolio_core::tune::control_tuner::portfolio::WarmStartSource;
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;

const DEFAULT_INNER_OPTIMIZER: &str = "iLQR";

/// Core's field names → this command's flags.
pub(crate) const FLAGS: &[(&str, &str)] = &[
    ("designs", "--designs"),
    ("inner_iterations", "--inner-iters"),
    ("final_factor", "--final-factor"),
    ("plan_substeps", "--plan-substeps"),
    ("mode", "--mode"),
    ("trajectories", "--data-trajs"),
    ("steps", "--data-steps"),
    ("surrogate_iterations", "--surrogate-iters"),
    ("portfolio_size", "--portfolio-size"),
];

/// Search the design space of a robot (design.toml: part scales and lengths, masses, joint
/// efforts and damping, constraints) with an outer Bayesian optimisation, tuning each design's
/// MPC controller with the same inner budget; the best designs are re-tuned at a larger
/// budget, and RUN holds the best design's URDF, the Pareto front and designs.jsonl.
#[derive(Args, Debug)]
pub struct CodesignArgs {
    /// The robot: one of our URDF robots (cartpole-urdf, acrobot-urdf, hopper-urdf, …);
    /// defaults to the design file's `robot`.
    #[arg(long)]
    robot: Option<String>,
    /// A user's URDF file as the body that designs start from, in place of the robot's own.
    /// The robot (--robot or the design file's `robot`) gives the task and the controls, so
    /// the file must have the robot's moving joints (checked). A task of the user's own is
    /// not available yet.
    #[arg(long, conflicts_with = "mjcf")]
    urdf: Option<PathBuf>,
    /// A MuJoCo MJCF file (not available yet: co-design runs on our URDF robots).
    #[arg(long, conflicts_with_all = ["robot", "urdf"])]
    mjcf: Option<PathBuf>,
    /// The design space file (examples/codesign/*.toml).
    #[arg(long)]
    design: PathBuf,
    /// The run directory.
    #[arg(long)]
    out: PathBuf,
    /// Designs the outer BO evaluates, the default design included (joint mode: its trials
    /// number --designs × --inner-iters).
    #[arg(long, default_value_t = 50)]
    designs: usize,
    /// Control-tuning trials per design (the same for every design).
    #[arg(long = "inner-iters", default_value_t = 10)]
    inner_iters: usize,
    /// What the inner tuning plans with: the design's own simulator (`true-dynamics`, fast),
    /// or models learned from data generated on the design (`data-driven`: the whole AutoMPC
    /// loop per design, as `tune control` runs it; a design's score is its incumbent's on the
    /// true dynamics).
    #[arg(long, default_value = "true-dynamics")]
    inner: Inner,
    /// Data-driven: random-input trajectories generated on each design (the same seed for
    /// every design).
    #[arg(long = "data-trajs", default_value_t = 100)]
    data_trajs: usize,
    /// Data-driven: steps per trajectory.
    #[arg(long = "data-steps", default_value_t = 200)]
    data_steps: usize,
    /// Data-driven: the data's seed.
    #[arg(long = "data-seed", default_value_t = 100)]
    data_seed: u64,
    /// Data-driven: the controller's model classes (`auto`, `all` or a list, as `tune
    /// control --models`).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    models: Vec<String>,
    /// Data-driven: the classes the surrogates are tuned over.
    #[arg(
        long = "surrogate-models",
        default_value = "auto",
        value_delimiter = ','
    )]
    surrogate_models: Vec<String>,
    /// Data-driven: trials of each design's surrogate tuning (started from the model
    /// portfolio).
    #[arg(long = "surrogate-iters", default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_SURROGATE_ITERATIONS)]
    surrogate_iters: usize,
    /// Data-driven: bootstrap surrogates beside the tuned one (as `tune control`).
    #[arg(long, default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_BOOTSTRAPS)]
    bootstraps: usize,
    /// Data-driven: a trial's score over its surrogates is this quantile of theirs.
    #[arg(long = "surrogate-quantile", default_value_t = mpcfolio_core::tune::control_tuner::DEFAULT_SURROGATE_QUANTILE)]
    surrogate_quantile: f64,
    /// Data-driven: the model portfolio that starts each surrogate tuning (`default`, a
    /// file, or `none`), and how many of its members.
    #[arg(long, default_value = "default")]
    portfolio: String,
    #[arg(long = "portfolio-size", default_value_t = 10)]
    portfolio_size: usize,
    /// `nested`: outer BO over designs, inner control tuning per design. `joint`: one BO over
    /// a space of design and controller together, each trial one episode of its controller on
    /// its design (true-dynamics), --designs × --inner-iters trials in all (the nested mode's
    /// episodes); the finalists are re-tuned from their trials' controllers.
    #[arg(long, default_value = "nested")]
    mode: CodesignMode,
    /// Optimizers of the inner tuning (comma-separated). Default iLQR: with an exact model it
    /// is the fastest to plan a swing-up (MPPI and CEM sample hundreds of simulator rollouts
    /// per step).
    #[arg(long, value_delimiter = ',')]
    optimizers: Vec<String>,
    /// Start each design's inner tuning from the best controllers of the nearest designs
    /// evaluated so far (`nearest`), or cold (`none`).
    #[arg(long = "warm-start", default_value = "nearest")]
    warm_start: String,
    /// How many nearest designs warm-start an inner tuning.
    #[arg(long, default_value_t = 3)]
    neighbours: usize,
    /// The inner warm start of a design with no usable neighbour (the first designs): the
    /// shipped control portfolio (`default`), a control portfolio file, or `none`. Its members
    /// are mapped onto the robot by role and data range (README, "The warm start").
    #[arg(long = "inner-portfolio", default_value = "default")]
    inner_portfolio: String,
    /// How many control portfolio members start such a design.
    #[arg(long = "inner-portfolio-size", default_value_t = 3)]
    inner_portfolio_size: usize,
    /// How many of the best designs are re-tuned at the end (the default design is too).
    #[arg(long, default_value_t = 3)]
    finalists: usize,
    /// The finalists' re-tuning budget, as a multiple of --inner-iters.
    #[arg(long = "final-factor", default_value_t = 3)]
    final_factor: usize,
    /// λ of the inner objective score + λ·progress (distance to the goal set, unscaled).
    #[arg(long = "progress-weight", default_value_t = 0.1)]
    progress_weight: f64,
    /// Simulator steps per time step of the inner planner (a coarser integration plans
    /// faster; every episode runs at the robot's own). Default: the robot's own.
    #[arg(long = "plan-substeps")]
    plan_substeps: Option<usize>,
    /// Also tune every design cold (measures the warm start; doubles the inner work).
    #[arg(long = "cold-baseline")]
    cold_baseline: bool,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Parallel workers of the inner tuning.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Seconds per inner trial before it is stopped.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
    /// Continue the run in --out.
    #[arg(long)]
    resume: bool,
}

pub fn run(a: CodesignArgs) -> Result<()> {
    if let Some(path) = &a.mjcf {
        return Err(Error::invalid(
            path.display().to_string(),
            "--mjcf",
            "co-design of an MJCF file is not available yet; use --robot with one of our URDF \
             robots, or --urdf",
        ));
    }
    let warm_start = match a.warm_start.as_str() {
        "nearest" => true,
        "none" => false,
        other => return Err(Error::invalid("--warm-start", other, "use nearest or none")),
    };
    let registry = crate::wiring::registry()?;
    let design = DesignFile::read(&a.design)?;
    let robot = match (a.robot.clone(), &design.robot) {
        (Some(r), _) => r,
        (None, Some(r)) => r.clone(),
        (None, None) => {
            return Err(Error::invalid(
                a.design.display().to_string(),
                "robot",
                if a.urdf.is_some() {
                    "the file names no robot, and --urdf needs one for its task and controls: \
                     add robot = \"…\" or pass --robot"
                } else {
                    "the file names no robot: add robot = \"…\" or pass --robot"
                },
            ))
        }
    };

    let designer = registry
        .designer(&robot)
        .map_err(|e| e.context_as("co-design robot", "--robot"))?;
    // A user's file is checked before anything else is prepared (run_codesign checks it too).
    let base = match a.urdf.as_deref() {
        Some(path) => {
            let (base, text) = BaseFile::read(path)?;
            designer.rebase(&path.display().to_string(), &text)?;
            Some(base)
        }
        None => None,
    };
    // Errors about the file's content name the file (run_codesign checks it against the robot).
    let context = a.design.display().to_string();
    let optimizers = if a.optimizers.is_empty() {
        vec![DEFAULT_INNER_OPTIMIZER.to_string()]
    } else {
        a.optimizers.clone()
    };
    let inner_portfolio = WarmStartSource::parse(&a.inner_portfolio);
    let control_start = if warm_start && inner_portfolio != WarmStartSource::None {
        inner_portfolio_start(
            &registry,
            designer.robot(),
            &inner_portfolio,
            a.inner_portfolio_size,
            &optimizers,
        )?
    } else {
        Vec::new()
    };
    let data_driven = match a.inner {
        Inner::TrueDynamics => None,
        Inner::DataDriven => Some(data_driven_inner(&registry, &a)?),
    };
    let spec = CodesignSpec {
        design_source: context.clone(),
        robot: designer.robot().to_string(),
        design,
        designs: a.designs,
        inner_iterations: a.inner_iters,
        optimizers,
        seed: a.seed,
        warm_start,
        neighbours: a.neighbours,
        finalists: a.finalists,
        final_factor: a.final_factor,
        progress_weight: a.progress_weight,
        cold_baseline: a.cold_baseline,
        plan_substeps: a.plan_substeps,
        control_start,
        base,
        mode: a.mode,
        inner: a.inner,
        data_driven,
    };
    let mut pool = crate::cli::executor::executor(&a.out, a.jobs, a.timeout, &a.executor)?;
    let bar = ProgressBar::new(spec.trials() as u64).with_style(
        ProgressStyle::with_template(match a.mode {
            CodesignMode::Nested => "designs [{bar:30}] {pos}/{len}, {msg} ({elapsed})",
            CodesignMode::Joint => "trials [{bar:30}] {pos}/{len}, {msg} ({elapsed})",
        })
        .expect("template"),
    );
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |s| format!("{s:.4}"));
    let summary = run_codesign(
        &a.out,
        a.resume,
        &spec,
        &registry,
        &mut *pool,
        &|bench, trajectories, steps, seed| {
            crate::cli::data::scale_data(bench, trajectories, steps, seed)
        },
        &mut |event| match event {
            CodesignEvent::Stage(line) => bar.println(line),
            CodesignEvent::Design {
                finished,
                last,
                incumbent,
                ..
            } => {
                bar.set_position(finished as u64);
                bar.set_message(format!("best {}", fmt(incumbent.and_then(|d| d.score))));
                if last.status != DesignStatus::Success {
                    bar.println(format!(
                        "design {}: {:?}: {}",
                        last.id, last.status, last.reason
                    ));
                }
            }
        },
    )?;
    bar.finish_and_clear();
    let feasible = summary
        .designs
        .iter()
        .filter(|d| d.status == DesignStatus::Success)
        .count();
    println!(
        "{} {} ({feasible} scored, {} resumed); best design {} (score {}, re-tuned {}); \
         Pareto front: {} designs",
        summary.designs.len(),
        match a.mode {
            CodesignMode::Nested => "designs",
            CodesignMode::Joint => "trials",
        },
        summary.resumed,
        summary.best.id,
        fmt(summary.best.score),
        fmt(summary.best.final_score),
        summary.pareto.len()
    );
    for f in &summary.finalists {
        println!(
            "  finalist {}: score {}, re-tuned {}",
            f.id,
            fmt(f.score),
            fmt(f.final_score)
        );
    }
    println!("best design: {}", summary.best_file.display());
    println!("summary: {}", a.out.join("report.md").display());
    crate::cli::write_report(&a.out);
    Ok(())
}

/// The data-driven inner loop's settings, its classes resolved and the model portfolio read.
fn data_driven_inner(
    registry: &mpcfolio_core::plugin::Registry,
    a: &CodesignArgs,
) -> Result<DataDrivenInner> {
    use mpcfolio_core::portfolio::warm_start::{portfolio_members, PortfolioSource};
    use mpcfolio_core::tune::model_tuner::select_classes;
    mpcfolio_core::fsutil::check_cap(a.bootstraps as u128, 1000, "codesign", "--bootstraps")?;
    if !(0.0..=1.0).contains(&a.surrogate_quantile) {
        return Err(Error::invalid(
            "--surrogate-quantile",
            a.surrogate_quantile.to_string(),
            "must lie in [0, 1]",
        ));
    }
    let names = |classes: Vec<std::sync::Arc<dyn mpcfolio_core::plugin::ModelClass>>| {
        classes.iter().map(|c| c.name().to_string()).collect()
    };
    let (portfolio, notes) = portfolio_members(
        PortfolioSource::named(&a.portfolio, crate::cli::tune::default_portfolio)?,
        a.portfolio_size,
        "",
    )
    .map_err(|e| e.with_names(&[("portfolio_size", "--portfolio-size")]))?;
    for note in notes {
        eprintln!("model portfolio: {note}");
    }
    Ok(DataDrivenInner {
        trajectories: a.data_trajs,
        steps: a.data_steps,
        data_seed: a.data_seed,
        classes: names(select_classes(registry, &a.models)?),
        surrogate_classes: names(select_classes(registry, &a.surrogate_models)?),
        surrogate_iterations: a.surrogate_iters,
        bootstraps: a.bootstraps,
        surrogate_quantile: a.surrogate_quantile,
        model_portfolio: portfolio
            .map(|p| p.members.into_iter().map(|(_, c)| c).collect())
            .unwrap_or_default(),
    })
}

/// The control portfolio's members mapped onto `robot`'s stock benchmark, its scales read from
/// 20 random-input trajectories of it (seed 100).
fn inner_portfolio_start(
    registry: &mpcfolio_core::plugin::Registry,
    robot: &str,
    source: &WarmStartSource,
    size: usize,
    optimizers: &[String],
) -> Result<Vec<serde_json::Value>> {
    use mpcfolio_core::tune::control_tuner::portfolio::resolve_warm_start;
    let data = crate::cli::data::scale_data(registry.benchmark(robot)?.as_ref(), 20, 200, 100)?;
    let start = resolve_warm_start(source, robot, registry, &data, optimizers, size, false)?;
    for note in start.notes.iter().filter(|n| n.contains("skipped")) {
        eprintln!("inner portfolio: {note}");
    }
    eprintln!(
        "inner portfolio: {} (for designs with no usable neighbour)",
        start.names.join(", ")
    );
    Ok(start.members)
}
