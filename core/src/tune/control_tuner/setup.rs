//! Setting a run up: resolving optimizers, checking the spec, splitting the data, and opening
//! (or resuming) the run directory.

use super::*;

/// Optimizers that `--optimizers auto` leaves out: baselines, not controllers worth tuning.
pub const BASELINE_OPTIMIZERS: [&str; 1] = ["Zero"];

/// Resolves `--optimizers`: `auto` (every registered optimizer but the baselines), `all`
/// (every registered optimizer) or a list of names (case-insensitive).
pub fn select_optimizers(
    registry: &Registry,
    names: &[String],
) -> Result<Vec<Arc<dyn OptimizerClass>>> {
    let all = registry.optimizers().map(|(o, _)| o.clone());
    let chosen: Vec<Arc<dyn OptimizerClass>> = match names {
        [one] if one == "all" => all.collect(),
        [one] if one == "auto" => all
            .filter(|o| {
                !BASELINE_OPTIMIZERS
                    .iter()
                    .any(|b| o.name().eq_ignore_ascii_case(b))
            })
            .collect(),
        _ => names
            .iter()
            .map(|n| registry.optimizer(n))
            .collect::<Result<Vec<_>>>()?,
    };
    if chosen.is_empty() {
        return Err(Error::invalid(
            CONTEXT,
            "optimizers",
            "no optimizer is registered",
        ));
    }
    Ok(chosen)
}

pub(super) fn info_of<'a>(items: impl Iterator<Item = (&'a str, &'a str)>) -> Vec<ClassInfo> {
    items
        .map(|(name, version)| ClassInfo {
            name: name.into(),
            version: version.into(),
        })
        .collect()
}

/// Runs jobs on the executor, keeping it full; results in completion order.
pub(super) fn run_all(executor: &mut dyn Executor, jobs: Vec<Job>) -> Result<Vec<JobResult>> {
    let mut queue: VecDeque<Job> = jobs.into();
    let mut results = Vec::new();
    while !queue.is_empty() || executor.running() > 0 {
        while executor.running() < executor.capacity() {
            let Some(job) = queue.pop_front() else { break };
            executor.submit(job)?;
        }
        results.push(executor.wait()?);
    }
    Ok(results)
}

pub(super) fn check_spec(spec: &ControlTuningSpec) -> Result<()> {
    let positive = |field: &str, v: usize| {
        if v == 0 {
            Err(Error::invalid(CONTEXT, field, "must be at least 1, got 0"))
        } else {
            Ok(())
        }
    };
    positive("iterations", spec.iterations)?;
    positive("surrogate_iterations", spec.surrogate_iterations)?;
    positive("surrogate_horizon", spec.surrogate_horizon)?;
    if !(0.0..=1.0).contains(&spec.surrogate_quantile) {
        return Err(Error::invalid(
            CONTEXT,
            "surrogate_quantile",
            format!("must be in [0, 1], got {}", spec.surrogate_quantile),
        ));
    }
    if spec.mode == Mode::TwoStage {
        positive("model_iterations", spec.model_iterations)?;
    }
    if !(spec.progress_weight >= 0.0 && spec.progress_weight.is_finite()) {
        return Err(Error::invalid(
            CONTEXT,
            "progress_weight",
            format!("{}: λ must be a finite number ≥ 0", spec.progress_weight),
        ));
    }
    Ok(())
}

/// The progress term of a run's jobs: None when λ is 0; an error when λ > 0 and the task has
/// no goal set to measure progress against (a reward-scored task, whose reward is dense
/// already).
pub fn progress_cost(
    spec: &ControlTuningSpec,
    task: &Task,
    data: &Dataset,
) -> Result<Option<ProgressCost>> {
    progress_term(
        spec.progress_weight,
        &spec.benchmark,
        task,
        &data.system().state_names,
        || state_ranges(data),
    )
}

/// As [`progress_cost`] for a weight `weight` on `benchmark`'s task, each state scaled by
/// `scale()`.
pub(super) fn progress_term(
    weight: f64,
    benchmark: &str,
    task: &Task,
    state_names: &[String],
    scale: impl FnOnce() -> Vec<f64>,
) -> Result<Option<ProgressCost>> {
    if weight == 0.0 {
        return Ok(None);
    }
    if !task.has_goal() {
        return Err(Error::invalid(
            CONTEXT,
            "progress_weight",
            format!(
                "{weight}: the task of {benchmark} is scored by its reward ({}) and has no goal \
                 set for a progress cost; use 0",
                task.score.describe(state_names)
            ),
        ));
    }
    Ok(Some(ProgressCost {
        weight,
        scale: scale(),
    }))
}

/// Each state's range (max − min) over the data; 1 where it does not vary, so that a
/// constant state never divides by 0.
pub fn state_ranges(data: &Dataset) -> Vec<f64> {
    data.ranges().0.iter().map(|&r| positive_range(r)).collect()
}

/// hi − lo, or 1 where that is not a positive number.
pub fn positive_range((lo, hi): (f64, f64)) -> f64 {
    let range = hi - lo;
    if range.is_finite() && range > 0.0 {
        range
    } else {
        1.0
    }
}

