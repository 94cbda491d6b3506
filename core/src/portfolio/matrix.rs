//! The performance matrix S[d, c] (rows = meta-training datasets, columns = candidate
//! configurations, raw scores, lower is better) and its per-row min–max normalisation.

use crate::{Error, Result};
use serde_json::Value;
use std::collections::HashSet;
use std::path::Path;

/// A candidate configuration: a name and, when known, its configuration as JSON.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Candidate {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<Value>,
}

impl Candidate {
    pub fn named(name: impl Into<String>) -> Self {
        Candidate {
            name: name.into(),
            config: None,
        }
    }
}

/// How failed cells (NaN, ±∞: the candidate crashed or timed out on that dataset) are scored
/// before normalisation. Reference §5.2: the row's worst value, or a penalty above it.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailedCells {
    /// The row's worst finite score: after normalisation a failure scores 1, like the worst run.
    #[default]
    WorstInRow,
    /// worst + fraction·(worst − best) (fraction·max(|worst|, 1) when the row's finite scores are
    /// all equal): a failure normalises to 1 and the worst finite score to 1/(1 + fraction).
    WorstPlus { fraction: f64 },
}

/// Options for [`PerformanceMatrix::read_csv`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CsvOptions {
    /// Accept failed cells — `failed`, `nan`, `inf`, `-inf`, `infinity` (any case) or an empty
    /// cell — and store them as failed (NaN), to be imputed by [`FailedCells`]. Off by default: a
    /// NaN or empty cell is far more often a broken file than a deliberate failure, so it is an
    /// error unless asked for.
    pub allow_failed: bool,
}

/// Raw scores with dataset and candidate names. Non-finite cells are failed runs.
#[derive(Clone, Debug, PartialEq)]
pub struct PerformanceMatrix {
    datasets: Vec<String>,
    candidates: Vec<Candidate>,
    /// Row-major, datasets × candidates; NaN marks a failed cell.
    scores: Vec<f64>,
}

/// A candidate dropped because its configuration equals an earlier one's.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Duplicate {
    pub name: String,
    pub duplicate_of: String,
}

fn check_names<'a>(
    context: &str,
    what: &str,
    names: impl IntoIterator<Item = &'a str>,
) -> Result<usize> {
    let mut seen = HashSet::new();
    for name in names {
        if name.is_empty() {
            return Err(Error::invalid(context, what, "empty name"));
        }
        if !seen.insert(name) {
            return Err(Error::invalid(
                context,
                what,
                format!("duplicate name `{name}`"),
            ));
        }
    }
    Ok(seen.len())
}

/// The indices of the items to keep, in order, and the duplicates dropped: an item whose
/// configuration equals an earlier kept one's (as JSON values, so `1` equals `1.0`) is a
/// duplicate of it; an item without a configuration is always kept.
pub fn first_of_each_config<'a>(
    items: impl IntoIterator<Item = (&'a str, Option<&'a Value>)>,
) -> (Vec<usize>, Vec<Duplicate>) {
    let mut kept: Vec<(usize, &str, Option<&Value>)> = Vec::new();
    let mut dropped = Vec::new();
    for (i, (name, config)) in items.into_iter().enumerate() {
        let earlier = config.and_then(|cfg| {
            kept.iter()
                .find(|(_, _, other)| other.is_some_and(|other| json_equal(cfg, other)))
        });
        match earlier {
            Some((_, first, _)) => dropped.push(Duplicate {
                name: name.to_string(),
                duplicate_of: first.to_string(),
            }),
            None => kept.push((i, name, config)),
        }
    }
    (kept.into_iter().map(|(i, _, _)| i).collect(), dropped)
}

