//! Steps per second of data generation for each URDF robot on Rapier, one thread and two.
//!   cargo bench -p mpcfolio-benchmarks --bench urdf_rate
//! (The raw-Rapier peer on plain chains is `cargo bench -p mpcfolio-sim-rapier --bench
//! rapier_rate`.)

use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::urdf_robots;
use mpcfolio_core::plugin::Benchmark;
use std::time::Instant;

const TRAJECTORIES: usize = 100;
const STEPS: usize = 200;
const REPEATS: usize = 3;

fn rate(b: &dyn Benchmark, threads: usize) -> f64 {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let spec = GenerateSpec {
        trajectories: TRAJECTORIES,
        steps: STEPS,
        seed: 100,
        input: InputKind::Uniform,
        on_unstable: OnUnstable::Truncate,
    };
    (0..REPEATS)
        .map(|_| {
            let t0 = Instant::now();
            let g = pool.install(|| generate(b, &spec, &|| {})).unwrap();
            let rows: usize = g.dataset.trajectories().iter().map(|t| t.len() - 1).sum();
            rows as f64 / t0.elapsed().as_secs_f64()
        })
        .fold(0.0, f64::max)
}

fn main() {
    println!(
        "{TRAJECTORIES} trajectories × {STEPS} steps, best of {REPEATS}; env steps per second\n"
    );
    println!("| robot | links | substeps | 1 thread | Rapier steps/s | 2 threads | 2 vs 1 |");
    println!("|---|---|---|---|---|---|---|");
    for robot in &urdf_robots::URDF_ROBOTS {
        let b = urdf_robots::benchmark(robot, &urdf_robots::UrdfVariant::Stock).unwrap();
        let sim = b.rapier().unwrap();
        let links = sim.link_names().count() - 1;
        let substeps = sim.options().substeps;
        let one = rate(&b, 1);
        let two = rate(&b, 2);
        println!(
            "| {} | {links} | {substeps} | {one:.0} | {:.0} | {two:.0} | {:.2} |",
            robot.name,
            one * substeps as f64,
            two / one
        );
        println!(
            "{}",
            serde_json::json!({"robot": robot.name, "links": links, "substeps": substeps,
                "env_steps_1": one, "env_steps_2": two})
        );
    }
}
