//! An experiment's spec (`EXP.toml`): datasets × methods × seeds, the paper's protocol
//! (reference §6), and optional control tables.

use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    #[serde(default = "default_name")]
    pub name: String,
    /// Where dataset names resolve: a `data paper` directory (relative to the spec file).
    #[serde(default = "default_data_dir")]
    pub data_dir: PathBuf,
    pub datasets: Vec<DatasetEntry>,
    pub seeds: Vec<u64>,
    /// Trials per tuning run (a dataset may override it).
    pub iterations: usize,
    pub methods: Vec<Method>,
    #[serde(default)]
    pub split: SplitSpec,
    /// Prediction horizon of the tuning and test RMSE.
    #[serde(default = "one")]
    pub horizon: usize,
    /// Time-out of one trial, in seconds.
    #[serde(default = "default_timeout")]
    pub timeout_s: f64,
    /// Significance level of the Welch t-tests.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// The method the others are compared with (default: the first without a portfolio).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub baseline: Option<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub control: Vec<ControlTable>,
    /// Shown at the top of the report (e.g. what a preset shrank).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// The file the spec was read from, for messages.
    #[serde(skip)]
    pub file: Option<PathBuf>,
}

/// A dataset by name (in `data_dir`), or with its own path, seeds, iterations or methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum DatasetEntry {
    Name(String),
    Detailed(DatasetOverrides),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetOverrides {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<Vec<u64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub methods: Option<Vec<String>>,
}

impl DatasetEntry {
    pub fn name(&self) -> &str {
        match self {
            DatasetEntry::Name(n) => n,
            DatasetEntry::Detailed(d) => &d.name,
        }
    }
}

/// A tuning setup.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Method {
    pub name: String,
    #[serde(default)]
    pub kind: MethodKind,
    /// Members of the portfolio evaluated first; 0 is pure BO (a Sobol design).
    #[serde(default)]
    pub portfolio_size: usize,
    /// `default` (the shipped portfolio) or a portfolio file.
    #[serde(default = "default_portfolio")]
    pub portfolio: String,
    /// `auto`, `all` or model class names.
    #[serde(default = "auto")]
    pub models: Vec<String>,
    // A `control` method's settings: `tune control` on the training set, the incumbent scored
    // on `benchmark`'s true dynamics. Its portfolio, if any, is a model portfolio (the
    // surrogate's tuning and the controller's initial design start from its first
    // `portfolio_size` members).
    /// The true dynamics; required for a control method.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub benchmark: Option<String>,
    /// `auto` or optimizer names (default: auto).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub optimizers: Vec<String>,
    /// The surrogates' model classes (default: auto).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub surrogate_models: Vec<String>,
    /// The surrogate's tuning trials (default 20, as `tune control`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surrogate_iterations: Option<usize>,
    /// λ of score + λ·progress (default: tune control's, 0.1 where the task has a goal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress_weight: Option<f64>,
    /// A warm-start file of (partial) joint configurations (relative to the spec).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<PathBuf>,
}

impl Method {
    /// Whether any control setting is given (only a control method may).
    pub fn sets_control(&self) -> bool {
        self.benchmark.is_some()
            || !self.optimizers.is_empty()
            || !self.surrogate_models.is_empty()
            || self.surrogate_iterations.is_some()
            || self.progress_weight.is_some()
            || self.warm_start.is_some()
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MethodKind {
    /// `tune model` on the training set, scored on the validation set.
    #[default]
    Model,
    /// `tune control` on the training set, its incumbent scored on the true dynamics.
    Control,
}

/// The paper's split by trajectory, one per dataset (the same for every method and seed, so
/// that methods are compared on the same test set).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitSpec {
    pub validation: f64,
    pub test: f64,
    pub seed: u64,
}

impl Default for SplitSpec {
    fn default() -> Self {
        SplitSpec {
            validation: 0.15,
            test: 0.15,
            seed: 0,
        }
    }
}

/// A control table: each tuned model of `dataset` drives a fixed controller on the true
/// dynamics of `benchmark` (the paper's cart-pole experiment).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlTable {
    pub dataset: String,
    /// Default: the controller file's benchmark.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub benchmark: Option<String>,
    /// A controller file (relative to the spec file); its model is replaced by each cell's.
    pub controller: PathBuf,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<Vec<u64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub methods: Option<Vec<String>>,
}

