//! Native plugins as FFI objects. Used by plugin libraries (through `export_plugins!`) for
//! everything they export, and by the host for the models and costs it hands to optimizer
//! plugins. Every method runs under `guard`: a panic becomes an error string.

use crate::convert::*;
use crate::ffi::*;
use crate::Plugins;
use abi_stable::sabi_trait::TD_Opaque;
use abi_stable::std_types::{
    RArc, RNone, ROption, RSlice, RSliceMut, RSome, RStr, RString, RVec, Tuple2,
};
use mpcfolio_core::control::cost::{Cost, CostDerivatives};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::data::Trajectory;
use mpcfolio_core::plugin::{
    Benchmark, Controller, Model, ModelClass, OptimizerClass, SimSession, Simulator,
    SimulatorClass, SolveStatus, StepReward, StepStatus,
};
use serde_json::json;
use std::sync::{Arc, Mutex, OnceLock};

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The message is formatted only on failure: these checks run on every model call.
fn check_len(call: &str, buffer: &str, got: usize, want: usize) -> Result<(), String> {
    if got == want {
        Ok(())
    } else {
        Err(format!("{call} {buffer}: {got} values, expected {want}"))
    }
}

fn check_at_least(call: &str, got: usize, want: usize) -> Result<(), String> {
    if got >= want {
        Ok(())
    } else {
        Err(format!(
            "{call} workspace: {got} values, the model needs {want}"
        ))
    }
}

// ---- model classes and models ----

struct ExportModelClass(Arc<dyn ModelClass>);

pub fn export_model_class(class: Arc<dyn ModelClass>) -> FfiModelClassBox {
    FfiModelClass_TO::from_ptr(RArc::new(ExportModelClass(class)), TD_Opaque)
}

impl FfiModelClass for ExportModelClass {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            let c = &self.0;
            to_json_text(&json!({
                "name": c.name(), "version": c.version(), "description": c.description(),
                "space": c.space().to_json(), "capabilities": c.capabilities(),
            }))
        })
    }

    fn fit(&self, data: &FfiDataset, config: RStr<'_>, seed: u64) -> FfiResult<FfiModelBox> {
        guard("fit", || {
            let data = dataset_from_ffi(data)?;
            let config = checked_config(&self.0.space(), config.as_str())?;
            let model = self.0.fit(&data, &config, seed).map_err(err)?;
            Ok(export_model(Arc::from(model)))
        })
    }

    fn load(
        &self,
        system: RStr<'_>,
        config: RStr<'_>,
        parameters: RStr<'_>,
    ) -> FfiResult<FfiModelBox> {
        guard("load", || {
            let system = from_json("system", &parse_json("system", system.as_str())?)?;
            let config = checked_config(&self.0.space(), config.as_str())?;
            let parameters = parse_json("parameters", parameters.as_str())?;
            let model = self.0.load(&system, &config, &parameters).map_err(err)?;
            Ok(export_model(Arc::from(model)))
        })
    }
}

struct ExportModel(Arc<dyn Model>);

pub fn export_model(model: Arc<dyn Model>) -> FfiModelBox {
    FfiModel_TO::from_value(ExportModel(model), TD_Opaque)
}

impl ExportModel {
    fn dims(&self) -> (usize, usize) {
        (self.0.state_dim(), self.0.system().m())
    }

    /// A batch prediction (`what`) with its buffers' lengths checked first.
    fn batch(
        &self,
        what: &str,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        mut out: RSliceMut<'_, f64>,
        mut work: RSliceMut<'_, f64>,
        predict: impl FnOnce(&dyn Model, &[f64], &[f64], &mut [f64], &mut [f64]),
    ) -> FfiResult<()> {
        guard(what, || {
            let (d, m) = self.dims();
            let rows = states.len().checked_div(d).unwrap_or(0);
            check_len(what, "states", states.len(), rows * d)?;
            check_len(what, "controls", controls.len(), rows * m)?;
            check_len(what, "output", out.len(), rows * d)?;
            check_at_least(what, work.len(), self.0.workspace_len(rows))?;
            predict(self.0.as_ref(), &states, &controls, &mut out, &mut work);
            Ok(())
        })
    }
}

