//! The pages of each kind of directory.

use crate::html::{escape, figures, num, page, table};
use crate::plot::{colour, heat_map, Chart, Series};
use crate::Options;
use mpcfolio_core::control::closed_loop::{self, Rollout};
use mpcfolio_core::control::controller_file::{ControllerFile, Weights};
use mpcfolio_core::data::{read_npz, Dataset, Trajectory};
use mpcfolio_core::experiment::run::{cell_dir, read_manifest, CellResult};
use mpcfolio_core::experiment::summary::{Metric, Row, Summary};
use mpcfolio_core::plugin::{Model, Registry};
use mpcfolio_core::portfolio::{CsvOptions, FailedCells, GreedyOptions, PerformanceMatrix};
use mpcfolio_core::tune::bo_run::{best_so_far, read_json};
use mpcfolio_core::tune::control_tuner::{ControlIncumbent, ControlTrialRecord};
use mpcfolio_core::tune::evaluate::rmse;
use mpcfolio_core::tune::model_tuner::{load_model, Incumbent, ModelRunManifest, TrialRecord};
use mpcfolio_core::tune::store::read_records;
use mpcfolio_core::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// A number for a table cell: four significant digits, scientific when huge or tiny.
fn short(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e5).contains(&v.abs()) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// Points of a curve indexed from trial 1.
fn curve_points(curve: &[Option<f64>]) -> Vec<(f64, f64)> {
    curve
        .iter()
        .enumerate()
        .filter_map(|(i, v)| v.map(|v| ((i + 1) as f64, v)))
        .collect()
}

fn config_table(config: &impl serde::Serialize) -> String {
    let value = serde_json::to_value(config).expect("serialises");
    let rows: Vec<Vec<String>> = value
        .as_object()
        .map(|m| {
            m.iter()
                .map(|(k, v)| vec![escape(k), escape(v.to_string().trim_matches('"'))])
                .collect()
        })
        .unwrap_or_default();
    table(&["hyperparameter", "value"], &rows)
}

