//! End-to-end tests of `mpcfolio codesign`: a small nested run and its outputs, resume after
//! a kill -9 (mid-design and mid-finalists), a mass constraint that excludes designs before
//! any controller is tuned, and bad design files.

mod common;

use common::{mpcfolio, ok, p, user_error};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn lines(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn design_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

const CARTPOLE: &str = r#"
robot = "cartpole-urdf"
[[param]]
name = "pole_length"
kind = "length"
targets = ["pole"]
lower = 0.5
upper = 2.0
scale = "log"
[[param]]
name = "cart_mass"
kind = "mass"
targets = ["cart"]
lower = 0.5
upper = 2.0
[objectives]
secondary = ["mass", "energy"]
"#;

fn args<'a>(design: &'a Path, out: &'a Path, designs: &'a str, inner: &'a str) -> Vec<&'a str> {
    vec![
        "codesign",
        "--design",
        p(design),
        "--out",
        p(out),
        "--designs",
        designs,
        "--inner-iters",
        inner,
        "--finalists",
        "1",
        "--final-factor",
        "2",
        "--plan-substeps",
        "2",
        "--jobs",
        "2",
    ]
}

/// Starts a run whose workers hang on control trials from `hang_from` on, waits until
/// `ready` holds, kills the driver with -9.
fn kill_when(a: &[&str], hang_from: usize, ready: impl Fn() -> bool) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(a)
        .env("MPCFOLIO_TEST_FAULT", format!("hang:control:{hang_from}.."))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(300);
    while !ready() && Instant::now() < deadline {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ready(), "the run did not get there in time");
    Command::new("kill")
        .args(["-9", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(!child.wait().unwrap().success());
}

#[test]
fn a_nested_run_writes_its_outputs_and_resumes_after_kills() {
    let tmp = tempfile::tempdir().unwrap();
    let design = design_file(tmp.path(), "design.toml", CARTPOLE);
    let run = tmp.path().join("run");
    let mut resume = args(&design, &run, "3", "3");
    resume.push("--resume");

    // Killed in the first design's inner tuning (its trial 2 hangs)...
    let inner = run.join("designs/000/inner/trials.jsonl");
    kill_when(&args(&design, &run, "3", "3"), 2, || {
        lines(&inner).len() >= 2
    });
    assert!(lines(&run.join("designs.jsonl")).is_empty());
    // ...resumed until the finalists' re-tuning (trials 3.. hang), killed again...
    let designs = run.join("designs.jsonl");
    kill_when(&resume, 3, || lines(&designs).len() >= 3);
    let before = lines(&designs);
    assert_eq!(before.len(), 3);
    assert_eq!(
        lines(&inner).len(),
        3,
        "the interrupted design finished its trials"
    );
    // ...and resumed to the end.
    let out = ok(&resume);
    assert!(out.contains("3 designs (3 scored, 3 resumed)"), "{out}");
    let html = std::fs::read_to_string(run.join("report.html")).unwrap();
    for needle in ["Co-design report", "Pareto front", "re-tuned score", "<svg"] {
        assert!(html.contains(needle), "{needle} missing from report.html");
    }
    let after = lines(&designs);
    assert_eq!(after, before, "finished designs are kept, none repeated");
    let ids: Vec<u64> = after.iter().map(|d| d["id"].as_u64().unwrap()).collect();
    assert_eq!(ids, vec![0, 1, 2]);
    // The default design comes first.
    assert_eq!(after[0]["config"]["pole_length"], 1.0);
    assert_eq!(after[0]["config"]["cart_mass"], 1.0);
    for d in &after {
        assert_eq!(d["status"], "success", "{d}");
        assert!(d["score"].as_f64().unwrap() <= 10.0 + 1e-9);
        assert_eq!(d["inner_curve"].as_array().unwrap().len(), 3);
        assert!(d["episode_steps"].as_u64().unwrap() > 0);
        assert!(d["total_mass"].as_f64().unwrap() > 0.0);
        let dir = run.join(d["dir"].as_str().unwrap());
        assert!(dir.join("robot.urdf").exists());
        assert!(dir.join("inner/controller.json").exists());
    }
    // Designs after the first start from the nearest designs' incumbents, unless those
    // achieved nothing (the task's worst score: 200 steps of 0.05 s outside the goal set).
    let expected = if after[0]["score"].as_f64().unwrap() < 10.0 {
        serde_json::json!([0])
    } else {
        serde_json::json!([])
    };
    assert_eq!(after[1]["warm_started_from"], expected, "{}", after[0]);
    for f in [
        "best.urdf",
        "best.json",
        "pareto.json",
        "pareto.csv",
        "report.md",
        "report.html",
        "finalists.jsonl",
    ] {
        assert!(run.join(f).exists(), "{f}");
    }
    // The best design and the default one are re-tuned at 2 × 3 trials.
    let finalists = lines(&run.join("finalists.jsonl"));
    assert!(finalists.iter().any(|f| f["id"] == 0), "{finalists:?}");
    for f in &finalists {
        let id = f["id"].as_u64().unwrap();
        let t = lines(&run.join(format!("designs/{id:03}/final/trials.jsonl")));
        assert_eq!(t.len(), 6);
    }
    // The best design's URDF is one `data generate --urdf` reads and simulates.
    let best: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("best.json")).unwrap()).unwrap();
    let best_id = best["design"].as_u64().unwrap();
    let best_urdf = std::fs::read_to_string(run.join("best.urdf")).unwrap();
    let source =
        std::fs::read_to_string(run.join(format!("designs/{best_id:03}/robot.urdf"))).unwrap();
    assert_eq!(best_urdf, source);
    let data = tmp.path().join("best.npz");
    ok(&[
        "data",
        "generate",
        "--urdf",
        p(&run.join("best.urdf")),
        "--controls",
        "slider",
        "--trajs",
        "2",
        "--steps",
        "10",
        "-o",
        p(&data),
    ]);
    // The front: CSV rows are the JSON's designs, each non-dominated.
    let front: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(run.join("pareto.json")).unwrap()).unwrap();
    let csv = std::fs::read_to_string(run.join("pareto.csv")).unwrap();
    assert!(
        csv.starts_with("design,score,mass,energy,pole_length,cart_mass\n"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), front.len() + 1);
    let point = |d: &Value| -> Vec<f64> {
        ["score", "total_mass", "energy"]
            .iter()
            .map(|k| d[*k].as_f64().unwrap())
            .collect()
    };
    for f in &front {
        let mine = after.iter().find(|d| d["id"] == f["design"]).unwrap();
        let m = point(mine);
        for other in &after {
            let o = point(other);
            let dominates =
                o.iter().zip(&m).all(|(a, b)| a <= b) && o.iter().zip(&m).any(|(a, b)| a < b);
            assert!(!dominates, "{other} dominates {mine}");
        }
    }
    // Resuming with another design space is refused.
    let other = design_file(
        tmp.path(),
        "other.toml",
        &CARTPOLE.replace("upper = 2.0\nscale", "upper = 3.0\nscale"),
    );
    let mut changed = args(&other, &run, "3", "3");
    changed.push("--resume");
    user_error(&changed, &["spec", "resume with the same arguments"]);
}