impl PerformanceMatrix {
    /// Builds a matrix from rows of scores, one row per dataset, one value per candidate.
    /// Non-finite values are failed cells.
    pub fn new(
        datasets: Vec<String>,
        candidates: Vec<Candidate>,
        rows: Vec<Vec<f64>>,
    ) -> Result<Self> {
        const CONTEXT: &str = "performance matrix";
        if check_names(CONTEXT, "datasets", datasets.iter().map(String::as_str))? == 0 {
            return Err(Error::invalid(CONTEXT, "datasets", "no datasets"));
        }
        if check_names(
            CONTEXT,
            "candidates",
            candidates.iter().map(|c| c.name.as_str()),
        )? == 0
        {
            return Err(Error::invalid(CONTEXT, "candidates", "no candidates"));
        }
        if rows.len() != datasets.len() {
            return Err(Error::invalid(
                CONTEXT,
                "rows",
                format!("{} rows for {} datasets", rows.len(), datasets.len()),
            ));
        }
        let mut scores = Vec::with_capacity(datasets.len() * candidates.len());
        for (name, row) in datasets.iter().zip(&rows) {
            if row.len() != candidates.len() {
                return Err(Error::invalid(
                    CONTEXT,
                    format!("row `{name}`"),
                    format!("{} values for {} candidates", row.len(), candidates.len()),
                ));
            }
            scores.extend(
                row.iter()
                    .map(|&v| if v.is_finite() { v } else { f64::NAN }),
            );
        }
        Ok(PerformanceMatrix {
            datasets,
            candidates,
            scores,
        })
    }

