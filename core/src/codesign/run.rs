//! Nested co-design: an outer BO over the design space (the default design first in its
//! initial design), and for each design an inner control tuning with the same budget, planned
//! with the design's own simulator (`true-dynamics`) or with models learned from data
//! generated on the design (`data-driven`, [`DataDrivenInner`]). Then the finalists (the best designs, and the default one
//! for comparison) are re-tuned at a larger budget with another seed, and the best of them is
//! the result.
//!
//! Run directory:
//! - `run.json` (the spec), `proposals.jsonl` and `designs.jsonl` (one [`DesignRecord`] per
//!   evaluated design, written as each finishes);
//! - `designs/<id>/`: the design's robot file, its data (`data.npz`, data-driven) and its
//!   inner run (`inner/`), and for a finalist
//!   the re-tuning (`final/`) and, with `cold_baseline`, a cold-start inner run (`cold/`);
//! - `finalists.jsonl`, `best.json` and the best design's robot file (`best.urdf`);
//! - `pareto.json` and `pareto.csv` (the non-dominated designs over score and the secondary
//!   objectives), `report.md`.
//!
//! A kill at any point resumes (`resume`): finished designs are read back, the design that
//! was running resumes its inner run, and finalists already re-tuned are kept.

use super::{design_benchmark_name, pareto_front, DesignFile, Designer, Realised, Secondary};
use crate::bo::optimizer::{BoOptimizer, InitialDesign, Origin, Settings, Status, Trial};
use crate::data::{read_npz, write_npz, Dataset};
use crate::fsutil::write_atomic_bytes;
use crate::plugin::Registry;
use crate::space::Configuration;
use crate::tune::bo_run::{
    read_json, run_bo_serial, write_json, LoggedTrial, Manifest, RunDir, Same,
};
use crate::tune::control_tuner::{
    tune_control, tune_control_on_simulator, ControlSummary, ControlTrialRecord, ControlTuningSpec,
    Event, Init, Mode, SimulatorTuningSpec,
};
use crate::tune::store::{read_records, JsonLog};
use crate::tune::worker::Executor;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub const CODESIGN_FORMAT: &str = "mpcfolio-codesign/1";
const CONTEXT: &str = "codesign";

/// What the inner loop plans with.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Default,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::Display,
    strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum Inner {
    /// The design's own simulator (fast; the low fidelity).
    #[default]
    TrueDynamics,
    /// Data generated on the design, a tuned model, the controller tuned on it.
    DataDriven,
}

/// How design and controller are searched.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Default,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::Display,
    strum::VariantNames,
)]
#[serde(rename_all = "kebab-case")]
#[strum(serialize_all = "kebab-case")]
pub enum CodesignMode {
    /// An outer BO over designs, an inner control tuning per design.
    #[default]
    Nested,
    /// One space holding both design and controller.
    Joint,
}

/// What a co-design run was asked to do. Everything but `designs` must match on resume.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CodesignSpec {
    /// Where the design file came from, for messages (not part of the run's identity).
    #[serde(skip)]
    pub design_source: String,
    pub robot: String,
    pub design: DesignFile,
    /// Designs the outer BO evaluates (the default design included).
    pub designs: usize,
    /// Inner control-tuning trials per design.
    pub inner_iterations: usize,
    pub optimizers: Vec<String>,
    pub seed: u64,
    /// Each design's inner tuning starts from the incumbents of the nearest designs evaluated
    /// so far (`neighbours` of them); false: every inner run starts cold (Sobol).
    pub warm_start: bool,
    pub neighbours: usize,
    /// How many of the best designs are re-tuned (the default design always is too).
    pub finalists: usize,
    /// The finalists' re-tuning budget, × `inner_iterations`.
    pub final_factor: usize,
    /// λ of the inner objective score + λ·progress.
    pub progress_weight: f64,
    /// Also run a cold-start inner tuning per design (to measure the warm start).
    #[serde(default)]
    pub cold_baseline: bool,
    /// The inner planner's simulator steps per time step (None: the robot's own).
    #[serde(default)]
    pub plan_substeps: Option<usize>,
    /// Control portfolio members mapped onto the robot: the inner warm start of a design whose
    /// neighbours give none (the first designs, and those near only failures).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub control_start: Vec<serde_json::Value>,
    /// A user's robot file that designs start from in place of the robot's own
    /// (`codesign --urdf`); the robot gives the task and controls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base: Option<BaseFile>,
    /// Nested or joint (runs from before the joint mode read nested).
    #[serde(default)]
    pub mode: CodesignMode,
    /// What the inner tuning plans with (runs from before data-driven read true-dynamics).
    #[serde(default)]
    pub inner: Inner,
    /// With `Inner::DataDriven`: the data and the model side of each design's tuning.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_driven: Option<DataDrivenInner>,
}