pub fn model_run(dir: &Path, registry: &Registry, options: &Options) -> Result<String> {
    let manifest: ModelRunManifest = read_json(&dir.join("run.json"))?;
    let mut trials: Vec<TrialRecord> = read_records(&dir.join("trials.jsonl"))?;
    trials.sort_by_key(|t| t.id);
    let incumbent: Option<Incumbent> = dir
        .join("incumbent.json")
        .exists()
        .then(|| read_json(&dir.join("incumbent.json")))
        .transpose()?;
    let mut sections = Vec::new();
    let failed = trials.iter().filter(|t| t.score.is_none()).count();
    let curve = best_so_far(trials.iter().map(|t| t.score));
    let best_chart = Chart::new("Best score so far", "trial", "validation RMSE")
        .with(Series::line("best so far", curve_points(&curve), colour(0)).bold());
    let mut by_class: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
    for (i, t) in trials.iter().enumerate() {
        if let Some(s) = t.score {
            by_class
                .entry(&t.class)
                .or_default()
                .push(((i + 1) as f64, s));
        }
    }
    let mut scatter = Chart::new(
        "Score of every trial, by model class",
        "trial",
        "validation RMSE",
    );
    for (k, (class, pts)) in by_class.into_iter().enumerate() {
        scatter = scatter.with(Series::points(class, pts, colour(k)));
    }
    sections.push((
        "Tuning".to_string(),
        format!(
            "<p>{} trials ({failed} failed) over {}; protocol {}, horizon {}, seed {}.</p>{}",
            trials.len(),
            escape(
                &manifest
                    .classes
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            escape(&format!("{:?}", manifest.spec.protocol)),
            manifest.spec.horizon,
            manifest.spec.seed,
            figures(&[best_chart.svg(), scatter.svg()])
        ),
    ));
    if let Some(inc) = &incumbent {
        sections.push((
            "Incumbent".to_string(),
            format!(
                "<p>Trial {} ({}), score <b>{:.6}</b>.</p>{}",
                inc.trial,
                escape(&inc.class),
                inc.score,
                config_table(&inc.config)
            ),
        ));
        if inc.model.is_some() {
            let (data_path, which) = match &options.data {
                Some(p) => (p.clone(), "the given data"),
                None => (
                    manifest.data.path.clone(),
                    "the run's own data (pass --data for held-out data)",
                ),
            };
            sections.push((
                "The incumbent's predictions".to_string(),
                predictions(dir, registry, &data_path, which)?,
            ));
        }
    } else {
        sections.push((
            "Incumbent".to_string(),
            "<p class=\"empty\">The run has not finished: no incumbent yet.</p>".to_string(),
        ));
    }
    Ok(page(
        "Model tuning report",
        &format!(
            "{} · data {} ({} trajectories, hash {})",
            escape(&dir.display().to_string()),
            escape(&manifest.data.path.display().to_string()),
            manifest.trajectories,
            escape(&manifest.data.hash[..16.min(manifest.data.hash.len())])
        ),
        &sections,
    ))
}

/// Per-dimension RMSE at horizons 1, 5 and 20, and open-loop predictions against the truth on
/// the first trajectory.
fn predictions(dir: &Path, registry: &Registry, data_path: &Path, which: &str) -> Result<String> {
    let data = read_npz(data_path)?;
    let (_, model) = load_model(registry, dir, &data)?;
    let longest = data
        .trajectories()
        .iter()
        .map(Trajectory::len)
        .max()
        .unwrap_or(0);
    let names = &data.system().state_names;
    let mut header = vec!["horizon".to_string(), "total".to_string()];
    header.extend(names.iter().cloned());
    let mut rows = Vec::new();
    for h in [1usize, 5, 20] {
        if h >= longest {
            continue;
        }
        match rmse(model.as_ref(), &data, h) {
            Ok(r) => {
                let mut row = vec![h.to_string(), short(r.total)];
                row.extend(r.per_dim.iter().map(|v| short(*v)));
                rows.push(row);
            }
            Err(e) => rows.push(vec![h.to_string(), escape(&e.to_string())]),
        }
    }
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut out = format!(
        "<p>RMSE of k-step predictions with the recorded controls, on {} ({}).</p>{}",
        escape(which),
        escape(&data_path.display().to_string()),
        table(&header, &rows)
    );
    if let Some(traj) = data.trajectories().first() {
        let (predicted, start) = rollout(model.as_ref(), traj);
        let dt = data.system().dt;
        let mut charts = Vec::new();
        for (j, name) in names.iter().enumerate().take(12) {
            let truth: Vec<(f64, f64)> = (0..traj.len())
                .map(|t| (t as f64 * dt, traj.state(t)[j]))
                .collect();
            // A diverging prediction is cut where it leaves twice the truth's range around it,
            // so that the truth stays readable.
            let (lo, hi) = truth
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p.1), b.max(p.1))
                });
            let span = (hi - lo).max(1e-9);
            let inside = |v: f64| v >= lo - 2.0 * span && v <= hi + 2.0 * span;
            let pred: Vec<(f64, f64)> = predicted
                .iter()
                .enumerate()
                .map(|(k, x)| ((start + k) as f64 * dt, x[j]))
                .take_while(|p| inside(p.1))
                .collect();
            let title = if pred.len() < predicted.len() {
                format!(
                    "{name} (prediction leaves the range at {:.2} s)",
                    (start + pred.len()) as f64 * dt
                )
            } else {
                name.clone()
            };
            let mut c = Chart::new(title, "time (s)", name)
                .with(Series::line("true", truth, colour(7)))
                .with(Series::line("predicted", pred, colour(3)))
                .size(420, 260);
            c.log_y = Some(false);
            charts.push(c.svg());
        }
        out.push_str(&format!(
            "<p>Trajectory 0: the model's open-loop prediction from its first state with the \
             recorded controls, against the recorded states.</p>{}",
            figures(&charts)
        ));
    }
    Ok(out)
}

/// Open-loop prediction over a trajectory: the observations x̂_t for t ≥ start.
fn rollout(model: &dyn Model, traj: &Trajectory) -> (Vec<Vec<f64>>, usize) {
    let (n, d) = (model.system().n(), model.state_dim());
    let start = model
        .history()
        .saturating_sub(1)
        .min(traj.len().saturating_sub(1));
    let mut state = vec![0.0; d];
    model.state_at(traj, start, &mut state);
    let mut next = vec![0.0; d];
    let mut work = vec![0.0; model.workspace_len(1)];
    let mut out = vec![state[..n].to_vec()];
    for t in start..traj.len().saturating_sub(1) {
        model.predict_with(&state, traj.control(t), &mut next, &mut work);
        if next.iter().any(|v| !v.is_finite()) {
            break;
        }
        std::mem::swap(&mut state, &mut next);
        out.push(state[..n].to_vec());
    }
    (out, start)
}