#[test]
fn a_mass_constraint_excludes_heavy_designs_before_any_tuning() {
    let tmp = tempfile::tempdir().unwrap();
    // The default weighs 1.1 kg: a slightly heavier cart or a longer pole breaks the limit.
    let text = format!("{CARTPOLE}\n[constraints]\nmax_mass = 1.12\n");
    let design = design_file(tmp.path(), "design.toml", &text);
    let run = tmp.path().join("run");
    // Inner runs from Sobol points alone: the outer proposals this test's seed gives (heavy
    // ones among them) then do not depend on the control portfolio's contents.
    let mut a = args(&design, &run, "6", "1");
    a.extend(["--inner-portfolio", "none"]);
    ok(&a);
    let designs = lines(&run.join("designs.jsonl"));
    assert_eq!(designs.len(), 6);
    let mut infeasible = 0;
    for d in &designs {
        let mass = d["total_mass"].as_f64().unwrap();
        let dir = run.join(d["dir"].as_str().unwrap());
        if mass > 1.12 {
            infeasible += 1;
            assert_eq!(d["status"], "infeasible", "{d}");
            assert!(
                d["reason"]
                    .as_str()
                    .unwrap()
                    .contains("constraints.max_mass"),
                "{d}"
            );
            assert!(d.get("score").is_none(), "{d}");
            assert!(
                !dir.join("inner").exists(),
                "no controller was tuned for {d}"
            );
        } else {
            assert_eq!(d["status"], "success", "{d}");
        }
    }
    assert!(
        infeasible >= 1,
        "the seeded designs include heavy ones: {designs:?}"
    );
    assert!(infeasible < designs.len(), "and feasible ones");
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        report.contains("infeasible: constraints.max_mass"),
        "{report}"
    );
}

