//! `mpcfolio experiment`: grids of datasets × methods × seeds under the paper's protocol
//! (run, paper, status).

use clap::{Args, Subcommand, ValueEnum};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use mpcfolio_core::experiment::run::{read_manifest, run_experiment, CellStatus, Context, Event};
use mpcfolio_core::experiment::spec::{
    ControlTable, DatasetEntry, DatasetOverrides, ExperimentSpec, Method, MethodKind, SplitSpec,
};
use mpcfolio_core::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum ExperimentCommand {
    /// Run (or resume) the grid of a spec file: every cell is a tuning run in its own
    /// directory; the tables are rewritten after every cell.
    Run(RunArgs),
    /// Write the paper's spec (EXP/spec.toml) and run it: `quick` finishes within an hour on
    /// two cores, `full` is the paper's protocol (a job for a cluster).
    Paper(PaperArgs),
    /// The cells finished and the tables so far.
    Status { exp: PathBuf },
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[arg(long)]
    spec: PathBuf,
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    common: Common,
}

#[derive(Args, Debug)]
pub struct Common {
    /// Parallel trials (worker processes, or Slurm tasks in flight).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Cells run at once, the workers shared out over them. The default is one cell per
    /// worker: each cell's BO is then sequential (its trials do not depend on timing) and no
    /// worker idles while a cell refits its incumbent. On Slurm each lane is its own driver,
    /// its trials one Slurm task that lingers from trial to trial.
    #[arg(long = "parallel-cells")]
    parallel_cells: Option<usize>,
    #[command(flatten)]
    executor: crate::cli::executor::ExecutorArgs,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Preset {
    Quick,
    Full,
}

#[derive(Args, Debug)]
pub struct PaperArgs {
    #[arg(long, value_enum)]
    preset: Preset,
    #[arg(long)]
    out: PathBuf,
    /// The paper's datasets (`mpcfolio data paper`); written there first when missing.
    #[arg(long, default_value = "data/paper")]
    data: PathBuf,
    #[command(flatten)]
    common: Common,
}

/// The paper's fixed iLQR and cost for the cart-pole control table (reference §6).
const CARTPOLE_CONTROLLER: &str =
    include_str!("../../examples/controllers/cartpole-paper-ilqr.json");

pub fn run(cmd: ExperimentCommand) -> Result<()> {
    match cmd {
        ExperimentCommand::Run(a) => {
            let spec = ExperimentSpec::read(&a.spec)?;
            execute(&a.out, &spec, &a.common)
        }
        ExperimentCommand::Paper(a) => {
            let data = absolute(&a.data)?;
            if !data.join("manifest.json").exists() {
                eprintln!("writing the paper's datasets to {}", data.display());
                crate::cli::paper::run(data.clone(), "reference", Some(a.common.jobs))?;
            }
            std::fs::create_dir_all(&a.out).map_err(|e| Error::io(&a.out, e))?;
            let controller = a.out.join("cartpole-paper-ilqr.json");
            if !controller.exists() {
                std::fs::write(&controller, CARTPOLE_CONTROLLER)
                    .map_err(|e| Error::io(&controller, e))?;
            }
            let portfolio_len =
                crate::cli::tune::default_portfolio()?.map_or(0, |p| p.members.len());
            let spec = paper_spec(a.preset, data, absolute(&controller)?, portfolio_len)?;
            let path = a.out.join("spec.toml");
            let text = toml::to_string(&spec).expect("a spec serialises");
            std::fs::write(
                &path,
                format!("# Written by `mpcfolio experiment paper`.\n{text}"),
            )
            .map_err(|e| Error::io(&path, e))?;
            println!("spec: {}", path.display());
            execute(&a.out, &spec, &a.common)
        }
        ExperimentCommand::Status { exp } => {
            let manifest = read_manifest(&exp)?;
            let summary = mpcfolio_core::experiment::run::write_summary(&exp, &manifest.spec)?;
            print!("{}", summary.markdown());
            Ok(())
        }
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    if p.is_absolute() {
        return Ok(p.to_path_buf());
    }
    Ok(std::env::current_dir()
        .map_err(|e| Error::io(".", e))?
        .join(p))
}

fn execute(out: &Path, spec: &ExperimentSpec, common: &Common) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let timeout = spec.timeout_s;
    let lanes = common.parallel_cells.unwrap_or(common.jobs.max(1));
    let executors =
        crate::cli::executor::lane_executors(out, common.jobs, lanes, timeout, &common.executor)?;
    // One bar per lane.
    let bars = MultiProgress::new();
    let style =
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} trials, {msg} ({elapsed})")
            .expect("template");
    let lane_bars: Vec<ProgressBar> = (0..executors.len())
        .map(|_| bars.add(ProgressBar::new(0).with_style(style.clone())))
        .collect();
    // Lines above the bars on a terminal; plain lines in a log.
    let say = |line: String| {
        if bars.is_hidden() {
            println!("{line}");
        } else {
            bars.println(line).unwrap_or(());
        }
    };
    let started = std::time::Instant::now();
    let summary = run_experiment(
        out,
        spec,
        Context {
            registry: &registry,
            default_portfolio: crate::cli::tune::default_portfolio()?,
            lanes: executors,
        },
        &mut |e| match e {
            Event::Note(n) => say(n),
            Event::CellStarted {
                lane,
                index,
                total,
                key,
                iterations,
            } => {
                let bar = &lane_bars[lane];
                bar.reset();
                bar.set_length(iterations as u64);
                bar.set_message("");
                bar.set_prefix(format!(
                    "cell {}/{total} {} {} seed {}",
                    index + 1,
                    key.dataset,
                    key.method,
                    key.seed
                ));
            }
            Event::Trial {
                lane,
                finished,
                best,
                ..
            } => {
                lane_bars[lane].set_position(finished as u64);
                if let Some(b) = best {
                    lane_bars[lane].set_message(format!("best {b:.6}"));
                }
            }
            Event::CellFinished {
                lane,
                key,
                result,
                resumed,
            } => {
                if resumed {
                    return;
                }
                lane_bars[lane].set_prefix("");
                lane_bars[lane].set_message("waiting for a cell");
                let what = match (result.status, result.test_rmse, result.task_score) {
                    (CellStatus::Done, _, Some(score)) => format!(
                        "task score {score:.3} ({})",
                        result.class.as_deref().unwrap_or("-")
                    ),
                    (CellStatus::Done, Some(r), _) => format!(
                        "test RMSE {r:.6} (validation {:.6}, {})",
                        result.validation_rmse.unwrap_or(f64::NAN),
                        result.class.as_deref().unwrap_or("-")
                    ),
                    _ => format!("failed: {}", result.reason),
                };
                say(format!(
                    "{} / {} / seed {}: {what}",
                    key.dataset, key.method, key.seed
                ));
            }
            Event::ControlFinished { key, result } => say(match result.score {
                Some(s) => format!(
                    "{} / {} / seed {}: control score {s:.4} on {}",
                    key.dataset, key.method, key.seed, result.benchmark
                ),
                None => format!(
                    "{} / {} / seed {}: control failed: {}",
                    key.dataset, key.method, key.seed, result.reason
                ),
            }),
        },
    )?;
    for bar in &lane_bars {
        bar.finish_and_clear();
    }
    println!();
    print!("{}", summary.markdown());
    println!(
        "\n{} cells in {:.1} min; tables in {}",
        summary.cells_done,
        started.elapsed().as_secs_f64() / 60.0,
        out.join("table.md").display()
    );
    crate::cli::write_report(out);
    Ok(())
}

