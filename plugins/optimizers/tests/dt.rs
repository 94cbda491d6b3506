//! Direct transcription: the same first control as finite-horizon LQR on a linear model with a
//! quadratic cost, state and control bounds enforced in closed loop, QP failures reported as
//! Fallback or Failed, and a swing-up attempt on the true cart-pole.

mod common;

use common::models::Linear;
use common::*;
use mpcfolio_core::control::cost::QuadraticCost;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{Controller, Model, OptimizerClass, SolveStatus};
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::dt::DirectTranscription;
use mpcfolio_optimizers::lqr::{self, Horizon, Lqr};
use std::sync::Arc;

const DT: f64 = 0.1;

fn problem(bounds: Vec<(f64, f64)>, state_bounds: Option<Vec<(f64, f64)>>) -> Ocp {
    let cost = QuadraticCost::diagonal(&[10.0, 1.0], &[0.2], &[20.0, 2.0], &[0.0, 0.0]).unwrap();
    Ocp::new(Arc::new(cost), bounds, state_bounds, DT).unwrap()
}

fn dt_controller(h: i64, iterations: i64, ocp: Ocp) -> Box<dyn Controller> {
    let model: Arc<dyn Model> = Arc::new(Linear::double_integrator(DT, [0.0, 0.0]));
    let cfg = config(
        &DirectTranscription,
        &[
            ("horizon", Value::Int(h)),
            ("iterations", Value::Int(iterations)),
        ],
    );
    DirectTranscription
        .build_checked(&cfg, model, ocp, 0)
        .unwrap()
}

/// A closed loop on the model itself from z_0; the states visited (including z_0) and the
/// controls applied. Every step must be solved.
fn closed_loop(c: &mut dyn Controller, z0: [f64; 2], steps: usize) -> (Vec<[f64; 2]>, Vec<f64>) {
    let model = Linear::double_integrator(DT, [0.0, 0.0]);
    let mut z = z0.to_vec();
    let mut next = vec![0.0; 2];
    let mut u = vec![0.0];
    let (mut zs, mut us) = (vec![z0], Vec::new());
    for k in 0..steps {
        let step = c.control(&z, &mut u);
        assert_eq!(step.status, SolveStatus::Solved, "step {k} at {z:?}");
        us.push(u[0]);
        model.predict_batch(&z, &u, &mut next);
        z.copy_from_slice(&next);
        zs.push([z[0], z[1]]);
    }
    (zs, us)
}

#[test]
fn first_control_matches_finite_horizon_lqr() {
    let unbounded = vec![(f64::NEG_INFINITY, f64::INFINITY)];
    let model = Linear::double_integrator(DT, [0.0, 0.0]);
    for h in [1, 5, 10, 30] {
        let sol = lqr::solve(
            &model,
            &problem(unbounded.clone(), None),
            Horizon::Finite(h),
        )
        .unwrap();
        let mut c = dt_controller(h as i64, 5, problem(unbounded.clone(), None));
        // A few states, each solved cold and warm (the loop keeps the controller's plan).
        for z in [[1.0, 0.0], [-0.7, 0.4], [2.0, -1.5], [0.05, 0.02]] {
            let expected = -(sol.gain[0] * z[0] + sol.gain[1] * z[1] + sol.gain[2]);
            let mut u = [0.0];
            let step = c.control(&z, &mut u);
            assert_eq!(step.status, SolveStatus::Solved);
            assert!(step.iterations >= 1);
            assert!(
                (u[0] - expected).abs() < 1e-6,
                "H {h}, z {z:?}: DT {} vs LQR {expected}",
                u[0]
            );
        }
    }
    // The LQR controller itself agrees, through the optimizer interface.
    let cfg = config(&Lqr, &[("horizon", Value::Int(10))]);
    let mut l = Lqr
        .build_checked(&cfg, Arc::new(model), problem(unbounded.clone(), None), 0)
        .unwrap();
    let mut c = dt_controller(10, 5, problem(unbounded, None));
    let (mut ul, mut ud) = ([0.0], [0.0]);
    l.control(&[1.0, 0.3], &mut ul);
    c.control(&[1.0, 0.3], &mut ud);
    assert!((ul[0] - ud[0]).abs() < 1e-6, "{ul:?} vs {ud:?}");
}

#[test]
fn enforces_a_velocity_bound_that_lqr_violates() {
    let bounds = vec![(-5.0, 5.0)];
    let z0 = [-2.0, 0.0];
    let vmax = 0.5;
    // LQR (H 10) from −2 to 0 overshoots the velocity bound.
    let model: Arc<dyn Model> = Arc::new(Linear::double_integrator(DT, [0.0, 0.0]));
    let cfg = config(&Lqr, &[("horizon", Value::Int(10))]);
    let mut l = Lqr
        .build_checked(&cfg, model, problem(bounds.clone(), None), 0)
        .unwrap();
    let (lz, _) = closed_loop(l.as_mut(), z0, 80);
    let lqr_vmax = lz.iter().map(|z| z[1]).fold(f64::MIN, f64::max);
    assert!(lqr_vmax > vmax + 0.1, "LQR peaks at {lqr_vmax}");

    let state_bounds = Some(vec![(f64::NEG_INFINITY, f64::INFINITY), (-10.0, vmax)]);
    let mut c = dt_controller(10, 5, problem(bounds, state_bounds));
    let (zs, us) = closed_loop(c.as_mut(), z0, 80);
    let dt_vmax = zs.iter().map(|z| z[1]).fold(f64::MIN, f64::max);
    println!("velocity peak: LQR {lqr_vmax:.3}, DT {dt_vmax:.6}");
    assert!(dt_vmax <= vmax + 1e-6, "DT peaks at {dt_vmax}");
    assert!(dt_vmax > vmax - 0.05, "the bound is active: {dt_vmax}");
    assert!(us.iter().all(|u| (-5.0..=5.0).contains(u)));
    // And it still gets there.
    let last = zs.last().unwrap();
    assert!(last[0].abs() < 0.05 && last[1].abs() < 0.05, "{last:?}");
}

