use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::urdf_robots;
use mpcfolio_core::data::{self, CsvImport, Dataset};
use mpcfolio_core::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum DataCommand {
    /// Simulate a benchmark under an excitation signal and write an .npz dataset.
    Generate(GenerateArgs),
    /// Show a dataset's system, trajectories, ranges, provenance and content hash.
    Info {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Import recorded trajectories from CSV (one file per trajectory, or a trajectory column).
    ImportCsv(ImportArgs),
    /// Generate every dataset of the paper's meta-training and meta-test lists that can be
    /// simulated here, with a manifest; finished datasets are kept, so a rerun resumes.
    Paper(PaperArgs),
}

#[derive(Args, Debug)]
pub struct PaperArgs {
    /// Output directory (created; holds NAME.npz and manifest.json).
    #[arg(long)]
    out: PathBuf,
    /// `reference` (100×200, small 10×20) or `paper` (1000×200, small 100×20).
    #[arg(long, default_value = "reference")]
    sizes: String,
    /// Worker threads (default: every core).
    #[arg(long)]
    jobs: Option<usize>,
}

#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Benchmark name (see `mpcfolio benchmarks list`).
    #[arg(long, required_unless_present = "urdf", conflicts_with = "urdf")]
    benchmark: Option<String>,
    /// A URDF robot of your own, simulated on Rapier (no code needed); needs --controls.
    #[arg(long, requires = "controls")]
    urdf: Option<PathBuf>,
    /// With --urdf: the joints driven by torques (forces for prismatic joints), comma-separated;
    /// the state is their positions, then any other joints', then the velocities.
    #[arg(long, value_delimiter = ',', requires = "urdf")]
    controls: Option<Vec<String>>,
    /// With --urdf: the time step, s.
    #[arg(long, default_value_t = 0.05, requires = "urdf")]
    dt: f64,
    /// With --urdf: torque bounds LO,HI for every control (default: each joint's <limit effort>).
    #[arg(long, requires = "urdf", value_parser = parse_bounds, allow_hyphen_values = true)]
    control_bounds: Option<(f64, f64)>,
    /// With --urdf: a ground plane at this height (default: none).
    #[arg(long, requires = "urdf", allow_hyphen_values = true)]
    ground: Option<f64>,
    /// With --urdf: the root link moves freely (its pose and twist lead the state, see the
    /// README); data start with its origin at this height, m.
    #[arg(
        long,
        value_name = "HEIGHT",
        requires = "urdf",
        allow_hyphen_values = true
    )]
    floating_base: Option<f64>,
    /// Number of trajectories.
    #[arg(long, default_value_t = 100)]
    trajs: usize,
    /// Steps (rows) per trajectory.
    #[arg(long, default_value_t = 200)]
    steps: usize,
    #[arg(long, default_value_t = 100)]
    seed: u64,
    /// Excitation: uniform, prbs, random-walk or multisine.
    #[arg(long, default_value = "uniform", value_parser = super::names_of::<InputKind>())]
    input: InputKind,
    /// Simulator steps per time step (MuJoCo robots; default: the robot's Gym frame skip).
    #[arg(long)]
    substeps: Option<usize>,
    /// Worker threads (default: every core); the data do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// A trajectory whose simulation goes unstable: fail, drop it, or truncate it before the
    /// unstable step. Dropped and truncated ones are listed in the dataset's provenance.
    #[arg(long, default_value = "fail", value_parser = super::names_of::<OnUnstable>())]
    on_unstable: OnUnstable,
    /// Output .npz file.
    #[arg(short, long)]
    out: PathBuf,
}

fn parse_bounds(s: &str) -> std::result::Result<(f64, f64), String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [lo, hi] = parts.as_slice() else {
        return Err(format!("`{s}`: expected LO,HI"));
    };
    let lo: f64 = lo
        .trim()
        .parse()
        .map_err(|_| format!("`{lo}` is not a number"))?;
    let hi: f64 = hi
        .trim()
        .parse()
        .map_err(|_| format!("`{hi}` is not a number"))?;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(format!("`{s}`: need finite LO < HI"));
    }
    Ok((lo, hi))
}

/// `trajectories` × `steps` of the benchmark's default (uniform) inputs from `seed`, unstable
/// trajectories dropped: the data a control portfolio reads a robot's scales and roles from
/// when none were recorded.
pub fn scale_data(
    benchmark: &dyn mpcfolio_core::plugin::Benchmark,
    trajectories: usize,
    steps: usize,
    seed: u64,
) -> Result<mpcfolio_core::data::Dataset> {
    let spec = GenerateSpec {
        trajectories,
        steps,
        seed,
        input: Default::default(),
        on_unstable: OnUnstable::Drop,
    };
    spec.validate()?;
    Ok(generate(benchmark, &spec, &|| {})?.dataset)
}

