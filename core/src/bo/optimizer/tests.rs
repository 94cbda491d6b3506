use super::*;
use crate::space::{Condition, Hyperparameter};

fn space() -> ConfigSpace {
    ConfigSpace::builder()
        .add(Hyperparameter::categorical("kind", ["a", "b", "c"]))
        .add(Hyperparameter::float("x", -5.0, 5.0))
        .add(Hyperparameter::int("n", 1, 64).log())
        .add(Hyperparameter::float("y", 0.0, 1.0))
        .condition(Condition::equals("y", "kind", "b"))
        .build()
        .unwrap()
}

fn objective(c: &Configuration) -> f64 {
    let x = c["x"].as_f64().unwrap();
    let n = c["n"].as_f64().unwrap();
    let branch = match c["kind"].as_str().unwrap() {
        "a" => 1.0,
        "b" => (c["y"].as_f64().unwrap() - 0.7).powi(2),
        _ => 2.0,
    };
    (x - 1.3).powi(2) + (n.log2() - 3.0).powi(2) + branch
}

fn run(seed: u64, n: usize) -> (BoOptimizer, Vec<f64>) {
    let mut opt =
        BoOptimizer::new(space(), Settings::new(seed, InitialDesign::Sobol { n: 6 })).unwrap();
    let mut costs = Vec::new();
    for _ in 0..n {
        let t = opt.ask().unwrap();
        let c = objective(&t.config);
        opt.tell(t.id, Status::Success, Some(c)).unwrap();
        costs.push(c);
    }
    (opt, costs)
}

#[test]
fn deterministic_distinct_and_improving() {
    let (a, costs) = run(3, 30);
    let (b, _) = run(3, 30);
    assert_eq!(a.trials(), b.trials(), "same seed, same run");
    let (c, _) = run(4, 30);
    assert_ne!(a.trials(), c.trials());
    let keys: HashSet<_> = a.vectors.iter().map(|v| key(v)).collect();
    assert_eq!(keys.len(), 30, "no configuration is proposed twice");
    let initial_best = costs[..6].iter().copied().fold(f64::INFINITY, f64::min);
    let best = a.incumbent().unwrap().cost.unwrap();
    assert!(
        best < initial_best && best < 0.5,
        "BO improves: {best} (initial {initial_best})"
    );
    let origins: HashSet<_> = a.trials().iter().map(|t| t.origin).collect();
    assert!(origins.contains(&Origin::Initial) && origins.contains(&Origin::Acquisition));
    for t in a.trials() {
        a.space().validate(&t.config).unwrap();
    }
}

#[test]
fn replay_continues_like_an_uninterrupted_run() {
    let (full, _) = run(9, 20);
    let (half, _) = run(9, 12);
    let mut rebuilt = BoOptimizer::new(space(), half.settings().clone()).unwrap();
    for t in half.trials() {
        rebuilt.restore_proposal(t.id, &t.config, t.origin).unwrap();
        rebuilt.tell(t.id, t.status.unwrap(), t.cost).unwrap();
    }
    for _ in 12..20 {
        let t = rebuilt.ask().unwrap();
        let c = objective(&t.config);
        rebuilt.tell(t.id, Status::Success, Some(c)).unwrap();
    }
    assert_eq!(rebuilt.trials(), full.trials());
}

#[test]
fn list_design_is_exactly_its_members_in_order() {
    let s = space();
    let members: Vec<Configuration> = {
        let mut rng = rng::seeded(1);
        s.sample_n(&mut rng, 4)
    };
    let mut opt = BoOptimizer::new(
        s.clone(),
        Settings::new(
            0,
            InitialDesign::List {
                configurations: members.clone(),
            },
        ),
    )
    .unwrap();
    // A member already known from a warm start is not evaluated again.
    opt.tell_known(&members[1], Status::Success, Some(objective(&members[1])))
        .unwrap();
    let asked: Vec<Configuration> = (0..3).map(|_| opt.ask().unwrap().config).collect();
    assert_eq!(
        asked,
        vec![members[0].clone(), members[2].clone(), members[3].clone()]
    );
    assert_ne!(opt.ask().unwrap().origin, Origin::Initial);
}

