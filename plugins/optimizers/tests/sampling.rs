//! MPPI and CEM: determinism under a seed, warm-start shifting, NaN handling, bounds; Zero;
//! the registry.

mod common;

use common::models::{Breakable, Linear, Pendulum};
use common::*;
use mpcfolio_core::control::cost::{QuadraticCost, ThresholdCost};
use mpcfolio_core::control::Ocp;
use mpcfolio_core::plugin::{Controller, Model, OptimizerClass, Registry, SolveStatus};
use mpcfolio_core::space::Value;
use mpcfolio_optimizers::cem::{Cem, CemController, CemSettings};
use mpcfolio_optimizers::mppi::{Mppi, MppiController, MppiSettings};
use mpcfolio_optimizers::zero::Zero;
use std::sync::atomic::Ordering;
use std::sync::Arc;

fn pendulum_ocp(lo: f64, hi: f64) -> Ocp {
    let cost = QuadraticCost::diagonal(&[10.0, 0.1], &[0.01], &[10.0, 1.0], &[0.0, 0.0]).unwrap();
    Ocp::new(Arc::new(cost), vec![(lo, hi)], None, 0.05).unwrap()
}

fn mppi_settings() -> MppiSettings {
    MppiSettings {
        horizon: 15,
        sigma: 0.3,
        lambda: 1.0,
        num_path: 200,
    }
}

fn cem_settings() -> CemSettings {
    CemSettings {
        horizon: 15,
        population: 100,
        elites: 0.1,
        iterations: 3,
        init_std: 0.3,
    }
}

/// Controls of a closed loop on the model itself.
fn episode(c: &mut dyn Controller, model: &dyn Model, z0: &[f64], steps: usize) -> Vec<f64> {
    c.reset();
    let mut z = z0.to_vec();
    let mut next = z.clone();
    let mut u = vec![0.0; model.system().m()];
    let mut us = Vec::new();
    for _ in 0..steps {
        assert_eq!(c.control(&z, &mut u).status, SolveStatus::Solved);
        us.extend_from_slice(&u);
        model.predict_batch(&z, &u, &mut next);
        z.copy_from_slice(&next);
    }
    us
}

type Build = Box<dyn Fn(u64, Arc<dyn Model>, Ocp) -> Box<dyn Controller>>;

fn builders() -> Vec<(&'static str, Build)> {
    vec![
        (
            "MPPI",
            Box::new(|seed, model, ocp| {
                Box::new(MppiController::new(mppi_settings(), model, ocp, seed).unwrap())
            }),
        ),
        (
            "CEM",
            Box::new(|seed, model, ocp| {
                Box::new(CemController::new(cem_settings(), model, ocp, seed).unwrap())
            }),
        ),
    ]
}

#[test]
fn deterministic_under_a_seed_and_reset() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    for (name, build) in builders() {
        let mut a = build(7, model.clone(), pendulum_ocp(-4.0, 4.0));
        let mut b = build(7, model.clone(), pendulum_ocp(-4.0, 4.0));
        let mut other = build(8, model.clone(), pendulum_ocp(-4.0, 4.0));
        let ua = episode(a.as_mut(), model.as_ref(), &[1.0, 0.0], 30);
        assert_eq!(
            ua,
            episode(b.as_mut(), model.as_ref(), &[1.0, 0.0], 30),
            "{name}"
        );
        // reset rewinds the noise and forgets the plan: the same episode again.
        assert_eq!(
            ua,
            episode(a.as_mut(), model.as_ref(), &[1.0, 0.0], 30),
            "{name}"
        );
        assert_ne!(
            ua,
            episode(other.as_mut(), model.as_ref(), &[1.0, 0.0], 30),
            "{name}"
        );
        assert!(ua.iter().all(|u| (-4.0..=4.0).contains(u)), "{name}");
    }
}

#[test]
fn parallel_rollouts_do_not_depend_on_the_thread_count() {
    // 1,000 paths (8 chunks) on one thread and on three give the same controls.
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let settings = MppiSettings {
                num_path: 1000,
                ..mppi_settings()
            };
            let mut c =
                MppiController::new(settings, model.clone(), pendulum_ocp(-4.0, 4.0), 3).unwrap();
            episode(&mut c, model.as_ref(), &[1.0, 0.0], 20)
        })
    };
    assert_eq!(run(1), run(3));
}

