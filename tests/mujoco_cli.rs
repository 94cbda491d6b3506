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

#[test]
fn hopper_big_thigh_dataset_has_the_gym_dimensions() {
    gym_assets();
    let sb = Sandbox::new();
    sb.generate("HopperBigThigh", "x.npz", &[]);
    let v = sb.info("x.npz");
    let states = v["system"]["state_names"].as_array().unwrap();
    assert_eq!(states.len(), 12, "{v}");
    assert_eq!(states[0], "qpos.rootx");
    assert_eq!(states[6], "qvel.rootx");
    assert_eq!(v["system"]["control_names"].as_array().unwrap().len(), 3);
    assert_eq!(v["system"]["dt"], 0.008);
    assert_eq!(v["trajectories"], 4);
    assert_eq!(v["rows"], 120);
    assert_eq!(v["provenance"]["benchmark"], "HopperBigThigh");
    assert_eq!(v["provenance"]["seed"], 100);
    assert_eq!(v["provenance"]["generator"], "uniform");
    for (name, r) in v["control_ranges"].as_object().unwrap() {
        let (lo, hi) = (r[0].as_f64().unwrap(), r[1].as_f64().unwrap());
        assert!(-1.0 <= lo && lo < hi && hi <= 1.0, "{name}: {r}");
    }
    // Gym's reset: root x starts at exactly 0, the height near the model's 1.25.
    let (s, _, offsets) = read_npz(&sb.path().join("x.npz"));
    for x0 in initial_states(&s, &offsets) {
        assert_eq!(x0[0], 0.0);
        assert!((x0[1] - 1.25).abs() <= 0.005, "{x0:?}");
    }
    let text = sb.ok(&["data", "info", "x.npz"]);
    assert!(
        text.contains("12 states, 3 controls, dt 0.008")
            && text.contains("benchmark HopperBigThigh"),
        "{text}"
    );
}

#[test]
fn substeps_set_the_time_step() {
    gym_assets();
    let sb = Sandbox::new();
    sb.generate("HopperBigThigh", "four.npz", &[]);
    sb.generate("HopperBigThigh", "two.npz", &["--substeps", "2"]);
    let (four, two) = (sb.info("four.npz"), sb.info("two.npz"));
    assert_eq!(two["system"]["dt"], 0.004);
    assert_eq!(two["system"]["state_names"], four["system"]["state_names"]);
    assert_ne!(two["hash"], four["hash"]);
    // Naming the default explicitly changes nothing.
    sb.generate("HopperBigThigh", "four-again.npz", &["--substeps", "4"]);
    assert_eq!(sb.info("four-again.npz")["hash"], four["hash"]);
}

#[test]
fn the_data_do_not_depend_on_the_number_of_jobs() {
    gym_assets();
    let sb = Sandbox::new();
    let hash = |out: &str, extra: &[&str]| {
        sb.generate("HopperBigThigh", out, extra);
        sb.info(out)["hash"].as_str().unwrap().to_string()
    };
    let one = hash("j1.npz", &["--jobs", "1"]);
    assert_eq!(one.len(), 64);
    assert_eq!(hash("j2.npz", &["--jobs", "2"]), one);
    assert_eq!(hash("jall.npz", &[]), one);
    assert_ne!(hash("other-seed.npz", &["--seed", "101"]), one);
}

#[test]
fn variants_share_initial_states_and_controls() {
    gym_assets();
    let sb = Sandbox::new();
    let read = |benchmark: &str, seed: &str| {
        let out = format!("{benchmark}-{seed}.npz");
        read_npz(&sb.generate(benchmark, &out, &["--seed", seed]))
    };
    let (s, u, o) = read("Hopper", "100");
    assert_eq!(o, vec![0, 30, 60, 90, 120]);
    assert_eq!(s.len(), 120 * 12);
    assert_eq!(u.len(), 120 * 3);
    let x0 = initial_states(&s, &o);
    for variant in ["HopperBigThigh", "HopperGravityHalf", "HopperSmallFoot"] {
        let (vs, vu, vo) = read(variant, "100");
        assert_eq!(vo, o, "{variant}");
        assert_eq!(initial_states(&vs, &vo), x0, "{variant}: initial states");
        assert_eq!(vu, u, "{variant}: controls");
        // ... but the dynamics differ.
        assert_ne!(vs, s, "{variant}: the same states as Hopper throughout");
    }
    let (s2, u2, o2) = read("Hopper", "7");
    assert_ne!(
        initial_states(&s2, &o2),
        x0,
        "another seed, other initial states"
    );
    assert_ne!(u2, u);
}