impl FfiModel for ExportModel {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            to_json_text(&json!({
                "system": self.0.system(), "state_dim": self.0.state_dim(),
                "history": self.0.history(),
            }))
        })
    }

    fn state_at(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        t: u64,
        mut out: RSliceMut<'_, f64>,
    ) -> FfiResult<()> {
        guard("state_at", || {
            let traj = Trajectory::new(self.0.system(), states.to_vec(), controls.to_vec())
                .map_err(err)?;
            let t = t as usize;
            if t >= traj.len() {
                return Err(format!("state_at: row {t} of {} rows", traj.len()));
            }
            check_len("state_at", "output", out.len(), self.0.state_dim())?;
            self.0.state_at(&traj, t, &mut out);
            Ok(())
        })
    }

    fn workspace_lens(&self, rows: u64) -> FfiResult<Tuple2<u64, u64>> {
        guard("workspace_lens", || {
            let batch = self.0.workspace_len(rows as usize) as u64;
            Ok(Tuple2(batch, self.0.jacobians_workspace_len() as u64))
        })
    }

    fn predict_with(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        out: RSliceMut<'_, f64>,
        work: RSliceMut<'_, f64>,
    ) -> FfiResult<()> {
        self.batch(
            "predict_with",
            states,
            controls,
            out,
            work,
            |m, s, u, o, w| m.predict_with(s, u, o, w),
        )
    }

    fn predict_with_f32(
        &self,
        states: RSlice<'_, f64>,
        controls: RSlice<'_, f64>,
        out: RSliceMut<'_, f64>,
        work: RSliceMut<'_, f64>,
    ) -> FfiResult<()> {
        self.batch(
            "predict_with_f32",
            states,
            controls,
            out,
            work,
            |m, s, u, o, w| m.predict_with_f32(s, u, o, w),
        )
    }

    fn parameters(&self) -> FfiResult<RString> {
        guard("parameters", || to_json_text(&self.0.parameters()))
    }

    fn linear_form(&self) -> FfiResult<ROption<FfiLinearForm>> {
        guard("linear_form", || {
            Ok(match self.0.linear_form() {
                Some(f) => RSome(FfiLinearForm {
                    a: f.a.into(),
                    b: f.b.into(),
                    c: f.c.into(),
                }),
                None => RNone,
            })
        })
    }

    fn jacobians_with(
        &self,
        state: RSlice<'_, f64>,
        control: RSlice<'_, f64>,
        mut next: RSliceMut<'_, f64>,
        mut a: RSliceMut<'_, f64>,
        mut b: RSliceMut<'_, f64>,
        mut work: RSliceMut<'_, f64>,
    ) -> FfiResult<()> {
        guard("jacobians_with", || {
            let (d, m) = self.dims();
            let call = "jacobians_with";
            check_len(call, "state", state.len(), d)?;
            check_len(call, "control", control.len(), m)?;
            check_len(call, "next", next.len(), d)?;
            check_len(call, "∂s⁺/∂s", a.len(), d * d)?;
            check_len(call, "∂s⁺/∂u", b.len(), d * m)?;
            check_at_least(call, work.len(), self.0.jacobians_workspace_len())?;
            self.0
                .jacobians_with(&state, &control, &mut next, &mut a, &mut b, &mut work);
            Ok(())
        })
    }
}

// ---- costs (the host's, handed to optimizer plugins) ----

struct ExportCost {
    cost: Arc<dyn Cost>,
    // The native call fills a `CostDerivatives`; one scratch avoids allocating per call.
    scratch: Mutex<CostDerivatives>,
}

pub fn export_cost(cost: Arc<dyn Cost>) -> FfiCostBox {
    let scratch = Mutex::new(CostDerivatives::new(cost.n(), cost.m()));
    FfiCost_TO::from_ptr(RArc::new(ExportCost { cost, scratch }), TD_Opaque)
}

impl FfiCost for ExportCost {
    fn dims(&self) -> FfiResult<RVec<u64>> {
        guard("dims", || {
            Ok(RVec::from(vec![self.cost.n() as u64, self.cost.m() as u64]))
        })
    }

    fn stage(&self, x: RSlice<'_, f64>, u: RSlice<'_, f64>) -> FfiResult<f64> {
        guard("stage", || Ok(self.cost.stage(&x, &u)))
    }

    fn terminal(&self, x: RSlice<'_, f64>) -> FfiResult<f64> {
        guard("terminal", || Ok(self.cost.terminal(&x)))
    }

