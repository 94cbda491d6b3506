//! Performance matrices and greedy portfolios (meta-learning warm start; reference §5).
//!
//! Pipeline: [`PerformanceMatrix`] (raw scores, lower is better; from CSV or code) →
//! [`PerformanceMatrix::dedup_configs`] → [`PerformanceMatrix::normalise`] (failed cells imputed
//! per [`FailedCells`], then per-row min–max) → [`NormalisedMatrix::greedy`] → [`Portfolio`],
//! written as JSON. [`Portfolio::build`] runs the whole chain.
//!
//! # Matrix CSV
//! ```text
//! dataset,cand_a,cand_b,cand_c
//! pendulum,0.31,0.29,failed
//! cartpole,0.010,0.012,0.011
//! ```
//! First row: a corner cell, then the candidate names. Then one row per dataset: its name, then
//! one score per candidate. By default every cell must be a finite number; with
//! [`CsvOptions::allow_failed`], `failed`, `nan`, `inf` (any sign/case) and empty cells mark
//! failed runs. Configurations can be attached from a separate JSON file
//! ([`PerformanceMatrix::read_configs`]): `{"cand_a": {...}, ...}` or
//! `[{"name": "cand_a", "config": {...}}, ...]`.
//!
//! # Portfolio file (format version 1)
//! ```text
//! {
//!   "format": "mpcfolio-portfolio",
//!   "version": 1,
//!   "members": [                      // greedy order: evaluate first to last
//!     {"name": "cand_b", "config": {...} | null, "objective": 0.42},
//!     ...                             // objective after adding this member, non-increasing
//!   ],
//!   "provenance": {
//!     "mpcfolio_version": "0.1.0",
//!     "seed": 0, "requested_size": 10, "tie_break": "seeded_permutation", "stop_at_zero": true,
//!     "failed_cells": "worst_in_row" | {"worst_plus": {"fraction": 0.1}},
//!     "datasets": ["pendulum", ...],
//!     "candidates": [{"name": "cand_a", "config": {...}}, ...],   // config omitted if unknown
//!     "dropped_duplicates": [{"name": "cand_d", "duplicate_of": "cand_a"}],
//!     "raw_matrix": [[0.31, 0.29, null], ...],   // datasets × candidates; null = failed
//!     "normalised_matrix": [[1.0, 0.0, 1.0], ...]
//!   }
//! }
//! ```
//! Reading checks the tag and version, the shapes and names, and recomputes every member's
//! objective from `normalised_matrix`. Writing is atomic.

pub mod file;
pub mod greedy;
pub mod matrix;
pub mod warm_start;

pub use file::{BuildOptions, Member, Portfolio, Provenance, FORMAT, FORMAT_VERSION};
pub use greedy::{GreedyOptions, GreedyResult, TieBreak};
pub use matrix::{
    Candidate, CsvOptions, Duplicate, FailedCells, NormalisedMatrix, PerformanceMatrix,
};
