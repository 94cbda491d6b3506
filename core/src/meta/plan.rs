//! The plan of a META directory (`plan.json`): which datasets (by path and content hash), the
//! tuning budget per dataset, the evaluator, the model classes and their versions, and the
//! portfolio sizes. `meta init` writes it once; every later command checks the directory against
//! it, so a META directory from another plan, version or dataset set is refused by name.

use crate::data::read_npz;
use crate::fsutil::write_atomic_bytes;
use crate::plugin::Registry;
use crate::tune::evaluate::Protocol;
use crate::tune::model_tuner::ClassInfo;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

pub const PLAN_FORMAT: &str = "mpcfolio-meta";
pub const PLAN_VERSION: u32 = 1;
pub const PLAN_FILE: &str = "plan.json";
/// The portfolio sizes built by default (the paper's).
pub const DEFAULT_SIZES: [usize; 4] = [5, 10, 15, 20];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetaDataset {
    pub name: String,
    /// Relative to the META directory when both are on one tree, so the two move together.
    pub path: PathBuf,
    pub hash: String,
    pub trajectories: usize,
    pub rows: usize,
}

/// How long each dataset's candidate tuning may run: `iterations` trials, or fewer once the
/// finished trials' wall times sum to `time_per_dataset_s` (compute seconds, whichever first).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    pub iterations: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_per_dataset_s: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetaPlan {
    pub format: String,
    pub version: u32,
    pub mpcfolio_version: String,
    pub datasets: Vec<MetaDataset>,
    pub budget: Budget,
    /// The candidates' space: these classes (AutoSelect), at these versions.
    pub classes: Vec<ClassInfo>,
    pub folds: usize,
    pub horizon: usize,
    /// Seeds the folds, the fits and every dataset's BO.
    pub seed: u64,
    /// Seconds one trial or matrix cell may take.
    pub timeout_s: f64,
    pub sizes: Vec<usize>,
}

impl MetaPlan {
    pub fn protocol(&self) -> Protocol {
        Protocol::KFold {
            folds: self.folds,
            seed: self.seed,
        }
    }

    pub fn class_names(&self) -> Vec<String> {
        self.classes.iter().map(|c| c.name.clone()).collect()
    }

    /// The dataset's file as seen from here.
    pub fn dataset_path(&self, meta: &Path, d: &MetaDataset) -> PathBuf {
        if d.path.is_absolute() {
            d.path.clone()
        } else {
            meta.join(&d.path)
        }
    }

    pub fn read(meta: &Path) -> Result<MetaPlan> {
        let path = meta.join(PLAN_FILE);
        if !path.exists() {
            return Err(Error::invalid(
                meta.display().to_string(),
                PLAN_FILE,
                "missing: not a META directory (create one with `mpcfolio meta init`)",
            ));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        let context = path.display().to_string();
        let json: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| Error::invalid(&context, "json", e.to_string()))?;
        match json.get("format").and_then(|v| v.as_str()) {
            Some(PLAN_FORMAT) => {}
            other => {
                return Err(Error::invalid(
                    &context,
                    "format",
                    format!("expected \"{PLAN_FORMAT}\", found {other:?}"),
                ))
            }
        }
        match json.get("version").and_then(|v| v.as_u64()) {
            Some(v) if v == u64::from(PLAN_VERSION) => {}
            other => {
                return Err(Error::invalid(
                    &context,
                    "version",
                    format!("unsupported version {other:?}; this build reads {PLAN_VERSION}"),
                ))
            }
        }
        serde_json::from_value(json).map_err(|e| Error::invalid(&context, "json", e.to_string()))
    }

    /// Writes a new plan, or accepts the same plan again; a different plan in `meta` is refused
    /// with the first field that differs.
    pub fn write_new(&self, meta: &Path) -> Result<bool> {
        let path = meta.join(PLAN_FILE);
        if path.exists() {
            let old = MetaPlan::read(meta)?;
            if let Some((field, a, b)) = first_difference(&old, self) {
                return Err(Error::invalid(
                    path.display().to_string(),
                    field,
                    format!(
                        "this META directory holds another plan ({a}; asked for {b}): choose \
                         another META directory"
                    ),
                ));
            }
            return Ok(false);
        }
        std::fs::create_dir_all(meta).map_err(|e| Error::io(meta, e))?;
        write_atomic_bytes(
            &path,
            &serde_json::to_vec_pretty(self).expect("plans serialise"),
        )?;
        Ok(true)
    }

