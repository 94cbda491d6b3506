//! End-to-end tests of `mpcfolio opt` (ask/tell BO of an external program) and
//! `mpcfolio portfolio`.

mod common;

use common::{ok, p, user_error};
use serde_json::Value;
use std::path::Path;

const SPACE: &str = r#"{
  "hyperparameters": [
    {"name": "kind", "type": "categorical", "choices": ["a", "b"]},
    {"name": "x", "type": "uniform_float", "lower": -5.0, "upper": 5.0},
    {"name": "n", "type": "uniform_int", "lower": 1, "upper": 100, "log": true},
    {"name": "y", "type": "uniform_float", "lower": 0.0, "upper": 1.0}
  ],
  "conditions": [{"child": "y", "parent": "kind", "type": "EQ", "value": "b"}],
  "forbiddens": []
}"#;

/// The external program being tuned.
fn cost(config: &Value) -> f64 {
    let x = config["x"].as_f64().unwrap();
    let n = config["n"].as_f64().unwrap();
    let extra = match config.get("y") {
        Some(y) => (y.as_f64().unwrap() - 0.3).powi(2),
        None => 1.0,
    };
    (x - 1.0).powi(2) + (n.ln() - 2.0).powi(2) + extra
}

fn ask(dir: &Path, n: usize) -> Vec<(u64, Value)> {
    ok(&["opt", "ask", "--dir", p(dir), "--n", &n.to_string()])
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap();
            (v["id"].as_u64().unwrap(), v["config"].clone())
        })
        .collect()
}

fn tell(dir: &Path, id: u64, c: f64) {
    ok(&[
        "opt",
        "tell",
        "--dir",
        p(dir),
        "--id",
        &id.to_string(),
        "--cost",
        &c.to_string(),
    ]);
}

fn run_loop(dir: &Path, iterations: usize) -> Vec<Value> {
    let mut seen = Vec::new();
    for _ in 0..iterations {
        let (id, config) = ask(dir, 1).remove(0);
        tell(dir, id, cost(&config));
        seen.push(config);
    }
    seen
}

#[test]
fn ask_tell_loop_improves_and_is_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.json");
    std::fs::write(&space, SPACE).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for d in [&a, &b] {
        ok(&[
            "opt",
            "init",
            "--space",
            p(&space),
            "--dir",
            p(d),
            "--seed",
            "4",
            "--n-init",
            "5",
        ]);
    }
    let first = run_loop(&a, 25);
    let second = run_loop(&b, 25);
    assert_eq!(
        first, second,
        "the same seed gives the same proposals across processes"
    );
    let distinct: std::collections::BTreeSet<String> =
        first.iter().map(|c| c.to_string()).collect();
    assert_eq!(distinct.len(), 25, "no configuration is proposed twice");
    let costs: Vec<f64> = first.iter().map(cost).collect();
    let initial_best = costs[..5].iter().cloned().fold(f64::INFINITY, f64::min);
    let final_best = costs.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(
        final_best < initial_best,
        "BO improves on the initial design: {final_best} vs {initial_best}"
    );

    let show: Value =
        serde_json::from_str(&ok(&["opt", "show", "--dir", p(&a), "--json"])).unwrap();
    assert_eq!(show["trials"].as_array().unwrap().len(), 25);
    assert!((show["incumbent"]["cost"].as_f64().unwrap() - final_best).abs() < 1e-12);
    let text = ok(&["opt", "show", "--dir", p(&a)]);
    assert!(text.contains("25 trials (25 succeeded"), "{text}");
}

