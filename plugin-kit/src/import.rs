//! FFI objects as native plugins: what the host registers for a loaded library (and what an
//! optimizer plugin sees of the host's models and costs). Everything coming back is checked:
//! wrong lengths, non-finite metadata and errors become `Err` naming the library file; calls
//! without an error channel (predictions, rewards) report once on stderr and give NaN, which
//! the tuner records as a failed trial.

use crate::convert::*;
use crate::export::{export_model, export_ocp};
use crate::ffi::*;
use abi_stable::std_types::{RResult, RSlice, RSliceMut, RStr};
use mpcfolio_core::control::cost::{Cost, CostDerivatives, QuadraticCost};
use mpcfolio_core::control::{Ocp, Task, TaskScore};
use mpcfolio_core::data::{Dataset, System, Trajectory};
use mpcfolio_core::plugin::{
    Benchmark, ControlStep, Controller, LinearForm, Model, ModelCapabilities, ModelClass,
    OptimizerClass, OptimizerNeeds, SimSession, Simulator, SimulatorClass, SolveStatus, StepReward,
    StepStatus,
};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::space::{ConfigSpace, Configuration, ValidConfig};
use mpcfolio_core::{Error, Result};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The name, version, description and space accessors every wrapped plugin class shares (the
/// fields of the same names, read from its info JSON at load time).
macro_rules! class_metadata {
    () => {
        fn name(&self) -> &str {
            &self.name
        }
        fn version(&self) -> &str {
            &self.version
        }
        fn description(&self) -> &str {
            &self.description
        }
        fn space(&self) -> ConfigSpace {
            self.space.clone()
        }
    };
}

/// Where FFI objects come from (a library file, or "the host"), for every message about them.
#[derive(Debug)]
pub struct Origin {
    pub label: String,
    warned: AtomicBool,
}

impl Origin {
    pub fn new(label: impl Into<String>) -> Self {
        Origin {
            label: label.into(),
            warned: AtomicBool::new(false),
        }
    }

    pub fn for_file(path: &Path) -> Self {
        Self::new(path.display().to_string())
    }

    fn error(&self, what: impl Into<String>, message: impl Into<String>) -> Error {
        Error::invalid(&self.label, what, message)
    }

    fn call<T>(&self, what: impl FnOnce() -> String, r: FfiResult<T>) -> Result<T> {
        match r {
            RResult::ROk(v) => Ok(v),
            RResult::RErr(e) => Err(self.error(what(), e.as_str())),
        }
    }

    /// Reports a failure of a call that has no error channel; the first one per library only,
    /// so a failing model in a hot loop does not flood the log.
    fn warn(&self, what: &str, message: &str) {
        if !self.warned.swap(true, Ordering::Relaxed) {
            eprintln!(
                "warning: {}: {what}: {message} (later failures of this library are not shown)",
                self.label
            );
        }
    }
}

fn info_json(
    origin: &Origin,
    kind: &str,
    r: FfiResult<abi_stable::std_types::RString>,
) -> Result<serde_json::Value> {
    let text = origin.call(|| format!("{kind} info"), r)?;
    parse_json(&format!("{kind} info"), &text).map_err(|e| origin.error(format!("{kind} info"), e))
}

fn text_field(
    origin: &Origin,
    kind: &str,
    info: &serde_json::Value,
    field: &str,
) -> Result<String> {
    str_field(&format!("{kind} info"), info, field)
        .map(str::to_string)
        .map_err(|e| origin.error(format!("{kind} info"), e))
}

fn name_field(origin: &Origin, kind: &str, info: &serde_json::Value) -> Result<String> {
    let name = text_field(origin, kind, info, "name")?;
    if name.trim().is_empty() || name.contains(char::is_whitespace) {
        return Err(origin.error(
            format!("{kind} info: name"),
            format!("`{name}` is not a name (empty or with spaces)"),
        ));
    }
    Ok(name)
}

fn space(origin: &Origin, kind: &str, name: &str, info: &serde_json::Value) -> Result<ConfigSpace> {
    space_field(&format!("{kind} `{name}` info"), info)
        .map_err(|e| origin.error(format!("{kind} `{name}`"), e))
}

fn config_text(config: &Configuration) -> String {
    config.to_json().to_string()
}

fn check_finite(origin: &Origin, what: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(origin.error(what, format!("entry {i} is {}", values[i]))),
        None => Ok(()),
    }
}

