//! `report.md` of a model-tuning run.

use super::{Incumbent, ModelRunManifest, TrialRecord};
use std::collections::BTreeMap;

pub(super) fn report(
    manifest: &ModelRunManifest,
    trials: &[TrialRecord],
    incumbent: &Incumbent,
) -> String {
    let mut out = String::new();
    let spec = &manifest.spec;
    out.push_str("# Model tuning report\n\n");
    out.push_str(&format!(
        "- data: `{}` ({} trajectories, {} rows, hash {})\n- protocol: {:?}, horizon {}, seed {}\n- classes: {}\n- trials: {}\n\n",
        manifest.data.path.display(),
        manifest.trajectories,
        manifest.rows,
        &manifest.data.hash[..16],
        spec.protocol,
        spec.horizon,
        spec.seed,
        manifest.classes.iter().map(|c| format!("{} {}", c.name, c.version)).collect::<Vec<_>>().join(", "),
        trials.len()
    ));
    out.push_str(&format!(
        "**Incumbent**: trial {} ({}), score {:.6}\n\n```json\n{}\n```\n\n",
        incumbent.trial,
        incumbent.class,
        incumbent.score,
        serde_json::to_string_pretty(&incumbent.config).expect("serialises")
    ));
    out.push_str("| class | trials | succeeded | best score |\n|---|---|---|---|\n");
    let mut by_class: BTreeMap<&str, (usize, usize, f64)> = BTreeMap::new();
    for t in trials {
        let e = by_class.entry(&t.class).or_insert((0, 0, f64::INFINITY));
        e.0 += 1;
        if let Some(s) = t.score {
            e.1 += 1;
            e.2 = e.2.min(s);
        }
    }
    for (class, (n, ok, b)) in by_class {
        out.push_str(&format!("| {class} | {n} | {ok} | {b:.6} |\n"));
    }
    out.push_str("\nBest score so far by trial: ");
    let mut best = f64::INFINITY;
    let curve: Vec<String> = trials
        .iter()
        .map(|t| {
            best = best.min(t.score.unwrap_or(f64::INFINITY));
            format!("{best:.4}")
        })
        .collect();
    out.push_str(&curve.join(" "));
    out.push('\n');
    out
}