#[test]
fn batches_failures_and_warm_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.json");
    std::fs::write(&space, SPACE).unwrap();
    let dir = tmp.path().join("run");
    ok(&[
        "opt",
        "init",
        "--space",
        p(&space),
        "--dir",
        p(&dir),
        "--init",
        "default",
    ]);
    // A known result before the first ask.
    let known = ok(&[
        "opt",
        "tell",
        "--dir",
        p(&dir),
        "--config",
        r#"{"kind": "a", "x": 1.0, "n": 7}"#,
        "--cost",
        "1.5",
    ]);
    assert_eq!(serde_json::from_str::<Value>(&known).unwrap()["id"], 0);
    let batch = ask(&dir, 4);
    assert_eq!(batch.len(), 4);
    let ids: Vec<u64> = batch.iter().map(|b| b.0).collect();
    assert_eq!(ids, vec![1, 2, 3, 4]);
    let configs: std::collections::BTreeSet<String> =
        batch.iter().map(|b| b.1.to_string()).collect();
    assert_eq!(configs.len(), 4, "a batch holds distinct configurations");
    ok(&[
        "opt",
        "tell",
        "--dir",
        p(&dir),
        "--id",
        "1",
        "--status",
        "crashed",
    ]);
    ok(&[
        "opt",
        "tell",
        "--dir",
        p(&dir),
        "--id",
        "2",
        "--status",
        "timeout",
    ]);
    tell(&dir, 3, 2.0);
    // 4 stays pending; BO continues around it.
    let more = ask(&dir, 2);
    assert_eq!(more[0].0, 5);
    let text = ok(&["opt", "show", "--dir", p(&dir)]);
    assert!(
        text.contains("7 trials (2 succeeded, 1 crashed, 1 timed out, 0 invalid, 3 pending)"),
        "{text}"
    );
    assert!(text.contains("incumbent: trial 0 cost 1.5"), "{text}");

    user_error(
        &["opt", "tell", "--dir", p(&dir), "--id", "3", "--cost", "1"],
        &["trial 3", "already told"],
    );
    user_error(
        &["opt", "tell", "--dir", p(&dir), "--id", "99", "--cost", "1"],
        &["trial 99", "no such trial"],
    );
    user_error(
        &[
            "opt",
            "tell",
            "--dir",
            p(&dir),
            "--id",
            "4",
            "--cost",
            "NaN",
        ],
        &["trial 4", "finite cost"],
    );
    user_error(
        &["opt", "tell", "--dir", p(&dir), "--id", "4"],
        &["trial 4", "needs a cost"],
    );
    user_error(
        &[
            "opt",
            "tell",
            "--dir",
            p(&dir),
            "--config",
            r#"{"kind": "a", "x": 9.0, "n": 7}"#,
            "--cost",
            "1",
        ],
        &["--config", "x", "9"],
    );
    user_error(
        &[
            "opt",
            "tell",
            "--dir",
            p(&dir),
            "--config",
            r#"{"kind": "a", "x": 1.0, "n": 7, "y": 0.5}"#,
            "--cost",
            "1",
        ],
        &["--config", "y"],
    );
    // The failed calls left the log as it was.
    let after = ok(&["opt", "show", "--dir", p(&dir)]);
    assert_eq!(text, after);
}

#[test]
fn a_kill_mid_write_loses_nothing_acknowledged() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.json");
    std::fs::write(&space, SPACE).unwrap();
    let dir = tmp.path().join("run");
    ok(&[
        "opt",
        "init",
        "--space",
        p(&space),
        "--dir",
        p(&dir),
        "--n-init",
        "3",
    ]);
    run_loop(&dir, 4);
    // A torn record, as a kill during a write leaves it.
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(dir.join("trials.jsonl"))
        .unwrap();
    f.write_all(br#"{"event":"tell","id":4,"sta"#).unwrap();
    drop(f);
    let show: Value =
        serde_json::from_str(&ok(&["opt", "show", "--dir", p(&dir), "--json"])).unwrap();
    assert_eq!(show["trials"].as_array().unwrap().len(), 4);
    run_loop(&dir, 2);
    let show: Value =
        serde_json::from_str(&ok(&["opt", "show", "--dir", p(&dir), "--json"])).unwrap();
    assert_eq!(show["trials"].as_array().unwrap().len(), 6);
}

#[test]
fn bad_spaces_and_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let write = |name: &str, text: &str| {
        let f = tmp.path().join(name);
        std::fs::write(&f, text).unwrap();
        f
    };
    let cases = [
        (
            "unknown.json",
            r#"{"hyperparameters": [{"name": "x", "type": "gaussian_mixture"}]}"#,
            "gaussian_mixture",
        ),
        (
            "quantised.json",
            r#"{"hyperparameters": [{"name": "x", "type": "uniform_float", "lower": 0, "upper": 1, "q": 0.1}]}"#,
            "quantised hyperparameters",
        ),
        (
            "bounds.json",
            r#"{"hyperparameters": [{"name": "x", "type": "uniform_float", "lower": 2, "upper": 1}]}"#,
            "x",
        ),
        (
            "log.json",
            r#"{"hyperparameters": [{"name": "x", "type": "uniform_float", "lower": 0, "upper": 1, "log": true}]}"#,
            "x",
        ),
        (
            "default.json",
            r#"{"hyperparameters": [{"name": "x", "type": "uniform_float", "lower": 0, "upper": 1, "default": 3}]}"#,
            "x",
        ),
        (
            "parent.json",
            r#"{"hyperparameters": [{"name": "x", "type": "uniform_float", "lower": 0, "upper": 1}],
                "conditions": [{"child": "x", "parent": "ghost", "type": "EQ", "value": 1}]}"#,
            "ghost",
        ),
        ("syntax.json", "{\"hyperparameters\": [", "syntax.json"),
    ];
    for (name, text, needle) in cases {
        let f = write(name, text);
        user_error(
            &["opt", "init", "--space", p(&f), "--dir", p(&dir)],
            &[name, needle],
        );
        assert!(
            !dir.join("run.json").exists(),
            "{name}: no run is created from a bad space"
        );
    }
    user_error(
        &["opt", "ask", "--dir", p(&tmp.path().join("nowhere"))],
        &["nowhere", "run.json"],
    );
    let good = write("good.json", SPACE);
    ok(&["opt", "init", "--space", p(&good), "--dir", p(&dir)]);
    user_error(
        &["opt", "init", "--space", p(&good), "--dir", p(&dir)],
        &["run.json", "exists"],
    );
    user_error(
        &[
            "opt",
            "init",
            "--space",
            p(&good),
            "--dir",
            p(&tmp.path().join("x")),
            "--init",
            "lhs",
        ],
        &["--init", "lhs"],
    );
}