/// The data-driven inner loop: the whole AutoMPC loop per design. Random-input data are
/// generated on the design (`designs/<id>/data.npz`, the same seed for every design, so that
/// designs differ only in their body), and `tune control` runs on them end to end: surrogates
/// tuned from the model portfolio, the controller's model, cost and optimizer in one space. A
/// design's score is its incumbent's true-dynamics score, the incumbent chosen by the
/// surrogates as `tune control` does.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataDrivenInner {
    pub trajectories: usize,
    pub steps: usize,
    pub data_seed: u64,
    /// The controller's model classes.
    pub classes: Vec<String>,
    /// The classes the surrogates are tuned over.
    pub surrogate_classes: Vec<String>,
    pub surrogate_iterations: usize,
    pub bootstraps: usize,
    pub surrogate_quantile: f64,
    /// Model portfolio members (AutoSelect configurations) that start the surrogates' tuning.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub model_portfolio: Vec<serde_json::Value>,
}

impl CodesignSpec {
    /// The data-driven settings when the inner tuning plans with learned models.
    pub fn learned(&self) -> Option<&DataDrivenInner> {
        self.data_driven
            .as_ref()
            .filter(|_| self.inner == Inner::DataDriven)
    }

    /// The outer loop's trials: one per design (nested), or designs × inner iterations
    /// (joint: one episode each, the nested mode's simulation budget).
    pub fn trials(&self) -> usize {
        match self.mode {
            CodesignMode::Nested => self.designs,
            CodesignMode::Joint => self.designs * self.inner_iterations,
        }
    }
}

/// A user's robot file: where it was read and its SHA-256, so that a resume with another file
/// is refused. The run keeps a copy (`base.<ext>`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseFile {
    pub path: PathBuf,
    pub sha256: String,
}

impl BaseFile {
    /// The file's text and its record.
    pub fn read(path: &Path) -> Result<(BaseFile, String)> {
        use sha2::{Digest, Sha256};
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let sha256 = Sha256::digest(text.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        Ok((
            BaseFile {
                path: path.to_path_buf(),
                sha256,
            },
            text,
        ))
    }
}

/// Generates a design's data: (benchmark, trajectories, steps, seed) → dataset. The host
/// gives it (the excitation signals are the benchmark plugins').
pub type GenerateData =
    dyn Fn(&dyn crate::plugin::Benchmark, usize, usize, u64) -> Result<Dataset> + Sync;

/// Whether a design was scored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DesignStatus {
    Success,
    /// The design broke a constraint or did not validate: its controller was not tuned.
    Infeasible,
    /// Its inner tuning found no working controller.
    Failed,
}

/// One evaluated design (`designs.jsonl`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DesignRecord {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    pub status: DesignStatus,
    /// Why the design is infeasible or failed.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    /// The inner incumbent's task score.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// What BO minimised when it is not `score` (joint mode: score + λ·progress).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_mass: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total_effort: Option<f64>,
    /// Σ‖u‖²·dt of the inner incumbent's episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub energy: Option<f64>,
    /// Best inner score after each inner trial (None until one succeeds).
    #[serde(default)]
    pub inner_curve: Vec<Option<f64>>,
    /// The designs whose incumbents warm-started this one.
    #[serde(default)]
    pub warm_started_from: Vec<u64>,
    /// Its inner tuning started from the control portfolio (`control_start`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub portfolio_start: bool,
    /// With `cold_baseline`: the cold-start inner run's curve.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cold_curve: Vec<Option<f64>>,
    /// Closed-loop simulation steps of the inner episodes (planning steps not counted).
    pub episode_steps: usize,
    pub wall_s: f64,
    /// The design's directory, relative to the run.
    pub dir: String,
    /// Joint mode: the trial's controller (the rest of its configuration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<Configuration>,
}