// ---- model classes and models ----

pub struct DynModelClass {
    ffi: FfiModelClassBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
    capabilities: ModelCapabilities,
}

impl DynModelClass {
    pub fn new(ffi: FfiModelClassBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "model class";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        let what = format!("model class `{name}` info");
        let cap = |f: &str| {
            bool_field(&what, &info, "capabilities", f).map_err(|e| origin.error(&what, e))
        };
        let capabilities = ModelCapabilities {
            analytic_jacobians: cap("analytic_jacobians")?,
            linear: cap("linear")?,
            history: cap("history")?,
        };
        Ok(DynModelClass {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            capabilities,
            ffi,
            origin,
        })
    }

    fn model(&self, ffi: FfiModelBox, system: &System) -> Result<Box<dyn Model>> {
        let model = DynModel::new(
            ffi,
            self.origin.clone(),
            &format!("model of class `{}`", self.name),
        )?;
        if model.system() != system {
            return Err(self.origin.error(
                format!("model class `{}`", self.name),
                "the fitted model's system differs from the data's",
            ));
        }
        Ok(Box::new(model))
    }
}

impl ModelClass for DynModelClass {
    class_metadata!();
    fn capabilities(&self) -> ModelCapabilities {
        self.capabilities
    }

    fn fit(&self, train: &Dataset, config: &ValidConfig, seed: u64) -> Result<Box<dyn Model>> {
        let data = dataset_to_ffi(train).map_err(|e| self.origin.error("fit", e))?;
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("model class `{}` fit", self.name),
            self.ffi.fit(&data, RStr::from_str(&config), seed),
        )?;
        self.model(ffi, train.system())
    }

    fn load(
        &self,
        system: &System,
        config: &ValidConfig,
        parameters: &serde_json::Value,
    ) -> Result<Box<dyn Model>> {
        let system_text =
            serde_json::to_string(system).map_err(|e| self.origin.error("load", e.to_string()))?;
        let (config, parameters) = (config_text(config), parameters.to_string());
        let ffi = self.origin.call(
            || format!("model class `{}` load", self.name),
            self.ffi.load(
                RStr::from_str(&system_text),
                RStr::from_str(&config),
                RStr::from_str(&parameters),
            ),
        )?;
        self.model(ffi, system)
    }
}

pub struct DynModel {
    ffi: FfiModelBox,
    origin: Arc<Origin>,
    label: String,
    system: System,
    state_dim: usize,
    history: usize,
}

impl DynModel {
    /// A call that cannot return its error (a prediction): one warning naming the plugin's file,
    /// and NaN outputs, which the tuner records as a failed trial.
    fn nan_on_error(&self, call: &str, r: FfiResult<()>, out: &mut [f64]) {
        if let RResult::RErr(e) = r {
            self.origin.warn(&format!("{} {call}", self.label), &e);
            out.fill(f64::NAN);
        }
    }

    /// The plugin's scratch lengths for a batch of `rows` and for Jacobians; on an error, one
    /// warning and none (the call that follows then fails with its own message).
    fn workspace_lens(&self, rows: usize) -> (usize, usize) {
        match self.ffi.workspace_lens(rows as u64) {
            RResult::ROk(t) => (t.0 as usize, t.1 as usize),
            RResult::RErr(e) => {
                self.origin
                    .warn(&format!("{} workspace_lens", self.label), &e);
                (0, 0)
            }
        }
    }

