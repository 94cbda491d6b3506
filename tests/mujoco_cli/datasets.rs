use super::*;

#[test]
fn hopper_big_thigh_dataset_has_the_gym_dimensions() {
    gym_assets();
    let sb = Sandbox::new();
    sb.generate("HopperBigThigh", "x.npz", &[]);
    let v = sb.info("x.npz");
    let states = v["system"]["state_names"].as_array().unwrap();
    assert_eq!(states.len(), 12, "{v}");
    assert_eq!(states[0], "qpos.rootx");
    assert_eq!(states[6], "qvel.rootx");
    assert_eq!(v["system"]["control_names"].as_array().unwrap().len(), 3);
    assert_eq!(v["system"]["dt"], 0.008);
    assert_eq!(v["trajectories"], 4);
    assert_eq!(v["rows"], 120);
    assert_eq!(v["provenance"]["benchmark"], "HopperBigThigh");
    assert_eq!(v["provenance"]["seed"], 100);
    assert_eq!(v["provenance"]["generator"], "uniform");
    for (name, r) in v["control_ranges"].as_object().unwrap() {
        let (lo, hi) = (r[0].as_f64().unwrap(), r[1].as_f64().unwrap());
        assert!(-1.0 <= lo && lo < hi && hi <= 1.0, "{name}: {r}");
    }
    // Gym's reset: root x starts at exactly 0, the height near the model's 1.25.
    let (s, _, offsets) = read_npz(&sb.path().join("x.npz"));
    for x0 in initial_states(&s, &offsets) {
        assert_eq!(x0[0], 0.0);
        assert!((x0[1] - 1.25).abs() <= 0.005, "{x0:?}");
    }
    let text = sb.ok(&["data", "info", "x.npz"]);
    assert!(
        text.contains("12 states, 3 controls, dt 0.008")
            && text.contains("benchmark HopperBigThigh"),
        "{text}"
    );
}

#[test]
fn substeps_set_the_time_step() {
    gym_assets();
    let sb = Sandbox::new();
    sb.generate("HopperBigThigh", "four.npz", &[]);
    sb.generate("HopperBigThigh", "two.npz", &["--substeps", "2"]);
    let (four, two) = (sb.info("four.npz"), sb.info("two.npz"));
    assert_eq!(two["system"]["dt"], 0.004);
    assert_eq!(two["system"]["state_names"], four["system"]["state_names"]);
    assert_ne!(two["hash"], four["hash"]);
    // Naming the default explicitly changes nothing.
    sb.generate("HopperBigThigh", "four-again.npz", &["--substeps", "4"]);
    assert_eq!(sb.info("four-again.npz")["hash"], four["hash"]);
}

#[test]
fn the_data_do_not_depend_on_the_number_of_jobs() {
    gym_assets();
    let sb = Sandbox::new();
    let hash = |out: &str, extra: &[&str]| {
        sb.generate("HopperBigThigh", out, extra);
        sb.info(out)["hash"].as_str().unwrap().to_string()
    };
    let one = hash("j1.npz", &["--jobs", "1"]);
    assert_eq!(one.len(), 64);
    assert_eq!(hash("j2.npz", &["--jobs", "2"]), one);
    assert_eq!(hash("jall.npz", &[]), one);
    assert_ne!(hash("other-seed.npz", &["--seed", "101"]), one);
}

#[test]
fn variants_share_initial_states_and_controls() {
    gym_assets();
    let sb = Sandbox::new();
    let read = |benchmark: &str, seed: &str| {
        let out = format!("{benchmark}-{seed}.npz");
        read_npz(&sb.generate(benchmark, &out, &["--seed", seed]))
    };
    let (s, u, o) = read("Hopper", "100");
    assert_eq!(o, vec![0, 30, 60, 90, 120]);
    assert_eq!(s.len(), 120 * 12);
    assert_eq!(u.len(), 120 * 3);
    let x0 = initial_states(&s, &o);
    for variant in ["HopperBigThigh", "HopperGravityHalf", "HopperSmallFoot"] {
        let (vs, vu, vo) = read(variant, "100");
        assert_eq!(vo, o, "{variant}");
        assert_eq!(initial_states(&vs, &vo), x0, "{variant}: initial states");
        assert_eq!(vu, u, "{variant}: controls");
        // ... but the dynamics differ.
        assert_ne!(vs, s, "{variant}: the same states as Hopper throughout");
    }
    let (s2, u2, o2) = read("Hopper", "7");
    assert_ne!(
        initial_states(&s2, &o2),
        x0,
        "another seed, other initial states"
    );
    assert_ne!(u2, u);
}
