//! Systems, trajectories and datasets, their validation, splits, content hash and files.

mod csv_import;
mod dataset;
mod npz;
mod split;

pub use csv_import::{import_csv, CsvImport};
pub use dataset::{check_dt, Dataset, Provenance, System, Trajectory, MAX_DT};
pub use npz::{read_npz, write_npz};
pub use split::{bootstrap, holdout, k_fold, train_validation_test, Fold, ThreeWaySplit};
