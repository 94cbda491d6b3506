//! `mpcfolio data paper`: every dataset of the paper's lists, resumable. The manifest is
//! rewritten after each dataset, and a dataset whose file still has its recorded hash is kept.

use crate::cli::data::with_jobs;
use mpcfolio_benchmarks::generate::{generate, GenerateSpec, OnUnstable};
use mpcfolio_benchmarks::inputs::InputKind;
use mpcfolio_benchmarks::paper::{self, Sizes, REGULAR_SEED, SMALL_SEED};
use mpcfolio_core::data;
use mpcfolio_core::fsutil::write_atomic_bytes;
use mpcfolio_core::{Error, Result};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

const MANIFEST: &str = "manifest.json";

fn read_manifest(path: &Path) -> Result<Vec<Value>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| {
        Error::invalid(
            path.display().to_string(),
            "json",
            format!("{e} (delete the manifest to start over)"),
        )
    })?;
    Ok(v["datasets"].as_array().cloned().unwrap_or_default())
}

/// True when `entry` is a finished dataset whose file still holds the recorded data.
fn still_valid(dir: &Path, entry: &Value, sizes: &str) -> bool {
    if entry["status"] != "done" || entry["sizes"] != sizes {
        return false;
    }
    let Some(file) = entry["file"].as_str() else {
        return false;
    };
    match data::read_npz(&dir.join(file)) {
        Ok(d) => entry["hash"].as_str() == Some(d.content_hash().as_str()),
        Err(_) => false,
    }
}

pub fn run(out: PathBuf, sizes_name: &str, jobs: Option<usize>) -> Result<()> {
    let sizes = Sizes::by_name(sizes_name)?;
    std::fs::create_dir_all(&out).map_err(|e| Error::io(&out, e))?;
    let manifest_path = out.join(MANIFEST);
    let previous = read_manifest(&manifest_path)?;
    let registry = crate::wiring::registry()?;
    let names: Vec<String> = registry
        .benchmarks()
        .map(|(b, _)| b.name().to_string())
        .collect();
    let known: Vec<&str> = names.iter().map(String::as_str).collect();
    let started = Instant::now();
    let mut entries: Vec<Value> = Vec::new();
    let write = |entries: &[Value]| -> Result<()> {
        let manifest = json!({
            "sizes": sizes_name,
            "regular": {"trajectories": sizes.regular.0, "steps": sizes.regular.1, "seed": REGULAR_SEED},
            "small": {"trajectories": sizes.small.0, "steps": sizes.small.1, "seed": SMALL_SEED},
            "datasets": entries,
        });
        let text = serde_json::to_string_pretty(&manifest).expect("serialises");
        write_atomic_bytes(&manifest_path, text.as_bytes())
    };
    let (mut made, mut kept) = (0, 0);
    for d in paper::datasets(&known) {
        let Some(bench_name) = d.benchmark.clone() else {
            println!("{:<34} not available here", d.name);
            entries.push(json!({
                "name": d.name, "list": d.list, "status": "not available",
                "reason": "no benchmark of that name is registered",
            }));
            continue;
        };
        if let Some(prev) = previous.iter().find(|e| e["name"] == d.name) {
            if still_valid(&out, prev, sizes_name) {
                println!(
                    "{:<34} kept ({})",
                    d.name,
                    prev["file"].as_str().unwrap_or("")
                );
                entries.push(prev.clone());
                kept += 1;
                continue;
            }
        }
        let benchmark = registry.benchmark(&bench_name)?;
        let ((trajs, steps), seed) = if d.small {
            (sizes.small, SMALL_SEED)
        } else {
            (sizes.regular, REGULAR_SEED)
        };
        let spec = GenerateSpec {
            trajectories: trajs,
            steps,
            seed,
            input: InputKind::Uniform,
            on_unstable: OnUnstable::Fail,
        };
        let t0 = Instant::now();
        let mut generated = with_jobs(jobs, || generate(benchmark.as_ref(), &spec, &|| {}))??;
        generated
            .dataset
            .provenance
            .extra
            .insert("paper_name".into(), Value::String(d.name.to_string()));
        let variant = benchmark
            .variant_of()
            .map(|(base, change)| format!("{base}/{change}"));
        generated.dataset.provenance.variant = variant.clone();
        let file = format!("{}.npz", d.name);
        data::write_npz(&generated.dataset, &out.join(&file))?;
        let seconds = t0.elapsed().as_secs_f64();
        let hash = generated.dataset.content_hash();
        println!(
            "{:<34} {trajs} × {steps} of {bench_name} in {seconds:.2} s",
            d.name
        );
        let mut entry = json!({
            "name": d.name, "list": d.list, "status": "done", "benchmark": bench_name,
            "variant": variant, "seed": seed, "trajectories": trajs, "steps": steps,
            "sizes": sizes_name, "file": file, "hash": hash, "seconds": seconds,
        });
        if d.name == paper::SOFT_ROBOT {
            entry["note"] = json!(
                "simulated stand-in: the paper's underwater soft-robot data are not public; \
                 this is mpcfolio's URDF soft arm on Rapier with buoyancy and drag"
            );
        }
        entries.push(entry);
        made += 1;
        // Everything finished so far survives a kill.
        let mut partial = entries.clone();
        partial.extend(
            previous
                .iter()
                .filter(|e| !entries.iter().any(|n| n["name"] == e["name"]))
                .cloned(),
        );
        write(&partial)?;
    }
    write(&entries)?;
    println!(
        "{}: {made} generated, {kept} kept, {} in {:.1} s",
        manifest_path.display(),
        entries.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
