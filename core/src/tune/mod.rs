//! Tuning: the AutoSelect space, model evaluation protocols, isolated trial workers, the model
//! tuner and the run directory's append-only logs.

pub mod autoselect;
pub mod bo_run;
pub mod control_tuner;
pub mod dispatch;
pub mod evaluate;
pub mod jobs;
pub mod model_file;
pub mod model_tuner;
pub mod slurm;
pub mod store;
pub mod worker;

#[cfg(test)]
mod layering {
    /// The executor layer (jobs, local workers, Slurm) sits below the tuners: none of its files
    /// imports a tuner or the dispatcher, so there is no import circle through it.
    #[test]
    fn the_executor_layer_imports_no_tuner() {
        let files = [
            ("jobs.rs", include_str!("jobs.rs")),
            ("worker.rs", include_str!("worker.rs")),
            ("slurm/mod.rs", include_str!("slurm/mod.rs")),
            ("slurm/files.rs", include_str!("slurm/files.rs")),
            ("slurm/task.rs", include_str!("slurm/task.rs")),
            ("slurm/commands.rs", include_str!("slurm/commands.rs")),
        ];
        for (file, text) in files {
            for line in text.lines().filter(|l| l.trim_start().starts_with("use ")) {
                for above in ["control_tuner", "model_tuner", "dispatch", "crate::meta"] {
                    assert!(!line.contains(above), "{file} imports {above}: {line}");
                }
            }
        }
    }
}
