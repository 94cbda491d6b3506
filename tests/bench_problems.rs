//! The Rust objectives of the BO benchmark equal the Python ones SMAC3 is run on, on the
//! reference evaluations `bench/peers/problems.py` recorded.

#[path = "../benches/bo/problems.rs"]
mod problems;

use mpcfolio_core::space::ConfigSpace;

#[test]
fn objectives_match_the_python_definitions() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/peers");
    for problem in problems::PROBLEMS {
        let space_text =
            std::fs::read_to_string(root.join(format!("spaces/{problem}.json"))).unwrap();
        let space = ConfigSpace::from_configspace_json_str(&space_text).unwrap();
        let vectors: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(root.join(format!("vectors/{problem}.json"))).unwrap(),
        )
        .unwrap();
        let cases = vectors["vectors"].as_array().unwrap();
        assert!(cases.len() >= 20, "{problem}");
        for case in cases {
            let config = space.configuration_from_json(&case["config"]).unwrap();
            let ours = problems::objective(problem, &config);
            let theirs = case["value"].as_f64().unwrap();
            assert!(
                (ours - theirs).abs() <= 1e-9 * (1.0 + theirs.abs()),
                "{problem} {}: ours {ours}, Python {theirs}",
                case["label"]
            );
        }
        assert!(
            (problems::known_minimum(problem) - vectors["known_min"].as_f64().unwrap()).abs()
                < 1e-9
        );
    }
}
