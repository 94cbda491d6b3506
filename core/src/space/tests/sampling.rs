use super::*;

// ---- sampling ----

#[test]
fn sampling_is_deterministic_under_a_seed() {
    let space = autoselect_space();
    let a = space.sample_n(&mut rng::seeded(42), 50);
    let b = space.sample_n(&mut rng::seeded(42), 50);
    let c = space.sample_n(&mut rng::seeded(43), 50);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn sampling_covers_conditions_and_weights() {
    let space = conditional_space();
    let samples = space.sample_n(&mut rng::seeded(1), 2000);
    let share = |name: &str| samples.iter().filter(|c| c.contains(name)).count();
    // Every conditional hyperparameter is sometimes active and sometimes not.
    for name in ["c", "d", "g", "h", "e"] {
        let n = share(name);
        assert!(n > 50 && n < 1950, "{name} active in {n} of 2000");
    }
    let weighted = build(|b| {
        b.add(Hyperparameter::categorical("w", ["rare", "common"]).weights([1.0, 9.0]));
    })
    .unwrap();
    let common = weighted
        .sample_n(&mut rng::seeded(3), 2000)
        .iter()
        .filter(|c| c["w"] == Value::from("common"))
        .count();
    assert!((1700..1900).contains(&common), "{common}");
    let log_int = build(|b| {
        b.add(Hyperparameter::int("n", 1, 1000).log());
    })
    .unwrap();
    let small = log_int
        .sample_n(&mut rng::seeded(4), 2000)
        .iter()
        .filter(|c| c["n"].as_i64().unwrap() <= 31)
        .count();
    assert!(
        (900..1100).contains(&small),
        "log-uniform: about half below sqrt(1000), {small}"
    );
}

#[test]
fn subspace_children_are_active_iff_parent_value_and_own_condition() {
    let space = autoselect_space();
    assert_eq!(space.len(), 1 + 7 + 1);
    assert_eq!(
        space.condition_of("MLP:lr"),
        Some(&Condition::equals("MLP:lr", "model", "MLP"))
    );
    assert_eq!(
        space.parents_of("MLP:hidden_size_3"),
        ["MLP:n_hidden_layers"]
    );
    assert_eq!(
        space.forbiddens(),
        [Forbidden::and([
            Forbidden::equals("MLP:nonlintype", "selu"),
            Forbidden::equals("MLP:n_hidden_layers", "4"),
        ])]
    );
    for config in space.sample_n(&mut rng::seeded(5), 500) {
        let mlp = config["model"] == Value::from("MLP");
        let layers: i64 = config
            .get("MLP:n_hidden_layers")
            .map_or(0, |v| v.as_str().unwrap().parse().unwrap());
        for k in 1..=4 {
            assert_eq!(
                config.contains(&format!("MLP:hidden_size_{k}")),
                mlp && layers >= k
            );
        }
        assert_eq!(config.contains("ARX:history"), !mlp);
        assert!(!(config.get("MLP:nonlintype") == Some(&Value::from("selu")) && layers == 4));
    }
}

/// A random space: categorical, float and int hyperparameters; some conditioned on an
/// earlier categorical; an optional forbidden pair of categorical values.
fn random_space() -> impl Strategy<Value = Option<ConfigSpace>> {
    let kinds = prop::collection::vec(
        (0u8..3, 2usize..4, any::<bool>(), any::<u8>(), any::<u8>()),
        2..8,
    );
    (kinds, any::<Option<(u8, u8, u8, u8)>>()).prop_map(|(kinds, forbid)| {
        let mut b = ConfigSpace::builder();
        let mut categoricals: Vec<(String, usize)> = Vec::new();
        for (i, (kind, k, conditioned, pick, choice)) in kinds.into_iter().enumerate() {
            let name = format!("h{i}");
            match kind {
                0 => {
                    b.add(Hyperparameter::categorical(
                        name.clone(),
                        (0..k).map(|c| format!("c{c}")),
                    ));
                }
                1 => {
                    b.add(Hyperparameter::float(name.clone(), -1.0, 2.0));
                }
                _ => {
                    b.add(Hyperparameter::int(name.clone(), 1, 50).log());
                }
            }
            if conditioned && !categoricals.is_empty() {
                let (parent, n) = &categoricals[pick as usize % categoricals.len()];
                b.condition(Condition::equals(
                    name.clone(),
                    parent.clone(),
                    format!("c{}", choice as usize % n),
                ));
            }
            if kind == 0 {
                categoricals.push((name, k));
            }
        }
        if let (Some((p, pc, q, qc)), true) = (forbid, categoricals.len() >= 2) {
            let (first, n1) = &categoricals[p as usize % categoricals.len()];
            let (second, n2) = &categoricals[q as usize % categoricals.len()];
            if first != second {
                b.forbid(Forbidden::and([
                    Forbidden::equals(first.clone(), format!("c{}", pc as usize % n1)),
                    Forbidden::equals(second.clone(), format!("c{}", qc as usize % n2)),
                ]));
            }
        }
        b.build().ok()
    })
}

/// The hyperparameters whose values differ between two configurations, among those active
/// in both, and whether the activity differs only in descendants of those.
fn changed_in_both(a: &Configuration, b: &Configuration) -> Vec<String> {
    a.iter()
        .filter(|(n, v)| b.get(n).is_some_and(|w| w != *v))
        .map(|(n, _)| n.to_string())
        .collect()
}

fn is_descendant(space: &ConfigSpace, name: &str, ancestor: &str) -> bool {
    space
        .parents_of(name)
        .iter()
        .any(|p| *p == ancestor || is_descendant(space, p, ancestor))
}

pub(super) fn check_neighbours(space: &ConfigSpace, config: &Configuration, seed: u64) {
    let neighbours = space.neighbours(config, &mut rng::seeded(seed)).unwrap();
    assert_eq!(
        neighbours,
        space.neighbours(config, &mut rng::seeded(seed)).unwrap(),
        "deterministic"
    );
    for n in &neighbours {
        space.validate(n).unwrap();
        let changed = changed_in_both(config, n);
        assert_eq!(changed.len(), 1, "{config} -> {n}");
        // Any hyperparameter that appeared or disappeared hangs below the changed one.
        for name in space.names() {
            if config.contains(name) != n.contains(name) {
                assert!(
                    is_descendant(space, name, &changed[0]),
                    "{name} under {}",
                    changed[0]
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn samples_respect_conditions_and_forbiddens(seed in any::<u64>()) {
        let space = conditional_space();
        let mut rng = rng::seeded(seed);
        for config in space.sample_n(&mut rng, 20) {
            prop_assert!(space.validate(&config).is_ok(), "{config}");
            prop_assert!(!(config["a"] == Value::from("y") && config["b"].as_i64().unwrap() <= 2));
            prop_assert!(config.get("e") != Some(&Value::from("q")));
            prop_assert_eq!(config.contains("c"), config["a"] == Value::from("x"));
        }
    }

    #[test]
    fn random_spaces_sample_round_trip_and_neighbour(space in random_space(), seed in any::<u64>()) {
        let Some(space) = space else { return Ok(()); };
        let mut rng = rng::seeded(seed);
        for config in space.sample_n(&mut rng, 5) {
            prop_assert!(space.validate(&config).is_ok(), "{config}");
            let vector = space.to_vector(&config).unwrap();
            let back = space.from_vector(&vector).unwrap();
            let again = space.to_vector(&back).unwrap();
            for (x, y) in vector.iter().zip(&again) {
                prop_assert!(x.is_nan() && y.is_nan() || (x - y).abs() <= 1e-12, "{x} vs {y}");
            }
            check_neighbours(&space, &config, seed);
        }
    }
}
