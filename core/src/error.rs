//! One error type for misuse (bad files, bad fields, bad values) and for a run that finished
//! with nothing to show. Failures of a trial are data (a status), never an `Error`.

use std::path::{Path, PathBuf};

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system error on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A value that breaks a rule. `context` names the file or object, `field` the item in it.
    #[error("{context}: {field}: {message}")]
    Invalid {
        context: String,
        field: String,
        message: String,
    },
    /// The input was fine and the work ran, but nothing succeeded (every trial failed): a
    /// result, not a mistake, so the process exits 1, not 2.
    #[error("{context}: {field}: {message}")]
    NothingSucceeded {
        context: String,
        field: String,
        message: String,
    },
    /// A signal (Ctrl-C, SIGTERM) stopped the run; what finished is on disk and the run
    /// resumes. Exits 128 + the signal, as a shell reports it.
    #[error("interrupted by signal {signal}: {message}")]
    Interrupted { signal: i32, message: String },
}

impl Error {
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    pub fn invalid(
        context: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Invalid {
            context: context.into(),
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn nothing_succeeded(
        context: impl Into<String>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::NothingSucceeded {
            context: context.into(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// The process exit code that reports this error: 1 when the run finished with nothing
    /// succeeded, 2 for bad input (as clap uses for bad arguments).
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::NothingSucceeded { .. } => 1,
            Error::Io { .. } | Error::Invalid { .. } => 2,
            Error::Interrupted { signal, .. } => (128 + signal).clamp(129, 255) as u8,
        }
    }

    /// The error with its field named as the host's user knows it: a field equal to a key of
    /// `names` (or starting with it and a space, as `tunable_goal theta`) gets its value, e.g.
    /// `iterations` → `--iters`, and so does a key the message mentions in backticks. Core
    /// names its own fields; the host translates. An error about a file (its context a path)
    /// keeps the file's own field names.
    pub fn with_names(self, names: &[(&str, &str)]) -> Self {
        match &self {
            Error::Invalid { context, .. }
                if context.contains('/') || Path::new(context).extension().is_some() =>
            {
                self
            }
            _ => self.with_names_in_files(names),
        }
    }

    /// As [`Error::with_names`], also for errors about a file (for fields that are not the
    /// file's own, such as `resume`).
    pub fn with_names_in_files(self, names: &[(&str, &str)]) -> Self {
        match self {
            Error::Invalid {
                context,
                field,
                message,
            } => {
                let renamed = names.iter().find_map(|(from, to)| {
                    if field == *from {
                        Some(to.to_string())
                    } else {
                        field
                            .strip_prefix(from)
                            .filter(|rest| rest.starts_with(' '))
                            .map(|rest| format!("{to}{rest}"))
                    }
                });
                // An option the message mentions by name (`allow_failed`) reads as the host's.
                let message = names
                    .iter()
                    .fold(message, |m, (from, to)| m.replace(&format!("`{from}`"), to));
                Error::Invalid {
                    context,
                    field: renamed.unwrap_or(field),
                    message,
                }
            }
            other => other,
        }
    }

    /// The error with its context renamed from `from` to `to` (the host naming the flag a
    /// value came from: `benchmark` → `--benchmark`); other errors pass unchanged.
    pub fn context_as(self, from: &str, to: &str) -> Self {
        match self {
            Error::Invalid {
                context,
                field,
                message,
            } if context == from => Error::Invalid {
                context: to.to_string(),
                field,
                message,
            },
            other => other,
        }
    }

    /// The same error seen from a named file (e.g. a dataset check reported for `d.npz`).
    pub fn in_file(self, path: impl AsRef<Path>) -> Self {
        match self {
            Error::Invalid {
                context,
                field,
                message,
            } => Error::Invalid {
                context: if context.is_empty() {
                    path.as_ref().display().to_string()
                } else {
                    format!("{} ({context})", path.as_ref().display())
                },
                field,
                message,
            },
            other => other,
        }
    }
}