#[test]
fn sampling_planners_stabilise_the_pendulum_with_asymmetric_bounds() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    for (name, build) in builders() {
        let mut c = build(1, model.clone(), pendulum_ocp(-6.0, 12.0));
        let us = episode(c.as_mut(), model.as_ref(), &[0.5, 0.0], 100);
        assert!(us.iter().all(|u| (-6.0..=12.0).contains(u)), "{name}");
        let mut z = vec![0.5, 0.0];
        let mut next = z.clone();
        for u in &us {
            model.predict_batch(&z, &[*u], &mut next);
            z.copy_from_slice(&next);
        }
        assert!(z[0].abs() < 0.05 && z[1].abs() < 0.2, "{name}: {z:?}");
    }
}

#[test]
fn mppi_warm_start_is_the_shifted_nominal() {
    // With a tiny noise the update barely moves the nominal: after a step, the nominal is the
    // previous one shifted by one with its last control repeated.
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let settings = MppiSettings {
        sigma: 1e-4,
        ..mppi_settings()
    };
    let mut c = MppiController::new(settings, model, pendulum_ocp(-4.0, 4.0), 0).unwrap();
    let mut u = [0.0];
    c.control(&[0.3, 0.0], &mut u);
    let before = c.nominal().to_vec();
    c.control(&[0.3, 0.0], &mut u);
    let after = c.nominal();
    let h = settings.horizon;
    // `after` is the update of shift(before), then shifted again.
    for t in 0..h - 2 {
        assert!(
            (after[t] - before[t + 2]).abs() < 1e-2,
            "t {t}: {after:?} vs {before:?}"
        );
    }
    assert_eq!(after[h - 1], after[h - 2]);
}

#[test]
fn nan_models_fall_back_then_fail() {
    for (name, build) in builders() {
        let (model, broken) = Breakable::new(Pendulum::new());
        let model: Arc<dyn Model> = Arc::new(model);
        let mut c = build(3, model.clone(), pendulum_ocp(-4.0, 4.0));
        let mut u = [0.0];
        // Broken from the start: nothing to fall back on.
        broken.store(true, Ordering::SeqCst);
        let step = c.control(&[0.5, 0.0], &mut u);
        assert!(
            matches!(step.status, SolveStatus::Failed(_)),
            "{name}: {step:?}"
        );
        broken.store(false, Ordering::SeqCst);
        c.reset();
        assert_eq!(c.control(&[0.5, 0.0], &mut u).status, SolveStatus::Solved);
        broken.store(true, Ordering::SeqCst);
        let mut statuses = Vec::new();
        for _ in 0..20 {
            let step = c.control(&[0.5, 0.0], &mut u);
            assert!(u[0].is_finite() && (-4.0..=4.0).contains(&u[0]));
            statuses.push(step.status);
        }
        assert!(
            matches!(statuses[0], SolveStatus::Fallback(_)),
            "{name}: {statuses:?}"
        );
        assert!(
            statuses.iter().any(|s| matches!(s, SolveStatus::Failed(_))),
            "{name}: {statuses:?}"
        );
        let first_failed = statuses
            .iter()
            .position(|s| matches!(s, SolveStatus::Failed(_)))
            .unwrap();
        assert!(statuses[..first_failed]
            .iter()
            .all(|s| matches!(s, SolveStatus::Fallback(_))));
    }
}

#[test]
fn sampling_works_with_a_threshold_cost() {
    // Non-differentiable: only the sampling planners accept it.
    let model: Arc<dyn Model> = Arc::new(Linear::double_integrator(0.05, [0.0, 0.0]));
    let cost = ThresholdCost {
        n: 2,
        m: 1,
        dims: vec![0],
        goal: vec![0.0],
        threshold: 0.2,
    };
    let ocp = Ocp::new(Arc::new(cost), vec![(-2.0, 2.0)], None, 0.05).unwrap();
    // Costs are seconds outside: differences are small, so MPPI needs a small temperature.
    for (class, changes) in [
        (
            &Mppi as &dyn OptimizerClass,
            vec![("lambda", Value::Float(0.1))],
        ),
        (&Cem, vec![]),
    ] {
        let cfg = config(class, &changes);
        let mut c = class
            .build_checked(&cfg, model.clone(), ocp.clone(), 0)
            .unwrap();
        let us = episode(c.as_mut(), model.as_ref(), &[0.5, 0.0], 60);
        let mut z = vec![0.5, 0.0];
        let mut next = z.clone();
        let mut inside = 0;
        for u in &us {
            model.predict_batch(&z, &[*u], &mut next);
            z.copy_from_slice(&next);
            inside += usize::from(z[0].abs() <= 0.2);
        }
        assert!(inside > 20, "{}: {inside} steps inside", class.name());
    }
}

