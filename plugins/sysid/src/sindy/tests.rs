use super::*;
use crate::common::cartpole;
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::space::{Configuration, Hyperparameter};

fn config(pairs: &[(&str, &str)], numbers: &[(&str, f64)]) -> Configuration {
    let space = Sindy.space();
    let mut c = space.default_configuration();
    for &(k, v) in pairs {
        c.insert(k, v);
        if (k, v) == ("trig_basis", "true") {
            c.insert("trig_interaction", "false");
        }
    }
    for &(k, v) in numbers {
        if k == "poly_degree" || k == "trig_freq" {
            c.insert(k, v as i64);
        } else {
            c.insert(k, v);
        }
    }
    c
}

#[test]
#[ignore = "timing; run with --ignored --test-threads=1"]
fn sindy_cv_timing() {
    use crate::arx::tests::time_cv;
    let data = cartpole(100, 200, 100);
    let cases = [
        ("default (discrete, linear)", config(&[], &[]), 1.6e-3),
        (
            "continuous",
            config(&[("time_mode", "continuous")], &[]),
            f64::INFINITY,
        ),
        (
            "poly 3",
            config(&[("poly_basis", "true")], &[("poly_degree", 3.0)]),
            f64::INFINITY,
        ),
        (
            "poly 3 + cross",
            config(
                &[("poly_basis", "true"), ("poly_cross_terms", "true")],
                &[("poly_degree", 3.0)],
            ),
            f64::INFINITY,
        ),
        (
            "trig 2 + poly 4",
            config(
                &[("poly_basis", "true"), ("trig_basis", "true")],
                &[("poly_degree", 4.0), ("trig_freq", 2.0)],
            ),
            f64::INFINITY,
        ),
    ];
    for (what, cfg, limit) in cases {
        let (secs, rmse) = time_cv(&Sindy, &cfg, &data, 20);
        println!(
            "SINDy {what}: {:.3} ms per 3-fold CV, one-step RMSE {rmse:.3e}",
            secs * 1e3
        );
        assert!(
            secs < limit,
            "SINDy {what} CV takes {secs} s (target < {limit} s)"
        );
    }
}

#[test]
fn sindy_space_is_autompcs_but_for_cross_terms() {
    crate::arx::tests::check_against_autompc(&Sindy, &["SINDy:poly_cross_terms"]);
    let space = Sindy.space();
    let cross = space.get("poly_cross_terms").unwrap();
    assert_eq!(
        cross.domain(),
        Hyperparameter::categorical("poly_cross_terms", ["false", "true"]).domain()
    );
}

#[test]
fn sindy_library_order_and_cross_terms() {
    let b = Basis::new(2, true, Some((3, true)), Some(1));
    let names: Vec<String> = (0..b.len()).map(|k| b.name(k, &["a", "b"])).collect();
    assert_eq!(
        names,
        [
            "1", "a", "b", "sin(1 a)", "sin(1 b)", "cos(1 a)", "cos(1 b)", "a^2", "a*b", "b^2",
            "a^3", "a^2*b", "a*b^2", "b^3"
        ]
    );
    let plain = Basis::new(3, false, Some((2, false)), None);
    assert_eq!(plain.len(), 6);
}

#[test]
fn sindy_passes_conformance() {
    let data = cartpole(20, 50, 1);
    let configs = [
        config(&[("time_mode", "continuous")], &[]),
        config(&[("poly_basis", "true")], &[("poly_degree", 3.0)]),
        config(
            &[("poly_basis", "true"), ("poly_cross_terms", "true")],
            &[("poly_degree", 3.0), ("threshold", 1e-4)],
        ),
        config(
            &[("trig_basis", "true"), ("time_mode", "continuous")],
            &[("trig_freq", 3.0)],
        ),
        config(
            &[
                ("trig_basis", "true"),
                ("poly_basis", "true"),
                ("time_mode", "continuous"),
            ],
            &[
                ("trig_freq", 2.0),
                ("poly_degree", 4.0),
                ("threshold", 1e-5),
            ],
        ),
        config(&[], &[("threshold", 10.0)]),
        config(
            &[
                ("trig_basis", "true"),
                ("poly_basis", "true"),
                ("poly_cross_terms", "true"),
            ],
            &[
                ("trig_freq", 1.0),
                ("poly_degree", 2.0),
                ("threshold", 1e-3),
            ],
        ),
    ];
    check_model_class(&Sindy, &data, &configs).unwrap();
}

fn double_integrator(trajectories: usize, steps: usize) -> Dataset {
    use mpcfolio_benchmarks::generate::{generate, GenerateSpec};
    let bench = mpcfolio_benchmarks::analytic::all()
        .into_iter()
        .find(|b| mpcfolio_core::plugin::Benchmark::name(b) == "double-integrator")
        .unwrap();
    generate(
        &bench,
        &GenerateSpec {
            trajectories,
            steps,
            seed: 3,
            input: Default::default(),
            on_unstable: Default::default(),
        },
        &|| {},
    )
    .unwrap()
    .dataset
}

#[test]
fn sindy_continuous_recovers_double_integrator() {
    // Euler double integrator: ẋ = v, v̇ = u exactly under the forward difference.
    let data = double_integrator(10, 50);
    let cfg = config(
        &[("time_mode", "continuous"), ("poly_basis", "true")],
        &[("poly_degree", 3.0)],
    );
    let model = Sindy.fit_checked(&data, &cfg, 0).unwrap();
    let params = model.parameters();
    let terms: Vec<String> = serde_json::from_value(params["terms"].clone()).unwrap();
    let coef: Vec<f64> = serde_json::from_value(params["coefficients"].clone()).unwrap();
    let p = terms.len();
    assert_eq!(
        terms,
        ["1", "x", "v", "u", "x^2", "v^2", "u^2", "x^3", "v^3", "u^3"]
    );
    let mut expect = vec![0.0; 2 * p];
    expect[2] = 1.0; // ẋ = v
    expect[p + 3] = 1.0; // v̇ = u
    for (k, (c, e)) in coef.iter().zip(&expect).enumerate() {
        assert!(
            (c - e).abs() < 1e-9,
            "coefficient {k} ({}) = {c}",
            terms[k % p]
        );
    }
    // Zero coefficients are exactly zero (thresholded), not merely small.
    assert_eq!(coef.iter().filter(|&&c| c != 0.0).count(), 2);
}