    fn stage_derivatives(
        &self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        mut lx: RSliceMut<'_, f64>,
        mut lu: RSliceMut<'_, f64>,
        mut lxx: RSliceMut<'_, f64>,
        mut luu: RSliceMut<'_, f64>,
        mut lux: RSliceMut<'_, f64>,
    ) -> FfiResult<bool> {
        guard("stage_derivatives", || {
            let mut d = self.scratch.lock().map_err(err)?;
            let ok = self.cost.stage_derivatives(&x, &u, &mut d);
            for (name, dst, src) in [
                ("lx", &mut *lx, &d.lx),
                ("lu", &mut *lu, &d.lu),
                ("lxx", &mut *lxx, &d.lxx),
                ("luu", &mut *luu, &d.luu),
                ("lux", &mut *lux, &d.lux),
            ] {
                check_len("stage_derivatives", name, dst.len(), src.len())?;
                dst.copy_from_slice(src);
            }
            Ok(ok)
        })
    }

    fn terminal_derivatives(
        &self,
        x: RSlice<'_, f64>,
        mut lx: RSliceMut<'_, f64>,
        mut lxx: RSliceMut<'_, f64>,
    ) -> FfiResult<bool> {
        guard("terminal_derivatives", || {
            let mut d = self.scratch.lock().map_err(err)?;
            let ok = self.cost.terminal_derivatives(&x, &mut d);
            check_len("terminal_derivatives", "lx", lx.len(), d.lx.len())?;
            check_len("terminal_derivatives", "lxx", lxx.len(), d.lxx.len())?;
            lx.copy_from_slice(&d.lx);
            lxx.copy_from_slice(&d.lxx);
            Ok(ok)
        })
    }

    fn quadratic(&self) -> FfiResult<ROption<FfiQuadratic>> {
        guard("quadratic", || {
            Ok(match self.cost.as_quadratic() {
                Some(q) => RSome(FfiQuadratic {
                    q: q.q.clone().into(),
                    r: q.r.clone().into(),
                    f: q.f.clone().into(),
                    goal: q.goal.clone().into(),
                }),
                None => RNone,
            })
        })
    }
}

pub fn export_ocp(ocp: &Ocp) -> FfiOcp {
    FfiOcp {
        cost: export_cost(ocp.cost.clone()),
        control_bounds: bounds_to_flat(&ocp.control_bounds),
        state_bounds: ocp.state_bounds.as_deref().map(bounds_to_flat).into(),
        dt: ocp.dt,
    }
}

// ---- optimizers and controllers ----

struct ExportOptimizer {
    class: Arc<dyn OptimizerClass>,
    origin: Arc<crate::import::Origin>,
}

pub fn export_optimizer(class: Arc<dyn OptimizerClass>) -> FfiOptimizerBox {
    // Models and costs the host passes in are reported as the host's.
    let origin = Arc::new(crate::import::Origin::new("the host"));
    FfiOptimizerClass_TO::from_ptr(RArc::new(ExportOptimizer { class, origin }), TD_Opaque)
}

impl FfiOptimizerClass for ExportOptimizer {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            let c = &self.class;
            to_json_text(&json!({
                "name": c.name(), "version": c.version(), "description": c.description(),
                "space": c.space().to_json(), "needs": c.needs(),
            }))
        })
    }

    fn build(
        &self,
        config: RStr<'_>,
        model: FfiModelBox,
        ocp: FfiOcp,
        seed: u64,
    ) -> FfiResult<FfiControllerBox> {
        guard("build", || {
            let config = checked_config(&self.class.space(), config.as_str())?;
            let model =
                crate::import::DynModel::new(model, self.origin.clone(), "model").map_err(err)?;
            let ocp = crate::import::import_ocp(ocp, &self.origin).map_err(err)?;
            let controller = self
                .class
                .build(&config, Arc::new(model), ocp, seed)
                .map_err(err)?;
            Ok(FfiController_TO::from_value(
                ExportController(controller),
                TD_Opaque,
            ))
        })
    }
}

struct ExportController(Box<dyn Controller>);

impl FfiController for ExportController {
    fn reset(&mut self) -> FfiResult<()> {
        guard("reset", || {
            self.0.reset();
            Ok(())
        })
    }

    fn control(
        &mut self,
        z: RSlice<'_, f64>,
        mut u: RSliceMut<'_, f64>,
    ) -> FfiResult<FfiControlStep> {
        guard("control", || {
            let step = self.0.control(&z, &mut u);
            let (status, message) = match step.status {
                SolveStatus::Solved => (0, String::new()),
                SolveStatus::Fallback(m) => (1, m),
                SolveStatus::Failed(m) => (2, m),
            };
            Ok(FfiControlStep {
                status,
                message: message.into(),
                iterations: step.iterations as u64,
            })
        })
    }
}