/// What a preset runs.
struct PresetPlan {
    sizes: &'static [usize],
    datasets: &'static [&'static str],
    seeds: u64,
    cart_seeds: u64,
    cart_sizes: &'static [usize],
    cart_iterations: usize,
}

const QUICK: PresetPlan = PresetPlan {
    sizes: &[0, 5, 10, 20],
    datasets: &["HopperSmall", "Walker2dSmall", "InvertedPendulumSmall"],
    seeds: 5,
    cart_seeds: 3,
    cart_sizes: &[0, 10],
    cart_iterations: 30,
};

/// Every meta-test dataset that simulates here (cart-pole is added with its control table).
const FULL: PresetPlan = PresetPlan {
    sizes: &[0, 5, 10, 15, 20],
    datasets: &[
        "HopperSmall",
        "Walker2dSmall",
        "InvertedPendulumSmall",
        "HalfCheetahGravityHalf",
        "HopperGravityOneAndHalf",
        "HumanoidGravityHalf",
        "HalfCheetahSmallLeg",
        "HopperBigThigh",
        "HopperSmallTorso",
        "PendulumSwingup",
        "UnderwaterSoftRobot",
    ],
    seeds: 5,
    cart_seeds: 5,
    cart_sizes: &[0, 5, 10],
    cart_iterations: 100,
};

