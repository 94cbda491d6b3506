//! Shared test fixtures: the analytic cart-pole, the paper's cost, closed loops.
#![allow(dead_code)]

pub mod models;

use mpcfolio_core::control::closed_loop::{self, Episode, Rollout, SimulatorPlant, TrueDynamics};
use mpcfolio_core::control::cost::QuadraticCost;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{Benchmark, Controller, Model, OptimizerClass};
use mpcfolio_core::space::{Configuration, Value};
use std::sync::Arc;

pub fn cartpole() -> Arc<dyn Benchmark> {
    let b = mpcfolio_benchmarks::analytic::all()
        .into_iter()
        .find(|b| b.name() == "cartpole-swingup")
        .expect("cart-pole is built in");
    Arc::new(b)
}

/// The paper's fixed cost (reference.md §6), state order θ, ω, x, ẋ; goal 0.
pub fn paper_cost() -> QuadraticCost {
    QuadraticCost::diagonal(
        &[47.4, 0.128, 2.32, 0.041],
        &[0.0206],
        &[3.82, 1.52, 47.6, 7.24],
        &[0.0; 4],
    )
    .unwrap()
}

pub fn cartpole_ocp(cost: QuadraticCost) -> Ocp {
    Ocp::new(Arc::new(cost), vec![(-20.0, 20.0)], None, 0.05).unwrap()
}

pub fn true_model(bench: &Arc<dyn Benchmark>) -> Arc<dyn Model> {
    Arc::new(TrueDynamics::new(bench.clone()).unwrap())
}

/// The class's default configuration with some values changed.
pub fn config(class: &dyn OptimizerClass, changes: &[(&str, Value)]) -> Configuration {
    let mut c = class.space().default_configuration();
    let space = class.space();
    for (name, value) in changes {
        c.insert(*name, value.clone());
    }
    // Drop what the changes made inactive, add defaults for what they activated.
    for hp in space.hyperparameters() {
        let name = hp.name();
        if !space.is_active(&c, name) {
            c.remove(name);
        } else if !c.contains(name) {
            c.insert(name.to_string(), hp.default_value());
        }
    }
    space.validate(&c).expect("a valid configuration");
    c
}

/// A closed loop of the controller on the true cart-pole for its task.
pub fn run_cartpole(
    bench: &Arc<dyn Benchmark>,
    model: &dyn Model,
    controller: &mut dyn Controller,
) -> Rollout {
    let sim = bench.simulator().unwrap();
    let mut plant = SimulatorPlant::new(sim.system().clone(), sim.session().unwrap());
    let task = bench.task();
    closed_loop::run(
        &mut plant,
        controller,
        Episode {
            task: &task,
            model,
            state_bounds: None,
            reward: None,
            deadline: None,
        },
    )
    .unwrap()
}

pub fn within_bounds(rollout: &Rollout, lo: f64, hi: f64) -> bool {
    rollout.controls.iter().all(|u| (lo..=hi).contains(u))
}

/// The final state and when the state last left the task's threshold box.
pub fn summary(rollout: &Rollout) -> String {
    let n = 4;
    let last = &rollout.states[rollout.states.len() - n..];
    format!(
        "score {:.2}, termination {:?}, final state {:?}, mean solve {:.2} ms",
        rollout.score,
        rollout.termination,
        last.iter()
            .map(|v| (v * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>(),
        rollout.mean_solve_seconds() * 1e3
    )
}
