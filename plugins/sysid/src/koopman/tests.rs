use super::*;
use crate::arx::{tests::double_integrator, Arx};
use crate::common::cartpole;
use crate::linalg::spectral_radius;
use mpcfolio_core::data::{Provenance, Trajectory};
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::space::Configuration;

fn config(pairs: &[(&str, &str)], ints: &[(&str, i64)], alpha: Option<f64>) -> Configuration {
    let mut c = Koopman.space().default_configuration();
    for &(k, v) in pairs {
        c.insert(k, v);
    }
    for &(k, v) in ints {
        c.insert(k, v);
    }
    if let Some(a) = alpha {
        c.insert("lasso_alpha", a);
    }
    c
}

fn lifted(poly: Option<i64>, trig: Option<i64>) -> Vec<(&'static str, i64)> {
    let mut v = Vec::new();
    if let Some(p) = poly {
        v.push(("poly_degree", p));
    }
    if let Some(t) = trig {
        v.push(("trig_freq", t));
    }
    v
}

#[test]
fn koopman_passes_conformance() {
    let data = cartpole(20, 50, 1);
    let poly = [("poly_basis", "true"), ("poly_cross_terms", "false")];
    let trig = [("trig_basis", "true"), ("trig_interaction", "false")];
    let both = [poly.as_slice(), trig.as_slice()].concat();
    let mut configs = Vec::new();
    for method in ["lstsq", "lasso", "stable"] {
        let alpha = (method == "lasso").then_some(1e-3);
        let with = |extra: &[(&'static str, &'static str)]| {
            let mut pairs = vec![("method", method)];
            pairs.extend_from_slice(extra);
            pairs
        };
        configs.push(config(&with(&[]), &[], alpha));
        configs.push(config(&with(&poly), &lifted(Some(3), None), alpha));
        configs.push(config(&with(&trig), &lifted(None, Some(2)), alpha));
        configs.push(config(&with(&both), &lifted(Some(2), Some(1)), alpha));
    }
    check_model_class(&Koopman, &data, &configs).unwrap();
}

#[test]
#[ignore = "timing; run with --ignored --test-threads=1"]
fn koopman_cv_timing() {
    use crate::arx::tests::time_cv;
    let data = cartpole(100, 200, 100);
    let poly = [("poly_basis", "true"), ("poly_cross_terms", "false")];
    let trig = [("trig_basis", "true"), ("trig_interaction", "false")];
    let both = [poly.as_slice(), trig.as_slice()].concat();
    let cases = [
        ("default (lstsq, identity)", config(&[], &[], None), 0.167),
        (
            "lasso α=1",
            config(&[("method", "lasso")], &[], Some(1.0)),
            f64::INFINITY,
        ),
        (
            "lasso α=1e-3",
            config(&[("method", "lasso")], &[], Some(1e-3)),
            f64::INFINITY,
        ),
        (
            "stable",
            config(&[("method", "stable")], &[], None),
            f64::INFINITY,
        ),
        (
            "lstsq poly 8 + trig 8",
            config(&both, &lifted(Some(8), Some(8)), None),
            f64::INFINITY,
        ),
        (
            "lasso α=1e-3 poly 3",
            config(
                &[&[("method", "lasso")], poly.as_slice()].concat(),
                &lifted(Some(3), None),
                Some(1e-3),
            ),
            f64::INFINITY,
        ),
        (
            "stable poly 3 + trig 1",
            config(
                &[&[("method", "stable")], both.as_slice()].concat(),
                &lifted(Some(3), Some(1)),
                None,
            ),
            f64::INFINITY,
        ),
    ];
    for (what, cfg, limit) in cases {
        let (secs, rmse) = time_cv(&Koopman, &cfg, &data, 5);
        println!(
            "Koopman {what}: {:.3} ms per 3-fold CV, one-step RMSE {rmse:.3e}",
            secs * 1e3
        );
        assert!(
            secs < limit,
            "Koopman {what} CV takes {secs} s (target < {limit} s)"
        );
    }
}

#[test]
fn koopman_space_is_autompcs() {
    crate::arx::tests::check_against_autompc(&Koopman, &[]);
}

