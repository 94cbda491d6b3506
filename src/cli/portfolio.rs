//! `mpcfolio portfolio`: greedy portfolios from a performance matrix.

use clap::{Args, Subcommand};
use mpcfolio_core::portfolio::{
    BuildOptions, CsvOptions, FailedCells, PerformanceMatrix, Portfolio,
};
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum PortfolioCommand {
    /// Build a greedy portfolio (Auto-sklearn 2.0) from raw scores, lower is better.
    Build(BuildArgs),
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
            let mut matrix = PerformanceMatrix::read_csv(
                &a.matrix,
                CsvOptions {
                    allow_failed: a.allow_failed,
                },
            )?;
            if let Some(configs) = &a.configs {
                matrix
                    .attach_configs(PerformanceMatrix::read_configs(configs)?)
                    .map_err(|e| e.in_file(configs))?;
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
        println!(
            "  {:>3}. {:<20} objective {:.6}  {config}",
            i + 1,
            m.name,
            m.objective
        );
    }
}
