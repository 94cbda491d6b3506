//! The plugin-author kit's conformance checks: any model class, built in or loaded, must pass
//! them. Each returns a message naming the class, configuration and check that failed.

use super::{
    finite_difference_jacobians, finite_difference_rows, finite_difference_workspace_len, Model,
    ModelClass,
};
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
        let checked = space
            .check(config)
            .map_err(|e| fail(class, config, format!("invalid configuration: {e}")))?;
        let model = class
            .fit(data, &checked, 7)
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
            .fit(data, &checked, 7)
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
            .load(system, &checked, &parsed)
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
            let mut work = vec![
                0.0;
                finite_difference_workspace_len(d, m)
                    + model.workspace_len(finite_difference_rows(d, m))
            ];
            finite_difference_jacobians(
                model.as_ref(),
                s,
                u,
                &mut next_fd,
                &mut a_fd,
                &mut b_fd,
                &mut work,
            );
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

/// A short closed loop: a model of `class` fitted to `data` (default configuration, seed 7)
/// drives a controller of `optimizer` (its default configuration) towards the data's first
/// state for `steps` steps, on the model itself as the plant. Checks that every control is
/// finite and within the bounds (the data's control range), that the controller never
/// fails, and that a second run with the same seeds gives the same controls.
pub fn check_closed_loop(
    class: &dyn ModelClass,
    optimizer: &dyn super::OptimizerClass,
    data: &Dataset,
    steps: usize,
) -> Result<(), String> {
    use crate::control::closed_loop::{run, Episode, ModelPlant, Termination};
    use crate::control::cost::QuadraticCost;
    use crate::control::{Ocp, Task, TaskScore};
    use std::sync::Arc;

    let config = class.space().default_valid();
    let what = |e: String| {
        format!(
            "closed loop of model class `{}` with optimizer `{}`: {e}",
            class.name(),
            optimizer.name()
        )
    };
    let system = data.system();
    let (n, m) = (system.n(), system.m());
    let model: Arc<dyn Model> = Arc::from(
        class
            .fit(data, &config, 7)
            .map_err(|e| what(format!("fit failed: {e}")))?,
    );
    let goal = data.trajectories()[0].state(0).to_vec();
    let cost = QuadraticCost::diagonal(&vec![1.0; n], &vec![0.1; m], &vec![1.0; n], &goal)
        .map_err(|e| what(e.to_string()))?;
    let (_, control_ranges) = data.ranges();
    let bounds: Vec<(f64, f64)> = control_ranges
        .iter()
        .map(|&(lo, hi)| {
            if lo < hi {
                (lo, hi)
            } else {
                (lo - 1.0, hi + 1.0)
            }
        })
        .collect();
    let start = data.trajectories()[0].state(data.trajectories()[0].len() / 2);
    let task = Task {
        initial_state: start.to_vec(),
        steps,
        score: TaskScore::StepsOutsideBox {
            lower: vec![f64::NEG_INFINITY; n],
            upper: vec![f64::INFINITY; n],
        },
    };
    let mut controls = Vec::new();
    for _ in 0..2 {
        let ocp = Ocp::new(Arc::new(cost.clone()), bounds.clone(), None, system.dt)
            .map_err(|e| what(e.to_string()))?;
        let mut controller = optimizer
            .build(&optimizer.space().default_valid(), model.clone(), ocp, 7)
            .map_err(|e| what(format!("build failed: {e}")))?;
        let mut plant = ModelPlant::new(model.as_ref());
        let episode = Episode {
            task: &task,
            model: model.as_ref(),
            state_bounds: None,
            reward: None,
            deadline: None,
        };
        let rollout =
            run(&mut plant, controller.as_mut(), episode).map_err(|e| what(e.to_string()))?;
        if let Termination::ControllerFailed { step, reason } = &rollout.termination {
            return Err(what(format!(
                "the controller failed at step {step}: {reason}"
            )));
        }
        for (i, u) in rollout.controls.chunks(m).enumerate() {
            for (j, (v, (lo, hi))) in u.iter().zip(&bounds).enumerate() {
                if !(v.is_finite() && lo <= v && v <= hi) {
                    return Err(what(format!(
                        "step {i}: control {j} = {v} outside [{lo}, {hi}]"
                    )));
                }
            }
        }
        controls.push(rollout.controls);
    }
    if controls[0] != controls[1] {
        return Err(what(
            "two runs with one seed chose different controls".into(),
        ));
    }
    Ok(())
}

/// A simulator's sessions: a step has the system's dimensions, is finite from a finite
/// state, and two sessions agree on the same step (no hidden shared state).
pub fn check_simulator(sim: &dyn super::Simulator, x: &[f64]) -> Result<(), String> {
    let what = |e: String| format!("simulator `{}`: {e}", sim.name());
    let system = sim.system();
    let (n, m) = (system.n(), system.m());
    if x.len() != n {
        return Err(what(format!("{} state values for {n} states", x.len())));
    }
    if sim.control_bounds().len() != m {
        return Err(what(format!(
            "{} control bounds for {m} controls",
            sim.control_bounds().len()
        )));
    }
    let u: Vec<f64> = sim
        .control_bounds()
        .iter()
        .map(|&(lo, hi)| 0.0f64.clamp(lo, hi))
        .collect();
    let mut next = Vec::new();
    for _ in 0..2 {
        let mut session = sim.session().map_err(|e| what(e.to_string()))?;
        let mut x_next = vec![f64::NAN; n];
        if let super::StepStatus::Unstable(why) = session.step(x, &u, &mut x_next) {
            return Err(what(format!("unstable first step: {why}")));
        }
        if let Some(i) = x_next.iter().position(|v| !v.is_finite()) {
            return Err(what(format!("non-finite next state at entry {i}")));
        }
        next.push(x_next);
    }
    if next[0] != next[1] {
        return Err(what("two sessions step the same state differently".into()));
    }
    Ok(())
}

/// A benchmark: its task fits its simulator, initial states are finite and repeat under a
/// seed, and its simulator passes `check_simulator` from the task's initial state.
pub fn check_benchmark(bench: &dyn super::Benchmark) -> Result<(), String> {
    let what = |e: String| format!("benchmark `{}`: {e}", bench.name());
    let sim = bench.simulator().map_err(|e| what(e.to_string()))?;
    let n = sim.system().n();
    let task = bench.task();
    if task.initial_state.len() != n || task.steps == 0 {
        return Err(what(format!(
            "task of {} initial values and {} steps for {n} states",
            task.initial_state.len(),
            task.steps
        )));
    }
    let mut draws = Vec::new();
    for _ in 0..2 {
        let mut rng = crate::rng::seeded(11);
        let mut x0 = vec![f64::NAN; n];
        bench.sample_data_initial_state(&mut rng, &mut x0);
        if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
            return Err(what(format!("non-finite initial state at entry {i}")));
        }
        draws.push(x0);
    }
    if draws[0] != draws[1] {
        return Err(what("one seed drew two initial states".into()));
    }
    check_simulator(sim, &task.initial_state).map_err(what)
}
