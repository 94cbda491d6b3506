//! `mpcfolio meta`: build portfolios from meta-training datasets (init, run, status, evaluate).

use crate::cli::tune::parse_duration;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mpcfolio_core::bo::optimizer::Status;
use mpcfolio_core::meta::pipeline::{
    distinct, performance_matrix, read_cells, usable_rows, CANDIDATES_LOG,
};
use mpcfolio_core::meta::plan::{MetaPlan, DEFAULT_SIZES, PLAN_FORMAT, PLAN_VERSION};
use mpcfolio_core::meta::status::status;
use mpcfolio_core::meta::{
    collect_datasets, describe_datasets, leave_one_out, run as run_meta, Budget, CandidateRecord,
    Event,
};
use mpcfolio_core::tune::model_tuner::{select_classes, ClassInfo};
use mpcfolio_core::tune::store::read_records;
use mpcfolio_core::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum MetaCommand {
    /// Write the plan of a META directory: datasets (by path and hash), budget, evaluator.
    Init(InitArgs),
    /// Run what is left of the plan: candidates (one tuning per dataset), the performance matrix
    /// (every candidate on every dataset), then greedy portfolios. Resumable at any point.
    Run(RunArgs),
    /// Show the stage, the units done and the time left.
    Status {
        meta: PathBuf,
        /// Workers the time left is estimated for.
        #[arg(long, default_value_t = 2)]
        jobs: usize,
    },
    /// Build a control portfolio: tune each benchmark's controller (planned with its simulator)
    /// per seed, score every normalised candidate on every benchmark, and build the greedy
    /// order, once over all and once without each robot family. Resumable at any point.
    Control(ControlArgs),
    /// Leave one dataset out: rebuild the portfolio without its row and its own candidate and
    /// report its normalised loss at sizes 1 to --max-size.
    Evaluate {
        meta: PathBuf,
        #[arg(long, default_value_t = 20)]
        max_size: usize,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Debug)]
pub struct InitArgs {
    /// A `data paper` manifest (its --list), a directory of .npz files, or .npz files.
    #[arg(long, num_args = 1.., value_delimiter = ',', required = true)]
    datasets: Vec<PathBuf>,
    /// The list of a manifest to take: meta-training, meta-test or all.
    #[arg(long, default_value = "meta-training")]
    list: String,
    #[arg(long)]
    out: PathBuf,
    /// Trials per dataset's candidate tuning.
    #[arg(long, default_value_t = 500)]
    iters: usize,
    /// Or stop a dataset's tuning once its trials' wall times sum to this (e.g. 30m, 2h, 90s),
    /// whichever comes first.
    #[arg(long, value_parser = parse_duration)]
    time_per_dataset: Option<f64>,
    /// The candidates' model classes (auto, all or a list).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    models: Vec<String>,
    #[arg(long, default_value_t = 3)]
    folds: usize,
    #[arg(long, default_value_t = 1)]
    horizon: usize,
    /// Seconds a trial or a matrix cell may take.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    /// Portfolio sizes to build.
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_SIZES)]
    sizes: Vec<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Args, Debug)]
pub struct ControlArgs {
    /// The benchmarks: the matrix's rows, each tuned for candidates.
    #[arg(long, value_delimiter = ',', required = true)]
    benchmarks: Vec<String>,
    /// The robot families' base benchmarks, for the leave-one-out orders (default: every
    /// benchmark that is not a variant of another listed one).
    #[arg(long, value_delimiter = ',')]
    families: Vec<String>,
    #[arg(long)]
    out: PathBuf,
    /// Seeds of each benchmark's candidate tuning.
    #[arg(long, value_delimiter = ',', default_value = "0,1")]
    seeds: Vec<u64>,
    /// Trials of each candidate tuning.
    #[arg(long, default_value_t = 30)]
    iters: usize,
    #[arg(long, value_delimiter = ',', default_value = "iLQR")]
    optimizers: Vec<String>,
    /// λ of the objective score + λ·progress, for candidates and cells.
    #[arg(long = "progress-weight", default_value_t = 0.1)]
    progress_weight: f64,
    /// The planner's simulator steps per time step (default: the benchmark's own).
    #[arg(long = "plan-substeps")]
    plan_substeps: Option<usize>,
    /// The greedy portfolio's size.
    #[arg(long, default_value_t = 8)]
    size: usize,
    /// Each benchmark's data (for normalisation): trajectories, steps and seed.
    #[arg(long = "data-trajs", default_value_t = 20)]
    data_trajs: usize,
    #[arg(long = "data-steps", default_value_t = 200)]
    data_steps: usize,
    #[arg(long = "data-seed", default_value_t = 100)]
    data_seed: u64,
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Seconds a trial may take.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    meta: PathBuf,
    /// Parallel evaluations (worker processes, or Slurm tasks in flight).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
}

