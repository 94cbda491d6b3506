//! Tests of both GP classes: conformance, accuracy, gradients against finite differences,
//! the size limit, and (ignored, run by hand) fit timings.

use super::exact::{fit_output, Mll};
use super::kernel::KernelKind;
use super::svgp::{batch_elbo, fit_all, Layout, Settings};
use super::{ApproximateGp, ExactGp, Training, MAX_ROWS};
use crate::common::{cartpole, Pairs};
use mpcfolio_core::data::{Dataset, Provenance, System, Trajectory};
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::plugin::{Model, ModelClass};
use mpcfolio_core::rng;
use mpcfolio_core::space::Configuration;
use rand::Rng;
use std::time::Instant;

/// A smooth 2-D map: x⁺ = x + g(x, u).
fn g(x: f64, u: f64) -> f64 {
    0.5 * (2.0 * x).sin() + 0.3 * u * u - 0.2 * x * u
}

/// `count` one-step trajectories with x ~ U(−2, 2), u ~ U(−1, 1), x⁺ = x + g(x, u).
fn smooth_dataset(count: usize, seed: u64) -> Dataset {
    map_dataset(count, seed, g)
}

fn map_dataset(count: usize, seed: u64, g: fn(f64, f64) -> f64) -> Dataset {
    let system = System::new(&["x"], &["u"], 0.1).unwrap();
    let mut rng = rng::seeded(seed);
    let trajectories = (0..count)
        .map(|_| {
            let x: f64 = rng.random_range(-2.0..2.0);
            let u: f64 = rng.random_range(-1.0..1.0);
            Trajectory::new(&system, vec![x, x + g(x, u)], vec![u, 0.0]).unwrap()
        })
        .collect();
    Dataset::new(system, trajectories, Provenance::default()).unwrap()
}

/// One-step predictions of every transition of `data`, with the true next states.
fn predict_all(model: &dyn Model, data: &Dataset) -> (Vec<f64>, Vec<f64>) {
    let pairs = Pairs::new(data).unwrap();
    let n = pairs.x.ncols();
    let states = crate::common::to_row_major(&pairs.x);
    let controls = crate::common::to_row_major(&pairs.u);
    let mut out = vec![0.0; states.len()];
    model.predict_batch(&states, &controls, &mut out);
    let truth = crate::common::to_row_major(&pairs.next);
    assert_eq!(out.len(), pairs.x.nrows() * n);
    (out, truth)
}

