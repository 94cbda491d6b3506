use super::*;

// ---- benchmarks ----

/// A task from JSON. JSON has no infinities (serde_json writes null), so an open side of a
/// task's box arrives as null and is read back as ±∞.
fn task_from_json(task: &serde_json::Value) -> std::result::Result<Task, String> {
    let initial = task.get("initial_state").and_then(|v| v.as_array());
    if let Some(i) = initial.and_then(|v| v.iter().position(|x| !x.is_number())) {
        return Err(format!(
            "field `task.initial_state`: entry {i} is not a finite number (NaN and ±∞ arrive \
             as null): {task:.200}"
        ));
    }
    let score = task.get("score");
    if score.and_then(|s| s.get("kind")).and_then(|k| k.as_str()) != Some("steps-outside-box") {
        return from_json("field `task`", task);
    }
    let side = |name: &str, open: f64| -> std::result::Result<Vec<f64>, String> {
        let values = score
            .and_then(|s| s.get(name))
            .and_then(|v| v.as_array())
            .ok_or_else(|| format!("field `task.score.{name}` is missing or not a list"))?;
        values
            .iter()
            .map(|v| match v {
                serde_json::Value::Null => Ok(open),
                v => v
                    .as_f64()
                    .ok_or_else(|| format!("field `task.score.{name}`: {v} is not a number")),
            })
            .collect()
    };
    let initial_state = task
        .get("initial_state")
        .ok_or_else(|| "field `task.initial_state` is missing".to_string())
        .and_then(|v| from_json("field `task.initial_state`", v))?;
    let steps = task
        .get("steps")
        .and_then(|v| v.as_u64())
        .ok_or_else(|| "field `task.steps` is missing or not a count".to_string())?;
    Ok(Task {
        initial_state,
        steps: steps as usize,
        score: TaskScore::StepsOutsideBox {
            lower: side("lower", f64::NEG_INFINITY)?,
            upper: side("upper", f64::INFINITY)?,
        },
    })
}

pub struct DynBenchmark {
    ffi: FfiBenchmarkBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    task: Task,
    variant_of: Option<(String, String)>,
    simulator: OnceLock<DynSimulator>,
}

impl DynBenchmark {
    pub fn new(ffi: FfiBenchmarkBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "benchmark";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        let what = format!("benchmark `{name}` info");
        let task: Task = info
            .get("task")
            .ok_or_else(|| "field `task` is missing".to_string())
            .and_then(task_from_json)
            .map_err(|e| origin.error(&what, e))?;
        check_finite(
            &origin,
            &format!("{what}: task initial_state"),
            &task.initial_state,
        )?;
        let variant_of: Option<(String, String)> = info
            .get("variant_of")
            .map(|v| from_json("field `variant_of`", v))
            .transpose()
            .map_err(|e| origin.error(&what, e))?
            .flatten();
        Ok(DynBenchmark {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            name,
            task,
            variant_of,
            simulator: OnceLock::new(),
            ffi,
            origin,
        })
    }
}

impl Benchmark for DynBenchmark {
    fn name(&self) -> &str {
        &self.name
    }
    fn version(&self) -> &str {
        &self.version
    }
    fn description(&self) -> &str {
        &self.description
    }

    fn simulator(&self) -> Result<&dyn Simulator> {
        if let Some(sim) = self.simulator.get() {
            return Ok(sim);
        }
        let ffi = self.origin.call(
            || format!("benchmark `{}` simulator", self.name),
            self.ffi.simulator(),
        )?;
        let sim = DynSimulator::new(ffi, self.origin.clone())?;
        if sim.system.n() != self.task.initial_state.len() {
            return Err(self.origin.error(
                format!("benchmark `{}` task initial_state", self.name),
                format!(
                    "{} values for a simulator of {} states",
                    self.task.initial_state.len(),
                    sim.system.n()
                ),
            ));
        }
        Ok(self.simulator.get_or_init(|| sim))
    }

    fn task(&self) -> Task {
        self.task.clone()
    }

    fn sample_data_initial_state(&self, rng: &mut Rng, x0: &mut [f64]) {
        let r = self
            .ffi
            .sample_data_initial_state(rng_to_ffi(rng), RSliceMut::from_mut_slice(x0));
        match r {
            RResult::ROk(after) => rng.set_word_pos(word_pos(&after)),
            RResult::RErr(e) => {
                self.origin.warn(
                    &format!("benchmark `{}` sample_data_initial_state", self.name),
                    &e,
                );
                x0.fill(f64::NAN);
            }
        }
    }

    fn step_reward(&self) -> Result<Option<Box<dyn StepReward + '_>>> {
        let reward = self.origin.call(
            || format!("benchmark `{}` step_reward", self.name),
            self.ffi.step_reward(),
        )?;
        Ok(reward.into_option().map(|ffi| {
            Box::new(DynReward {
                ffi,
                origin: self.origin.clone(),
                label: format!("benchmark `{}` reward", self.name),
            }) as Box<dyn StepReward>
        }))
    }

    fn variant_of(&self) -> Option<(&str, &str)> {
        self.variant_of
            .as_ref()
            .map(|(f, c)| (f.as_str(), c.as_str()))
    }

    fn with_substeps(&self, substeps: usize) -> Result<Arc<dyn Benchmark>> {
        let ffi = self.origin.call(
            || format!("benchmark `{}` with_substeps({substeps})", self.name),
            self.ffi.with_substeps(substeps as u64),
        )?;
        Ok(Arc::new(DynBenchmark::new(ffi, self.origin.clone())?))
    }
}

struct DynReward {
    ffi: FfiRewardBox,
    origin: Arc<Origin>,
    label: String,
}

impl StepReward for DynReward {
    fn reward(&mut self, x: &[f64], u: &[f64], x_next: &[f64]) -> f64 {
        match self.ffi.reward(x.into(), u.into(), x_next.into()) {
            RResult::ROk(r) => r,
            RResult::RErr(e) => {
                self.origin.warn(&self.label, &e);
                f64::NAN
            }
        }
    }
}