pub fn run(cmd: MetaCommand) -> Result<()> {
    match cmd {
        MetaCommand::Init(a) => init(a),
        MetaCommand::Run(a) => run_command(a),
        MetaCommand::Control(a) => control(a),
        MetaCommand::Status { meta, jobs } => show_status(&meta, jobs),
        MetaCommand::Evaluate {
            meta,
            max_size,
            json,
        } => evaluate(&meta, max_size, json),
    }
}

fn init(a: InitArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let bad = |field: &str, message: String| Err(Error::invalid("meta init", field, message));
    if a.iters == 0 {
        return bad("--iters", "must be at least 1, got 0".into());
    }
    if a.folds < 2 {
        return bad("--folds", format!("must be at least 2, got {}", a.folds));
    }
    if a.horizon == 0 {
        return bad("--horizon", "must be at least 1, got 0".into());
    }
    mpcfolio_core::tune::worker::time_limit(a.timeout, "--timeout")?;
    if let Some(&bad_size) = a.sizes.iter().find(|&&k| k == 0) {
        return bad(
            "--sizes",
            format!("sizes must be at least 1, got {bad_size}"),
        );
    }
    let classes = select_classes(&registry, &a.models)?;
    let named = collect_datasets(&a.datasets, &a.list)?;
    let datasets = describe_datasets(&a.out, &named)?;
    for d in &datasets {
        if d.trajectories < a.folds {
            return Err(Error::invalid(
                d.path.display().to_string(),
                format!("dataset `{}`", d.name),
                format!(
                    "{} trajectories cannot be split into {} folds",
                    d.trajectories, a.folds
                ),
            ));
        }
    }
    let plan = MetaPlan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        datasets,
        budget: Budget {
            iterations: a.iters,
            time_per_dataset_s: a.time_per_dataset,
        },
        classes: classes
            .iter()
            .map(|c| ClassInfo {
                name: c.name().into(),
                version: c.version().into(),
            })
            .collect(),
        folds: a.folds,
        horizon: a.horizon,
        seed: a.seed,
        timeout_s: a.timeout,
        sizes: a.sizes,
    };
    let created = plan.write_new(&a.out)?;
    println!(
        "{} {}: {} datasets, {} trials{} each, {}-fold CV, classes {}, portfolio sizes {:?}",
        if created { "wrote" } else { "unchanged" },
        a.out.join("plan.json").display(),
        plan.datasets.len(),
        plan.budget.iterations,
        plan.budget
            .time_per_dataset_s
            .map_or(String::new(), |s| format!(" or {} of trial time", human(s))),
        plan.folds,
        plan.class_names().join(", "),
        plan.sizes
    );
    println!("next: mpcfolio meta run {}", a.out.display());
    Ok(())
}

fn run_command(a: RunArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let plan = MetaPlan::read(&a.meta)?;
    let mut pool = crate::cli::executor::executor(&a.meta, a.jobs, plan.timeout_s, &a.executor)?;
    let started = std::time::Instant::now();
    let bar_style = ProgressStyle::with_template(
        "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, ETA {eta})",
    )
    .expect("template");
    let mut bar: Option<(usize, ProgressBar)> = None;
    let outcome = run_meta(&a.meta, &registry, &mut *pool, &mut |event| match event {
        Event::Stage(line) => {
            if let Some((_, b)) = bar.take() {
                b.finish_and_clear();
            }
            eprintln!("{line}");
        }
        Event::Trial {
            dataset,
            index,
            progress,
            ..
        } => {
            let b = match &bar {
                Some((i, b)) if *i == index => b,
                _ => {
                    if let Some((_, b)) = bar.take() {
                        b.finish_and_clear();
                    }
                    let b = ProgressBar::new(progress.total as u64).with_style(bar_style.clone());
                    b.set_prefix(dataset.to_string());
                    &bar.insert((index, b)).1
                }
            };
            b.set_position(progress.finished as u64);
            if let Some(best) = progress.incumbent {
                b.set_message(format!(
                    "trials, best {:.6} ({})",
                    best.score.unwrap_or(f64::NAN),
                    best.class
                ));
            }
        }
        Event::Cell { done, total, cell } => {
            let b = match &bar {
                Some((usize::MAX, b)) => b,
                _ => {
                    if let Some((_, b)) = bar.take() {
                        b.finish_and_clear();
                    }
                    let b = ProgressBar::new(total as u64).with_style(bar_style.clone());
                    b.set_prefix("matrix");
                    b.set_position(done.saturating_sub(1) as u64);
                    b.reset_eta();
                    &bar.insert((usize::MAX, b)).1
                }
            };
            b.set_position(done as u64);
            if cell.status != Status::Success {
                b.suspend(|| {
                    eprintln!(
                        "cell ({}, {}) {:?}: {}",
                        cell.dataset, cell.candidate, cell.status, cell.message
                    )
                });
            }
            b.set_message(format!(
                "cells, last {} on {}",
                cell.candidate, cell.dataset
            ));
        }
    })?;
    if let Some((_, b)) = bar.take() {
        b.finish_and_clear();
    }
    let failed = outcome.cells.iter().filter(|c| c.score.is_none()).count();
    println!(
        "{}: {} candidates ({} duplicates dropped), {} cells ({failed} failed), in {:.1} s",
        a.meta.display(),
        outcome.candidates.candidates.len(),
        outcome.candidates.dropped_duplicates.len(),
        outcome.cells.len(),
        started.elapsed().as_secs_f64()
    );
    for (size, path, p) in &outcome.portfolios {
        println!(
            "  portfolio of size {size}: {} members, objective {:.4} → {}",
            p.members.len(),
            p.members.last().and_then(|m| m.objective).unwrap_or(1.0),
            path.display()
        );
    }
    Ok(())
}