/// State and control trajectories against time, with the goal and bounds drawn.
fn trajectory_charts(
    r: &Rollout,
    dt: f64,
    goal: Option<&[f64]>,
    bounds: &[(String, f64, f64)],
) -> Vec<String> {
    let n = r.state_names.len();
    let m = r.control_names.len();
    let steps = r.states.len() / n.max(1);
    let mut charts = Vec::new();
    for (j, name) in r.state_names.iter().enumerate() {
        let pts: Vec<(f64, f64)> = (0..steps)
            .map(|t| (t as f64 * dt, r.states[t * n + j]))
            .collect();
        let span = (0.0, steps.saturating_sub(1) as f64 * dt);
        let mut c = Chart::new(name, "time (s)", name).with(Series::line("state", pts, colour(0)));
        if let Some(g) = goal.and_then(|g| g.get(j)) {
            c = c.with(Series::line("goal", vec![(span.0, *g), (span.1, *g)], colour(2)).dashed());
        }
        for (b, lo, hi) in bounds.iter().filter(|(b, _, _)| b == name) {
            let _ = b;
            c = c
                .with(Series::line("bound", vec![(span.0, *lo), (span.1, *lo)], colour(3)).dashed())
                .with(Series::line("", vec![(span.0, *hi), (span.1, *hi)], colour(3)).dashed());
        }
        let mut c = c.size(420, 260);
        c.log_y = Some(false);
        charts.push(c.svg());
    }
    for (j, name) in r.control_names.iter().enumerate() {
        let pts: Vec<(f64, f64)> = (0..r.controls.len() / m.max(1))
            .map(|t| (t as f64 * dt, r.controls[t * m + j]))
            .collect();
        let mut c = Chart::new(format!("control {name}"), "time (s)", name)
            .with(Series::line("control", pts, colour(1)))
            .size(420, 260);
        c.log_y = Some(false);
        charts.push(c.svg());
    }
    charts
}

pub fn control_run(dir: &Path, registry: &Registry) -> Result<String> {
    let mut trials: Vec<ControlTrialRecord> = read_records(&dir.join("trials.jsonl"))?;
    trials.sort_by_key(|t| t.id);
    let mut sections = Vec::new();
    let surrogate = best_so_far(trials.iter().map(|t| t.score));
    let truth = best_so_far(trials.iter().map(|t| t.true_score));
    let chart = Chart::new("Best score so far", "trial", "task score (lower is better)")
        .with(Series::line("surrogate", curve_points(&surrogate), colour(0)).bold())
        .with(Series::line(
            "true dynamics (logged)",
            curve_points(&truth),
            colour(1),
        ));
    let pairs: Vec<(f64, f64)> = trials
        .iter()
        .filter_map(|t| Some((t.score?, t.true_score?)))
        .collect();
    let scatter = Chart::new(
        "Surrogate against true score",
        "surrogate score",
        "true-dynamics score",
    )
    .with(Series::points("trials", pairs, colour(4)));
    sections.push((
        "Tuning".to_string(),
        format!(
            "<p>{} trials.</p>{}",
            trials.len(),
            figures(&[chart.svg(), scatter.svg()])
        ),
    ));
    let inc_path = dir.join("incumbent.json");
    if inc_path.exists() {
        let inc: ControlIncumbent = read_json(&inc_path)?;
        sections.push((
            "Incumbent".to_string(),
            format!(
                "<p>Trial {} ({} + {}): surrogate score {:.4}, true-dynamics score {}.</p>{}",
                inc.trial,
                escape(&inc.model),
                escape(&inc.optimizer),
                inc.score,
                num(inc.true_score, 4),
                config_table(&inc.config)
            ),
        ));
        let path = dir.join(&inc.controller);
        sections.push((
            "Closed loop on the true dynamics".to_string(),
            episode(&path, registry)?,
        ));
    }
    Ok(page(
        "Control tuning report",
        &escape(&dir.display().to_string()),
        &sections,
    ))
}

