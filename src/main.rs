//! The mpcfolio command line.

mod cli;
mod wiring;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, which turns `mpcfolio benchmarks list | head` into a panic on the
    // next print; a command-line tool should end quietly like any other when its reader leaves.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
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
