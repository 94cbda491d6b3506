use super::*;
use crate::rng::seeded;

fn linear_options(seed: u64) -> ForestOptions {
    ForestOptions {
        log_y: false,
        seed,
        ..ForestOptions::default()
    }
}

fn fit(kinds: Vec<FeatureKind>, o: ForestOptions, x: &[Vec<f64>], y: &[f64]) -> RandomForest {
    let mut rf = RandomForest::new(kinds, o).unwrap();
    rf.fit(x.into(), y).unwrap();
    rf
}

#[test]
fn fits_one_dimensional_function() {
    let f = |x: f64| (6.0 * x).sin();
    let x: Vec<Vec<f64>> = (0..41).map(|i| vec![f64::from(i) / 40.0]).collect();
    let y: Vec<f64> = x.iter().map(|r| f(r[0])).collect();
    let rf = fit(vec![FeatureKind::Continuous], linear_options(1), &x, &y);
    let test: Vec<Vec<f64>> = (0..20)
        .map(|i| vec![0.0125 + f64::from(i) / 20.0])
        .collect();
    let (m, _) = rf.predict((&test).into()).unwrap();
    for (r, m) in test.iter().zip(&m) {
        assert!(
            (m - f(r[0])).abs() < 0.15,
            "x {} mean {m} want {}",
            r[0],
            f(r[0])
        );
    }
}

#[test]
fn variance_is_larger_away_from_data() {
    // Two clusters, constant inside each; the gap between them is where trees disagree.
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..10 {
        x.push(vec![0.02 * f64::from(i)]);
        y.push(0.0);
        x.push(vec![0.8 + 0.02 * f64::from(i)]);
        y.push(1.0);
    }
    for threshold in [SplitThreshold::Midpoint, SplitThreshold::Uniform] {
        let o = ForestOptions {
            threshold,
            n_trees: 50,
            ..linear_options(3)
        };
        let rf = fit(vec![FeatureKind::Continuous], o, &x, &y);
        let (_, v_data) = rf.predict((&x).into()).unwrap();
        let gap: Vec<Vec<f64>> = (0..21).map(|i| vec![0.3 + 0.02 * f64::from(i)]).collect();
        let (_, v_gap) = rf.predict((&gap).into()).unwrap();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(
            mean(&v_gap) > 10.0 * mean(&v_data),
            "{threshold:?}: gap {} data {}",
            mean(&v_gap),
            mean(&v_data)
        );
        assert!(v_data.iter().all(|&v| v >= VERY_SMALL_NUMBER));
    }
}

#[test]
fn fits_two_dimensional_function() {
    let f = |a: f64, b: f64| a + 2.0 * b * b;
    let mut rng = seeded(7);
    let x: Vec<Vec<f64>> = (0..200)
        .map(|_| vec![rng.random::<f64>(), rng.random::<f64>()])
        .collect();
    let y: Vec<f64> = x.iter().map(|r| f(r[0], r[1])).collect();
    let kinds = vec![FeatureKind::Continuous; 2];
    let rf = fit(kinds, linear_options(2), &x, &y);
    let test: Vec<Vec<f64>> = (0..100)
        .map(|_| vec![rng.random::<f64>(), rng.random::<f64>()])
        .collect();
    let (m, _) = rf.predict((&test).into()).unwrap();
    let rmse = (test
        .iter()
        .zip(&m)
        .map(|(r, m)| (m - f(r[0], r[1])).powi(2))
        .sum::<f64>()
        / 100.0)
        .sqrt();
    assert!(rmse < 0.15, "rmse {rmse}");
}

#[test]
fn deterministic_under_seed() {
    let mut rng = seeded(11);
    let x: Vec<Vec<f64>> = (0..50)
        .map(|_| vec![rng.random::<f64>(), f64::from(rng.random_range(0..3u8))])
        .collect();
    let y: Vec<f64> = x.iter().map(|r| r[0] + r[1]).collect();
    let kinds = vec![
        FeatureKind::Continuous,
        FeatureKind::Categorical { choices: 3 },
    ];
    let o = ForestOptions {
        threshold: SplitThreshold::Uniform,
        ..ForestOptions::default()
    };
    let a = fit(kinds.clone(), o.clone(), &x, &y);
    let b = fit(kinds.clone(), o.clone(), &x, &y);
    let c = fit(kinds, ForestOptions { seed: 1, ..o }, &x, &y);
    let test: Vec<Vec<f64>> = (0..30)
        .map(|i| vec![f64::from(i) / 30.0, f64::from(i % 3)])
        .collect();
    let pa = a.predict((&test).into()).unwrap();
    assert_eq!(pa, b.predict((&test).into()).unwrap());
    assert_ne!(pa, c.predict((&test).into()).unwrap());
    // Refitting the same forest object gives the same model again.
    let mut a2 = a.clone();
    a2.fit((&x).into(), &y).unwrap();
    assert_eq!(pa, a2.predict((&test).into()).unwrap());
}

