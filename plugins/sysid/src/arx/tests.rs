use super::*;
use crate::common::cartpole;
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::space::Configuration;

pub(crate) fn double_integrator(trajectories: usize, steps: usize) -> Dataset {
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
            seed: 11,
            input: Default::default(),
            on_unstable: Default::default(),
        },
        &|| {},
    )
    .unwrap()
    .dataset
}

/// Seconds per 3-fold CV evaluation (3 fits on 2/3 of the trajectories, one-step
/// predictions of every held-out transition), best of `repeats`, on one thread; with the
/// one-step RMSE for a sanity check. Fold datasets are built outside the clock.
pub(crate) fn time_cv(
    class: &dyn ModelClass,
    config: &Configuration,
    data: &Dataset,
    repeats: usize,
) -> (f64, f64) {
    use mpcfolio_core::data::k_fold;
    let folds = k_fold(data.trajectories().len(), 3, 0).unwrap();
    let sets: Vec<_> = folds
        .iter()
        .map(|f| (data.subset(&f.train), data.subset(&f.test)))
        .collect();
    let (n, m) = (data.system().n(), data.system().m());
    // Evaluation buffers sized for the largest fold, allocated once outside the clock (an
    // evaluator reuses them; fresh ~200 KB buffers per fold would time page faults).
    let most = sets
        .iter()
        .map(|(_, test)| test.trajectories().iter().map(|t| t.len()).sum::<usize>())
        .max()
        .unwrap();
    let d_max = 64 * n;
    let mut states = vec![0.0; most * d_max];
    let mut out = vec![0.0; most * d_max];
    let mut controls = vec![0.0; most * m];
    let mut targets = vec![0.0; most * n];
    let mut best = f64::INFINITY;
    let mut rmse = 0.0;
    for _ in 0..repeats {
        let start = std::time::Instant::now();
        let (mut sq, mut count) = (0.0, 0usize);
        for (train, test) in &sets {
            let model = class.fit_checked(train, config, 0).unwrap();
            let (d, k) = (model.state_dim(), model.history());
            assert!(d <= d_max, "state dimension {d} exceeds the timing buffers");
            let mut rows = 0;
            for traj in test.trajectories() {
                for t in k - 1..traj.len() - 1 {
                    let r = rows;
                    model.state_at(traj, t, &mut states[r * d..(r + 1) * d]);
                    copy(
                        &mut controls[r * m..(r + 1) * m],
                        &traj.controls[t * m..(t + 1) * m],
                    );
                    copy(
                        &mut targets[r * n..(r + 1) * n],
                        &traj.states[(t + 1) * n..(t + 2) * n],
                    );
                    rows += 1;
                }
            }
            model.predict_batch(
                &states[..rows * d],
                &controls[..rows * m],
                &mut out[..rows * d],
            );
            for r in 0..rows {
                for i in 0..n {
                    sq += (out[r * d + i] - targets[r * n + i]).powi(2);
                }
            }
            count += rows;
        }
        best = best.min(start.elapsed().as_secs_f64());
        rmse = (sq / count as f64).sqrt();
    }
    (best, rmse)
}

/// The class's space prefixed into an AutoSelect space equals AutoMPC's (names, domains,
/// defaults, conditions; bench/peers/spaces/autoselect.json, written by ConfigSpace),
/// except the names in `differ`, whose defaults and conditions must still agree.
pub(crate) fn check_against_autompc(class: &dyn ModelClass, differ: &[&str]) {
    use mpcfolio_core::space::Hyperparameter;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../bench/peers/spaces/autoselect.json"
    );
    let Ok(text) = std::fs::read_to_string(path) else {
        eprintln!("skipped: {path} not found");
        return;
    };
    let reference = ConfigSpace::from_configspace_json_str(&text).unwrap();
    let mut b = ConfigSpace::builder();
    b.add(Hyperparameter::categorical(
        "model",
        ["MLP", "ARX", "Koopman", "SINDy", "ApproximateGP"],
    ))
    .add_subspace(class.name(), &class.space(), "model", class.name());
    let ours = b.build().unwrap();
    let prefix = format!("{}:", class.name());
    let names = |s: &ConfigSpace| {
        let mut v: Vec<String> = s
            .names()
            .filter(|n| n.starts_with(&prefix))
            .map(String::from)
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&ours), names(&reference));
    for name in names(&ours) {
        let (a, b) = (ours.get(&name).unwrap(), reference.get(&name).unwrap());
        if !differ.contains(&name.as_str()) {
            assert_eq!(a.domain(), b.domain(), "{name}");
        }
        assert_eq!(a.default_value(), b.default_value(), "{name}");
        assert_eq!(
            ours.condition_of(&name),
            reference.condition_of(&name),
            "{name}"
        );
    }
}

