//! The hostile-input campaign as a table: each case is a command line (with `{dir}` for a
//! directory of good fixtures) and the exit code and message substring it must give. Every case
//! must print exactly one line on stderr, with no panic or backtrace, and leave no file behind.
//! A new bad input is one line in `CASES`.

mod common;

use common::{ok, p};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// (command line, exit code, substring of the one-line message).
const CASES: &[(&str, i32, &str)] = &[
    // Absurd sizes are refused with the figure, before anything is allocated.
    ("data generate --benchmark cartpole-swingup --trajs 10000000000 --steps 200 --seed 1 -o {dir}/x.npz", 2, "of memory"),
    ("data generate --benchmark cartpole-swingup --trajs 2 --steps 10000000000 --seed 1 -o {dir}/x.npz", 2, "--steps"),
    ("data generate --benchmark cartpole-swingup --trajs 2 --steps 18446744073709551615 --seed 1 -o {dir}/x.npz", 2, "of memory"),
    ("tune control --benchmark cartpole-swingup --data {dir}/d.npz --bootstraps 100000000000 --out {dir}/run", 2, "cap of 1000"),
    ("opt ask --dir {dir}/opt --n 100000000000", 2, "cap of 100000"),
    ("control eval --controller {dir}/c.json --episodes 10000000000", 2, "cap of 100000"),
    // Time limits: finite, above 0, at most a week.
    ("tune model --data {dir}/d.npz --iters 1 --timeout 1e19 --out {dir}/run", 2, "a week"),
    ("tune model --data {dir}/d.npz --iters 1 --timeout 1e300 --out {dir}/run", 2, "a week"),
    ("tune model --data {dir}/d.npz --iters 1 --timeout inf --out {dir}/run", 2, "a week"),
    ("tune control --benchmark cartpole-swingup --data {dir}/d.npz --timeout 1e19 --out {dir}/run", 2, "a week"),
    ("model score --data {dir}/d.npz --config {\"model\":\"ARX\"} --timeout 1e19", 2, "a week"),
    // Outputs never overwrite their inputs.
    ("control eval --controller {dir}/c.json -o {dir}/c.json", 2, "destroy the input"),
    ("data import-csv {dir}/r.csv --controls u --states x --dt 0.1 -o {dir}/r.csv", 2, "destroy the input"),
    ("data import-csv {dir}/r.csv --controls u --states x --dt 0.1 -o {dir}/./r.csv", 2, "destroy the input"),
    ("portfolio build --matrix {dir}/m.csv --size 1 -o {dir}/m.csv", 2, "destroy the input"),
    ("portfolio import --configs {dir}/list.json -o {dir}/list.json", 2, "destroy the input"),
    ("variants write --urdf {dir}/r.urdf --part link --scale 1.5 -o {dir}/r.urdf", 2, "destroy the input"),
    // Portfolio files and matrices.
    ("portfolio build --matrix {dir}/m.csv --configs {dir}/nonobject.json --size 1 -o {dir}/p.json", 2, "expected an object"),
    ("portfolio build --matrix {dir}/m.csv --configs {dir}/partial.json --size 1 -o {dir}/p.json", 2, "no configuration"),
    ("portfolio import --configs {dir}/d.npz", 2, "d.npz"),
    ("portfolio show {dir}/m.csv", 2, "json"),
    // Configurations.
    ("model score --data {dir}/d.npz --config {\"model\":\"ARX\",\"MLP:lr\":0.1}", 2, "inactive"),
    ("model score --data {dir}/d.npz --config {\"model\":\"Nope\"}", 2, "Nope"),
    ("model score --data {dir}/d.npz --config {dir}/missing.json", 2, "missing.json"),
    ("model score --data {dir}/missing.npz --config {\"model\":\"ARX\"}", 2, "missing.npz"),
    // Meta-learning.
    ("meta init --datasets {dir}/d.npz,{dir}/d.npz --out {dir}/META", 2, "twice"),
    ("meta init --datasets {dir}/d.npz,{dir}/gone.npz --out {dir}/META", 2, "gone.npz"),
    ("meta run {dir}", 2, "plan.json"),
    ("meta status {dir}", 2, "plan.json"),
    ("meta evaluate {dir}", 2, "plan.json"),
    ("meta init --datasets {dir}/d.npz --out {dir}/META --iters 0", 2, "--iters"),
    ("meta init --datasets {dir}/d.npz --out {dir}/META --sizes 0", 2, "--sizes"),
    // Damaged data.
    ("data info {dir}/damaged.npz", 2, "CRC-32"),
    ("tune model --data {dir}/damaged.npz --iters 1 --out {dir}/run", 2, "CRC-32"),
    ("data info {dir}/r.csv", 2, "r.csv"),
];

