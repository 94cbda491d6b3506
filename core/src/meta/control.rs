//! `meta control`: a control portfolio, the paper's meta-learning applied to controllers.
//!
//! 1. **Candidates.** Each benchmark × seed is tuned with the simulator as the controller's
//!    model ([`tune_control_on_simulator`]); its incumbent, normalised on its robot
//!    ([`ControlMember::normalise`]), is a candidate.
//! 2. **Matrix.** Every candidate is mapped onto every benchmark and run there for one episode,
//!    planned with that benchmark's simulator: a cell is that episode's objective, the task
//!    score + λ·progress. A candidate that does not map is a failed cell.
//! 3. **Greedy.** The portfolio is built from the matrix as the model portfolios are
//!    ([`Portfolio::build`]), once over every benchmark and once without each robot family
//!    (its rows and its own candidates), for the leave-one-out rule.
//!
//! META directory: `control-plan.json`; `data/<benchmark>.npz` (written by the caller: the
//! ranges and roles of normalisation); `candidates/<benchmark>-seed<s>/` and
//! `candidates.jsonl`; `matrix/<benchmark>/` (a simulator-planned run whose trials are the
//! cells, so a kill resumes cell by cell); `matrix.csv`; `control-portfolio.json`.

use crate::bo::optimizer::Status;
use crate::data::Dataset;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::Registry;
use crate::portfolio::{BuildOptions, Candidate, PerformanceMatrix, Portfolio};
use crate::tune::control_tuner::portfolio::{
    family, ControlMember, ControlPortfolio, RobotScales, Target, CONTROL_PORTFOLIO_FORMAT,
    CONTROL_PORTFOLIO_VERSION,
};
use crate::tune::control_tuner::{
    complete_member, control_space_with, select_optimizers, task_goal, tune_control_on_simulator,
    Event, Init, ModelPart, SimulatorTuningSpec, Transformers,
};
use crate::tune::store::{DirLock, JsonLog};
use crate::tune::worker::Executor;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const CONTROL_PLAN: &str = "control-plan.json";
pub const CONTROL_PLAN_FORMAT: &str = "mpcfolio-control-meta/1";
pub const CONTROL_PORTFOLIO_FILE: &str = "control-portfolio.json";
const CONTEXT: &str = "meta control";

/// What a control portfolio is built from. Fixed once written: a resumed build must ask the
/// same.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlMetaPlan {
    pub format: String,
    /// The matrix's rows, and the benchmarks tuned for candidates.
    pub benchmarks: Vec<String>,
    /// The robot families' base names (a variant belongs to the longest base it extends).
    pub families: Vec<String>,
    pub seeds: Vec<u64>,
    /// Trials of each candidate's tuning.
    pub iterations: usize,
    pub optimizers: Vec<String>,
    /// λ of the candidates' and the cells' objective.
    pub progress_weight: f64,
    pub plan_substeps: Option<usize>,
    /// The greedy portfolio's size.
    pub size: usize,
    /// How each benchmark's data (`data/<benchmark>.npz`) were generated: trajectories,
    /// steps, seed.
    pub data: (usize, usize, u64),
}

impl ControlMetaPlan {
    pub fn family_of<'a>(&'a self, benchmark: &'a str) -> &'a str {
        let bases: Vec<&str> = self.families.iter().map(String::as_str).collect();
        family(benchmark, &bases)
    }

    /// A simulator-planned tuning of `benchmark` under the plan's settings.
    fn tuning(
        &self,
        benchmark: &str,
        iterations: usize,
        init: Init,
        seed: u64,
        warm_start: Vec<serde_json::Value>,
    ) -> SimulatorTuningSpec {
        SimulatorTuningSpec {
            benchmark: benchmark.into(),
            iterations,
            optimizers: self.optimizers.clone(),
            init,
            seed,
            transformers: Transformers::default(),
            warm_start,
            progress_weight: self.progress_weight,
            plan_substeps: self.plan_substeps,
        }
    }

    /// Writes the plan, or checks that the one there is the same.
    pub fn write_or_check(&self, meta: &Path) -> Result<()> {
        let path = meta.join(CONTROL_PLAN);
        if path.exists() {
            let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
            let old: ControlMetaPlan = serde_json::from_str(&text)
                .map_err(|e| Error::invalid(path.display().to_string(), "plan", e.to_string()))?;
            if &old != self {
                return Err(Error::invalid(
                    path.display().to_string(),
                    "plan",
                    format!(
                        "this META directory was started with another plan ({}); resume it \
                         with the same arguments or use a new directory",
                        serde_json::to_string(&old).expect("serialises")
                    ),
                ));
            }
            return Ok(());
        }
        std::fs::create_dir_all(meta).map_err(|e| Error::io(meta, e))?;
        let text = serde_json::to_string_pretty(self).expect("serialises");
        write_atomic_bytes(&path, format!("{text}\n").as_bytes())
    }
}

