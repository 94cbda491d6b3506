//! mpcfolio's command line as a library: the `mpcfolio` binary (src/main.rs) and the Python
//! package (python/) both run it, so that a notebook gets what the CLI does, byte for byte.

mod cli;
mod wiring;

use std::ffi::OsString;
use std::path::PathBuf;
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, OnceLock};

pub use cli::plugin_table;
pub use mpcfolio_core::{Error, Result};
pub use wiring::{add_plugin_dirs, builtin_registry, plugins_loaded, registry};

/// How this process starts copies of itself (trial workers, Slurm tasks): set once, before
/// the first command, by a host that is not the `mpcfolio` binary (the Python package starts
/// `python -m mpcfolio`).
static SELF_COMMAND: OnceLock<Vec<OsString>> = OnceLock::new();

/// Set by a host that keeps running on Ctrl-C (the Python package): a signal number its
/// handler stores, at which local worker pools stop waiting (`Error::Interrupted`).
static HOST_INTERRUPT: OnceLock<Arc<AtomicUsize>> = OnceLock::new();

/// The flag through which a host interrupts commands: local worker pools made after this call
/// end their waits with `Error::Interrupted` once it holds a signal number.
pub fn interrupt_flag() -> Arc<AtomicUsize> {
    HOST_INTERRUPT
        .get_or_init(|| Arc::new(AtomicUsize::new(0)))
        .clone()
}

pub(crate) fn host_interrupt() -> Option<Arc<AtomicUsize>> {
    HOST_INTERRUPT.get().cloned()
}

/// Sets the program and leading arguments that run this command line in a new process; false
/// if it was set already (the first setting stays).
pub fn set_self_command(command: Vec<OsString>) -> bool {
    !command.is_empty() && SELF_COMMAND.set(command).is_ok()
}

/// The program and leading arguments that run this command line in a new process. For the
/// binary, /proc/self/exe: it names the running binary even after it was replaced on disk (a
/// rebuild or reinstall during a long run); elsewhere the path it was started from.
pub(crate) fn self_command() -> Result<(PathBuf, Vec<OsString>)> {
    if let Some(command) = SELF_COMMAND.get() {
        return Ok((PathBuf::from(&command[0]), command[1..].to_vec()));
    }
    let proc_exe = std::path::Path::new("/proc/self/exe");
    let exe = if proc_exe.exists() {
        proc_exe.to_path_buf()
    } else {
        std::env::current_exe().map_err(|e| Error::io("mpcfolio", e))?
    };
    Ok((exe, Vec::new()))
}

/// Runs one command, `args` without the program name. An argument error becomes
/// `Error::Invalid` naming the arguments, with clap's first lines as its message.
pub fn run_command<I, T>(args: I) -> Result<()>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    use clap::Parser as _;
    let argv = std::iter::once(OsString::from("mpcfolio")).chain(args.into_iter().map(Into::into));
    let argv: Vec<OsString> = argv.collect();
    let cli = cli::Cli::try_parse_from(&argv).map_err(|e| {
        let shown: Vec<String> = argv[1..]
            .iter()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        Error::invalid("arguments", shown.join(" "), clap_message(&e))
    })?;
    cli::run(cli)
}

/// The whole program: parses the process's arguments, runs the command and prints errors as
/// the binary does; returns the exit code.
pub fn main_with_args(args: Vec<OsString>) -> u8 {
    use clap::Parser as _;
    // Run files are JSON, which holds only UTF-8: a path that is not would fail half-way
    // through a run, so every argument is checked before anything is written.
    if let Some((i, arg)) = args
        .iter()
        .enumerate()
        .skip(1)
        .find(|(_, a)| a.to_str().is_none())
    {
        eprintln!(
            "error: argument {i} (`{}`): is not valid UTF-8; mpcfolio's run and result files \
             are JSON, so paths must be UTF-8",
            arg.to_string_lossy()
        );
        return 2;
    }
    let parsed = match cli::Cli::try_parse_from(&args) {
        Ok(parsed) => parsed,
        // Help and version, and the help clap shows for a missing subcommand.
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
        Err(e) => {
            eprintln!("error: {} (see --help)", clap_message(&e));
            return 2;
        }
    };
    match cli::run(parsed) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    }
}

/// clap's own errors run to several lines (usage, a hint); ours are one line naming the
/// argument: the message and the lines that continue it (e.g. the missing arguments), up to
/// the usage block.
fn clap_message(e: &clap::Error) -> String {
    let text = e.to_string();
    let message: Vec<&str> = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.is_empty() && !l.starts_with("Usage:"))
        .collect();
    message.join(" ").trim_start_matches("error: ").to_string()
}
