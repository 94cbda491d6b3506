//! LQR against hand-solved and independently iterated Riccati solutions, closed loops to a
//! goal with an affine term, and its refusals.

mod common;

use common::models::Linear;
use common::*;
use mpcfolio_core::control::cost::{QuadraticCost, ThresholdCost};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{Model, OptimizerClass, SolveStatus};
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::lqr::{self, Horizon, Lqr};
use nalgebra::DMatrix;
use std::sync::Arc;

fn ocp(q: &[f64], r: &[f64], f: &[f64], goal: &[f64], bounds: Vec<(f64, f64)>, dt: f64) -> Ocp {
    let cost = QuadraticCost::diagonal(q, r, f, goal).unwrap();
    Ocp::new(Arc::new(cost), bounds, None, dt).unwrap()
}

/// The standard-form Riccati step P' = Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA and its gain.
fn riccati(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let g = r + b.transpose() * p * b;
    let k = g.try_inverse().unwrap() * b.transpose() * p * a;
    let next = q + a.transpose() * p * a - a.transpose() * p * b * &k;
    (k, next)
}

#[test]
fn scalar_dare_matches_the_closed_form() {
    // x⁺ = a x + b u, cost per unit time q x² + r u², dt = 1.
    let (a, b, q, r) = (1.2, 0.5, 2.0, 0.3);
    let model = Linear::new(vec![a], vec![b], vec![0.0], 1.0);
    let problem = ocp(&[q], &[r], &[0.0], &[0.0], vec![(-1e9, 1e9)], 1.0);
    let sol = lqr::solve(&model, &problem, Horizon::Infinite).unwrap();
    // b²P² + (r − q b² − a² r) P − q r = 0, positive root.
    let lin = r - q * b * b - a * a * r;
    let p = (-lin + (lin * lin + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
    let k = a * b * p / (r + b * b * p);
    assert!(
        (sol.value[0] - p).abs() < 1e-9 * p,
        "{} vs {p}",
        sol.value[0]
    );
    assert!((sol.gain[0] - k).abs() < 1e-9, "{} vs {k}", sol.gain[0]);
    assert!(sol.gain[1].abs() < 1e-12, "no offset without goal or drift");
    // The controller applies u = −K z.
    let cfg = config(&Lqr, &[("finite_horizon", Value::from("false"))]);
    let mut c = Lqr
        .build_checked(&cfg, Arc::new(model), problem, 0)
        .unwrap();
    let mut u = [0.0];
    assert_eq!(c.control(&[2.0], &mut u).status, SolveStatus::Solved);
    assert!((u[0] + 2.0 * k).abs() < 1e-9);
}

#[test]
fn double_integrator_dare_matches_iterated_riccati() {
    let dt = 0.1;
    let model = Linear::double_integrator(dt, [0.0, 0.0]);
    let problem = ocp(
        &[1.0, 0.5],
        &[0.2],
        &[0.0, 0.0],
        &[0.0, 0.0],
        vec![(-1e9, 1e9)],
        dt,
    );
    let sol = lqr::solve(&model, &problem, Horizon::Infinite).unwrap();
    let a = DMatrix::from_row_slice(2, 2, &model.a);
    let b = DMatrix::from_row_slice(2, 1, &model.b);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![dt * 1.0, dt * 0.5]));
    let r = DMatrix::from_element(1, 1, dt * 0.2);
    let mut p = q.clone();
    let mut k = DMatrix::zeros(1, 2);
    for _ in 0..20_000 {
        (k, p) = riccati(&a, &b, &q, &r, &p);
    }
    for j in 0..2 {
        assert!(
            (sol.gain[j] - k[(0, j)]).abs() < 1e-8,
            "{:?} vs {k}",
            sol.gain
        );
        for i in 0..2 {
            assert!((sol.value[i * 3 + j] - p[(i, j)]).abs() < 1e-8 * p.amax());
        }
    }
    // The fixed point satisfies the DARE.
    let ps = DMatrix::from_fn(2, 2, |i, j| sol.value[i * 3 + j]);
    let (_, residual) = riccati(&a, &b, &q, &r, &ps);
    assert!((residual - &ps).amax() < 1e-9 * ps.amax());
    // The closed loop is stable.
    let kk = DMatrix::from_row_slice(1, 2, &sol.gain[..2]);
    let acl = &a - &b * kk;
    let eig = acl.complex_eigenvalues();
    assert!(eig.iter().all(|e| e.norm() < 1.0), "{eig}");
}

