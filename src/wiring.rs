//! The one place where the host names concrete plugins: it registers the built-ins, then the
//! plugin libraries of `--plugins` and `MPCFOLIO_PLUGIN_PATH`.

use mpcfolio_core::plugin::Registry;
use mpcfolio_core::Result;
use mpcfolio_plugin_kit::{load_dirs, plugin_dirs, register_all, Library, LoadError};
use std::path::PathBuf;
use std::sync::OnceLock;

/// Adds `--plugins` directories in front of `MPCFOLIO_PLUGIN_PATH`, so this process and the
/// worker processes it starts (which inherit the variable) see the same plugins. Call before
/// any thread starts.
pub fn add_plugin_dirs(dirs: &[PathBuf]) -> Result<()> {
    if dirs.is_empty() {
        return Ok(());
    }
    // Absolute, so workers started elsewhere find the same files.
    let mut all: Vec<PathBuf> = dirs
        .iter()
        .map(|d| std::path::absolute(d).unwrap_or_else(|_| d.clone()))
        .collect();
    if let Some(var) = std::env::var_os(mpcfolio_plugin_kit::load::PLUGIN_PATH_VAR) {
        all.extend(std::env::split_paths(&var));
    }
    let joined = std::env::join_paths(&all).map_err(|e| {
        mpcfolio_core::Error::invalid("--plugins", format!("{all:?}"), e.to_string())
    })?;
    std::env::set_var(mpcfolio_plugin_kit::load::PLUGIN_PATH_VAR, joined);
    Ok(())
}

static LOADED: OnceLock<(Vec<Library>, Vec<LoadError>)> = OnceLock::new();

/// The plugin libraries, loaded once per process (libraries are never unloaded).
fn libraries() -> &'static (Vec<Library>, Vec<LoadError>) {
    LOADED.get_or_init(|| load_dirs(&plugin_dirs(&[])))
}

/// Whether this process has loaded its plugin libraries (later directories are not read).
pub fn plugins_loaded() -> bool {
    LOADED.get().is_some()
}

/// Every plugin, built-in and loaded, with the errors of the libraries that failed to load
/// or clashed (the host goes on without them).
pub fn registry_and_errors() -> Result<(Registry, Vec<LoadError>, &'static [Library])> {
    let mut registry = builtin_registry()?;
    let (libs, load_errors) = libraries();
    let mut errors = load_errors.clone();
    errors.extend(register_all(&mut registry, libs));
    Ok((registry, errors, libs))
}

/// The built-in plugins alone, without reading any plugin library (so that a host can still
/// add plugin directories afterwards).
pub fn builtin_registry() -> Result<Registry> {
    let mut registry = Registry::new();
    mpcfolio_sim_mujoco::register(&mut registry)?;
    mpcfolio_benchmarks::register(&mut registry)?;
    mpcfolio_sysid::register(&mut registry)?;
    mpcfolio_optimizers::register(&mut registry)?;
    Ok(registry)
}

/// The registry every command uses; plugin errors are reported on stderr once per process.
pub fn registry() -> Result<Registry> {
    static REPORTED: OnceLock<()> = OnceLock::new();
    let (registry, errors, _) = registry_and_errors()?;
    REPORTED.get_or_init(|| {
        for e in &errors {
            eprintln!("warning: {e}");
        }
    });
    Ok(registry)
}