#[test]
fn portfolio_build_show_and_warm_start() {
    let tmp = tempfile::tempdir().unwrap();
    let matrix = tmp.path().join("matrix.csv");
    std::fs::write(
        &matrix,
        "dataset,c0,c1,c2,c3\nd0,1.0,2.0,3.0,0.5\nd1,4.0,1.0,2.0,3.0\nd2,1.0,1.0,0.2,2.0\n",
    )
    .unwrap();
    let out = tmp.path().join("portfolio.json");
    ok(&[
        "portfolio",
        "build",
        "--matrix",
        p(&matrix),
        "--size",
        "2",
        "--seed",
        "1",
        "-o",
        p(&out),
    ]);
    let shown = ok(&["portfolio", "show", p(&out)]);
    assert!(shown.contains("c"), "{shown}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(
        v.to_string().contains("d0"),
        "provenance keeps the datasets"
    );

    // Warm start: a portfolio with configurations becomes the initial design, in order.
    let configs = tmp.path().join("configs.json");
    std::fs::write(
        &configs,
        r#"{"c0": {"kind": "a", "x": 0.0, "n": 3}, "c1": {"kind": "b", "x": 1.0, "n": 5, "y": 0.25},
            "c2": {"kind": "a", "x": -2.0, "n": 40}, "c3": {"kind": "b", "x": 4.5, "n": 1, "y": 0.5}}"#,
    )
    .unwrap();
    let warm = tmp.path().join("warm.json");
    ok(&[
        "portfolio",
        "build",
        "--matrix",
        p(&matrix),
        "--configs",
        p(&configs),
        "--size",
        "3",
        "--fill",
        "-o",
        p(&warm),
    ]);
    let portfolio: Value = serde_json::from_str(&std::fs::read_to_string(&warm).unwrap()).unwrap();
    let members: Vec<Value> = portfolio["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["config"].clone())
        .collect();
    assert_eq!(members.len(), 3);
    let space = tmp.path().join("space.json");
    std::fs::write(&space, SPACE).unwrap();
    let run = tmp.path().join("run");
    ok(&[
        "opt",
        "init",
        "--space",
        p(&space),
        "--dir",
        p(&run),
        "--init",
        &format!("portfolio={}", p(&warm)),
    ]);
    let asked: Vec<Value> = ask(&run, 3).into_iter().map(|(_, c)| c).collect();
    assert_eq!(asked, members, "exactly the portfolio's members, in order");
    let no_configs = tmp.path().join("bare.json");
    ok(&[
        "portfolio",
        "build",
        "--matrix",
        p(&matrix),
        "--size",
        "2",
        "-o",
        p(&no_configs),
    ]);
    user_error(
        &[
            "opt",
            "init",
            "--space",
            p(&space),
            "--dir",
            p(&tmp.path().join("r2")),
            "--init",
            &format!("portfolio={}", p(&no_configs)),
        ],
        &["bare.json", "no configuration"],
    );

    let bad = tmp.path().join("bad.csv");
    std::fs::write(&bad, "dataset,c0,c1\nd0,1.0,abc\n").unwrap();
    user_error(
        &[
            "portfolio",
            "build",
            "--matrix",
            p(&bad),
            "--size",
            "1",
            "-o",
            p(&out),
        ],
        &["bad.csv", "abc"],
    );
    std::fs::write(&bad, "dataset,c0,c1\nd0,1.0,NaN\n").unwrap();
    user_error(
        &[
            "portfolio",
            "build",
            "--matrix",
            p(&bad),
            "--size",
            "1",
            "-o",
            p(&out),
        ],
        &["bad.csv", "NaN"],
    );
}

/// `opt show` reads without the run's lock, so it answers while another command holds it; and
/// extreme costs print in a short form.
#[test]
fn show_reads_without_the_lock_and_prints_short_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let space = tmp.path().join("space.json");
    std::fs::write(&space, SPACE).unwrap();
    let dir = tmp.path().join("run");
    ok(&["opt", "init", "--space", p(&space), "--dir", p(&dir)]);
    let (id, _) = ask(&dir, 1).remove(0);
    tell(&dir, id, -1e308);
    let held = tmp.path().join("held");
    // --no-fork: the lock holder is the process killed below, not a child that outlives it.
    let mut holder = std::process::Command::new("flock")
        .arg("--no-fork")
        .arg(dir.join(".lock"))
        .args(["-c", &format!("touch {} && exec sleep 600", held.display())])
        .spawn()
        .expect("flock(1) from util-linux");
    while !held.exists() {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let shown = ok(&["opt", "show", "--dir", p(&dir)]);
    holder.kill().unwrap();
    holder.wait().unwrap();
    assert!(shown.contains("-1.000000e308"), "{shown}");
    assert!(
        shown.contains(&format!("incumbent: trial {id} cost -1e308")),
        "{shown}"
    );
}