#[test]
fn finite_horizon_matches_backward_recursion() {
    let dt = 0.05;
    let model = Linear::double_integrator(dt, [0.0, 0.0]);
    let problem = ocp(
        &[3.0, 0.1],
        &[0.05],
        &[10.0, 1.0],
        &[0.0, 0.0],
        vec![(-1e9, 1e9)],
        dt,
    );
    let a = DMatrix::from_row_slice(2, 2, &model.a);
    let b = DMatrix::from_row_slice(2, 1, &model.b);
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![dt * 3.0, dt * 0.1]));
    let r = DMatrix::from_element(1, 1, dt * 0.05);
    for h in [1, 7, 40] {
        let sol = lqr::solve(&model, &problem, Horizon::Finite(h)).unwrap();
        let mut p = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![10.0, 1.0]));
        let mut k = DMatrix::zeros(1, 2);
        for _ in 0..h {
            (k, p) = riccati(&a, &b, &q, &r, &p);
        }
        for j in 0..2 {
            assert!(
                (sol.gain[j] - k[(0, j)]).abs() < 1e-9,
                "H {h}: {:?} vs {k}",
                sol.gain
            );
        }
        assert_eq!(sol.iterations, h);
    }
}

/// Closed loop on the model itself to a goal that needs a steady control against a drift.
fn closed_loop(
    model: &Linear,
    c: &mut dyn mpcfolio_core::plugin::Controller,
    steps: usize,
) -> (Vec<f64>, Vec<f64>) {
    let mut z = vec![0.0, 0.0];
    let mut next = vec![0.0; 2];
    let mut u = vec![0.0];
    let mut us = Vec::new();
    for _ in 0..steps {
        assert_eq!(c.control(&z, &mut u).status, SolveStatus::Solved);
        us.push(u[0]);
        model.predict_batch(&z, &u, &mut next);
        z.copy_from_slice(&next);
    }
    (z, us)
}

#[test]
fn converges_to_the_goal_against_a_drift() {
    let dt = 0.05;
    // A constant push −g on the acceleration: c = −B·g, so holding still needs u = g.
    let g = 2.0;
    let model = Linear::double_integrator(dt, [-0.5 * dt * dt * g, -dt * g]);
    let goal = [1.5, 0.0];
    for finite in ["true", "false"] {
        let problem = ocp(
            &[10.0, 1.0],
            &[0.1],
            &[10.0, 1.0],
            &goal,
            vec![(-5.0, 5.0)],
            dt,
        );
        let cfg = config(
            &Lqr,
            &[
                ("finite_horizon", Value::from(finite)),
                ("horizon", Value::Int(100)),
            ],
        );
        let model_arc: Arc<dyn Model> =
            Arc::new(Linear::double_integrator(dt, [-0.5 * dt * dt * g, -dt * g]));
        let mut c = Lqr.build_checked(&cfg, model_arc, problem, 0).unwrap();
        let (z, us) = closed_loop(&model, c.as_mut(), 400);
        assert!((z[0] - goal[0]).abs() < 1e-4, "finite {finite}: {z:?}");
        assert!(z[1].abs() < 1e-4, "finite {finite}: {z:?}");
        assert!((us.last().unwrap() - g).abs() < 1e-3, "holds with u = g");
        assert!(us.iter().all(|u| (-5.0..=5.0).contains(u)));
        // The first control is clipped: the unclipped gain asks for more than 5.
        assert_eq!(us[0], 5.0, "finite {finite}");
    }
}

#[test]
fn refuses_nonlinear_models_and_non_quadratic_costs() {
    let bench = cartpole();
    let model = true_model(&bench);
    let cfg = config(&Lqr, &[]);
    let err = Lqr
        .build_checked(&cfg, model, cartpole_ocp(paper_cost()), 0)
        .err()
        .expect("no linear form")
        .to_string();
    assert!(err.contains("LQR") && err.contains("linear model"), "{err}");

    let linear: Arc<dyn Model> = Arc::new(Linear::double_integrator(0.05, [0.0, 0.0]));
    let threshold = ThresholdCost {
        n: 2,
        m: 1,
        dims: vec![0],
        goal: vec![0.0],
        threshold: 0.1,
    };
    let problem = Ocp::new(Arc::new(threshold), vec![(-1.0, 1.0)], None, 0.05).unwrap();
    let err = Lqr
        .build_checked(&cfg, linear, problem, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("quadratic cost"), "{err}");
}

#[test]
fn infinite_horizon_fails_clearly_on_an_unstabilisable_model() {
    // x⁺ = 2x, no control authority: the Riccati iteration diverges.
    let model = Linear::new(vec![2.0], vec![0.0], vec![0.0], 0.05);
    let problem = ocp(&[1.0], &[1.0], &[0.0], &[0.0], vec![(-1.0, 1.0)], 0.05);
    let err = lqr::solve(&model, &problem, Horizon::Infinite)
        .unwrap_err()
        .to_string();
    assert!(err.contains("stabilisable"), "{err}");
    // A finite horizon still has an answer.
    assert!(lqr::solve(&model, &problem, Horizon::Finite(10)).is_ok());
}

#[test]
fn space_is_the_references() {
    let space = Lqr.space();
    let d = space.default_configuration();
    assert_eq!(d.get("finite_horizon"), Some(&Value::from("true")));
    assert_eq!(d.get("horizon"), Some(&Value::Int(10)));
    assert!(space.condition_of("horizon").is_some());
    let needs = Lqr.needs();
    assert!(needs.linear_model && needs.quadratic_cost && !needs.differentiable_cost);
}
