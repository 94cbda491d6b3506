//! Finding and loading plugin libraries. Every failure is a `LoadError` naming the file, and
//! loading goes on with the other files: one broken plugin never stops the host.

use crate::convert::parse_json;
use crate::ffi::PluginModuleRef;
use crate::import::{DynBenchmark, DynModelClass, DynOptimizer, DynSimulatorClass, Origin};
use crate::Plugins;
use abi_stable::library::{lib_header_from_path, LibraryError};
use abi_stable::std_types::RResult;
use mpcfolio_core::plugin::{Registry, Source};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The environment variable listing plugin directories (or files), separated like `PATH`.
pub const PLUGIN_PATH_VAR: &str = "MPCFOLIO_PLUGIN_PATH";

/// Lines of an `abi_stable` layout report kept in a message: the report runs to thousands of
/// lines, and its end says which type and field differ.
const KEPT_LINES: usize = 8;

/// One loaded library and the plugins it gave.
pub struct Library {
    pub path: PathBuf,
    /// The plugin crate's name and version, as it reports them.
    pub crate_name: String,
    pub version: String,
    pub plugins: Plugins,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LoadError {
    pub path: PathBuf,
    pub message: String,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "plugin {}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for LoadError {}

fn load_error(path: &Path, message: impl Into<String>) -> LoadError {
    let message = message.into();
    // Errors of the wrappers already start with the file; say it once.
    let prefix = format!("{}: ", path.display());
    let message = match message.strip_prefix(&prefix) {
        Some(rest) => rest.to_string(),
        None => message,
    };
    LoadError {
        path: path.to_path_buf(),
        message,
    }
}

/// The directories given on the command line, then those of `MPCFOLIO_PLUGIN_PATH`.
pub fn plugin_dirs(cli: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs = cli.to_vec();
    if let Some(var) = std::env::var_os(PLUGIN_PATH_VAR) {
        dirs.extend(std::env::split_paths(&var).filter(|p| !p.as_os_str().is_empty()));
    }
    dirs
}

fn is_library(path: &Path) -> bool {
    path.is_file()
        && path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.ends_with(std::env::consts::DLL_SUFFIX))
}

/// Loads every library in `dirs` (a directory's files ending in the platform's library suffix,
/// in name order; a path naming a file is loaded as it is). A file reached twice loads once.
pub fn load_dirs(dirs: &[PathBuf]) -> (Vec<Library>, Vec<LoadError>) {
    let mut files = Vec::new();
    let mut errors = Vec::new();
    for dir in dirs {
        if dir.is_file() {
            files.push(dir.clone());
            continue;
        }
        let entries = match std::fs::read_dir(dir) {
            Ok(entries) => entries,
            Err(e) => {
                let why = if e.kind() == std::io::ErrorKind::NotFound {
                    "no such plugin directory".to_string()
                } else {
                    format!("cannot read the plugin directory: {e}")
                };
                errors.push(load_error(dir, why));
                continue;
            }
        };
        let mut found: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| is_library(p))
            .collect();
        found.sort();
        files.extend(found);
    }
    let mut seen = Vec::new();
    let mut libraries = Vec::new();
    for file in files {
        let canonical = file.canonicalize().unwrap_or_else(|_| file.clone());
        if seen.contains(&canonical) {
            continue;
        }
        seen.push(canonical);
        match load_file(&file) {
            Ok((library, errs)) => {
                libraries.push(library);
                errors.extend(errs);
            }
            Err(e) => errors.push(e),
        }
    }
    (libraries, errors)
}

/// The last lines of a long message, with a note of how many were cut.
fn tail(text: &str) -> String {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if lines.len() <= KEPT_LINES {
        return lines.join("\n");
    }
    format!(
        "[{} lines of abi_stable's report cut; its end:]\n{}",
        lines.len() - KEPT_LINES,
        lines[lines.len() - KEPT_LINES..].join("\n")
    )
}

