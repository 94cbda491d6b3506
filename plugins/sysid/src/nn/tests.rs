//! Tests of the network and its trainer (names carry `mlp` so the MLP test filter runs them).

use super::net::BN_MOMENTUM;
use super::train::{Adam, Workspace};
use super::Precision;
use super::*;
use mpcfolio_core::rng::{seeded, Rng};
use rand_distr::{Distribution, StandardNormal};

fn arch(activation: Activation, batchnorm: bool) -> Architecture {
    Architecture {
        inputs: 3,
        hidden: vec![6, 5],
        outputs: 2,
        activation,
        batchnorm,
    }
}

fn normal(rng: &mut Rng, len: usize, scale: f64) -> Vec<f64> {
    (0..len)
        .map(|_| {
            let v: f64 = StandardNormal.sample(&mut *rng);
            scale * v
        })
        .collect::<Vec<f64>>()
}

#[test]
fn mlp_backward_matches_finite_differences() {
    for batchnorm in [false, true] {
        for activation in Activation::ALL {
            let mut rng = seeded(11);
            let mut net = Network::new(&arch(activation, batchnorm), &mut rng);
            // Move γ and β off (1, 0) so their gradients are exercised in general position.
            for layer in net.layers.clone() {
                if let Some((g, b)) = layer.bn {
                    for j in 0..layer.outputs {
                        net.params[g + j] = 1.0 + 0.3 * (j as f64 - 2.0);
                        net.params[b + j] = 0.1 * j as f64;
                    }
                }
            }
            let rows = 7;
            let mut ws = Workspace::<f64>::new(&net, rows);
            ws.x.copy_from_slice(&normal(&mut rng, rows * 3, 1.5));
            // Targets far enough to put some residuals past the Huber threshold.
            ws.y.copy_from_slice(&normal(&mut rng, rows * 2, 2.0));
            ws.loss_and_grad(&net, &net.params, rows);
            let grad = ws.grad.clone();
            let h = 1e-6;
            for (i, &analytic) in grad.iter().enumerate() {
                let orig = net.params[i];
                net.params[i] = orig + h;
                let plus = ws.loss_and_grad(&net, &net.params, rows);
                net.params[i] = orig - h;
                let minus = ws.loss_and_grad(&net, &net.params, rows);
                net.params[i] = orig;
                let fd = (plus - minus) / (2.0 * h);
                assert!(
                    (fd - analytic).abs() < 1e-7 + 1e-5 * fd.abs(),
                    "{activation:?}, batchnorm {batchnorm}: parameter {i}: backward \
                     {analytic} vs finite differences {fd}"
                );
            }
        }
    }
}

/// Training's single-precision pass computes the gradient the double one does, to f32's
/// rounding: for every activation, with and without batch normalisation.
#[test]
fn mlp_single_precision_gradient_matches_double() {
    for batchnorm in [false, true] {
        for activation in Activation::ALL {
            let mut rng = seeded(12);
            let net = Network::new(&arch(activation, batchnorm), &mut rng);
            let rows = 9;
            let x = normal(&mut rng, rows * 3, 1.5);
            let y = normal(&mut rng, rows * 2, 2.0);
            let mut double = Workspace::<f64>::new(&net, rows);
            double.x.copy_from_slice(&x);
            double.y.copy_from_slice(&y);
            let loss = double.loss_and_grad(&net, &net.params, rows);
            let mut single = Workspace::<f32>::new(&net, rows);
            let to32 = |v: &[f64]| v.iter().map(|&v| v as f32).collect::<Vec<f32>>();
            single.x.copy_from_slice(&to32(&x));
            single.y.copy_from_slice(&to32(&y));
            let loss32 = single.loss_and_grad(&net, &to32(&net.params), rows);
            assert!(
                (loss - loss32).abs() < 1e-5 * (1.0 + loss),
                "loss {loss} vs {loss32}"
            );
            let scale = double.grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            for (i, (&g, &g32)) in double.grad.iter().zip(&single.grad).enumerate() {
                assert!(
                    (g - f64::from(g32)).abs() < 1e-4 * scale,
                    "{activation:?}, batchnorm {batchnorm}: parameter {i}: {g} vs {g32}"
                );
            }
        }
    }
}