    /// Refuses a plan whose model classes are now at other versions: its trials and cells would
    /// not be comparable with new ones.
    pub fn check_versions(&self, meta: &Path, registry: &Registry) -> Result<()> {
        for (i, c) in self.classes.iter().enumerate() {
            let class = registry
                .model_class(&c.name)
                .map_err(|e| e.in_file(meta.join(PLAN_FILE)))?;
            if class.version() != c.version {
                return Err(Error::invalid(
                    meta.join(PLAN_FILE).display().to_string(),
                    format!("classes[{i}].version"),
                    format!(
                        "the plan was made with {} {}, this build has {} {}: its results are \
                         not comparable; start a new META directory",
                        c.name,
                        c.version,
                        c.name,
                        class.version()
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The first top-level field (or dataset) where two plans differ, with both values.
fn first_difference(a: &MetaPlan, b: &MetaPlan) -> Option<(String, String, String)> {
    let (ja, jb) = (
        serde_json::to_value(a).expect("serialises"),
        serde_json::to_value(b).expect("serialises"),
    );
    let (oa, ob) = (ja.as_object()?, jb.as_object()?);
    for (key, va) in oa {
        if key == "mpcfolio_version" {
            continue;
        }
        let vb = ob.get(key).cloned().unwrap_or_default();
        if *va != vb {
            if let (Some(xs), Some(ys)) = (va.as_array(), vb.as_array()) {
                for i in 0..xs.len().max(ys.len()) {
                    let (x, y) = (xs.get(i), ys.get(i));
                    if x != y {
                        let show = |v: Option<&serde_json::Value>| {
                            v.map_or("nothing".to_string(), |v| v.to_string())
                        };
                        return Some((format!("{key}[{i}]"), show(x), show(y)));
                    }
                }
            }
            return Some((key.clone(), va.to_string(), vb.to_string()));
        }
    }
    None
}

/// One dataset named on the command line, before it is read.
#[derive(Clone, Debug, PartialEq)]
pub struct NamedPath {
    pub name: String,
    pub path: PathBuf,
}

/// The datasets of `--datasets`: one directory (its `.npz` files, by name), one `data paper`
/// manifest (its finished entries of `list`, or all with `list` = `all`), or `.npz` files.
/// A missing file, a file named twice or two datasets of one name are errors naming them.
pub fn collect_datasets(args: &[PathBuf], list: &str) -> Result<Vec<NamedPath>> {
    const CONTEXT: &str = "dataset list";
    let mut out = Vec::new();
    match args {
        [] => return Err(Error::invalid("meta init", CONTEXT, "no datasets given")),
        [one] if one.is_dir() => {
            let mut files: Vec<PathBuf> = std::fs::read_dir(one)
                .map_err(|e| Error::io(one, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "npz"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(Error::invalid(
                    one.display().to_string(),
                    CONTEXT,
                    "the directory holds no .npz files",
                ));
            }
            for path in files {
                out.push(NamedPath {
                    name: stem(&path),
                    path,
                });
            }
        }
        [one] if one.extension().is_some_and(|x| x == "json") => {
            let text = std::fs::read_to_string(one).map_err(|e| Error::io(one, e))?;
            let context = one.display().to_string();
            let json: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| Error::invalid(&context, "json", e.to_string()))?;
            let entries = json["datasets"].as_array().ok_or_else(|| {
                Error::invalid(&context, "datasets", "missing: not a `data paper` manifest")
            })?;
            let base = one.parent().unwrap_or(Path::new("."));
            for (i, e) in entries.iter().enumerate() {
                if list != "all" && e["list"].as_str() != Some(list) {
                    continue;
                }
                let name = e["name"].as_str().unwrap_or_default();
                check_name(&context, &format!("datasets[{i}].name"), name)?;
                if e["status"] != "done" {
                    return Err(Error::invalid(
                        &context,
                        format!("datasets[{i}] (`{name}`)"),
                        format!(
                            "status {} (run `mpcfolio data paper` again, or pass the files \
                             you have)",
                            e["status"]
                        ),
                    ));
                }
                let file = e["file"].as_str().ok_or_else(|| {
                    Error::invalid(&context, format!("datasets[{i}].file"), "missing")
                })?;
                out.push(NamedPath {
                    name: name.to_string(),
                    path: base.join(file),
                });
            }
            if out.is_empty() {
                return Err(Error::invalid(
                    &context,
                    "list",
                    format!("no finished dataset of the list `{list}`"),
                ));
            }
        }
        files => {
            for path in files {
                out.push(NamedPath {
                    name: stem(path),
                    path: path.clone(),
                });
            }
        }
    }
    for d in &out {
        check_name(CONTEXT, &d.path.display().to_string(), &d.name)?;
    }
    let mut by_file: HashMap<PathBuf, String> = HashMap::new();
    let mut names: HashMap<String, PathBuf> = HashMap::new();
    for d in &out {
        let canonical = std::fs::canonicalize(&d.path).map_err(|e| Error::io(&d.path, e))?;
        if let Some(first) = by_file.insert(canonical, d.name.clone()) {
            return Err(Error::invalid(
                CONTEXT,
                d.path.display().to_string(),
                format!("names the same file twice (also as `{first}`)"),
            ));
        }
        if let Some(first) = names.insert(d.name.clone(), d.path.clone()) {
            return Err(Error::invalid(
                CONTEXT,
                d.path.display().to_string(),
                format!(
                    "two datasets are named `{}` (also {}): rename one",
                    d.name,
                    first.display()
                ),
            ));
        }
    }
    Ok(out)
}

/// A dataset name names a directory of the META directory and a row of its matrix: it must
/// be non-empty and a plain file name.
fn check_name(context: &str, field: &str, name: &str) -> Result<()> {
    if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\']) {
        return Err(Error::invalid(
            context,
            field,
            format!("`{name}` is not a usable dataset name (empty, or a path)"),
        ));
    }
    Ok(())
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Reads each dataset once for its hash and size, with its path relative to `meta` when both
/// are on one tree.
pub fn describe_datasets(meta: &Path, datasets: &[NamedPath]) -> Result<Vec<MetaDataset>> {
    std::fs::create_dir_all(meta).map_err(|e| Error::io(meta, e))?;
    let meta_abs = std::fs::canonicalize(meta).map_err(|e| Error::io(meta, e))?;
    datasets
        .iter()
        .map(|d| {
            let data = read_npz(&d.path)?;
            let abs = std::fs::canonicalize(&d.path).map_err(|e| Error::io(&d.path, e))?;
            Ok(MetaDataset {
                name: d.name.clone(),
                path: relative_to(&abs, &meta_abs).unwrap_or(abs),
                hash: data.content_hash(),
                trajectories: data.trajectories().len(),
                rows: data.total_steps(),
            })
        })
        .collect()
}

/// `path` as seen from the directory `base` (both absolute), when they share more than the
/// root; no crate is needed for a component-wise walk.
fn relative_to(path: &Path, base: &Path) -> Option<PathBuf> {
    let (p, b): (Vec<Component>, Vec<Component>) =
        (path.components().collect(), base.components().collect());
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common < 2 {
        return None;
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_walk_up_and_down() {
        assert_eq!(
            relative_to(Path::new("/a/b/d/x.npz"), Path::new("/a/b/meta")),
            Some(PathBuf::from("../d/x.npz"))
        );
        assert_eq!(
            relative_to(Path::new("/a/meta/x.npz"), Path::new("/a/meta")),
            Some(PathBuf::from("x.npz"))
        );
        // Only the root in common: the absolute path is clearer than ../../…
        assert_eq!(
            relative_to(Path::new("/a/x.npz"), Path::new("/tmp/m")),
            None
        );
    }
}