/// Runs `f` on a pool of `jobs` threads (None: rayon's default, one per core).
pub fn with_jobs<T: Send>(jobs: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    let Some(jobs) = jobs else {
        return Ok(f());
    };
    if jobs == 0 {
        return Err(Error::invalid("--jobs", "0", "must be at least 1"));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::invalid("--jobs", jobs.to_string(), e.to_string()))?;
    Ok(pool.install(f))
}

#[derive(Args, Debug)]
pub struct ImportArgs {
    /// CSV files; each is one trajectory unless --trajectory-column splits it.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Control columns, comma-separated.
    #[arg(long, value_delimiter = ',', required = true)]
    controls: Vec<String>,
    /// State columns, comma-separated (default: every other column).
    #[arg(long, value_delimiter = ',')]
    states: Option<Vec<String>>,
    /// Column whose value names the trajectory of each row (long format).
    #[arg(long)]
    trajectory_column: Option<String>,
    /// Column of times; gives dt when --dt is not set.
    #[arg(long)]
    time_column: Option<String>,
    /// Time step in seconds.
    #[arg(long)]
    dt: Option<f64>,
    /// Output .npz file.
    #[arg(short, long)]
    out: PathBuf,
}

/// Core's field names → this command's flags (see `Error::with_names`).
const DATA_FLAGS: &[(&str, &str)] = &[("substeps", "--substeps"), ("dt", "--dt")];

pub fn run(cmd: DataCommand) -> Result<()> {
    run_data(cmd).map_err(|e| e.with_names(DATA_FLAGS))
}

fn run_data(cmd: DataCommand) -> Result<()> {
    match cmd {
        DataCommand::Generate(a) => {
            let benchmark: std::sync::Arc<dyn mpcfolio_core::plugin::Benchmark> =
                match (&a.benchmark, &a.urdf) {
                    (_, Some(path)) => {
                        data::check_dt("data generate", "--dt", a.dt)?;
                        std::sync::Arc::new(urdf_robots::user_benchmark(&urdf_robots::UserUrdf {
                            path,
                            controls: a.controls.as_deref().unwrap_or_default(),
                            dt: a.dt,
                            substeps: a.substeps.unwrap_or(10),
                            control_bounds: a.control_bounds,
                            ground: a.ground,
                            floating_base: a.floating_base,
                        })?)
                    }
                    (Some(name), None) => {
                        // clap leaves `requires` unenforced between two arguments that require
                        // each other, so check it here.
                        if let Some(controls) = &a.controls {
                            return Err(Error::invalid(
                                "data generate",
                                "--controls",
                                format!(
                                    "`{}` is for --urdf robots; a benchmark's controls are fixed \
                                     (see `mpcfolio benchmarks list`)",
                                    controls.join(",")
                                ),
                            ));
                        }
                        let registry = crate::wiring::registry()?;
                        let b = registry
                            .benchmark(name)
                            .map_err(|e| e.context_as("benchmark", "--benchmark"))?;
                        match a.substeps {
                            Some(k) => b.with_substeps(k)?,
                            None => b,
                        }
                    }
                    (None, None) => unreachable!("clap requires --benchmark or --urdf"),
                };
            let label = benchmark.name().to_string();
            let spec = GenerateSpec {
                trajectories: a.trajs,
                steps: a.steps,
                seed: a.seed,
                input: a.input,
                on_unstable: a.on_unstable,
            };
            spec.validate()?;
            // The trajectories, held twice at most (generated, then the dataset), in f64.
            let system = benchmark.simulator()?.system().clone();
            let bytes =
                a.trajs as u128 * (a.steps as u128 + 1) * (system.n() + system.m()) as u128 * 8 * 2;
            let field = if a.steps > a.trajs {
                "--steps"
            } else {
                "--trajs"
            };
            mpcfolio_core::fsutil::check_memory(bytes, "data generate", field)?;
            let bar = ProgressBar::new(a.trajs as u64).with_style(
                ProgressStyle::with_template(
                    "{msg} [{bar:30}] {pos}/{len} trajectories ({elapsed})",
                )
                .expect("valid template"),
            );
            bar.set_message(format!("generating {label}"));
            let started = std::time::Instant::now();
            let generated = with_jobs(a.jobs, || {
                generate(benchmark.as_ref(), &spec, &|| bar.inc(1))
            })??;
            bar.finish_and_clear();
            for u in &generated.unstable {
                eprintln!(
                    "warning: {}: trajectory {}, step {}: simulation became unstable ({}); {}",
                    label,
                    u.trajectory,
                    u.step,
                    u.reason,
                    if u.action == "drop" {
                        "dropped"
                    } else {
                        "truncated"
                    }
                );
            }
            let mut dataset = generated.dataset;
            if let Some(k) = a.substeps {
                dataset.provenance.extra.insert("substeps".into(), k.into());
            }
            let elapsed = started.elapsed();
            data::write_npz(&dataset, &a.out)?;
            println!(
                "wrote {}: {} trajectories × {} steps of {} in {:.3} s (hash {})",
                a.out.display(),
                dataset.trajectories().len(),
                a.steps,
                label,
                elapsed.as_secs_f64(),
                &dataset.content_hash()[..16]
            );
        }
        DataCommand::Paper(a) => crate::cli::paper::run(a.out, &a.sizes, a.jobs)?,
        DataCommand::Info { file, json } => {
            let d = data::read_npz(&file)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&info_json(&d)).expect("serialises")
                );
            } else {
                print_info(&file, &d);
            }
        }
        DataCommand::ImportCsv(a) => {
            let inputs: Vec<&Path> = a.files.iter().map(PathBuf::as_path).collect();
            mpcfolio_core::fsutil::refuse_overwriting_inputs(&a.out, &inputs, "data import-csv")?;
            if let Some(dt) = a.dt {
                data::check_dt("data import-csv", "--dt", dt)?;
            }
            let d = data::import_csv(&CsvImport {
                files: a.files,
                states: a.states,
                controls: a.controls,
                trajectory_column: a.trajectory_column,
                time_column: a.time_column,
                dt: a.dt,
            })?;
            data::write_npz(&d, &a.out)?;
            println!(
                "wrote {}: {} trajectories, {} rows (hash {})",
                a.out.display(),
                d.trajectories().len(),
                d.total_steps(),
                &d.content_hash()[..16]
            );
        }
    }
    Ok(())
}

