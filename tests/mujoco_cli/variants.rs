use super::*;

#[test]
fn variants_list_names_the_catalogue() {
    let sb = Sandbox::new();
    let text = sb.ok(&["variants", "list"]);
    let all: Vec<&str> = text
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    // The URDF robots' variants are listed too (tests/urdf_cli.rs checks them).
    let names: Vec<&str> = all
        .iter()
        .copied()
        .filter(|n| !n.contains("-urdf"))
        .collect();
    assert_eq!(all.len() - names.len(), 56, "{text}");
    assert_eq!(names.len(), 57, "{text}");
    for n in [
        "HopperBigThigh",
        "HalfCheetahGravityHalf",
        "PusherMovingGoal",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    for stock in ["Hopper", "HalfCheetah", "Pusher", "Ant"] {
        assert!(!names.contains(&stock), "stock {stock} listed as a variant");
    }
    assert_eq!(names.iter().filter(|n| n.contains("Gravity")).count(), 16);
    let morphology = names
        .iter()
        .filter(|n| n.contains("Big") || n.contains("Small"))
        .count();
    assert_eq!(morphology, 40);

    let json = sb.ok(&["variants", "list", "--json"]);
    let lines: Vec<Value> = json
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["file"].as_str().is_some_and(|f| f.ends_with(".xml")))
        .collect();
    assert_eq!(lines.len(), 57);
    let big_thigh = lines
        .iter()
        .find(|v| v["name"] == "HopperBigThigh")
        .unwrap();
    assert_eq!(big_thigh["robot"], "Hopper");
    assert_eq!(big_thigh["file"], "hopper.xml");
    assert!(
        big_thigh["change"].as_str().unwrap().contains("thigh_geom"),
        "{big_thigh}"
    );
    let listed: Vec<&str> = lines.iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(
        listed, names,
        "--json lists the same variants in the same order"
    );
}

#[test]
fn variants_write_scales_only_the_part() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    let stdout = sb.ok(&[
        "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "1.25", "-o",
        "out.xml",
    ]);
    assert!(stdout.contains("wrote out.xml"), "{stdout}");
    let original = std::fs::read_to_string(assets.join("hopper.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("out.xml")).unwrap();
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 1, "{diff:#?}");
    let (before, after) = diff[0];
    assert!(before.contains("name=\"thigh_geom\""), "{before}");
    assert_eq!(
        after,
        before.replace("size=\"0.05\"", "size=\"0.0625\""),
        "only thigh_geom's size changes"
    );
    // Part and robot names are case-insensitive; the result is the same.
    sb.ok(&[
        "variants", "write", "--robot", "Hopper", "--part", "THIGH", "--scale", "1.25", "-o",
        "same.xml",
    ]);
    assert_eq!(
        std::fs::read_to_string(sb.path().join("same.xml")).unwrap(),
        written
    );
}

#[test]
fn variants_write_sets_gravity() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    sb.ok(&[
        "variants",
        "write",
        "--robot",
        "hopper",
        "--gravity",
        "1.5",
        "-o",
        "g.xml",
    ]);
    let original = std::fs::read_to_string(assets.join("hopper.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("g.xml")).unwrap();
    let attribute = format!(" gravity=\"0 0 {}\"", -1.5 * STANDARD_GRAVITY);
    assert!(attribute.contains("-14.715"), "{attribute}");
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 1, "{diff:#?}");
    let (before, after) = diff[0];
    assert!(after.trim_start().starts_with("<option"), "{after}");
    assert!(after.contains(&attribute), "{after}");
    assert_eq!(after.replacen(&attribute, "", 1), before);

    // Both edits at once, on a robot with two geoms per part.
    sb.ok(&[
        "variants",
        "write",
        "--robot",
        "walker2d",
        "--gravity",
        "0.5",
        "--part",
        "thigh",
        "--scale",
        "0.75",
        "-o",
        "w.xml",
    ]);
    let original = std::fs::read_to_string(assets.join("walker2d.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("w.xml")).unwrap();
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 3, "{diff:#?}");
    let gravity = format!(" gravity=\"0 0 {}\"", -0.5 * STANDARD_GRAVITY);
    let size = format!("size=\"{}\"", 0.05 * 0.75);
    assert_eq!(diff[0].1.replacen(&gravity, "", 1), diff[0].0);
    for (before, after) in &diff[1..] {
        assert!(before.contains("thigh"), "{before}");
        assert_eq!(*after, before.replace("size=\"0.05\"", &size));
    }
}

#[test]
fn benchmarks_list_has_the_robots_and_their_variants() {
    gym_assets();
    let sb = Sandbox::new();
    let text = sb.ok(&["benchmarks", "list"]);
    let names: Vec<&str> = text.lines().filter(|l| !l.starts_with(' ')).collect();
    for n in [
        "Hopper",
        "HopperBigThigh",
        "PusherMovingGoal",
        "cartpole-swingup",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    assert!(!text.contains("unavailable"), "{text}");

    let json = sb.ok(&["benchmarks", "list", "--json"]);
    let lines: Vec<Value> = json
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let listed: Vec<&str> = lines.iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(listed, names, "--json lists the same benchmarks");
    // Every variant of the catalogue is a benchmark.
    let variants = sb.ok(&["variants", "list"]);
    for v in variants
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
    {
        assert!(listed.contains(&v), "variant {v} is not a benchmark");
    }
    let hopper = lines
        .iter()
        .find(|v| v["name"] == "HopperBigThigh")
        .unwrap();
    assert_eq!(hopper["states"].as_array().unwrap().len(), 12);
    assert_eq!(hopper["controls"].as_array().unwrap().len(), 3);
    assert_eq!(hopper["dt"], 0.008);
    assert_eq!(
        hopper["control_bounds"],
        serde_json::json!([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
    );
    assert!(lines.iter().all(|v| v.get("unavailable").is_none()));
}

#[test]
fn paper_rejects_unknown_sizes() {
    let sb = Sandbox::new();
    let args = ["data", "paper", "--out", "paper-data", "--sizes", "bogus"];
    let o = sb.run(&args);
    assert_user_error(&args, &o, &["--sizes", "bogus", "reference", "paper"]);
    assert!(!sb.path().join("paper-data").exists(), "nothing is created");
}