#[test]
fn mlp_network_jacobian_matches_finite_differences() {
    for batchnorm in [false, true] {
        for activation in Activation::ALL {
            let mut rng = seeded(3);
            let a = arch(activation, batchnorm);
            let mut net = Network::new(&a, &mut rng);
            // A few steps give non-trivial running statistics.
            let x = normal(&mut rng, 40 * 3, 1.0);
            let y = normal(&mut rng, 40 * 2, 1.0);
            let settings = TrainSettings {
                epochs: 3,
                batch_size: 8,
                lr: 1e-2,
                precision: Precision::Double,
            };
            train(&mut net, &x, &y, &settings, &mut rng);
            let point = normal(&mut rng, 3, 1.0);
            let inference = Inference::new(&net);
            let mut work = vec![0.0; inference.jacobian_workspace_len(&net)];
            let (mut out, mut jac) = (vec![0.0; 2], vec![0.0; 2 * 3]);
            inference.jacobian(&net, &point, &mut out, &mut jac, &mut work);
            let mut plain = vec![0.0; 2];
            net.predict(&point, 1, &mut plain);
            assert_eq!(out, plain, "the Jacobian's output is the prediction");
            for j in 0..3 {
                let h = 1e-6;
                let (mut p, mut m) = (point.clone(), point.clone());
                p[j] += h;
                m[j] -= h;
                let (mut op, mut om) = (vec![0.0; 2], vec![0.0; 2]);
                net.predict(&p, 1, &mut op);
                net.predict(&m, 1, &mut om);
                for i in 0..2 {
                    let fd = (op[i] - om[i]) / (2.0 * h);
                    assert!(
                        (fd - jac[i * 3 + j]).abs() < 1e-6 * (1.0 + fd.abs()),
                        "{activation:?} bn {batchnorm}: J[{i},{j}] {} vs {fd}",
                        jac[i * 3 + j]
                    );
                }
            }
        }
    }
}

#[test]
fn mlp_training_forward_equals_inference_without_batchnorm() {
    let mut rng = seeded(5);
    let net = Network::new(&arch(Activation::Tanh, false), &mut rng);
    let rows = 9;
    let mut ws = Workspace::<f64>::new(&net, rows);
    ws.x.copy_from_slice(&normal(&mut rng, rows * 3, 1.0));
    ws.y.copy_from_slice(&normal(&mut rng, rows * 2, 1.0));
    let loss = ws.loss_and_grad(&net, &net.params, rows);
    let mut out = vec![0.0; rows * 2];
    net.predict(&ws.x, rows, &mut out);
    assert!((huber_loss(&out, &ws.y) - loss).abs() < 1e-14);
}

#[test]
fn mlp_learns_a_smooth_function() {
    let mut rng = seeded(8);
    let rows = 600;
    let x = normal(&mut rng, rows * 2, 1.0);
    let y: Vec<f64> = x
        .chunks(2)
        .map(|p| (2.0 * p[0]).sin() * p[1].cos())
        .collect();
    let a = Architecture {
        inputs: 2,
        hidden: vec![32, 32],
        outputs: 1,
        activation: Activation::Tanh,
        batchnorm: false,
    };
    let mut net = Network::new(&a, &mut rng);
    let mut out = vec![0.0; rows];
    net.predict(&x, rows, &mut out);
    let before = huber_loss(&out, &y);
    let settings = TrainSettings {
        epochs: 150,
        batch_size: 64,
        lr: 1e-2,
        precision: Precision::Single,
    };
    let report = train(&mut net, &x, &y, &settings, &mut rng);
    assert_eq!(report.epoch_loss.len(), 150);
    assert_eq!(report.steps, 150 * 10);
    assert!(report.epoch_loss[149] < 0.1 * report.epoch_loss[0]);
    net.predict(&x, rows, &mut out);
    let mse = out
        .iter()
        .zip(&y)
        .map(|(p, t)| (p - t).powi(2))
        .sum::<f64>()
        / rows as f64;
    let variance = y.iter().map(|t| t * t).sum::<f64>() / rows as f64;
    assert!(
        mse < 0.02 * variance,
        "mse {mse}, variance {variance}, loss before {before}"
    );
}

#[test]
fn mlp_adam_first_step_is_the_pytorch_update() {
    let mut adam = Adam::new(0.01, 3);
    let mut p = vec![1.0, -2.0, 0.5];
    let g = [0.3, -4.0, 0.0];
    adam.step(&mut p, &g);
    // After one step m̂ = g and v̂ = g², so p ← p − lr·g/(|g| + ε).
    let expect = [
        1.0 - 0.01 * 0.3 / (0.3 + 1e-8),
        -2.0 + 0.01 * 4.0 / (4.0 + 1e-8),
        0.5,
    ];
    // The step is single precision: within its rounding of the 0.01 step.
    for (a, b) in p.iter().zip(expect) {
        assert!(
            (a - b).abs() < 0.01 * 2.0 * f64::from(f32::EPSILON),
            "{a} vs {b}"
        );
    }
}

