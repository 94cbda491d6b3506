//! `cargo bench -p mpcfolio-fuzz --bench fuzz [-- HARNESS…]`: each harness on mutations of its
//! corpus for `MPCFOLIO_FUZZ_SECONDS` (default 600) seconds. Exits 1 when any input panicked;
//! those inputs are saved under `fuzz/crashes/`.

use mpcfolio_fuzz::{corpus_dir, mutate, HARNESSES};
use std::path::Path;
use std::time::Duration;

fn main() {
    let wanted: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let seconds: f64 = std::env::var("MPCFOLIO_FUZZ_SECONDS")
        .ok()
        .map(|s| {
            s.parse()
                .expect("MPCFOLIO_FUZZ_SECONDS is a number of seconds")
        })
        .unwrap_or(600.0);
    let crash_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("crashes");
    let mut failed = false;
    println!("harness            seconds   executions   exec/s  crashes");
    for (name, harness) in HARNESSES {
        if !wanted.is_empty() && !wanted.iter().any(|w| w == name) {
            continue;
        }
        let corpus = mutate::read_corpus(&corpus_dir(name))
            .unwrap_or_else(|e| panic!("{}: {e}", corpus_dir(name).display()));
        let outcome = mutate::run(
            name,
            *harness,
            &corpus,
            mutate::Budget::Time(Duration::from_secs_f64(seconds)),
            0,
            &crash_dir,
        );
        let secs = outcome.elapsed.as_secs_f64();
        println!(
            "{name:<18} {secs:>7.0} {:>12} {:>8.0} {:>8}",
            outcome.executions,
            outcome.executions as f64 / secs,
            outcome.crashes.len()
        );
        for path in &outcome.crashes {
            println!("  crash: {}", path.display());
        }
        failed |= !outcome.crashes.is_empty();
    }
    if failed {
        std::process::exit(1);
    }
}
