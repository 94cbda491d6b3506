//! Steps per second of MuJoCo data generation, single thread and on a pool, side by side with a
//! plain C loop (bench/peers/mujoco_loop.c) stepping the same model, initial states and controls.
//!   cargo bench -p mpcfolio-benchmarks --bench mujoco_rate [-- ROBOT... ]
//! Prints a Markdown table and one JSON line per robot.

use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::gym_assets;
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::mujoco;
use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::Benchmark;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const TRAJECTORIES: usize = 200;
const STEPS: usize = 200;
const REPEATS: usize = 3;

fn write_f64(path: &Path, values: impl Iterator<Item = f64>) {
    let bytes: Vec<u8> = values.flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).expect("write");
}

fn compile_peer(dir: &Path) -> PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/peers/mujoco_loop.c");
    let exe = dir.join("mujoco_loop");
    let ok = Command::new("gcc")
        .args(["-O2", "-o"])
        .arg(&exe)
        .arg(&src)
        .arg("-lmujoco")
        .status()
        .expect("gcc")
        .success();
    assert!(ok, "cannot compile {}", src.display());
    exe
}

/// Best env-steps per second of `REPEATS` generations on `threads` threads.
fn ours(b: &dyn Benchmark, threads: usize) -> (f64, Dataset) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let spec = GenerateSpec {
        trajectories: TRAJECTORIES,
        steps: STEPS,
        seed: 100,
        input: InputKind::Uniform,
        on_unstable: OnUnstable::Fail,
    };
    let mut best = 0.0f64;
    let mut last = None;
    for _ in 0..REPEATS {
        let t0 = Instant::now();
        let d = pool.install(|| generate(b, &spec, &|| {})).unwrap().dataset;
        let secs = t0.elapsed().as_secs_f64();
        best = best.max((TRAJECTORIES * (STEPS - 1)) as f64 / secs);
        last = Some(d);
    }
    (best, last.unwrap())
}

fn peer(exe: &Path, dir: &Path, model: &Path, substeps: usize, d: &Dataset) -> f64 {
    let (init, controls, out) = (dir.join("init.bin"), dir.join("u.bin"), dir.join("out.bin"));
    write_f64(
        &init,
        d.trajectories().iter().flat_map(|t| t.state(0).to_vec()),
    );
    write_f64(
        &controls,
        d.trajectories().iter().flat_map(|t| t.controls.clone()),
    );
    let mut best = 0.0f64;
    for _ in 0..REPEATS {
        let run = Command::new(exe)
            .arg(model)
            .arg(substeps.to_string())
            .arg(TRAJECTORIES.to_string())
            .arg(STEPS.to_string())
            .args([&init, &controls, &out])
            .output()
            .expect("peer runs");
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        let line: serde_json::Value = serde_json::from_slice(&run.stdout).expect("peer JSON");
        best = best.max(line["env_steps_per_second"].as_f64().unwrap());
    }
    let c: Vec<u64> = std::fs::read(&out)
        .unwrap()
        .chunks(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()).to_bits())
        .collect();
    let o: Vec<u64> = d
        .trajectories()
        .iter()
        .flat_map(|t| t.states.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
        .collect();
    assert_eq!(c, o, "the C loop and mpcfolio visited different states");
    best
}

fn main() {
    let mut robots: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    if robots.is_empty() {
        robots = vec!["HalfCheetah".into(), "Hopper".into()];
    }
    let dir = tempfile::tempdir().unwrap();
    let exe = compile_peer(dir.path());
    println!(
        "{TRAJECTORIES} trajectories × {STEPS} steps, best of {REPEATS}; env steps per second\n"
    );
    println!("| robot | substeps | C loop | ours, 1 thread | ratio | ours, 2 threads | 2 vs 1 |");
    println!("|---|---|---|---|---|---|---|");
    let mut lines = Vec::new();
    for name in &robots {
        let b = mujoco::all()
            .into_iter()
            .find(|b| b.name() == name)
            .unwrap_or_else(|| panic!("unknown MuJoCo benchmark {name}"));
        let sim = b
            .mujoco()
            .expect("gym assets (scripts/fetch-gym-assets.sh)");
        let model = gym_assets::assets_dir().join(b.robot().file);
        let (one, d) = ours(&b, 1);
        let (two, _) = ours(&b, 2);
        let c = peer(&exe, dir.path(), &model, sim.substeps(), &d);
        println!(
            "| {name} | {} | {c:.0} | {one:.0} | {:.3} | {two:.0} | {:.2} |",
            sim.substeps(),
            one / c,
            two / one
        );
        lines.push(serde_json::json!({
            "robot": name, "substeps": sim.substeps(), "c_loop": c, "ours_1": one,
            "ours_2": two, "ratio_vs_c": one / c, "speedup_2_threads": two / one,
        }));
    }
    println!();
    for l in lines {
        println!("{l}");
    }
}