#[test]
fn inactive_values_are_imputed() {
    // Column 1 is active only when column 0 is category 1; y depends on activity.
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..40 {
        let t = f64::from(i) / 40.0;
        x.push(vec![0.0, f64::NAN, t]);
        y.push(5.0);
        x.push(vec![1.0, t, t]);
        y.push(t);
    }
    let kinds = vec![
        FeatureKind::Categorical { choices: 2 },
        FeatureKind::Continuous,
        FeatureKind::Continuous,
    ];
    let rf = fit(kinds, linear_options(5), &x, &y);
    let (m, _) = rf
        .predict(Rows::from(&vec![
            vec![0.0, f64::NAN, 0.5],
            vec![1.0, 0.5, 0.5],
        ]))
        .unwrap();
    assert!((m[0] - 5.0).abs() < 1e-9, "{}", m[0]);
    assert!((m[1] - 0.5).abs() < 0.05, "{}", m[1]);
    // A NaN continuous value behaves exactly as −1.
    let (a, _) = rf
        .predict(Rows::from(&vec![vec![1.0, f64::NAN, 0.3]]))
        .unwrap();
    let (b, _) = rf.predict(Rows::from(&vec![vec![1.0, -1.0, 0.3]])).unwrap();
    assert_eq!(a, b);
    // Inactive categorical: its own category, split away from the active ones.
    let kinds = vec![FeatureKind::Categorical { choices: 2 }];
    let x = vec![vec![0.0], vec![1.0], vec![f64::NAN], vec![f64::NAN]];
    let y = vec![0.0, 0.0, 3.0, 3.0];
    let rf = fit(
        kinds,
        ForestOptions {
            bootstrap: false,
            ..linear_options(0)
        },
        &x,
        &y,
    );
    let (m, _) = rf.predict((&x).into()).unwrap();
    assert_eq!(m, y);
}

#[test]
fn categorical_subset_split() {
    // Categories {0, 2} low, {1, 3} high: one subset split separates them; an ordered
    // treatment of the index could not.
    let kinds = vec![FeatureKind::Categorical { choices: 4 }];
    let x: Vec<Vec<f64>> = (0..40).map(|i| vec![f64::from(i % 4)]).collect();
    let y: Vec<f64> = x
        .iter()
        .map(|r| if r[0] as u32 % 2 == 1 { 1.0 } else { 0.0 })
        .collect();
    let o = ForestOptions {
        bootstrap: false,
        n_trees: 1,
        ..linear_options(0)
    };
    let rf = fit(kinds, o, &x, &y);
    assert_eq!(rf.trees[0].nodes.len(), 3, "one split, two leaves");
    let (m, _) = rf.predict((&x).into()).unwrap();
    assert_eq!(m, y);
}

#[test]
fn log_y_averages_in_cost_space() {
    // One leaf holding log costs ln 1 and ln 3: leaf value ln(2 + 1e-10).
    let kinds = vec![FeatureKind::Continuous];
    let x = vec![vec![0.5], vec![0.5]];
    let y = vec![0.0, 3.0_f64.ln()];
    let o = ForestOptions {
        bootstrap: false,
        n_trees: 3,
        ..ForestOptions::default()
    };
    let rf = fit(kinds, o, &x, &y);
    let (m, v) = rf.predict(Rows::from(&vec![vec![0.1]])).unwrap();
    assert!((m[0] - (2.0 + 1e-10_f64).ln()).abs() < 1e-12);
    assert_eq!(v[0], VERY_SMALL_NUMBER, "identical trees: floored variance");
}

#[test]
fn variance_conventions() {
    let rf = RandomForest::new(vec![FeatureKind::Continuous], linear_options(0)).unwrap();
    let vals = [(1.0, 0.5), (3.0, 0.5)];
    assert_eq!(
        rf.combine(&vals),
        (2.0, 2.0),
        "sample variance without log_y"
    );
    let rf = RandomForest::new(vec![FeatureKind::Continuous], ForestOptions::default()).unwrap();
    assert_eq!(
        rf.combine(&vals),
        (2.0, 1.0),
        "population variance with log_y"
    );
    let o = ForestOptions {
        within_leaf_variance: true,
        ..ForestOptions::default()
    };
    let rf = RandomForest::new(vec![FeatureKind::Continuous], o).unwrap();
    assert_eq!(rf.combine(&vals), (2.0, 1.5));
}