    pub fn new(ffi: FfiModelBox, origin: Arc<Origin>, label: &str) -> Result<Self> {
        let info = info_json(&origin, label, ffi.info())?;
        let what = format!("{label} info");
        let system: System = info
            .get("system")
            .ok_or_else(|| "field `system` is missing".to_string())
            .and_then(|s| from_json("field `system`", s))
            .map_err(|e| origin.error(&what, e))?;
        let count = |f: &str| {
            info.get(f)
                .and_then(|v| v.as_u64())
                .map(|v| v as usize)
                .ok_or_else(|| {
                    origin.error(&what, format!("field `{f}` is missing or not a count"))
                })
        };
        let (state_dim, history) = (count("state_dim")?, count("history")?);
        if state_dim < system.n() || history == 0 {
            return Err(origin.error(
                &what,
                format!(
                    "state_dim {state_dim} for {} observed states, history {history}: the model \
                     state must start with the observation and history be at least 1",
                    system.n()
                ),
            ));
        }
        Ok(DynModel {
            ffi,
            origin,
            label: label.to_string(),
            system,
            state_dim,
            history,
        })
    }
}

impl Model for DynModel {
    fn system(&self) -> &System {
        &self.system
    }
    fn state_dim(&self) -> usize {
        self.state_dim
    }
    fn history(&self) -> usize {
        self.history
    }

    fn state_at(&self, traj: &Trajectory, t: usize, out: &mut [f64]) {
        // Only the rows the state summarises cross: t+1−history..=t.
        let (n, m) = (self.system.n(), self.system.m());
        let first = (t + 1).saturating_sub(self.history);
        let r = self.ffi.state_at(
            RSlice::from_slice(&traj.states[first * n..(t + 1) * n]),
            RSlice::from_slice(&traj.controls[first * m..(t + 1) * m]),
            (t - first) as u64,
            RSliceMut::from_mut_slice(out),
        );
        self.nan_on_error("state_at", r, out);
    }

    fn workspace_len(&self, rows: usize) -> usize {
        self.workspace_lens(rows).0
    }

    fn jacobians_workspace_len(&self) -> usize {
        self.workspace_lens(1).1
    }

    fn predict_with(&self, states: &[f64], controls: &[f64], out: &mut [f64], work: &mut [f64]) {
        let r = self.ffi.predict_with(
            RSlice::from_slice(states),
            RSlice::from_slice(controls),
            RSliceMut::from_mut_slice(out),
            RSliceMut::from_mut_slice(work),
        );
        self.nan_on_error("predict_with", r, out);
    }

    fn predict_with_f32(
        &self,
        states: &[f64],
        controls: &[f64],
        out: &mut [f64],
        work: &mut [f64],
    ) {
        let r = self.ffi.predict_with_f32(
            RSlice::from_slice(states),
            RSlice::from_slice(controls),
            RSliceMut::from_mut_slice(out),
            RSliceMut::from_mut_slice(work),
        );
        self.nan_on_error("predict_with_f32", r, out);
    }

    fn parameters(&self) -> serde_json::Value {
        let parsed = match self.ffi.parameters() {
            RResult::ROk(text) => parse_json("parameters", &text),
            RResult::RErr(e) => Err(e.into_string()),
        };
        parsed.unwrap_or_else(|e| {
            self.origin.warn(&format!("{} parameters", self.label), &e);
            serde_json::Value::Null
        })
    }

    fn linear_form(&self) -> Option<LinearForm> {
        let (d, m) = (self.state_dim, self.system.m());
        let form = match self.ffi.linear_form() {
            RResult::ROk(f) => f.into_option()?,
            RResult::RErr(e) => {
                self.origin.warn(&format!("{} linear_form", self.label), &e);
                return None;
            }
        };
        if form.a.len() != d * d || form.b.len() != d * m || form.c.len() != d {
            let message = format!(
                "A, B, c have {}, {}, {} values; expected {}, {}, {d}",
                form.a.len(),
                form.b.len(),
                form.c.len(),
                d * d,
                d * m
            );
            self.origin
                .warn(&format!("{} linear_form", self.label), &message);
            return None;
        }
        Some(LinearForm {
            a: form.a.into_vec(),
            b: form.b.into_vec(),
            c: form.c.into_vec(),
        })
    }