fn describe(e: &LibraryError) -> String {
    match e {
        LibraryError::OpenError { err, .. } => {
            format!("not a plugin: the file cannot be opened as a shared library ({err})")
        }
        LibraryError::GetSymbolError { .. } => "not an mpcfolio plugin: the library exports no \
             abi_stable root module (a plugin is a cdylib calling \
             `mpcfolio_plugin_kit::export_plugins!`)"
            .into(),
        LibraryError::IncompatibleVersionNumber {
            expected_version,
            actual_version,
            ..
        } => format!(
            "built against plugin interface {actual_version}, but this host speaks interface \
             {expected_version}; rebuild the plugin against this mpcfolio's mpcfolio-plugin-kit"
        ),
        LibraryError::AbiInstability(_) | LibraryError::InvalidCAbi { .. } => format!(
            "its interface layout differs from this host's (built against another \
             mpcfolio-plugin-kit?); rebuild it against this one.\n{}",
            tail(&e.to_string())
        ),
        LibraryError::InvalidAbiHeader(_) => "built with an incompatible abi_stable; rebuild it \
             against this mpcfolio's mpcfolio-plugin-kit"
            .into(),
        other => tail(&other.to_string()),
    }
}

/// Loads one library. `Err` when the file is not a usable plugin library; otherwise the
/// plugins that loaded, and an error for each one that did not.
pub fn load_file(path: &Path) -> Result<(Library, Vec<LoadError>), LoadError> {
    // `lib_header_from_path` rather than `RootModule::load_from_file`, which caches the first
    // library per module type and would hand it out for every later file.
    let header = lib_header_from_path(path).map_err(|e| load_error(path, describe(&e)))?;
    let module = header
        .init_root_module::<PluginModuleRef>()
        .map_err(|e| load_error(path, describe(&e)))?;
    let origin = Arc::new(Origin::for_file(path));
    let fail = |what: &str, e: &str| load_error(path, format!("{what}: {e}"));
    let info = match (module.library())() {
        RResult::ROk(text) => {
            parse_json("library info", &text).map_err(|e| fail("library info", &e))?
        }
        RResult::RErr(e) => return Err(fail("library info", &e)),
    };
    let field = |f: &str| {
        info.get(f)
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string()
    };
    let mut library = Library {
        path: path.to_path_buf(),
        crate_name: field("crate"),
        version: field("version"),
        plugins: Plugins::default(),
    };
    let mut errors = Vec::new();
    macro_rules! kind {
        ($list:ident, $wrap:ident, $field:ident) => {
            match (module.$list())() {
                RResult::ROk(objects) => {
                    for object in objects {
                        match $wrap::new(object, origin.clone()) {
                            Ok(p) => library.plugins.$field.push(Arc::new(p)),
                            Err(e) => errors.push(load_error(path, e.to_string())),
                        }
                    }
                }
                RResult::RErr(e) => errors.push(fail(stringify!($list), &e)),
            }
        };
    }
    kind!(model_classes, DynModelClass, model_classes);
    kind!(optimizers, DynOptimizer, optimizers);
    kind!(simulators, DynSimulatorClass, simulators);
    kind!(benchmarks, DynBenchmark, benchmarks);
    if library.plugins.is_empty() && errors.is_empty() {
        errors.push(load_error(path, "the library exports no plugins"));
    }
    Ok((library, errors))
}

/// Registers every plugin of `libraries` with `Source::Library`; a name already registered
/// (by a built-in or another library) is an error naming both, and the first one stays.
pub fn register_all(registry: &mut Registry, libraries: &[Library]) -> Vec<LoadError> {
    let mut errors = Vec::new();
    for lib in libraries {
        let source = || Source::Library(lib.path.clone());
        let mut note = |r: mpcfolio_core::Result<()>| {
            if let Err(e) = r {
                errors.push(load_error(&lib.path, e.to_string()));
            }
        };
        for c in &lib.plugins.model_classes {
            note(registry.register_model_class(c.clone(), source()));
        }
        for o in &lib.plugins.optimizers {
            note(registry.register_optimizer(o.clone(), source()));
        }
        for s in &lib.plugins.simulators {
            note(registry.register_simulator(s.clone(), source()));
        }
        for b in &lib.plugins.benchmarks {
            note(registry.register_benchmark(b.clone(), source()));
        }
    }
    errors
}