/// A finished candidate tuning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ControlCandidate {
    pub benchmark: String,
    pub seed: u64,
    pub member: ControlMember,
    pub trials: usize,
    pub spent_s: f64,
}

/// Runs what is left of the build and writes the portfolio. `data` holds every benchmark's
/// dataset.
pub fn run_control_meta(
    meta: &Path,
    plan: &ControlMetaPlan,
    data: &BTreeMap<String, Dataset>,
    registry: &Registry,
    executor: &mut dyn Executor,
    progress: &mut dyn FnMut(Event),
) -> Result<ControlPortfolio> {
    if plan.benchmarks.is_empty() || plan.seeds.is_empty() || plan.iterations == 0 {
        return Err(Error::invalid(
            CONTEXT,
            "plan",
            "needs at least one benchmark, one seed and one iteration",
        ));
    }
    plan.write_or_check(meta)?;
    let _lock = DirLock::acquire(meta)?;
    let scales: BTreeMap<&str, RobotScales> = plan
        .benchmarks
        .iter()
        .map(|b| {
            let d = data.get(b).ok_or_else(|| {
                Error::invalid(CONTEXT, "data", format!("no dataset for benchmark {b}"))
            })?;
            Ok((
                b.as_str(),
                RobotScales::new(&registry.benchmark(b)?.task(), d),
            ))
        })
        .collect::<Result<_>>()?;

    // 1. Candidates.
    let (mut log, mut candidates): (JsonLog, Vec<ControlCandidate>) =
        JsonLog::open(&meta.join("candidates.jsonl"))?;
    for b in &plan.benchmarks {
        for &seed in &plan.seeds {
            if candidates
                .iter()
                .any(|c| &c.benchmark == b && c.seed == seed)
            {
                continue;
            }
            progress(Event::Stage(format!("candidate: {b}, seed {seed}")));
            let dir = meta.join("candidates").join(format!("{b}-seed{seed}"));
            let spec = plan.tuning(b, plan.iterations, Init::Sobol, seed, Vec::new());
            let summary = tune_control_on_simulator(
                &dir,
                dir.join("run.json").exists(),
                &spec,
                registry,
                executor,
                progress,
            )?;
            let system = registry.benchmark(b)?.simulator()?.system().clone();
            let mut member = ControlMember::normalise(
                &format!("{b}#{seed}"),
                b,
                plan.family_of(b),
                &summary.incumbent.config,
                &system,
                &scales[b.as_str()],
            )?;
            member.score = Some(summary.incumbent.score);
            let record = ControlCandidate {
                benchmark: b.clone(),
                seed,
                member,
                trials: summary.trials.len(),
                spent_s: summary.trials.iter().map(|t| t.wall_s).sum(),
            };
            log.append(&record)?;
            candidates.push(record);
        }
    }
    let members: Vec<ControlMember> = plan
        .benchmarks
        .iter()
        .flat_map(|b| plan.seeds.iter().map(move |s| (b, *s)))
        .filter_map(|(b, s)| {
            candidates
                .iter()
                .find(|c| &c.benchmark == b && c.seed == s)
                .map(|c| c.member.clone())
        })
        .collect();

    // 2. Matrix: one simulator-planned run per benchmark, its warm start the mapped members.
    let optimizers = select_optimizers(registry, &plan.optimizers)?;
    let mut rows = Vec::new();
    for b in &plan.benchmarks {
        let bench = registry.benchmark(b)?;
        let system = bench.simulator()?.system().clone();
        let space = control_space_with(
            ModelPart::Simulator,
            &system,
            &optimizers,
            &Transformers::default(),
            &task_goal(&bench.task(), system.n()),
        )?;
        let mapped: Vec<Option<serde_json::Value>> = members
            .iter()
            .map(|m| {
                m.map(&Target {
                    space: &space,
                    system: &system,
                    scales: &scales[b.as_str()],
                })
                .ok()
                .map(|(c, _)| c)
            })
            .collect();
        let warm: Vec<serde_json::Value> = mapped.iter().flatten().cloned().collect();
        let mut row = vec![f64::NAN; members.len()];
        if !warm.is_empty() {
            progress(Event::Stage(format!(
                "matrix: {} candidates on {b}",
                warm.len()
            )));
            let dir = meta.join("matrix").join(b);
            let spec = plan.tuning(b, warm.len(), Init::Default, plan.seeds[0], warm.clone());
            let summary = tune_control_on_simulator(
                &dir,
                dir.join("run.json").exists(),
                &spec,
                registry,
                executor,
                progress,
            )?;
            let mut k = 0;
            for (c, m) in mapped.iter().enumerate() {
                let Some(m) = m else { continue };
                let want = complete_member(&space, m)?;
                // Trials of a listed initial design carry their list position as id.
                let t = summary
                    .trials
                    .iter()
                    .find(|t| t.id == k as u64)
                    .filter(|t| t.config == want)
                    .ok_or_else(|| {
                        Error::invalid(
                            dir.display().to_string(),
                            format!("trial {k}"),
                            "is not the candidate it should be; remove the directory to rescore",
                        )
                    })?;
                if t.status == Status::Success {
                    row[c] = t.objective.or(t.score).unwrap_or(f64::NAN);
                }
                k += 1;
            }
        }
        rows.push(row);
    }
    let names: Vec<String> = members.iter().map(|m| m.name.clone()).collect();
    let mut csv = format!("benchmark,{}\n", names.join(","));
    for (b, row) in plan.benchmarks.iter().zip(&rows) {
        let cells: Vec<String> = row
            .iter()
            .map(|v| {
                if v.is_finite() {
                    format!("{v}")
                } else {
                    "failed".into()
                }
            })
            .collect();
        csv.push_str(&format!("{b},{}\n", cells.join(",")));
    }
    write_atomic_bytes(&meta.join("matrix.csv"), csv.as_bytes())?;

    // 3. Greedy, over everything and without each family.
    let build = |keep_row: &dyn Fn(&str) -> bool,
                 keep_member: &dyn Fn(&ControlMember) -> bool|
     -> Result<Option<Portfolio>> {
        let cols: Vec<usize> = (0..members.len())
            .filter(|&c| keep_member(&members[c]))
            .collect();
        let (datasets, sub): (Vec<String>, Vec<Vec<f64>>) = plan
            .benchmarks
            .iter()
            .zip(&rows)
            .filter(|(b, row)| keep_row(b) && cols.iter().any(|&c| row[c].is_finite()))
            .map(|(b, row)| (b.clone(), cols.iter().map(|&c| row[c]).collect()))
            .unzip();
        if datasets.is_empty() || cols.is_empty() {
            return Ok(None);
        }
        let candidates = cols.iter().map(|&c| Candidate::named(&names[c])).collect();
        let matrix = PerformanceMatrix::new(datasets, candidates, sub)?;
        Portfolio::build(&matrix, &BuildOptions::new(plan.size, plan.seeds[0])).map(Some)
    };
    let full = build(&|_| true, &|_| true)?
        .ok_or_else(|| Error::invalid(CONTEXT, "matrix", "no candidate scored on any benchmark"))?;
    let order = filled_order(&full, plan.size);
    let mut held_out = BTreeMap::new();
    for f in &plan.families {
        let without = build(&|b| plan.family_of(b) != f, &|m| &m.family != f)?;
        held_out.insert(
            f.clone(),
            without.map_or_else(Vec::new, |p| filled_order(&p, plan.size)),
        );
    }
    let portfolio = ControlPortfolio {
        format: CONTROL_PORTFOLIO_FORMAT.into(),
        version: CONTROL_PORTFOLIO_VERSION,
        benchmarks: plan.benchmarks.clone(),
        members,
        order,
        held_out,
        build: Some(full),
    };
    portfolio.write(&meta.join(CONTROL_PORTFOLIO_FILE))?;
    Ok(portfolio)
}

/// The greedy order, filled up to `size` once its objective reaches 0 (the reference stops
/// there): every further member costs a warm-start trial only, and a robot none of the rows
/// resembles gains from more starts. The rest follow by their mean normalised loss over the
/// rows, the generally good first.
fn filled_order(p: &Portfolio, size: usize) -> Vec<String> {
    let mut order: Vec<String> = p.members.iter().map(|m| m.name.clone()).collect();
    let rows = &p.provenance.normalised_matrix;
    let mut rest: Vec<(f64, &str)> = p
        .provenance
        .candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| !order.contains(&c.name))
        .map(|(c, cand)| {
            let mean = rows.iter().map(|r| r[c]).sum::<f64>() / rows.len().max(1) as f64;
            (mean, cand.name.as_str())
        })
        .collect();
    rest.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (_, name) in rest {
        if order.len() >= size {
            break;
        }
        order.push(name.to_string());
    }
    order
}