fn human(seconds: f64) -> String {
    if seconds >= 3600.0 {
        format!("{:.1} h", seconds / 3600.0)
    } else if seconds >= 60.0 {
        format!("{:.1} min", seconds / 60.0)
    } else {
        format!("{seconds:.1} s")
    }
}

fn show_status(meta: &Path, jobs: usize) -> Result<()> {
    let s = status(meta)?;
    let plan = &s.plan;
    println!(
        "{}: stage {}; {} datasets, {} trials{} each, {}-fold CV, seed {}",
        meta.display(),
        s.stage,
        plan.datasets.len(),
        plan.budget.iterations,
        plan.budget
            .time_per_dataset_s
            .map_or(String::new(), |t| format!(" or {} of trial time", human(t))),
        plan.folds,
        plan.seed
    );
    let done = s.datasets.iter().filter(|d| d.done).count();
    println!(
        "candidates: {done}/{} datasets tuned ({} trials, {} of trial time{})",
        s.datasets.len(),
        s.datasets.iter().map(|d| d.trials).sum::<usize>(),
        human(s.datasets.iter().map(|d| d.spent_s).sum()),
        s.mean_trial_s
            .map_or(String::new(), |t| format!(", {t:.1} s per trial")),
    );
    for d in &s.datasets {
        if !d.done && d.trials > 0 {
            println!(
                "  {}: {} trials, {} so far (running or interrupted)",
                d.name,
                d.trials,
                human(d.spent_s)
            );
        }
    }
    if let Some(n) = s.distinct_candidates {
        println!(
            "  {n} distinct candidates, {} duplicates dropped",
            s.duplicates
        );
    }
    println!(
        "matrix: {}/{} cells{} ({} failed){}",
        s.cells_done,
        s.cells_total,
        if s.distinct_candidates.is_none() {
            " (total estimated)"
        } else {
            ""
        },
        s.cells_failed,
        s.mean_cell_s
            .map_or(String::new(), |t| format!(", {t:.1} s per cell")),
    );
    let written: Vec<String> = s
        .portfolios
        .iter()
        .map(|(k, w)| format!("{k}{}", if *w { " ✓" } else { "" }))
        .collect();
    println!("portfolios: {}", written.join(", "));
    match s.remaining_s {
        Some(r) if s.stage != "done" => println!(
            "time left: about {} with {jobs} workers ({} of compute)",
            human(r / jobs.max(1) as f64),
            human(r)
        ),
        _ => {}
    }
    Ok(())
}

