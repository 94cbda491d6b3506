//! The mpcfolio command line.

mod cli;
mod wiring;

use clap::Parser as _;
use std::process::ExitCode;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, which turns `mpcfolio benchmarks list | head` into a panic on the
    // next print; a command-line tool should end quietly like any other when its reader leaves.
    #[cfg(unix)]
    // SAFETY: called first, before any thread starts; it only sets signal dispositions.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        // Past a file-size limit (ulimit -f) a write then fails with EFBIG, which is reported
        // and cleaned up like any write error, instead of the signal killing the process
        // with a half-written temporary.
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    // Run files are JSON, which holds only UTF-8: a path that is not would fail half-way
    // through a run, so every argument is checked before anything is written.
    if let Some((i, arg)) = std::env::args_os()
        .enumerate()
        .skip(1)
        .find(|(_, a)| a.to_str().is_none())
    {
        eprintln!(
            "error: argument {i} (`{}`): is not valid UTF-8; mpcfolio's run and result files \
             are JSON, so paths must be UTF-8",
            arg.to_string_lossy()
        );
        return ExitCode::from(2);
    }
    // clap's own errors run to several lines (usage, a hint); ours are one line naming the
    // argument, with --help a command away.
    let args = match cli::Cli::try_parse() {
        Ok(args) => args,
        // Help and version, and the help clap shows for a missing subcommand.
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => {
            // The message and the lines that continue it (e.g. the missing arguments), up to
            // the usage block.
            let text = e.to_string();
            let message: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty() && !l.starts_with("Usage:"))
                .collect();
            let first = message.join(" ");
            let first = first.trim_start_matches("error: ");
            eprintln!("error: {first} (see --help)");
            return ExitCode::from(2);
        }
    };
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