    fn jacobians_with(
        &self,
        state: &[f64],
        control: &[f64],
        next: &mut [f64],
        a: &mut [f64],
        b: &mut [f64],
        work: &mut [f64],
    ) {
        let r = self.ffi.jacobians_with(
            RSlice::from_slice(state),
            RSlice::from_slice(control),
            RSliceMut::from_mut_slice(next),
            RSliceMut::from_mut_slice(a),
            RSliceMut::from_mut_slice(b),
            RSliceMut::from_mut_slice(work),
        );
        if let RResult::RErr(e) = r {
            self.origin.warn(&format!("{} jacobians", self.label), &e);
            for s in [next, a, b] {
                s.fill(f64::NAN);
            }
        }
    }
}

// ---- costs ----

struct DynCost {
    ffi: FfiCostBox,
    origin: Arc<Origin>,
    n: usize,
    m: usize,
    quadratic: Option<QuadraticCost>,
}

impl DynCost {
    fn value(&self, what: &str, r: FfiResult<f64>) -> f64 {
        match r {
            RResult::ROk(v) => v,
            RResult::RErr(e) => {
                self.origin.warn(&format!("cost {what}"), &e);
                f64::NAN
            }
        }
    }

    fn differentiable(&self, what: &str, r: FfiResult<bool>) -> bool {
        match r {
            RResult::ROk(v) => v,
            RResult::RErr(e) => {
                self.origin.warn(&format!("cost {what}"), &e);
                false
            }
        }
    }
}

impl Cost for DynCost {
    fn n(&self) -> usize {
        self.n
    }
    fn m(&self) -> usize {
        self.m
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        self.value("stage", self.ffi.stage(x.into(), u.into()))
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        self.value("terminal", self.ffi.terminal(x.into()))
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        let r = self.ffi.stage_derivatives(
            x.into(),
            u.into(),
            RSliceMut::from_mut_slice(&mut d.lx),
            RSliceMut::from_mut_slice(&mut d.lu),
            RSliceMut::from_mut_slice(&mut d.lxx),
            RSliceMut::from_mut_slice(&mut d.luu),
            RSliceMut::from_mut_slice(&mut d.lux),
        );
        self.differentiable("stage_derivatives", r)
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        let r = self.ffi.terminal_derivatives(
            x.into(),
            RSliceMut::from_mut_slice(&mut d.lx),
            RSliceMut::from_mut_slice(&mut d.lxx),
        );
        self.differentiable("terminal_derivatives", r)
    }
    fn as_quadratic(&self) -> Option<&QuadraticCost> {
        self.quadratic.as_ref()
    }
}

pub fn import_ocp(ocp: FfiOcp, origin: &Arc<Origin>) -> Result<Ocp> {
    let dims = origin.call(|| "cost dims".into(), ocp.cost.dims())?;
    let [n, m] = dims[..] else {
        return Err(origin.error(
            "cost dims",
            format!("{} values, expected [n, m]", dims.len()),
        ));
    };
    let quadratic = origin
        .call(|| "cost quadratic".into(), ocp.cost.quadratic())?
        .into_option()
        .map(|q| QuadraticCost {
            q: q.q.into_vec(),
            r: q.r.into_vec(),
            f: q.f.into_vec(),
            goal: q.goal.into_vec(),
        });
    let cost = DynCost {
        ffi: ocp.cost,
        origin: origin.clone(),
        n: n as usize,
        m: m as usize,
        quadratic,
    };
    let pairs = |what: &str, flat: &[f64]| {
        if !flat.len().is_multiple_of(2) {
            return Err(origin.error(
                what,
                format!(
                    "{} values is not a list of (lower, upper) pairs",
                    flat.len()
                ),
            ));
        }
        Ok(bounds_from_flat(flat))
    };
    let control_bounds = pairs("OCP control bounds", &ocp.control_bounds)?;
    let state_bounds = match ocp.state_bounds.into_option() {
        Some(b) => Some(pairs("OCP state bounds", &b)?),
        None => None,
    };
    Ocp::new(Arc::new(cost), control_bounds, state_bounds, ocp.dt)
        .map_err(|e| e.in_file(&origin.label))
}

