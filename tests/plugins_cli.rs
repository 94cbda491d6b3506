//! End-to-end tests of the plugin host: the templates built as cdylibs, loaded and used like
//! built-ins, and the bad inputs of the issue.

mod common;
mod plugin_support;

use common::{ok, p};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn data(dir: &Path, name: &str, benchmark: &str, plugins: Option<&Path>) -> PathBuf {
    let f = dir.join(name);
    let mut args = vec![
        "data",
        "generate",
        "--benchmark",
        benchmark,
        "--trajs",
        "8",
        "--steps",
        "40",
        "--seed",
        "3",
        "-o",
        p(&f),
    ];
    if let Some(dir) = plugins {
        args.extend(["--plugins", p(dir)]);
    }
    ok(&args);
    f
}

#[test]
fn model_class_template_is_tuned_in_autoselect_next_to_the_built_ins() {
    let lib = plugin_support::build("mpcfolio-example-ridge");
    let tmp = tempfile::tempdir().unwrap();
    let dir = plugin_support::plugin_dir(tmp.path(), "plugins", &[&lib]);
    let list = ok(&["plugins", "list", "--plugins", p(&dir)]);
    let ridge = list
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some("Ridge"))
        .unwrap_or_else(|| panic!("no Ridge in:\n{list}"));
    assert!(ridge.starts_with("model-class"), "{ridge}");
    assert!(
        ridge.contains(p(&dir.join(lib.file_name().unwrap()))),
        "{ridge}"
    );
    assert!(list.contains("built-in (mpcfolio-sysid)"), "{list}");

    let train = data(tmp.path(), "train.npz", "cartpole-swingup", None);
    let run = tmp.path().join("run");
    ok(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "ridge,arx",
        "--iters",
        "8",
        "--jobs",
        "2",
        "--seed",
        "1",
        "--out",
        p(&run),
        "--plugins",
        p(&dir),
    ]);
    let trials: Vec<Value> = std::fs::read_to_string(run.join("trials.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let ridge_ok = trials.iter().filter(|t| {
        t["config"]["model"] == "Ridge" && t["status"] == "success" && t["score"].is_number()
    });
    assert!(
        ridge_ok.count() > 0,
        "no successful Ridge trial: {trials:#?}"
    );
    assert!(
        trials.iter().any(|t| t["config"]["model"] == "ARX"),
        "{trials:#?}"
    );
}

#[test]
fn robot_template_generates_a_dataset_and_is_tuned_for() {
    let lib = plugin_support::build("mpcfolio-example-robot");
    let tmp = tempfile::tempdir().unwrap();
    let dir = plugin_support::plugin_dir(tmp.path(), "plugins", &[&lib]);
    let list = ok(&["plugins", "list", "--plugins", p(&dir)]);
    for name in ["two-link-arm", "two-link-arm-heavy-tip"] {
        let row = list
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(name))
            .unwrap_or_else(|| panic!("no {name} in:\n{list}"));
        assert!(row.starts_with("benchmark"), "{row}");
        assert!(row.contains("libmpcfolio_example_robot"), "{row}");
    }
    let benchmarks = ok(&["benchmarks", "list", "--plugins", p(&dir)]);
    assert!(benchmarks.contains("two-link-arm"), "{benchmarks}");

    let train = data(tmp.path(), "arm.npz", "two-link-arm", Some(&dir));
    let info = ok(&["data", "info", p(&train)]);
    assert!(info.contains("two-link-arm"), "{info}");
    assert!(info.contains("shoulder"), "{info}");
    // The same seed gives the same file, through the plugin as through any built-in.
    let again = data(tmp.path(), "arm-again.npz", "two-link-arm", Some(&dir));
    assert_eq!(
        std::fs::read(&train).unwrap(),
        std::fs::read(&again).unwrap()
    );

    let run = tmp.path().join("run");
    ok(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "arx",
        "--iters",
        "3",
        "--jobs",
        "1",
        "--out",
        p(&run),
        "--plugins",
        p(&dir),
    ]);
    assert!(run.join("incumbent.json").is_file());
    // Without the plugin the benchmark is unknown, and the message lists what is known.
    let o = common::mpcfolio(&[
        "data",
        "generate",
        "--benchmark",
        "two-link-arm",
        "-o",
        p(&tmp.path().join("x.npz")),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown benchmark"));
}
