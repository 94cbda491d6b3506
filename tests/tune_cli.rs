//! End-to-end tests of model tuning from the command line: the run directory, resume, worker
//! isolation (time-outs, killed workers), model evaluation and the bad inputs of the issue.

mod common;

use common::{generate as data, mpcfolio, ok, p, trials, user_error};
use serde_json::Value;

#[test]
fn tune_evaluate_and_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "cartpole-swingup", "12", "1");
    let test = data(tmp.path(), "test.npz", "cartpole-swingup", "4", "2");
    let run = tmp.path().join("run");
    let out = ok(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "arx,sindy,koopman",
        "--iters",
        "10",
        "--jobs",
        "2",
        "--out",
        p(&run),
    ]);
    assert!(out.contains("incumbent: trial"), "{out}");
    assert!(out.contains("model saved to"), "{out}");
    for f in [
        "run.json",
        "proposals.jsonl",
        "trials.jsonl",
        "incumbent.json",
        "model.json",
        "report.md",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    let records = trials(&run);
    assert_eq!(records.len(), 10);
    let classes: std::collections::BTreeSet<&str> = records
        .iter()
        .map(|t| t["class"].as_str().unwrap())
        .collect();
    assert!(
        classes
            .iter()
            .all(|c| ["ARX", "SINDy", "Koopman"].contains(c)),
        "{classes:?}"
    );
    let incumbent: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("incumbent.json")).unwrap())
            .unwrap();
    let best = records
        .iter()
        .filter_map(|t| t["score"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(incumbent["score"].as_f64().unwrap(), best);

    // The saved model scores on held-out data, per horizon and dimension.
    let eval: Value = serde_json::from_str(&ok(&[
        "model",
        "eval",
        "--model",
        p(&run),
        "--data",
        p(&test),
        "--horizons",
        "1,5",
        "--json",
    ]))
    .unwrap();
    let results = eval["results"].as_array().unwrap();
    assert_eq!(results.len(), 2);
    assert_eq!(results[0]["per_dim"].as_array().unwrap().len(), 4);
    assert!(results[0]["rmse"].as_f64().unwrap() <= results[1]["rmse"].as_f64().unwrap());
    let text = ok(&[
        "model",
        "eval",
        "--model",
        p(&run.join("model.json")),
        "--data",
        p(&test),
    ]);
    assert!(text.contains("theta") && text.contains("20"), "{text}");

    // Resume: refused without the flag, continues with it, keeps every finished trial.
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--models",
            "arx,sindy,koopman",
            "--iters",
            "12",
            "--out",
            p(&run),
        ],
        &["--resume"],
    );
    let out = ok(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "arx,sindy,koopman",
        "--iters",
        "12",
        "--out",
        p(&run),
        "--resume",
    ]);
    assert!(out.contains("10 resumed"), "{out}");
    let again = trials(&run);
    assert_eq!(again.len(), 12);
    assert_eq!(&again[..10], &records[..]);
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--models",
            "arx",
            "--iters",
            "12",
            "--out",
            p(&run),
            "--resume",
        ],
        &["classes"],
    );

    // A model from another system is refused, naming the systems.
    let other = data(tmp.path(), "pendulum.npz", "pendulum-swingup", "4", "3");
    user_error(
        &["model", "eval", "--model", p(&run), "--data", p(&other)],
        &["model.json", "system"],
    );
}

#[test]
fn space_show_lists_the_autoselect_space() {
    let json: Value = serde_json::from_str(&ok(&["space", "show"])).unwrap();
    let text = json.to_string();
    for name in [
        "MLP:lr",
        "ARX:history",
        "SINDy:threshold",
        "Koopman:method",
        "ApproximateGP:induce_count",
    ] {
        assert!(text.contains(name), "{name} missing");
    }
    let count = |v: &Value| v["hyperparameters"].as_array().unwrap().len();
    assert_eq!(
        count(&json),
        28,
        "the reference's AutoSelect space has 28 hyperparameters"
    );
    let all: Value = serde_json::from_str(&ok(&["space", "show", "--models", "all"])).unwrap();
    assert!(all.to_string().contains("GP:kernel") && all.to_string().contains("ARMLP:history"));
    let cs: Value = serde_json::from_str(&ok(&[
        "space",
        "show",
        "--models",
        "arx,mlp",
        "--configspace",
    ]))
    .unwrap();
    let names: Vec<&str> = cs["hyperparameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"model")
            && names.contains(&"ARX:history")
            && !names.iter().any(|n| n.starts_with("SINDy"))
    );
    user_error(
        &["space", "show", "--models", "arx,transformer"],
        &["transformer", "unknown model class"],
    );
}