#[test]
fn rejects_bad_input() {
    let kinds = vec![
        FeatureKind::Continuous,
        FeatureKind::Categorical { choices: 2 },
    ];
    let mut rf = RandomForest::new(kinds, ForestOptions::default()).unwrap();
    let err = |r: Result<()>| r.unwrap_err().to_string();
    let x = vec![vec![0.1, 0.0]];
    assert!(err(rf.fit((&x).into(), &[f64::INFINITY])).contains("impute failed trials"));
    assert!(err(rf.fit(Rows::from(&vec![vec![0.1]]), &[1.0])).contains("has 1 columns"));
    assert!(err(rf.fit(Rows::from(&vec![vec![0.1, 2.0]]), &[1.0])).contains("column 1"));
    assert!(err(rf.fit(Rows::from(&vec![vec![0.1, 0.5]]), &[1.0])).contains("not valid"));
    assert!(rf.predict((&x).into()).is_err(), "not fitted");
    assert!(RandomForest::new(vec![], ForestOptions::default()).is_err());
    let big = vec![FeatureKind::Categorical { choices: 200 }];
    assert!(RandomForest::new(big, ForestOptions::default()).is_err());
}

#[test]
fn block_prediction_equals_row_by_row() {
    // 21 rows: two full blocks of 8 and a partial one.
    let mut rng = seeded(3);
    let x: Vec<Vec<f64>> = (0..40)
        .map(|_| vec![rng.random::<f64>(), f64::from(rng.random_range(0..3u8))])
        .collect();
    let y: Vec<f64> = x.iter().map(|r| r[0] * r[1]).collect();
    let kinds = vec![
        FeatureKind::Continuous,
        FeatureKind::Categorical { choices: 3 },
    ];
    let rf = fit(kinds, ForestOptions::default(), &x, &y);
    let test: Vec<Vec<f64>> = (0..21)
        .map(|i| {
            vec![
                f64::from(i) / 21.0,
                if i % 4 == 3 {
                    f64::NAN
                } else {
                    f64::from(i % 3)
                },
            ]
        })
        .collect();
    let (m, v) = rf.predict((&test).into()).unwrap();
    for (i, row) in test.iter().enumerate() {
        let (mi, vi) = rf.predict(Rows::from(&vec![row.clone()])).unwrap();
        assert_eq!((m[i], v[i]), (mi[0], vi[0]), "row {i}");
    }
}

#[test]
fn flat_and_nested_rows_agree() {
    let x = vec![vec![0.1, 0.9], vec![0.4, 0.2], vec![0.8, 0.5]];
    let flat: Vec<f64> = x.iter().flatten().copied().collect();
    let kinds = vec![FeatureKind::Continuous; 2];
    let mut a = RandomForest::new(kinds.clone(), linear_options(0)).unwrap();
    let mut b = RandomForest::new(kinds, linear_options(0)).unwrap();
    let y = [1.0, 2.0, 3.0];
    a.fit((&x).into(), &y).unwrap();
    b.fit(Rows::flat(&flat, 2).unwrap(), &y).unwrap();
    assert_eq!(
        a.predict((&x).into()).unwrap(),
        b.predict(Rows::flat(&flat, 2).unwrap()).unwrap()
    );
}

/// Prints the release timing quoted in the report: `cargo test --release -p mpcfolio-core
/// forest_timing -- --ignored --nocapture`.
#[test]
#[ignore]
fn forest_timing() {
    let mut rng = seeded(42);
    let d = 28;
    let kinds: Vec<FeatureKind> = (0..d)
        .map(|j| {
            if j % 4 == 3 {
                FeatureKind::Categorical { choices: 4 }
            } else {
                FeatureKind::Continuous
            }
        })
        .collect();
    let row = |rng: &mut Rng| -> Vec<f64> {
        (0..d)
            .map(|j| match kinds[j] {
                FeatureKind::Categorical { choices } => {
                    f64::from(rng.random_range(0..choices as u32))
                }
                _ if j % 3 == 1 && rng.random_bool(0.3) => f64::NAN,
                _ => rng.random::<f64>(),
            })
            .collect()
    };
    let x: Vec<Vec<f64>> = (0..100).map(|_| row(&mut rng)).collect();
    let y: Vec<f64> = x
        .iter()
        .map(|r| -(r[2] + r[5] * r[6]).abs() - 1.0)
        .collect();
    let test: Vec<f64> = (0..10_000).flat_map(|_| row(&mut rng)).collect();
    let mut rf = RandomForest::new(kinds.clone(), ForestOptions::default()).unwrap();
    // FOREST_TIMING_REPS=200 under `perf stat` separates CPU time from a busy machine's waits.
    let reps: u32 = std::env::var("FOREST_TIMING_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        rf.fit((&x).into(), &y).unwrap();
    }
    let fit = t0.elapsed() / reps;
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        rf.predict(Rows::flat(&test, d).unwrap()).unwrap();
    }
    let predict = t0.elapsed() / reps;
    let depths: Vec<usize> = rf.trees.iter().map(|t| t.depth).collect();
    let nodes: Vec<usize> = rf.trees.iter().map(|t| t.nodes.len()).collect();
    println!("fit 100x{d}: {fit:?}; predict 10000 rows: {predict:?}");
    println!("tree depths {depths:?}, nodes {nodes:?}");
}
