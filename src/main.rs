//! The mpcfolio command line.

mod cli;
mod wiring;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            // 2 = the user's input was wrong (as clap uses for bad arguments).
            ExitCode::from(2)
        }
    }
}