#[test]
fn bad_design_files_are_refused_naming_the_file_field_and_value() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "unknown part",
            CARTPOLE.replace("targets = [\"pole\"]", "targets = [\"wing\"]"),
            vec!["param (pole_length).targets \"wing\"", "no such part or link", "pole"],
        ),
        (
            "unknown kind",
            CARTPOLE.replace("kind = \"length\"", "kind = \"colour\""),
            vec!["design", "colour"],
        ),
        (
            "empty bounds",
            CARTPOLE.replace("lower = 0.5\nupper = 2.0\nscale", "lower = 2.0\nupper = 2.0\nscale"),
            vec!["param[0] (pole_length).lower", "[2, 2] are empty"],
        ),
        (
            "a scale reaching 0",
            CARTPOLE.replace("lower = 0.5\nupper = 2.0\n[objectives]", "lower = 0.0\nupper = 2.0\n[objectives]"),
            vec!["param[1] (cart_mass).lower", "must stay > 0"],
        ),
        (
            "a joint kind on a link",
            format!("{CARTPOLE}\n[[param]]\nname = \"effort\"\nkind = \"effort\"\ntargets = [\"slider\", \"pole\"]\nlower = 0.5\nupper = 2.0\n"),
            vec!["param (effort).targets \"pole\"", "no such joint", "slider"],
        ),
        (
            "a constraint the default breaks",
            format!("{CARTPOLE}\n[constraints]\nmax_mass = 1.0\n"),
            vec!["constraints.max_mass", "the default design already breaks it", "1.1"],
        ),
        (
            "a target changed twice by one kind",
            format!("{CARTPOLE}\n[[param]]\nname = \"again\"\nkind = \"mass\"\ntargets = [\"cart\"]\nlower = 0.5\nupper = 2.0\n"),
            vec!["param (again).targets", "\"cart\" is also a target of cart_mass"],
        ),
    ];
    for (what, text, needles) in cases {
        let design = design_file(tmp.path(), "bad.toml", &text);
        let o = mpcfolio(&args(&design, &run, "2", "1"));
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{what}: {stderr}");
        assert!(
            stderr.contains("bad.toml"),
            "{what}: the file is named: {stderr}"
        );
        for n in needles {
            assert!(stderr.contains(n), "{what}: `{n}` missing from: {stderr}");
        }
        assert!(!run.join("designs.jsonl").exists(), "{what}: nothing ran");
    }
    let design = design_file(tmp.path(), "good.toml", CARTPOLE);
    let joint = [
        "codesign",
        "--design",
        p(&design),
        "--out",
        p(&run),
        "--mode",
        "joint",
        "--inner",
        "data-driven",
    ];
    user_error(&joint, &["--mode", "not available yet"]);
    // A learned model is planned with at its own step: a planner substep is refused.
    let mut data_driven = args(&design, &run, "2", "1");
    data_driven.extend(["--inner", "data-driven"]);
    user_error(&data_driven, &["--plan-substeps", "true-dynamics only"]);
    assert!(!run.join("designs.jsonl").exists(), "nothing ran");
}