#[test]
fn mlp_huber_loss_has_both_branches() {
    let loss = huber_loss(&[0.5, 2.0, -3.0, 1.0], &[0.0; 4]);
    assert!((loss - (0.125 + 1.5 + 2.5 + 0.5) / 4.0).abs() < 1e-15);
}

#[test]
fn mlp_batchnorm_running_statistics_follow_pytorch() {
    let mut rng = seeded(2);
    let a = Architecture {
        inputs: 2,
        hidden: vec![3],
        outputs: 1,
        activation: Activation::Relu,
        batchnorm: true,
    };
    let mut net = Network::new(&a, &mut rng);
    let rows = 5;
    let mut ws = Workspace::<f64>::new(&net, rows);
    ws.x.copy_from_slice(&normal(&mut rng, rows * 2, 1.0));
    ws.loss_and_grad(&net, &net.params, rows);
    ws.update_running_stats(&mut net, rows);
    let layer = &net.layers[0];
    for j in 0..3 {
        let z: Vec<f64> = (0..rows)
            .map(|r| {
                net.params[layer.b + j]
                    + (0..2)
                        .map(|i| net.params[layer.w + j * 2 + i] * ws.x[r * 2 + i])
                        .sum::<f64>()
            })
            .collect();
        let mean = z.iter().sum::<f64>() / rows as f64;
        let unbiased = z.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (rows - 1) as f64;
        assert!((net.running_mean[0][j] - BN_MOMENTUM * mean).abs() < 1e-14);
        let var = (1.0 - BN_MOMENTUM) + BN_MOMENTUM * unbiased;
        assert!((net.running_var[0][j] - var).abs() < 1e-14);
    }
}

#[test]
fn mlp_initialisation_is_pytorch_default() {
    let a = Architecture {
        inputs: 100,
        hidden: vec![200],
        outputs: 3,
        activation: Activation::Relu,
        batchnorm: true,
    };
    let net = Network::new(&a, &mut seeded(0));
    let layer = &net.layers[0];
    let w = net.weight(layer);
    let bound = 0.1;
    assert!(w.iter().all(|v| v.abs() < bound));
    let var = w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64;
    assert!((var - bound * bound / 3.0).abs() < 0.05 * bound * bound / 3.0);
    assert!(net.bias(layer).iter().all(|v| v.abs() < bound));
    let (g, b) = layer.bn.unwrap();
    assert!(net.params[g..g + 200].iter().all(|&v| v == 1.0));
    assert!(net.params[b..b + 200].iter().all(|&v| v == 0.0));
    let out = &net.layers[1];
    let bound = 1.0 / 200f64.sqrt();
    assert!(net.weight(out).iter().all(|v| v.abs() < bound));
}

#[test]
fn mlp_network_json_round_trip_is_exact() {
    let mut rng = seeded(4);
    let mut net = Network::new(&arch(Activation::Selu, true), &mut rng);
    let x = normal(&mut rng, 20 * 3, 1.0);
    let y = normal(&mut rng, 20 * 2, 1.0);
    let settings = TrainSettings {
        epochs: 2,
        batch_size: 8,
        lr: 1e-2,
        precision: Precision::Double,
    };
    train(&mut net, &x, &y, &settings, &mut rng);
    let text = serde_json::to_string(&net.to_json()).unwrap();
    let back = Network::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
    assert_eq!(back.params, net.params);
    assert_eq!(back.running_var, net.running_var);
    let bad = serde_json::json!({"architecture": a_json(), "layers": []});
    assert!(Network::from_json(&bad).is_err());
}

fn a_json() -> serde_json::Value {
    serde_json::to_value(arch(Activation::Relu, false)).unwrap()
}

#[test]
fn mlp_batches_keep_the_last_partial_one() {
    let mut rng = seeded(6);
    let rows = 129;
    let x = normal(&mut rng, rows * 3, 1.0);
    let y = normal(&mut rng, rows * 2, 1.0);
    let settings = TrainSettings {
        epochs: 2,
        batch_size: 64,
        lr: 1e-3,
        precision: Precision::Double,
    };
    // 64 + 64 + 1 rows; batch normalisation cannot use the batch of one.
    for (batchnorm, steps) in [(false, 3), (true, 2)] {
        let mut net = Network::new(&arch(Activation::Relu, batchnorm), &mut rng);
        let report = train(&mut net, &x, &y, &settings, &mut rng);
        assert_eq!(report.steps, 2 * steps, "batchnorm {batchnorm}");
        assert!(report.epoch_loss.iter().all(|l| l.is_finite()));
    }
}
