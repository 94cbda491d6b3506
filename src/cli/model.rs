//! `mpcfolio model eval`: score a saved model on test data.

use clap::Subcommand;
use mpcfolio_core::data::read_npz;
use mpcfolio_core::tune::evaluate::rmse;
use mpcfolio_core::tune::model_file::model_path;
use mpcfolio_core::tune::model_tuner::load_model;
use mpcfolio_core::{number, Error, Result};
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
        /// Prediction horizons, comma-separated (default 1,5,20, less those the data are too
        /// short for).
        #[arg(long, value_delimiter = ',')]
        horizons: Option<Vec<usize>>,
        #[arg(long)]
        json: bool,
    },
    /// Score one configuration on a dataset with the tuner's own evaluator: the same folds and
    /// the same number `tune model` (and a `meta` matrix cell) would record.
    Score(ScoreArgs),
}

#[derive(clap::Args, Debug)]
pub struct ScoreArgs {
    /// The dataset (.npz).
    #[arg(long)]
    data: PathBuf,
    /// An AutoSelect configuration (`{"model": "ARX", "ARX:history": 2, …}`) inline or in a
    /// JSON file; a file holding `{"config": …}` (a run's incumbent.json, a trial line) works too.
    #[arg(long)]
    config: String,
    #[command(flatten)]
    eval: crate::cli::tune::EvaluatorArgs,
    /// Seeds the folds and the fit, as `tune model --seed` does.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seconds the evaluation may take (in a worker process) before it is stopped.
    #[arg(long, default_value_t = 600.0)]
    timeout: f64,
    #[arg(long)]
    json: bool,
}

/// The configuration of `--config`: inline JSON, or a file of it; `{"config": …}` is unwrapped.
pub fn read_config_arg(text: &str) -> Result<(String, serde_json::Value)> {
    let (context, body) = if text.trim_start().starts_with('{') {
        ("--config".to_string(), text.to_string())
    } else {
        let path = std::path::Path::new(text);
        (
            path.display().to_string(),
            std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?,
        )
    };
    let json: serde_json::Value =
        serde_json::from_str(&body).map_err(|e| Error::invalid(&context, "json", e.to_string()))?;
    let json = match json.get("config") {
        Some(inner) if json.get("model").is_none() => inner.clone(),
        _ => json,
    };
    Ok((context, json))
}

fn score(a: ScoreArgs) -> Result<()> {
    use mpcfolio_core::tune::autoselect::{autoselect_space, split};
    use mpcfolio_core::tune::evaluate::splits;
    use mpcfolio_core::tune::model_tuner::select_classes;
    use mpcfolio_core::tune::worker::{DataRef, Executor, Job};
    let registry = crate::wiring::registry()?;
    crate::cli::tune::check_workers(1, a.timeout)?;
    let (context, json) = read_config_arg(&a.config)?;
    let space = autoselect_space(&select_classes(&registry, &["all".to_string()])?)?;
    // Missing hyperparameters take their defaults, so `{"model": "MLP"}` is the default MLP.
    let config = space
        .complete_from_json(&json, true)
        .map_err(|e| e.in_file(&context))?;
    let data = read_npz(&a.data)?;
    let protocol = a.eval.protocol(a.seed);
    splits(&protocol, data.trajectories().len()).map_err(|e| e.in_file(&a.data))?;
    let data_ref = DataRef {
        path: std::fs::canonicalize(&a.data).map_err(|e| Error::io(&a.data, e))?,
        hash: data.content_hash(),
    };
    let (class, own) = split(&config)?;
    // The worker's log goes to a scratch directory, removed however this ends.
    let scratch = tempfile::Builder::new()
        .prefix("mpcfolio-score-")
        .tempdir()
        .map_err(|e| Error::io(std::env::temp_dir(), e))?;
    let mut pool = crate::cli::tune::worker_pool(scratch.path(), 1, a.timeout)?;
    pool.submit(Job::Evaluate {
        id: 0,
        class: class.to_string(),
        config: own,
        data: data_ref.clone(),
        protocol,
        horizon: a.eval.horizon,
        seed: a.seed,
    })?;
    let result = pool.wait();
    drop(pool);
    drop(scratch);
    let result = result?;
    let (status, score, fold_scores, message) = result.outcome.as_score();
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "data": data_ref, "config": config, "class": class, "protocol": protocol,
                "horizon": a.eval.horizon, "seed": a.seed, "status": status, "score": score,
                "fold_scores": fold_scores, "message": message, "wall_s": result.wall_s,
            })
        );
    } else if let Some(score) = score {
        println!(
            "{class} on {}: score {score} (folds {}) in {:.2} s",
            a.data.display(),
            fold_scores
                .iter()
                .map(|&v| number::fixed6(v))
                .collect::<Vec<_>>()
                .join(", "),
            result.wall_s
        );
    } else {
        println!("{class} on {}: {status:?}: {message}", a.data.display());
    }
    if score.is_none() {
        // The configuration failed on these data: a result, but not a success.
        std::process::exit(1);
    }
    Ok(())
}

pub fn run(cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Score(a) => score(a).map_err(|e| {
            e.with_names(&[
                ("horizon", "--horizon"),
                ("folds", "--folds"),
                ("jobs", "--jobs"),
            ])
        }),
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
            let asked = horizons.is_some();
            for &h in horizons.as_deref().unwrap_or(&[1, 5, 20]) {
                match rmse(model_box.as_ref(), &test, h) {
                    Ok(r) => rows.push((h, r)),
                    // A default horizon the data are too short for is left out, and said so.
                    Err(e) if !asked && h > 1 => {
                        eprintln!("note: horizon {h} is left out: {e}");
                    }
                    Err(e) => {
                        return Err(Error::invalid(
                            data.display().to_string(),
                            format!("horizon {h}"),
                            e.to_string(),
                        ))
                    }
                }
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
