//! Experiments: grids of datasets × methods × seeds under the paper's protocol (reference §6),
//! and their tables (statistics in `crate::stats`).

mod control;
pub mod run;
pub mod spec;
pub mod summary;
