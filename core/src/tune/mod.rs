//! The machinery every tuner shares: the run directory's append-only logs and its lock.

pub mod store;
