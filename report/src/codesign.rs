//! The page of a co-design run: design scores by design, score against mass with the Pareto
//! front, the finalists and every design.

use crate::html::{escape, figures, num, page, table};
use crate::plot::{colour, Chart, Series};
use mpcfolio_core::codesign::{DesignRecord, DesignStatus, FinalistRecord};
use mpcfolio_core::tune::bo_run::{best_so_far, read_json};
use mpcfolio_core::tune::store::read_records;
use mpcfolio_core::Result;
use std::path::Path;

pub fn codesign(dir: &Path) -> Result<String> {
    let designs: Vec<DesignRecord> = read_records(&dir.join("designs.jsonl"))?;
    let finalists: Vec<FinalistRecord> = read_records(&dir.join("finalists.jsonl"))?;
    let pareto: Vec<u64> = if dir.join("pareto.json").exists() {
        read_json::<Vec<serde_json::Value>>(&dir.join("pareto.json"))?
            .iter()
            .filter_map(|p| p.get("design")?.as_u64())
            .collect()
    } else {
        Vec::new()
    };
    let id = |d: &DesignRecord| d.id as f64;
    let scored: Vec<(f64, f64)> = designs
        .iter()
        .filter_map(|d| Some((id(d), d.score?)))
        .collect();
    let best: Vec<(f64, f64)> = designs
        .iter()
        .zip(best_so_far(designs.iter().map(|d| d.score)))
        .filter_map(|(d, b)| Some((id(d), b?)))
        .collect();
    let mut by_design = Chart::new("Design score (inner incumbent)", "design", "task score")
        .with(Series::points("design", scored, colour(0)))
        .with(Series::line("best so far", best, colour(1)).bold());
    by_design.log_y = Some(false);
    let mass = |keep: &dyn Fn(&DesignRecord) -> bool| -> Vec<(f64, f64)> {
        designs
            .iter()
            .filter(|d| keep(d))
            .filter_map(|d| Some((d.total_mass?, d.score?)))
            .collect()
    };
    let mut front = Chart::new(
        "Score against total mass (red: on the Pareto front of the run's objectives)",
        "total mass, kg",
        "task score",
    )
    .with(Series::points(
        "design",
        mass(&|d| !pareto.contains(&d.id)),
        colour(0),
    ))
    .with(Series::points("Pareto front", mass(&|d| pareto.contains(&d.id)), colour(3)).bold());
    front.log_y = Some(false);
    let finalist_rows: Vec<Vec<String>> = finalists
        .iter()
        .map(|f| {
            vec![
                f.id.to_string(),
                num(f.score, 4),
                num(f.final_score, 4),
                escape(&f.reason),
            ]
        })
        .collect();
    let design_rows: Vec<Vec<String>> = designs
        .iter()
        .map(|d| {
            let params: Vec<String> = d
                .config
                .iter()
                .map(|(k, v)| {
                    format!(
                        "{k} {}",
                        v.as_f64().map_or(v.to_string(), |x| format!("{x:.3}"))
                    )
                })
                .collect();
            vec![
                format!("{}{}", d.id, if pareto.contains(&d.id) { " ★" } else { "" }),
                match d.status {
                    DesignStatus::Success => "ok".to_string(),
                    DesignStatus::Infeasible => format!("infeasible: {}", escape(&d.reason)),
                    DesignStatus::Failed => format!("failed: {}", escape(&d.reason)),
                },
                num(d.score, 4),
                num(d.total_mass, 3),
                num(d.energy, 3),
                escape(&params.join(", ")),
                format!("{:.1}", d.wall_s),
            ]
        })
        .collect();
    Ok(page(
        "Co-design report",
        &escape(&dir.display().to_string()),
        &[
            (
                "Designs".to_string(),
                format!(
                    "<p>{} designs, {} scored; ★: on the Pareto front.</p>{}",
                    designs.len(),
                    designs
                        .iter()
                        .filter(|d| d.status == DesignStatus::Success)
                        .count(),
                    figures(&[by_design.svg(), front.svg()])
                ),
            ),
            (
                "Finalists (re-tuned)".to_string(),
                table(
                    &["design", "score", "re-tuned score", "note"],
                    &finalist_rows,
                ),
            ),
            (
                "Every design".to_string(),
                table(
                    &[
                        "design",
                        "status",
                        "score",
                        "mass",
                        "energy",
                        "parameters",
                        "wall s",
                    ],
                    &design_rows,
                ),
            ),
        ],
    ))
}
