mod benchmarks;
mod data;
mod opt;
mod portfolio;

use clap::{Parser, Subcommand};
use mpcfolio_core::Result;

/// Automatic tuning of data-driven model predictive control.
#[derive(Parser, Debug)]
#[command(name = "mpcfolio", version, about, propagate_version = true)]
pub struct Cli {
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
    /// Ask/tell Bayesian optimisation of an external program; the run directory is the state.
    #[command(subcommand)]
    Opt(opt::OptCommand),
    /// Build and inspect greedy portfolios of configurations.
    #[command(subcommand)]
    Portfolio(portfolio::PortfolioCommand),
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Benchmarks(c) => benchmarks::run(c),
        Command::Data(c) => data::run(c),
        Command::Opt(c) => opt::run(c),
        Command::Portfolio(c) => portfolio::run(c),
    }
}
