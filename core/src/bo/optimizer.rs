//! The ask/tell optimiser: SMAC-style Bayesian optimisation over a configuration space.
//!
//! One proposal, in order of precedence:
//! 1. the next member of the initial design not yet evaluated (Sobol, random, the default
//!    configuration, or an explicit list such as a portfolio: exactly its members, in order);
//! 2. with probability `random_fraction` (SMAC's `ProbabilityRandomDesign`, 0.2), or while no
//!    trial has succeeded, a random configuration;
//! 3. otherwise the maximiser of the acquisition function (LogEI on a random forest fitted to
//!    SMAC's log-scaled costs) over a random sample plus local searches started from the best
//!    observed configurations and the best random candidates.
//!
//! No proposal repeats an evaluated or pending configuration. Failed trials enter the surrogate
//! at the worst observed cost (or a penalty above it), never at a sentinel.
//!
//! **Batches** (`ask_batch`, parallel workers): constant liar. While a proposal is pending, the
//! surrogate sees it at the mean of the observed (transformed) costs, which lowers EI around it
//! without pretending it is good or bad, so the next proposal in the batch looks elsewhere.
//!
//! **Determinism**: the k-th proposal draws from its own stream `rng::stream(seed, k)`, so a run
//! rebuilt from its log (the `opt` commands restart in a new process for every call) continues
//! exactly as an uninterrupted one would.

use super::acquisition::Acquisition;
use super::costs::{impute_failed_costs, FailurePenalty, LogScaledCosts};
use super::design::sobol_points;
use super::forest::{FeatureKind, ForestOptions, RandomForest};
use super::{Rows, Surrogate};
use crate::rng::{self, Rng};
use crate::space::{ColumnKind, ConfigSpace, Configuration, NeighbourhoodOptions};
use crate::{Error, Result};
use rand::seq::SliceRandom;
use rand::{Rng as _, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

const CONTEXT: &str = "optimiser";

/// Random draws without a new configuration after which a space counts as used up.
const EXHAUSTION_DRAWS: usize = 10_000;

/// Random acquisition candidates per parallel chunk.
const RANDOM_CHUNK: usize = 1024;

/// How a trial ended. Only `Success` carries a cost the surrogate uses as is.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Serialize,
    Deserialize,
    strum::EnumString,
    strum::Display,
    strum::IntoStaticStr,
    strum::VariantNames,
)]
#[strum(serialize_all = "snake_case")]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Success,
    Crashed,
    Timeout,
    /// The configuration could not be evaluated (e.g. a plugin refused it).
    Invalid,
}

/// Where a proposal came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Origin {
    Initial,
    Random,
    Acquisition,
    /// Told without being asked (a warm start from an earlier run).
    Known,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum InitialDesign {
    /// Scrambled Sobol points mapped into the space.
    Sobol {
        n: usize,
    },
    Random {
        n: usize,
    },
    /// Only the default configuration.
    Default,
    /// Exactly these configurations, in order (a portfolio).
    List {
        configurations: Vec<Configuration>,
    },
}

impl InitialDesign {
    /// A portfolio's members as the design. When fewer of them fit the space than the
    /// `requested` portfolio size (members of classes the run did not choose), the design is
    /// topped up with the points of `cold` (the design the run would have without a portfolio)
    /// to min(`requested`, its size): one fitting member must not leave a one-point design.
    pub fn portfolio(
        members: Vec<Configuration>,
        requested: usize,
        cold: InitialDesign,
        space: &ConfigSpace,
        seed: u64,
    ) -> Result<InitialDesign> {
        if members.len() >= requested {
            return Ok(InitialDesign::List {
                configurations: members,
            });
        }
        let cold = initial_configurations(space, &Settings::new(seed, cold))?;
        let target = cold.len().min(requested);
        let mut configurations = members;
        for c in cold {
            if configurations.len() >= target {
                break;
            }
            if !configurations.contains(&c) {
                configurations.push(c);
            }
        }
        Ok(InitialDesign::List { configurations })
    }