impl LoggedTrial for DesignRecord {
    fn id(&self) -> u64 {
        self.id
    }
    fn status(&self) -> Status {
        match self.status {
            DesignStatus::Success => Status::Success,
            DesignStatus::Infeasible => Status::Invalid,
            DesignStatus::Failed => Status::Crashed,
        }
    }
    fn score(&self) -> Option<f64> {
        self.objective.or(self.score)
    }
    fn wall_s(&self) -> f64 {
        self.wall_s
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct CodesignManifest {
    format: String,
    mpcfolio_version: String,
    spec: CodesignSpec,
}

impl Manifest for CodesignManifest {
    const FORMAT: &'static str = CODESIGN_FORMAT;
    fn format(&self) -> &str {
        &self.format
    }
    fn iterations(&self) -> usize {
        self.spec.trials()
    }
    fn check_resume(&self, asked: &Self, same: &Same) -> Result<()> {
        let mut old = self.spec.clone();
        let mut new = asked.spec.clone();
        old.designs = 0;
        new.designs = 0;
        same.json("base", &old.base, &new.base)?;
        same.json("spec", &old, &new)
    }
}

/// A finalist's re-tuning (`finalists.jsonl`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FinalistRecord {
    pub id: u64,
    /// The outer run's (inner) score.
    pub score: Option<f64>,
    /// The re-tuned score, at `final_factor` × the inner budget with seed + 1.
    pub final_score: Option<f64>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    pub wall_s: f64,
}

/// What a finished co-design run found.
pub struct CodesignSummary {
    pub designs: Vec<DesignRecord>,
    pub finalists: Vec<FinalistRecord>,
    /// The finalist with the best re-tuned score.
    pub best: FinalistRecord,
    /// Its robot file, copied to the run directory.
    pub best_file: PathBuf,
    /// Ids of the Pareto-optimal designs.
    pub pareto: Vec<u64>,
    pub resumed: usize,
}

/// What the host sees.
pub enum CodesignEvent<'a> {
    Stage(String),
    Design {
        finished: usize,
        total: usize,
        last: &'a DesignRecord,
        incumbent: Option<&'a DesignRecord>,
    },
}

