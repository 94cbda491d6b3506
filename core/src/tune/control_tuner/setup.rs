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

pub(super) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::invalid(path.display().to_string(), "contents", e.to_string()))
}

pub(super) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic_bytes(path, &serde_json::to_vec_pretty(value).expect("serialises"))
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
    if spec.mode == Mode::TwoStage {
        positive("model_iterations", spec.model_iterations)?;
    }
    Ok(())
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

pub(super) fn compare_manifests(
    context: &str,
    old: &ControlRunManifest,
    new: &ControlRunManifest,
) -> Result<()> {
    let same = |field: &str, a: String, b: String| -> Result<()> {
        if a == b {
            Ok(())
        } else {
            Err(Error::invalid(
                context,
                field,
                format!(
                    "the run was started with {a}, this command asks for {b}; resume with the \
                     same arguments"
                ),
            ))
        }
    };
    same("data.hash", old.data.hash.clone(), new.data.hash.clone())?;
    same(
        "benchmark",
        old.spec.benchmark.clone(),
        new.spec.benchmark.clone(),
    )?;
    same("mode", old.spec.mode.to_string(), new.spec.mode.to_string())?;
    same("classes", json(&old.classes), json(&new.classes))?;
    same(
        "surrogate_classes",
        json(&old.surrogate_classes),
        json(&new.surrogate_classes),
    )?;
    same("optimizers", json(&old.optimizers), json(&new.optimizers))?;
    same(
        "surrogate_iterations",
        old.spec.surrogate_iterations.to_string(),
        new.spec.surrogate_iterations.to_string(),
    )?;
    if new.spec.mode == Mode::TwoStage {
        same(
            "model_iterations",
            old.spec.model_iterations.to_string(),
            new.spec.model_iterations.to_string(),
        )?;
    }
    same(
        "bootstraps",
        old.spec.bootstraps.to_string(),
        new.spec.bootstraps.to_string(),
    )?;
    same("init", json(&old.spec.init), json(&new.spec.init))?;
    same("seed", old.spec.seed.to_string(), new.spec.seed.to_string())?;
    same("split", json(&old.split), json(&new.split))?;
    Ok(())
}

/// JSON text of anything serialisable, for comparisons in messages.
pub(super) fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).expect("serialises")
}

/// Creates or reopens the run directory: checks a resumed run's arguments, takes the lock,
/// writes `run.json` (a larger `iterations` is recorded).
pub(super) fn open_run(dir: &Path, resume: bool, manifest: &ControlRunManifest) -> Result<DirLock> {
    let run_path = dir.join("run.json");
    let context = run_path.display().to_string();
    if run_path.exists() {
        if !resume {
            return Err(Error::invalid(
                &context,
                "resume",
                "this directory holds a run already: resume it to continue, or choose another \
                 run directory",
            ));
        }
        let old: ControlRunManifest = read_json(&run_path)?;
        if old.format != RUN_FORMAT {
            return Err(Error::invalid(
                &context,
                "format",
                format!(
                    "`{}` is not a control-tuning run ({RUN_FORMAT})",
                    old.format
                ),
            ));
        }
        compare_manifests(&context, &old, manifest)?;
        let lock = DirLock::acquire(dir)?;
        if old.spec.iterations != manifest.spec.iterations {
            write_json(&run_path, manifest)?;
        }
        Ok(lock)
    } else {
        if resume
            && dir.exists()
            && std::fs::read_dir(dir)
                .map(|mut d| d.next().is_some())
                .unwrap_or(false)
        {
            return Err(Error::invalid(
                &context,
                "run",
                "missing: nothing to resume here",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let lock = DirLock::acquire(dir)?;
        write_json(&run_path, manifest)?;
        Ok(lock)
    }
}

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
