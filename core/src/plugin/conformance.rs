//! The plugin-author kit's conformance checks: any model class, built in or loaded, must pass
//! them. Each returns a message naming the class, configuration and check that failed.

use super::{finite_difference_jacobians, Model, ModelClass};
use crate::data::Dataset;
use crate::space::Configuration;

fn fail(class: &dyn ModelClass, config: &Configuration, what: String) -> String {
    format!("model class `{}` with {config}: {what}", class.name())
}

/// Model states and controls at a spread of rows of the data, as flat batches.
fn sample_rows(model: &dyn Model, data: &Dataset) -> (Vec<f64>, Vec<f64>, usize) {
    let (d, m) = (model.state_dim(), data.system().m());
    let mut states = Vec::new();
    let mut controls = Vec::new();
    let mut rows = 0;
    for traj in data.trajectories().iter().take(4) {
        for t in [0, 1, traj.len() / 2, traj.len() - 2] {
            let mut s = vec![0.0; d];
            model.state_at(traj, t, &mut s);
            states.extend(s);
            controls.extend_from_slice(traj.control(t));
            rows += 1;
        }
    }
    debug_assert_eq!(controls.len(), rows * m);
    (states, controls, rows)
}

fn predictions(model: &dyn Model, states: &[f64], controls: &[f64], rows: usize) -> Vec<f64> {
    let mut out = vec![0.0; rows * model.state_dim()];
    model.predict_batch(states, controls, &mut out);
    out
}

/// Runs every check on `configs` (the class's default configuration is always included).
pub fn check_model_class(
    class: &dyn ModelClass,
    data: &Dataset,
    configs: &[Configuration],
) -> Result<(), String> {
    let space = class.space();
    let mut all = vec![space.default_configuration()];
    all.extend(configs.iter().cloned());
    let system = data.system();
    let (n, m) = (system.n(), system.m());
    for config in &all {
        space
            .validate(config)
            .map_err(|e| fail(class, config, format!("invalid configuration: {e}")))?;
        let model = class
            .fit(data, config, 7)
            .map_err(|e| fail(class, config, format!("fit failed: {e}")))?;
        let d = model.state_dim();
        if d < n || model.history() == 0 {
            return Err(fail(
                class,
                config,
                format!("state_dim {d} < n {n} or history 0"),
            ));
        }
        if model.system() != system {
            return Err(fail(
                class,
                config,
                "the model's system differs from the data's".into(),
            ));
        }
        // The observation leads the model state, padded rows included.
        for traj in data.trajectories().iter().take(2) {
            for t in 0..traj.len().min(model.history() + 1) {
                let mut s = vec![0.0; d];
                model.state_at(traj, t, &mut s);
                if s[..n] != *traj.state(t) {
                    return Err(fail(
                        class,
                        config,
                        format!("state_at(t = {t}) does not start with x_t"),
                    ));
                }
            }
        }
        let (states, controls, rows) = sample_rows(model.as_ref(), data);
        let first = predictions(model.as_ref(), &states, &controls, rows);
        if let Some(bad) = first.iter().position(|v| !v.is_finite()) {
            return Err(fail(
                class,
                config,
                format!("non-finite prediction at entry {bad}"),
            ));
        }
        // Batch prediction equals row-by-row prediction.
        for r in 0..rows {
            let one = predictions(
                model.as_ref(),
                &states[r * d..(r + 1) * d],
                &controls[r * m..(r + 1) * m],
                1,
            );
            let batch = &first[r * d..(r + 1) * d];
            if one
                .iter()
                .zip(batch)
                .any(|(a, b)| (a - b).abs() > 1e-9 * (1.0 + b.abs()))
            {
                return Err(fail(
                    class,
                    config,
                    format!("row {r}: batch and single predictions differ"),
                ));
            }
        }
        // Determinism under a seed.
        let again = class
            .fit(data, config, 7)
            .map_err(|e| fail(class, config, format!("refit failed: {e}")))?;
        if predictions(again.as_ref(), &states, &controls, rows) != first {
            return Err(fail(
                class,
                config,
                "two fits with one seed predict differently".into(),
            ));
        }
        // Save/load round trip through JSON text.
        let text = serde_json::to_string(&model.parameters())
            .map_err(|e| fail(class, config, e.to_string()))?;
        let parsed: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| fail(class, config, e.to_string()))?;
        let loaded = class
            .load(system, config, &parsed)
            .map_err(|e| fail(class, config, format!("load failed: {e}")))?;
        if predictions(loaded.as_ref(), &states, &controls, rows) != first {
            return Err(fail(
                class,
                config,
                "a saved and loaded model predicts differently".into(),
            ));
        }
        // Jacobians against central differences.
        for r in 0..rows.min(6) {
            let (s, u) = (&states[r * d..(r + 1) * d], &controls[r * m..(r + 1) * m]);
            let (mut next, mut a, mut b) = (vec![0.0; d], vec![0.0; d * d], vec![0.0; d * m]);
            model.jacobians(s, u, &mut next, &mut a, &mut b);
            let (mut next_fd, mut a_fd, mut b_fd) =
                (vec![0.0; d], vec![0.0; d * d], vec![0.0; d * m]);
            finite_difference_jacobians(model.as_ref(), s, u, &mut next_fd, &mut a_fd, &mut b_fd);
            let scale = a_fd
                .iter()
                .chain(&b_fd)
                .fold(1.0f64, |acc, v| acc.max(v.abs()));
            for (what, ours, fd) in [("∂s⁺/∂s", &a, &a_fd), ("∂s⁺/∂u", &b, &b_fd)] {
                if let Some(i) = ours
                    .iter()
                    .zip(fd.iter())
                    .position(|(x, y)| (x - y).abs() > 1e-4 * scale)
                {
                    return Err(fail(
                        class,
                        config,
                        format!(
                            "row {r}: {what}[{i}] = {} but finite differences give {}",
                            ours[i], fd[i]
                        ),
                    ));
                }
            }
            if next
                .iter()
                .zip(&first[r * d..(r + 1) * d])
                .any(|(x, y)| (x - y).abs() > 1e-9 * (1.0 + y.abs()))
            {
                return Err(fail(
                    class,
                    config,
                    format!("row {r}: jacobians' next state differs from predict"),
                ));
            }
        }
        // A linear model's form reproduces its predictions.
        if class.capabilities().linear {
            let form = model.linear_form().ok_or_else(|| {
                fail(
                    class,
                    config,
                    "claims to be linear but has no linear_form".into(),
                )
            })?;
            for r in 0..rows {
                let (s, u) = (&states[r * d..(r + 1) * d], &controls[r * m..(r + 1) * m]);
                for i in 0..d {
                    let v: f64 = (0..d).map(|j| form.a[i * d + j] * s[j]).sum::<f64>()
                        + (0..m).map(|j| form.b[i * m + j] * u[j]).sum::<f64>()
                        + form.c[i];
                    let p = first[r * d + i];
                    if (v - p).abs() > 1e-8 * (1.0 + p.abs()) {
                        return Err(fail(
                            class,
                            config,
                            format!("row {r}: linear form gives {v}, predict {p}"),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}