fn rms(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

fn kernel_config(kind: KernelKind) -> Configuration {
    Configuration::new().with("kernel", kind.name())
}

#[test]
fn gp_exact_passes_conformance_for_every_kernel() {
    let data = cartpole(5, 30, 1);
    let configs: Vec<Configuration> = KernelKind::ALL.into_iter().map(kernel_config).collect();
    check_model_class(&ExactGp, &data, &configs).unwrap();
}

#[test]
fn gp_approximate_passes_conformance() {
    let data = cartpole(5, 30, 1);
    let small = Configuration::new()
        .with("induce_count", 50i64)
        .with("learning_rate", 0.05);
    check_model_class(&ApproximateGp, &data, &[small]).unwrap();
}

/// Test RMSE of the exact GP and of the training-mean predictor x + mean(Δx).
fn exact_and_mean_errors(kind: KernelKind, train: &Dataset, test: &Dataset) -> (f64, f64) {
    let pairs = Pairs::new(train).unwrap();
    let mean_dx = (0..pairs.x.nrows())
        .map(|r| pairs.next[(r, 0)] - pairs.x[(r, 0)])
        .sum::<f64>()
        / pairs.x.nrows() as f64;
    let model = ExactGp.fit_checked(train, &kernel_config(kind), 0).unwrap();
    let (pred, truth) = predict_all(model.as_ref(), test);
    let test_pairs = Pairs::new(test).unwrap();
    let baseline: Vec<f64> = (0..test_pairs.x.nrows())
        .map(|r| test_pairs.x[(r, 0)] + mean_dx)
        .collect();
    (rms(&pred, &truth), rms(&baseline, &truth))
}

#[test]
fn gp_exact_interpolates_smooth_functions() {
    let (train, test) = (smooth_dataset(150, 1), smooth_dataset(200, 2));
    for kind in KernelKind::ALL {
        let (err, base) = exact_and_mean_errors(kind, &train, &test);
        eprintln!("{kind:?}: rmse {err:.2e}, mean predictor {base:.2e}");
        let bound = match kind {
            // Linear in (x, u) cannot represent sin(2x); it must still beat the mean.
            KernelKind::Linear => 0.98,
            // Rougher sample paths: worse but still useful interpolants.
            KernelKind::Matern12 => 0.2,
            KernelKind::Matern32 => 0.05,
            _ => 0.01,
        };
        assert!(err < bound * base, "{kind:?}: {err} vs mean {base}");
    }
    // An affine map is the linear kernel's own class (with the constant mean).
    let affine = |x: f64, u: f64| 0.3 * x - 0.5 * u + 0.1;
    let (train, test) = (map_dataset(40, 3, affine), map_dataset(100, 4, affine));
    let (err, base) = exact_and_mean_errors(KernelKind::Linear, &train, &test);
    assert!(
        err < 1e-3 * base,
        "linear kernel on an affine map: {err} vs {base}"
    );
}

#[test]
fn gp_exact_marginal_likelihood_increases_during_fit() {
    let data = Training::new(&Pairs::new(&smooth_dataset(80, 3)).unwrap());
    for kind in KernelKind::ALL {
        let fit = fit_output(kind, &data.z, data.dim, &data.y[0]).unwrap();
        let t = &fit.trace;
        assert!(t.windows(2).all(|w| w[1] >= w[0]), "{kind:?}: {t:?}");
        assert!(t.len() >= 2 || fit.evaluations >= 2, "{kind:?}");
        assert!((fit.log_marginal_likelihood - t[t.len() - 1]).abs() < 1e-6 * (1.0 + t[0].abs()));
        // The continuation starts from the best probe, so compare with a default start too.
        let mll = Mll::new(kind, &data.z, data.dim, &data.y[0]);
        let mut start = vec![0.0; mll.n_params()];
        start[mll.n_params() - 2] = f64::ln(0.1);
        let initial = mll.factor(&start).unwrap().mll;
        assert!(fit.log_marginal_likelihood > initial, "{kind:?}");
    }
}

#[test]
fn gp_exact_mll_gradient_matches_finite_differences() {
    let data = Training::new(&Pairs::new(&smooth_dataset(25, 4)).unwrap());
    for kind in KernelKind::ALL {
        let mut mll = Mll::new(kind, &data.z, data.dim, &data.y[0]);
        let theta: Vec<f64> = (0..mll.n_params())
            .map(|i| 0.4 * ((i as f64) * 1.7 + 0.3).sin() - 0.2)
            .collect();
        let at = mll.factor(&theta).unwrap();
        let grad = mll.gradient(&theta, &at);
        for p in 0..theta.len() {
            let h = 1e-5;
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[p] += h;
            tm[p] -= h;
            let fd = (mll.factor(&tp).unwrap().mll - mll.factor(&tm).unwrap().mll) / (2.0 * h);
            assert!(
                (fd - grad[p]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{kind:?} θ{p}: analytic {} vs fd {fd}",
                grad[p]
            );
        }
    }
}

#[test]
fn gp_exact_refuses_more_rows_than_the_limit() {
    let data = cartpole(20, 110, 1);
    let rows = 20 * 109;
    assert!(rows > MAX_ROWS);
    let err = ExactGp
        .fit_checked(&data, &kernel_config(KernelKind::Rbf), 0)
        .err()
        .expect("too many rows");
    let message = err.to_string();
    assert!(
        message.contains(&rows.to_string())
            && message.contains(&MAX_ROWS.to_string())
            && message.contains("ApproximateGP"),
        "{message}"
    );
}

#[test]
fn gp_svgp_elbo_gradient_matches_finite_differences() {
    let layout = Layout { m: 4, d: 2 };
    let mut rng = rng::seeded(11);
    let mut theta = vec![0.0; layout.len()];
    for v in &mut theta[layout.mean()] {
        *v = rng.random_range(-1.0..1.0);
    }
    for col in 0..layout.m {
        for r in col..layout.m {
            theta[layout.chol().start + col * layout.m + r] = if r == col {
                rng.random_range(0.5..1.2)
            } else {
                rng.random_range(-0.3..0.3)
            };
        }
    }
    for v in &mut theta[layout.log_ell()] {
        *v = rng.random_range(-0.3..0.5);
    }
    theta[layout.log_var()] = 0.2;
    theta[layout.constant()] = 0.1;
    theta[layout.log_noise()] = -1.0;
    for v in &mut theta[layout.z()] {
        *v = rng.random_range(-1.5..1.5);
    }
    let x: Vec<f64> = (0..14).map(|_| rng.random_range(-2.0..2.0)).collect();
    let y: Vec<f64> = (0..7).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut grad = vec![0.0; layout.len()];
    batch_elbo(layout, &theta, &x, &y, 20, Some(&mut grad)).unwrap();
    for p in 0..theta.len() {
        let upper = layout.chol().contains(&p) && {
            let k = p - layout.chol().start;
            k / layout.m > k % layout.m
        };
        if upper {
            assert_eq!(grad[p], 0.0);
            continue;
        }
        let h = 1e-6;
        let (mut tp, mut tm) = (theta.clone(), theta.clone());
        tp[p] += h;
        tm[p] -= h;
        let fd = (batch_elbo(layout, &tp, &x, &y, 20, None).unwrap()
            - batch_elbo(layout, &tm, &x, &y, 20, None).unwrap())
            / (2.0 * h);
        assert!(
            (fd - grad[p]).abs() < 1e-6 * (1.0 + fd.abs()),
            "θ{p} ({layout:?}): analytic {} vs fd {fd}",
            grad[p]
        );
    }
}

#[test]
fn gp_svgp_elbo_increases_over_epochs() {
    let data = Training::new(&Pairs::new(&cartpole(20, 80, 2)).unwrap());
    let settings = Settings {
        inducing: 100,
        learning_rate: 0.1,
        epochs: 20,
        batch: 1024,
    };
    for fit in fit_all(&data, &settings, 5).unwrap() {
        let t = &fit.trace;
        assert_eq!(t.len(), 20);
        // Adam at the reference's learning rate oscillates, so compare whole stretches.
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
        assert!(mean(&t[15..]) > mean(&t[..5]) + 0.5, "{t:?}");
        assert!(t[19] > t[0], "{t:?}");
    }
}

#[test]
fn gp_svgp_with_many_inducing_points_approaches_the_exact_gp() {
    let train = smooth_dataset(60, 6);
    let test = smooth_dataset(200, 7);
    let exact = ExactGp
        .fit_checked(&train, &kernel_config(KernelKind::Rbf), 0)
        .unwrap();
    let data = Training::new(&Pairs::new(&train).unwrap());
    let settings = Settings {
        inducing: 60,
        learning_rate: 0.02,
        epochs: 3000,
        batch: 1024,
    };
    let fits = fit_all(&data, &settings, 1).unwrap();
    let sparse = super::GpModel {
        system: train.system().clone(),
        class: "ApproximateGP",
        inputs: data.inputs.clone(),
        outputs: data.outputs.clone(),
        centres: vec![fits[0].inducing.clone()],
        means: vec![super::KernelMean {
            kernel: fits[0].kernel.clone(),
            constant: fits[0].constant,
            weights: fits[0].weights.clone(),
            centres: 0,
        }],
        diagnostics: serde_json::Value::Null,
    };
    let (pe, truth) = predict_all(exact.as_ref(), &test);
    let (ps, _) = predict_all(&sparse, &test);
    let test_pairs = Pairs::new(&test).unwrap();
    let spread = rms(
        &truth,
        &(0..test_pairs.x.nrows())
            .map(|r| test_pairs.x[(r, 0)])
            .collect::<Vec<_>>(),
    );
    let (gap, err_s, err_e) = (rms(&pe, &ps), rms(&ps, &truth), rms(&pe, &truth));
    eprintln!("sparse vs exact {gap:.2e}; errors {err_s:.2e} / {err_e:.2e}; scale {spread:.2e}");
    assert!(gap < 0.05 * spread, "{gap} vs {spread}");
}

/// CPU time of the calling thread (Linux; NaN elsewhere), so timings mean something on a
/// shared machine.
fn thread_cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or(f64::NAN, |ns| ns * 1e-9)
}

/// Timings for the report: `cargo test -p mpcfolio-sysid --release gp_timing -- --ignored
/// --nocapture`.
/// Times `predict_batch` on (up to) 10,000 rows and `jacobians` on 100 rows.
fn time_prediction(model: &dyn Model, data: &Dataset) {
    let pairs = Pairs::new(data).unwrap();
    let rows = pairs.x.nrows().min(10_000);
    let states = crate::common::to_row_major(&pairs.x.rows(0, rows).into_owned());
    let controls = crate::common::to_row_major(&pairs.u.rows(0, rows).into_owned());
    let mut out = vec![0.0; states.len()];
    let cpu = thread_cpu_seconds();
    model.predict_batch(&states, &controls, &mut out);
    let per_row = (thread_cpu_seconds() - cpu) / rows as f64;
    let (n, m) = (pairs.x.ncols(), pairs.u.ncols());
    let (mut next, mut a, mut b) = (vec![0.0; n], vec![0.0; n * n], vec![0.0; n * m]);
    // Too short for the scheduler's CPU accounting: wall clock.
    let start = Instant::now();
    for r in 0..100 {
        model.jacobians(
            &states[r * n..(r + 1) * n],
            &controls[r * m..(r + 1) * m],
            &mut next,
            &mut a,
            &mut b,
        );
    }
    let jac = start.elapsed().as_secs_f64() / 100.0;
    eprintln!(
        "  prediction {:.1} µs/row, jacobians {:.1} µs/call",
        per_row * 1e6,
        jac * 1e6
    );
}

#[test]
#[ignore]
fn gp_timing_exact_1000_and_2000_rows() {
    for (trajectories, steps) in [(40, 26), (40, 51)] {
        let data = cartpole(trajectories, steps, 3);
        let rows = Pairs::new(&data).unwrap().x.nrows();
        let (start, cpu) = (Instant::now(), thread_cpu_seconds());
        let model = ExactGp
            .fit_checked(&data, &kernel_config(KernelKind::Rbf), 0)
            .unwrap();
        eprintln!(
            "exact GP (rbf) on {rows} rows: {:.2} s wall, {:.2} s CPU; {}",
            start.elapsed().as_secs_f64(),
            thread_cpu_seconds() - cpu,
            model.parameters()["diagnostics"]
        );
        time_prediction(model.as_ref(), &data);
    }
}

#[test]
#[ignore]
fn gp_timing_approximate_default_cartpole() {
    let data = cartpole(100, 200, 3);
    let train = data.subset(&(0..67).collect::<Vec<_>>());
    let rows = Pairs::new(&train).unwrap().x.nrows();
    let config = ApproximateGp.space().default_configuration();
    let (start, cpu) = (Instant::now(), thread_cpu_seconds());
    let model = ApproximateGp.fit_checked(&train, &config, 0).unwrap();
    eprintln!(
        "ApproximateGP default on {rows} rows: {:.2} s wall, {:.2} s CPU; {}",
        start.elapsed().as_secs_f64(),
        thread_cpu_seconds() - cpu,
        model.parameters()["diagnostics"]
    );
    time_prediction(model.as_ref(), &train);
    let config = Configuration::new()
        .with("induce_count", 200i64)
        .with("learning_rate", 0.1);
    let cpu = thread_cpu_seconds();
    ApproximateGp.fit_checked(&train, &config, 0).unwrap();
    eprintln!(
        "ApproximateGP induce_count 200: {:.2} s CPU",
        thread_cpu_seconds() - cpu
    );
}

#[test]
fn gp_approximate_survives_extreme_learning_rates() {
    let data = cartpole(5, 30, 1);
    for lr in [1e-5, 10.0] {
        let config = Configuration::new()
            .with("induce_count", 50i64)
            .with("learning_rate", lr);
        match ApproximateGp.fit_checked(&data, &config, 3) {
            Ok(model) => {
                let (pred, _) = predict_all(model.as_ref(), &data);
                assert!(pred.iter().all(|v| v.is_finite()), "lr {lr}");
            }
            Err(e) => assert!(e.to_string().contains("learning_rate"), "lr {lr}: {e}"),
        }
    }
}

/// Writes the cart-pole split of `gp_timing_approximate_default_cartpole` as CSV rows
/// [x, u, x⁺] (train, then test) for a side-by-side run of the reference (GPyTorch), and
/// prints our one-step RMSE on the test part.
#[test]
#[ignore]
fn gp_peer_export_cartpole() {
    let data = cartpole(100, 200, 3);
    let train = data.subset(&(0..67).collect::<Vec<_>>());
    let test = data.subset(&(67..100).collect::<Vec<_>>());
    for (name, part) in [("train", &train), ("test", &test)] {
        let p = Pairs::new(part).unwrap();
        let mut text = String::new();
        for r in 0..p.x.nrows() {
            let row: Vec<String> =
                p.x.row(r)
                    .iter()
                    .chain(p.u.row(r).iter())
                    .chain(p.next.row(r).iter())
                    .map(|v| format!("{v:e}"))
                    .collect();
            text.push_str(&row.join(","));
            text.push('\n');
        }
        std::fs::write(format!("/tmp/gp_peer_{name}.csv"), text).unwrap();
    }
    for seed in 0..4 {
        let model = ApproximateGp
            .fit_checked(&train, &ApproximateGp.space().default_configuration(), seed)
            .unwrap();
        let (pred, truth) = predict_all(model.as_ref(), &test);
        let n = 4;
        let per_dim: Vec<f64> = (0..n)
            .map(|j| {
                let (a, b): (Vec<f64>, Vec<f64>) = pred
                    .iter()
                    .zip(&truth)
                    .skip(j)
                    .step_by(n)
                    .map(|(x, y)| (*x, *y))
                    .unzip();
                rms(&a, &b).powi(2)
            })
            .collect();
        eprintln!(
            "ours, seed {seed}: one-step RMSE sqrt(Σ MSE) = {:.4e}, per-dim MSE {:?}",
            per_dim.iter().sum::<f64>().sqrt(),
            per_dim
                .iter()
                .map(|v| format!("{v:.2e}"))
                .collect::<Vec<_>>()
        );
    }
}