/// Runs (or resumes) a nested co-design; `generate` makes a design's data in data-driven mode.
pub fn run_codesign(
    dir: &Path,
    resume: bool,
    spec: &CodesignSpec,
    registry: &Registry,
    executor: &mut dyn Executor,
    generate: &GenerateData,
    progress: &mut dyn FnMut(CodesignEvent),
) -> Result<CodesignSummary> {
    for (field, v) in [
        ("designs", spec.designs),
        ("inner_iterations", spec.inner_iterations),
        ("final_factor", spec.final_factor),
    ] {
        if v == 0 {
            return Err(Error::invalid(CONTEXT, field, "must be at least 1, got 0"));
        }
    }
    check_inner(spec)?;
    let context = if spec.design_source.is_empty() {
        format!("design file of {}", spec.robot)
    } else {
        spec.design_source.clone()
    };
    spec.design.check(&context)?;
    let mut designer = registry.designer(&spec.robot)?;
    let mut base_text = None;
    if let Some(base) = &spec.base {
        let (now, text) = BaseFile::read(&base.path)?;
        if now.sha256 != base.sha256 {
            return Err(Error::invalid(
                base.path.display().to_string(),
                "sha256",
                format!(
                    "the file changed since the run recorded it ({} → {})",
                    base.sha256, now.sha256
                ),
            ));
        }
        designer = designer.rebase(&base.path.display().to_string(), &text)?;
        base_text = Some(text);
    }
    designer.check(&context, &spec.design.params)?;
    let space = spec.design.space()?;
    // The default design must be feasible: a constraint it breaks is a mistake in the file.
    let default_config = space.default_configuration();
    let defaults = spec.design.values(&default_config)?;
    let scratch = tempfile::tempdir().map_err(|e| Error::io("a temporary directory", e))?;
    let realised = designer
        .realise(&spec.design.params, &defaults, scratch.path())
        .map_err(|e| Error::invalid(&context, "param", format!("the default design: {e}")))?;
    if let Some(why) = spec.design.broken_constraint(&realised) {
        let field = why.split(':').next().unwrap_or("constraints").to_string();
        return Err(Error::invalid(
            &context,
            field,
            format!("the default design already breaks it ({why})"),
        ));
    }

    let manifest = CodesignManifest {
        format: CODESIGN_FORMAT.into(),
        mpcfolio_version: env!("CARGO_PKG_VERSION").into(),
        spec: spec.clone(),
    };
    let (mut run, _) =
        RunDir::<DesignRecord>::open_with_log(dir, resume, &manifest, "designs.jsonl")?;
    let root = run.path.clone();
    std::fs::create_dir_all(root.join("designs")).map_err(|e| Error::io(&root, e))?;
    if let Some(text) = &base_text {
        let copy = root.join(format!("base.{}", designer.file_extension()));
        write_atomic_bytes(&copy, text.as_bytes())?;
    }

    let finished = match spec.mode {
        CodesignMode::Nested => run_nested(
            &mut run,
            spec,
            designer.as_ref(),
            &space,
            registry,
            executor,
            generate,
            progress,
        )?,
        CodesignMode::Joint => super::joint::run_joint(
            &mut run,
            spec,
            designer.as_ref(),
            &space,
            registry,
            executor,
            spec.trials(),
            &mut |p| {
                progress(CodesignEvent::Design {
                    finished: p.finished,
                    total: p.total,
                    last: p.last,
                    incumbent: p.incumbent,
                })
            },
        )?,
    };
    let designs = finished.records;

    // Finalists: the best designs and the default one, re-tuned at the larger budget.
    let mut ranked: Vec<&DesignRecord> = designs.iter().filter(|d| d.score.is_some()).collect();
    ranked.sort_by(|a, b| {
        a.score
            .unwrap()
            .total_cmp(&b.score.unwrap())
            .then(a.id.cmp(&b.id))
    });
    // One finalist per body (joint trials can share one), the best trial of each; the
    // default body's best trial is re-tuned too, for comparison.
    let mut finalist_ids: Vec<u64> = Vec::new();
    let mut bodies: Vec<&Configuration> = Vec::new();
    for d in &ranked {
        if finalist_ids.len() == spec.finalists {
            break;
        }
        if !bodies.contains(&&d.config) {
            bodies.push(&d.config);
            finalist_ids.push(d.id);
        }
    }
    if let Some(default) = ranked.iter().find(|d| d.config == default_config) {
        if !bodies.contains(&&default.config) {
            finalist_ids.push(default.id);
        }
    }
    let (mut log, old) = JsonLog::open::<FinalistRecord>(&root.join("finalists.jsonl"))?;
    let mut finalists: Vec<FinalistRecord> = old;
    for id in finalist_ids {
        if finalists.iter().any(|f| f.id == id) {
            continue;
        }
        let d = designs
            .iter()
            .find(|d| d.id == id)
            .expect("a finalist is a design");
        progress(CodesignEvent::Stage(format!(
            "finalist: design {id} (score {:.4}), re-tuned with {} trials",
            d.score.unwrap_or(f64::NAN),
            spec.final_factor * spec.inner_iterations
        )));
        let started = Instant::now();
        let ddir = root.join(&d.dir);
        let tuned = inner_tuning(
            &ddir,
            "final",
            spec,
            &design_benchmark_name(designer.robot(), &ddir.join(robot_file(designer.as_ref()))),
            spec.final_factor * spec.inner_iterations,
            spec.seed + 1,
            // Joint: from the trial's own controller, which found this design.
            d.controller.iter().map(Configuration::to_json).collect(),
            registry,
            executor,
            generate,
            progress,
        );
        let (final_score, reason) = match tuned.and_then(|s| design_score(spec, &s)) {
            Ok(s) => (Some(s), String::new()),
            Err(e @ Error::Interrupted { .. }) => return Err(e),
            Err(e) => (None, e.to_string()),
        };
        let f = FinalistRecord {
            id,
            score: d.score,
            final_score,
            reason,
            wall_s: started.elapsed().as_secs_f64(),
        };
        log.append(&f)?;
        finalists.push(f);
    }
    let best = finalists
        .iter()
        .filter(|f| f.final_score.is_some())
        .min_by(|a, b| {
            a.final_score
                .unwrap()
                .total_cmp(&b.final_score.unwrap())
                .then(a.id.cmp(&b.id))
        })
        .cloned()
        .ok_or_else(|| {
            Error::nothing_succeeded(
                root.display().to_string(),
                "finalists",
                "no finalist's re-tuning found a working controller",
            )
        })?;
    let best_design = designs.iter().find(|d| d.id == best.id).expect("a design");
    let source = root
        .join(&best_design.dir)
        .join(robot_file(designer.as_ref()));
    let best_file = root.join(format!("best.{}", designer.file_extension()));
    let bytes = std::fs::read(&source).map_err(|e| Error::io(&source, e))?;
    write_atomic_bytes(&best_file, &bytes)?;
    write_json(
        &root.join("best.json"),
        &serde_json::json!({
            "design": best.id,
            "config": best_design.config,
            "score": best.score,
            "final_score": best.final_score,
            "file": best_file.file_name().map(|f| f.to_string_lossy().to_string()),
        }),
    )?;
    let pareto = write_pareto(&root, spec, &designs)?;
    write_atomic_bytes(
        &root.join("report.md"),
        report(spec, &designs, &finalists, &best, &pareto).as_bytes(),
    )?;
    Ok(CodesignSummary {
        designs,
        finalists,
        best,
        best_file,
        pareto,
        resumed: finished.resumed,
    })
}

