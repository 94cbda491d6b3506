//! Swing-up proofs on the analytic cart-pole (task: from θ = 3.1, 200 steps of 0.05 s, score =
//! seconds with max(|θ|, |ω|, |x|) > 0.2, lower is better) with the true dynamics as the
//! planning model and the paper's fixed quadratic cost.

mod common;

use common::*;
use mpcfolio_core::control::closed_loop::{Rollout, Termination};
use mpcfolio_core::plugin::OptimizerClass;
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::{cem::Cem, ilqr::Ilqr, mppi::Mppi};

/// The longest run of consecutive steps inside the task's box, in seconds.
fn longest_inside(r: &Rollout) -> f64 {
    let (mut best, mut run) = (0, 0);
    for x in r.states.chunks(4) {
        if x[0].abs() <= 0.2 && x[1].abs() <= 0.2 && x[2].abs() <= 0.2 {
            run += 1;
            best = best.max(run);
        } else {
            run = 0;
        }
    }
    best as f64 * 0.05
}

fn run(class: &dyn OptimizerClass, changes: &[(&str, Value)], seed: u64) -> Rollout {
    let bench = cartpole();
    let model = true_model(&bench);
    let cfg = config(class, changes);
    let mut c = class
        .build_checked(&cfg, model.clone(), cartpole_ocp(paper_cost()), seed)
        .unwrap();
    let r = run_cartpole(&bench, model.as_ref(), c.as_mut());
    assert_eq!(r.termination, Termination::Steps);
    assert!(within_bounds(&r, -20.0, 20.0));
    r
}

#[test]
fn ilqr_swings_up_with_the_papers_cost() {
    // The paper's fixed iLQR: horizon 25, frequency 1, max_iter 20.
    let r = run(
        &Ilqr,
        &[
            ("horizon", Value::Int(25)),
            ("frequency", Value::Int(1)),
            ("max_iter", Value::Int(20)),
        ],
        0,
    );
    println!(
        "iLQR (H 25): {}, longest inside {:.2} s",
        summary(&r),
        longest_inside(&r)
    );
    assert!(r.score < 3.0, "{}", summary(&r));
    // Up and staying up, with the cart back at the origin.
    let last = &r.states[r.states.len() - 4..];
    assert!(last.iter().all(|v| v.abs() < 0.01), "{last:?}");
    assert!(longest_inside(&r) > 7.0);
    // The default horizon (20) swings up too, later.
    let r = run(&Ilqr, &[], 0);
    println!("iLQR (defaults, H 20): {}", summary(&r));
    assert!(r.score < 8.0, "{}", summary(&r));
}

#[test]
fn mppi_swings_up() {
    // 1000 paths, horizon 20; σ = 0.3 of the half-width (std 6 m/s²).
    let mut scores = Vec::new();
    for seed in 0..2 {
        let r = run(
            &Mppi,
            &[
                ("num_path", Value::Int(1000)),
                ("horizon", Value::Int(20)),
                ("sigma", Value::Float(0.3)),
            ],
            seed,
        );
        println!(
            "MPPI (1000 paths, H 20, σ 0.3) seed {seed}: {}, longest inside {:.2} s",
            summary(&r),
            longest_inside(&r)
        );
        assert!(longest_inside(&r) > 1.0);
        scores.push(r.score);
    }
    assert!(scores.iter().all(|s| *s < 6.0), "{scores:?}");
    // The default σ = 1 explores too wildly to hold the pole still for long.
    let r = run(&Mppi, &[("num_path", Value::Int(1000))], 0);
    println!("MPPI (1000 paths, defaults): {}", summary(&r));
    assert!(r.score < 9.0, "{}", summary(&r));
}

#[test]
fn cem_swings_up() {
    let r = run(
        &Cem,
        &[
            ("horizon", Value::Int(30)),
            ("population", Value::Int(1000)),
            ("iterations", Value::Int(5)),
            ("init_std", Value::Float(0.1)),
        ],
        0,
    );
    println!(
        "CEM (H 30, 1000 × 5, std 0.1): {}, longest inside {:.2} s",
        summary(&r),
        longest_inside(&r)
    );
    assert!(r.score < 6.0, "{}", summary(&r));
    assert!(longest_inside(&r) > 0.5);
    let r = run(&Cem, &[], 0);
    println!("CEM (defaults): {}", summary(&r));
}

#[test]
fn ilqr_swings_up_planning_with_a_trained_mlp() {
    // The paper's experiment in miniature: AutoMPC's default MLP (2 × 128 relu), trained for
    // 50 epochs on 100 random-input trajectories, as iLQR's model; scored on the true dynamics.
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
    use mpcfolio_core::plugin::{Model, ModelClass};
    use std::sync::Arc;
    let bench = cartpole();
    let spec = GenerateSpec {
        trajectories: 100,
        steps: 200,
        seed: 0,
        input: Default::default(),
        on_unstable: Default::default(),
    };
    let data = generate(bench.as_ref(), &spec, &|| {}).unwrap().dataset;
    let class = mpcfolio_sysid::mlp::MlpClass::mlp().with_epochs(50);
    let model: Arc<dyn Model> = Arc::from(
        class
            .fit_checked(&data, &class.space().default_configuration(), 0)
            .unwrap(),
    );
    let cfg = config(&Ilqr, &[("horizon", Value::Int(25))]);
    let mut c = Ilqr
        .build_checked(&cfg, model.clone(), cartpole_ocp(paper_cost()), 0)
        .unwrap();
    let r = run_cartpole(&bench, model.as_ref(), c.as_mut());
    println!(
        "iLQR (H 25) on a trained MLP: {}, longest inside {:.2} s",
        summary(&r),
        longest_inside(&r)
    );
    assert!(within_bounds(&r, -20.0, 20.0));
    assert!(r.score < 5.0, "{}", summary(&r));
    assert!(longest_inside(&r) > 4.0);
}
