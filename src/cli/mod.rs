mod benchmarks;
mod codesign;
mod control;
pub(crate) mod data;
mod executor;
mod experiment;
mod meta;
mod model;
mod opt;
mod paper;
mod plugins;
mod portfolio;
mod space;
mod tune;
mod variants;

pub use plugins::table as plugin_table;

use clap::{Parser, Subcommand};
use mpcfolio_core::{Error, Result};

/// Automatic tuning of data-driven model predictive control.
#[derive(Parser, Debug)]
#[command(name = "mpcfolio", version, about, propagate_version = true)]
pub struct Cli {
    /// A directory of plugin libraries (or one library file) to load next to the built-ins;
    /// repeatable. Directories in MPCFOLIO_PLUGIN_PATH (separated like PATH) load too.
    #[arg(long, global = true, value_name = "DIR")]
    plugins: Vec<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// List the benchmarks (robots with a task and a data distribution).
    #[command(subcommand)]
    Benchmarks(benchmarks::BenchmarksCommand),
    /// Generate, inspect and import datasets.
    #[command(subcommand)]
    Data(data::DataCommand),
    /// Run controllers in closed loop.
    #[command(subcommand)]
    Control(control::ControlCommand),
    /// Ask/tell Bayesian optimisation of an external program; the run directory is the state.
    #[command(subcommand)]
    Opt(opt::OptCommand),
    /// Build and inspect greedy portfolios of configurations.
    #[command(subcommand)]
    Portfolio(portfolio::PortfolioCommand),
    /// Tune models and controllers.
    #[command(subcommand)]
    Tune(tune::TuneCommand),
    /// Evaluate saved models and score configurations.
    #[command(subcommand)]
    Model(model::ModelCommand),
    /// Meta-learning: portfolios from meta-training datasets (candidates, matrix, greedy).
    #[command(subcommand)]
    Meta(meta::MetaCommand),
    /// Experiments: datasets × methods × seeds under the paper's protocol, with tables.
    #[command(subcommand)]
    Experiment(experiment::ExperimentCommand),
    /// A self-contained HTML report of a tuning run, a `control eval` output, an experiment or
    /// a META directory.
    Report(ReportArgs),
    /// Gravity and morphology variants of the robots.
    #[command(subcommand)]
    Variants(variants::VariantsCommand),
    /// Co-design: search a robot's morphology together with its tuned MPC controller.
    Codesign(codesign::CodesignArgs),
    /// List the registered plugins: built-ins and loaded libraries.
    #[command(subcommand)]
    Plugins(plugins::PluginsCommand),
    /// Show configuration spaces.
    #[command(subcommand)]
    Space(space::SpaceCommand),
    /// Run trial jobs read from standard input (started by the tuner; not for direct use), or
    /// the units of one Slurm array task (`--job-list`, `--index`).
    #[command(hide = true)]
    Worker(WorkerArgs),
}

#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// A tuning run, an experiment or a META directory, or a `control eval` .npz.
    path: std::path::PathBuf,
    /// Where to write the page (default: report.html in the directory).
    #[arg(short, long)]
    out: Option<std::path::PathBuf>,
    /// Held-out data for a model run's RMSE table and trajectory plot.
    #[arg(long)]
    data: Option<std::path::PathBuf>,
}

fn report(a: ReportArgs) -> Result<()> {
    let registry = crate::wiring::registry()?;
    let options = mpcfolio_report::Options { data: a.data };
    let out = mpcfolio_report::write(&a.path, &registry, &options, a.out.as_deref())?;
    println!("report: {}", out.display());
    Ok(())
}

/// Writes a run's `report.html` at its end; a report that cannot be drawn is a warning, never
/// a failed run.
pub fn write_report(dir: &std::path::Path) {
    let written = crate::wiring::registry().and_then(|registry| {
        mpcfolio_report::write(dir, &registry, &mpcfolio_report::Options::default(), None)
    });
    match written {
        Ok(path) => println!("report: {}", path.display()),
        Err(e) => eprintln!("warning: no report.html: {e}"),
    }
}

