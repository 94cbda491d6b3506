//! End-to-end tests of meta-learning from the command line: `model score`, `meta init / run /
//! status / evaluate` on a small META (4 small datasets), matrix cells equal to `model score`,
//! kill -9 at random moments in every stage with nothing recomputed, and the bad inputs of the
//! issue.

mod common;

use common::{mpcfolio, ok, p, user_error};
use serde_json::Value;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn data(dir: &Path, name: &str, benchmark: &str, seed: &str) -> PathBuf {
    let f = dir.join(format!("{name}.npz"));
    ok(&[
        "data",
        "generate",
        "--benchmark",
        benchmark,
        "--trajs",
        "12",
        "--steps",
        "40",
        "--seed",
        seed,
        "-o",
        p(&f),
    ]);
    f
}

/// The complete lines of a log (a kill can leave a torn last line, which the run drops).
fn lines(path: &Path) -> Vec<Value> {
    match std::fs::read_to_string(path) {
        Ok(text) => text[..text.rfind('\n').map_or(0, |i| i + 1)]
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| serde_json::from_str(l).unwrap())
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// A dataset of `runs` trajectories whose states are around 1e200: every model's squared
/// errors overflow, so every evaluation on it fails.
fn huge_dataset(dir: &Path, runs: usize) -> PathBuf {
    let csv = dir.join("huge.csv");
    let mut text = String::from("run,x,u\n");
    for run in 0..runs {
        for t in 0..20 {
            text.push_str(&format!("{run},{}e200,{}\n", (t * 7 + run) % 11, t % 3));
        }
    }
    std::fs::write(&csv, text).unwrap();
    let out = dir.join("huge.npz");
    ok(&[
        "data",
        "import-csv",
        p(&csv),
        "--controls",
        "u",
        "--states",
        "x",
        "--trajectory-column",
        "run",
        "--dt",
        "0.1",
        "-o",
        p(&out),
    ]);
    out
}

/// Four small datasets of four systems.
fn datasets(dir: &Path) -> Vec<PathBuf> {
    vec![
        data(dir, "cartpole", "cartpole-swingup", "1"),
        data(dir, "pendulum", "pendulum-swingup", "2"),
        data(dir, "integrator", "double-integrator", "3"),
        data(dir, "cartpole2", "cartpole-swingup-v2", "4"),
    ]
}

fn init(meta: &Path, files: &[PathBuf], extra: &[&str]) -> String {
    let list = files.iter().map(|f| p(f)).collect::<Vec<_>>().join(",");
    let mut args = vec![
        "meta",
        "init",
        "--datasets",
        &list,
        "--out",
        p(meta),
        "--iters",
        "6",
        "--models",
        "arx,sindy,koopman,mlp",
        "--sizes",
        "2,3",
        "--timeout",
        "120",
    ];
    args.extend_from_slice(extra);
    ok(&args)
}

/// Everything the META directory has finished: trials per candidate run and cells.
fn finished(meta: &Path) -> (Vec<(String, Vec<Value>)>, Vec<Value>) {
    let mut runs = Vec::new();
    if let Ok(dirs) = std::fs::read_dir(meta.join("candidates")) {
        let mut names: Vec<String> = dirs
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        for n in names {
            runs.push((
                n.clone(),
                lines(&meta.join("candidates").join(&n).join("trials.jsonl")),
            ));
        }
    }
    (runs, lines(&meta.join("matrix.jsonl")))
}

/// Nothing finished before is lost or changed, and nothing is there twice.
fn check_kept(before: &(Vec<(String, Vec<Value>)>, Vec<Value>), meta: &Path) {
    let after = finished(meta);
    for (name, trials) in &before.0 {
        let now = &after.0.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(&now[..trials.len()], &trials[..], "{name}: a trial changed");
        let ids: HashSet<u64> = now.iter().map(|t| t["id"].as_u64().unwrap()).collect();
        assert_eq!(ids.len(), now.len(), "{name}: a trial was run twice");
    }
    assert_eq!(&after.1[..before.1.len()], &before.1[..], "a cell changed");
    let cells: HashSet<(String, String)> = after
        .1
        .iter()
        .map(|c| (c["dataset"].to_string(), c["candidate"].to_string()))
        .collect();
    assert_eq!(cells.len(), after.1.len(), "a cell was scored twice");
}

#[test]
fn meta_pipeline_cells_equal_model_score_and_survive_kills() {
    let tmp = tempfile::tempdir().unwrap();
    let files = datasets(tmp.path());
    let meta = tmp.path().join("META");
    init(&meta, &files, &[]);
    // The same plan again is accepted; another is refused, naming the field.
    init(&meta, &files, &[]);
    let list = files.iter().map(|f| p(f)).collect::<Vec<_>>().join(",");
    user_error(
        &[
            "meta",
            "init",
            "--datasets",
            &list,
            "--out",
            p(&meta),
            "--iters",
            "7",
        ],
        &["plan.json", "budget", "another plan"],
    );

    // Kill -9 inside every stage: mid-tuning of the first dataset, between datasets, early
    // and late in the matrix; then a run that finishes on its own.
    let count = |file: &str| lines(&meta.join(file)).len();
    let first_trials = || lines(&meta.join("candidates/cartpole/trials.jsonl")).len();
    let points: Vec<Box<dyn Fn() -> bool>> = vec![
        Box::new(|| first_trials() >= 2),
        Box::new(|| count("candidates.jsonl") >= 2),
        Box::new(|| count("matrix.jsonl") >= 3),
        Box::new(|| count("matrix.jsonl") >= 9),
    ];
    let mut points = points.into_iter();
    let mut kills = 0;
    loop {
        let before = finished(&meta);
        let mut child = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
            .args(["meta", "run", p(&meta), "--jobs", "2"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let point = points.next();
        let ended = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break Some(status);
            }
            if point.as_ref().is_some_and(|reached| reached()) {
                break None;
            }
            std::thread::sleep(Duration::from_millis(2));
        };
        match ended {
            Some(status) => {
                assert!(status.success(), "meta run failed");
                check_kept(&before, &meta);
                if point.is_none() {
                    break;
                }
            }
            None => {
                // SIGKILL.
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
                check_kept(&before, &meta);
            }
        }
    }
    assert!(
        kills >= 3,
        "only {kills} of the kills happened before the run finished"
    );
    let status = ok(&["meta", "status", p(&meta)]);
    assert!(status.contains("stage done"), "{status}");

    // Every cell equals `model score` of its configuration on its dataset: bit for bit.
    let candidates: Value =
        serde_json::from_str(&std::fs::read_to_string(meta.join("candidates.json")).unwrap())
            .unwrap();
    let cells = lines(&meta.join("matrix.jsonl"));
    let n_candidates = candidates["candidates"].as_array().unwrap().len();
    assert_eq!(cells.len(), 4 * n_candidates);
    let mut classes = HashSet::new();
    for cell in &cells {
        let cand = candidates["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == cell["candidate"])
            .unwrap();
        let file = tmp
            .path()
            .join(format!("{}.npz", cell["dataset"].as_str().unwrap()));
        let config = cand["config"].to_string();
        let out = mpcfolio(&[
            "model",
            "score",
            "--data",
            p(&file),
            "--config",
            &config,
            "--json",
        ]);
        let scored: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(
            scored["score"], cell["score"],
            "cell ({}, {}) vs model score",
            cell["dataset"], cell["candidate"]
        );
        assert_eq!(
            scored["fold_scores"],
            cell.get("fold_scores")
                .cloned()
                .unwrap_or(Value::Array(vec![]))
        );
        classes.insert(cell["class"].as_str().unwrap().to_string());
    }
    // A candidate's own cell is its tuning's score of the same configuration.
    for cand in candidates["candidates"].as_array().unwrap() {
        let own = cells
            .iter()
            .find(|c| c["dataset"] == cand["name"] && c["candidate"] == cand["name"])
            .unwrap();
        assert_eq!(own["score"], cand["score"], "{}", cand["name"]);
    }

    // Portfolios and the matrix; a portfolio records the budget actually spent.
    let csv = std::fs::read_to_string(meta.join("matrix.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    let portfolio: Value =
        serde_json::from_str(&std::fs::read_to_string(meta.join("portfolio-3.json")).unwrap())
            .unwrap();
    let spent = portfolio["provenance"]["meta"]["spent"].as_array().unwrap();
    assert_eq!(spent.len(), 4);
    assert!(spent.iter().all(|s| s["trials"] == 6), "{spent:?}");
    ok(&["portfolio", "show", p(&meta.join("portfolio-3.json"))]);

    // Leave one dataset out: a loss per size, in [0, 1], non-increasing.
    let loo: Value = serde_json::from_str(&ok(&[
        "meta",
        "evaluate",
        p(&meta),
        "--max-size",
        "3",
        "--json",
    ]))
    .unwrap();
    for h in loo["held_out"].as_array().unwrap() {
        let loss: Vec<f64> = h["loss"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(loss.windows(2).all(|w| w[1] <= w[0]), "{loss:?}");
        assert!(loss.iter().all(|l| (0.0..=1.0).contains(l)));
        assert!(!h["members"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m == &h["dataset"]));
    }

    // Warm-starting from a META portfolio on one of its own datasets says that it leaks; a
    // size beyond the portfolio uses all members and says so.
    let run = tmp.path().join("warm");
    let o = mpcfolio(&[
        "tune",
        "model",
        "--data",
        p(&files[0]),
        "--models",
        "arx,sindy,koopman,mlp",
        "--portfolio",
        p(&meta.join("portfolio-3.json")),
        "--portfolio-size",
        "9",
        "--iters",
        "3",
        "--out",
        p(&run),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("`cartpole`, one of the datasets"),
        "{stderr}"
    );
    assert!(stderr.contains("larger than the portfolio"), "{stderr}");
    let first = &lines(&run.join("trials.jsonl"))
        .into_iter()
        .find(|t| t["id"] == 0)
        .unwrap()["config"];
    assert_eq!(first, &portfolio["members"][0]["config"]);

    // A dataset whose content changed is refused on resume, with its name.
    std::fs::copy(&files[0], &files[1]).unwrap();
    user_error(&["meta", "run", p(&meta)], &["pendulum", "changed"]);
}

#[test]
fn model_score_is_repeatable_and_checks_its_configuration() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "cartpole", "cartpole-swingup", "5");
    let mlp = r#"{"model": "MLP", "MLP:hidden_size_1": 16, "MLP:n_hidden_layers": "1", "MLP:batchnorm": false}"#;
    let score = |config: &str| -> Value {
        serde_json::from_str(&ok(&[
            "model",
            "score",
            "--data",
            p(&d),
            "--config",
            config,
            "--seed",
            "3",
            "--json",
        ]))
        .unwrap()
    };
    let (a, b) = (score(mlp), score(mlp));
    assert_eq!(
        a["score"], b["score"],
        "the same seed gives the same MLP score"
    );
    assert_eq!(a["fold_scores"].as_array().unwrap().len(), 3);
    // The reference's bool is read as our string choice, and written as the string.
    assert_eq!(a["config"]["MLP:batchnorm"], "false");
    // A file holding {"config": …} (an incumbent.json) works too.
    let file = tmp.path().join("incumbent.json");
    std::fs::write(&file, format!(r#"{{"config": {mlp}, "score": 1.0}}"#)).unwrap();
    assert_eq!(score(p(&file))["score"], a["score"]);
    // Holdout and horizon are the tuner's.
    let holdout: Value = serde_json::from_str(&ok(&[
        "model",
        "score",
        "--data",
        p(&d),
        "--config",
        r#"{"model": "ARX"}"#,
        "--holdout",
        "0.3",
        "--horizon",
        "3",
        "--json",
    ]))
    .unwrap();
    assert_eq!(holdout["fold_scores"].as_array().unwrap().len(), 1);

    // A configuration of another space is an error naming the hyperparameter.
    user_error(
        &[
            "model",
            "score",
            "--data",
            p(&d),
            "--config",
            r#"{"model": "ARX", "MLP:lr": 0.1}"#,
        ],
        &["MLP:lr", "inactive"],
    );
    user_error(
        &[
            "model",
            "score",
            "--data",
            p(&d),
            "--config",
            r#"{"model": "ARX", "ARX:nope": 1}"#,
        ],
        &["ARX:nope", "not a hyperparameter"],
    );
    user_error(
        &[
            "model",
            "score",
            "--data",
            p(&d),
            "--config",
            r#"{"model": "Nope"}"#,
        ],
        &["model", "Nope"],
    );
    user_error(
        &["model", "score", "--data", p(&d), "--config", "{not json"],
        &["--config", "json"],
    );
}

#[test]
fn a_diverging_model_is_a_failed_score_not_a_crash() {
    let tmp = tempfile::tempdir().unwrap();
    let d = huge_dataset(tmp.path(), 4);
    let out = mpcfolio(&[
        "model",
        "score",
        "--data",
        p(&d),
        "--config",
        r#"{"model": "ARX"}"#,
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "crashed");
    assert!(v["score"].is_null());
    assert!(!v["message"].as_str().unwrap().is_empty(), "{v}");
}

#[test]
fn bad_dataset_lists_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let a = data(tmp.path(), "a", "pendulum-swingup", "1");
    let meta = tmp.path().join("META");
    let twice = format!("{},{}", p(&a), p(&a));
    user_error(
        &["meta", "init", "--datasets", &twice, "--out", p(&meta)],
        &["a.npz", "twice"],
    );
    let missing = format!("{},{}", p(&a), p(&tmp.path().join("gone.npz")));
    user_error(
        &["meta", "init", "--datasets", &missing, "--out", p(&meta)],
        &["gone.npz"],
    );
    // Not a META directory.
    user_error(&["meta", "run", p(tmp.path())], &["plan.json", "meta init"]);
    user_error(&["meta", "status", p(tmp.path())], &["plan.json"]);
}

#[test]
fn portfolio_import_keeps_the_order_and_reads_reference_configurations() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "cartpole", "cartpole-swingup", "6");
    let list = tmp.path().join("list.json");
    // A ConfigSpace-style dict (the reference's bool), then a named item.
    std::fs::write(
        &list,
        r#"[{"model": "MLP", "MLP:n_hidden_layers": "1", "MLP:hidden_size_1": 16,
             "MLP:nonlintype": "tanh", "MLP:lr": 0.001, "MLP:batchnorm": false},
            {"name": "arx2", "config": {"model": "ARX", "ARX:history": 2}}]"#,
    )
    .unwrap();
    let out = tmp.path().join("p.json");
    ok(&["portfolio", "import", "--configs", p(&list), "-o", p(&out)]);
    let shown = ok(&["portfolio", "show", p(&out)]);
    assert!(
        shown.contains("member-1") && shown.contains("arx2"),
        "{shown}"
    );
    let portfolio: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(portfolio["members"][0]["config"]["MLP:batchnorm"], "false");
    let run = tmp.path().join("run");
    ok(&[
        "tune",
        "model",
        "--data",
        p(&d),
        "--portfolio",
        p(&out),
        "--iters",
        "3",
        "--out",
        p(&run),
    ]);
    let mut trials = lines(&run.join("trials.jsonl"));
    trials.sort_by_key(|t| t["id"].as_u64().unwrap());
    assert_eq!(trials[0]["config"], portfolio["members"][0]["config"]);
    assert_eq!(trials[1]["config"], portfolio["members"][1]["config"]);
    // A member outside the space is refused, naming it.
    std::fs::write(&list, r#"[{"model": "ARX", "ARX:history": 99}]"#).unwrap();
    user_error(
        &["portfolio", "import", "--configs", p(&list)],
        &["list.json", "member-1", "ARX:history"],
    );
}

#[test]
fn portfolio_build_checks_configurations_and_never_picks_a_candidate_that_failed_everywhere() {
    let tmp = tempfile::tempdir().unwrap();
    let matrix = tmp.path().join("m.csv");
    std::fs::write(&matrix, "dataset,c1,c2\nd1,0.3,nan\nd2,0.1,nan\n").unwrap();
    let out = tmp.path().join("p.json");
    ok(&[
        "portfolio",
        "build",
        "--matrix",
        p(&matrix),
        "--size",
        "1",
        "--allow-failed",
        "-o",
        p(&out),
    ]);
    let portfolio: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(portfolio["members"][0]["name"], "c1", "{portfolio}");
    let configs = tmp.path().join("c.json");
    std::fs::write(&configs, r#"{"c1": 5, "c2": {"model": "ARX"}}"#).unwrap();
    let build = |configs: &Path| {
        vec![
            "portfolio".to_string(),
            "build".into(),
            "--matrix".into(),
            p(&matrix).into(),
            "--configs".into(),
            p(configs).into(),
            "--size".into(),
            "1".into(),
            "--allow-failed".into(),
            "-o".into(),
            p(&out).into(),
        ]
    };
    let args = build(&configs);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    user_error(&args, &["c.json", "c1", "expected an object"]);
    std::fs::write(&configs, r#"{"c2": {"model": "ARX"}}"#).unwrap();
    user_error(&args, &["c.json", "c1", "no configuration"]);
}

#[test]
fn time_limits_must_be_finite_and_at_most_a_week() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d", "pendulum-swingup", "1");
    let run = tmp.path().join("run");
    for t in ["1e19", "1e300", "inf", "0", "-3", "604801"] {
        let timeout = format!("--timeout={t}");
        user_error(
            &[
                "tune",
                "model",
                "--data",
                p(&d),
                "--iters",
                "1",
                &timeout,
                "--out",
                p(&run),
            ],
            &["--timeout", "a week"],
        );
        user_error(
            &[
                "model",
                "score",
                "--data",
                p(&d),
                "--config",
                r#"{"model": "ARX"}"#,
                &timeout,
            ],
            &["--timeout", "a week"],
        );
        let meta = tmp.path().join("M");
        user_error(
            &[
                "meta",
                "init",
                "--datasets",
                p(&d),
                "--out",
                p(&meta),
                &timeout,
            ],
            &["--timeout", "a week"],
        );
    }
    assert!(!run.exists(), "a refused run leaves nothing behind");
}

#[test]
fn a_dataset_on_which_every_trial_fails_is_a_failed_candidate_and_the_pipeline_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let a = data(tmp.path(), "cartpole", "cartpole-swingup", "1");
    let b = data(tmp.path(), "pendulum", "pendulum-swingup", "2");
    let c = data(tmp.path(), "integrator", "double-integrator", "3");
    let huge = huge_dataset(tmp.path(), 6);
    let meta = tmp.path().join("META");
    let list = [&a, &b, &c, &huge].map(|f| p(f).to_string()).join(",");
    ok(&[
        "meta",
        "init",
        "--datasets",
        &list,
        "--out",
        p(&meta),
        "--iters",
        "4",
        "--models",
        "arx,sindy",
        "--sizes",
        "2",
    ]);
    let out = mpcfolio(&["meta", "run", p(&meta)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("no trial succeeded on huge"), "{stderr}");
    assert!(
        stderr.contains("every candidate failed on huge"),
        "{stderr}"
    );
    let set: Value =
        serde_json::from_str(&std::fs::read_to_string(meta.join("candidates.json")).unwrap())
            .unwrap();
    assert_eq!(set["failed"], serde_json::json!(["huge"]));
    assert!(meta.join("portfolio-2.json").exists());
    // A rerun finishes at once, without redoing anything.
    let before = std::fs::read_to_string(meta.join("matrix.jsonl")).unwrap();
    ok(&["meta", "run", p(&meta)]);
    assert_eq!(
        std::fs::read_to_string(meta.join("matrix.jsonl")).unwrap(),
        before
    );
    // Leave-one-out needs, per held-out dataset, a candidate not its own.
    let evaluate = ["meta", "evaluate", p(&meta), "--max-size", "2"];
    if set["candidates"].as_array().unwrap().len() > 1 {
        ok(&evaluate);
    } else {
        user_error(&evaluate, &["too few"]);
    }
}
