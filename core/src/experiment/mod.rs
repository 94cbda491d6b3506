//! Experiments: grids of datasets × methods × seeds under the paper's protocol (reference §6),
//! their tables and statistics.

pub mod run;
pub mod spec;
pub mod stats;
pub mod summary;
