//! The plugin-author kit's conformance checks. The checks themselves live in the core
//! (`mpcfolio_core::plugin::conformance`), so built-ins run the same ones; this module adds
//! what a plugin author needs around them: a small dataset, and the plugin as the host will
//! see it, through its FFI objects, without building a library first.

pub use mpcfolio_core::plugin::conformance::*;

use crate::export::{
    export_benchmark, export_model_class, export_optimizer, export_simulator_class,
};
use crate::import::{DynBenchmark, DynModelClass, DynOptimizer, DynSimulatorClass, Origin};
use mpcfolio_core::data::{Dataset, Provenance, System, Trajectory};
use mpcfolio_core::plugin::{Benchmark, ModelClass, OptimizerClass, SimulatorClass};
use rand_chacha::rand_core::RngCore;
use std::sync::Arc;

fn origin() -> Arc<Origin> {
    Arc::new(Origin::new("(in-process FFI round trip)"))
}

/// `class` exported and imported again in this process: every call crosses the FFI types.
pub fn through_ffi(class: Arc<dyn ModelClass>) -> Arc<dyn ModelClass> {
    Arc::new(DynModelClass::new(export_model_class(class), origin()).expect("own export loads"))
}

pub fn optimizer_through_ffi(class: Arc<dyn OptimizerClass>) -> Arc<dyn OptimizerClass> {
    Arc::new(DynOptimizer::new(export_optimizer(class), origin()).expect("own export loads"))
}

pub fn simulator_through_ffi(class: Arc<dyn SimulatorClass>) -> Arc<dyn SimulatorClass> {
    Arc::new(
        DynSimulatorClass::new(export_simulator_class(class), origin()).expect("own export loads"),
    )
}

pub fn benchmark_through_ffi(
    bench: Arc<dyn Benchmark>,
) -> mpcfolio_core::Result<Arc<dyn Benchmark>> {
    Ok(Arc::new(DynBenchmark::new(
        export_benchmark(bench, "0"),
        origin(),
    )?))
}

/// Eight trajectories of 40 steps of a damped oscillator x⁺ = A·x + B·u with uniform random
/// controls in [−1, 1] (2 states, 1 control, dt 0.05), deterministic in `seed`.
pub fn data_of_linear_system(seed: u64) -> Dataset {
    let system = System::new(&["position", "velocity"], &["force"], 0.05).expect("valid system");
    let mut rng = mpcfolio_core::rng::seeded(seed);
    let mut uniform = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
    let trajectories = (0..8)
        .map(|_| {
            let mut x = [uniform(), uniform()];
            let (mut states, mut controls) = (Vec::new(), Vec::new());
            for _ in 0..40 {
                let u = uniform();
                states.extend_from_slice(&x);
                controls.push(u);
                x = [x[0] + 0.05 * x[1], x[1] + 0.05 * (-x[0] - 0.2 * x[1] + u)];
            }
            Trajectory::new(&system, states, controls).expect("consistent shapes")
        })
        .collect();
    Dataset::new(system, trajectories, Provenance::default()).expect("finite data")
}
