//! Meta-learning (reference §5): tune each meta-training dataset without meta-learning (its
//! incumbent is a candidate), score every candidate on every dataset (the performance matrix),
//! and build greedy portfolios; `meta evaluate` checks how they generalise by leaving one
//! dataset out. Everything in a META directory is small text, resumable unit by unit.

pub mod control;
pub mod loo;
pub mod pipeline;
pub mod plan;
pub mod status;

pub use loo::{leave_one_out, LeaveOneOut};
pub use pipeline::{run, CandidateRecord, CandidateSet, CellRecord, Event};
pub use plan::{collect_datasets, describe_datasets, Budget, MetaDataset, MetaPlan};
