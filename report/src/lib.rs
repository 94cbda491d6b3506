//! `mpcfolio report`: one self-contained HTML page (inline SVG, no scripts, no network) for a
//! model-tuning run, a control-tuning run, a `control eval` output, an experiment or a META
//! directory. Plotting stays out of the core: this crate reads what the core writes.

mod codesign;
pub mod html;
pub mod plot;
mod sections;

use mpcfolio_core::plugin::Registry;
use mpcfolio_core::{Error, Result};
use std::path::{Path, PathBuf};

/// What a path holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    ModelRun,
    ControlRun,
    /// A `control eval` output (`.npz` of closed-loop trajectories).
    ControlEval,
    Experiment,
    Meta,
    Codesign,
}

/// Recognises a directory (or `control eval` file) by the files the core writes in it.
pub fn detect(path: &Path) -> Result<Kind> {
    if path.is_file() {
        if path.extension().is_some_and(|e| e == "npz") {
            return Ok(Kind::ControlEval);
        }
        return Err(not_a_run(path));
    }
    if path.join("experiment.json").exists() {
        return Ok(Kind::Experiment);
    }
    if path.join("plan.json").exists() {
        return Ok(Kind::Meta);
    }
    let run = path.join("run.json");
    if run.exists() {
        let text = std::fs::read_to_string(&run).map_err(|e| Error::io(&run, e))?;
        let format = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("format").and_then(|f| f.as_str()).map(str::to_string))
            .unwrap_or_default();
        return match format.as_str() {
            mpcfolio_core::tune::model_tuner::RUN_FORMAT => Ok(Kind::ModelRun),
            mpcfolio_core::tune::control_tuner::RUN_FORMAT => Ok(Kind::ControlRun),
            mpcfolio_core::codesign::CODESIGN_FORMAT => Ok(Kind::Codesign),
            other => Err(Error::invalid(
                run.display().to_string(),
                "format",
                format!("`{other}` is not a run this report knows"),
            )),
        };
    }
    Err(not_a_run(path))
}

fn not_a_run(path: &Path) -> Error {
    Error::invalid(
        path.display().to_string(),
        "report",
        "not a run: expected a tuning run directory (run.json), an experiment (experiment.json), \
         a META directory (plan.json) or a `control eval` output (.npz)",
    )
}

/// Options of a report.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Held-out data for a model run's RMSE and trajectory plot (default: the run's own data).
    pub data: Option<PathBuf>,
}

/// The page of `path`.
pub fn render(path: &Path, registry: &Registry, options: &Options) -> Result<String> {
    match detect(path)? {
        Kind::ModelRun => sections::model_run(path, registry, options),
        Kind::ControlRun => sections::control_run(path, registry),
        Kind::ControlEval => sections::control_eval(path),
        Kind::Experiment => sections::experiment(path),
        Kind::Meta => sections::meta(path),
        Kind::Codesign => codesign::codesign(path),
    }
}

/// Writes the page to `out` (default `report.html` in the directory, or beside the file).
pub fn write(
    path: &Path,
    registry: &Registry,
    options: &Options,
    out: Option<&Path>,
) -> Result<PathBuf> {
    let html = render(path, registry, options)?;
    let out = match out {
        Some(o) => o.to_path_buf(),
        None if path.is_dir() => path.join("report.html"),
        None => path.with_extension("html"),
    };
    mpcfolio_core::fsutil::write_atomic_bytes(&out, html.as_bytes())?;
    Ok(out)
}