    /// SMAC's rule for Sobol: min(10·#hyperparameters, ⌊0.25·budget⌋), at least one.
    pub fn smac_sobol(space: &ConfigSpace, budget: usize) -> Self {
        InitialDesign::Sobol {
            n: (10 * space.len()).min(budget / 4).max(1),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub seed: u64,
    pub initial_design: InitialDesign,
    /// Probability that a BO proposal is a random configuration instead.
    pub random_fraction: f64,
    /// Random configurations scored by the acquisition function per proposal.
    pub random_candidates: usize,
    /// Local searches start from this many best observed configurations (SMAC's 10)…
    pub local_search_starts: usize,
    /// …and from this many of the best random candidates.
    pub random_local_search_starts: usize,
    /// Steps without improvement tolerated on a plateau before a local search stops.
    pub plateau_steps: usize,
    /// Upper bound on the steps of one local search.
    pub max_local_steps: usize,
    pub forest: ForestOptions,
    pub acquisition: Acquisition,
    pub failure_penalty: FailurePenalty,
}

impl Settings {
    /// SMAC's HPO-facade choices with our initial-design size rule.
    pub fn new(seed: u64, initial_design: InitialDesign) -> Self {
        Settings {
            seed,
            initial_design,
            random_fraction: 0.2,
            random_candidates: 5000,
            local_search_starts: 10,
            random_local_search_starts: 3,
            plateau_steps: 10,
            max_local_steps: 50,
            forest: ForestOptions::default(),
            acquisition: Acquisition::default(),
            failure_penalty: FailurePenalty::WorstObserved,
        }
    }

    fn check(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.random_fraction) {
            return Err(Error::invalid(
                CONTEXT,
                "random_fraction",
                format!("must lie in [0, 1], got {}", self.random_fraction),
            ));
        }
        if self.random_candidates == 0 {
            return Err(Error::invalid(
                CONTEXT,
                "random_candidates",
                "must be at least 1",
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub id: u64,
    pub config: Configuration,
    pub origin: Origin,
    /// `None` while pending.
    pub status: Option<Status>,
    pub cost: Option<f64>,
}

impl Trial {
    pub fn is_pending(&self) -> bool {
        self.status.is_none()
    }

    /// The cost of a successful trial.
    pub fn success_cost(&self) -> Option<f64> {
        match self.status {
            Some(Status::Success) => self.cost,
            _ => None,
        }
    }
}

pub struct BoOptimizer {
    space: ConfigSpace,
    settings: Settings,
    kinds: Vec<FeatureKind>,
    /// Every trial, in id order (ids are indices).
    trials: Vec<Trial>,
    vectors: Vec<Vec<f64>>,
    seen: HashSet<Vec<u64>>,
    initial: Vec<Configuration>,
    initial_cursor: usize,
    /// Proposals made so far: the index of the next proposal's random stream.
    proposals: u64,
}

/// Surrogate inputs: flat rows `x`, log-scaled responses `y`, and the incumbent's response.
struct TrainingSet {
    x: Vec<f64>,
    y: Vec<f64>,
    eta: f64,
}

/// A vector's identity: bit patterns with one NaN, so equal configurations collide.
fn key(vector: &[f64]) -> Vec<u64> {
    vector
        .iter()
        .map(|v| if v.is_nan() { u64::MAX } else { v.to_bits() })
        .collect()
}

impl BoOptimizer {
    pub fn new(space: ConfigSpace, settings: Settings) -> Result<Self> {
        settings.check()?;
        if space.is_empty() {
            return Err(Error::invalid(CONTEXT, "space", "has no hyperparameters"));
        }
        let kinds = space
            .column_kinds()
            .iter()
            .map(|k| match *k {
                ColumnKind::Continuous { .. } => FeatureKind::Continuous,
                ColumnKind::Categorical { choices } => FeatureKind::Categorical { choices },
            })
            .collect();
        let initial = initial_configurations(&space, &settings)?;
        Ok(BoOptimizer {
            space,
            settings,
            kinds,
            trials: Vec::new(),
            vectors: Vec::new(),
            seen: HashSet::new(),
            initial,
            initial_cursor: 0,
            proposals: 0,
        })
    }

    pub fn space(&self) -> &ConfigSpace {
        &self.space
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    pub fn trials(&self) -> &[Trial] {
        &self.trials
    }

    /// The successful trial with the lowest cost (the earliest among equals).
    pub fn incumbent(&self) -> Option<&Trial> {
        self.trials
            .iter()
            .filter_map(|t| t.success_cost().map(|c| (t, c)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(t, _)| t)
    }

    /// The initial design's configurations, in order.
    pub fn initial_design(&self) -> &[Configuration] {
        &self.initial
    }

    pub fn proposals_made(&self) -> u64 {
        self.proposals
    }

    /// The next configuration to evaluate, registered as pending. An error when the space has
    /// no unevaluated configuration left (see `try_ask`).
    pub fn ask(&mut self) -> Result<Trial> {
        self.try_ask()?.ok_or_else(|| {
            Error::invalid(
                CONTEXT,
                "space",
                format!(
                    "no unevaluated configuration found after {EXHAUSTION_DRAWS} draws ({} evaluated): the space may be exhausted",
                    self.trials.len()
                ),
            )
        })
    }

    /// As `ask`, but `None` when no unevaluated configuration can be found (a small discrete
    /// space that is used up), so a tuner can stop early.
    pub fn try_ask(&mut self) -> Result<Option<Trial>> {
        let mut rng = rng::stream(self.settings.seed, self.proposals);
        // Initial-design members keep their exact values (a portfolio's 0.01 stays 0.01, not
        // its round trip through the log-scaled encoding).
        if let Some((config, vector)) = self.next_initial() {
            self.proposals += 1;
            return Ok(Some(self.push(config, vector, Origin::Initial, None, None)));
        }
        let any_success = self.trials.iter().any(|t| t.success_cost().is_some());
        let random = !any_success || rng.random_bool(self.settings.random_fraction);
        let acquired = if random {
            None
        } else {
            self.maximise_acquisition(&mut rng)?
        };
        let (vector, origin) = match acquired {
            Some(v) => (v, Origin::Acquisition),
            None => match self.random_unseen(&mut rng) {
                Some(v) => (v, Origin::Random),
                None => return Ok(None),
            },
        };
        self.proposals += 1;
        let config = self.space.from_vector(&vector)?;
        // The canonical encoding (ints on their grid) identifies the configuration.
        let vector = self.space.to_vector(&config)?;
        Ok(Some(self.push(config, vector, origin, None, None)))
    }

    /// `k` proposals at once for parallel workers (constant liar; see the module docs).
    pub fn ask_batch(&mut self, k: usize) -> Result<Vec<Trial>> {
        (0..k).map(|_| self.ask()).collect()
    }

    /// Records the result of a pending trial.
    pub fn tell(&mut self, id: u64, status: Status, cost: Option<f64>) -> Result<()> {
        let cost = check_outcome(status, cost, id)?;
        let trial = self.trials.get_mut(id as usize).ok_or_else(|| {
            Error::invalid(CONTEXT, format!("trial {id}"), "no such trial was asked")
        })?;
        if let Some(old) = trial.status {
            return Err(Error::invalid(
                CONTEXT,
                format!("trial {id}"),
                format!(
                    "was already told ({}{})",
                    format!("{old:?}").to_lowercase(),
                    trial.cost.map_or(String::new(), |c| format!(
                        ", cost {}",
                        crate::number::short(c)
                    ))
                ),
            ));
        }
        trial.status = Some(status);
        trial.cost = cost;
        Ok(())
    }

    /// Records a result that was not asked for (a warm start); returns its trial id.
    pub fn tell_known(
        &mut self,
        config: &Configuration,
        status: Status,
        cost: Option<f64>,
    ) -> Result<u64> {
        let config = self.space.canonical(config)?;
        let vector = self.space.to_vector(&config)?;
        let id = self.trials.len() as u64;
        let cost = check_outcome(status, cost, id)?;
        if self.seen.contains(&key(&vector)) {
            return Err(Error::invalid(
                CONTEXT,
                "configuration",
                format!("{config} was already evaluated or is pending"),
            ));
        }
        Ok(self
            .push(config, vector, Origin::Known, Some(status), cost)
            .id)
    }

    /// Re-registers a proposal read back from a run's log: the same id, configuration and
    /// origin, without drawing anything.
    pub fn restore_proposal(
        &mut self,
        id: u64,
        config: &Configuration,
        origin: Origin,
    ) -> Result<()> {
        if id != self.trials.len() as u64 {
            return Err(Error::invalid(
                CONTEXT,
                format!("trial {id}"),
                format!("out of order: expected trial {}", self.trials.len()),
            ));
        }
        let config = self.space.canonical(config)?;
        let vector = self.space.to_vector(&config)?;
        if origin == Origin::Initial {
            self.initial_cursor = self.initial_cursor.max(
                self.initial
                    .iter()
                    .position(|c| *c == config)
                    .map_or(self.initial_cursor, |p| p + 1),
            );
        }
        if origin != Origin::Known {
            self.proposals += 1;
        }
        self.push(config, vector, origin, None, None);
        Ok(())
    }

    fn push(
        &mut self,
        config: Configuration,
        vector: Vec<f64>,
        origin: Origin,
        status: Option<Status>,
        cost: Option<f64>,
    ) -> Trial {
        let trial = Trial {
            id: self.trials.len() as u64,
            config,
            origin,
            status,
            cost,
        };
        self.seen.insert(key(&vector));
        self.vectors.push(vector);
        self.trials.push(trial.clone());
        trial
    }

    fn next_initial(&mut self) -> Option<(Configuration, Vec<f64>)> {
        while self.initial_cursor < self.initial.len() {
            let config = self.initial[self.initial_cursor].clone();
            self.initial_cursor += 1;
            let vector = self
                .space
                .to_vector(&config)
                .expect("initial designs are valid");
            if !self.seen.contains(&key(&vector)) {
                return Some((config, vector));
            }
        }
        None
    }

    fn random_unseen(&self, rng: &mut Rng) -> Option<Vec<f64>> {
        // Small discrete spaces run out: give up after many draws.
        (0..EXHAUSTION_DRAWS)
            .map(|_| self.space.sample_vector(rng))
            .find(|v| !self.seen.contains(&key(v)))
    }

    /// Training rows and SMAC log-scaled responses; pending trials enter at the liar value.
    fn training_set(&self) -> Result<Option<TrainingSet>> {
        let finished: Vec<usize> = (0..self.trials.len())
            .filter(|&i| !self.trials[i].is_pending())
            .collect();
        let costs: Vec<Option<f64>> = finished
            .iter()
            .map(|&i| self.trials[i].success_cost())
            .collect();
        let Some(imputed) = impute_failed_costs(&costs, self.settings.failure_penalty) else {
            return Ok(None);
        };
        let scaler = LogScaledCosts::fit(&imputed)?;
        let mut y = scaler.transform_all(&imputed);
        let eta = finished
            .iter()
            .zip(&y)
            .filter(|(&i, _)| self.trials[i].success_cost().is_some())
            .map(|(_, &y)| y)
            .fold(f64::INFINITY, f64::min);
        let lie = y.iter().sum::<f64>() / y.len() as f64;
        let d = self.space.len();
        let mut x = Vec::with_capacity(self.trials.len() * d);
        for &i in &finished {
            x.extend_from_slice(&self.vectors[i]);
        }
        for (i, t) in self.trials.iter().enumerate() {
            if t.is_pending() {
                x.extend_from_slice(&self.vectors[i]);
                y.push(lie);
            }
        }
        Ok(Some(TrainingSet { x, y, eta }))
    }

    /// The unevaluated candidate with the highest acquisition value, or `None` when the model
    /// cannot be fitted or every candidate has been evaluated.
    fn maximise_acquisition(&self, rng: &mut Rng) -> Result<Option<Vec<f64>>> {
        let Some(TrainingSet { x, y, eta }) = self.training_set()? else {
            return Ok(None);
        };
        let d = self.space.len();
        let mut forest = RandomForest::new(
            self.kinds.clone(),
            ForestOptions {
                seed: rng.random(),
                ..self.settings.forest.clone()
            },
        )?;
        forest.fit(Rows::flat(&x, d)?, &y)?;
        let acquisition = self.settings.acquisition;
        let score = |rows: &[f64]| -> Result<Vec<f64>> {
            let (mean, var) = forest.predict(Rows::flat(rows, d)?)?;
            // Rank by ln(acquisition): the plain value where it is comfortably representable
            // (cheap), the careful tail form only where it underflows, so far-off candidates
            // still order by their (tiny) improvement.
            Ok(mean
                .iter()
                .zip(&var)
                .map(|(&m, &v)| {
                    let value = acquisition.value(m, v, eta);
                    if value > 1e-250 {
                        value.ln()
                    } else {
                        acquisition.ln_value(m, v, eta)
                    }
                })
                .collect())
        };

        // Random candidates, drawn and scored in chunks on all cores. Each chunk has its own
        // seed from this proposal's stream, so the result does not depend on the thread count.
        let n_random = self.settings.random_candidates;
        let chunks = n_random.div_ceil(RANDOM_CHUNK);
        let seeds: Vec<u64> = (0..chunks).map(|_| rng.random()).collect();
        let random: Vec<(Vec<f64>, Vec<f64>)> = seeds
            .par_iter()
            .enumerate()
            .map(|(c, &seed)| {
                let mut chunk_rng = Rng::seed_from_u64(seed);
                let count = RANDOM_CHUNK.min(n_random - c * RANDOM_CHUNK);
                let mut rows = Vec::with_capacity(count * d);
                for _ in 0..count {
                    rows.extend(self.space.sample_vector(&mut chunk_rng));
                }
                let scores = score(&rows)?;
                Ok((rows, scores))
            })
            .collect::<Result<_>>()?;

        // Local search from the best observed configurations and the best random candidates.
        let mut starts: Vec<Vec<f64>> = {
            let mut observed: Vec<(f64, usize)> = self
                .trials
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.success_cost().map(|c| (c, i)))
                .collect();
            observed.sort_by(|a, b| a.0.total_cmp(&b.0));
            observed
                .iter()
                .take(self.settings.local_search_starts)
                .map(|&(_, i)| self.vectors[i].clone())
                .collect()
        };
        let mut ranked: Vec<(f64, usize, usize)> = random
            .iter()
            .enumerate()
            .flat_map(|(c, (_, scores))| scores.iter().enumerate().map(move |(i, &s)| (s, c, i)))
            .collect();
        let k = self.settings.random_local_search_starts.min(ranked.len());
        if k > 0 {
            ranked.select_nth_unstable_by(k - 1, |a, b| b.0.total_cmp(&a.0));
            ranked[..k].sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
            starts.extend(
                ranked[..k]
                    .iter()
                    .map(|&(_, c, i)| random[c].0[i * d..(i + 1) * d].to_vec()),
            );
        }
        let start_seeds: Vec<u64> = starts.iter().map(|_| rng.random()).collect();
        let local: Vec<Vec<(f64, Vec<f64>)>> = starts
            .into_par_iter()
            .zip(start_seeds)
            .map(|(start, seed)| self.local_search(start, &mut Rng::seed_from_u64(seed), &score))
            .collect::<Result<_>>()?;

        // The best unevaluated candidate; ties go to the first found (local searches first).
        let mut best: Option<(f64, &[f64])> = None;
        let visited = local.iter().flatten().map(|(s, v)| (*s, v.as_slice()));
        let sampled = random
            .iter()
            .flat_map(|(rows, scores)| rows.chunks(d).zip(scores).map(|(v, &s)| (s, v)));
        for (s, v) in visited.chain(sampled) {
            if best.is_none_or(|(b, _)| s > b) && !self.seen.contains(&key(v)) {
                best = Some((s, v));
            }
        }
        Ok(best.map(|(_, v)| v.to_vec()))
    }

    /// First-improvement hill climbing on the acquisition function over one-exchange
    /// neighbourhoods (SMAC's local search), returning every point it visited with its value,
    /// so an evaluated optimum still leaves its best unevaluated neighbours as candidates.
    fn local_search(
        &self,
        start: Vec<f64>,
        rng: &mut Rng,
        score: &(dyn Fn(&[f64]) -> Result<Vec<f64>> + Sync),
    ) -> Result<Vec<(f64, Vec<f64>)>> {
        let d = self.space.len();
        let mut current_score = score(&start)?[0];
        let mut current = start;
        let mut visited = Vec::new();
        let mut plateau = 0;
        for _ in 0..self.settings.max_local_steps {
            let mut neighbours =
                self.space
                    .neighbour_vectors(&current, rng, NeighbourhoodOptions::default());
            if neighbours.is_empty() {
                break;
            }
            neighbours.shuffle(rng);
            let flat: Vec<f64> = neighbours.iter().flatten().copied().collect();
            let scores = score(&flat)?;
            debug_assert_eq!(flat.len(), scores.len() * d);
            let (best, &best_score) = scores
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .expect("non-empty neighbourhood");
            // Keep the best few neighbours as candidates too.
            let mut ranked: Vec<usize> = (0..scores.len()).collect();
            ranked.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
            for &i in ranked.iter().take(3) {
                visited.push((scores[i], neighbours[i].clone()));
            }
            if best_score > current_score {
                current = neighbours.swap_remove(best);
                current_score = best_score;
                plateau = 0;
            } else if best_score == current_score && plateau < self.settings.plateau_steps {
                current = neighbours.swap_remove(best);
                plateau += 1;
            } else {
                break;
            }
        }
        visited.push((current_score, current));
        Ok(visited)
    }
}

fn check_outcome(status: Status, cost: Option<f64>, id: u64) -> Result<Option<f64>> {
    match (status, cost) {
        (Status::Success, Some(c)) if c.is_finite() => Ok(Some(c)),
        (Status::Success, Some(c)) => Err(Error::invalid(
            CONTEXT,
            format!("trial {id}"),
            format!(
                "a successful trial needs a finite cost, got {c}; report it as crashed instead"
            ),
        )),
        (Status::Success, None) => Err(Error::invalid(
            CONTEXT,
            format!("trial {id}"),
            "a successful trial needs a cost",
        )),
        // A failed trial's cost, if any, is kept for the record only.
        (_, c) => Ok(c),
    }
}

pub(crate) fn initial_configurations(
    space: &ConfigSpace,
    settings: &Settings,
) -> Result<Vec<Configuration>> {
    Ok(match &settings.initial_design {
        InitialDesign::Default => vec![space.default_configuration()],
        InitialDesign::Random { n } => {
            let mut rng = rng::stream(settings.seed, u64::MAX);
            space.sample_n(&mut rng, *n)
        }
        InitialDesign::Sobol { n } => {
            // Like SMAC: points in the unit cube, mapped column by column, inactive columns
            // dropped; points that land on a forbidden combination are skipped.
            let points = sobol_points(*n, space.len(), settings.seed)?;
            points
                .iter()
                .filter_map(|p| space.vector_from_unit_point(p))
                .map(|v| space.from_vector(&v))
                .collect::<Result<_>>()?
        }
        InitialDesign::List { configurations } => configurations
            .iter()
            .enumerate()
            .map(|(i, c)| {
                space.canonical(c).map_err(|e| {
                    Error::invalid(CONTEXT, format!("initial design member {i}"), e.to_string())
                })
            })
            .collect::<Result<_>>()?,
    })
}

#[cfg(test)]
mod tests;
