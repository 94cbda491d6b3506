//! The portfolio file: members in greedy order, with the provenance needed to audit or rebuild it.

use super::greedy::{GreedyOptions, TieBreak};
use super::matrix::{Candidate, Duplicate, FailedCells, NormalisedMatrix, PerformanceMatrix};
use crate::{Error, Result};
use serde_json::Value;
use std::collections::HashSet;
use std::path::Path;

/// The `format` tag of a portfolio file.
pub const FORMAT: &str = "mpcfolio-portfolio";
/// The version of the file layout this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// A portfolio member: the candidate's name, its configuration when known, and the greedy
/// objective after it was added (absent for an imported portfolio, which has no matrix).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Member {
    pub name: String,
    pub config: Option<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Provenance {
    /// The mpcfolio version that built the portfolio.
    pub mpcfolio_version: String,
    pub seed: u64,
    pub requested_size: usize,
    pub tie_break: TieBreak,
    pub stop_at_zero: bool,
    pub failed_cells: FailedCells,
    pub datasets: Vec<String>,
    /// The candidates greedy chose from (after dropping duplicates), with configs when known.
    pub candidates: Vec<Candidate>,
    pub dropped_duplicates: Vec<Duplicate>,
    /// Raw scores, datasets × candidates; `null` = failed cell.
    pub raw_matrix: Vec<Vec<Option<f64>>>,
    /// Normalised losses in [0, 1], datasets × candidates, after imputing failed cells.
    pub normalised_matrix: Vec<Vec<f64>>,
    /// Where the matrix came from when `meta run` built it: the plan and the budget each
    /// dataset's tuning spent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub meta: Option<Value>,
    /// Set when the members were imported as an ordered list (`portfolio import`): there is no
    /// matrix, and the order is the list's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imported_from: Option<String>,
}

/// A greedy portfolio and where it came from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Portfolio {
    pub format: String,
    pub version: u32,
    pub members: Vec<Member>,
    pub provenance: Provenance,
}

/// Settings for [`Portfolio::build`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BuildOptions {
    pub greedy: GreedyOptions,
    pub failed_cells: FailedCells,
    /// Drop candidates whose configuration repeats an earlier one's (reference §5.1).
    pub dedup: bool,
}

impl BuildOptions {
    pub fn new(size: usize, seed: u64) -> Self {
        BuildOptions {
            greedy: GreedyOptions::new(size, seed),
            failed_cells: FailedCells::WorstInRow,
            dedup: true,
        }
    }
}

impl Portfolio {
    /// Dedup (optional) → impute failed cells → normalise rows → greedy.
    pub fn build(matrix: &PerformanceMatrix, options: &BuildOptions) -> Result<Portfolio> {
        let (matrix, dropped) = if options.dedup {
            matrix.dedup_configs()
        } else {
            (matrix.clone(), Vec::new())
        };
        let normalised = matrix.normalise(options.failed_cells)?;
        let result = normalised.greedy(&options.greedy);
        let members = result
            .order
            .iter()
            .zip(&result.objectives)
            .map(|(&c, &objective)| Member {
                name: matrix.candidates()[c].name.clone(),
                config: matrix.candidates()[c].config.clone(),
                objective: Some(objective),
            })
            .collect();
        let raw_matrix = (0..matrix.n_datasets())
            .map(|d| {
                matrix
                    .row(d)
                    .iter()
                    .map(|&v| v.is_finite().then_some(v))
                    .collect()
            })
            .collect();
        Ok(Portfolio {
            format: FORMAT.to_string(),
            version: FORMAT_VERSION,
            members,
            provenance: Provenance {
                mpcfolio_version: env!("CARGO_PKG_VERSION").to_string(),
                seed: options.greedy.seed,
                requested_size: options.greedy.size,
                tie_break: options.greedy.tie_break,
                stop_at_zero: options.greedy.stop_at_zero,
                failed_cells: options.failed_cells,
                datasets: matrix.datasets().to_vec(),
                candidates: matrix.candidates().to_vec(),
                dropped_duplicates: dropped,
                raw_matrix,
                normalised_matrix: normalised.rows(),
                meta: None,
                imported_from: None,
            },
        })
    }

