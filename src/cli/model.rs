//! `mpcfolio model eval`: score a saved model on test data.

use clap::Subcommand;
use mpcfolio_core::data::read_npz;
use mpcfolio_core::tune::evaluate::rmse;
use mpcfolio_core::tune::model_tuner::{load_model, model_path};
use mpcfolio_core::{Error, Result};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// RMSE of a saved model per prediction horizon and per state dimension.
    Eval {
        /// A model file, or a tuning run directory (its model.json).
        #[arg(long)]
        model: PathBuf,
        /// Test data (.npz) of the same system.
        #[arg(long)]
        data: PathBuf,
        /// Prediction horizons, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1,5,20")]
        horizons: Vec<usize>,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Eval {
            model,
            data,
            horizons,
            json,
        } => {
            let registry = crate::wiring::registry()?;
            let test = read_npz(&data)?;
            let (file, model_box) = load_model(&registry, &model, &test)?;
            let mut rows = Vec::new();
            for &h in &horizons {
                let r = rmse(model_box.as_ref(), &test, h).map_err(|e| {
                    Error::invalid(
                        data.display().to_string(),
                        format!("horizon {h}"),
                        e.to_string(),
                    )
                })?;
                rows.push((h, r));
            }
            if json {
                let v: Vec<_> = rows
                    .iter()
                    .map(|(h, r)| serde_json::json!({"horizon": h, "rmse": r.total, "per_dim": r.per_dim, "predictions": r.predictions}))
                    .collect();
                println!(
                    "{}",
                    serde_json::json!({"model": model_path(&model), "class": file.class, "results": v})
                );
                return Ok(());
            }
            let names = &test.system().state_names;
            println!(
                "{} ({} {}) on {}",
                model_path(&model).display(),
                file.class,
                file.config,
                data.display()
            );
            print!("{:>8} {:>12}", "horizon", "RMSE");
            for n in names {
                print!(" {n:>12}");
            }
            println!();
            for (h, r) in rows {
                print!("{h:>8} {:>12.6}", r.total);
                for v in &r.per_dim {
                    print!(" {v:>12.6}");
                }
                println!();
            }
            Ok(())
        }
    }
}