/// The run's split of `data`: seeded 50/50 by trajectory, with the checks of the stages.
pub fn split_data(data: &Dataset, mode: Mode, seed: u64) -> Result<(Vec<usize>, Vec<usize>)> {
    let count = data.trajectories().len();
    let need = |half: &str, have: usize, what: &str| {
        Err(Error::invalid(
            CONTEXT,
            "data",
            format!(
                "the {half} half has {have} trajector{} of the data's {count}; {what} needs at \
                 least {SURROGATE_FOLDS}: give at least {} trajectories",
                if have == 1 { "y" } else { "ies" },
                2 * SURROGATE_FOLDS
            ),
        ))
    };
    if count < 2 {
        return need("surrogate", 0, "3-fold cross-validation of the surrogate");
    }
    let fold = data::holdout(count, 0.5, seed)?;
    let (surrogate, sysid) = (fold.test, fold.train);
    if surrogate.len() < SURROGATE_FOLDS {
        return need(
            "surrogate",
            surrogate.len(),
            "cross-validation of the surrogate",
        );
    }
    if mode == Mode::TwoStage && sysid.len() < SURROGATE_FOLDS {
        return need(
            "SysID",
            sysid.len(),
            "cross-validation of the two-stage model",
        );
    }
    Ok((surrogate, sysid))
}

/// The members of a warm-start file: a JSON array of configurations, or a portfolio.
pub fn read_warm_start(path: &Path) -> Result<Vec<serde_json::Value>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    warm_start_members(&text, path)
}

/// As [`read_warm_start`], for the text of the file at `path`.
pub fn warm_start_members(text: &str, path: &Path) -> Result<Vec<serde_json::Value>> {
    let json: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| Error::invalid(path.display().to_string(), "warm start", e.to_string()))?;
    if let serde_json::Value::Array(members) = json {
        return Ok(members);
    }
    let p = crate::portfolio::Portfolio::from_json_str(text, &path.display().to_string())?;
    p.members
        .iter()
        .enumerate()
        .map(|(i, m)| {
            m.config.clone().ok_or_else(|| {
                Error::invalid(
                    path.display().to_string(),
                    format!("member {i} (`{}`)", m.name),
                    "has no configuration",
                )
            })
        })
        .collect()
}

/// Checks that the data were recorded on the benchmark's system.
pub fn check_system(
    data: &Dataset,
    data_path: &Path,
    benchmark: &str,
    system: &System,
) -> Result<()> {
    let d = data.system();
    if d != system {
        return Err(Error::invalid(
            data_path.display().to_string(),
            "system",
            format!(
                "the data have states {:?}, controls {:?}, dt {}; the benchmark {benchmark} has \
                 states {:?}, controls {:?}, dt {}",
                d.state_names,
                d.control_names,
                d.dt,
                system.state_names,
                system.control_names,
                system.dt
            ),
        ));
    }
    Ok(())
}

impl Manifest for ControlRunManifest {
    const FORMAT: &'static str = RUN_FORMAT;

    fn format(&self) -> &str {
        &self.format
    }

    fn iterations(&self) -> usize {
        self.spec.iterations
    }

    fn check_resume(&self, asked: &Self, same: &Same) -> Result<()> {
        let (old, new) = (self, asked);
        same.text("data.hash", old.data.hash.clone(), new.data.hash.clone())?;
        same.text(
            "benchmark",
            old.spec.benchmark.clone(),
            new.spec.benchmark.clone(),
        )?;
        same.text("mode", old.spec.mode.to_string(), new.spec.mode.to_string())?;
        same.json("classes", &old.classes, &new.classes)?;
        same.json(
            "surrogate_classes",
            &old.surrogate_classes,
            &new.surrogate_classes,
        )?;
        same.json("optimizers", &old.optimizers, &new.optimizers)?;
        same.json(
            "surrogate_iterations",
            &old.spec.surrogate_iterations,
            &new.spec.surrogate_iterations,
        )?;
        if new.spec.mode == Mode::TwoStage {
            same.json(
                "model_iterations",
                &old.spec.model_iterations,
                &new.spec.model_iterations,
            )?;
        }
        same.json("bootstraps", &old.spec.bootstraps, &new.spec.bootstraps)?;
        same.json(
            "surrogate_quantile",
            &old.spec.surrogate_quantile,
            &new.spec.surrogate_quantile,
        )?;
        same.json("init", &old.spec.init, &new.spec.init)?;
        same.json("seed", &old.spec.seed, &new.spec.seed)?;
        same.json("split", &old.split, &new.split)
    }
}

/// Creates or reopens the run directory: checks a resumed run's arguments, takes the lock,
/// writes `run.json` (a larger `iterations` is recorded).
/// Writes a half of the data unless already there; returns its reference.
pub(super) fn write_half(dir: &Path, name: &str, half: &Dataset) -> Result<DataRef> {
    let path = dir.join(name);
    let hash = half.content_hash();
    let current = path.exists()
        && read_npz(&path)
            .map(|d| d.content_hash() == hash)
            .unwrap_or(false);
    if !current {
        write_npz(half, &path)?;
    }
    Ok(DataRef { path, hash })
}
