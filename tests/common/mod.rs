//! Helpers the end-to-end tests share: run the binary, expect success or a user error.
// Each test binary compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

pub fn mpcfolio(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// The binary with `MPCFOLIO_TEST_FAULT` set: its workers hang or abort on chosen jobs (see
/// `mpcfolio_core::tune::worker::TestFault`), so a test needs no timing.
pub fn mpcfolio_with_fault(fault: &str, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mpcfolio"))
        .args(args)
        .env("MPCFOLIO_TEST_FAULT", fault)
        .output()
        .expect("the binary runs")
}

pub fn ok(args: &[&str]) -> String {
    let o = mpcfolio(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

pub fn user_error(args: &[&str], needles: &[&str]) {
    let o = mpcfolio(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "`{n}` missing from: {stderr}");
    }
}

pub fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// `data generate` of `trajs` trajectories of 40 steps into `dir/name`.
pub fn generate(
    dir: &Path,
    name: &str,
    benchmark: &str,
    trajs: &str,
    seed: &str,
) -> std::path::PathBuf {
    let f = dir.join(name);
    ok(&[
        "data",
        "generate",
        "--benchmark",
        benchmark,
        "--trajs",
        trajs,
        "--steps",
        "40",
        "--seed",
        seed,
        "-o",
        p(&f),
    ]);
    f
}

/// The finished trials of a run directory (none before its log exists; a line still being
/// written by a live run is left out).
pub fn trials(run: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(run.join("trials.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// The small run of the tests: double integrator, ARX/SINDy models, iLQR and MPPI.
pub fn control_args<'a>(data: &'a Path, out: &'a Path, iters: &'a str) -> Vec<&'a str> {
    vec![
        "tune",
        "control",
        "--benchmark",
        "double-integrator",
        "--data",
        p(data),
        "--iters",
        iters,
        "--models",
        "arx,sindy",
        "--surrogate-models",
        "arx,sindy",
        "--surrogate-iters",
        "2",
        "--bootstraps",
        "2",
        "--optimizers",
        "ilqr,mppi",
        "--jobs",
        "1",
        "--timeout",
        "120",
        "--out",
        p(out),
    ]
}
