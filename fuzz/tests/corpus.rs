//! Every committed corpus input (the seeds and each crash found and fixed since) runs through
//! its harness without a panic, and every harness has a corpus.

use mpcfolio_fuzz::{corpus_dir, mutate, HARNESSES};

#[test]
fn every_corpus_input_runs_clean() {
    for (name, harness) in HARNESSES {
        let corpus = mutate::read_corpus(&corpus_dir(name))
            .unwrap_or_else(|e| panic!("{}: {e}", corpus_dir(name).display()));
        assert!(
            corpus.len() >= 2,
            "{name}: the corpus holds {} inputs",
            corpus.len()
        );
        for input in &corpus {
            harness(input);
        }
    }
}

/// A short mutation run per harness, so a reader that panics on a small damage is caught by
/// every test run, not only by the long fuzzing runs.
#[test]
fn short_mutation_runs_find_nothing() {
    let crash_dir = tempfile::tempdir().unwrap();
    for (name, harness) in HARNESSES {
        let corpus = mutate::read_corpus(&corpus_dir(name)).unwrap();
        let outcome = mutate::run(
            name,
            *harness,
            &corpus,
            mutate::Budget::Executions(300),
            7,
            crash_dir.path(),
        );
        assert!(outcome.crashes.is_empty(), "{name}: {:?}", outcome.crashes);
    }
}