/// Good fixtures the cases refer to; a case must leave this set of files as it found it.
fn fixtures(dir: &Path) {
    ok(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--trajs",
        "4",
        "--steps",
        "20",
        "--seed",
        "1",
        "-o",
        p(&dir.join("d.npz")),
    ]);
    std::fs::copy(
        "examples/controllers/cartpole-paper-ilqr.json",
        dir.join("c.json"),
    )
    .unwrap();
    std::fs::write(dir.join("r.csv"), "x,u\n0,1\n1,0\n2,1\n").unwrap();
    std::fs::write(dir.join("m.csv"), "dataset,c1,c2\nd1,0.3,0.2\nd2,0.1,0.5\n").unwrap();
    std::fs::write(dir.join("nonobject.json"), r#"{"c1": 5, "c2": {}}"#).unwrap();
    std::fs::write(dir.join("partial.json"), r#"{"c2": {"model": "ARX"}}"#).unwrap();
    std::fs::write(dir.join("list.json"), r#"[{"model": "ARX"}]"#).unwrap();
    std::fs::write(
        dir.join("r.urdf"),
        r#"<robot name="r"><link name="base"/><link name="link">
             <inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
           </link><joint name="j" type="revolute"><parent link="base"/><child link="link"/>
             <axis xyz="0 0 1"/><limit effort="1" lower="-1" upper="1" velocity="1"/></joint></robot>"#,
    )
    .unwrap();
    let mut bytes = std::fs::read(dir.join("d.npz")).unwrap();
    let magic = bytes.windows(6).position(|w| w == b"\x93NUMPY").unwrap();
    bytes[magic + 200] ^= 0x40;
    std::fs::write(dir.join("damaged.npz"), bytes).unwrap();
    let space = dir.join("space.json");
    std::fs::write(&space, ok(&["space", "show", "--models", "arx"])).unwrap();
    ok(&[
        "opt",
        "init",
        "--space",
        p(&space),
        "--dir",
        p(&dir.join("opt")),
    ]);
}

fn listing(dir: &Path) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let path = e.path();
            if path.is_dir() {
                stack.push(path.clone());
            }
            out.insert(path.strip_prefix(dir).unwrap().display().to_string());
        }
    }
    out
}

#[test]
fn every_bad_input_is_one_line_with_its_exit_code_and_leaves_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fixtures(dir);
    let before = listing(dir);
    let mut failures = Vec::new();
    for &(line, code, needle) in CASES {
        let args: Vec<String> = line
            .split(' ')
            .map(|a| a.replace("{dir}", p(dir)))
            .collect();
        let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        let after = listing(dir);
        let left: Vec<&String> = after.difference(&before).collect();
        if out.status.code() != Some(code)
            || lines.len() != 1
            || !lines[0].contains(needle)
            || stderr.contains("panicked")
            || !left.is_empty()
        {
            failures.push(format!(
                "{line}\n    exit {:?} (want {code}), stderr: {stderr}    left behind: {left:?}",
                out.status.code()
            ));
            // Clean up so one failure does not cascade.
            for f in left {
                let _ = std::fs::remove_dir_all(dir.join(f));
                let _ = std::fs::remove_file(dir.join(f));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        CASES.len(),
        failures.join("\n")
    );
}

#[test]
fn arguments_that_are_not_utf8_are_refused_before_anything_is_written() {
    use std::os::unix::ffi::OsStrExt;
    let tmp = tempfile::tempdir().unwrap();
    fixtures(tmp.path());
    let before = listing(tmp.path());
    let bad_out = tmp.path().join(std::ffi::OsStr::from_bytes(b"run\xfe"));
    let bad_data = tmp.path().join(std::ffi::OsStr::from_bytes(b"d\xff.npz"));
    let data = tmp.path().join("d.npz");
    for args in [
        vec![
            "tune".into(),
            "model".into(),
            "--data".into(),
            data.clone().into_os_string(),
            "--out".into(),
            bad_out.clone().into_os_string(),
        ],
        vec![
            "tune".into(),
            "model".into(),
            "--data".into(),
            bad_data.clone().into_os_string(),
            "--out".into(),
            tmp.path().join("run").into_os_string(),
        ],
        vec![
            "control".into(),
            "eval".into(),
            "--controller".into(),
            tmp.path().join("c.json").into_os_string(),
            "--json".into(),
            "-o".into(),
            bad_out.clone().into_os_string(),
        ],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
            .args(&args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.lines().count(), 1, "{stderr}");
        assert!(stderr.contains("not valid UTF-8"), "{stderr}");
        assert_eq!(listing(tmp.path()), before, "nothing is written");
    }
}

#[test]
fn failed_and_infeasible_episodes_are_scored_by_the_one_definition_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let mut controller: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("examples/controllers/cartpole-paper-ilqr.json").unwrap(),
    )
    .unwrap();
    let run = |controller: &serde_json::Value, name: &str| -> serde_json::Value {
        let file = tmp.path().join(format!("{name}.json"));
        std::fs::write(&file, controller.to_string()).unwrap();
        serde_json::from_str(&ok(&[
            "control",
            "eval",
            "--controller",
            p(&file),
            "--json",
        ]))
        .unwrap()
    };
    // Weights of 1e308: the controller fails at its first step. The episode is reported with
    // its reason and score; there is no trajectory to write.
    controller["cost"]["q"]["theta"] = serde_json::json!(1e308);
    let failed = run(&controller, "huge");
    let e = &failed["episodes"][0];
    assert_eq!(e["infeasible"], true, "{failed}");
    assert!(e["score"].as_f64().unwrap() >= 100.0, "{failed}");
    assert!(e["reason"].as_str().unwrap().contains("step 0"), "{failed}");
    assert!(failed["trajectories"].is_null(), "{failed}");
    // State bounds left at step 1: +100, so it never beats a working swing-up (≈ 2.45).
    controller["cost"]["q"]["theta"] = serde_json::json!(47.4);
    controller["state_bounds"] = serde_json::json!([{"state": "x", "lower": -1e-9, "upper": 1e-9}]);
    let infeasible = run(&controller, "bounded");
    let e = &infeasible["episodes"][0];
    assert_eq!(e["infeasible"], true, "{infeasible}");
    assert!(e["score"].as_f64().unwrap() > 100.0, "{infeasible}");
    assert!(
        e["reason"]
            .as_str()
            .unwrap()
            .contains("left the state bounds"),
        "{infeasible}"
    );
    let text = ok(&[
        "control",
        "eval",
        "--controller",
        p(&tmp.path().join("bounded.json")),
    ]);
    assert!(
        text.contains("left the state bounds") && !text.contains("InfeasibleState"),
        "{text}"
    );
}
