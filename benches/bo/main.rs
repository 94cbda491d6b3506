//! Our BO side by side with SMAC3 (`bench/peers/`): the same spaces (the JSON files ConfigSpace
//! wrote), objectives, seeds and budgets.
//!
//! cargo bench --bench bo -- quality [--problem all] [--seeds 0-9] [--n-trials 50] [--out F]
//! cargo bench --bench bo -- overhead [--observed 100] [--asks 20] [--out F]

mod problems;

use mpcfolio_core::bo::optimizer::{BoOptimizer, InitialDesign, Settings, Status};
use mpcfolio_core::space::ConfigSpace;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn space(problem: &str) -> ConfigSpace {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("bench/peers/spaces/{problem}.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ConfigSpace::from_configspace_json_str(&text).unwrap_or_else(|e| panic!("{e}"))
}

fn arg<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

fn seeds(spec: &str) -> Vec<u64> {
    match spec.split_once('-') {
        Some((a, b)) => (a.parse().unwrap()..=b.parse().unwrap()).collect(),
        None => spec.split(',').map(|s| s.parse().unwrap()).collect(),
    }
}

fn quality(args: &[String]) {
    let problems: Vec<&str> = match arg(args, "--problem").unwrap_or("all") {
        "all" => problems::PROBLEMS.to_vec(),
        p => vec![p],
    };
    let seeds = seeds(arg(args, "--seeds").unwrap_or("0-9"));
    let n_trials: usize = arg(args, "--n-trials").unwrap_or("50").parse().unwrap();
    let out = PathBuf::from(arg(args, "--out").unwrap_or("bench/results/mpcfolio_bo.jsonl"));
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let mut file = std::fs::File::create(&out).unwrap();
    for problem in problems {
        let space = space(problem);
        let mut finals = Vec::new();
        for &seed in &seeds {
            let started = Instant::now();
            let settings = Settings::new(seed, InitialDesign::smac_sobol(&space, n_trials));
            let mut opt = BoOptimizer::new(space.clone(), settings).unwrap();
            let (mut best, mut costs, mut best_so_far, mut origins) =
                (f64::INFINITY, vec![], vec![], vec![]);
            let mut objective_s = 0.0;
            for _ in 0..n_trials {
                let trial = opt.ask().unwrap();
                let t0 = Instant::now();
                let cost = problems::objective(problem, &trial.config);
                objective_s += t0.elapsed().as_secs_f64();
                opt.tell(trial.id, Status::Success, Some(cost)).unwrap();
                best = best.min(cost);
                costs.push(cost);
                best_so_far.push(best);
                origins.push(format!("{:?}", trial.origin).to_lowercase());
            }
            let wall = started.elapsed().as_secs_f64();
            finals.push(best);
            let line = serde_json::json!({
                "problem": problem, "seed": seed, "optimizer": "mpcfolio", "n_trials": n_trials,
                "known_min": problems::known_minimum(problem), "costs": costs, "best_so_far": best_so_far,
                "origin": origins, "wall_s": wall, "objective_s": objective_s, "best": best,
            });
            writeln!(file, "{line}").unwrap();
        }
        finals.sort_by(f64::total_cmp);
        let median = 0.5 * (finals[(finals.len() - 1) / 2] + finals[finals.len() / 2]);
        println!(
            "{problem:<11} median best after {n_trials}: {median:.6} over {} seeds",
            seeds.len()
        );
    }
}

fn overhead(args: &[String]) {
    let observed: usize = arg(args, "--observed").unwrap_or("100").parse().unwrap();
    let asks: usize = arg(args, "--asks").unwrap_or("20").parse().unwrap();
    let space = space("autoselect");
    let settings = Settings::new(0, InitialDesign::smac_sobol(&space, observed));
    let mut opt = BoOptimizer::new(space, settings).unwrap();
    for _ in 0..observed {
        let t = opt.ask().unwrap();
        let cost = problems::objective("autoselect", &t.config);
        opt.tell(t.id, Status::Success, Some(cost)).unwrap();
    }
    let mut times = Vec::new();
    for _ in 0..asks {
        let t0 = Instant::now();
        let t = opt.ask().unwrap();
        let elapsed = t0.elapsed().as_secs_f64();
        let cost = problems::objective("autoselect", &t.config);
        let t1 = Instant::now();
        opt.tell(t.id, Status::Success, Some(cost)).unwrap();
        times.push(elapsed + t1.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    let line = serde_json::json!({"optimizer": "mpcfolio", "space": "autoselect", "hyperparameters": 28,
        "observed": observed, "asks": asks, "median_s": median, "mean_s": mean, "times_s": times});
    println!("{line}");
    if let Some(out) = arg(args, "--out") {
        std::fs::write(out, format!("{line}\n")).unwrap();
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    match args.first().map(String::as_str) {
        Some("quality") => quality(&args[1..]),
        Some("overhead") => overhead(&args[1..]),
        _ => {
            eprintln!("usage: cargo bench --bench bo -- quality|overhead [options]");
            std::process::exit(2);
        }
    }
}
