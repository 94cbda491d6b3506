//! iLQR: agreement with LQR on linear-quadratic problems, box constraints, warm starts, plan
//! reuse at frequency > 1, and NaN handling.

mod common;

use common::models::{Breakable, Linear, Pendulum};
use common::*;
use mpcfolio_core::control::cost::QuadraticCost;
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{Controller, Model, OptimizerClass, SolveStatus};
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::ilqr::{Ilqr, IlqrController, IlqrSettings, Stop};
use mpcfolio_optimizers::lqr::Lqr;
use std::sync::atomic::Ordering;
use std::sync::Arc;

fn settings(horizon: usize, max_iter: usize, frequency: usize) -> IlqrSettings {
    IlqrSettings::new(horizon, max_iter, frequency)
}

fn pendulum_ocp(bound: f64) -> Ocp {
    let cost = QuadraticCost::diagonal(&[10.0, 0.1], &[0.01], &[10.0, 1.0], &[0.0, 0.0]).unwrap();
    Ocp::new(Arc::new(cost), vec![(-bound, bound)], None, 0.05).unwrap()
}

#[test]
fn matches_finite_horizon_lqr_on_a_linear_quadratic_problem() {
    let dt = 0.05;
    let model: Arc<dyn Model> = Arc::new(Linear::double_integrator(dt, [0.01, -0.02]));
    let cost = QuadraticCost::diagonal(&[4.0, 0.3], &[0.05], &[20.0, 2.0], &[1.0, 0.0]).unwrap();
    let ocp = Ocp::new(Arc::new(cost), vec![(-1e6, 1e6)], None, dt).unwrap();
    let h = 20;
    let lqr_cfg = config(&Lqr, &[("horizon", Value::Int(h as i64))]);
    let mut lqr = Lqr
        .build_checked(&lqr_cfg, model.clone(), ocp.clone(), 0)
        .unwrap();
    let mut ilqr = IlqrController::new(settings(h, 20, 1), model, ocp).unwrap();
    for z in [[0.0, 0.0], [2.0, -1.0], [-3.0, 0.5]] {
        ilqr.reset();
        let (mut a, mut b) = ([0.0], [0.0]);
        lqr.control(&z, &mut a);
        let step = ilqr.control(&z, &mut b);
        assert_eq!(step.status, SolveStatus::Solved);
        assert!(
            (a[0] - b[0]).abs() < 1e-6 * a[0].abs().max(1.0),
            "{a:?} vs {b:?}"
        );
        // One Newton step solves an LQ problem; the second confirms convergence.
        assert!(step.iterations <= 3, "{step:?}");
        assert_eq!(ilqr.last_solve().stop, Some(Stop::Converged));
    }
}

#[test]
fn swings_the_pendulum_up_within_tight_bounds() {
    // |u| ≤ 3 < g: the pendulum must pump energy; every control stays within the bounds.
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let mut c = IlqrController::new(settings(25, 30, 1), model.clone(), pendulum_ocp(3.0)).unwrap();
    let mut z = vec![3.1, 0.0];
    let mut next = vec![0.0; 2];
    let mut u = vec![0.0];
    let mut upright_from = None;
    for t in 0..400 {
        let step = c.control(&z, &mut u);
        assert_eq!(step.status, SolveStatus::Solved);
        assert!((-3.0..=3.0).contains(&u[0]), "{u:?}");
        let (_, plan_us, _, _) = c.plan();
        assert!(plan_us.iter().all(|v| (-3.0..=3.0).contains(v)));
        model.predict_batch(&z, &u, &mut next);
        z.copy_from_slice(&next);
        if z[0].abs() < 0.05 && z[1].abs() < 0.05 {
            upright_from.get_or_insert(t);
        } else {
            upright_from = None;
        }
    }
    println!("upright from step {upright_from:?}");
    assert!(
        upright_from.is_some_and(|t| t < 350),
        "ends at {z:?}, upright from {upright_from:?}"
    );
}

#[test]
fn warm_start_is_the_shifted_plan() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let mut c = IlqrController::new(settings(20, 50, 1), model.clone(), pendulum_ocp(5.0)).unwrap();
    let z0 = [0.6, 0.0];
    let mut u = [0.0];
    let cold = c.control(&z0, &mut u);
    assert_eq!(c.last_solve().stop, Some(Stop::Converged));
    let (xs, us, _, _) = c.plan();
    let (xs, us) = (xs.to_vec(), us.to_vec());
    // From the planned next state, the shifted plan is nearly optimal already.
    let warm = c.control(&xs[2..4], &mut u);
    assert!(warm.iterations < cold.iterations, "{warm:?} vs {cold:?}");
    let (_, us2, _, age) = c.plan();
    assert_eq!(age, Some(0));
    for t in 0..18 {
        assert!(
            (us2[t] - us[t + 1]).abs() < 0.05 * us[t + 1].abs().max(1.0),
            "t {t}"
        );
    }
    // reset forgets the plan: the next solve is cold again.
    c.reset();
    assert_eq!(c.plan().3, None);
    let again = c.control(&z0, &mut u);
    assert_eq!(again.iterations, cold.iterations);
}