// ---- optimizers and controllers ----

pub struct DynOptimizer {
    ffi: FfiOptimizerBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
    needs: OptimizerNeeds,
}

impl DynOptimizer {
    pub fn new(ffi: FfiOptimizerBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "optimizer";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        let what = format!("optimizer `{name}` info");
        let need =
            |f: &str| bool_field(&what, &info, "needs", f).map_err(|e| origin.error(&what, e));
        let needs = OptimizerNeeds {
            linear_model: need("linear_model")?,
            quadratic_cost: need("quadratic_cost")?,
            differentiable_cost: need("differentiable_cost")?,
            handles_state_bounds: need("handles_state_bounds")?,
        };
        Ok(DynOptimizer {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            needs,
            ffi,
            origin,
        })
    }
}

impl OptimizerClass for DynOptimizer {
    class_metadata!();
    fn needs(&self) -> OptimizerNeeds {
        self.needs
    }

    fn build(
        &self,
        config: &ValidConfig,
        model: Arc<dyn Model>,
        ocp: Ocp,
        seed: u64,
    ) -> Result<Box<dyn Controller>> {
        let m = ocp.control_bounds.len();
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("optimizer `{}` build", self.name),
            self.ffi.build(
                RStr::from_str(&config),
                export_model(model),
                export_ocp(&ocp),
                seed,
            ),
        )?;
        Ok(Box::new(DynController {
            ffi,
            origin: self.origin.clone(),
            label: format!("controller of optimizer `{}`", self.name),
            m,
        }))
    }
}

struct DynController {
    ffi: FfiControllerBox,
    origin: Arc<Origin>,
    label: String,
    m: usize,
}

impl Controller for DynController {
    fn reset(&mut self) {
        if let RResult::RErr(e) = self.ffi.reset() {
            self.origin.warn(&format!("{} reset", self.label), &e);
        }
    }

    fn control(&mut self, z: &[f64], u: &mut [f64]) -> ControlStep {
        let failed = |why: String| ControlStep {
            status: SolveStatus::Failed(why),
            iterations: 0,
        };
        if u.len() != self.m {
            return failed(format!(
                "{} controls asked of a controller of {}",
                u.len(),
                self.m
            ));
        }
        match self.ffi.control(z.into(), RSliceMut::from_mut_slice(u)) {
            RResult::ROk(step) => ControlStep {
                status: match step.status {
                    0 => SolveStatus::Solved,
                    1 => SolveStatus::Fallback(step.message.into_string()),
                    2 => SolveStatus::Failed(step.message.into_string()),
                    other => SolveStatus::Failed(format!(
                        "{}: {}: unknown solve status {other}",
                        self.origin.label, self.label
                    )),
                },
                iterations: step.iterations as usize,
            },
            RResult::RErr(e) => failed(format!(
                "{}: {} control: {e}",
                self.origin.label, self.label
            )),
        }
    }
}

// ---- simulators ----

pub struct DynSimulatorClass {
    ffi: FfiSimulatorClassBox,
    origin: Arc<Origin>,
    name: String,
    version: String,
    description: String,
    space: ConfigSpace,
}

