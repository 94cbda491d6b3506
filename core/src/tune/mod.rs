//! Tuning: the AutoSelect space, model evaluation protocols, isolated trial workers, the model
//! tuner and the run directory's append-only logs.

pub mod autoselect;
pub mod control_tuner;
pub mod evaluate;
pub mod model_file;
pub mod model_tuner;
pub mod slurm;
pub mod store;
pub mod worker;