#[test]
fn failures_are_trials_not_crashes() {
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "cartpole-swingup", "20", "1");
    // Trials whose workers hang are stopped at the time-out and recorded as timed out.
    let run = tmp.path().join("slow");
    let o = common::mpcfolio_with_fault(
        "hang:evaluate:0..",
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--models",
            "mlp",
            "--iters",
            "2",
            "--jobs",
            "2",
            "--timeout",
            "0.5",
            "--out",
            p(&run),
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(1),
        "no trial succeeded: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let records = trials(&run);
    assert_eq!(records.len(), 2);
    assert!(
        records.iter().all(|t| t["status"] == "timeout"),
        "{records:?}"
    );

    // Too few trajectories for the folds, and bad counts, are refused before any trial.
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--folds",
            "21",
            "--out",
            p(&tmp.path().join("x")),
        ],
        &["21 folds", "20"],
    );
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--iters",
            "0",
            "--out",
            p(&tmp.path().join("y")),
        ],
        &["--iters"],
    );
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&tmp.path().join("none.npz")),
            "--out",
            p(&tmp.path().join("z")),
        ],
        &["none.npz"],
    );
}

#[test]
fn a_killed_worker_is_a_crashed_trial_and_the_run_goes_on() {
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "cartpole-swingup", "6", "1");
    let run = tmp.path().join("run");
    // The worker of trial 1 dies of a signal mid-trial (a test hook, so no timing is involved).
    let o = common::mpcfolio_with_fault(
        "abort:evaluate:1",
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--models",
            "mlp,arx",
            "--iters",
            "6",
            "--jobs",
            "1",
            "--init",
            "default",
            "--out",
            p(&run),
        ],
    );
    assert!(
        o.status.success(),
        "the run survives its worker's death: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let records = trials(&run);
    assert_eq!(records.len(), 6);
    let crashed: Vec<&Value> = records
        .iter()
        .filter(|t| t["status"] == "crashed")
        .collect();
    assert_eq!(crashed.len(), 1, "{records:?}");
    assert!(
        crashed[0]["message"].as_str().unwrap().contains("signal 6"),
        "{:?}",
        crashed[0]
    );
    assert!(records.iter().any(|t| t["status"] == "success"));
}

#[test]
fn portfolio_warm_start_skips_members_that_do_not_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let train = data(tmp.path(), "train.npz", "cartpole-swingup", "9", "1");
    let matrix = tmp.path().join("m.csv");
    std::fs::write(&matrix, "dataset,a,b,c\nd0,1,2,3\nd1,3,1,2\nd2,2,3,1\n").unwrap();
    let configs = tmp.path().join("c.json");
    std::fs::write(
        &configs,
        r#"{"a": {"model": "ARX", "ARX:history": 2},
            "b": {"model": "ARX", "ARX:history": 99},
            "c": {"model": "Koopman", "Koopman:method": "lasso", "Koopman:lasso_alpha": 0.01,
                  "Koopman:poly_basis": "false", "Koopman:trig_basis": "false"}}"#,
    )
    .unwrap();
    let portfolio = tmp.path().join("p.json");
    ok(&[
        "portfolio",
        "build",
        "--matrix",
        p(&matrix),
        "--configs",
        p(&configs),
        "--size",
        "3",
        "-o",
        p(&portfolio),
    ]);
    let run = tmp.path().join("run");
    let o = mpcfolio(&[
        "tune",
        "model",
        "--data",
        p(&train),
        "--models",
        "arx,koopman",
        "--portfolio",
        p(&portfolio),
        "--iters",
        "4",
        "--out",
        p(&run),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("`b`") && stderr.contains("skipped"),
        "{stderr}"
    );
    let mut records = trials(&run);
    records.sort_by_key(|t| t["id"].as_u64().unwrap());
    let first: Vec<&Value> = records.iter().take(2).map(|t| &t["config"]).collect();
    let members: Value =
        serde_json::from_str(&std::fs::read_to_string(&portfolio).unwrap()).unwrap();
    let fitting: Vec<&Value> = members["members"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["name"] != "b")
        .map(|m| &m["config"])
        .collect();
    assert_eq!(
        first, fitting,
        "the fitting members are evaluated first, in order"
    );
    assert!(records.iter().take(2).all(|t| t["origin"] == "initial"));
    user_error(
        &[
            "tune",
            "model",
            "--data",
            p(&train),
            "--models",
            "arx,koopman",
            "--portfolio",
            p(&portfolio),
            "--strict",
            "--out",
            p(&tmp.path().join("strict")),
        ],
        &["p.json", "`b`", "ARX:history"],
    );
}