impl DynSimulatorClass {
    pub fn new(ffi: FfiSimulatorClassBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "simulator";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = name_field(&origin, kind, &info)?;
        Ok(DynSimulatorClass {
            version: text_field(&origin, kind, &info, "version")?,
            description: text_field(&origin, kind, &info, "description")?,
            space: space(&origin, kind, &name, &info)?,
            name,
            ffi,
            origin,
        })
    }
}

impl SimulatorClass for DynSimulatorClass {
    class_metadata!();
    fn open(&self, path: &Path, config: &Configuration) -> Result<Arc<dyn Simulator>> {
        let path_text = path.to_string_lossy();
        let config = config_text(config);
        let ffi = self.origin.call(
            || format!("simulator `{}` open {}", self.name, path.display()),
            self.ffi
                .open(RStr::from_str(&path_text), RStr::from_str(&config)),
        )?;
        Ok(Arc::new(DynSimulator::new(ffi, self.origin.clone())?))
    }
}

pub struct DynSimulator {
    ffi: FfiSimulatorBox,
    origin: Arc<Origin>,
    name: String,
    system: System,
    bounds: Vec<(f64, f64)>,
}

impl DynSimulator {
    pub fn new(ffi: FfiSimulatorBox, origin: Arc<Origin>) -> Result<Self> {
        let kind = "simulator";
        let info = info_json(&origin, kind, ffi.info())?;
        let name = text_field(&origin, kind, &info, "name")?;
        let what = format!("simulator `{name}` info");
        let system: System = info
            .get("system")
            .ok_or_else(|| "field `system` is missing".to_string())
            .and_then(|s| from_json("field `system`", s))
            .map_err(|e| origin.error(&what, e))?;
        let bounds: Vec<(f64, f64)> = info
            .get("control_bounds")
            .ok_or_else(|| "field `control_bounds` is missing".to_string())
            .and_then(|b| from_json("field `control_bounds`", b))
            .map_err(|e| origin.error(&what, e))?;
        if bounds.len() != system.m() {
            return Err(origin.error(
                format!("{what}: control_bounds"),
                format!(
                    "{} (lower, upper) pairs for {} controls",
                    bounds.len(),
                    system.m()
                ),
            ));
        }
        if let Some(i) = bounds
            .iter()
            .position(|(lo, hi)| lo.is_nan() || hi.is_nan() || lo > hi)
        {
            return Err(origin.error(
                format!("{what}: control_bounds[{i}]"),
                format!("{:?} is not an interval", bounds[i]),
            ));
        }
        Ok(DynSimulator {
            ffi,
            origin,
            name,
            system,
            bounds,
        })
    }
}

impl Simulator for DynSimulator {
    fn name(&self) -> &str {
        &self.name
    }
    fn system(&self) -> &System {
        &self.system
    }
    fn control_bounds(&self) -> &[(f64, f64)] {
        &self.bounds
    }
    fn session(&self) -> Result<Box<dyn SimSession + '_>> {
        let ffi = self.origin.call(
            || format!("simulator `{}` session", self.name),
            self.ffi.session(),
        )?;
        Ok(Box::new(DynSession {
            ffi,
            origin: self.origin.clone(),
            n: self.system.n(),
        }))
    }
}

struct DynSession {
    ffi: FfiSessionBox,
    origin: Arc<Origin>,
    n: usize,
}

impl SimSession for DynSession {
    fn step(&mut self, x: &[f64], u: &[f64], x_next: &mut [f64]) -> StepStatus {
        if x_next.len() != self.n {
            return StepStatus::Unstable(format!(
                "{} next-state entries for {} states",
                x_next.len(),
                self.n
            ));
        }
        match self
            .ffi
            .step(x.into(), u.into(), RSliceMut::from_mut_slice(x_next))
        {
            RResult::ROk(status) => match status.into_option() {
                None => StepStatus::Ok,
                Some(why) => StepStatus::Unstable(why.into_string()),
            },
            RResult::RErr(e) => {
                StepStatus::Unstable(format!("{}: simulator step: {e}", self.origin.label))
            }
        }
    }
}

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
