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
    ("data info {dir}/none.npz", 2, "none.npz"),
    ("data info {dir}", 2, ""),
    // Command lines clap refuses: one line too.
    ("data generate --benchmark cartpole-swingup --trajs -5 -o {dir}/x.npz", 2, "-5"),
    ("data generate --benchmark cartpole-swingup --trajs many -o {dir}/x.npz", 2, "many"),
    ("data generate --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "--benchmark"),
    ("tune model --data {dir}/d.npz", 2, "--out"),
    ("tune model --data {dir}/d.npz --out {dir}/run --folds 3 --holdout 0.5", 2, "--holdout"),
    ("nonsense", 2, "nonsense"),
    ("meta init", 2, "--datasets"),
    ("model score --data {dir}/d.npz", 2, "--config"),
    ("portfolio build --matrix {dir}/m.csv -o {dir}/p.json", 2, "--size"),
    // Data generation.
    ("data generate --benchmark no-such-robot --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "no-such-robot"),
    ("data generate --benchmark HopperBigThig --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "closest: HopperBigThigh"),
    ("control eval --controller {dir}/wrongbench.json", 2, "wrongbench.json (benchmark)"),
    ("data generate --benchmark cartpole-swingup --trajs 0 --steps 5 --seed 1 -o {dir}/x.npz", 2, "--trajs"),
    ("data generate --benchmark cartpole-swingup --trajs 2 --steps 0 --seed 1 -o {dir}/x.npz", 2, "step"),
    ("data generate --benchmark cartpole-swingup --trajs 2 --steps 5 --seed 1 -o {dir}/nodir/x.npz", 2, "nodir"),
    ("data generate --urdf {dir}/missing.urdf --controls j --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "missing.urdf"),
    ("data generate --urdf {dir}/r.urdf --controls nope --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "nope"),
    ("data generate --urdf {dir}/r.urdf --controls j --dt 0 --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "--dt"),
    // CSV import.
    ("data import-csv {dir}/r.csv --controls nope --dt 0.1 -o {dir}/x.npz", 2, "nope"),
    ("data import-csv {dir}/r.csv --controls u --dt=-1 -o {dir}/x.npz", 2, "--dt"),
    ("data import-csv {dir}/r.csv --controls u --time-column t -o {dir}/x.npz", 2, "t"),
    ("data import-csv {dir}/missing.csv --controls u --dt 0.1 -o {dir}/x.npz", 2, "missing.csv"),
    ("data import-csv {dir}/dupcols.csv --controls u --dt 0.1 -o {dir}/x.npz", 2, "dupcols.csv (system): names: dimension name `x` appears twice"),
    ("data import-csv {dir}/flat-time.csv --controls u --time-column t -o {dir}/x.npz", 2, "flat-time.csv: line 3, column `t`: time 0 does not come after 0"),
    ("opt init --space {dir}/empty-space.json --dir {dir}/opt2", 2, "empty-space.json: hyperparameters"),
    ("opt tell --dir {dir}/opt --id 0 --cost 1", 2, "(optimiser): trial 0: was already told (success, cost 2)"),
    ("control eval --controller {dir}/unknown-optimizer.json", 2, "unknown-optimizer.json (optimizer): iLQX: unknown optimizer"),
    ("data import-csv {dir}/blocks.csv --controls u --trajectory-column id --dt 0.1 -o {dir}/x.npz", 2, "must be contiguous"),
    ("data import-csv {dir}/r.csv --controls u --dt 1e300 -o {dir}/x.npz", 2, "got 1e300"),
    ("data generate --benchmark cartpole-swingup --controls u --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "for --urdf robots"),
    ("data generate --urdf {dir}/r.urdf --controls j --dt 1e300 --trajs 2 --steps 5 --seed 1 -o {dir}/x.npz", 2, "got 1e300"),
    ("variants write --urdf {dir}/r.urdf --part link --scale 1e300 -o {dir}/x.urdf", 2, "got 1e300"),
    ("variants write --urdf {dir}/r.urdf --part link --scale 0.0001 -o {dir}/x.urdf", 2, "must lie in"),
    ("variants write --urdf {dir}/negeffort.urdf --part link --scale 2 -o {dir}/x.urdf", 2, "effort -10 is negative"),
    // Model tuning.
    ("tune model --data {dir}/d.npz --iters 0 --out {dir}/run", 2, "--iters"),
    ("tune model --data {dir}/d.npz --horizon 21 --out {dir}/run", 2, "--horizon"),
    ("tune model --data {dir}/d.npz --horizon 0 --out {dir}/run", 2, "--horizon"),
    ("tune model --data {dir}/d.npz --models nope --out {dir}/run", 2, "nope"),
    ("tune model --data {dir}/d.npz --folds 9 --out {dir}/run", 2, "folds"),
    ("tune model --data {dir}/d.npz --portfolio {dir}/missing.json --out {dir}/run", 2, "missing.json"),
    ("tune model --data {dir}/d.npz --portfolio {dir}/m.csv --out {dir}/run", 2, "m.csv"),
    ("tune model --data {dir}/d.npz --portfolio-size 0 --out {dir}/run", 2, "--portfolio-size"),
    ("tune model --data {dir}/d.npz --init nope --portfolio none --out {dir}/run", 2, "--init"),
    ("tune model --data {dir}/d.npz --jobs 0 --iters 1 --out {dir}/run", 2, "--jobs"),
    // Model evaluation.
    ("model eval --model {dir}/missing --data {dir}/d.npz", 2, "missing"),
    ("model eval --model {dir}/c.json --data {dir}/d.npz", 2, "c.json"),
    ("model eval --model {dir}/old-model.json --data {dir}/d.npz", 2, "old-model.json: class_version: the model was saved by ARX version 0.0-old"),
    // Control.
    ("control eval --controller {dir}/missing.json", 2, "missing.json"),
    ("control eval --controller {dir}/m.csv", 2, "m.csv"),
    ("control eval --controller {dir}/c.json --episodes 0", 2, "--episodes"),
    ("control eval --controller {dir}/typo.json", 2, "state_bound"),
    ("control eval --controller {dir}/c.json --benchmark pendulum-swingup", 2, "not a dimension"),
    ("tune control --benchmark nope --data {dir}/d.npz --out {dir}/run", 2, "nope"),
    ("tune control --benchmark pendulum-swingup --data {dir}/d.npz --out {dir}/run", 2, "pendulum"),
    ("tune control --benchmark cartpole-swingup --data {dir}/d.npz --mode sideways --out {dir}/run", 2, "sideways"),
    ("tune control --benchmark cartpole-swingup --data {dir}/d.npz --optimizers nope --out {dir}/run", 2, "nope"),
    ("tune control --benchmark cartpole-swingup --data {dir}/d.npz --state-bounds x=5:1 --out {dir}/run", 2, "LO"),
    // Bayesian optimisation from the shell.
    ("opt init --space {dir}/missing.json --dir {dir}/opt2", 2, "missing.json"),
    ("opt init --space {dir}/m.csv --dir {dir}/opt2", 2, "m.csv"),
    ("opt ask --dir {dir}/missing", 2, "missing"),
    ("opt ask --dir {dir}/opt --n 0", 2, "--n"),
    ("opt tell --dir {dir}/opt --id 99 --cost 1", 2, "99"),
    ("opt tell --dir {dir}/opt --id 0 --cost abc", 2, "abc"),
    ("opt show --dir {dir}/missing", 2, "missing"),
    // Portfolios.
    ("portfolio build --matrix {dir}/missing.csv --size 1 -o {dir}/p.json", 2, "missing.csv"),
    ("portfolio build --matrix {dir}/m.csv --size 0 -o {dir}/p.json", 2, "--size"),
    ("portfolio build --matrix {dir}/list.json --size 1 -o {dir}/p.json", 2, "list.json"),
    ("portfolio show {dir}/missing.json", 2, "missing.json"),
    // Variants and spaces.
    ("variants write --robot nope --gravity 2 -o {dir}/x.xml", 2, "nope"),
    ("variants write --robot hopper -o {dir}/x.xml", 2, "--gravity"),
    ("variants write --urdf {dir}/r.urdf --part nope --scale 2 -o {dir}/x.urdf", 2, "nope"),
    ("variants write --urdf {dir}/missing.urdf --part link --scale 2 -o {dir}/x.urdf", 2, "missing.urdf"),
    ("space show --models nope", 2, "nope"),
    ("benchmarks list --nope", 2, "--nope"),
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
    std::fs::write(dir.join("dupcols.csv"), "x,x,u\n1,2,3\n4,5,6\n").unwrap();
    std::fs::write(dir.join("flat-time.csv"), "t,x,u\n0,2,3\n0,5,6\n").unwrap();
    std::fs::write(dir.join("empty-space.json"), r#"{"hyperparameters": []}"#).unwrap();
    std::fs::write(
        dir.join("blocks.csv"),
        "id,x,u\n1,0,0\n1,1,1\n2,0,0\n2,1,1\n1,2,2\n1,3,3\n",
    )
    .unwrap();
    let controller = std::fs::read_to_string(dir.join("c.json")).unwrap();
    std::fs::write(
        dir.join("wrongbench.json"),
        controller.replacen("cartpole-swingup", "cartpole-swingdown", 1),
    )
    .unwrap();
    std::fs::write(
        dir.join("unknown-optimizer.json"),
        controller.replacen("\"iLQR\"", "\"iLQX\"", 1),
    )
    .unwrap();
    std::fs::write(
        dir.join("typo.json"),
        controller.replacen("\"seed\"", "\"state_bound\": [], \"seed\"", 1),
    )
    .unwrap();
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
    let urdf = std::fs::read_to_string(dir.join("r.urdf")).unwrap();
    std::fs::write(
        dir.join("negeffort.urdf"),
        urdf.replace("effort=\"1\"", "effort=\"-10\""),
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
    let fitted = tempfile::tempdir().unwrap();
    ok(&[
        "tune",
        "model",
        "--data",
        p(&dir.join("d.npz")),
        "--models",
        "arx",
        "--iters",
        "1",
        "--init",
        "default",
        "--portfolio",
        "none",
        "--out",
        p(&fitted.path().join("run")),
    ]);
    let mut model: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fitted.path().join("run/model.json")).unwrap(),
    )
    .unwrap();
    model["class_version"] = "0.0-old".into();
    std::fs::write(dir.join("old-model.json"), model.to_string()).unwrap();
    ok(&["opt", "ask", "--dir", p(&dir.join("opt")), "--n", "1"]);
    ok(&[
        "opt",
        "tell",
        "--dir",
        p(&dir.join("opt")),
        "--id",
        "0",
        "--cost",
        "2",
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

#[test]
fn model_eval_leaves_out_the_default_horizons_short_data_cannot_give() {
    let tmp = tempfile::tempdir().unwrap();
    fixtures(tmp.path());
    let run = tmp.path().join("run");
    ok(&[
        "tune",
        "model",
        "--data",
        p(&tmp.path().join("d.npz")),
        "--models",
        "arx",
        "--iters",
        "2",
        "--portfolio",
        "none",
        "--out",
        p(&run),
    ]);
    let short = tmp.path().join("short.npz");
    ok(&[
        "data",
        "generate",
        "--benchmark",
        "cartpole-swingup",
        "--trajs",
        "3",
        "--steps",
        "8",
        "--seed",
        "2",
        "-o",
        p(&short),
    ]);
    let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args([
            "model",
            "eval",
            "--model",
            p(&run),
            "--data",
            p(&short),
            "--json",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("horizon 20 is left out"), "{stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let horizons: Vec<u64> = v["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["horizon"].as_u64().unwrap())
        .collect();
    assert_eq!(horizons[0], 1);
    assert!(!horizons.contains(&20), "{horizons:?}");
    // Asked for explicitly, a horizon the data cannot give is an error.
    let out = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args([
            "model",
            "eval",
            "--model",
            p(&run),
            "--data",
            p(&short),
            "--horizons",
            "1,20",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("horizon 20"));
}
