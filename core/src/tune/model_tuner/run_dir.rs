//! What a model-tuning run directory's `run.json` must keep on resume.

use super::{ModelRunManifest, RUN_FORMAT};
use crate::bo::optimizer::InitialDesign;
use crate::tune::bo_run::{Manifest, Same};
use crate::Result;

impl Manifest for ModelRunManifest {
    const FORMAT: &'static str = RUN_FORMAT;

    fn format(&self) -> &str {
        &self.format
    }

    fn iterations(&self) -> usize {
        self.spec.iterations
    }

    fn check_resume(&self, asked: &Self, same: &Same) -> Result<()> {
        same.text("data.hash", self.data.hash.clone(), asked.data.hash.clone())?;
        same.json("classes", &self.classes, &asked.classes)?;
        same.json("protocol", &self.spec.protocol, &asked.spec.protocol)?;
        same.json("horizon", &self.spec.horizon, &asked.spec.horizon)?;
        same.json("seed", &self.spec.seed, &asked.spec.seed)?;
        // The same kind of design; a Sobol or random design keeps the size it started with.
        let kind = |d: &InitialDesign| match d {
            InitialDesign::Sobol { .. } => "sobol".to_string(),
            InitialDesign::Random { .. } => "random".to_string(),
            other => serde_json::to_string(other).expect("serialises"),
        };
        same.text(
            "initial_design",
            kind(&self.spec.initial_design),
            kind(&asked.spec.initial_design),
        )
    }

    /// A larger `--iters` extends the run with the design it started with.
    fn extended(&self, asked: &Self) -> Self {
        let mut updated = asked.clone();
        updated.spec.initial_design = self.spec.initial_design.clone();
        updated
    }
}