// ---- simulators, sessions, benchmarks, rewards ----

/// What keeps a simulator alive: a benchmark owns its simulator, a simulator class hands out
/// owned ones.
#[derive(Clone)]
enum SimOwner {
    Benchmark(Arc<dyn Benchmark>),
    Simulator(Arc<dyn Simulator>),
}

impl SimOwner {
    fn get(&self) -> Result<&dyn Simulator, String> {
        match self {
            SimOwner::Benchmark(b) => b.simulator().map_err(err),
            SimOwner::Simulator(s) => Ok(s.as_ref()),
        }
    }
}

struct ExportSimulatorClass(Arc<dyn SimulatorClass>);

pub fn export_simulator_class(class: Arc<dyn SimulatorClass>) -> FfiSimulatorClassBox {
    FfiSimulatorClass_TO::from_ptr(RArc::new(ExportSimulatorClass(class)), TD_Opaque)
}

impl FfiSimulatorClass for ExportSimulatorClass {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            let c = &self.0;
            to_json_text(&json!({
                "name": c.name(), "version": c.version(), "description": c.description(),
                "space": c.space().to_json(),
            }))
        })
    }

    fn open(&self, path: RStr<'_>, config: RStr<'_>) -> FfiResult<FfiSimulatorBox> {
        guard("open", || {
            let config = config_with_defaults(&self.0.space(), config.as_str())?;
            let sim = self
                .0
                .open(std::path::Path::new(path.as_str()), &config)
                .map_err(err)?;
            Ok(export_simulator(SimOwner::Simulator(sim)))
        })
    }
}

struct ExportSimulator(SimOwner);

fn export_simulator(owner: SimOwner) -> FfiSimulatorBox {
    FfiSimulator_TO::from_ptr(RArc::new(ExportSimulator(owner)), TD_Opaque)
}

impl FfiSimulator for ExportSimulator {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            let sim = self.0.get()?;
            let bounds: Vec<[f64; 2]> = sim.control_bounds().iter().map(|&(l, h)| [l, h]).collect();
            to_json_text(&json!({
                "name": sim.name(), "system": sim.system(), "control_bounds": bounds,
            }))
        })
    }

    fn session(&self) -> FfiResult<FfiSessionBox> {
        guard("session", || {
            let owner = self.0.clone();
            let sim: &dyn Simulator = owner.get()?;
            let session = sim.session().map_err(err)?;
            // SAFETY: the session borrows the simulator, which `owner` keeps alive (an Arc)
            // for as long as the session: `session` is declared first, so it drops first.
            let session: Box<dyn SimSession + 'static> = unsafe { std::mem::transmute(session) };
            Ok(FfiSimSession_TO::from_value(
                ExportSession {
                    session,
                    _owner: owner,
                },
                TD_Opaque,
            ))
        })
    }
}

struct ExportSession {
    session: Box<dyn SimSession + 'static>,
    _owner: SimOwner,
}

impl FfiSimSession for ExportSession {
    fn step(
        &mut self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        mut x_next: RSliceMut<'_, f64>,
    ) -> FfiResult<ROption<RString>> {
        guard("step", || {
            Ok(match self.session.step(&x, &u, &mut x_next) {
                StepStatus::Ok => RNone,
                StepStatus::Unstable(why) => RSome(why.into()),
            })
        })
    }
}

struct ExportBenchmark {
    bench: Arc<dyn Benchmark>,
    crate_version: &'static str,
}

pub fn export_benchmark(bench: Arc<dyn Benchmark>, crate_version: &'static str) -> FfiBenchmarkBox {
    FfiBenchmark_TO::from_ptr(
        RArc::new(ExportBenchmark {
            bench,
            crate_version,
        }),
        TD_Opaque,
    )
}

impl FfiBenchmark for ExportBenchmark {
    fn info(&self) -> FfiResult<RString> {
        guard("info", || {
            let b = &self.bench;
            let version = match b.version() {
                "" => self.crate_version,
                v => v,
            };
            to_json_text(&json!({
                "name": b.name(), "version": version, "description": b.description(),
                "task": b.task(), "variant_of": b.variant_of(),
            }))
        })
    }

    fn simulator(&self) -> FfiResult<FfiSimulatorBox> {
        guard("simulator", || {
            let owner = SimOwner::Benchmark(self.bench.clone());
            owner.get()?;
            Ok(export_simulator(owner))
        })
    }