fn lengths(d: &Dataset) -> (usize, usize, usize) {
    let mut l: Vec<usize> = d.trajectories().iter().map(|t| t.len()).collect();
    l.sort_unstable();
    (l[0], l[l.len() / 2], l[l.len() - 1])
}

fn info_json(d: &Dataset) -> serde_json::Value {
    let (xs, us) = d.ranges();
    let (min, median, max) = lengths(d);
    serde_json::json!({
        "system": d.system(),
        "trajectories": d.trajectories().len(),
        "rows": d.total_steps(),
        "length": {"min": min, "median": median, "max": max},
        "state_ranges": d.system().state_names.iter().zip(&xs).map(|(n, r)| (n.clone(), serde_json::json!([r.0, r.1]))).collect::<serde_json::Map<_, _>>(),
        "control_ranges": d.system().control_names.iter().zip(&us).map(|(n, r)| (n.clone(), serde_json::json!([r.0, r.1]))).collect::<serde_json::Map<_, _>>(),
        "provenance": d.provenance,
        "hash": d.content_hash(),
    })
}

fn print_info(file: &std::path::Path, d: &Dataset) {
    let s = d.system();
    let (xs, us) = d.ranges();
    let (min, median, max) = lengths(d);
    println!("{}", file.display());
    println!(
        "  system: {} states, {} controls, dt {}",
        s.n(),
        s.m(),
        s.dt
    );
    println!(
        "  trajectories: {} ({} rows; length min {min}, median {median}, max {max})",
        d.trajectories().len(),
        d.total_steps()
    );
    println!("  ranges:");
    for (kind, names, ranges) in [
        ("state", &s.state_names, &xs),
        ("control", &s.control_names, &us),
    ] {
        for (n, (lo, hi)) in names.iter().zip(ranges.iter()) {
            println!("    {kind:<7} {n:<16} [{lo:>12.6}, {hi:>12.6}]");
        }
    }
    let p = &d.provenance;
    let field = |v: &Option<String>| v.clone().unwrap_or_else(|| "-".into());
    println!(
        "  provenance: benchmark {}, variant {}, generator {}, seed {}",
        field(&p.benchmark),
        field(&p.variant),
        field(&p.generator),
        p.seed.map_or("-".into(), |s| s.to_string())
    );
    for (k, v) in &p.extra {
        println!("    {k}: {v}");
    }
    println!("  hash: {}", d.content_hash());
}