#[test]
fn variants_list_names_the_catalogue() {
    let sb = Sandbox::new();
    let text = sb.ok(&["variants", "list"]);
    let all: Vec<&str> = text
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
        .collect();
    // The URDF robots' variants are listed too (tests/urdf_cli.rs checks them).
    let names: Vec<&str> = all
        .iter()
        .copied()
        .filter(|n| !n.contains("-urdf"))
        .collect();
    assert_eq!(all.len() - names.len(), 56, "{text}");
    assert_eq!(names.len(), 57, "{text}");
    for n in [
        "HopperBigThigh",
        "HalfCheetahGravityHalf",
        "PusherMovingGoal",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    for stock in ["Hopper", "HalfCheetah", "Pusher", "Ant"] {
        assert!(!names.contains(&stock), "stock {stock} listed as a variant");
    }
    assert_eq!(names.iter().filter(|n| n.contains("Gravity")).count(), 16);
    let morphology = names
        .iter()
        .filter(|n| n.contains("Big") || n.contains("Small"))
        .count();
    assert_eq!(morphology, 40);

    let json = sb.ok(&["variants", "list", "--json"]);
    let lines: Vec<Value> = json
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v["file"].as_str().is_some_and(|f| f.ends_with(".xml")))
        .collect();
    assert_eq!(lines.len(), 57);
    let big_thigh = lines
        .iter()
        .find(|v| v["name"] == "HopperBigThigh")
        .unwrap();
    assert_eq!(big_thigh["robot"], "Hopper");
    assert_eq!(big_thigh["file"], "hopper.xml");
    assert!(
        big_thigh["change"].as_str().unwrap().contains("thigh_geom"),
        "{big_thigh}"
    );
    let listed: Vec<&str> = lines.iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(
        listed, names,
        "--json lists the same variants in the same order"
    );
}

#[test]
fn variants_write_scales_only_the_part() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    let stdout = sb.ok(&[
        "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "1.25", "-o",
        "out.xml",
    ]);
    assert!(stdout.contains("wrote out.xml"), "{stdout}");
    let original = std::fs::read_to_string(assets.join("hopper.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("out.xml")).unwrap();
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 1, "{diff:#?}");
    let (before, after) = diff[0];
    assert!(before.contains("name=\"thigh_geom\""), "{before}");
    assert_eq!(
        after,
        before.replace("size=\"0.05\"", "size=\"0.0625\""),
        "only thigh_geom's size changes"
    );
    // Part and robot names are case-insensitive; the result is the same.
    sb.ok(&[
        "variants", "write", "--robot", "Hopper", "--part", "THIGH", "--scale", "1.25", "-o",
        "same.xml",
    ]);
    assert_eq!(
        std::fs::read_to_string(sb.path().join("same.xml")).unwrap(),
        written
    );
}

#[test]
fn variants_write_sets_gravity() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    sb.ok(&[
        "variants",
        "write",
        "--robot",
        "hopper",
        "--gravity",
        "1.5",
        "-o",
        "g.xml",
    ]);
    let original = std::fs::read_to_string(assets.join("hopper.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("g.xml")).unwrap();
    let attribute = format!(" gravity=\"0 0 {}\"", -1.5 * STANDARD_GRAVITY);
    assert!(attribute.contains("-14.715"), "{attribute}");
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 1, "{diff:#?}");
    let (before, after) = diff[0];
    assert!(after.trim_start().starts_with("<option"), "{after}");
    assert!(after.contains(&attribute), "{after}");
    assert_eq!(after.replacen(&attribute, "", 1), before);

    // Both edits at once, on a robot with two geoms per part.
    sb.ok(&[
        "variants",
        "write",
        "--robot",
        "walker2d",
        "--gravity",
        "0.5",
        "--part",
        "thigh",
        "--scale",
        "0.75",
        "-o",
        "w.xml",
    ]);
    let original = std::fs::read_to_string(assets.join("walker2d.xml")).unwrap();
    let written = std::fs::read_to_string(sb.path().join("w.xml")).unwrap();
    let diff = changed_lines(&original, &written);
    assert_eq!(diff.len(), 3, "{diff:#?}");
    let gravity = format!(" gravity=\"0 0 {}\"", -0.5 * STANDARD_GRAVITY);
    let size = format!("size=\"{}\"", 0.05 * 0.75);
    assert_eq!(diff[0].1.replacen(&gravity, "", 1), diff[0].0);
    for (before, after) in &diff[1..] {
        assert!(before.contains("thigh"), "{before}");
        assert_eq!(*after, before.replace("size=\"0.05\"", &size));
    }
}