/// The nested search: an outer BO over designs (the default design first), each design
/// evaluated here with its own inner control tuning.
#[allow(clippy::too_many_arguments)]
fn run_nested(
    run: &mut RunDir<DesignRecord>,
    spec: &CodesignSpec,
    designer: &dyn Designer,
    space: &crate::space::ConfigSpace,
    registry: &Registry,
    executor: &mut dyn Executor,
    generate: &GenerateData,
    progress: &mut dyn FnMut(CodesignEvent),
) -> Result<crate::tune::bo_run::Finished<DesignRecord>> {
    let root = &run.path.clone();
    let default_config = space.default_configuration();
    let n_init = (10 * space.len())
        .min(spec.designs / 4)
        .max(2)
        .min(spec.designs);
    let initial = InitialDesign::portfolio(
        vec![default_config],
        n_init,
        InitialDesign::Sobol { n: n_init },
        space,
        spec.seed,
    )?;
    let mut opt = BoOptimizer::new(space.clone(), Settings::new(spec.seed, initial))?;
    let designs_log = root.join("designs.jsonl");
    let mut done: Vec<DesignRecord> = read_records(&designs_log)?;
    let mut eval = |trial: &Trial| -> Result<DesignRecord> {
        let record = evaluate_design(
            root, spec, designer, registry, trial, &done, executor, generate, progress,
        )?;
        done.push(record.clone());
        progress(CodesignEvent::Design {
            finished: done.len(),
            total: spec.designs,
            last: &record,
            incumbent: crate::tune::bo_run::best(done.iter()),
        });
        Ok(record)
    };
    run_bo_serial(run, &mut opt, spec.designs, &mut eval, &mut |_| {})
}

fn robot_file(designer: &dyn Designer) -> String {
    format!("robot.{}", designer.file_extension())
}

/// The design's values scaled to [0, 1] per parameter (log parameters in log space), for
/// nearest-design distances.
fn unit_point(spec: &CodesignSpec, config: &Configuration) -> Vec<f64> {
    spec.design
        .params
        .iter()
        .map(|p| {
            let v = config
                .get(&p.name)
                .and_then(|v| v.as_f64())
                .unwrap_or(p.default_value());
            match p.scale {
                super::ParamScale::Log => (v.ln() - p.lower.ln()) / (p.upper.ln() - p.lower.ln()),
                super::ParamScale::Linear => (v - p.lower) / (p.upper - p.lower),
            }
        })
        .collect()
}

/// The incumbent controller configurations of the `k` evaluated designs nearest to `config`.
/// A design whose incumbent scored the task's worst (`worst`: never in the goal set) gives
/// none: its controller achieved nothing, and starting from it would only spend the new
/// design's budget on a known failure instead of its initial design.
fn neighbours_warm_start(
    root: &Path,
    spec: &CodesignSpec,
    config: &Configuration,
    done: &[DesignRecord],
    worst: Option<f64>,
) -> (Vec<serde_json::Value>, Vec<u64>) {
    let here = unit_point(spec, config);
    let mut near: Vec<(f64, &DesignRecord)> = done
        .iter()
        .filter(|d| d.status == DesignStatus::Success)
        .filter(|d| d.score.is_some_and(|s| worst.is_none_or(|w| s < w)))
        .map(|d| {
            let there = unit_point(spec, &d.config);
            let dist: f64 = here.iter().zip(&there).map(|(a, b)| (a - b).powi(2)).sum();
            (dist, d)
        })
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
    let mut members = Vec::new();
    let mut from = Vec::new();
    for (_, d) in near.into_iter().take(spec.neighbours) {
        let path = root.join(&d.dir).join("inner").join("incumbent.json");
        if let Ok(incumbent) = read_json::<serde_json::Value>(&path) {
            if let Some(c) = incumbent.get("config") {
                if !members.contains(c) {
                    members.push(c.clone());
                    from.push(d.id);
                }
            }
        }
    }
    (members, from)
}

/// A data-driven spec's settings are usable (checked before anything is created).
fn check_inner(spec: &CodesignSpec) -> Result<()> {
    if spec.mode == CodesignMode::Joint && spec.inner == Inner::DataDriven {
        return Err(Error::invalid(
            CONTEXT,
            "mode",
            "joint with a data-driven inner loop is not available yet: a joint trial is one \
             episode, and a learned model per design needs the data and tuning of a nested \
             inner run",
        ));
    }
    match (spec.inner, &spec.data_driven) {
        (Inner::TrueDynamics, _) => Ok(()),
        (Inner::DataDriven, None) => Err(Error::invalid(
            CONTEXT,
            "inner",
            "data-driven needs its data and model settings (data_driven)",
        )),
        (Inner::DataDriven, Some(d)) => {
            if spec.plan_substeps.is_some() {
                return Err(Error::invalid(
                    CONTEXT,
                    "plan_substeps",
                    "plans with a learned model in data-driven mode: it applies to \
                     true-dynamics only",
                ));
            }
            for (field, v, least) in [
                ("trajectories", d.trajectories, 2),
                ("steps", d.steps, 2),
                ("surrogate_iterations", d.surrogate_iterations, 1),
            ] {
                if v < least {
                    return Err(Error::invalid(
                        CONTEXT,
                        field,
                        format!("must be at least {least}, got {v}"),
                    ));
                }
            }
            Ok(())
        }
    }
}