    /// Reads a CSV file: header = a corner cell then candidate names; each row = a dataset name
    /// then one score per candidate. See [`PerformanceMatrix::parse_csv`].
    pub fn read_csv(path: &Path, options: CsvOptions) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        Self::parse_csv(file, &path.display().to_string(), options)
    }

    /// Parses CSV from a reader; `context` names the source in errors. Errors name the row,
    /// column and offending value: a non-numeric cell, a row with a different number of cells
    /// than the header (ragged), a row whose scores are all empty, a NaN/empty/failed cell unless
    /// [`CsvOptions::allow_failed`], duplicate or empty names.
    pub fn parse_csv(
        reader: impl std::io::Read,
        context: &str,
        options: CsvOptions,
    ) -> Result<Self> {
        let mut csv = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(reader);
        let mut records = csv.records();
        let header = match records.next() {
            None => return Err(Error::invalid(context, "header", "the file is empty")),
            Some(r) => r.map_err(|e| Error::invalid(context, "csv", e.to_string()))?,
        };
        let names: Vec<String> = header
            .iter()
            .skip(1)
            .map(|s| s.trim_start_matches('\u{feff}').to_string())
            .collect();
        if names.is_empty() {
            return Err(Error::invalid(
                context,
                "header",
                "no candidate columns (expected: corner cell, then one name per candidate)",
            ));
        }
        check_names(context, "header", names.iter().map(String::as_str))?;
        let mut datasets = Vec::new();
        let mut rows = Vec::new();
        for record in records {
            let record = record.map_err(|e| Error::invalid(context, "csv", e.to_string()))?;
            let line = record.position().map_or(0, |p| p.line());
            let dataset = record.get(0).unwrap_or("").to_string();
            let field = |what: &str| format!("line {line} ({what})");
            if dataset.is_empty() {
                return Err(Error::invalid(
                    context,
                    field("dataset name"),
                    "empty dataset name",
                ));
            }
            if record.len() != names.len() + 1 {
                return Err(Error::invalid(
                    context,
                    field(&format!("row `{dataset}`")),
                    format!(
                        "{} cells, but the header has {} (ragged row)",
                        record.len(),
                        names.len() + 1
                    ),
                ));
            }
            if record.iter().skip(1).all(str::is_empty) {
                return Err(Error::invalid(
                    context,
                    field(&format!("row `{dataset}`")),
                    "empty row: no scores",
                ));
            }
            let mut row = Vec::with_capacity(names.len());
            for (cell, candidate) in record.iter().skip(1).zip(&names) {
                let at = || field(&format!("row `{dataset}`, column `{candidate}`"));
                let lower = cell.to_ascii_lowercase();
                let failed_token = matches!(
                    lower.as_str(),
                    "" | "failed"
                        | "nan"
                        | "inf"
                        | "+inf"
                        | "-inf"
                        | "infinity"
                        | "+infinity"
                        | "-infinity"
                );
                let value = if failed_token {
                    f64::NAN
                } else {
                    cell.parse::<f64>().map_err(|_| {
                        Error::invalid(context, at(), format!("`{cell}` is not a number"))
                    })?
                };
                if !value.is_finite() && !options.allow_failed {
                    let shown = if cell.is_empty() {
                        "an empty cell"
                    } else {
                        cell
                    };
                    return Err(Error::invalid(
                        context,
                        at(),
                        format!(
                            "{shown} marks a failed or missing score; allow failed cells \
                             (`allow_failed`) to impute it with the row's worst score"
                        ),
                    ));
                }
                row.push(value);
            }
            datasets.push(dataset);
            rows.push(row);
        }
        if datasets.is_empty() {
            return Err(Error::invalid(
                context,
                "rows",
                "no dataset rows after the header",
            ));
        }
        check_names(
            context,
            "dataset names",
            datasets.iter().map(String::as_str),
        )?;
        let candidates = names.into_iter().map(Candidate::named).collect();
        Self::new(datasets, candidates, rows).map_err(|e| e.in_file(context))
    }

    /// Attaches configurations given separately: `(candidate name, config)` pairs. Unknown or
    /// repeated names are errors; candidates not mentioned keep what they had.
    pub fn attach_configs(&mut self, configs: Vec<(String, Value)>) -> Result<()> {
        let mut seen = HashSet::new();
        for (name, config) in configs {
            if !config.is_object() {
                return Err(Error::invalid(
                    "candidate configurations",
                    name,
                    format!("expected an object of hyperparameter name to value, got {config}"),
                ));
            }
            if !seen.insert(name.clone()) {
                return Err(Error::invalid(
                    "candidate configurations",
                    name,
                    "given more than once",
                ));
            }
            let candidate = self
                .candidates
                .iter_mut()
                .find(|c| c.name == name)
                .ok_or_else(|| {
                    Error::invalid(
                        "candidate configurations",
                        &name,
                        "no such candidate in the performance matrix",
                    )
                })?;
            candidate.config = Some(config);
        }
        Ok(())
    }

    /// Reads configurations from JSON: an object `{name: config, …}` or an array
    /// `[{"name": …, "config": …}, …]`.
    pub fn read_configs(path: &Path) -> Result<Vec<(String, Value)>> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let context = path.display().to_string();
        let json: Value = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(&context, "json", e.to_string()))?;
        match json {
            Value::Object(map) => Ok(map.into_iter().collect()),
            Value::Array(items) => items
                .into_iter()
                .enumerate()
                .map(|(i, item)| {
                    let c: Candidate = serde_json::from_value(item)
                        .map_err(|e| Error::invalid(&context, format!("[{i}]"), e.to_string()))?;
                    let config = c.config.ok_or_else(|| {
                        Error::invalid(&context, format!("[{i}]"), "missing `config`")
                    })?;
                    Ok((c.name, config))
                })
                .collect(),
            _ => Err(Error::invalid(
                &context,
                "json",
                "expected an object {name: config} or an array of {name, config}",
            )),
        }
    }

    pub fn datasets(&self) -> &[String] {
        &self.datasets
    }

    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    pub fn n_datasets(&self) -> usize {
        self.datasets.len()
    }

    pub fn n_candidates(&self) -> usize {
        self.candidates.len()
    }

    /// The raw score of dataset `d`, candidate `c`; NaN for a failed cell.
    pub fn score(&self, d: usize, c: usize) -> f64 {
        self.scores[d * self.candidates.len() + c]
    }

    pub fn row(&self, d: usize) -> &[f64] {
        let n = self.candidates.len();
        &self.scores[d * n..(d + 1) * n]
    }

    /// (dataset, candidate) indices of failed cells.
    pub fn failed_cells(&self) -> Vec<(usize, usize)> {
        let n = self.candidates.len();
        (0..self.scores.len())
            .filter(|&i| self.scores[i].is_nan())
            .map(|i| (i / n, i % n))
            .collect()
    }

    /// Drops candidates whose configuration equals an earlier candidate's (reference §5.1).
    /// Configurations compare as JSON values with numbers compared numerically (1 = 1.0) and
    /// object keys in any order; candidates without a configuration are never dropped.
    pub fn dedup_configs(&self) -> (PerformanceMatrix, Vec<Duplicate>) {
        let (keep, dropped) = first_of_each_config(
            self.candidates
                .iter()
                .map(|c| (c.name.as_str(), c.config.as_ref())),
        );
        let candidates = keep.iter().map(|&c| self.candidates[c].clone()).collect();
        let scores = (0..self.datasets.len())
            .flat_map(|d| keep.iter().map(move |&c| (d, c)))
            .map(|(d, c)| self.score(d, c))
            .collect();
        let matrix = PerformanceMatrix {
            datasets: self.datasets.clone(),
            candidates,
            scores,
        };
        (matrix, dropped)
    }

    /// Imputes failed cells per `policy` and min–max normalises every row (reference §5.2–5.3):
    /// L[d, c] = (S[d, c] − min_d)/(max_d − min_d), with denominator 1 when max_d = min_d, so
    /// every L is in [0, 1] and finite. A row with no finite score is an error naming the row.
    pub fn normalise(&self, policy: FailedCells) -> Result<NormalisedMatrix> {
        let n = self.candidates.len();
        let mut values = Vec::with_capacity(self.scores.len());
        for (d, name) in self.datasets.iter().enumerate() {
            let row = self.row(d);
            let finite = row.iter().copied().filter(|v| v.is_finite());
            let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            if lo > hi {
                return Err(Error::invalid(
                    "performance matrix",
                    format!("row `{name}`"),
                    "no candidate has a finite score on this dataset; drop the dataset or fix \
                     its runs",
                ));
            }
            let fill = match policy {
                FailedCells::WorstInRow => hi,
                FailedCells::WorstPlus { fraction } => {
                    let scale = if hi > lo { hi - lo } else { hi.abs().max(1.0) };
                    hi + fraction.max(0.0) * scale
                }
            };
            let top = if row.iter().any(|v| !v.is_finite()) {
                hi.max(fill)
            } else {
                hi
            };
            let denom = if top > lo { top - lo } else { 1.0 };
            // A failed cell is the worst, 1, whatever the row holds: with one finite value
            // (min = max) imputation alone would give it 0, the best.
            values.extend(row.iter().map(|&v| {
                if v.is_finite() {
                    ((v - lo) / denom).clamp(0.0, 1.0)
                } else {
                    1.0
                }
            }));
        }
        Ok(NormalisedMatrix {
            datasets: self.datasets.clone(),
            candidates: self.candidates.iter().map(|c| c.name.clone()).collect(),
            n_candidates: n,
            values,
        })
    }
}