#[test]
fn koopman_lstsq_identity_equals_arx_history_1_on_linear_data() {
    let data = double_integrator(6, 50);
    let koop = Koopman
        .fit_checked(&data, &config(&[], &[], None), 0)
        .unwrap();
    let arx = Arx
        .fit_checked(&data, &Configuration::new().with("history", 1i64), 0)
        .unwrap();
    let (fk, fa) = (koop.linear_form().unwrap(), arx.linear_form().unwrap());
    for (x, y) in fk.a.iter().zip(&fa.a).chain(fk.b.iter().zip(&fa.b)) {
        assert!((x - y).abs() < 1e-9, "{fk:?} vs {fa:?}");
    }
    let traj = &data.trajectories()[3];
    let (mut p, mut q) = ([0.0; 2], [0.0; 2]);
    koop.predict_batch(traj.state(9), traj.control(9), &mut p);
    arx.predict_batch(traj.state(9), traj.control(9), &mut q);
    assert!((p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9);
}

#[test]
fn koopman_lasso_huge_alpha_gives_zero_and_tiny_alpha_least_squares() {
    let data = cartpole(10, 40, 4);
    let zero = Koopman
        .fit_checked(&data, &config(&[("method", "lasso")], &[], Some(1e2)), 0)
        .unwrap();
    let form = zero.linear_form().unwrap();
    assert!(form.a.iter().chain(&form.b).all(|&v| v == 0.0), "{form:?}");
    let tiny = Koopman
        .fit_checked(&data, &config(&[("method", "lasso")], &[], Some(1e-10)), 0)
        .unwrap();
    let ls = Koopman
        .fit_checked(&data, &config(&[], &[], None), 0)
        .unwrap();
    let (ft, fl) = (tiny.linear_form().unwrap(), ls.linear_form().unwrap());
    for (x, y) in ft.a.iter().zip(&fl.a) {
        assert!((x - y).abs() < 1e-3, "{x} vs {y}");
    }
}

/// z⁺ = M z + N u with ρ(M) = 1.1, from random controls.
fn unstable_data() -> Dataset {
    let system = System::new(&["a", "b"], &["u"], 0.1).unwrap();
    let mut rng = mpcfolio_core::rng::seeded(5);
    let mut trajs = Vec::new();
    for _ in 0..10 {
        let (mut s, mut c) = (Vec::new(), Vec::new());
        let mut x = [rand::Rng::random_range(&mut rng, -1.0..1.0), 0.5];
        for _ in 0..30 {
            let u: f64 = rand::Rng::random_range(&mut rng, -1.0..1.0);
            s.extend_from_slice(&x);
            c.push(u);
            x = [1.1 * x[0] + 0.2 * x[1], 0.9 * x[1] + 0.5 * u];
        }
        trajs.push(Trajectory::new(&system, s, c).unwrap());
    }
    Dataset::new(system, trajs, Provenance::default()).unwrap()
}

#[test]
fn koopman_stable_has_spectral_radius_below_one_on_unstable_data() {
    let data = unstable_data();
    let ls = Koopman
        .fit_checked(&data, &config(&[], &[], None), 0)
        .unwrap();
    let rho_ls = spectral_radius(&DMatrix::from_row_slice(2, 2, &ls.linear_form().unwrap().a));
    assert!(
        (rho_ls - 1.1).abs() < 1e-6,
        "least squares recovers ρ = 1.1: {rho_ls}"
    );
    for (extra, poly) in [
        (vec![], None),
        (
            vec![("poly_basis", "true"), ("poly_cross_terms", "false")],
            Some(3),
        ),
    ] {
        let mut pairs = vec![("method", "stable")];
        pairs.extend(extra);
        let model = Koopman
            .fit_checked(&data, &config(&pairs, &lifted(poly, None), None), 0)
            .unwrap();
        let d = model.state_dim();
        let a = DMatrix::from_row_slice(d, d, &model.linear_form().unwrap().a);
        let rho = spectral_radius(&a);
        assert!(rho < 1.0, "stable fit has ρ = {rho}");
        assert!(rho > 0.9, "and stays close to the data: ρ = {rho}");
    }
}