#[test]
fn benchmarks_list_has_the_robots_and_their_variants() {
    gym_assets();
    let sb = Sandbox::new();
    let text = sb.ok(&["benchmarks", "list"]);
    let names: Vec<&str> = text.lines().filter(|l| !l.starts_with(' ')).collect();
    for n in [
        "Hopper",
        "HopperBigThigh",
        "PusherMovingGoal",
        "cartpole-swingup",
    ] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    assert!(!text.contains("unavailable"), "{text}");

    let json = sb.ok(&["benchmarks", "list", "--json"]);
    let lines: Vec<Value> = json
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let listed: Vec<&str> = lines.iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(listed, names, "--json lists the same benchmarks");
    // Every variant of the catalogue is a benchmark.
    let variants = sb.ok(&["variants", "list"]);
    for v in variants
        .lines()
        .map(|l| l.split_whitespace().next().unwrap())
    {
        assert!(listed.contains(&v), "variant {v} is not a benchmark");
    }
    let hopper = lines
        .iter()
        .find(|v| v["name"] == "HopperBigThigh")
        .unwrap();
    assert_eq!(hopper["states"].as_array().unwrap().len(), 12);
    assert_eq!(hopper["controls"].as_array().unwrap().len(), 3);
    assert_eq!(hopper["dt"], 0.008);
    assert_eq!(
        hopper["control_bounds"],
        serde_json::json!([[-1.0, 1.0], [-1.0, 1.0], [-1.0, 1.0]])
    );
    assert!(lines.iter().all(|v| v.get("unavailable").is_none()));
}

#[test]
fn paper_rejects_unknown_sizes() {
    let sb = Sandbox::new();
    let args = ["data", "paper", "--out", "paper-data", "--sizes", "bogus"];
    let o = sb.run(&args);
    assert_user_error(&args, &o, &["--sizes", "bogus", "reference", "paper"]);
    assert!(!sb.path().join("paper-data").exists(), "nothing is created");
}

#[test]
fn bad_names_and_numbers_are_one_clear_error() {
    gym_assets();
    let sb = Sandbox::new();
    let cases: &[(&[&str], &[&str])] = &[
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "HopperHugeThigh",
                "-o",
                "x.npz",
            ],
            &[
                "--benchmark",
                "HopperHugeThigh",
                "unknown benchmark",
                "HopperBigThigh",
            ],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "robotx",
                "--gravity",
                "1",
                "-o",
                "x.xml",
            ],
            &["--robot", "robotx", "unknown robot", "Hopper"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "tail", "--scale", "1.25",
                "-o", "x.xml",
            ],
            &["--part", "tail", "Hopper", "Thigh"],
        ),
        (
            &[
                "variants", "write", "--robot", "ant", "--part", "thigh", "--scale", "1.25", "-o",
                "x.xml",
            ],
            &["--part", "Ant has no morphology variants"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "0", "-o",
                "x.xml",
            ],
            &["--scale", "got 0"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--part",
                "thigh",
                "--scale=-1",
                "-o",
                "x.xml",
            ],
            &["--scale", "got -1"],
        ),
        (
            &[
                "variants", "write", "--robot", "hopper", "--part", "thigh", "--scale", "inf",
                "-o", "x.xml",
            ],
            &["--scale", "got inf"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity",
                "nan",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "NaN"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity",
                "inf",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "inf"],
        ),
        (
            &[
                "variants",
                "write",
                "--robot",
                "hopper",
                "--gravity=-inf",
                "-o",
                "x.xml",
            ],
            &["--gravity", "finite", "-inf"],
        ),
        (
            &["variants", "write", "--robot", "hopper", "-o", "x.xml"],
            &["--gravity", "--part"],
        ),
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "Hopper",
                "--substeps",
                "0",
                "-o",
                "x.npz",
            ],
            &["Hopper", "--substeps", "got 0"],
        ),
        (
            &[
                "data",
                "generate",
                "--benchmark",
                "HopperBigThigh",
                "--jobs",
                "0",
                "-o",
                "x.npz",
            ],
            &["--jobs", "at least 1"],
        ),
    ];
    for (args, needles) in cases {
        let o = sb.run(args);
        assert_user_error(args, &o, needles);
    }
    let args = [
        "data",
        "generate",
        "--benchmark",
        "Hopper",
        "--on-unstable",
        "bogus",
        "-o",
        "x.npz",
    ];
    let o = sb.run(&args);
    assert_usage_error(
        &args,
        &o,
        &["--on-unstable", "bogus", "fail", "drop", "truncate"],
    );
    let args = [
        "variants", "write", "--robot", "hopper", "--scale", "2", "-o", "x.xml",
    ];
    let o = sb.run(&args);
    assert_usage_error(&args, &o, &["--part"]);
    let left: Vec<_> = std::fs::read_dir(sb.path()).unwrap().collect();
    assert!(left.is_empty(), "nothing is written on error: {left:?}");
}

