//! Seeded randomness. ChaCha8 is used everywhere because its stream is fixed by specification,
//! so a seed reproduces the same data across platforms and crate versions.

use rand::SeedableRng;

pub type Rng = rand_chacha::ChaCha8Rng;

pub fn seeded(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// An independent stream derived from a parent seed and a stream index (e.g. one per
/// trajectory), so parallel or partial work draws exactly what sequential work would.
pub fn stream(seed: u64, index: u64) -> Rng {
    let mut rng = Rng::seed_from_u64(seed);
    rng.set_stream(index);
    rng
}
