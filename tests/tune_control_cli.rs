//! End-to-end tests of control tuning from the command line: a small run whose controller
//! `control eval` runs, resume after the tuner is killed, two-stage mode, and bad inputs.

mod common;

use common::{control_args as args, generate as data, mpcfolio, ok, p, trials, user_error};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_small_run_writes_a_controller_that_control_eval_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let run = tmp.path().join("run");
    let started = Instant::now();
    let o = mpcfolio(&args(&d, &run, "4"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    eprintln!(
        "tune control, 4 trials: {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("incumbent: trial"), "{out}");
    assert!(out.contains("controller saved to"), "{out}");
    assert!(out.contains("3 surrogates"), "{out}");
    // Progress: one line per trial.
    for k in 1..=4 {
        assert!(stderr.contains(&format!("trial {k}/4")), "{stderr}");
    }
    for f in [
        "run.json",
        "space.json",
        "surrogate-data.npz",
        "sysid-data.npz",
        "surrogate/model.json",
        "surrogates/bootstrap-1.json",
        "surrogates/bootstrap-2.json",
        "surrogates.json",
        "proposals.jsonl",
        "trials.jsonl",
        "incumbent.json",
        "controller.json",
        "controller-model.json",
        "report.md",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    let records = trials(&run);
    assert_eq!(records.len(), 4);
    for r in &records {
        assert!(
            ["iLQR", "MPPI"].contains(&r["optimizer"].as_str().unwrap()),
            "{r}"
        );
        assert!(
            ["ARX", "SINDy"].contains(&r["model"].as_str().unwrap()),
            "{r}"
        );
        if r["status"] == "success" {
            assert_eq!(r["surrogate_scores"].as_array().unwrap().len(), 3, "{r}");
            assert!(r["true_score"].is_number() && r["mean_solve_s"].is_number());
        } else {
            assert!(!r["message"].as_str().unwrap().is_empty(), "{r}");
        }
    }
    let incumbent = json(&run.join("incumbent.json"));
    let best = records
        .iter()
        .filter_map(|t| t["score"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(incumbent["score"].as_f64().unwrap(), best);

    // The run directory is a controller: control eval runs it on the true dynamics and gets
    // the score its trial logged, by the one definition (+100 when infeasible) both use.
    let eval: Value =
        serde_json::from_str(&ok(&["control", "eval", "--controller", p(&run), "--json"])).unwrap();
    let episode = &eval["episodes"][0];
    let penalty = if episode["termination"]["kind"] == "steps" {
        0.0
    } else {
        100.0
    };
    assert_eq!(
        episode["score"].as_f64().unwrap(),
        incumbent["true_score"].as_f64().unwrap(),
        "{eval}"
    );
    assert_eq!(
        episode["task_score"].as_f64().unwrap() + penalty,
        episode["score"].as_f64().unwrap()
    );
    assert_eq!(episode["infeasible"], penalty > 0.0);
    assert_eq!(
        json(&run.join("controller.json"))["optimizer"]["name"],
        incumbent["optimizer"]
    );
}

#[test]
fn resume_after_a_kill_continues_without_repeating_trials() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    // The reference: the same run, uninterrupted.
    let whole = tmp.path().join("whole");
    ok(&args(&d, &whole, "8"));

    let run = tmp.path().join("run");
    // Trials from 3 on hang (a test hook), so the kill below always lands mid-run.
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args(&d, &run, "8"))
        .env("MPCFOLIO_TEST_FAULT", "hang:control:3..")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    while trials(&run).len() < 2 && Instant::now() < deadline {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Command::new("kill")
        .args(["-9", &child.id().to_string()])
        .status()
        .unwrap();
    let status = child.wait().unwrap();
    let before = trials(&run);
    assert!(
        !status.success() && before.len() < 8,
        "the kill lands mid-run ({} trials done)",
        before.len()
    );

    user_error(&args(&d, &run, "8"), &["--resume"]);
    let mut again = args(&d, &run, "8");
    again.push("--resume");
    let out = ok(&again);
    assert!(out.contains(&format!("{} resumed", before.len())), "{out}");
    let after = trials(&run);
    assert_eq!(after.len(), 8);
    assert_eq!(
        &after[..before.len()],
        &before[..],
        "finished trials are kept"
    );
    let ids: std::collections::BTreeSet<u64> =
        after.iter().map(|t| t["id"].as_u64().unwrap()).collect();
    assert_eq!(ids.len(), 8, "no trial is repeated");
    // …and the resumed run evaluates what the uninterrupted one did.
    let key = |v: &[Value]| {
        let mut k: Vec<(u64, String, String)> = v
            .iter()
            .map(|t| {
                (
                    t["id"].as_u64().unwrap(),
                    t["config"].to_string(),
                    t["score"].to_string(),
                )
            })
            .collect();
        k.sort();
        k
    };
    assert_eq!(key(&after), key(&trials(&whole)));
    // Resuming with other surrogate settings is refused, naming the setting.
    let mut other = args(&d, &run, "8");
    let i = other.iter().position(|a| *a == "--bootstraps").unwrap();
    other[i + 1] = "3";
    other.push("--resume");
    user_error(&other, &["bootstraps"]);
}

#[test]
fn two_stage_fixes_the_model() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let run = tmp.path().join("run");
    let mut a = args(&d, &run, "3");
    a.extend(["--mode", "two-stage", "--model-iters", "2"]);
    let out = ok(&a);
    assert!(out.contains("incumbent: trial"), "{out}");
    let fixed = json(&run.join("sysid-model/model.json"));
    for r in trials(&run) {
        assert!(r["config"].get("model").is_none(), "{r}");
        assert_eq!(r["model"], fixed["class"]);
    }
    ok(&["control", "eval", "--controller", p(&run)]);
}

#[test]
fn bad_inputs_are_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let pendulum = data(tmp.path(), "p.npz", "pendulum-swingup", "8", "2");
    let out = |name: &str| tmp.path().join(name);
    let one_line = |a: &[&str], needles: &[&str]| {
        user_error(a, needles);
        let o = mpcfolio(a);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    };
    // Data of another system: both are named.
    let o = out("a");
    let a = args(&pendulum, &o, "2");
    one_line(&a, &["p.npz", "double-integrator", "theta", "\"x\""]);
    let o = out("b");
    let mut a = args(&d, &o, "2");
    a[3] = "no-such-benchmark";
    one_line(&a, &["no-such-benchmark", "unknown benchmark"]);
    let o = out("c");
    let mut a = args(&d, &o, "2");
    let i = a.iter().position(|x| *x == "--optimizers").unwrap();
    a[i + 1] = "ilqr,quantum";
    one_line(&a, &["quantum", "unknown optimizer"]);
    let o = out("d");
    one_line(&args(&d, &o, "0"), &["--iters"]);
    let o = out("e");
    let mut a = args(&d, &o, "2");
    a.extend(["--mode", "sideways"]);
    one_line(&a, &["--mode", "sideways"]);
    let o = out("f");
    let mut a = args(&d, &o, "2");
    let i = a.iter().position(|x| *x == "--surrogate-iters").unwrap();
    a[i + 1] = "0";
    one_line(&a, &["--surrogate-iters"]);
    let few = data(tmp.path(), "few.npz", "double-integrator", "4", "3");
    let o = out("g");
    one_line(&args(&few, &o, "2"), &["at least 6 trajectories"]);
    let o = out("h");
    let mut a = args(&d, &o, "2");
    let i = a.iter().position(|x| *x == "--timeout").unwrap();
    a[i + 1] = "0";
    one_line(&a, &["--timeout"]);
    let o = out("i");
    let mut a = args(&d, &o, "2");
    let i = a.iter().position(|x| *x == "--models").unwrap();
    a[i + 1] = "arx,transformer";
    one_line(&a, &["transformer", "unknown model class"]);
    // Nothing was tuned for any of them.
    for name in ["a", "b", "c", "d", "e", "f", "g", "h", "i"] {
        assert!(!out(name).join("trials.jsonl").exists(), "{name}");
    }
}

#[test]
fn transformers_and_a_warm_start_from_the_command_line() {
    let tmp = tempfile::tempdir().unwrap();
    let d = data(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let run = tmp.path().join("run");
    // A warm-start member that gives only the cost and the optimizer.
    let warm = tmp.path().join("warm.json");
    std::fs::write(
        &warm,
        r#"[{"x_Q": 5.0, "v_Q": 0.5, "optimizer": "iLQR", "iLQR:horizon": 10,
             "gauss_reg": "true", "GaussReg:reg_weight": 0.01, "x_goal": 0.05}]"#,
    )
    .unwrap();
    let mut a = args(&d, &run, "3");
    a.extend([
        "--gauss-reg",
        "--tunable-goal",
        "x=-0.1:0.1",
        "--state-bounds",
        "x=-50:50,v=-30:30",
        "--round-controls",
        "--warm-start",
        p(&warm),
    ]);
    let o = mpcfolio(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let records = trials(&run);
    assert_eq!(records.len(), 3);
    // The warm-start member ran first, completed with defaults.
    let first = &records[0]["config"];
    assert_eq!(first["x_Q"], 5.0);
    assert_eq!(first["GaussReg:reg_weight"], 0.01);
    assert_eq!(first["state_bounds"], "delete");
    assert!(first["model"].is_string(), "{first}");
    let controller = json(&run.join("controller.json"));
    assert_eq!(controller["round"], true);
    assert_eq!(controller["state_bounds"].as_array().unwrap().len(), 2);
    let eval: Value =
        serde_json::from_str(&ok(&["control", "eval", "--controller", p(&run), "--json"])).unwrap();
    assert!(eval["episodes"][0]["score"].is_number(), "{eval}");

    // A member naming a hyperparameter outside the space fails before any work.
    std::fs::write(&warm, r#"[{"nope_Q": 1.0}]"#).unwrap();
    let run2 = tmp.path().join("run2");
    let mut a = args(&d, &run2, "3");
    a.extend(["--warm-start", p(&warm)]);
    user_error(&a, &["warm-start member 0", "nope_Q"]);
    assert!(!run2.join("trials.jsonl").exists());
    // A malformed range is named.
    let mut a = args(&d, &run2, "3");
    a.extend(["--state-bounds", "x=5:-5"]);
    let o = mpcfolio(&a);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("x=5:-5"));
    let mut a = args(&d, &run2, "3");
    a.extend(["--state-bounds", "x=-inf:5"]);
    let o = mpcfolio(&a);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("must be finite"));
}