#[test]
fn arx_space_is_autompcs() {
    check_against_autompc(&Arx, &[]);
}

#[test]
#[ignore = "timing; run with --ignored --test-threads=1"]
fn arx_cv_timing() {
    let data = cartpole(100, 200, 100);
    for k in [4, 1, 10] {
        let (secs, rmse) = time_cv(&Arx, &with_history(k), &data, 20);
        println!(
            "ARX history {k}: {:.3} ms per 3-fold CV, one-step RMSE {rmse:.3e}",
            secs * 1e3
        );
        if k == 4 {
            assert!(secs < 9e-3, "ARX default CV takes {secs} s (target < 9 ms)");
        }
    }
}

fn with_history(k: i64) -> Configuration {
    Configuration::new().with("history", k)
}

#[test]
fn arx_state_is_common_history_state() {
    let data = cartpole(2, 15, 3);
    let traj = &data.trajectories()[1];
    for k in 1..=10 {
        let d = k * 4 + (k - 1);
        for t in 0..traj.len() {
            let (mut ours, mut common) = (vec![0.0; d], vec![1.0; d]);
            history_rows(traj, t, k, 4, 1, &mut ours);
            crate::common::history_state(traj, t, k, 4, 1, &mut common);
            assert_eq!(ours, common, "history {k}, t {t}");
        }
    }
}

#[test]
fn arx_passes_conformance() {
    let data = cartpole(20, 50, 1);
    let configs: Vec<_> = [1, 2, 3, 10].into_iter().map(with_history).collect();
    check_model_class(&Arx, &data, &configs).unwrap();
}

#[test]
fn arx_recovers_a_linear_system_exactly() {
    let data = double_integrator(8, 60);
    for k in [1, 4, 10] {
        let model = Arx.fit_checked(&data, &with_history(k), 0).unwrap();
        let d = model.state_dim();
        let mut worst = 0.0f64;
        for traj in data.trajectories() {
            // Rows with a full history (padded rows are outside the data's span).
            for t in k as usize - 1..traj.len() - 1 {
                let mut s = vec![0.0; d];
                model.state_at(traj, t, &mut s);
                let mut next = vec![0.0; d];
                model.predict_batch(&s, traj.control(t), &mut next);
                for (a, b) in next[..2].iter().zip(traj.state(t + 1)) {
                    worst = worst.max((a - b).abs());
                }
                // The predicted state is the next row's history state.
                let mut expect = vec![0.0; d];
                model.state_at(traj, t + 1, &mut expect);
                for (a, b) in next[2..].iter().zip(&expect[2..]) {
                    assert!((a - b).abs() < 1e-12, "history {k}, t {t}");
                }
            }
        }
        assert!(worst < 1e-9, "history {k}: worst one-step error {worst}");
    }
    // History 1 recovers the Euler matrices themselves.
    let model = Arx.fit_checked(&data, &with_history(1), 0).unwrap();
    let form = model.linear_form().unwrap();
    let expect_a = [1.0, 0.05, 0.0, 1.0];
    let expect_b = [0.0, 0.05];
    for (a, e) in form.a.iter().zip(expect_a) {
        assert!((a - e).abs() < 1e-10, "{:?}", form.a);
    }
    for (b, e) in form.b.iter().zip(expect_b) {
        assert!((b - e).abs() < 1e-10, "{:?}", form.b);
    }
    assert!(form.c.iter().all(|c| c.abs() < 1e-9), "{:?}", form.c);
}

#[test]
fn arx_history_longer_than_trajectories_is_an_error() {
    let data = cartpole(3, 5, 1);
    let err = Arx.fit_checked(&data, &with_history(10), 0).err().unwrap();
    let text = err.to_string();
    assert!(
        text.contains("history") && text.contains("at least 11 rows"),
        "{text}"
    );
    // 5 rows are enough for a history of 4.
    assert!(Arx.fit_checked(&data, &with_history(4), 0).is_ok());
}
