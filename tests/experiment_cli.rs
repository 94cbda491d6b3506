//! End-to-end tests of `experiment run` and `report`: a small grid with a control table, a
//! kill -9 with nothing finished re-run, failed cells shown with their reasons, the p-values
//! checked against a live SciPy, the reports opened in headless Chromium, and the bad inputs of
//! the issue.

mod common;

use common::{generate, mpcfolio, mpcfolio_with_fault, ok, p, user_error};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn spec(dir: &Path, extra: &str) -> PathBuf {
    let path = dir.join("spec.toml");
    let controller =
        std::fs::canonicalize("examples/controllers/cartpole-paper-ilqr.json").unwrap();
    std::fs::write(
        &path,
        format!(
            r#"name = "small"
data_dir = "."
datasets = ["cartpole", "pendulum"]
seeds = [0, 1, 2]
iterations = 6
{extra}
[[methods]]
name = "BO"
models = ["arx", "sindy"]

[[methods]]
name = "Portfolio-3"
portfolio_size = 3
models = ["arx", "sindy"]

[[control]]
dataset = "cartpole"
controller = "{}"
seeds = [0, 1]
"#,
            controller.display()
        ),
    )
    .unwrap();
    path
}

fn setup(dir: &Path) -> PathBuf {
    generate(dir, "cartpole.npz", "cartpole-swingup", "14", "3");
    generate(dir, "pendulum.npz", "pendulum-swingup", "14", "4");
    spec(dir, "")
}

