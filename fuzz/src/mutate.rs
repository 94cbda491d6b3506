//! The stable driver's mutation loop: no coverage feedback (libFuzzer gives that, on nightly),
//! but the corpus holds a valid file of every format, so small mutations of it reach deep into
//! each reader. Written here because the stable fuzzing crates either need a nightly compiler
//! for coverage or only generate structured values, not damaged files.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Tokens that readers treat specially: numbers at the edges, JSON and XML syntax, CSV quoting.
const TOKENS: &[&[u8]] = &[
    b"0",
    b"-1",
    b"1e308",
    b"-1e308",
    b"1e-320",
    b"NaN",
    b"inf",
    b"-0",
    b"18446744073709551615",
    b"9999999999",
    b"null",
    b"true",
    b"[]",
    b"{}",
    b"\"\"",
    b",",
    b":",
    b"\"",
    b"<",
    b">",
    b"/>",
    b"</",
    b"=\"",
    b"\n",
    b"\r\n",
    b"\0",
    b"\xff\xfe",
    b"<!--",
    b"-->",
    b"<![CDATA[",
    b"&amp;",
    b"&#0;",
    b"PK\x03\x04",
    b"\x93NUMPY",
];

/// How long a run goes on.
#[derive(Clone, Copy, Debug)]
pub enum Budget {
    Time(Duration),
    /// A fixed number of executions: what tests use, so they never depend on the machine's speed.
    Executions(u64),
}

impl Budget {
    fn spent(&self, start: Instant, executions: u64) -> bool {
        match *self {
            Budget::Time(limit) => start.elapsed() >= limit,
            Budget::Executions(n) => executions >= n,
        }
    }
}

/// What a bounded run found.
#[derive(Debug, Default)]
pub struct Outcome {
    pub executions: u64,
    /// Inputs that made the harness panic, saved under the crash directory.
    pub crashes: Vec<PathBuf>,
    pub elapsed: Duration,
}

/// The corpus files of a folder, sorted (so a run is reproducible from its seed).
pub fn read_corpus(dir: &Path) -> std::io::Result<Vec<Vec<u8>>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()?;
    paths.sort();
    paths.iter().map(std::fs::read).collect()
}

/// One mutation of `input`, sometimes spliced with another corpus entry.
pub fn mutate(rng: &mut ChaCha8Rng, input: &[u8], corpus: &[Vec<u8>]) -> Vec<u8> {
    let mut out = input.to_vec();
    let rounds = 1 + rng.random_range(0..4);
    for _ in 0..rounds {
        let len = out.len();
        let at = if len == 0 {
            0
        } else {
            rng.random_range(0..len)
        };
        match rng.random_range(0..8) {
            0 if len > 0 => out[at] ^= 1 << rng.random_range(0..8),
            1 if len > 0 => out[at] = rng.random(),
            2 => out.insert(at, rng.random()),
            3 if len > 0 => {
                let end = (at + 1 + rng.random_range(0..16)).min(len);
                out.drain(at..end);
            }
            4 => {
                let token = TOKENS[rng.random_range(0..TOKENS.len())];
                out.splice(at..at, token.iter().copied());
            }
            5 if len > 0 => {
                // Replace a run of digits (or one byte) by a token: numbers at the edges.
                let end = (at..len)
                    .find(|&i| !out[i].is_ascii_digit())
                    .unwrap_or(len)
                    .max(at + 1);
                let token = TOKENS[rng.random_range(0..11)];
                out.splice(at..end, token.iter().copied());
            }
            6 if len > 1 => {
                let end = (at + 1 + rng.random_range(0..64)).min(len);
                let chunk = out[at..end].to_vec();
                let to = rng.random_range(0..len);
                out.splice(to..to, chunk);
            }
            7 if !corpus.is_empty() => {
                let other = &corpus[rng.random_range(0..corpus.len())];
                if !other.is_empty() {
                    let from = rng.random_range(0..other.len());
                    out.truncate(at);
                    out.extend_from_slice(&other[from..]);
                }
            }
            _ => out.truncate(at),
        }
    }
    out
}

/// Runs `harness` on mutations of `corpus` for `budget`, saving each panicking input under
/// `crash_dir` as `NAME-N`.
pub fn run(
    name: &str,
    harness: crate::Harness,
    corpus: &[Vec<u8>],
    budget: Budget,
    seed: u64,
    crash_dir: &Path,
) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut outcome = Outcome::default();
    let start = Instant::now();
    let seeds: Vec<Vec<u8>> = if corpus.is_empty() {
        vec![Vec::new()]
    } else {
        corpus.to_vec()
    };
    // Panics are the findings: report them once each, not through the default hook's backtrace.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    while !budget.spent(start, outcome.executions) {
        let base = &seeds[rng.random_range(0..seeds.len())];
        let input = mutate(&mut rng, base, &seeds);
        outcome.executions += 1;
        if catch_unwind(AssertUnwindSafe(|| harness(&input))).is_err() {
            std::fs::create_dir_all(crash_dir).expect("the crash directory can be made");
            let path = crash_dir.join(format!("{name}-{}", outcome.crashes.len()));
            std::fs::write(&path, &input).expect("a crash input can be saved");
            outcome.crashes.push(path);
            if outcome.crashes.len() >= 10 {
                break;
            }
        }
    }
    std::panic::set_hook(hook);
    outcome.elapsed = start.elapsed();
    outcome
}
