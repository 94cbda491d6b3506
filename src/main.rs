//! The mpcfolio command line.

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
    ExitCode::from(mpcfolio::main_with_args(std::env::args_os().collect()))
}