#[test]
fn failures_batches_and_misuse() {
    let mut opt = BoOptimizer::new(space(), Settings::new(0, InitialDesign::Default)).unwrap();
    let t = opt.ask().unwrap();
    assert_eq!(t.config, opt.space().default_configuration());
    opt.tell(t.id, Status::Crashed, None).unwrap();
    // Only failures so far: proposals are random until something succeeds.
    let t = opt.ask().unwrap();
    assert_eq!(t.origin, Origin::Random);
    opt.tell(t.id, Status::Success, Some(objective(&t.config)))
        .unwrap();
    let batch = opt.ask_batch(5).unwrap();
    let keys: HashSet<_> = batch
        .iter()
        .map(|t| {
            opt.space()
                .to_vector(&t.config)
                .unwrap()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        })
        .collect();
    assert_eq!(keys.len(), 5);
    for t in &batch[..4] {
        opt.tell(t.id, Status::Timeout, None).unwrap();
    }
    // Pending and failed trials never break a proposal.
    let next = opt.ask().unwrap();
    opt.space().validate(&next.config).unwrap();

    let err = |r: Result<()>| r.unwrap_err().to_string();
    assert!(err(opt.tell(0, Status::Success, Some(1.0))).contains("already told"));
    assert!(err(opt.tell(99, Status::Success, Some(1.0))).contains("no such trial"));
    assert!(err(opt.tell(batch[4].id, Status::Success, Some(f64::NAN))).contains("finite cost"));
    assert!(err(opt.tell(batch[4].id, Status::Success, None)).contains("needs a cost"));
    let known = opt.trials()[1].config.clone();
    assert!(opt
        .tell_known(&known, Status::Success, Some(1.0))
        .unwrap_err()
        .to_string()
        .contains("already evaluated"));
    let bad = Settings {
        random_fraction: 1.5,
        ..Settings::new(0, InitialDesign::Default)
    };
    assert!(BoOptimizer::new(space(), bad).is_err());
}

#[test]
fn sobol_design_covers_choices_and_respects_conditions() {
    let s = space();
    let opt =
        BoOptimizer::new(s.clone(), Settings::new(5, InitialDesign::Sobol { n: 32 })).unwrap();
    let design = opt.initial_design();
    assert_eq!(design.len(), 32);
    let kinds: HashSet<&str> = design.iter().map(|c| c["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds.len(), 3);
    for c in design {
        s.validate(c).unwrap();
        assert_eq!(c.contains("y"), c["kind"].as_str() == Some("b"));
    }
    assert_eq!(
        InitialDesign::smac_sobol(&s, 50),
        InitialDesign::Sobol { n: 12 }
    );
    assert_eq!(
        InitialDesign::smac_sobol(&s, 1000),
        InitialDesign::Sobol { n: 40 }
    );
}

#[test]
fn a_portfolio_cut_down_by_the_chosen_classes_is_topped_up_with_the_cold_design() {
    let s = space();
    let member = s.default_configuration();
    let cold = InitialDesign::Sobol { n: 4 };
    // All ten offered members fit: exactly the members.
    let full = InitialDesign::portfolio(vec![member.clone(); 10], 10, cold.clone(), &s, 3).unwrap();
    assert!(matches!(&full, InitialDesign::List { configurations } if configurations.len() == 10));
    // One of ten fits: the member first, then Sobol points up to the cold design's size.
    let topped = InitialDesign::portfolio(vec![member.clone()], 10, cold.clone(), &s, 3).unwrap();
    let InitialDesign::List { configurations } = topped else {
        panic!("a list design")
    };
    let sobol = initial_configurations(&s, &Settings::new(3, cold)).unwrap();
    assert_eq!(configurations.len(), 4);
    assert_eq!(configurations[0], member);
    for c in &configurations[1..] {
        assert!(sobol.contains(c), "{c:?} is not a point of the cold design");
    }
    // Never more than the portfolio offered.
    let small =
        InitialDesign::portfolio(vec![member], 2, InitialDesign::Sobol { n: 4 }, &s, 3).unwrap();
    assert!(matches!(small, InitialDesign::List { configurations } if configurations.len() == 2));
}
