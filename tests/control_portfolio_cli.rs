//! End-to-end tests of control portfolios: `meta control` builds one (checked against
//! `control eval` and NumPy), resumes, and `tune control --warm-start` maps its members onto
//! another robot (the mapping recomputed with NumPy), skipping or refusing a member that does
//! not map.

mod common;

use common::{control_args, generate, mpcfolio, ok, p, trials, user_error};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn python(script: &str, args: &[&str]) -> String {
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .expect("python3 runs (scripts/setup.sh installs it with numpy)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

fn build_args<'a>(meta: &'a Path, iters: &'a str) -> Vec<&'a str> {
    vec![
        "meta",
        "control",
        "--benchmarks",
        "pendulum-swingup,double-integrator",
        "--seeds",
        "0",
        "--iters",
        iters,
        "--size",
        "2",
        "--data-trajs",
        "6",
        "--data-steps",
        "60",
        "--jobs",
        "1",
        "--out",
        p(meta),
    ]
}

#[test]
fn a_control_portfolio_is_built_resumed_and_warm_starts_another_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let meta = tmp.path().join("meta");
    let out = ok(&build_args(&meta, "3"));
    assert!(out.contains("control portfolio: 2 candidates"), "{out}");
    let portfolio_path = meta.join("control-portfolio.json");
    let portfolio = json(&portfolio_path);
    assert_eq!(portfolio["format"], "mpcfolio-control-portfolio");
    let names: Vec<&str> = portfolio["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["pendulum-swingup#0", "double-integrator#0"]);
    for m in portfolio["members"].as_array().unwrap() {
        // Both robots are (position, velocity) with both states in the goal set.
        assert_eq!(
            m["roles"],
            serde_json::json!(["goal-position", "goal-velocity"])
        );
    }
    // Leave-one-out: without a family, only the other's candidate.
    assert_eq!(
        portfolio["held_out"]["pendulum-swingup"],
        serde_json::json!(["double-integrator#0"])
    );
    assert_eq!(
        portfolio["held_out"]["double-integrator"],
        serde_json::json!(["pendulum-swingup#0"])
    );

    // Each matrix row is a simulator-planned run; its incumbent, run by `control eval`, scores
    // the row's best task score.
    for b in ["pendulum-swingup", "double-integrator"] {
        let run = meta.join("matrix").join(b);
        let records = trials(&run);
        assert_eq!(records.len(), 2, "{b}");
        let eval: Value =
            serde_json::from_str(&ok(&["control", "eval", "--controller", p(&run), "--json"]))
                .unwrap();
        let incumbent = json(&run.join("incumbent.json"));
        assert_eq!(
            eval["episodes"][0]["score"].as_f64(),
            incumbent["true_score"].as_f64(),
            "{b}: {eval}"
        );
    }
    // The greedy's first member, recomputed with NumPy from matrix.csv: min–max normalise each
    // row, take the candidate with the least mean loss.
    let first = python(
        r#"
import sys, numpy as np
rows = [l.strip().split(",") for l in open(sys.argv[1])]
names = rows[0][1:]
m = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
lo, hi = m.min(axis=1, keepdims=True), m.max(axis=1, keepdims=True)
loss = (m - lo) / np.where(hi > lo, hi - lo, 1.0)
mean = loss.mean(axis=0)
print(names[int(np.argmin(mean))] if len(set(mean)) == len(mean) else "tie")
"#,
        &[p(&meta.join("matrix.csv"))],
    );
    if first != "tie" {
        assert_eq!(portfolio["order"][0], first.as_str());
    }

    // Resumed, nothing is redone; another plan in the same directory is refused.
    let before = std::fs::read_to_string(&portfolio_path).unwrap();
    ok(&build_args(&meta, "3"));
    assert_eq!(std::fs::read_to_string(&portfolio_path).unwrap(), before);
    user_error(
        &build_args(&meta, "4"),
        &["control-plan.json", "another plan"],
    );

    // Warm start on the double integrator: its own family's member is left out (leave one
    // out), the pendulum's is mapped through roles and ranges.
    let d = generate(tmp.path(), "d.npz", "double-integrator", "8", "1");
    let run = tmp.path().join("run");
    let mut a = control_args(&d, &run, "2");
    a.extend(["--warm-start", p(&portfolio_path)]);
    let o = mpcfolio(&a);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("warm start: pendulum-swingup#0") && stderr.contains("leave-one-out"),
        "{stderr}"
    );
    let first_trial = &trials(&run)[0]["config"];
    let member = &portfolio["members"][0];
    let mapped = python(
        r#"
import sys, json, numpy as np
d = np.load(sys.argv[1]); m = json.loads(sys.argv[2])
r = np.minimum(d["states"].max(axis=0) - d["states"].min(axis=0), 2 * np.pi)
ru = d["controls"].max(axis=0) - d["controls"].min(axis=0)
print(json.dumps([m["q"][0] / r[0]**2, m["q"][1] / r[1]**2, m["r"][0] / ru[0]**2,
                  round(m["horizon_s"] / 0.05)]))
"#,
        &[p(&d), &member.to_string()],
    );
    let want: Vec<f64> = serde_json::from_str(&mapped).unwrap();
    let clamp = |v: f64| v.clamp(1e-3, 1e4);
    for (k, name) in ["x_Q", "v_Q", "u_R"].iter().enumerate() {
        let got = first_trial[name].as_f64().unwrap();
        assert!(
            (got - clamp(want[k])).abs() <= 1e-9 * got.abs(),
            "{name}: {got} against NumPy's {}",
            want[k]
        );
    }
    assert_eq!(first_trial["optimizer"], member["optimizer"]);
    assert_eq!(
        first_trial["iLQR:horizon"].as_f64().unwrap(),
        want[3].max(20.0).clamp(5.0, 25.0),
        "the member's seconds in steps, never fewer than the space's default 20"
    );
    // The member gave no model: it plans with the tuned surrogate's configuration.
    let surrogate = json(&run.join("surrogates.json"));
    assert_eq!(first_trial["model"], surrogate["surrogates"][0]["class"]);

    // A member whose robot had no velocity state does not map onto one that has: skipped with
    // a warning, or refused with --strict, naming the file and the member.
    let mut bad = portfolio.clone();
    bad["members"][0]["roles"] = serde_json::json!(["goal-position", "goal-position"]);
    let bad_path = tmp.path().join("bad.json");
    std::fs::write(&bad_path, bad.to_string()).unwrap();
    let run2 = tmp.path().join("run2");
    let mut a = control_args(&d, &run2, "1");
    a.extend(["--warm-start", p(&bad_path), "--strict"]);
    user_error(
        &a,
        &[
            p(&bad_path),
            "member `pendulum-swingup#0`",
            "does not map",
            "velocity",
        ],
    );
    assert!(!run2.join("trials.jsonl").exists());
    let mut a = control_args(&d, &run2, "1");
    a.extend(["--warm-start", p(&bad_path)]);
    let o = mpcfolio(&a);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("member `pendulum-swingup#0` skipped"),
        "{stderr}"
    );

    // A portfolio of another format version, and a raw member naming another robot's states.
    let mut old_version = portfolio.clone();
    old_version["version"] = 1.into();
    std::fs::write(&bad_path, old_version.to_string()).unwrap();
    let mut a = control_args(&d, &run2, "1");
    a.extend(["--warm-start", p(&bad_path)]);
    user_error(&a, &[p(&bad_path), "version", "1, this build reads 2"]);
    std::fs::write(&bad_path, r#"[{"theta_Q": 1.0, "optimizer": "iLQR"}]"#).unwrap();
    user_error(&a, &[p(&bad_path), "warm-start member 0", "theta_Q"]);
}