fn default_name() -> String {
    "experiment".into()
}
fn default_data_dir() -> PathBuf {
    PathBuf::from("data/paper")
}
fn one() -> usize {
    1
}
fn default_timeout() -> f64 {
    600.0
}
fn default_alpha() -> f64 {
    0.1
}
fn default_portfolio() -> String {
    "default".into()
}
fn auto() -> Vec<String> {
    vec!["auto".into()]
}

/// One cell of the grid: one tuning run.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct CellKey {
    pub dataset: String,
    pub method: String,
    pub seed: u64,
}

impl ExperimentSpec {
    /// Reads and checks a spec file; paths in it become relative to the file's directory.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut spec: ExperimentSpec = toml::from_str(&text).map_err(|e| {
            Error::invalid(
                path.display().to_string(),
                "spec",
                e.to_string().trim_end().replace('\n', " "),
            )
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        spec.rebase(base);
        spec.file = Some(path.to_path_buf());
        spec.check()?;
        Ok(spec)
    }

    /// Makes relative paths relative to `base`.
    pub fn rebase(&mut self, base: &Path) {
        let join = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        };
        join(&mut self.data_dir);
        for d in &mut self.datasets {
            if let DatasetEntry::Detailed(DatasetOverrides { path: Some(p), .. }) = d {
                join(p);
            }
        }
        for c in &mut self.control {
            join(&mut c.controller);
        }
        for m in &mut self.methods {
            if let Some(w) = &mut m.warm_start {
                join(w);
            }
            if !matches!(m.portfolio.as_str(), "default" | "none") {
                let mut p = PathBuf::from(&m.portfolio);
                join(&mut p);
                m.portfolio = p.display().to_string();
            }
        }
    }

    /// Where the spec came from, for messages.
    pub fn context(&self) -> String {
        self.file
            .as_ref()
            .map_or("experiment spec".to_string(), |f| f.display().to_string())
    }

    /// Checks that need no files: names, sizes, seeds.
    pub fn check(&self) -> Result<()> {
        let context = self.context();
        let bad = |field: String, why: String| Err(Error::invalid(&context, field, why));
        if self.datasets.is_empty() {
            return bad("datasets".into(), "is empty".into());
        }
        if self.methods.is_empty() {
            return bad("methods".into(), "is empty".into());
        }
        if self.iterations == 0 {
            return bad("iterations".into(), "must be at least 1, got 0".into());
        }
        if !(self.alpha > 0.0 && self.alpha < 1.0) {
            return bad(
                "alpha".into(),
                format!("must lie in (0, 1), got {}", self.alpha),
            );
        }
        if self.timeout_s.is_nan() || self.timeout_s <= 0.0 {
            return bad(
                "timeout_s".into(),
                format!("must be positive, got {}", self.timeout_s),
            );
        }
        let mut names = BTreeSet::new();
        for (i, m) in self.methods.iter().enumerate() {
            if !names.insert(m.name.as_str()) {
                return bad(
                    format!("methods[{i}].name"),
                    format!("`{}` is used twice", m.name),
                );
            }
            if m.name.contains('/') || m.name.is_empty() {
                return bad(
                    format!("methods[{i}].name"),
                    format!("`{}` must be non-empty and without `/`", m.name),
                );
            }
            match m.kind {
                MethodKind::Control if m.benchmark.is_none() => {
                    return bad(
                        format!("methods[{i}].benchmark"),
                        "missing: a control method needs the benchmark whose true dynamics \
                         score its controllers"
                            .into(),
                    );
                }
                MethodKind::Model if m.sets_control() => {
                    return bad(
                        format!("methods[{i}]"),
                        format!(
                            "`{}` sets control settings (benchmark, optimizers, …) but is a \
                             model method; add kind = \"control\"",
                            m.name
                        ),
                    );
                }
                _ => {}
            }
            if let Some(w) = m.progress_weight {
                if !(w.is_finite() && w >= 0.0) {
                    return bad(
                        format!("methods[{i}].progress_weight"),
                        format!("must be 0 or more, got {w}"),
                    );
                }
            }
        }
        let method = |field: String, name: &str| -> Result<()> {
            if names.contains(name) {
                Ok(())
            } else {
                Err(Error::invalid(
                    &context,
                    field,
                    format!(
                        "`{name}` is not a method of this spec (methods: {})",
                        names.iter().copied().collect::<Vec<_>>().join(", ")
                    ),
                ))
            }
        };
        if let Some(b) = &self.baseline {
            method("baseline".into(), b)?;
        }
        let mut datasets = BTreeSet::new();
        for (i, d) in self.datasets.iter().enumerate() {
            if !datasets.insert(d.name()) {
                return bad(
                    format!("datasets[{i}]"),
                    format!("`{}` is listed twice", d.name()),
                );
            }
            if let DatasetEntry::Detailed(o) = d {
                if let Some(ms) = &o.methods {
                    for m in ms {
                        method(format!("datasets[{i}].methods"), m)?;
                    }
                }
                if o.iterations == Some(0) {
                    return bad(
                        format!("datasets[{i}].iterations"),
                        "must be at least 1, got 0".into(),
                    );
                }
            }
            let seeds = self.seeds_of(d);
            if seeds.len() < 2 {
                return bad(
                    if matches!(
                        d,
                        DatasetEntry::Detailed(DatasetOverrides { seeds: Some(_), .. })
                    ) {
                        format!("datasets[{i}].seeds")
                    } else {
                        "seeds".into()
                    },
                    format!(
                        "`{}` has {} seed(s): the t-test needs at least 2",
                        d.name(),
                        seeds.len()
                    ),
                );
            }
            if seeds.iter().collect::<BTreeSet<_>>().len() != seeds.len() {
                return bad("seeds".into(), format!("`{}` repeats a seed", d.name()));
            }
        }
        for (i, c) in self.control.iter().enumerate() {
            let Some(d) = self.datasets.iter().find(|d| d.name() == c.dataset) else {
                return bad(
                    format!("control[{i}].dataset"),
                    format!("`{}` is not a dataset of this spec", c.dataset),
                );
            };
            for m in c.methods.iter().flatten() {
                method(format!("control[{i}].methods"), m)?;
                if !self.methods_of(d).iter().any(|x| x.name == *m) {
                    return bad(
                        format!("control[{i}].methods"),
                        format!("`{m}` does not run on `{}`", c.dataset),
                    );
                }
            }
            for s in c.seeds.iter().flatten() {
                if !self.seeds_of(d).contains(s) {
                    return bad(
                        format!("control[{i}].seeds"),
                        format!("seed {s} does not run on `{}`", c.dataset),
                    );
                }
            }
        }
        Ok(())
    }

    pub fn seeds_of(&self, d: &DatasetEntry) -> Vec<u64> {
        match d {
            DatasetEntry::Detailed(DatasetOverrides { seeds: Some(s), .. }) => s.clone(),
            _ => self.seeds.clone(),
        }
    }

    pub fn iterations_of(&self, d: &DatasetEntry) -> usize {
        match d {
            DatasetEntry::Detailed(DatasetOverrides {
                iterations: Some(n),
                ..
            }) => *n,
            _ => self.iterations,
        }
    }

    pub fn methods_of(&self, d: &DatasetEntry) -> Vec<&Method> {
        match d {
            DatasetEntry::Detailed(DatasetOverrides {
                methods: Some(names),
                ..
            }) => self
                .methods
                .iter()
                .filter(|m| names.contains(&m.name))
                .collect(),
            _ => self.methods.iter().collect(),
        }
    }

    /// The baseline method's name.
    pub fn baseline(&self) -> Option<&str> {
        self.baseline.as_deref().or_else(|| {
            self.methods
                .iter()
                .find(|m| m.portfolio_size == 0 && m.kind == MethodKind::Model)
                .map(|m| m.name.as_str())
        })
    }

    /// The method control methods are compared with: `baseline` if it is one, else the first
    /// control method without a portfolio.
    pub fn control_baseline(&self) -> Option<&str> {
        let is_control = |name: &str| {
            self.methods
                .iter()
                .any(|m| m.name == name && m.kind == MethodKind::Control)
        };
        match self.baseline.as_deref() {
            Some(b) if is_control(b) => Some(b),
            _ => self
                .methods
                .iter()
                .find(|m| m.portfolio_size == 0 && m.kind == MethodKind::Control)
                .map(|m| m.name.as_str()),
        }
    }

    /// Every cell, in the order they run: dataset by dataset, seed by seed, method by method.
    pub fn cells(&self) -> Vec<(CellKey, usize)> {
        let mut cells = Vec::new();
        for d in &self.datasets {
            for seed in self.seeds_of(d) {
                for m in self.methods_of(d) {
                    cells.push((
                        CellKey {
                            dataset: d.name().to_string(),
                            method: m.name.clone(),
                            seed,
                        },
                        self.iterations_of(d),
                    ));
                }
            }
        }
        cells
    }

    pub fn method(&self, name: &str) -> &Method {
        self.methods
            .iter()
            .find(|m| m.name == name)
            .expect("a checked spec names its methods")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ExperimentSpec> {
        let spec: ExperimentSpec =
            toml::from_str(text).map_err(|e| Error::invalid("t", "spec", e.to_string()))?;
        spec.check()?;
        Ok(spec)
    }

    const BASE: &str = r#"
datasets = ["A", { name = "B", seeds = [0, 1, 2], iterations = 5, methods = ["BO"] }]
seeds = [0, 1]
iterations = 10
[[methods]]
name = "BO"
[[methods]]
name = "Portfolio-5"
portfolio_size = 5
"#;

    #[test]
    fn cells_follow_the_overrides() {
        let spec = parse(BASE).unwrap();
        let cells = spec.cells();
        assert_eq!(cells.len(), 2 * 2 + 3);
        assert!(cells
            .iter()
            .filter(|(k, _)| k.dataset == "B")
            .all(|(k, n)| k.method == "BO" && *n == 5));
        assert_eq!(spec.baseline(), Some("BO"));
        assert_eq!(spec.split, SplitSpec::default());
    }

    #[test]
    fn the_example_spec_reads() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/experiments/small.toml");
        let spec = ExperimentSpec::read(&path).unwrap();
        assert_eq!(spec.cells().len(), 5 * 2 + 3 * 2);
        assert!(
            spec.control[0].controller.exists(),
            "{:?}",
            spec.control[0].controller
        );
        assert_eq!(spec.baseline(), Some("BO"));
    }

    #[test]
    fn bad_specs_name_their_field() {
        let cases = [
            (BASE.replace("seeds = [0, 1]\n", "seeds = [0]\n"), "seeds"),
            (
                BASE.replace("methods = [\"BO\"]", "methods = [\"Nope\"]"),
                "datasets[1].methods",
            ),
            (
                BASE.replace("iterations = 10", "iterations = 0"),
                "iterations",
            ),
            (
                format!("{BASE}[[methods]]\nname = \"BO\"\n"),
                "methods[2].name",
            ),
            (
                format!("{BASE}[[methods]]\nname = \"C\"\nkind = \"control\"\n"),
                "methods[2].benchmark",
            ),
            (
                format!("{BASE}[[methods]]\nname = \"C\"\nbenchmark = \"pendulum-swingup\"\n"),
                "kind = \"control\"",
            ),
            (
                format!(
                    "{BASE}[[methods]]\nname = \"C\"\nkind = \"control\"\n\
                     benchmark = \"pendulum-swingup\"\nprogress_weight = -1\n"
                ),
                "methods[2].progress_weight",
            ),
            (
                format!("{BASE}[[control]]\ndataset = \"Z\"\ncontroller = \"c.json\"\n"),
                "control[0].dataset",
            ),
        ];
        for (text, field) in cases {
            let err = parse(&text).unwrap_err().to_string();
            assert!(err.contains(field), "{field}: {err}");
        }
        let err = toml::from_str::<ExperimentSpec>(&format!("{BASE}\nbogus = 1\n"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("bogus"), "{err}");
    }
}