    /// A portfolio of `members` (name, configuration) in the given order, with no matrix.
    pub fn import(members: Vec<(String, Value)>, source: &str) -> Result<Portfolio> {
        if members.is_empty() {
            return Err(Error::invalid(source, "members", "the list is empty"));
        }
        let mut seen = HashSet::new();
        for (name, _) in &members {
            if !seen.insert(name.as_str()) {
                return Err(Error::invalid(
                    source,
                    format!("member `{name}`"),
                    "appears twice",
                ));
            }
        }
        let portfolio = Portfolio {
            format: FORMAT.to_string(),
            version: FORMAT_VERSION,
            members: members
                .iter()
                .map(|(name, config)| Member {
                    name: name.clone(),
                    config: Some(config.clone()),
                    objective: None,
                })
                .collect(),
            provenance: Provenance {
                mpcfolio_version: env!("CARGO_PKG_VERSION").to_string(),
                seed: 0,
                requested_size: members.len(),
                tie_break: TieBreak::default(),
                stop_at_zero: false,
                failed_cells: FailedCells::default(),
                datasets: Vec::new(),
                candidates: members
                    .into_iter()
                    .map(|(name, config)| Candidate {
                        name,
                        config: Some(config),
                    })
                    .collect(),
                dropped_duplicates: Vec::new(),
                raw_matrix: Vec::new(),
                normalised_matrix: Vec::new(),
                meta: None,
                imported_from: Some(source.to_string()),
            },
        };
        portfolio.validate(source)?;
        Ok(portfolio)
    }

    pub fn member_names(&self) -> Vec<&str> {
        self.members.iter().map(|m| m.name.as_str()).collect()
    }

    /// Pretty JSON, newline-terminated.
    pub fn to_json_string(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("portfolio serialises");
        s.push('\n');
        s
    }

    /// Writes the file atomically (temporary file, then rename).
    pub fn write(&self, path: &Path) -> Result<()> {
        self.validate(&path.display().to_string())?;
        crate::fsutil::write_atomic_bytes(path, self.to_json_string().as_bytes())
    }

    pub fn read(path: &Path) -> Result<Portfolio> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Parses and validates; `context` names the source in errors.
    pub fn from_json_str(text: &str, context: &str) -> Result<Portfolio> {
        let json: Value = serde_json::from_str(text)
            .map_err(|e| Error::invalid(context, "json", e.to_string()))?;
        // Check the tag and version first, so an old or foreign file gets that message rather
        // than a complaint about some field.
        match json.get("format").and_then(Value::as_str) {
            Some(FORMAT) => {}
            other => {
                return Err(Error::invalid(
                    context,
                    "format",
                    format!("expected \"{FORMAT}\", found {other:?}"),
                ))
            }
        }
        match json.get("version").and_then(Value::as_u64) {
            Some(v) if v == u64::from(FORMAT_VERSION) => {}
            other => {
                return Err(Error::invalid(
                    context,
                    "version",
                    format!("unsupported version {other:?}; this build reads {FORMAT_VERSION}"),
                ))
            }
        }
        let portfolio: Portfolio = serde_json::from_value(json)
            .map_err(|e| Error::invalid(context, "json", e.to_string()))?;
        portfolio.validate(context)?;
        Ok(portfolio)
    }

    /// Checks internal consistency: matrix shapes, names, and that each member's objective is the
    /// objective recomputed from the normalised matrix.
    pub fn validate(&self, context: &str) -> Result<()> {
        let bad = |field: &str, message: String| Err(Error::invalid(context, field, message));
        let p = &self.provenance;
        if p.imported_from.is_some() {
            return self.validate_imported(context);
        }
        let normalised = NormalisedMatrix::from_rows(
            p.datasets.clone(),
            p.candidates.iter().map(|c| c.name.clone()).collect(),
            p.normalised_matrix.clone(),
        )
        .map_err(|e| e.in_file(context))?;
        if p.raw_matrix.len() != p.datasets.len()
            || p.raw_matrix.iter().any(|r| r.len() != p.candidates.len())
        {
            return bad(
                "provenance.raw_matrix",
                format!(
                    "expected {} rows of {} values",
                    p.datasets.len(),
                    p.candidates.len()
                ),
            );
        }
        let mut seen = HashSet::new();
        let mut indices = Vec::with_capacity(self.members.len());
        let mut previous = 1.0;
        for (i, m) in self.members.iter().enumerate() {
            let field = format!("members[{i}]");
            if !seen.insert(m.name.as_str()) {
                return bad(&field, format!("`{}` appears twice", m.name));
            }
            let Some(c) = p.candidates.iter().position(|c| c.name == m.name) else {
                return bad(&field, format!("`{}` is not among the candidates", m.name));
            };
            indices.push(c);
            let recomputed = normalised.objective(&indices);
            let Some(objective) = m.objective else {
                return bad(&field, "has no objective".to_string());
            };
            if !(objective.is_finite() && (objective - recomputed).abs() <= 1e-9) {
                return bad(
                    &field,
                    format!(
                        "objective {objective} does not match the normalised matrix ({recomputed})"
                    ),
                );
            }
            if objective > previous + 1e-12 {
                return bad(
                    &field,
                    "objective increases along the portfolio".to_string(),
                );
            }
            previous = objective;
        }
        Ok(())
    }