    fn sample_data_initial_state(
        &self,
        rng: FfiRng,
        mut x0: RSliceMut<'_, f64>,
    ) -> FfiResult<FfiRng> {
        guard("sample_data_initial_state", || {
            let mut r = rng_from_ffi(&rng);
            self.bench.sample_data_initial_state(&mut r, &mut x0);
            Ok(rng_to_ffi(&r))
        })
    }

    fn step_reward(&self) -> FfiResult<ROption<FfiRewardBox>> {
        guard("step_reward", || {
            let owner = self.bench.clone();
            let Some(reward) = owner.step_reward().map_err(err)? else {
                return Ok(RNone);
            };
            // SAFETY: as for sessions: the reward borrows the benchmark that `_owner` keeps.
            let reward: Box<dyn StepReward + 'static> = unsafe { std::mem::transmute(reward) };
            Ok(RSome(FfiStepReward_TO::from_value(
                ExportReward {
                    reward,
                    _owner: owner,
                },
                TD_Opaque,
            )))
        })
    }

    fn with_substeps(&self, substeps: u64) -> FfiResult<FfiBenchmarkBox> {
        guard("with_substeps", || {
            let b = self.bench.with_substeps(substeps as usize).map_err(err)?;
            Ok(export_benchmark(b, self.crate_version))
        })
    }
}

struct ExportReward {
    reward: Box<dyn StepReward + 'static>,
    _owner: Arc<dyn Benchmark>,
}

impl FfiStepReward for ExportReward {
    fn reward(
        &mut self,
        x: RSlice<'_, f64>,
        u: RSlice<'_, f64>,
        x_next: RSlice<'_, f64>,
    ) -> FfiResult<f64> {
        guard("reward", || Ok(self.reward.reward(&x, &u, &x_next)))
    }
}

// ---- the root module ----

/// The plugins of a library, built once on first use (`export_plugins!` supplies `build`).
pub trait PluginSet: 'static {
    const CRATE: &'static str;
    const VERSION: &'static str;
    fn build() -> mpcfolio_core::Result<Plugins>;
    fn cell() -> &'static OnceLock<Result<Plugins, String>>;
}

fn plugins<P: PluginSet>() -> Result<&'static Plugins, String> {
    P::cell()
        .get_or_init(|| match std::panic::catch_unwind(P::build) {
            Ok(r) => r.map_err(|e| format!("building the plugin list failed: {e}")),
            Err(p) => Err(format!(
                "building the plugin list panicked: {}",
                panic_message(p.as_ref())
            )),
        })
        .as_ref()
        .map_err(Clone::clone)
}

extern "C" fn library<P: PluginSet>() -> FfiResult<RString> {
    guard("library", || {
        to_json_text(&json!({"crate": P::CRATE, "version": P::VERSION}))
    })
}

extern "C" fn model_classes<P: PluginSet>() -> FfiResult<RVec<FfiModelClassBox>> {
    guard("model_classes", || {
        Ok(plugins::<P>()?
            .model_classes
            .iter()
            .cloned()
            .map(export_model_class)
            .collect())
    })
}

extern "C" fn optimizers<P: PluginSet>() -> FfiResult<RVec<FfiOptimizerBox>> {
    guard("optimizers", || {
        Ok(plugins::<P>()?
            .optimizers
            .iter()
            .cloned()
            .map(export_optimizer)
            .collect())
    })
}

extern "C" fn simulators<P: PluginSet>() -> FfiResult<RVec<FfiSimulatorClassBox>> {
    guard("simulators", || {
        Ok(plugins::<P>()?
            .simulators
            .iter()
            .cloned()
            .map(export_simulator_class)
            .collect())
    })
}

extern "C" fn benchmarks<P: PluginSet>() -> FfiResult<RVec<FfiBenchmarkBox>> {
    guard("benchmarks", || {
        Ok(plugins::<P>()?
            .benchmarks
            .iter()
            .cloned()
            .map(|b| export_benchmark(b, P::VERSION))
            .collect())
    })
}

/// The root module of a plugin library (what `export_plugins!` exports).
pub fn root_module<P: PluginSet>() -> PluginModuleRef {
    use abi_stable::prefix_type::PrefixTypeTrait;
    PluginModule {
        library: library::<P>,
        model_classes: model_classes::<P>,
        optimizers: optimizers::<P>,
        simulators: simulators::<P>,
        benchmarks: benchmarks::<P>,
    }
    .leak_into_prefix()
}