/// JSON equality with numbers compared as f64 and object keys in any order.
fn json_equal(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) => x == y,
            _ => x == y,
        },
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| json_equal(a, b))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| json_equal(v, w)))
        }
        _ => a == b,
    }
}

/// Normalised losses L[d, c] ∈ [0, 1], finite, row-major datasets × candidates.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalisedMatrix {
    datasets: Vec<String>,
    candidates: Vec<String>,
    n_candidates: usize,
    values: Vec<f64>,
}

impl NormalisedMatrix {
    /// Builds one directly from normalised rows (values must be finite and in [0, 1]).
    pub fn from_rows(
        datasets: Vec<String>,
        candidates: Vec<String>,
        rows: Vec<Vec<f64>>,
    ) -> Result<Self> {
        const CONTEXT: &str = "normalised matrix";
        if check_names(CONTEXT, "datasets", datasets.iter().map(String::as_str))? == 0 {
            return Err(Error::invalid(CONTEXT, "datasets", "no datasets"));
        }
        if check_names(CONTEXT, "candidates", candidates.iter().map(String::as_str))? == 0 {
            return Err(Error::invalid(CONTEXT, "candidates", "no candidates"));
        }
        if rows.len() != datasets.len() || rows.iter().any(|r| r.len() != candidates.len()) {
            return Err(Error::invalid(
                CONTEXT,
                "rows",
                format!(
                    "expected {} rows of {} values",
                    datasets.len(),
                    candidates.len()
                ),
            ));
        }
        let values: Vec<f64> = rows.into_iter().flatten().collect();
        if let Some(v) = values.iter().find(|v| !(0.0..=1.0).contains(*v)) {
            return Err(Error::invalid(
                CONTEXT,
                "values",
                format!("{v} is not in [0, 1]"),
            ));
        }
        Ok(NormalisedMatrix {
            datasets,
            n_candidates: candidates.len(),
            candidates,
            values,
        })
    }

