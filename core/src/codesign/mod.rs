//! Co-design: search a robot's morphology together with its controller. A design file
//! (`design.toml`, [`DesignFile`]) declares the parameters (per-part scale, length, mass,
//! joint effort and damping), their bounds and symmetry groups, the constraints and the
//! objectives; a [`Designer`] (a plugin: it knows the robot's file format) turns a design into
//! a robot file and a benchmark; [`run`] is the outer BO over designs with an inner control
//! tuning per design.

mod file;
mod front;
mod joint;
mod run;

pub use file::*;
pub use front::*;
pub use joint::{joint_space, split_joint, DESIGN_HYPERPARAMETER};
pub use run::*;

use crate::plugin::Benchmark;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Benchmarks named `design:<robot>:<robot file>` are a design's (see
/// [`crate::plugin::Registry::benchmark`]).
pub const DESIGN_PREFIX: &str = "design:";

/// The benchmark name of a design's robot file.
pub fn design_benchmark_name(robot: &str, file: &Path) -> String {
    format!("{DESIGN_PREFIX}{robot}:{}", file.display())
}

/// What a designer made of one design.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Realised {
    /// The robot file written (URDF or MJCF).
    pub file: PathBuf,
    /// Σ of the links' masses, kg.
    pub total_mass: f64,
    /// Σ of the actuated joints' effort (or gear) limits.
    pub total_effort: f64,
    /// Each link a parameter changes, with its length: from its joint to its one child joint,
    /// or twice the distance to its centre of mass for a last link.
    pub link_lengths: Vec<(String, f64)>,
}

/// A robot whose morphology co-design can change: the plugin side of co-design.
pub trait Designer: Send + Sync {
    /// The robot's name (a benchmark name, e.g. `cartpole-urdf`).
    fn robot(&self) -> &str;
    /// `urdf` or `xml` (MJCF): the extension of the files `realise` writes.
    fn file_extension(&self) -> &str;
    /// The parameters' targets exist and their kinds apply (an error names `source`, the
    /// parameter and the target).
    fn check(&self, source: &str, params: &[DesignParam]) -> Result<()>;
    /// Writes the design (`values[i]` for `params[i]`) to `out` and validates it (positive
    /// masses, positive-definite inertias, no overlapping parts at the initial pose). An error
    /// makes the design infeasible, with the error as its reason.
    fn realise(&self, params: &[DesignParam], values: &[f64], out: &Path) -> Result<Realised>;
    /// The benchmark of a file that `realise` wrote, under `name`.
    fn benchmark(&self, name: &str, file: &Path) -> Result<Arc<dyn Benchmark>>;
    /// This designer with a user's robot file (`text`, named `source` in errors) as the body
    /// that designs start from, the robot's task and controls kept (`codesign --urdf`). The
    /// file must simulate as the robot does (the same controlled joints and state).
    fn rebase(&self, source: &str, text: &str) -> Result<Arc<dyn Designer>> {
        let _ = text;
        Err(Error::invalid(
            source,
            "robot",
            format!(
                "co-design of {} cannot start from a user's file",
                self.robot()
            ),
        ))
    }
}