/// A small data-driven run: each design gets its own random-input data (the same inputs for
/// every design, so that only the body differs), a surrogate-tuned controller, and the
/// true-dynamics score of the controller its surrogates crowned; a second call resumes with
/// nothing repeated.
#[test]
fn a_data_driven_run_learns_each_designs_model_from_its_own_data() {
    let tmp = tempfile::tempdir().unwrap();
    let design = design_file(tmp.path(), "design.toml", CARTPOLE);
    let run = tmp.path().join("run");
    let a = vec![
        "codesign",
        "--design",
        p(&design),
        "--out",
        p(&run),
        "--inner",
        "data-driven",
        "--designs",
        "2",
        "--inner-iters",
        "2",
        "--finalists",
        "1",
        "--final-factor",
        "1",
        "--data-trajs",
        "12",
        "--data-steps",
        "60",
        "--models",
        "arx",
        "--surrogate-models",
        "arx",
        "--surrogate-iters",
        "2",
        "--bootstraps",
        "1",
        "--jobs",
        "2",
    ];
    let out = ok(&a);
    assert!(out.contains("2 designs (2 scored, 0 resumed)"), "{out}");
    let designs = lines(&run.join("designs.jsonl"));
    assert_eq!(designs.len(), 2);
    let mut data = Vec::new();
    for d in &designs {
        assert_eq!(d["status"], "success", "{d}");
        let dir = run.join(d["dir"].as_str().unwrap());
        // The design's score is the true-dynamics score of the incumbent the surrogates chose.
        let incumbent: Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("inner/incumbent.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(d["score"], incumbent["true_score"], "{d}");
        let trials = lines(&dir.join("inner/trials.jsonl"));
        assert_eq!(trials.len(), 2);
        for t in &trials {
            assert_eq!(
                t["surrogate_scores"].as_array().map(Vec::len),
                Some(2),
                "{t}"
            );
            assert!(t["model"].as_str().unwrap().contains("ARX"), "{t}");
        }
        assert_eq!(d["inner_curve"].as_array().unwrap().len(), 2);
        assert_eq!(d["inner_curve"][1], d["score"], "{d}");
        let npz = dir.join("data.npz");
        assert!(npz.exists());
        data.push(npz);
    }
    // NumPy reads both designs' data: 12 trajectories of 60 steps each, identical inputs,
    // states that differ (the bodies do).
    let check = r#"
import sys, numpy as np
a, b = (np.load(f) for f in sys.argv[1:3])
for d in (a, b):
    assert d["states"].shape == (720, 4), d["states"].shape
    assert list(np.diff(d["offsets"])) == [60] * 12, d["offsets"]
assert np.array_equal(a["controls"], b["controls"])
assert not np.array_equal(a["states"], b["states"])
print("ok")
"#;
    let py = Command::new("python3")
        .args(["-c", check, p(&data[0]), p(&data[1])])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&py.stdout).contains("ok"),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    // The finalists re-tune on the same data at 1 × 2 trials.
    for f in lines(&run.join("finalists.jsonl")) {
        let id = f["id"].as_u64().unwrap();
        assert!(f["final_score"].as_f64().is_some(), "{f}");
        assert_eq!(
            lines(&run.join(format!("designs/{id:03}/final/trials.jsonl"))).len(),
            2
        );
    }
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(report.contains("data-driven: 12 × 60 steps"), "{report}");
    let mut resume = a.clone();
    resume.push("--resume");
    let again = ok(&resume);
    assert!(again.contains("2 designs (2 scored, 2 resumed)"), "{again}");
    assert_eq!(
        lines(&run.join("designs.jsonl")),
        designs,
        "nothing repeated"
    );
}

/// A user's URDF takes the robot's place: designs start from its body (here a cart twice
/// as heavy), the robot's task and controls kept; the run keeps a copy, a resume with a
/// changed file is refused, and a file without the robot's joints is refused naming it.
#[test]
fn a_users_urdf_is_the_body_designs_start_from() {
    let tmp = tempfile::tempdir().unwrap();
    let stock = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("plugins/benchmarks/robots/cartpole.urdf"),
    )
    .unwrap();
    let heavy = stock.replacen("<mass value=\"1.0\"/>", "<mass value=\"2.0\"/>", 1);
    assert_ne!(heavy, stock);
    let user = design_file(tmp.path(), "my-cartpole.urdf", &heavy);
    let design = design_file(tmp.path(), "design.toml", CARTPOLE);
    let run = tmp.path().join("run");
    let mut a = args(&design, &run, "2", "1");
    a.extend(["--urdf", p(&user), "--inner-portfolio", "none"]);
    ok(&a);
    let designs = lines(&run.join("designs.jsonl"));
    assert_eq!(designs.len(), 2);
    // The default design is the user's body: 2 kg cart + 0.1 kg pole.
    assert_eq!(designs[0]["config"]["cart_mass"], 1.0);
    assert!(
        (designs[0]["total_mass"].as_f64().unwrap() - 2.1).abs() < 1e-12,
        "{}",
        designs[0]
    );
    // Independently: Python's XML parser reads the design's cart mass as the user's × factor.
    let check = r#"
import sys, json, xml.etree.ElementTree as ET
run = sys.argv[1]
for line in open(run + "/designs.jsonl"):
    d = json.loads(line)
    root = ET.parse(run + "/" + d["dir"] + "/robot.urdf").getroot()
    cart = [l for l in root.iter("link") if l.get("name") == "cart"][0]
    mass = float(cart.find("inertial/mass").get("value"))
    assert abs(mass - 2.0 * d["config"]["cart_mass"]) < 1e-9, (mass, d["config"])