    pub fn datasets(&self) -> &[String] {
        &self.datasets
    }

    pub fn candidates(&self) -> &[String] {
        &self.candidates
    }

    pub fn n_datasets(&self) -> usize {
        self.datasets.len()
    }

    pub fn n_candidates(&self) -> usize {
        self.n_candidates
    }

    pub fn get(&self, d: usize, c: usize) -> f64 {
        self.values[d * self.n_candidates + c]
    }

    pub fn row(&self, d: usize) -> &[f64] {
        &self.values[d * self.n_candidates..(d + 1) * self.n_candidates]
    }

    pub fn rows(&self) -> Vec<Vec<f64>> {
        (0..self.datasets.len())
            .map(|d| self.row(d).to_vec())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, allow_failed: bool) -> Result<PerformanceMatrix> {
        PerformanceMatrix::parse_csv(text.as_bytes(), "m.csv", CsvOptions { allow_failed })
    }

    fn err(text: &str) -> String {
        parse(text, false).unwrap_err().to_string()
    }

    #[test]
    fn reads_csv() {
        let m = parse("dataset,a,b\nd1,1.5,2\nd2, 3 ,1e-3\n", false).unwrap();
        assert_eq!(m.datasets(), ["d1", "d2"]);
        assert_eq!(m.candidates()[1].name, "b");
        assert_eq!(m.row(1), [3.0, 1e-3]);
        assert!(m.failed_cells().is_empty());
    }

    #[test]
    fn csv_errors_are_clear() {
        let e = err("dataset,a,b\nd1,1,abc\n");
        assert!(
            e.contains("row `d1`, column `b`") && e.contains("`abc` is not a number"),
            "{e}"
        );
        assert!(e.contains("line 2"), "{e}");
        let e = err("dataset,a,b\nd1,1,nan\n");
        assert!(
            e.contains("column `b`") && e.contains("`allow_failed`"),
            "{e}"
        );
        let e = err("dataset,a,b\nd1,1,\n");
        assert!(e.contains("an empty cell"), "{e}");
        let e = err("dataset,a,b\nd1,,\n");
        assert!(e.contains("empty row"), "{e}");
        let e = err("dataset,a,b\nd1,1\n");
        assert!(e.contains("ragged") && e.contains("row `d1`"), "{e}");
        let e = err("dataset,a,b\nd1,1,2,3\n");
        assert!(e.contains("ragged"), "{e}");
        assert!(err("dataset,a,a\nd1,1,2\n").contains("duplicate name `a`"));
        assert!(err("dataset,a\nd1,1\nd1,2\n").contains("duplicate name `d1`"));
        assert!(err("dataset\nd1\n").contains("no candidate columns"));
        assert!(err("dataset,a\n").contains("no dataset rows"));
        assert!(err("").contains("empty"));
        assert!(err("dataset,a\n,1\n").contains("empty dataset name"));
    }