/// `experiment run` of a spec into exp with two workers.
fn run_args<'a>(spec: &'a Path, exp: &'a Path) -> Vec<&'a str> {
    vec![
        "experiment",
        "run",
        "--spec",
        p(spec),
        "--out",
        p(exp),
        "--jobs",
        "2",
    ]
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn cell(exp: &Path, dataset: &str, method: &str, seed: u64) -> PathBuf {
    exp.join(format!("cells/{dataset}/{method}/seed-{seed}"))
}

#[test]
fn an_experiment_runs_resumes_after_a_kill_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let spec = setup(dir.path());
    let exp = dir.path().join("exp");
    // Killed once the first cell is done.
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(run_args(&spec, &exp))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = cell(&exp, "cartpole", "BO", 0).join("cell.json");
    while !first.exists() {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = std::fs::read(&first).unwrap();
    let kept_trials =
        std::fs::read(cell(&exp, "cartpole", "BO", 0).join("run/trials.jsonl")).unwrap();

    let out = ok(&run_args(&spec, &exp));
    assert!(
        !out.contains("cartpole / BO / seed 0: test RMSE"),
        "a finished cell ran again: {out}"
    );
    assert_eq!(std::fs::read(&first).unwrap(), kept);
    assert_eq!(
        std::fs::read(cell(&exp, "cartpole", "BO", 0).join("run/trials.jsonl")).unwrap(),
        kept_trials
    );
    // Every cell once, each with its 6 trials and no id twice.
    for d in ["cartpole", "pendulum"] {
        for m in ["BO", "Portfolio-3"] {
            for s in 0..3 {
                let c = json(&cell(&exp, d, m, s).join("cell.json"));
                assert_eq!(c["status"], "done", "{d} {m} {s}: {c}");
                assert!(c["test_rmse"].as_f64().unwrap() > 0.0);
                let text =
                    std::fs::read_to_string(cell(&exp, d, m, s).join("run/trials.jsonl")).unwrap();
                let mut ids: Vec<u64> = text
                    .lines()
                    .map(|l| {
                        serde_json::from_str::<Value>(l).unwrap()["id"]
                            .as_u64()
                            .unwrap()
                    })
                    .collect();
                ids.sort_unstable();
                assert_eq!(ids, (0..6).collect::<Vec<_>>(), "{d} {m} {s}");
            }
        }
    }
    // The warm-started cells evaluate the portfolio's members first.
    let run = json(&cell(&exp, "pendulum", "Portfolio-3", 0).join("run/run.json"));
    assert!(
        run["spec"]["portfolio"]
            .as_str()
            .unwrap()
            .contains("default"),
        "{run}"
    );
    let results = json(&exp.join("results.json"));
    assert_eq!(results["cells_done"], 12);
    let rows = results["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    let control = results["control"].as_array().unwrap();
    assert_eq!(control.len(), 2);
    for c in control {
        assert_eq!(c["seeds"].as_array().unwrap().len(), 2, "{c}");
        let s = c["mean"].as_f64().unwrap();
        assert!((0.0..=20.0).contains(&s), "{c}");
    }
    scipy_agrees(rows);
    let table = std::fs::read_to_string(exp.join("table.md")).unwrap();
    assert!(table.contains("| pendulum | Portfolio-3 | 3 |"), "{table}");

    // The report: written at the end, and opened in a real browser.
    assert!(exp.join("report.html").exists());
    let dom = browser(&exp.join("report.html"), dir.path());
    assert!(dom.matches("<svg").count() >= 2, "two curve figures");
    assert!(dom.contains("<polyline"), "the curves are drawn");
    assert!(dom.contains("Portfolio-3") && dom.contains("Control"));
    // A tuning run's report: the incumbent's predictions on the test set.
    let run_dir = cell(&exp, "cartpole", "BO", 1).join("run");
    let html = dir.path().join("run.html");
    ok(&[
        "report",
        p(&run_dir),
        "--data",
        p(&exp.join("data/cartpole/test.npz")),
        "-o",
        p(&html),
    ]);
    let dom = browser(&html, dir.path());
    assert!(
        dom.matches("<svg").count() >= 2 + 4,
        "curves and four states"
    );
    assert!(
        dom.contains("x_dot") || dom.contains("theta"),
        "state names"
    );
    assert!(std::fs::metadata(&html).unwrap().len() < 2_000_000);
}

/// Welch's p-values of the table against SciPy's `ttest_ind(equal_var=False)` on the same
/// test RMSEs.
fn scipy_agrees(rows: &[Value]) {
    let mut checked = 0;
    for r in rows.iter().filter(|r| r["p_value"].is_number()) {
        let base = rows
            .iter()
            .find(|b| b["dataset"] == r["dataset"] && b["method"] == "BO")
            .unwrap();
        let script = format!(
            "from scipy.stats import ttest_ind\nprint(repr(float(ttest_ind({}, {}, equal_var=False).pvalue)))",
            base["values"], r["values"]
        );
        let out = Command::new("python3")
            .args(["-c", &script])
            .output()
            .expect("python3 runs (make test's setup installs scipy)");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let p: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
        let ours = r["p_value"].as_f64().unwrap();
        assert!((p - ours).abs() < 1e-9, "{r}: ours {ours}, SciPy {p}");
        checked += 1;
    }
    assert!(checked >= 1, "no p-value to check: {rows:?}");
}

/// The page's DOM after load in headless Chromium, with a screenshot beside it; the page must
/// log nothing to the console.
fn browser(html: &Path, dir: &Path) -> String {
    let url = format!("file://{}", std::fs::canonicalize(html).unwrap().display());
    let shot = dir.join("shot.png");
    let run = |extra: &[&str]| {
        Command::new("chromium")
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                "--enable-logging=stderr",
                "--v=0",
                "--window-size=1400,2000",
            ])
            .args(extra)
            .arg(&url)
            .output()
            .expect("chromium runs (make test's setup installs it)")
    };
    let out = run(&[&format!("--screenshot={}", shot.display())]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        std::fs::metadata(&shot).unwrap().len() > 20_000,
        "a page, not a blank"
    );
    let out = run(&["--dump-dom"]);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        !log.lines().any(|l| l.contains(":CONSOLE")),
        "console messages: {log}"
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn failed_cells_are_shown_with_their_reasons() {
    let dir = tempfile::tempdir().unwrap();
    generate(dir.path(), "cartpole.npz", "cartpole-swingup", "14", "3");
    generate(dir.path(), "pendulum.npz", "pendulum-swingup", "14", "4");
    let spec = spec(dir.path(), "");
    let exp = dir.path().join("exp");
    // Every refit of an incumbent dies: the cells fail, the experiment goes on.
    let out = mpcfolio_with_fault("abort:fit:0..", &run_args(&spec, &exp));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let c = json(&cell(&exp, "pendulum", "BO", 1).join("cell.json"));
    assert_eq!(c["status"], "failed");
    assert!(c["reason"].as_str().unwrap().contains("retraining"), "{c}");
    assert_eq!(c["trials"], 6, "its finished trials stay on disk: {c}");
    let results = json(&exp.join("results.json"));
    for r in results["rows"].as_array().unwrap() {
        assert_eq!(r["failed"].as_array().unwrap().len(), 3, "{r}");
        assert!(r["mean"].is_null(), "no mean over nothing: {r}");
    }
    let table = std::fs::read_to_string(exp.join("table.md")).unwrap();
    assert!(
        table.contains("seed 0: ") && table.contains("retraining"),
        "{table}"
    );
    let html = std::fs::read_to_string(exp.join("report.html")).unwrap();
    assert!(html.contains("3 failed"), "the report shows them");
}

/// A control-tuning method beside a model method: each cell tunes a controller on the training
/// set, its task score is the one `control eval` gives the incumbent controller, the table
/// compares the control methods with Welch's test (checked against SciPy), and the report
/// shows them.
#[test]
fn control_methods_tune_controllers_in_an_experiment() {
    let dir = tempfile::tempdir().unwrap();
    generate(dir.path(), "di.npz", "double-integrator", "14", "5");
    let spec = dir.path().join("spec.toml");
    let control = |name: &str, extra: &str| {
        format!(
            "[[methods]]\nname = \"{name}\"\nkind = \"control\"\n\
             benchmark = \"double-integrator\"\nmodels = [\"arx\"]\n\
             surrogate_models = [\"arx\"]\nsurrogate_iterations = 3\n\
             optimizers = [\"ilqr\"]\n{extra}"
        )
    };
    std::fs::write(
        &spec,
        format!(
            "name = \"ctl\"\ndata_dir = \".\"\ndatasets = [\"di\"]\nseeds = [0, 1, 2]\n\
             iterations = 4\n[[methods]]\nname = \"BO\"\nmodels = [\"arx\"]\n{}{}",
            control("Ctl", ""),
            control("Ctl-P2", "portfolio_size = 2\n")
        ),
    )
    .unwrap();
    let exp = dir.path().join("exp");
    ok(&run_args(&spec, &exp));
    for method in ["Ctl", "Ctl-P2"] {
        for seed in 0..3 {
            let c = json(&cell(&exp, "di", method, seed).join("cell.json"));
            assert_eq!(c["status"], "done", "{c}");
            assert_eq!(c["trials"], 4, "{c}");
            assert!(c["test_rmse"].is_null(), "{c}");
            let run = cell(&exp, "di", method, seed).join("run");
            let eval: Value =
                serde_json::from_str(&ok(&["control", "eval", "--controller", p(&run), "--json"]))
                    .unwrap();
            assert_eq!(
                eval["episodes"][0]["score"], c["task_score"],
                "{method} {seed}"
            );
            assert_eq!(c["curve"].as_array().unwrap().len(), 4);
            assert_eq!(
                c["curve"][3], c["task_score"],
                "the curve ends at the incumbent"
            );
        }
    }
    let results = json(&exp.join("results.json"));
    let rows = results["rows"].as_array().unwrap();
    assert_eq!(results["control_baseline"], "Ctl");
    let ctl: Vec<&Value> = rows
        .iter()
        .filter(|r| r["metric"] == "task_score")
        .collect();
    assert_eq!(ctl.len(), 2);
    assert!(ctl
        .iter()
        .all(|r| r["values"].as_array().unwrap().len() == 3));
    assert!(rows
        .iter()
        .any(|r| r["method"] == "BO" && r["metric"] == "test_rmse"));
    // The model method is not compared with the control baseline, nor the other way round.
    assert!(rows.iter().find(|r| r["method"] == "BO").unwrap()["p_value"].is_null());
    let p2 = ctl.iter().find(|r| r["method"] == "Ctl-P2").unwrap();
    let base = ctl.iter().find(|r| r["method"] == "Ctl").unwrap();
    if p2["p_value"].is_number() {
        let script = format!(
            "from scipy.stats import ttest_ind\nprint(repr(float(ttest_ind({}, {}, equal_var=False).pvalue)))",
            base["values"], p2["values"]
        );
        let out = Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        let scipy: f64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
        assert!(
            (scipy - p2["p_value"].as_f64().unwrap()).abs() < 1e-9,
            "{p2}"
        );
    }
    let table = std::fs::read_to_string(exp.join("table.md")).unwrap();
    assert!(
        table.contains("task score") && table.contains("Ctl-P2"),
        "{table}"
    );
    let html = std::fs::read_to_string(exp.join("report.html")).unwrap();
    assert!(
        html.contains("Tuned controllers") && html.contains("Control tuning curves"),
        "the report shows them"
    );
    // A control method's benchmark must match its datasets.
    generate(dir.path(), "pendulum.npz", "pendulum-swingup", "8", "4");
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&spec)
            .unwrap()
            .replace("datasets = [\"di\"]", "datasets = [\"pendulum\"]"),
    )
    .unwrap();
    user_error(
        &[
            "experiment",
            "run",
            "--spec",
            p(&other),
            "--out",
            p(&dir.path().join("exp2")),
        ],
        &["pendulum.npz", "system", "double-integrator"],
    );
    std::fs::write(
        &other,
        std::fs::read_to_string(&spec).unwrap().replace(
            "benchmark = \"double-integrator\"\nmodels",
            "benchmark = \"nowhere\"\nmodels",
        ),
    )
    .unwrap();
    user_error(
        &[
            "experiment",
            "run",
            "--spec",
            p(&other),
            "--out",
            p(&dir.path().join("exp3")),
        ],
        &["methods[1].benchmark", "nowhere"],
    );
}