fn evaluate(meta: &Path, max_size: usize, json: bool) -> Result<()> {
    if max_size == 0 {
        return Err(Error::invalid(
            "meta evaluate",
            "--max-size",
            "must be at least 1, got 0",
        ));
    }
    let plan = MetaPlan::read(meta)?;
    let records: Vec<CandidateRecord> = read_records(&meta.join(CANDIDATES_LOG))?;
    if records.len() < plan.datasets.len() {
        return Err(Error::invalid(
            meta.display().to_string(),
            "candidates",
            format!(
                "{} of {} datasets are tuned: run `mpcfolio meta run` first",
                records.len(),
                plan.datasets.len()
            ),
        ));
    }
    let mut records = records;
    records.sort_by_key(|r| plan.datasets.iter().position(|d| d.name == r.name));
    let set = distinct(&records);
    let cells = read_cells(meta, &plan, &set)?;
    let full = performance_matrix(&plan, &set, &cells).map_err(|e| e.in_file(meta))?;
    let (matrix, unusable) = usable_rows(&full)?;
    if !unusable.is_empty() {
        eprintln!(
            "note: every candidate failed on {}: left out",
            unusable.join(", ")
        );
    }
    let loo = leave_one_out(&matrix, &set, max_size, plan.seed)?;
    let text = serde_json::to_string_pretty(&loo).expect("serialises");
    mpcfolio_core::fsutil::write_atomic_bytes(&meta.join("loo.json"), text.as_bytes())?;
    if json {
        println!("{text}");
        return Ok(());
    }
    println!(
        "leave-one-dataset-out over {} datasets and {} candidates (normalised loss, lower is better):",
        loo.held_out.len(),
        set.candidates.len()
    );
    println!("{:>5} {:>8} {:>8}", "size", "mean", "median");
    for k in 0..max_size {
        println!("{:>5} {:>8.4} {:>8.4}", k + 1, loo.mean[k], loo.median[k]);
    }
    println!("per dataset at sizes 1, 5, 10:");
    for h in &loo.held_out {
        let at = |k: usize| h.loss.get(k - 1).copied().unwrap_or(f64::NAN);
        println!(
            "  {:<34} {:.4} {:.4} {:.4}",
            h.dataset,
            at(1),
            at(5.min(max_size)),
            at(10.min(max_size))
        );
    }
    println!("written to {}", meta.join("loo.json").display());
    Ok(())
}

fn control(a: ControlArgs) -> Result<()> {
    use mpcfolio_core::meta::control::{run_control_meta, ControlMetaPlan, CONTROL_PLAN_FORMAT};
    let registry = crate::wiring::registry()?;
    for b in &a.benchmarks {
        registry
            .benchmark(b)
            .map_err(|e| e.context_as("benchmark", "--benchmarks"))?;
    }
    let families = if a.families.is_empty() {
        a.benchmarks
            .iter()
            .filter(|b| {
                !a.benchmarks
                    .iter()
                    .any(|o| o != *b && b.starts_with(&format!("{o}-")))
            })
            .cloned()
            .collect()
    } else {
        a.families.clone()
    };
    let plan = ControlMetaPlan {
        format: CONTROL_PLAN_FORMAT.into(),
        benchmarks: a.benchmarks.clone(),
        families,
        seeds: a.seeds.clone(),
        iterations: a.iters,
        optimizers: a.optimizers.clone(),
        progress_weight: a.progress_weight,
        plan_substeps: a.plan_substeps,
        size: a.size,
        data: (a.data_trajs, a.data_steps, a.data_seed),
    };
    plan.write_or_check(&a.out)?;
    let dir = a.out.join("data");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut data = std::collections::BTreeMap::new();
    for b in &a.benchmarks {
        let path = dir.join(format!("{b}.npz"));
        if !path.exists() {
            eprintln!("data: {} × {} steps of {b}", a.data_trajs, a.data_steps);
            let generated = crate::cli::data::scale_data(
                registry.benchmark(b)?.as_ref(),
                a.data_trajs,
                a.data_steps,
                a.data_seed,
            )?;
            mpcfolio_core::data::write_npz(&generated, &path)?;
        }
        data.insert(b.clone(), mpcfolio_core::data::read_npz(&path)?);
    }
    let mut pool = crate::cli::executor::executor(&a.out, a.jobs, a.timeout, &a.executor)?;
    let started = std::time::Instant::now();
    let portfolio = run_control_meta(&a.out, &plan, &data, &registry, &mut *pool, &mut |event| {
        if let mpcfolio_core::tune::control_tuner::Event::Stage(line) = event {
            eprintln!("{line}");
        }
    })?;
    println!(
        "control portfolio: {} candidates, order {} ({:.0} s); {}",
        portfolio.members.len(),
        portfolio.order.join(", "),
        started.elapsed().as_secs_f64(),
        a.out
            .join(mpcfolio_core::meta::control::CONTROL_PORTFOLIO_FILE)
            .display()
    );
    for (f, order) in &portfolio.held_out {
        println!("  without {f}: {}", order.join(", "));
    }
    Ok(())
}