#[test]
fn zero_applies_zero_clamped() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let mut c = Zero
        .build_checked(
            &Zero.space().default_configuration(),
            model.clone(),
            pendulum_ocp(-1.0, 1.0),
            0,
        )
        .unwrap();
    let mut u = [5.0];
    let step = c.control(&[0.3, 0.0], &mut u);
    assert_eq!(
        (step.status, step.iterations, u[0]),
        (SolveStatus::Solved, 0, 0.0)
    );
    let mut c = Zero
        .build_checked(
            &Zero.space().default_configuration(),
            model,
            pendulum_ocp(0.5, 1.0),
            0,
        )
        .unwrap();
    c.control(&[0.3, 0.0], &mut u);
    assert_eq!(u[0], 0.5);
    assert!(Zero.space().is_empty());
}

#[test]
fn registry_holds_every_optimizer_with_the_reference_spaces() {
    let mut r = Registry::new();
    mpcfolio_optimizers::register(&mut r).unwrap();
    let names: Vec<String> = r.optimizers().map(|(o, _)| o.name().to_string()).collect();
    assert_eq!(
        names,
        ["LQR", "iLQR", "MPPI", "CEM", "Zero", "DirectTranscription"]
    );
    assert!(
        mpcfolio_optimizers::register(&mut r).is_err(),
        "a clash is reported"
    );
    assert_eq!(r.optimizer("ilqr").unwrap().name(), "iLQR");
    let defaults = |name: &str| r.optimizer(name).unwrap().space().default_configuration();
    let ilqr = defaults("iLQR");
    assert_eq!(ilqr.get("horizon"), Some(&Value::Int(20)));
    assert_eq!(ilqr.get("max_iter"), Some(&Value::Int(20)));
    assert_eq!(ilqr.get("frequency"), Some(&Value::Int(1)));
    let mppi = defaults("MPPI");
    assert_eq!(mppi.get("horizon"), Some(&Value::Int(20)));
    assert_eq!(mppi.get("sigma"), Some(&Value::Float(1.0)));
    assert_eq!(mppi.get("lambda"), Some(&Value::Float(1.0)));
    assert_eq!(mppi.get("num_path"), Some(&Value::Int(200)));
    assert!(r
        .optimizer("MPPI")
        .unwrap()
        .space()
        .get("sigma")
        .unwrap()
        .is_log());
    let cem = defaults("CEM");
    assert_eq!(cem.get("population"), Some(&Value::Int(200)));
    assert_eq!(cem.get("elites"), Some(&Value::Float(0.1)));
    assert_eq!(cem.get("iterations"), Some(&Value::Int(4)));
    assert_eq!(cem.get("init_std"), Some(&Value::Float(0.5)));
    for (o, source) in r.optimizers() {
        assert_eq!(o.version(), env!("CARGO_PKG_VERSION"));
        assert!(source.to_string().contains("mpcfolio-optimizers"));
        // Every default configuration builds on the cart-pole's true dynamics, except LQR.
        let bench = cartpole();
        let built = o.build_checked(
            &o.space().default_configuration(),
            true_model(&bench),
            cartpole_ocp(paper_cost()),
            0,
        );
        assert_eq!(built.is_ok(), o.name() != "LQR", "{}", o.name());
    }
}

#[test]
fn bad_configurations_are_named() {
    let model: Arc<dyn Model> = Arc::new(Pendulum::new());
    let mut cfg = Mppi.space().default_configuration();
    cfg.insert("num_path", 5);
    let err = Mppi
        .build_checked(&cfg, model.clone(), pendulum_ocp(-1.0, 1.0), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("num_path"), "{err}");
    let mut cfg = Cem.space().default_configuration();
    cfg.remove("elites");
    let err = Cem
        .build_checked(&cfg, model, pendulum_ocp(-1.0, 1.0), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("elites"), "{err}");
}
