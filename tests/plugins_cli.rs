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
    let x = tmp.path().join("x.npz");
    let args = [
        "data",
        "generate",
        "--benchmark",
        "two-link-arm",
        "-o",
        p(&x),
    ];
    common::user_error(&args, &["unknown benchmark", "cartpole-swingup"]);
}

/// Every bad input of the issue in one plugin directory, next to a good plugin: each is one
/// short paragraph naming its file, and the host goes on with the rest.
#[test]
fn bad_plugins_are_short_errors_naming_the_file_and_the_host_goes_on() {
    let ridge = plugin_support::build("mpcfolio-example-ridge");
    let fixtures = plugin_support::build_examples(
        "mpcfolio-plugin-fixtures",
        &[
            "panics",
            "bad_values",
            "other_version",
            "other_layout",
            "no_root_module",
        ],
    );
    let tmp = tempfile::tempdir().unwrap();
    let mut libs: Vec<&Path> = fixtures.iter().map(PathBuf::as_path).collect();
    libs.push(&ridge);
    let dir = plugin_support::plugin_dir(tmp.path(), "plugins", &libs);
    let junk = dir.join(format!("libjunk{}", std::env::consts::DLL_SUFFIX));
    std::fs::write(&junk, "not a library").unwrap();
    // A clash: the same model class from a second file.
    let clash_dir = plugin_support::plugin_dir(tmp.path(), "more", &[&ridge]);
    let clash = clash_dir.join("libridge_copy.so");
    std::fs::rename(clash_dir.join(ridge.file_name().unwrap()), &clash).unwrap();
    let missing = tmp.path().join("no-such-dir");

    let o = common::mpcfolio(&[
        "plugins",
        "list",
        "--plugins",
        p(&dir),
        "--plugins",
        p(&clash_dir),
        "--plugins",
        p(&missing),
    ]);
    assert!(o.status.success());
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    for name in ["Ridge", "Panicky", "NaNModel", "ShortModel", "MLP"] {
        assert!(
            stdout
                .lines()
                .any(|l| l.split_whitespace().nth(1) == Some(name)),
            "{name} missing:\n{stdout}"
        );
    }
    let errors: Vec<&str> = stderr.split("error: plugin ").skip(1).collect();
    let expect = [
        (p(&missing), "no such plugin directory"),
        (p(&junk), "not a plugin"),
        ("libno_root_module", "exports no abi_stable root module"),
        ("libother_version", "plugin interface 3.0.0"),
        ("libother_layout", "layout differs"),
        ("libbad_values", "nan-task"),
        (p(&clash), "registered by both"),
    ];
    for (file, what) in expect {
        let e = errors
            .iter()
            .find(|e| e.starts_with(file) || e.starts_with(&format!("{}/{file}", p(&dir))))
            .unwrap_or_else(|| panic!("no error for {file}:\n{stderr}"));
        assert!(e.contains(what), "`{what}` missing from: {e}");
        assert!(e.lines().count() <= 12, "not one paragraph: {e}");
    }
    // The clash names both files.
    let clash_error = errors
        .iter()
        .find(|e| e.contains("registered by both"))
        .unwrap();
    assert!(
        clash_error.contains(p(&ridge_in(&dir, &ridge))),
        "{clash_error}"
    );

    // Tuning goes on: the panicking and broken classes' trials fail with messages naming
    // their library, the good one succeeds.
    let train = data(tmp.path(), "train.npz", "cartpole-swingup", None);
    let run = tmp.path().join("run");
    ok(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "panicky,nanmodel,shortmodel,ridge",
        "--iters",
        "8",
        "--jobs",
        "2",
        "--init",
        "default",
        "--out",
        p(&run),
        "--plugins",
        p(&dir),
    ]);
    let trials = std::fs::read_to_string(run.join("trials.jsonl")).unwrap();
    let by_class = |class: &str| -> Vec<Value> {
        trials
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap())
            .filter(|t| t["config"]["model"] == class)
            .collect()
    };
    for (class, lib, what) in [
        ("Panicky", "libpanics", "panicked: fit exploded on purpose"),
        ("ShortModel", "libbad_values", "state_dim 1"),
    ] {
        let ts = by_class(class);
        assert!(!ts.is_empty(), "no {class} trial:\n{trials}");
        for t in ts {
            assert_ne!(t["status"], "success", "{t}");
            let text = t.to_string();
            assert!(text.contains(lib) && text.contains(what), "{text}");
        }
    }
    for t in by_class("NaNModel") {
        assert_ne!(t["status"], "success", "{t}");
    }
    assert!(
        by_class("Ridge").iter().any(|t| t["status"] == "success"),
        "{trials}"
    );

    // A run whose every trial fails finished, with nothing to show: exit 1, not 2 (bad input).
    let failed = tmp.path().join("failed");
    let o = common::mpcfolio(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "panicky",
        "--iters",
        "1",
        "--init",
        "default",
        "--portfolio",
        "none",
        "--out",
        p(&failed),
        "--plugins",
        p(&dir),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("trials: none of the 1 trials succeeded"),
        "{stderr}"
    );
}

fn ridge_in(dir: &Path, ridge: &Path) -> PathBuf {
    dir.join(ridge.file_name().unwrap())
}