#[test]
fn missing_assets_point_to_the_fetch_script() {
    let sb = Sandbox::new();
    let missing = sb.path().join("no-such-dir");
    let env = [("MPCFOLIO_GYM_ASSETS", missing.as_path())];
    let cases: [&[&str]; 3] = [
        &[
            "data",
            "generate",
            "--benchmark",
            "HopperBigThigh",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "x.npz",
        ],
        &[
            "variants",
            "write",
            "--robot",
            "hopper",
            "--gravity",
            "1.5",
            "-o",
            "x.xml",
        ],
        &[
            "data",
            "generate",
            "--benchmark",
            "Pusher",
            "--substeps",
            "2",
            "-o",
            "x.npz",
        ],
    ];
    for args in cases {
        let o = sb.run_env(&env, args);
        assert_user_error(
            args,
            &o,
            &["no-such-dir", "fetch-gym-assets", "MPCFOLIO_GYM_ASSETS"],
        );
    }
    assert!(!sb.path().join("x.npz").exists() && !sb.path().join("x.xml").exists());

    // Listing still works and says why a robot is unavailable; the analytic benchmarks run.
    let o = sb.run_env(&env, &["benchmarks", "list", "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let hopper = lines.iter().find(|v| v["name"] == "Hopper").unwrap();
    assert!(
        hopper["unavailable"]
            .as_str()
            .unwrap()
            .contains("fetch-gym-assets"),
        "{hopper}"
    );
    let cartpole = lines
        .iter()
        .find(|v| v["name"] == "cartpole-swingup")
        .unwrap();
    assert!(cartpole.get("unavailable").is_none(), "{cartpole}");
    let o = sb.run_env(&env, &["variants", "list"]);
    assert!(o.status.success());
    let listed = String::from_utf8(o.stdout).unwrap();
    assert_eq!(listed.lines().filter(|l| !l.contains("-urdf")).count(), 57);
    let o = sb.run_env(
        &env,
        &[
            "data",
            "generate",
            "--benchmark",
            "cartpole-swingup",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "c.npz",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_modified_asset_is_rejected_by_its_hash() {
    let assets = gym_assets();
    let sb = Sandbox::new();
    let copy = sb.path().join("assets");
    std::fs::create_dir(&copy).unwrap();
    for entry in std::fs::read_dir(&assets).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), copy.join(entry.file_name())).unwrap();
        }
    }
    let env = [("MPCFOLIO_GYM_ASSETS", copy.as_path())];
    // The untouched copy works.
    let args = [
        "data",
        "generate",
        "--benchmark",
        "HopperBigThigh",
        "--trajs",
        "2",
        "--steps",
        "5",
        "-o",
        "x.npz",
    ];
    let o = sb.run_env(&env, &args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_file(sb.path().join("x.npz")).unwrap();

    let hopper = copy.join("hopper.xml");
    let mut text = std::fs::read(&hopper).unwrap();
    text.push(b' ');
    std::fs::write(&hopper, text).unwrap();
    let o = sb.run_env(&env, &args);
    assert_user_error(&args, &o, &["hopper.xml", "SHA-256", "fetch-gym-assets"]);
    assert!(!sb.path().join("x.npz").exists());
    let args = [
        "variants",
        "write",
        "--robot",
        "hopper",
        "--gravity",
        "1.5",
        "-o",
        "x.xml",
    ];
    let o = sb.run_env(&env, &args);
    assert_user_error(&args, &o, &["hopper.xml", "SHA-256"]);
    assert!(!sb.path().join("x.xml").exists());
    // Other robots are not affected.
    let o = sb.run_env(
        &env,
        &[
            "data",
            "generate",
            "--benchmark",
            "Walker2d",
            "--trajs",
            "2",
            "--steps",
            "5",
            "-o",
            "w.npz",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn pusher_moving_goal_draws_the_goal_and_takes_absolute_paths() {
    gym_assets();
    let sb = Sandbox::new();
    let goals = |benchmark: &str| {
        let out = sb.path().join(format!("{benchmark}.npz"));
        sb.generate(benchmark, p(&out), &[]);
        let v = sb.info(p(&out));
        assert_eq!(v["provenance"]["benchmark"], benchmark);
        let names: Vec<&str> = v["system"]["state_names"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap())
            .collect();
        let at = |name: &str| names.iter().position(|n| *n == name).unwrap();
        let (gy, gx) = (at("qpos.goal_slidey"), at("qpos.goal_slidex"));
        let (s, _, o) = read_npz(&out);
        initial_states_of(&s, &o, names.len())
            .into_iter()
            .map(|x0| (x0[gy], x0[gx]))
            .collect::<Vec<_>>()
    };
    let stock = goals("Pusher");
    assert!(stock.iter().all(|&g| g == (0.0, 0.0)), "{stock:?}");
    let moving = goals("PusherMovingGoal");
    assert!(moving.iter().all(|&g| g != (0.0, 0.0)), "{moving:?}");
    assert!(moving.windows(2).all(|w| w[0] != w[1]), "{moving:?}");
}