#[test]
fn bad_experiment_inputs_are_refused_before_any_cell() {
    let dir = tempfile::tempdir().unwrap();
    let spec_path = setup(dir.path());
    let exp = dir.path().join("exp");
    let text = std::fs::read_to_string(&spec_path).unwrap();
    let run = |body: &str, needles: &[&str]| {
        let f = dir.path().join("bad.toml");
        std::fs::write(&f, body).unwrap();
        user_error(
            &["experiment", "run", "--spec", p(&f), "--out", p(&exp)],
            needles,
        );
        assert!(
            !exp.join("cells").exists(),
            "no cell started for {needles:?}"
        );
    };
    run(
        &text.replace("\"pendulum\"]", "\"nowhere\"]"),
        &["bad.toml", "datasets[1]", "nowhere"],
    );
    run(
        &text.replace(
            "models = [\"arx\", \"sindy\"]\n\n[[methods]]",
            "models = [\"nope\"]\n\n[[methods]]",
        ),
        &["nope"],
    );
    run(
        &text.replace("portfolio_size = 3", "portfolio_size = 50"),
        &["methods[1].portfolio_size", "50", "members"],
    );
    run(
        &text.replace("seeds = [0, 1, 2]", "seeds = [0]"),
        &["bad.toml", "seeds", "t-test"],
    );
    run(
        &text.replace("dataset = \"cartpole\"", "dataset = \"other\""),
        &["control[0].dataset"],
    );
    run(
        &format!("{text}\nunknown_key = 1\n"),
        &["bad.toml", "unknown_key"],
    );
    // Another spec in a started directory.
    let small = text
        .replace("iterations = 6", "iterations = 2")
        .replace("seeds = [0, 1, 2]", "seeds = [0, 1]");
    let f = dir.path().join("small.toml");
    std::fs::write(&f, &small).unwrap();
    ok(&run_args(&f, &exp));
    let other = dir.path().join("other.toml");
    std::fs::write(&other, small.replace("iterations = 2", "iterations = 3")).unwrap();
    user_error(
        &["experiment", "run", "--spec", p(&other), "--out", p(&exp)],
        &["experiment.json", "spec.iterations", "2", "3"],
    );
    // `report` on something that is not a run says what it expected.
    user_error(
        &["report", p(dir.path())],
        &["not a run", "run.json", "experiment.json"],
    );
    let o = mpcfolio(&["experiment", "status", p(&exp)]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("8 of 8 cells"));
}
