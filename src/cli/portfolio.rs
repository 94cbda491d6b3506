//! `mpcfolio portfolio`: greedy portfolios from a performance matrix.

use clap::{Args, Subcommand};
use mpcfolio_core::portfolio::{
    BuildOptions, CsvOptions, FailedCells, PerformanceMatrix, Portfolio,
};
use mpcfolio_core::{number, Error, Result};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum PortfolioCommand {
    /// Build a greedy portfolio (Auto-sklearn 2.0) from raw scores, lower is better.
    Build(BuildArgs),
    /// Turn an ordered list of configurations into a portfolio file (no matrix): a JSON array
    /// of AutoSelect configurations, ConfigSpace-style dictionaries or {"name", "config"} items.
    Import {
        #[arg(long)]
        configs: PathBuf,
        /// Where to write it (standard output if absent).
        #[arg(short, long)]
        out: Option<PathBuf>,
    },
    /// Show a portfolio file: members in order, objectives and provenance.
    Show {
        file: PathBuf,
        /// Print the whole file as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args, Debug)]
pub struct BuildArgs {
    /// CSV: a header of candidate names after the first column, then one row per dataset
    /// (name, then one score per candidate).
    #[arg(long)]
    matrix: PathBuf,
    /// The candidates' configurations: a JSON object `{name: config}` or a list of
    /// `{"name", "config"}`; duplicate configurations are dropped before the greedy search.
    #[arg(long)]
    configs: Option<PathBuf>,
    /// Portfolio size; the search stops earlier when the objective reaches 0 unless --fill.
    #[arg(long)]
    size: usize,
    /// Seed of the tie-breaking permutation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Accept failed cells (`failed`, `nan`, `inf` or empty) and score them as the row's worst.
    #[arg(long)]
    allow_failed: bool,
    /// After the objective reaches 0, keep adding candidates (in tie-break order) up to --size.
    #[arg(long)]
    fill: bool,
    #[arg(short, long)]
    out: PathBuf,
}

pub fn run(cmd: PortfolioCommand) -> Result<()> {
    match cmd {
        PortfolioCommand::Build(a) => {
            if a.size == 0 {
                return Err(Error::invalid(
                    "portfolio build",
                    "--size",
                    "must be at least 1, got 0",
                ));
            }
            let mut inputs = vec![a.matrix.as_path()];
            inputs.extend(a.configs.as_deref());
            mpcfolio_core::fsutil::refuse_overwriting_inputs(&a.out, &inputs, "portfolio build")?;
            let mut matrix = PerformanceMatrix::read_csv(
                &a.matrix,
                CsvOptions {
                    allow_failed: a.allow_failed,
                },
            )
            .map_err(|e| e.with_names_in_files(&[("allow_failed", "--allow-failed")]))?;
            if let Some(configs) = &a.configs {
                matrix
                    .attach_configs(PerformanceMatrix::read_configs(configs)?)
                    .map_err(|e| e.in_file(configs))?;
                if let Some(c) = matrix.candidates().iter().find(|c| c.config.is_none()) {
                    return Err(Error::invalid(
                        configs.display().to_string(),
                        &c.name,
                        "this candidate of the matrix has no configuration here",
                    ));
                }
            }
            let mut options = BuildOptions::new(a.size, a.seed);
            options.failed_cells = FailedCells::WorstInRow;
            options.greedy.stop_at_zero = !a.fill;
            let portfolio = Portfolio::build(&matrix, &options)?;
            portfolio.write(&a.out)?;
            println!(
                "wrote {}: {} of {} candidates over {} datasets",
                a.out.display(),
                portfolio.members.len(),
                portfolio.provenance.candidates.len(),
                portfolio.provenance.datasets.len()
            );
            print_members(&portfolio);
        }
        PortfolioCommand::Import { configs, out } => import(&configs, out.as_deref())?,
        PortfolioCommand::Show { file, json } => {
            let portfolio = Portfolio::read(&file)?;
            if json {
                println!("{}", portfolio.to_json_string());
            } else {
                let p = &portfolio.provenance;
                println!(
                    "{}: {} members (requested {}), {} candidates, {} datasets, seed {}, built by mpcfolio {}",
                    file.display(),
                    portfolio.members.len(),
                    p.requested_size,
                    p.candidates.len(),
                    p.datasets.len(),
                    p.seed,
                    p.mpcfolio_version
                );
                print_members(&portfolio);
                println!("  datasets: {}", p.datasets.join(", "));
            }
        }
    }
    Ok(())
}

fn print_members(portfolio: &Portfolio) {
    for (i, m) in portfolio.members.iter().enumerate() {
        let config = m.config.as_ref().map_or(String::new(), |c| c.to_string());
        let objective = m.objective.map_or("(imported)".to_string(), |o| {
            format!("objective {}", number::fixed6(o))
        });
        println!("  {:>3}. {:<20} {objective}  {config}", i + 1, m.name);
    }
}

/// `portfolio import`: an ordered list of configurations — our JSON, ConfigSpace-style
/// dictionaries (bools for our string choices are accepted), or `{"name", "config"}` items —
/// checked against the AutoSelect space of every registered class.
fn import(configs: &std::path::Path, out: Option<&std::path::Path>) -> Result<()> {
    if let Some(out) = out {
        mpcfolio_core::fsutil::refuse_overwriting_inputs(out, &[configs], "portfolio import")?;
    }
    use mpcfolio_core::tune::autoselect::autoselect_space;
    use mpcfolio_core::tune::model_tuner::select_classes;
    let registry = crate::wiring::registry()?;
    let space = autoselect_space(&select_classes(&registry, &["all".to_string()])?)?;
    let context = configs.display().to_string();
    let text = std::fs::read_to_string(configs).map_err(|e| Error::io(configs, e))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| Error::invalid(&context, "json", e.to_string()))?;
    let items = json.as_array().ok_or_else(|| {
        Error::invalid(
            &context,
            "json",
            "expected an array of configurations (or of {\"name\", \"config\"})",
        )
    })?;
    let mut members = Vec::new();
    for (i, item) in items.iter().enumerate() {
        let (name, config) = match (item.get("name"), item.get("config")) {
            (name, Some(config)) if item.get("model").is_none() => (
                name.and_then(|n| n.as_str())
                    .map_or(format!("member-{}", i + 1), str::to_string),
                config,
            ),
            _ => (format!("member-{}", i + 1), item),
        };
        let config = space
            .configuration_from_json(config)
            .map_err(|e| Error::invalid(&context, format!("[{i}] (`{name}`)"), e.to_string()))?;
        members.push((name, config.to_json()));
    }
    let portfolio = Portfolio::import(members, &context)?;
    match out {
        Some(path) => {
            portfolio.write(path)?;
            println!(
                "wrote {}: {} members in the order given",
                path.display(),
                portfolio.members.len()
            );
            print_members(&portfolio);
        }
        None => print!("{}", portfolio.to_json_string()),
    }
    Ok(())
}