/// The design's data (data-driven mode): read back when a run resumes, else generated and
/// written first, so that a resumed design tunes on the same data.
fn design_data(
    ddir: &Path,
    benchmark: &str,
    d: &DataDrivenInner,
    registry: &Registry,
    generate: &GenerateData,
) -> Result<(Dataset, PathBuf)> {
    let path = ddir.join("data.npz");
    if path.exists() {
        return Ok((read_npz(&path)?, path));
    }
    let bench = registry.benchmark(benchmark)?;
    let data = generate(bench.as_ref(), d.trajectories, d.steps, d.data_seed)?;
    write_npz(&data, &path)?;
    Ok((data, path))
}

/// One inner tuning of the design in `ddir`, in its subdirectory `name` (`inner`, `cold`,
/// `final`).
#[allow(clippy::too_many_arguments)]
fn inner_tuning(
    ddir: &Path,
    name: &str,
    spec: &CodesignSpec,
    benchmark: &str,
    iterations: usize,
    seed: u64,
    warm_start: Vec<serde_json::Value>,
    registry: &Registry,
    executor: &mut dyn Executor,
    generate: &GenerateData,
    progress: &mut dyn FnMut(CodesignEvent),
) -> Result<ControlSummary> {
    let dir = ddir.join(name);
    let resume = dir.join("run.json").exists();
    let mut stage = |e: Event| {
        if let Event::Stage(s) = e {
            progress(CodesignEvent::Stage(format!("  {s}")));
        }
    };
    match spec.learned() {
        Some(d) => {
            let (data, data_path) = design_data(ddir, benchmark, d, registry, generate)?;
            let inner = ControlTuningSpec {
                benchmark: benchmark.to_string(),
                mode: Mode::EndToEnd,
                iterations,
                classes: d.classes.clone(),
                optimizers: spec.optimizers.clone(),
                surrogate_classes: d.surrogate_classes.clone(),
                surrogate_iterations: d.surrogate_iterations,
                model_iterations: d.surrogate_iterations,
                bootstraps: d.bootstraps,
                surrogate_quantile: d.surrogate_quantile,
                init: Init::Sobol,
                seed,
                transformers: Default::default(),
                warm_start,
                warm_start_source: String::new(),
                model_portfolio: d.model_portfolio.clone(),
                surrogate_horizon: 1,
                progress_weight: spec.progress_weight,
            };
            tune_control(
                &dir, resume, &inner, registry, &data, &data_path, executor, &mut stage,
            )
        }
        None => {
            let inner = SimulatorTuningSpec {
                benchmark: benchmark.to_string(),
                iterations,
                optimizers: spec.optimizers.clone(),
                init: Init::Sobol,
                seed,
                transformers: Default::default(),
                warm_start,
                progress_weight: spec.progress_weight,
                plan_substeps: spec.plan_substeps,
            };
            tune_control_on_simulator(&dir, resume, &inner, registry, executor, &mut stage)
        }
    }
}

/// A design's score from its inner tuning: the incumbent's task score when it planned with
/// the true dynamics; with a learned model, the true-dynamics score of the controller the
/// surrogates crowned (what the design achieves).
fn design_score(spec: &CodesignSpec, summary: &ControlSummary) -> Result<f64> {
    match spec.inner {
        Inner::TrueDynamics => Ok(summary.incumbent.score),
        Inner::DataDriven => summary.incumbent.true_score.ok_or_else(|| {
            Error::nothing_succeeded(
                summary.controller_path.display().to_string(),
                "true_score",
                format!(
                    "the incumbent (trial {}) has no true-dynamics score",
                    summary.incumbent.trial
                ),
            )
        }),
    }
}

/// The design's score after each inner trial (see [`design_score`]).
fn curve(spec: &CodesignSpec, trials: &[ControlTrialRecord]) -> Vec<Option<f64>> {
    match spec.inner {
        Inner::TrueDynamics => crate::tune::bo_run::best_so_far(trials.iter().map(|t| t.score)),
        Inner::DataDriven => (1..=trials.len())
            .map(|k| crate::tune::bo_run::best(trials[..k].iter()).and_then(|t| t.true_score))
            .collect(),
    }
}

