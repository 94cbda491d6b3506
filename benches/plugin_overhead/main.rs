//! The cost of the plugin boundary: `predict_batch` of 1,000 model states by a built-in model
//! called directly, against the same class loaded from its cdylib (`mpcfolio-sysid-dynamic`)
//! and against the ridge template's cdylib. Each pair is timed interleaved (one static call,
//! one dynamic call, …) and compared by median.
//!
//! cargo build --release -p mpcfolio-sysid-dynamic -p mpcfolio-example-ridge
//! cargo bench --bench plugin_overhead [-- --reps 2000]

use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::{Model, ModelClass, Registry};
use mpcfolio_core::space::Configuration;
use mpcfolio_plugin_kit::conformance::{data_of_linear_system, through_ffi};
use mpcfolio_plugin_kit::load_file;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

const ROWS: usize = 1000;

/// target/release/ beside this bench binary (target/release/deps/plugin_overhead-…).
fn library(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(Path::parent).unwrap();
    dir.join(format!(
        "{}{name}{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    ))
}

fn loaded_class(lib: &str, class: &str) -> Arc<dyn ModelClass> {
    let path = library(lib);
    let (library, errors) = load_file(&path).unwrap_or_else(|e| {
        panic!(
            "{e}\n(build it first: cargo build --release -p {})",
            lib.replace('_', "-")
        )
    });
    assert!(errors.is_empty(), "{errors:?}");
    library
        .plugins
        .model_classes
        .into_iter()
        .find(|c| c.name() == class)
        .unwrap_or_else(|| panic!("{class} not in {}", path.display()))
}

fn batch(model: &dyn Model, data: &Dataset) -> (Vec<f64>, Vec<f64>) {
    let (d, m) = (model.state_dim(), data.system().m());
    let (mut states, mut controls) = (Vec::with_capacity(ROWS * d), Vec::with_capacity(ROWS * m));
    let mut z = vec![0.0; d];
    'fill: loop {
        for traj in data.trajectories() {
            for t in 0..traj.len() {
                if states.len() == ROWS * d {
                    break 'fill;
                }
                model.state_at(traj, t, &mut z);
                states.extend_from_slice(&z);
                controls.extend_from_slice(traj.control(t));
            }
        }
    }
    (states, controls)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median seconds per call of each model, calls interleaved; also checks equal outputs.
fn compare(a: &dyn Model, b: &dyn Model, data: &Dataset, reps: usize) -> (f64, f64) {
    let (states, controls) = batch(a, data);
    let d = a.state_dim();
    let (mut out_a, mut out_b) = (vec![0.0; ROWS * d], vec![0.0; ROWS * d]);
    let (mut ta, mut tb) = (Vec::with_capacity(reps), Vec::with_capacity(reps));
    for _ in 0..reps {
        let t = Instant::now();
        a.predict_batch(&states, &controls, &mut out_a);
        ta.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        b.predict_batch(&states, &controls, &mut out_b);
        tb.push(t.elapsed().as_secs_f64());
    }
    assert_eq!(out_a, out_b, "static and dynamic predictions differ");
    (median(ta), median(tb))
}

fn report(what: &str, (fixed, dynamic): (f64, f64)) {
    let overhead = (dynamic - fixed) / fixed * 100.0;
    println!(
        "{what:<44} static {:>9.2} µs   dynamic {:>9.2} µs   overhead {overhead:>+6.2} %",
        fixed * 1e6,
        dynamic * 1e6
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let reps: usize = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .map_or(2000, |v| v.parse().expect("--reps N"));
    let data = data_of_linear_system(1);
    let mut registry = Registry::new();
    mpcfolio_sysid::register(&mut registry).unwrap();

    for (class, config) in [
        ("MLP", None),
        (
            "MLP",
            Some(
                Configuration::new()
                    .with("n_hidden_layers", "1")
                    .with("hidden_size_1", 16)
                    .with("nonlintype", "relu")
                    .with("lr", 1e-3)
                    .with("batchnorm", "false"),
            ),
        ),
        ("ARX", None),
    ] {
        let fixed = registry.model_class(class).unwrap();
        let dynamic = loaded_class("mpcfolio_sysid_dynamic", class);
        let config = config.unwrap_or_else(|| fixed.space().default_configuration());
        let config = fixed.space().canonical(&config).unwrap();
        let a = fixed.fit_checked(&data, &config, 0).unwrap();
        let b = dynamic.fit_checked(&data, &config, 0).unwrap();
        // The same machine code behind the FFI objects: the boundary's cost alone, without the
        // code-layout differences between two compilations of the class.
        let c = through_ffi(fixed.clone())
            .fit_checked(&data, &config, 0)
            .unwrap();
        let label = match class {
            "MLP" => format!("MLP {} hidden", config["hidden_size_1"]),
            _ => class.to_string(),
        };
        report(
            &format!("{label}, cdylib"),
            compare(a.as_ref(), b.as_ref(), &data, reps),
        );
        report(
            &format!("{label}, in-process FFI"),
            compare(a.as_ref(), c.as_ref(), &data, reps),
        );
    }
    // The template against its own rlib, the smallest prediction (so the largest share).
    let dynamic = loaded_class("mpcfolio_example_ridge", "Ridge");
    let fixed = mpcfolio_example_ridge::Ridge;
    let config = fixed.space().default_configuration();
    let a = fixed.fit_checked(&data, &config, 0).unwrap();
    let b = dynamic.fit_checked(&data, &config, 0).unwrap();
    report(
        "Ridge (template), cdylib",
        compare(a.as_ref(), b.as_ref(), &data, reps),
    );
    let c = through_ffi(Arc::new(fixed))
        .fit_checked(&data, &config, 0)
        .unwrap();
    report(
        "Ridge (template), in-process FFI",
        compare(a.as_ref(), c.as_ref(), &data, reps),
    );
}