/// One episode of a controller file on its benchmark's true dynamics, drawn.
fn episode(path: &Path, registry: &Registry) -> Result<String> {
    let file = ControllerFile::read(path)?;
    let bench = registry.benchmark(&file.benchmark)?;
    let dt = bench.simulator()?.system().dt;
    let mut built = file.build(registry, bench.clone(), path)?;
    let r = built.run_on(bench.as_ref(), &bench.task())?;
    let goal = match &file.cost.goal {
        Some(Weights::List(g)) => Some(g.clone()),
        _ => None,
    };
    let bounds: Vec<(String, f64, f64)> = file
        .state_bounds
        .iter()
        .map(|b| (b.state.clone(), b.lower, b.upper))
        .collect();
    Ok(format!(
        "<p>Score <b>{:.4}</b>: the episode {}.</p>{}",
        r.penalised_score(),
        r.termination,
        figures(&trajectory_charts(&r, dt, goal.as_deref(), &bounds))
    ))
}

pub fn control_eval(path: &Path) -> Result<String> {
    let data: Dataset = read_npz(path)?;
    let scores: Vec<f64> = data
        .provenance
        .extra
        .get("scores")
        .and_then(|s| serde_json::from_value(s.clone()).ok())
        .unwrap_or_default();
    let system = data.system().clone();
    let mut sections = Vec::new();
    for (i, t) in data.trajectories().iter().enumerate() {
        let r = Rollout {
            state_names: system.state_names.clone(),
            control_names: system.control_names.clone(),
            states: t.states.clone(),
            controls: t.controls.clone(),
            score: scores.get(i).copied().unwrap_or(f64::NAN),
            termination: closed_loop::Termination::Steps,
            solve_seconds: Vec::new(),
            fallbacks: Vec::new(),
        };
        sections.push((
            format!("Episode {i}"),
            format!(
                "<p>Score <b>{}</b>.</p>{}",
                num(scores.get(i).copied(), 4),
                figures(&trajectory_charts(&r, system.dt, None, &[]))
            ),
        ));
    }
    Ok(page(
        "Closed-loop evaluation",
        &format!(
            "{} · {}",
            escape(&path.display().to_string()),
            escape(data.provenance.generator.as_deref().unwrap_or(""))
        ),
        &sections,
    ))
}