#[allow(clippy::too_many_arguments)]
fn evaluate_design(
    root: &Path,
    spec: &CodesignSpec,
    designer: &dyn Designer,
    registry: &Registry,
    trial: &Trial,
    done: &[DesignRecord],
    executor: &mut dyn Executor,
    generate: &GenerateData,
    progress: &mut dyn FnMut(CodesignEvent),
) -> Result<DesignRecord> {
    let started = Instant::now();
    let rel = format!("designs/{:03}", trial.id);
    let ddir = root.join(&rel);
    let mut record = DesignRecord {
        id: trial.id,
        config: trial.config.clone(),
        origin: trial.origin,
        status: DesignStatus::Infeasible,
        reason: String::new(),
        score: None,
        objective: None,
        total_mass: None,
        total_effort: None,
        energy: None,
        inner_curve: Vec::new(),
        warm_started_from: Vec::new(),
        portfolio_start: false,
        cold_curve: Vec::new(),
        episode_steps: 0,
        wall_s: 0.0,
        dir: rel,
        controller: None,
    };
    let values = spec.design.values(&trial.config)?;
    let realised: Realised = match designer.realise(&spec.design.params, &values, &ddir) {
        Ok(r) => r,
        Err(e) => {
            record.reason = e.to_string();
            record.wall_s = started.elapsed().as_secs_f64();
            return Ok(record);
        }
    };
    record.total_mass = Some(realised.total_mass);
    record.total_effort = Some(realised.total_effort);
    if let Some(why) = spec.design.broken_constraint(&realised) {
        record.reason = why;
        record.wall_s = started.elapsed().as_secs_f64();
        return Ok(record);
    }
    progress(CodesignEvent::Stage(format!(
        "design {}: {}",
        trial.id,
        describe(spec, &trial.config)
    )));
    let benchmark = design_benchmark_name(designer.robot(), &realised.file);
    let (warm, from) = if spec.warm_start {
        let bench = registry.benchmark(&benchmark)?;
        let worst = bench.task().worst_score(bench.simulator()?.system().dt);
        match neighbours_warm_start(root, spec, &trial.config, done, worst) {
            (warm, _) if warm.is_empty() && !spec.control_start.is_empty() => {
                record.portfolio_start = true;
                (spec.control_start.clone(), Vec::new())
            }
            near => near,
        }
    } else {
        (Vec::new(), Vec::new())
    };
    record.warm_started_from = from;
    let tuned = inner_tuning(
        &ddir,
        "inner",
        spec,
        &benchmark,
        spec.inner_iterations,
        spec.seed,
        warm,
        registry,
        executor,
        generate,
        progress,
    )
    .and_then(|summary| design_score(spec, &summary).map(|score| (summary, score)));
    match tuned {
        Ok((summary, score)) => {
            record.status = DesignStatus::Success;
            record.score = Some(score);
            record.inner_curve = curve(spec, &summary.trials);
            record.episode_steps = summary
                .trials
                .iter()
                .filter_map(|t| t.true_dynamics.as_ref().map(|e| e.steps))
                .sum();
            record.energy = summary
                .trials
                .iter()
                .find(|t| t.id == summary.incumbent.trial)
                .and_then(|t| t.true_dynamics.as_ref()?.energy);
        }
        Err(e @ Error::Interrupted { .. }) => return Err(e),
        Err(e) => {
            record.status = DesignStatus::Failed;
            record.reason = e.to_string();
        }
    }
    if spec.cold_baseline && record.status == DesignStatus::Success {
        let cold = inner_tuning(
            &ddir,
            "cold",
            spec,
            &benchmark,
            spec.inner_iterations,
            spec.seed,
            Vec::new(),
            registry,
            executor,
            generate,
            progress,
        );
        match cold {
            Ok(s) => record.cold_curve = curve(spec, &s.trials),
            Err(e @ Error::Interrupted { .. }) => return Err(e),
            Err(_) => record.cold_curve = vec![None; spec.inner_iterations],
        }
    }
    record.wall_s = started.elapsed().as_secs_f64();
    Ok(record)
}