print("ok")
"#;
    let py = Command::new("python3")
        .args(["-c", check, p(&run)])
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&py.stdout).contains("ok"),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(run.join("base.urdf")).unwrap(),
        heavy
    );
    // A resume with the file changed is refused, naming what changed.
    std::fs::write(&user, &stock).unwrap();
    let mut resume = a.clone();
    resume.push("--resume");
    user_error(&resume, &["base", "resume with the same arguments"]);
    // A file without the robot's slider is refused, naming the file and the joint.
    let no_slider = design_file(
        tmp.path(),
        "no-slider.urdf",
        &stock.replace("name=\"slider\"", "name=\"rail\""),
    );
    let run2 = tmp.path().join("run2");
    let mut bad = args(&design, &run2, "2", "1");
    bad.extend(["--urdf", p(&no_slider)]);
    user_error(&bad, &["no-slider.urdf", "joint \"slider\"", "rail"]);
    assert!(!run2.join("designs.jsonl").exists());
}

/// The joint mode: one BO over design and controller, designs × inner iterations trials of
/// one episode each; an infeasible design's trial runs no controller; a kill -9 mid-run
/// resumes with the finished trials kept; a finalist's re-tuning starts from its own trial's
/// controller.
#[test]
fn a_joint_run_searches_design_and_controller_together_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let text = format!("{CARTPOLE}\n[constraints]\nmax_mass = 1.12\n");
    let design = design_file(tmp.path(), "design.toml", &text);
    let run = tmp.path().join("run");
    let mut a = args(&design, &run, "4", "2");
    a.extend(["--mode", "joint", "--inner-portfolio", "none"]);
    let designs = run.join("designs.jsonl");
    kill_when(&a, 4, || lines(&designs).len() >= 4);
    let before = lines(&designs);
    let mut resume = a.clone();
    resume.push("--resume");
    let out = ok(&resume);
    assert!(out.contains("8 trials ("), "{out}");
    let mut after = lines(&designs);
    assert_eq!(after.len(), 8, "4 designs × 2 inner trials");
    assert_eq!(
        after[..before.len()],
        before[..],
        "finished trials are kept"
    );
    // Two workers finish trials out of order; by id, the default design with the default
    // controller comes first.
    after.sort_by_key(|d| d["id"].as_u64().unwrap());
    assert_eq!(after[0]["config"]["pole_length"], 1.0);
    assert_eq!(after[0]["controller"]["optimizer"], "iLQR");
    let mut infeasible = 0;
    for d in &after {
        assert!(d["controller"]["optimizer"].is_string(), "{d}");
        let names: Vec<&String> = d["config"].as_object().unwrap().keys().collect();
        assert_eq!(
            names,
            ["cart_mass", "pole_length"],
            "the design's own parameters: {d}"
        );
        if d["total_mass"].as_f64().unwrap() > 1.12 {
            infeasible += 1;
            assert_eq!(d["status"], "infeasible", "{d}");
            assert!(d["reason"]
                .as_str()
                .unwrap()
                .contains("constraints.max_mass"));
            assert_eq!(d["episode_steps"], 0, "no controller ran: {d}");
        } else {
            assert_eq!(d["status"], "success", "{d}");
            assert_eq!(d["episode_steps"], 200, "{d}");
            assert!(d["score"].as_f64().unwrap() <= 10.0 + 1e-9);
        }
    }
    assert!(
        infeasible >= 1,
        "the seeded trials include heavy designs: {after:?}"
    );
    assert!(infeasible < after.len());
    // Each finalist's re-tuning (1 finalist and the default body, 2 × 2 trials) evaluates its
    // trial's controller first.
    let finalists = lines(&run.join("finalists.jsonl"));
    assert!(!finalists.is_empty());
    for f in &finalists {
        let id = f["id"].as_u64().unwrap();
        let d = after.iter().find(|d| d["id"] == id).unwrap();
        let t = lines(&run.join(format!("designs/{id:03}/final/trials.jsonl")));
        assert_eq!(t.len(), 4);
        let first = t.iter().find(|t| t["id"] == 0).unwrap();
        assert_eq!(first["config"], d["controller"], "{f}");
        assert!(f["final_score"].as_f64().unwrap() <= d["score"].as_f64().unwrap() + 1e-9);
    }
    let report = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(report.contains("joint: 8 trials"), "{report}");
}