#[test]
fn sindy_discrete_is_exact_on_linear_data() {
    let data = double_integrator(5, 40);
    let model = Sindy.fit_checked(&data, &config(&[], &[]), 0).unwrap();
    let traj = &data.trajectories()[2];
    let mut next = [0.0; 2];
    model.predict_batch(traj.state(7), traj.control(7), &mut next);
    for (a, b) in next.iter().zip(traj.state(8)) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn sindy_threshold_above_every_coefficient_drops_every_term_and_load_rejects_other_library() {
    // The space caps the threshold at 10, so STLSQ itself is asked: Ξ = G⁻¹C has
    // entries up to 3, and a threshold of 1e6 leaves none.
    let g = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
    let c = DMatrix::from_row_slice(2, 1, &[3.0, -1.0]);
    assert!(stlsq_gram(&g, &c, 1e-9).iter().any(|v| *v != 0.0));
    assert!(stlsq_gram(&g, &c, 1e6).iter().all(|v| *v == 0.0));
    let data = cartpole(5, 30, 2);
    let model = Sindy.fit_checked(&data, &config(&[], &[]), 0).unwrap();
    let other = config(&[("poly_basis", "true")], &[("poly_degree", 2.0)]);
    let err = Sindy
        .load_checked(data.system(), &other, &model.parameters())
        .err()
        .unwrap();
    assert!(err.to_string().contains("terms"), "{err}");
}

/// The dual ridge solve (more terms than rows) equals the Gram-matrix solve it replaces.
#[test]
fn dual_ridge_equals_the_gram_solve() {
    use crate::linalg::solve_spd;
    use nalgebra::DMatrix;
    let (rows, p) = (9, 30);
    let mut rng = mpcfolio_core::rng::seeded(7);
    use rand::Rng;
    let theta = DMatrix::from_fn(rows, p, |_, j| {
        if j == 4 {
            0.0 // a column that is zero throughout
        } else {
            rng.random_range(-2.0..2.0)
        }
    });
    let y = DMatrix::from_fn(rows, 2, |_, _| rng.random_range(-1.0..1.0));
    let norms: Vec<f64> = theta.column_iter().map(|c| c.norm_squared()).collect();
    let g = theta.transpose() * &theta;
    let c = theta.transpose() * &y;
    let support: Vec<usize> = (0..p).filter(|j| j % 3 != 1).collect();
    for alpha in [0.05, 0.0] {
        for target in 0..2 {
            let gs = DMatrix::from_fn(support.len(), support.len(), |a, b| {
                g[(support[a], support[b])]
            });
            let cs = DMatrix::from_fn(support.len(), 1, |a, _| c[(support[a], target)]);
            let primal: Vec<f64> = solve_spd(&gs, &cs, alpha)
                .column(0)
                .iter()
                .copied()
                .collect();
            let dual = super::dual_ridge(&theta, &y, &norms, &support, target, alpha);
            // The fitted values Θ_S w, which the unbias step's least squares pins down (its
            // coefficients are those of a 1e-12 ridge), and the coefficients themselves.
            let fit = |w: &[f64]| -> Vec<f64> {
                (0..rows)
                    .map(|i| support.iter().zip(w).map(|(&j, v)| theta[(i, j)] * v).sum())
                    .collect()
            };
            for (a, b) in fit(&primal).iter().zip(fit(&dual)) {
                assert!((a - b).abs() < 1e-6, "alpha {alpha}: fit {a} vs {b}");
            }
            if alpha > 0.0 {
                for (a, b) in primal.iter().zip(&dual) {
                    assert!(
                        (a - b).abs() < 1e-9 * (1.0 + a.abs()),
                        "alpha {alpha}: {a} vs {b}"
                    );
                }
            }
        }
    }
}

#[test]
fn term_count_matches_the_library_and_huge_libraries_fail_at_once() {
    for (inputs, constant, poly, trig) in [
        (2, true, Some((3, true)), Some(1)),
        (3, false, Some((2, false)), None),
        (5, true, Some((5, true)), Some(2)),
        (4, true, None, Some(3)),
    ] {
        let b = Basis::new(inputs, constant, poly, trig);
        assert_eq!(term_count(inputs, constant, poly, trig), b.len() as u128);
    }
    assert_eq!(term_count(24, true, Some((8, true)), None), 10_518_300);
    // Degree-8 cross terms over cart-pole's 5 inputs fit; over 24 inputs they are refused.
    let data = cartpole(4, 30, 0);
    let c = config(
        &[("poly_basis", "true"), ("poly_cross_terms", "true")],
        &[("poly_degree", 8.0)],
    );
    let valid = Sindy.space().check(&c).unwrap();
    assert!(Sindy.fit(&data, &valid, 0).is_ok());
    let names: Vec<String> = (0..24).map(|i| format!("s{i}")).collect();
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let wide = mpcfolio_core::data::System::new(&refs[..18], &refs[18..], 0.05).unwrap();
    let err = check_library_size(&wide, &valid, 171)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("10518300 terms") && err.contains("poly_degree"),
        "{err}"
    );
}