fn describe(spec: &CodesignSpec, config: &Configuration) -> String {
    spec.design
        .params
        .iter()
        .map(|p| {
            let v = config
                .get(&p.name)
                .and_then(|v| v.as_f64())
                .unwrap_or(f64::NAN);
            format!("{} {}", p.name, crate::number::short(v))
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The objectives of a scored design: the score, then the secondary ones in file order.
fn objectives(spec: &CodesignSpec, d: &DesignRecord) -> Option<Vec<f64>> {
    let mut point = vec![d.score?];
    for s in &spec.design.objectives.secondary {
        point.push(match s {
            Secondary::Mass => d.total_mass?,
            Secondary::Energy => d.energy?,
        });
    }
    Some(point)
}

fn write_pareto(root: &Path, spec: &CodesignSpec, designs: &[DesignRecord]) -> Result<Vec<u64>> {
    let scored: Vec<(&DesignRecord, Vec<f64>)> = designs
        .iter()
        .filter_map(|d| objectives(spec, d).map(|p| (d, p)))
        .collect();
    let points: Vec<Vec<f64>> = scored.iter().map(|(_, p)| p.clone()).collect();
    let front: Vec<&(&DesignRecord, Vec<f64>)> = pareto_front(&points)
        .into_iter()
        .map(|i| &scored[i])
        .collect();
    let mut names = vec!["score".to_string()];
    names.extend(
        spec.design
            .objectives
            .secondary
            .iter()
            .map(|s| s.to_string()),
    );
    let json: Vec<serde_json::Value> = front
        .iter()
        .map(|(d, p)| {
            let mut o = serde_json::Map::new();
            o.insert("design".into(), d.id.into());
            for (n, v) in names.iter().zip(p) {
                o.insert(n.clone(), serde_json::json!(v));
            }
            o.insert(
                "config".into(),
                serde_json::to_value(&d.config).expect("serialises"),
            );
            serde_json::Value::Object(o)
        })
        .collect();
    write_json(&root.join("pareto.json"), &json)?;
    let params: Vec<&str> = spec.design.params.iter().map(|p| p.name.as_str()).collect();
    let mut csv = format!("design,{},{}\n", names.join(","), params.join(","));
    for (d, p) in &front {
        let values: Vec<String> = spec
            .design
            .params
            .iter()
            .map(|q| {
                d.config
                    .get(&q.name)
                    .and_then(|v| v.as_f64())
                    .map_or(String::new(), |v| v.to_string())
            })
            .collect();
        let objectives: Vec<String> = p.iter().map(|v| v.to_string()).collect();
        csv.push_str(&format!(
            "{},{},{}\n",
            d.id,
            objectives.join(","),
            values.join(",")
        ));
    }
    write_atomic_bytes(&root.join("pareto.csv"), csv.as_bytes())?;
    Ok(front.iter().map(|(d, _)| d.id).collect())
}

fn report(
    spec: &CodesignSpec,
    designs: &[DesignRecord],
    finalists: &[FinalistRecord],
    best: &FinalistRecord,
    pareto: &[u64],
) -> String {
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
    let wall: f64 = designs.iter().map(|d| d.wall_s).sum();
    let search = match spec.mode {
        CodesignMode::Nested => format!(
            "{} designs × {} inner trials",
            designs.len(),
            spec.inner_iterations
        ),
        CodesignMode::Joint => format!(
            "joint: {} trials of a design and a controller together, one episode each \
             ({} designs × {} inner trials)",
            designs.len(),
            spec.designs,
            spec.inner_iterations
        ),
    };
    let mut out = format!(
        "# Co-design report\n\n- robot: {}, {search} ({}), seed {}{}\n- {} per hour \
         (design time only): {:.1}\n\n",
        spec.robot,
        match spec.learned() {
            Some(d) => format!(
                "data-driven: {} × {} steps of random-input data per design, surrogates tuned \
                 for {} trials; a design's score is its incumbent's on the true dynamics",
                d.trajectories, d.steps, d.surrogate_iterations
            ),
            None => "true dynamics".to_string(),
        },
        spec.seed,
        match (spec.mode, spec.warm_start) {
            (CodesignMode::Joint, _) => "",
            (_, true) => ", warm start across designs: on",
            (_, false) => ", warm start across designs: off",
        },
        match spec.mode {
            CodesignMode::Nested => "designs",
            CodesignMode::Joint => "trials",
        },
        designs.len() as f64 / (wall / 3600.0).max(1e-9)
    );
    out.push_str(
        "## Finalists (re-tuned)\n\n| design | score | re-tuned score |\n|---|---:|---:|\n",
    );
    for f in finalists {
        out.push_str(&format!(
            "| {}{} | {} | {} |\n",
            f.id,
            if f.id == best.id { " (best)" } else { "" },
            fmt(f.score),
            fmt(f.final_score)
        ));
    }
    out.push_str("\n## Designs\n\n| design | status | score | mass | energy | parameters | wall s |\n|---|---|---:|---:|---:|---|---:|\n");
    for d in designs {
        out.push_str(&format!(
            "| {}{} | {} | {} | {} | {} | {} | {:.1} |\n",
            d.id,
            if pareto.contains(&d.id) { " ★" } else { "" },
            match d.status {
                DesignStatus::Success => "ok".to_string(),
                DesignStatus::Infeasible => format!("infeasible: {}", d.reason),
                DesignStatus::Failed => format!("failed: {}", d.reason),
            },
            fmt(d.score),
            fmt(d.total_mass),
            fmt(d.energy),
            describe(spec, &d.config),
            d.wall_s
        ));
    }
    out.push_str("\n★: on the Pareto front (score");
    for s in &spec.design.objectives.secondary {
        out.push_str(&format!(", {s}"));
    }
    out.push_str(").\n");
    out
}