pub fn experiment(dir: &Path) -> Result<String> {
    let manifest = read_manifest(dir)?;
    let summary: Summary = read_json(&dir.join("results.json")).map_err(|_| {
        Error::invalid(
            dir.display().to_string(),
            "results.json",
            "missing: the experiment has not finished a cell yet",
        )
    })?;
    let spec = &manifest.spec;
    let mut sections = Vec::new();
    for metric in [Metric::TestRmse, Metric::TaskScore] {
        let metric_rows: Vec<&Row> = summary.rows.iter().filter(|r| r.metric == metric).collect();
        if metric_rows.is_empty() {
            continue;
        }
        let rows: Vec<Vec<String>> = metric_rows
            .iter()
            .map(|r| {
                let p = match (r.p_value, r.significant) {
                    (Some(p), Some(true)) => format!("<span class=\"good\">{p:.3}</span>"),
                    (Some(p), _) => format!("{p:.3}"),
                    _ => "—".into(),
                };
                let failed = r
                    .failed
                    .iter()
                    .map(|f| format!("seed {}: {}", f.seed, escape(&f.reason)))
                    .collect::<Vec<_>>()
                    .join("<br>");
                vec![
                    escape(&r.dataset),
                    escape(&r.method),
                    r.seeds.len().to_string(),
                    match (r.mean, r.std) {
                        (Some(m), Some(s)) => format!("{m:.4} ± {s:.4}"),
                        _ => "—".into(),
                    },
                    r.gain_percent.map_or("—".into(), |g| format!("{g:+.2}")),
                    p,
                    num(r.median_at(10), 4),
                    num(r.median_curve.last().copied().flatten(), 4),
                    if failed.is_empty() {
                        String::new()
                    } else {
                        format!(
                            "<span class=\"fail\">{} failed</span><br>{failed}",
                            r.failed.len()
                        )
                    },
                ]
            })
            .collect();
        let (title, what, baseline, curve_label) = match metric {
            Metric::TestRmse => (
                "Test RMSE",
                "Test RMSE of each incumbent (refitted on training and validation data)",
                summary.baseline.clone().unwrap_or_default(),
                "best validation RMSE so far",
            ),
            Metric::TaskScore => (
                "Tuned controllers",
                "Control methods: each incumbent controller's task score on the true dynamics \
                 (lower is better)",
                summary.control_baseline.clone().unwrap_or_default(),
                "incumbent's task score",
            ),
        };
        sections.push((
            title.to_string(),
            format!(
                "<p>{}</p><p>{} of {} cells finished. {what}, mean ± std over seeds; gain and \
                 Welch's two-sided p-value against {} (in green: p &lt; α = {}). Median {} at \
                 trial 10 and at the end.</p>{}",
                escape(&spec.note),
                summary.cells_done,
                summary.cells_total,
                escape(&baseline),
                summary.alpha,
                curve_label,
                table(
                    &[
                        "dataset",
                        "method",
                        "seeds",
                        metric.label(),
                        "gain %",
                        "p",
                        "median best @10",
                        "median best @end",
                        "failed"
                    ],
                    &rows
                )
            ),
        ));
        let mut charts = Vec::new();
        for d in &spec.datasets {
            let here: Vec<&&Row> = metric_rows
                .iter()
                .filter(|r| r.dataset == d.name())
                .collect();
            if here.is_empty() {
                continue;
            }
            let mut c = Chart::new(d.name(), "trial", curve_label);
            // The y axis from the third trial on: a first trial far above the rest (a
            // diverging model) would flatten every curve.
            if metric == Metric::TestRmse {
                let after_start = here
                    .iter()
                    .flat_map(|r| r.curves.iter().flat_map(|c| c.iter().skip(2).flatten()))
                    .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
                if after_start.is_finite() && after_start > 0.0 {
                    c = c.clip_y(after_start * 1.25);
                }
            }
            for row in here {
                // A method keeps its colour on every dataset.
                let k = spec
                    .methods
                    .iter()
                    .position(|x| x.name == row.method)
                    .unwrap_or(0);
                for curve in &row.curves {
                    c = c.with(Series::line("", curve_points(curve), colour(k)).faint());
                }
                c = c.with(
                    Series::line(&row.method, curve_points(&row.median_curve), colour(k)).bold(),
                );
            }
            charts.push(c.size(560, 340).svg());
        }
        sections.push((
            match metric {
                Metric::TestRmse => "Tuning curves".to_string(),
                Metric::TaskScore => "Control tuning curves".to_string(),
            },
            format!(
                "<p>{} against the trial: the median over seeds in bold, each seed faint.</p>{}",
                match metric {
                    Metric::TestRmse => "Best validation RMSE so far",
                    Metric::TaskScore =>
                        "The task score on the true dynamics of the incumbent so far (BO's pick)",
                },
                figures(&charts)
            ),
        ));
    }
    if !summary.control.is_empty() {
        let rows: Vec<Vec<String>> = summary
            .control
            .iter()
            .map(|c| {
                vec![
                    escape(&c.dataset),
                    escape(&c.benchmark),
                    escape(&c.method),
                    c.seeds.len().to_string(),
                    match (c.mean, c.std) {
                        (Some(m), Some(s)) => format!("{m:.3} ± {s:.3}"),
                        _ => "—".into(),
                    },
                    c.scores
                        .iter()
                        .map(|s| format!("{s:.3}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    c.failed
                        .iter()
                        .map(|f| format!("seed {}: {}", f.seed, escape(&f.reason)))
                        .collect::<Vec<_>>()
                        .join("<br>"),
                ]
            })
            .collect();
        sections.push((
            "Control".to_string(),
            format!(
                "<p>Each tuned model with the fixed controller, scored on the true dynamics \
                 (lower is better; the paper reports 8.40 / 7.71 / 7.16 for sizes 0 / 5 / 10).</p>{}",
                table(
                    &["dataset", "benchmark", "method", "seeds", "score", "per seed", "failed"],
                    &rows
                )
            ),
        ));
    }
    let mut cells = Vec::new();
    for (key, _) in spec.cells() {
        let f = cell_dir(dir, &key).join("cell.json");
        if let Ok(c) = read_json::<CellResult>(&f) {
            cells.push(vec![
                escape(&c.dataset),
                escape(&c.method),
                c.seed.to_string(),
                format!("{:?}", c.status).to_lowercase(),
                num(c.validation_rmse, 5),
                num(c.test_rmse, 5),
                num(c.task_score, 3),
                escape(c.class.as_deref().unwrap_or("")),
                format!("{} ({} failed)", c.trials, c.failed_trials),
                escape(&c.reason),
            ]);
        }
    }
    sections.push((
        "Cells".to_string(),
        table(
            &[
                "dataset",
                "method",
                "seed",
                "status",
                "validation RMSE",
                "test RMSE",
                "task score",
                "class",
                "trials",
                "reason",
            ],
            &cells,
        ),
    ));
    Ok(page(
        &format!("Experiment {}", spec.name),
        &escape(&dir.display().to_string()),
        &sections,
    ))
}

pub fn meta(dir: &Path) -> Result<String> {
    let matrix_path = dir.join("matrix.csv");
    if !matrix_path.exists() {
        return Err(Error::invalid(
            dir.display().to_string(),
            "matrix.csv",
            "missing: the META directory has no performance matrix yet (`meta run` writes it)",
        ));
    }
    let matrix = PerformanceMatrix::read_csv(&matrix_path, CsvOptions { allow_failed: true })?;
    let norm = matrix.normalise(FailedCells::WorstInRow)?;
    let rows: Vec<String> = norm.datasets().to_vec();
    let cols: Vec<String> = norm.candidates().to_vec();
    let raw = (0..matrix.n_datasets()).map(|d| matrix.row(d).to_vec());
    let values: Vec<Vec<f64>> = raw
        .zip(0..norm.n_datasets())
        .map(|(raw_row, d)| {
            norm.row(d)
                .iter()
                .zip(raw_row)
                .map(|(v, r)| if r.is_finite() { *v } else { f64::NAN })
                .collect()
        })
        .collect();
    let heat = heat_map(
        "Normalised matrix: 0 is the row's best candidate, 1 its worst (grey: failed)",
        &rows,
        &cols,
        &values,
    );
    let greedy = norm.greedy(&GreedyOptions::new(cols.len(), 0));
    let in_sample: Vec<(f64, f64)> = greedy
        .objectives
        .iter()
        .enumerate()
        .map(|(i, v)| ((i + 1) as f64, *v))
        .collect();
    let mut chart = Chart::new(
        "Greedy objective against portfolio size",
        "portfolio size",
        "mean normalised loss",
    )
    .with(Series::line("in-sample", in_sample, colour(0)).bold());
    let loo_path = dir.join("loo.json");
    let mut loo_note = "Leave-one-out: run `mpcfolio meta evaluate` to add it.".to_string();
    if loo_path.exists() {
        let loo: mpcfolio_core::meta::loo::LeaveOneOut = read_json(&loo_path)?;
        let pts: Vec<(f64, f64)> = loo
            .mean
            .iter()
            .enumerate()
            .map(|(i, v)| ((i + 1) as f64, *v))
            .collect();
        chart = chart.with(Series::line("leave-one-out (mean)", pts, colour(1)).bold());
        loo_note = format!(
            "Leave-one-out over {} datasets: each dataset's loss with the portfolio built \
             without its row and its own candidate.",
            loo.held_out.len()
        );
    }
    chart.log_y = Some(false);
    let order: Vec<String> = greedy.order.iter().map(|&c| escape(&cols[c])).collect();
    Ok(page(
        "Meta-learning report",
        &escape(&dir.display().to_string()),
        &[
            (
                "Performance matrix".to_string(),
                format!(
                    "<p>{} datasets × {} candidates.</p>{heat}",
                    rows.len(),
                    cols.len()
                ),
            ),
            (
                "Portfolio".to_string(),
                format!(
                    "<p>Greedy order: {}. {}</p>{}",
                    order.join(", "),
                    escape(&loo_note),
                    chart.svg()
                ),
            ),
        ],
    ))
}
