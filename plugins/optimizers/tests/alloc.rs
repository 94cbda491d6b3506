//! No allocation per control step: a counting global allocator around steady-state control
//! steps of every optimizer, with an allocation-free model and cost. It counts on the test's
//! thread and on the workers of the tests' rayon pool (MPPI and CEM roll out there), not on the
//! test harness's threads; the tests here run one at a time, and the control steps run on a
//! rayon worker as in tuning (from outside the pool, rayon's shared injection queue allocates
//! a block every 64 jobs).

mod common;

use common::models::Pendulum;
use mpcfolio_core::control::cost::{Cost, CostDerivatives};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::data::Trajectory;
use mpcfolio_core::plugin::{
    Controller, Model, ModelClass, OptimizerClass, SolveStatus, Workspace,
};
use mpcfolio_core::space::Value;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

thread_local! {
    /// This thread's allocations count: the test's own thread and the pool's workers.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Runs the tests one at a time and counts this thread's allocations.
fn serial() -> MutexGuard<'static, ()> {
    let guard = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    COUNTED.with(|c| c.set(true));
    guard
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> usize {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Diagonal quadratic cost without the scratch vectors of `QuadraticCost::stage`.
struct Diag;

impl Cost for Diag {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        1
    }
    fn stage(&self, x: &[f64], u: &[f64]) -> f64 {
        10.0 * x[0] * x[0] + 0.1 * x[1] * x[1] + 0.01 * u[0] * u[0]
    }
    fn terminal(&self, x: &[f64]) -> f64 {
        10.0 * x[0] * x[0] + x[1] * x[1]
    }
    fn stage_derivatives(&self, x: &[f64], u: &[f64], d: &mut CostDerivatives) -> bool {
        d.lx.copy_from_slice(&[20.0 * x[0], 0.2 * x[1]]);
        d.lu[0] = 0.02 * u[0];
        d.lxx.copy_from_slice(&[20.0, 0.0, 0.0, 0.2]);
        d.luu[0] = 0.02;
        d.lux.fill(0.0);
        true
    }
    fn terminal_derivatives(&self, x: &[f64], d: &mut CostDerivatives) -> bool {
        d.lx.copy_from_slice(&[20.0 * x[0], 2.0 * x[1]]);
        d.lxx.copy_from_slice(&[20.0, 0.0, 0.0, 2.0]);
        true
    }
}

fn steady_state_allocations(c: &mut dyn Controller, model: &dyn Model, x0: &[f64]) -> usize {
    static POOL: std::sync::OnceLock<rayon::ThreadPool> = std::sync::OnceLock::new();
    let pool = POOL.get_or_init(|| {
        // One worker: with two, a steal under load now and then makes rayon's scheduler
        // allocate once (seen about one run in five on a loaded machine), which is the
        // scheduler's, not the optimizer's; one worker runs the same splits deterministically.
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .start_handler(|_| COUNTED.with(|c| c.set(true)))
            .build()
            .unwrap()
    });
    pool.install(|| steps_allocations(c, model, x0))
}

/// Allocations in 30 control steps after 5 of warm-up, from the model state of `x0` at rest,
/// the plant being the model itself (stepped in a workspace made before counting).
fn steps_allocations(c: &mut dyn Controller, model: &dyn Model, x0: &[f64]) -> usize {
    let system = model.system();
    let rest: Vec<f64> = x0.iter().chain(x0).copied().collect();
    let traj = Trajectory::new(system, rest, vec![0.0; 2 * system.m()]).unwrap();
    let d = model.state_dim();
    let (mut z, mut next) = (vec![0.0; d], vec![0.0; d]);
    model.state_at(&traj, 0, &mut z);
    let mut u = vec![0.0; system.m()];
    let mut work = Workspace::new(model, 1);
    let mut step = |c: &mut dyn Controller| {
        let s = c.control(&z, &mut u);
        assert_eq!(s.status, SolveStatus::Solved);
        model.predict_with(&z, &u, &mut next, work.as_mut_slice());
        std::mem::swap(&mut z, &mut next);
    };
    for _ in 0..5 {
        step(c);
    }
    let before = allocations();
    for _ in 0..30 {
        step(c);
    }
    allocations() - before
}

#[test]
fn the_counter_counts() {
    let _serial = serial();
    let before = allocations();
    let v = std::hint::black_box(vec![1.0; 10]);
    assert_eq!(allocations() - before, 1);
    drop(v);
}

#[test]
fn lqr_steps_do_not_allocate() {
    let _serial = serial();
    use mpcfolio_core::control::cost::QuadraticCost;
    let model = common::models::Linear::double_integrator(0.05, [0.0, 0.1]);
    let cost = QuadraticCost::diagonal(&[1.0, 1.0], &[0.1], &[1.0, 1.0], &[1.0, 0.0]).unwrap();
    let ocp = Ocp::new(Arc::new(cost), vec![(-4.0, 4.0)], None, 0.05).unwrap();
    let lqr = mpcfolio_optimizers::lqr::Lqr;
    let mut c = lqr
        .build_checked(
            &lqr.space().default_configuration(),
            Arc::new(common::models::Linear::double_integrator(0.05, [0.0, 0.1])),
            ocp,
            0,
        )
        .unwrap();
    assert_eq!(steady_state_allocations(c.as_mut(), &model, &[2.5, 0.0]), 0);
}

#[test]
fn control_steps_do_not_allocate() {
    let _serial = serial();
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    // A hand-written cost (the trait's general path) and the core's quadratic cost (whose
    // `stage` allocates; the optimizers evaluate it through their own allocation-free path).
    let quadratic = mpcfolio_core::control::cost::QuadraticCost::diagonal(
        &[10.0, 0.1],
        &[0.01],
        &[10.0, 1.0],
        &[0.0, 0.0],
    )
    .unwrap();
    for ocp in [
        Ocp::new(Arc::new(Diag), vec![(-4.0, 4.0)], None, 0.05).unwrap(),
        Ocp::new(Arc::new(quadratic), vec![(-4.0, 4.0)], None, 0.05).unwrap(),
    ] {
        type Case = (Box<dyn OptimizerClass>, Vec<(&'static str, Value)>);
        let cases: Vec<Case> = vec![
            (Box::new(mpcfolio_optimizers::ilqr::Ilqr), vec![]),
            (
                Box::new(mpcfolio_optimizers::ilqr::Ilqr),
                vec![("frequency", Value::Int(3))],
            ),
            (Box::new(mpcfolio_optimizers::mppi::Mppi), vec![]),
            (Box::new(mpcfolio_optimizers::cem::Cem), vec![]),
            (Box::new(mpcfolio_optimizers::zero::Zero), vec![]),
        ];
        for (class, changes) in cases {
            let mut cfg = class.space().default_configuration();
            for (k, v) in changes {
                cfg.insert(k, v);
            }
            let mut c = class
                .build_checked(&cfg, model.clone(), ocp.clone(), 0)
                .unwrap();
            let n = steady_state_allocations(c.as_mut(), model.as_ref(), &[2.5, 0.0]);
            assert_eq!(
                n,
                0,
                "{}: {n} allocations in 30 control steps",
                class.name()
            );
        }
    }
}

#[test]
fn control_steps_with_fitted_models_do_not_allocate() {
    // iLQR (analytic or finite-difference Jacobians), MPPI and CEM (batched f32 rollouts)
    // planning with ARX, SINDy and MLP models fitted on cart-pole data.
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
    let spec = GenerateSpec {
        trajectories: 20,
        steps: 100,
        seed: 3,
        input: Default::default(),
        on_unstable: Default::default(),
    };
    let bench = common::cartpole();
    let data = generate(bench.as_ref(), &spec, &|| {}).unwrap().dataset;
    let mlp = mpcfolio_sysid::mlp::MlpClass::mlp().with_epochs(3);
    let classes: Vec<&dyn ModelClass> = vec![
        &mpcfolio_sysid::arx::Arx,
        &mpcfolio_sysid::sindy::Sindy,
        &mlp,
    ];
    let models: Vec<Arc<dyn Model>> = classes
        .iter()
        .map(|class| {
            let config = class.space().default_configuration();
            Arc::from(class.fit_checked(&data, &config, 0).unwrap())
        })
        .collect();
    let _serial = serial();
    let cost = mpcfolio_core::control::cost::QuadraticCost::diagonal(
        &[1.0, 10.0, 0.1, 0.1],
        &[0.01],
        &[1.0, 10.0, 0.1, 0.1],
        &[0.0, std::f64::consts::PI, 0.0, 0.0],
    )
    .unwrap();
    let ocp = Ocp::new(Arc::new(cost), vec![(-20.0, 20.0)], None, 0.05).unwrap();
    let optimizers: Vec<Box<dyn OptimizerClass>> = vec![
        Box::new(mpcfolio_optimizers::ilqr::Ilqr),
        Box::new(mpcfolio_optimizers::mppi::Mppi),
        Box::new(mpcfolio_optimizers::cem::Cem),
    ];
    for (class, model) in classes.iter().zip(&models) {
        for optimizer in &optimizers {
            let cfg = optimizer.space().default_configuration();
            let mut c = optimizer
                .build_checked(&cfg, model.clone(), ocp.clone(), 0)
                .unwrap();
            let n = steady_state_allocations(c.as_mut(), model.as_ref(), &[0.0, 0.3, 0.0, 0.0]);
            assert_eq!(
                n,
                0,
                "{} with {}: {n} allocations in 30 control steps",
                optimizer.name(),
                class.name()
            );
        }
    }
}

#[test]
fn direct_transcription_allocates_only_inside_clarabel() {
    // One Clarabel solver per controller, updated in place: ours allocate nothing per step;
    // Clarabel's `solve` allocates once per call (measured on Clarabel 0.11), so a step
    // allocates at most once per QP it solves — with and without state bounds.
    use mpcfolio_optimizers::dt::{DtController, DtSettings};
    let _serial = serial();
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    for bounds in [None, Some(vec![(-3.0, 3.0), (-8.0, 8.0)])] {
        let ocp = Ocp::new(Arc::new(Diag), vec![(-4.0, 4.0)], bounds, 0.05).unwrap();
        let mut c = DtController::new(
            DtSettings {
                horizon: 10,
                iterations: 3,
            },
            model.clone(),
            ocp,
        )
        .unwrap();
        let mut z = [2.5, 0.0];
        let mut next = [0.0; 2];
        let mut u = [0.0];
        for _ in 0..5 {
            c.control(&z, &mut u);
            model.predict_batch(&z, &u, &mut next);
            z = next;
        }
        let before = allocations();
        let mut qps = 0;
        for step in 0..30 {
            let s = c.control(&z, &mut u);
            assert_eq!(s.status, SolveStatus::Solved, "step {step}");
            qps += c.last_solve().iterations;
            model.predict_batch(&z, &u, &mut next);
            z = next;
        }
        let n = allocations() - before;
        println!("DirectTranscription: {n} allocations in 30 steps, {qps} QPs");
        assert!(n <= qps, "{n} allocations for {qps} QPs");
    }
}