    #[test]
    fn failed_cells_allowed_on_request() {
        let m = parse("x,a,b,c\nd1,1,failed,inf\nd2,,2,NaN\n", true).unwrap();
        assert_eq!(m.failed_cells(), vec![(0, 1), (0, 2), (1, 0), (1, 2)]);
        // A row of only failures parses but cannot be normalised.
        let m = parse("x,a,b\nd1,1,2\nd2,failed,inf\n", true).unwrap();
        let e = m
            .normalise(FailedCells::WorstInRow)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("row `d2`") && e.contains("no candidate has a finite score"),
            "{e}"
        );
        assert!(
            parse("x,a,b\nd1,1,abc\n", true).is_err(),
            "non-numeric stays an error"
        );
    }

    #[test]
    fn normalises_rows_with_imputation() {
        let nan = f64::NAN;
        let m = PerformanceMatrix::new(
            vec!["d1".into(), "d2".into(), "d3".into()],
            ["a", "b", "c"].into_iter().map(Candidate::named).collect(),
            vec![
                vec![2.0, 4.0, nan],
                vec![5.0, 5.0, 5.0],
                vec![-1.0, f64::INFINITY, 1.0],
            ],
        )
        .unwrap();
        let n = m.normalise(FailedCells::WorstInRow).unwrap();
        assert_eq!(n.row(0), [0.0, 1.0, 1.0]);
        assert_eq!(n.row(1), [0.0, 0.0, 0.0], "max = min: denominator 1");
        assert_eq!(n.row(2), [0.0, 1.0, 1.0]);
        // Penalty 0.25: failure at worst + 0.25·range normalises to 1, the worst to 1/1.25.
        let n = m
            .normalise(FailedCells::WorstPlus { fraction: 0.25 })
            .unwrap();
        assert_eq!(n.row(0), [0.0, 0.8, 1.0]);
        assert_eq!(n.row(1), [0.0, 0.0, 0.0]);
        assert_eq!(n.row(2), [0.0, 1.0, 0.8]);
        assert!(n.rows().iter().flatten().all(|v| v.is_finite()));
    }

    #[test]
    fn a_failed_cell_is_the_worst_even_beside_a_single_finite_score() {
        // d1: 0.3, failed; d2: 0.1, failed — the failed candidate must not look best.
        let m = PerformanceMatrix::new(
            vec!["d1".into(), "d2".into()],
            ["c1", "c2"].into_iter().map(Candidate::named).collect(),
            vec![vec![0.3, f64::NAN], vec![0.1, f64::NAN]],
        )
        .unwrap();
        let n = m.normalise(FailedCells::WorstInRow).unwrap();
        assert_eq!(n.row(0), [0.0, 1.0]);
        assert_eq!(n.row(1), [0.0, 1.0]);
        let g = n.greedy(&crate::portfolio::GreedyOptions::new(1, 0));
        assert_eq!(g.order, [0], "c1 first");
    }

    #[test]
    fn equal_finite_scores_with_a_penalised_failure() {
        let m = PerformanceMatrix::new(
            vec!["d".into()],
            ["a", "b"].into_iter().map(Candidate::named).collect(),
            vec![vec![3.0, f64::NAN]],
        )
        .unwrap();
        let n = m
            .normalise(FailedCells::WorstPlus { fraction: 0.5 })
            .unwrap();
        assert_eq!(n.row(0), [0.0, 1.0]);
    }

    #[test]
    fn configs_attach_and_dedup() {
        let mut m = parse("x,a,b,c,d\nd1,1,2,3,4\n", false).unwrap();
        let cfg = |s: &str| serde_json::from_str::<Value>(s).unwrap();
        m.attach_configs(vec![
            (
                "a".into(),
                cfg(r#"{"model": "MLP", "lr": 0.001, "layers": 2}"#),
            ),
            (
                "b".into(),
                cfg(r#"{"layers": 2.0, "model": "MLP", "lr": 1e-3}"#),
            ),
            (
                "c".into(),
                cfg(r#"{"model": "MLP", "lr": 0.01, "layers": 2}"#),
            ),
        ])
        .unwrap();
        let (dedup, dropped) = m.dedup_configs();
        assert_eq!(
            dropped,
            vec![Duplicate {
                name: "b".into(),
                duplicate_of: "a".into()
            }]
        );
        let names: Vec<&str> = dedup.candidates().iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["a", "c", "d"]);
        assert_eq!(dedup.row(0), [1.0, 3.0, 4.0]);
        assert!(m.attach_configs(vec![("zz".into(), cfg("{}"))]).is_err());
        assert!(m
            .attach_configs(vec![("a".into(), cfg("{}")), ("a".into(), cfg("{}"))])
            .is_err());
    }
}