#[derive(clap::Args, Debug)]
pub struct WorkerArgs {
    /// A Slurm task list: line INDEX holds the task's job files.
    #[arg(long, requires = "index")]
    job_list: Option<std::path::PathBuf>,
    #[arg(long)]
    index: Option<usize>,
    /// Seconds a Slurm task waits in its inbox for more units once its own are done.
    #[arg(long, default_value_t = 0.0)]
    linger: f64,
    /// Job files to run (as a task would).
    #[arg(long, num_args = 1..)]
    job: Vec<std::path::PathBuf>,
    /// Copy FILE's text to FILE with `.out` for `.in`, with this host's name: proof for the
    /// driver that tasks see the run directory.
    #[arg(long)]
    probe: Option<std::path::PathBuf>,
}

/// clap's parser for an enum named by strum: `--help` and errors list the names, and the
/// names are the ones the enum itself writes and reads (run files, provenance).
pub fn names_of<T>() -> impl clap::builder::TypedValueParser<Value = T>
where
    T: strum::VariantNames + std::str::FromStr + Clone + Send + Sync + 'static,
{
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(T::VARIANTS).map(|name: String| {
        T::from_str(&name).unwrap_or_else(|_| unreachable!("{name} is a variant"))
    })
}

pub fn run(cli: Cli) -> Result<()> {
    crate::wiring::add_plugin_dirs(&cli.plugins)?;
    match cli.command {
        Command::Plugins(c) => plugins::run(c),
        Command::Benchmarks(c) => benchmarks::run(c),
        Command::Data(c) => data::run(c),
        Command::Opt(c) => opt::run(c),
        Command::Control(c) => control::run(c),
        Command::Portfolio(c) => portfolio::run(c),
        Command::Tune(c) => tune::run(c),
        Command::Model(c) => model::run(c),
        Command::Meta(c) => meta::run(c),
        Command::Experiment(c) => experiment::run(c),
        Command::Space(c) => space::run(c),
        Command::Report(a) => report(a),
        Command::Variants(c) => variants::run(c),
        Command::Codesign(a) => codesign::run(a).map_err(|e| e.with_names(codesign::FLAGS)),
        Command::Worker(w) => worker(w),
    }
}

fn worker(w: WorkerArgs) -> Result<()> {
    use mpcfolio_core::tune::slurm::task;
    if let Some(probe) = w.probe {
        let text = std::fs::read_to_string(&probe).map_err(|e| Error::io(&probe, e))?;
        let out = probe.with_extension("out");
        let line = format!("{} {}\n", text.trim(), task::hostname());
        return mpcfolio_core::fsutil::write_atomic_bytes(&out, line.as_bytes());
    }
    let mut units = w.job;
    if let (Some(list), Some(index)) = (&w.job_list, w.index) {
        units.extend(task::task_units(list, index)?);
    }
    if units.is_empty() {
        die_with_parent();
        let registry = crate::wiring::registry()?;
        let stdin = std::io::stdin().lock();
        return mpcfolio_core::tune::dispatch::serve(&registry, stdin, std::io::stdout().lock());
    }
    // Each unit runs in a worker process of this binary, as locally; its stderr goes to the
    // task's log.
    let (exe, leading) = crate::self_command()?;
    let spawn = std::sync::Arc::new(move || {
        let mut c = std::process::Command::new(&exe);
        c.args(&leading)
            .arg("worker")
            .env(WORKER_PARENT, std::process::id().to_string());
        c
    });
    let inbox = w.job_list.as_deref().and_then(|list| {
        task::Inbox::of_this_task(list, std::time::Duration::from_secs_f64(w.linger.max(0.0)))
    });
    task::run_task(&units, spawn, inbox)
}

/// The variable through which a worker learns its parent's process id.
pub(crate) const WORKER_PARENT: &str = "MPCFOLIO_WORKER_PARENT";

/// A worker ends when the process that started it does, however that one ended (a kill -9
/// of a tuner must not leave its workers computing a 600-second trial for nobody).
fn die_with_parent() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: prctl with PR_SET_PDEATHSIG takes a signal number and touches no memory;
        // getppid and raise have no preconditions.
        unsafe {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            // The parent may have died before the call: then this process was reparented.
            let parent = std::env::var(WORKER_PARENT).ok();
            if parent.is_some_and(|p| p != libc::getppid().to_string()) {
                libc::raise(libc::SIGKILL);
            }
        }
    }
}