#[test]
fn respects_control_bounds() {
    let bounds = vec![(-0.3, 0.2)];
    let mut c = dt_controller(10, 5, problem(bounds, None));
    let (zs, us) = closed_loop(c.as_mut(), [3.0, 1.0], 60);
    assert!(
        us.iter().all(|u| (-0.3..=0.2).contains(u)),
        "{:?}",
        us.iter()
            .fold((f64::MAX, f64::MIN), |(a, b), u| (a.min(*u), b.max(*u)))
    );
    // The lower bound is reached (the unconstrained answer wants far more braking); the
    // interior-point QP solution sits within its tolerance of it.
    assert!(us.iter().any(|u| *u < -0.3 + 1e-6));
    assert!(zs.iter().all(|z| z.iter().all(|v| v.is_finite())));
}

#[test]
fn an_infeasible_qp_falls_back_or_fails_without_panicking() {
    // Position bounded below by −1: at velocity −5 with |u| ≤ 1 it cannot stop in time.
    let bounds = vec![(-1.0, 1.0)];
    let state_bounds = Some(vec![(-1.0, 10.0), (-10.0, 10.0)]);
    let mut c = dt_controller(10, 5, problem(bounds.clone(), state_bounds.clone()));
    let mut u = [0.0];
    // No plan yet: Failed.
    let step = c.control(&[0.0, -5.0], &mut u);
    assert!(matches!(step.status, SolveStatus::Failed(_)), "{step:?}");
    assert!((-1.0..=1.0).contains(&u[0]));
    // A feasible solve, then an infeasible state: the previous plan's next control.
    let step = c.control(&[0.0, 0.0], &mut u);
    assert_eq!(step.status, SolveStatus::Solved);
    let step = c.control(&[0.0, -5.0], &mut u);
    match &step.status {
        SolveStatus::Fallback(reason) => assert!(reason.contains("QP"), "{reason}"),
        other => panic!("expected a Fallback, got {other:?}"),
    }
    assert_eq!(step.iterations, 0);
    assert!((-1.0..=1.0).contains(&u[0]));
    // Contradictory bounds (lower > upper) on every step: Fallback until the plan runs out,
    // then Failed.
    let contradictory = Some(vec![(1.0, -1.0), (-10.0, 10.0)]);
    let mut c = dt_controller(3, 5, problem(bounds, contradictory));
    let mut statuses = Vec::new();
    for _ in 0..3 {
        statuses.push(c.control(&[0.0, 0.0], &mut u).status);
    }
    assert!(statuses.iter().all(|s| matches!(s, SolveStatus::Failed(_))));
    // Reset forgets the plan: a feasible problem after a reset is solved cold.
    let mut c = dt_controller(5, 5, problem(vec![(-1.0, 1.0)], state_bounds));
    assert_eq!(c.control(&[0.0, 0.0], &mut u).status, SolveStatus::Solved);
    c.reset();
    assert_eq!(c.control(&[0.5, 0.0], &mut u).status, SolveStatus::Solved);
}

#[test]
fn non_finite_states_are_refused_cleanly() {
    let mut c = dt_controller(5, 3, problem(vec![(-1.0, 1.0)], None));
    let mut u = [0.0];
    let step = c.control(&[f64::NAN, 0.0], &mut u);
    assert!(matches!(step.status, SolveStatus::Failed(_)), "{step:?}");
    assert_eq!(u[0], 0.0);
}

#[test]
fn cartpole_swing_up_attempt() {
    // The true dynamics, the paper's cost.
    let bench = cartpole();
    let model = true_model(&bench);
    for (h, iterations) in [(10, 5), (25, 5), (25, 20), (30, 20)] {
        let cfg = config(
            &DirectTranscription,
            &[
                ("horizon", Value::Int(h)),
                ("iterations", Value::Int(iterations)),
            ],
        );
        let mut c = DirectTranscription
            .build_checked(&cfg, model.clone(), cartpole_ocp(paper_cost()), 0)
            .unwrap();
        let r = run_cartpole(&bench, model.as_ref(), c.as_mut());
        println!(
            "DirectTranscription (H {h}, {iterations} iterations): {}",
            summary(&r)
        );
        assert!(within_bounds(&r, -20.0, 20.0));
        // With a long enough horizon and enough SQP iterations it swings up (2.40 s and
        // 2.20 s when written; H 10 or 5 iterations do not).
        if iterations == 20 {
            assert!(r.score < 3.0, "H {h}: {}", summary(&r));
        }
    }
}
