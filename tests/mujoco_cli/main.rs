//! End-to-end tests of the MuJoCo commands: datasets of the Gym robots and their variants
//! (`data generate`), the variant catalogue and MJCF writer (`variants`), the benchmark list,
//! and one clear error line with exit code 2 for each kind of bad input, including missing
//! and modified Gym model files.
//!
//! Every run has a fresh temporary directory as its working directory, and no run may leave
//! MuJoCo's `MUJOCO_LOG.TXT` there.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

const STANDARD_GRAVITY: f64 = 9.81;

/// Where the binary looks for the Gym models when `MPCFOLIO_GYM_ASSETS` is not overridden
/// (the same rule as `gym_assets::assets_dir`); fails clearly when they are not there.
fn gym_assets() -> PathBuf {
    let dir = std::env::var_os("MPCFOLIO_GYM_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::env::var_os("XDG_CACHE_HOME")
                .map(PathBuf::from)
                .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
                .unwrap_or_else(|| PathBuf::from(".cache"))
                .join("mpcfolio")
                .join("gym-0.26.2")
        });
    for f in ["hopper.xml", "walker2d.xml", "pusher.xml"] {
        assert!(
            dir.join(f).is_file(),
            "the Gym model files are missing: {} has no {f}; run `scripts/fetch-gym-assets.sh` \
             (or `make assets`) or point MPCFOLIO_GYM_ASSETS at them",
            dir.display()
        );
    }
    dir
}

/// A temporary working directory for the runs of one test.
struct Sandbox {
    dir: TempDir,
}

impl Sandbox {
    fn new() -> Self {
        Sandbox {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    /// Runs the binary in the sandbox with extra environment variables.
    fn run_env(&self, env: &[(&str, &Path)], args: &[&str]) -> Output {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mpcfolio"));
        cmd.current_dir(self.path()).args(args);
        for (k, v) in env {
            cmd.env(k, v);
        }
        let out = cmd.output().expect("the binary runs");
        assert!(
            !self.path().join("MUJOCO_LOG.TXT").exists(),
            "{args:?} left MUJOCO_LOG.TXT in its working directory"
        );
        out
    }

    fn run(&self, args: &[&str]) -> Output {
        self.run_env(&[], args)
    }

    /// Runs the binary, expects success and returns stdout.
    fn ok(&self, args: &[&str]) -> String {
        let o = self.run(args);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8(o.stdout).unwrap()
    }

    /// `data generate` of `benchmark` (4 × 30, seed 100 unless `extra` says otherwise) into
    /// `out`, relative to the sandbox; a successful run prints nothing on stderr.
    fn generate(&self, benchmark: &str, out: &str, extra: &[&str]) -> PathBuf {
        let mut args = vec![
            "data",
            "generate",
            "--benchmark",
            benchmark,
            "--trajs",
            "4",
            "--steps",
            "30",
        ];
        if !extra.contains(&"--seed") {
            args.extend_from_slice(&["--seed", "100"]);
        }
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", out]);
        let o = self.run(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {stderr}");
        assert!(
            stderr.trim().is_empty(),
            "{args:?} wrote on stderr: {stderr}"
        );
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            stdout.contains(&format!(
                "wrote {out}: 4 trajectories × 30 steps of {benchmark}"
            )),
            "{stdout}"
        );
        let path = self.path().join(out);
        assert!(path.is_file());
        path
    }

    fn info(&self, file: &str) -> Value {
        serde_json::from_str(&self.ok(&["data", "info", "--json", file])).unwrap()
    }
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Asserts exit code 2 and a single error line on stderr mentioning every `needle`.
fn assert_user_error(args: &[&str], out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: one error line expected, got: {stderr}"
    );
    assert!(lines[0].starts_with("error: "), "{args:?}: {}", lines[0]);
    for n in needles {
        assert!(
            lines[0].contains(n),
            "{args:?}: `{n}` missing from: {}",
            lines[0]
        );
    }
}

/// Asserts exit code 2 from the argument parser (whose message may span several lines).
fn assert_usage_error(args: &[&str], out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{args:?}: `{n}` missing from: {stderr}");
    }
}

/// (states, controls, offsets) of an .npz dataset, read with npyz.
fn read_npz(path: &Path) -> (Vec<f64>, Vec<f64>, Vec<i64>) {
    let mut npz = npyz::npz::NpzArchive::open(path).unwrap();
    let mut f64s = |name: &str| -> Vec<f64> {
        npz.by_name(name)
            .unwrap()
            .unwrap_or_else(|| panic!("{name} missing"))
            .into_vec::<f64>()
            .unwrap()
    };
    let states = f64s("states");
    let controls = f64s("controls");
    let offsets = npz
        .by_name("offsets")
        .unwrap()
        .unwrap()
        .into_vec::<i64>()
        .unwrap();
    (states, controls, offsets)
}

/// Row 0 of each trajectory of a dataset with `n` states.
fn initial_states_of(states: &[f64], offsets: &[i64], n: usize) -> Vec<Vec<f64>> {
    offsets[..offsets.len() - 1]
        .iter()
        .map(|&o| states[o as usize * n..(o as usize + 1) * n].to_vec())
        .collect()
}

/// Row 0 of each trajectory of a Hopper dataset (12 states).
fn initial_states(states: &[f64], offsets: &[i64]) -> Vec<Vec<f64>> {
    initial_states_of(states, offsets, 12)
}

/// The lines of `changed` that differ from `original`, which must have as many lines.
fn changed_lines<'a>(original: &'a str, changed: &'a str) -> Vec<(&'a str, &'a str)> {
    let (a, b): (Vec<&str>, Vec<&str>) = (original.lines().collect(), changed.lines().collect());
    assert_eq!(a.len(), b.len(), "the rewrite changed the number of lines");
    a.into_iter().zip(b).filter(|(x, y)| x != y).collect()
}

mod datasets;
mod errors;
mod variants;