/// The paper's experiment (reference §6) as a spec. Portfolio sizes above the shipped
/// portfolio's length are not run (they would repeat the largest), and the note says so.
pub fn paper_spec(
    preset: Preset,
    data_dir: PathBuf,
    controller: PathBuf,
    portfolio_len: usize,
) -> Result<ExperimentSpec> {
    if portfolio_len == 0 {
        return Err(Error::invalid(
            "experiment paper",
            "portfolio",
            "this build ships no default portfolio",
        ));
    }
    let plan = match preset {
        Preset::Quick => QUICK,
        Preset::Full => FULL,
    };
    let (sizes, small, cart_sizes, cart_iters) = (
        plan.sizes,
        plan.datasets,
        plan.cart_sizes,
        plan.cart_iterations,
    );
    let seeds: Vec<u64> = (0..plan.seeds).collect();
    let cart_seeds: Vec<u64> = (0..plan.cart_seeds).collect();
    let name = |k: usize| {
        if k == 0 {
            "BO".to_string()
        } else {
            format!("Portfolio-{k}")
        }
    };
    let run_sizes: Vec<usize> = sizes
        .iter()
        .copied()
        .filter(|&k| k <= portfolio_len)
        .collect();
    let skipped: Vec<String> = sizes
        .iter()
        .filter(|&&k| k > portfolio_len)
        .map(|&k| name(k))
        .collect();
    let methods: Vec<Method> = run_sizes
        .iter()
        .map(|&k| Method {
            name: name(k),
            kind: MethodKind::Model,
            portfolio_size: k,
            portfolio: "default".into(),
            models: vec!["auto".into()],
            ..Method::default()
        })
        .collect();
    let mut datasets: Vec<DatasetEntry> = small
        .iter()
        .map(|d| DatasetEntry::Name(d.to_string()))
        .collect();
    let cart_methods: Vec<String> = cart_sizes
        .iter()
        .filter(|&&k| k <= portfolio_len)
        .map(|&k| name(k))
        .collect();
    datasets.push(DatasetEntry::Detailed(DatasetOverrides {
        name: "CartpoleSwingup".into(),
        path: None,
        seeds: Some(cart_seeds.clone()),
        iterations: Some(cart_iters),
        methods: Some(cart_methods.clone()),
    }));
    let mut note = match preset {
        Preset::Quick => format!(
            "Preset `quick`: the paper's protocol (70/15/15 split by trajectory, tuning on \
             one-step validation RMSE, test RMSE of the incumbent) on the three small meta-test \
             datasets at {} seeds × 100 iterations, and cart-pole at {} seeds × {cart_iters} \
             iterations with its control table. `full` runs all meta-test datasets at 5 seeds.",
            seeds.len(),
            cart_seeds.len()
        ),
        Preset::Full => "Preset `full`: the paper's protocol on every meta-test dataset that \
                         simulates here, 5 seeds × 100 iterations, and the cart-pole control \
                         table at 5 seeds."
            .to_string(),
    };
    if !skipped.is_empty() {
        note.push_str(&format!(
            " Not run: {} — the default portfolio has {portfolio_len} members (its greedy \
             build stopped once every meta-training dataset's loss was 0), so a larger size \
             would repeat Portfolio-{portfolio_len}.",
            skipped.join(", ")
        ));
    }
    let spec = ExperimentSpec {
        name: match preset {
            Preset::Quick => "paper-quick".into(),
            Preset::Full => "paper-full".into(),
        },
        data_dir,
        datasets,
        seeds,
        iterations: 100,
        methods,
        split: SplitSpec::default(),
        horizon: 1,
        timeout_s: 600.0,
        alpha: 0.1,
        baseline: Some("BO".into()),
        control: vec![ControlTable {
            dataset: "CartpoleSwingup".into(),
            benchmark: None,
            controller,
            seeds: None,
            methods: None,
        }],
        note,
        file: None,
    };
    spec.check()?;
    Ok(spec)
}
