//! The four BO benchmark problems, exactly as `bench/peers/problems.py` defines them for SMAC3
//! (formulas in `bench/peers/README.md`); their spaces are the files ConfigSpace wrote.

use mpcfolio_core::space::Configuration;
use std::f64::consts::PI;

pub const PROBLEMS: [&str; 4] = ["branin", "hartmann6", "mixed10", "autoselect"];

fn f(c: &Configuration, name: &str) -> f64 {
    c.get(name)
        .and_then(|v| v.as_f64())
        .unwrap_or_else(|| panic!("`{name}` is not an active number in {c}"))
}

fn s<'a>(c: &'a Configuration, name: &str) -> &'a str {
    c.get(name)
        .and_then(|v| v.as_str())
        .unwrap_or_else(|| panic!("`{name}` is not an active string in {c}"))
}

pub fn objective(problem: &str, c: &Configuration) -> f64 {
    match problem {
        "branin" => branin(f(c, "x1"), f(c, "x2")),
        "hartmann6" => {
            let x: Vec<f64> = (0..6).map(|j| f(c, &format!("x{j}"))).collect();
            hartmann6(&x)
        }
        "mixed10" => mixed10(c),
        "autoselect" => autoselect(c),
        other => panic!("unknown problem {other}"),
    }
}

pub fn known_minimum(problem: &str) -> f64 {
    match problem {
        "branin" => 0.397_887_357_729_738,
        "hartmann6" => -3.32237,
        _ => 0.0,
    }
}

fn branin(x1: f64, x2: f64) -> f64 {
    let b = 5.1 / (4.0 * PI * PI);
    let c = 5.0 / PI;
    let t = 1.0 / (8.0 * PI);
    (x2 - b * x1 * x1 + c * x1 - 6.0).powi(2) + 10.0 * (1.0 - t) * x1.cos() + 10.0
}

fn hartmann6(x: &[f64]) -> f64 {
    const ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
    const A: [[f64; 6]; 4] = [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ];
    const P: [[f64; 6]; 4] = [
        [1312.0, 1696.0, 5569.0, 124.0, 8283.0, 5886.0],
        [2329.0, 4135.0, 8307.0, 3736.0, 1004.0, 9991.0],
        [2348.0, 1451.0, 3522.0, 2883.0, 3047.0, 6650.0],
        [4047.0, 8828.0, 8732.0, 5743.0, 1091.0, 381.0],
    ];
    -(0..4)
        .map(|i| {
            let inner: f64 = (0..6)
                .map(|j| A[i][j] * (x[j] - 1e-4 * P[i][j]).powi(2))
                .sum();
            ALPHA[i] * (-inner).exp()
        })
        .sum::<f64>()
}

fn mixed10(c: &Configuration) -> f64 {
    let u = [
        (f(c, "x0") - 1.0) / 5.0,
        (f(c, "x1") + 2.0) / 5.0,
        (f(c, "x2") - 0.5) / 5.0,
        (f(c, "x3") - 3.0) / 5.0,
        (f(c, "x4") + 1.5) / 5.0,
        (f(c, "x5").log10() + 1.0) / 2.0,
    ];
    let mut v: f64 = u.iter().map(|u| u * u).sum();
    v += (0..5)
        .map(|i| (u[i + 1] - u[i] * u[i]).powi(2))
        .sum::<f64>();
    v += ((f(c, "n0") - 7.0) / 13.0).powi(2) + ((f(c, "n1").log2() - 6.0) / 4.0).powi(2);
    v += match s(c, "c0") {
        "a" => 0.5,
        "b" => 0.0,
        _ => 1.0,
    };
    v + match s(c, "c1") {
        "red" => 1.5,
        "green" => 0.75,
        "blue" => 0.0,
        _ => 0.25,
    }
}

fn autoselect(c: &Configuration) -> f64 {
    let on = |name: &str| s(c, name) == "true";
    match s(c, "model") {
        "MLP" => {
            let layers: usize = s(c, "MLP:n_hidden_layers").parse().expect("layer count");
            let pl = [0.40, 0.15, 0.00, 0.10][layers - 1];
            let targets = [200.0, 120.0, 64.0, 32.0];
            let sizes: f64 = (1..=layers)
                .map(|k| ((f(c, &format!("MLP:hidden_size_{k}")) - targets[k - 1]) / 120.0).powi(2))
                .sum();
            let pn = match s(c, "MLP:nonlintype") {
                "tanh" => 0.0,
                "relu" => 0.05,
                "selu" => 0.10,
                _ => 0.20,
            };
            let pb = if on("MLP:batchnorm") { 0.05 } else { 0.0 };
            pl + sizes + pn + 0.05 * (f(c, "MLP:lr").log10() + 2.5).powi(2) + pb
        }
        "ARX" => 1.0 + ((f(c, "ARX:history") - 4.0) / 3.0).powi(2),
        "Koopman" => {
            let method = s(c, "Koopman:method");
            let pm = match method {
                "lstsq" => 0.20,
                "lasso" => 0.0,
                _ => 0.10,
            };
            let lasso = if method == "lasso" {
                0.02 * (f(c, "Koopman:lasso_alpha").log10() + 3.0).powi(2)
            } else {
                0.0
            };
            let poly = if on("Koopman:poly_basis") {
                ((f(c, "Koopman:poly_degree") - 4.0) / 4.0).powi(2)
            } else {
                0.10
            };
            let trig = if on("Koopman:trig_basis") {
                0.05 + ((f(c, "Koopman:trig_freq") - 2.0) / 4.0).powi(2)
            } else {
                0.0
            };
            0.30 + pm + lasso + poly + trig
        }
        "SINDy" => {
            let pt = if s(c, "SINDy:time_mode") == "discrete" {
                0.0
            } else {
                0.10
            };
            let poly = if on("SINDy:poly_basis") {
                ((f(c, "SINDy:poly_degree") - 3.0) / 4.0).powi(2)
            } else {
                0.10
            };
            let trig = if on("SINDy:trig_basis") {
                ((f(c, "SINDy:trig_freq") - 1.0) / 4.0).powi(2)
            } else {
                0.05
            };
            0.50 + pt + 0.05 * (f(c, "SINDy:threshold").log10() + 2.0).powi(2) + poly + trig
        }
        _ => {
            0.80 + ((f(c, "ApproximateGP:induce_count") - 120.0) / 50.0).powi(2)
                + ((f(c, "ApproximateGP:learning_rate") - 0.5) / 5.0).powi(2)
        }
    }
}