#[test]
fn frequency_reuses_the_plan_with_feedback() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let mut c = IlqrController::new(settings(20, 20, 3), model.clone(), pendulum_ocp(5.0)).unwrap();
    let mut z = vec![0.8, 0.0];
    let mut next = vec![0.0; 2];
    let mut u = vec![0.0];
    let mut iterations = Vec::new();
    for t in 0..9 {
        let before = c.plan();
        let (xs, us, ks) = (before.0.to_vec(), before.1.to_vec(), before.2.to_vec());
        // Perturb the state so the feedback term matters.
        z[1] += 0.01;
        let step = c.control(&z, &mut u);
        assert_eq!(step.status, SolveStatus::Solved);
        iterations.push(step.iterations);
        if t % 3 != 0 {
            let j = t % 3;
            let expected =
                us[j] + ks[j * 2] * (z[0] - xs[j * 2]) + ks[j * 2 + 1] * (z[1] - xs[j * 2 + 1]);
            assert!((u[0] - expected.clamp(-5.0, 5.0)).abs() < 1e-12, "t {t}");
            assert_eq!(c.plan().3, Some(j));
        }
        model.predict_batch(&z, &u, &mut next);
        z.copy_from_slice(&next);
    }
    for (t, it) in iterations.iter().enumerate() {
        assert_eq!(*it == 0, t % 3 != 0, "{iterations:?}");
    }
}

#[test]
fn nan_model_falls_back_to_the_plan_then_fails() {
    let (model, broken) = Breakable::new(Pendulum::new());
    let model: Arc<dyn Model> = Arc::new(model);
    let h = 10;
    let mut c = IlqrController::new(settings(h, 20, 1), model.clone(), pendulum_ocp(5.0)).unwrap();
    let mut u = [0.0];
    assert_eq!(c.control(&[0.5, 0.0], &mut u).status, SolveStatus::Solved);
    let (xs, us, _, _) = c.plan();
    let (xs, us) = (xs.to_vec(), us.to_vec());
    broken.store(true, Ordering::SeqCst);
    // Following the plan exactly, each fallback is the plan's next control.
    for j in 1..h {
        let step = c.control(&xs[j * 2..j * 2 + 2], &mut u);
        assert!(matches!(step.status, SolveStatus::Fallback(_)), "{step:?}");
        assert!((u[0] - us[j]).abs() < 1e-12, "j {j}");
    }
    let step = c.control(&xs[h * 2..h * 2 + 2], &mut u);
    assert!(matches!(step.status, SolveStatus::Failed(_)), "{step:?}");
    // Broken from the start: nothing to fall back on.
    c.reset();
    let step = c.control(&[0.5, 0.0], &mut u);
    assert!(matches!(step.status, SolveStatus::Failed(_)), "{step:?}");
    // A non-finite state fails at once.
    broken.store(false, Ordering::SeqCst);
    let step = c.control(&[f64::NAN, 0.0], &mut u);
    assert!(matches!(step.status, SolveStatus::Failed(_)));
}

#[test]
fn refuses_non_differentiable_costs() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let cost = mpcfolio_core::control::cost::ThresholdCost {
        n: 2,
        m: 1,
        dims: vec![0],
        goal: vec![0.0],
        threshold: 0.1,
    };
    let ocp = Ocp::new(Arc::new(cost), vec![(-1.0, 1.0)], None, 0.05).unwrap();
    let err = Ilqr
        .build_checked(&config(&Ilqr, &[]), model, ocp, 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("differentiable"), "{err}");
    assert!(Ilqr.needs().differentiable_cost);
}

#[test]
fn closed_loop_on_the_true_cartpole_stays_in_bounds() {
    // Asymmetric bounds: every applied control respects them.
    let bench = cartpole();
    let model = true_model(&bench);
    let ocp = Ocp::new(Arc::new(paper_cost()), vec![(-4.0, 7.0)], None, 0.05).unwrap();
    let mut c: Box<dyn Controller> = Ilqr
        .build_checked(&config(&Ilqr, &[]), model.clone(), ocp, 0)
        .unwrap();
    let r = run_cartpole(&bench, model.as_ref(), c.as_mut());
    assert_eq!(r.steps(), 200);
    assert!(within_bounds(&r, -4.0, 7.0));
    assert!(r.controls.contains(&-4.0) && r.controls.contains(&7.0));
}