    /// An imported portfolio: no matrix, and the members are the candidates in order.
    fn validate_imported(&self, context: &str) -> Result<()> {
        let p = &self.provenance;
        if !(p.datasets.is_empty() && p.raw_matrix.is_empty() && p.normalised_matrix.is_empty()) {
            return Err(Error::invalid(
                context,
                "provenance.imported_from",
                "an imported portfolio has no datasets or matrices",
            ));
        }
        let names: Vec<&str> = p.candidates.iter().map(|c| c.name.as_str()).collect();
        if names != self.member_names() {
            return Err(Error::invalid(
                context,
                "members",
                "an imported portfolio's members are its candidates, in order",
            ));
        }
        if let Some((i, m)) = self
            .members
            .iter()
            .enumerate()
            .find(|(_, m)| m.objective.is_some() || m.config.is_none())
        {
            return Err(Error::invalid(
                context,
                format!("members[{i}] (`{}`)", m.name),
                "an imported member has a configuration and no objective",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::portfolio::CsvOptions;

    fn sample() -> PerformanceMatrix {
        let text = "dataset,a,b,c\nd1,1,2,failed\nd2,3,1,2\nd3,2,2,1\n";
        let mut m = PerformanceMatrix::parse_csv(
            text.as_bytes(),
            "m.csv",
            CsvOptions { allow_failed: true },
        )
        .unwrap();
        m.attach_configs(vec![("a".into(), serde_json::json!({"model": "MLP"}))])
            .unwrap();
        m
    }

    #[test]
    fn build_write_read_roundtrip() {
        let p = Portfolio::build(&sample(), &BuildOptions::new(3, 1)).unwrap();
        assert!(!p.members.is_empty());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("portfolio.json");
        p.write(&path).unwrap();
        let q = Portfolio::read(&path).unwrap();
        assert_eq!(p, q);
        assert_eq!(q.provenance.raw_matrix[0][2], None, "failed cell is null");
        // Normalised: d1 (0, 1, 1), d2 (1, 0, 0.5), d3 (1, 1, 0): c (1/2), a (1/6), b (0).
        assert_eq!(q.member_names(), ["c", "a", "b"]);
        assert_eq!(
            q.members[1].config,
            Some(serde_json::json!({"model": "MLP"}))
        );
        assert_eq!(q.members[0].config, None);
    }

    #[test]
    fn imported_portfolios_keep_their_order_and_round_trip() {
        let members = vec![
            ("b".to_string(), serde_json::json!({"model": "ARX"})),
            ("a".to_string(), serde_json::json!({"model": "SINDy"})),
        ];
        let p = Portfolio::import(members.clone(), "list.json").unwrap();
        assert_eq!(p.member_names(), ["b", "a"]);
        let q = Portfolio::from_json_str(&p.to_json_string(), "p.json").unwrap();
        assert_eq!(p, q);
        let twice = vec![members[0].clone(), members[0].clone()];
        let e = Portfolio::import(twice, "list.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("twice"), "{e}");
        let mut v: Value = serde_json::from_str(&p.to_json_string()).unwrap();
        v["members"][0]["objective"] = serde_json::json!(0.5);
        let e = Portfolio::from_json_str(&v.to_string(), "p.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no objective"), "{e}");
    }

    #[test]
    fn read_rejects_bad_files() {
        let p = Portfolio::build(&sample(), &BuildOptions::new(2, 1)).unwrap();
        let good = p.to_json_string();
        let check = |text: &str, needle: &str| {
            let e = Portfolio::from_json_str(text, "p.json")
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle), "{e}");
        };
        check("{", "json");
        check(&good.replace(FORMAT, "other"), "format");
        check(
            &good.replace("\"version\": 1", "\"version\": 9"),
            "unsupported version",
        );
        let mut v: Value = serde_json::from_str(&good).unwrap();
        v["members"][0]["objective"] = serde_json::json!(0.123456);
        check(&v.to_string(), "does not match");
        let mut v: Value = serde_json::from_str(&good).unwrap();
        v["members"][0]["objective"] = Value::Null;
        check(&v.to_string(), "no objective");
        let mut v: Value = serde_json::from_str(&good).unwrap();
        v["members"][0]["name"] = serde_json::json!("zzz");
        check(&v.to_string(), "not among the candidates");
        let mut v: Value = serde_json::from_str(&good).unwrap();
        v["provenance"]["normalised_matrix"][0] = serde_json::json!([0.5]);
        check(&v.to_string(), "rows");
    }
}
