//! One harness per file format a user hands to mpcfolio. Each takes arbitrary bytes, runs the
//! same reader the CLI runs, and panics only on a real defect: a reader that panics, or a
//! property that a successful parse must keep (a written file reads back the same, a default
//! configuration is valid). An `Err` is the expected outcome for most inputs.
//!
//! Drivers: `fuzz/libfuzzer` (cargo-fuzz, coverage-guided, nightly), the `fuzz` bench (stable,
//! a mutation loop over the corpus for a bounded time) and `tests/corpus.rs`, which replays the
//! committed corpus in every test run.

pub mod mutate;

use mpcfolio_core::control::controller_file::{ControllerFile, ModelSource};
use mpcfolio_core::data::{import_csv, read_npz, write_npz, CsvImport};
use mpcfolio_core::plugin::Registry;
use mpcfolio_core::portfolio::Portfolio;
use mpcfolio_core::space::ConfigSpace;
use mpcfolio_urdf::mjcf::{geom_names, rewrite_mjcf, MjcfEdits};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A harness: bytes in, a panic only on a defect; true when the reader accepted the input.
pub type Harness = fn(&[u8]) -> bool;

/// Every harness by name; the name is also its corpus folder under `fuzz/corpus/`.
pub const HARNESSES: &[(&str, Harness)] = &[
    ("npz", npz),
    ("csv", csv),
    ("configspace_json", configspace_json),
    ("space_json", space_json),
    ("portfolio", portfolio),
    ("controller", controller),
    ("urdf", urdf),
    ("mjcf_rewrite", mjcf_rewrite),
];

pub fn harness(name: &str) -> Option<Harness> {
    HARNESSES.iter().find(|(n, _)| *n == name).map(|(_, h)| *h)
}

/// The committed seed corpus of one harness.
pub fn corpus_dir(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("corpus")
        .join(name)
}

/// A scratch directory for the readers that take a path; in memory where the machine has one.
fn scratch() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = Path::new("/dev/shm");
        let builder = tempfile::Builder::new()
            .prefix("mpcfolio-fuzz-")
            .tempdir_in(shm);
        builder
            .or_else(|_| tempfile::tempdir())
            .expect("a scratch directory")
    })
    .path()
}

/// Writes `data` to a file of the scratch directory, unique per thread.
fn scratch_file(data: &[u8], extension: &str) -> PathBuf {
    let id = format!("{:?}", std::thread::current().id())
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .collect::<String>();
    let path = scratch().join(format!("input-{id}.{extension}"));
    std::fs::write(&path, data).expect("the scratch directory is writable");
    path
}

/// `.npz` datasets: a dataset that reads must write and read back the same.
pub fn npz(data: &[u8]) -> bool {
    let path = scratch_file(data, "npz");
    if let Ok(dataset) = read_npz(&path) {
        let again = path.with_extension("again.npz");
        write_npz(&dataset, &again).expect("a dataset that was read can be written");
        let back = read_npz(&again).expect("a written dataset reads back");
        assert_eq!(back.trajectories(), dataset.trajectories());
        assert_eq!(back.system(), dataset.system());
        std::fs::remove_file(&again).ok();
        return true;
    }
    false
}

/// CSV trajectories: the first byte picks the import options (wide or long format, time column
/// or fixed dt); an imported dataset is finite and has the columns asked for.
pub fn csv(data: &[u8]) -> bool {
    let (&mode, text) = match data.split_first() {
        Some(split) => split,
        None => return false,
    };
    let path = scratch_file(text, "csv");
    let spec = CsvImport {
        files: vec![path],
        states: (mode & 1 == 1).then(|| vec!["x".to_string(), "v".to_string()]),
        controls: vec!["u".to_string()],
        trajectory_column: (mode & 2 == 2).then(|| "id".to_string()),
        time_column: (mode & 4 == 4).then(|| "t".to_string()),
        dt: (mode & 4 == 0).then_some(0.1),
    };
    if let Ok(dataset) = import_csv(&spec) {
        assert_eq!(dataset.system().m(), 1);
        for t in dataset.trajectories() {
            assert!(t.states.iter().chain(&t.controls).all(|v| v.is_finite()));
        }
        return true;
    }
    false
}

/// Properties of every space that parses: its default and a sample are valid configurations,
/// and our own format round-trips.
fn check_space(space: &ConfigSpace) {
    space
        .validate(&space.default_configuration())
        .expect("the default configuration is valid");
    let mut rng = mpcfolio_core::rng::seeded(0);
    for config in space.sample_n(&mut rng, 4) {
        space.validate(&config).expect("a sample is valid");
    }
    let json = space.to_json();
    let back = ConfigSpace::from_json(&json).expect("our own format reads back");
    assert_eq!(back.to_json(), json);
}

/// ConfigSpace's JSON format.
pub fn configspace_json(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    if let Ok(space) = ConfigSpace::from_configspace_json_str(text) {
        check_space(&space);
        ConfigSpace::from_configspace_json(&space.to_configspace_json())
            .expect("a space written as ConfigSpace JSON reads back");
        return true;
    }
    false
}

/// Our own space format.
pub fn space_json(data: &[u8]) -> bool {
    let Ok(json) = serde_json::from_slice::<serde_json::Value>(data) else {
        return false;
    };
    if let Ok(space) = ConfigSpace::from_json(&json) {
        check_space(&space);
        return true;
    }
    false
}

/// Portfolio files: one that reads writes back to the same text.
pub fn portfolio(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    if let Ok(portfolio) = Portfolio::from_json_str(text, "fuzz.json") {
        let written = portfolio.to_json_string();
        let back =
            Portfolio::from_json_str(&written, "written").expect("a written portfolio reads");
        assert_eq!(back.to_json_string(), written);
        return true;
    }
    false
}

fn registry() -> &'static Registry {
    static REGISTRY: OnceLock<Registry> = OnceLock::new();
    REGISTRY.get_or_init(|| {
        let mut registry = Registry::new();
        mpcfolio_benchmarks::register(&mut registry).expect("built-in benchmarks");
        mpcfolio_sysid::register(&mut registry).expect("built-in models");
        mpcfolio_optimizers::register(&mut registry).expect("built-in optimizers");
        registry
    })
}

/// Controller files: read, then built for their benchmark. A model file named inside is not
/// followed, so the harness reads no file but its input.
pub fn controller(data: &[u8]) -> bool {
    let path = scratch_file(data, "json");
    let Ok(file) = ControllerFile::read(&path) else {
        return false;
    };
    if matches!(file.model, ModelSource::File { .. }) {
        return true;
    }
    let Ok(benchmark) = registry().benchmark(&file.benchmark) else {
        return false;
    };
    file.build(registry(), benchmark, &path).is_ok()
}

/// URDF files: a robot that parses and validates writes back to a robot that does too, with the
/// same joint order.
pub fn urdf(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let Ok(robot) = mpcfolio_urdf::parse_urdf("fuzz.urdf", text) else {
        return false;
    };
    if mpcfolio_urdf::validate("fuzz.urdf", &robot).is_err() {
        return false;
    }
    let _ = mpcfolio_urdf::check_geometry_supported("fuzz.urdf", &robot);
    let order = mpcfolio_urdf::joint_order(&robot);
    let written = mpcfolio_urdf::write_urdf(&robot).expect("a valid robot writes");
    let back = mpcfolio_urdf::parse_urdf("written.urdf", &written).expect("written URDF parses");
    mpcfolio_urdf::validate("written.urdf", &back).expect("written URDF validates");
    assert_eq!(mpcfolio_urdf::joint_order(&back), order);
    let mut scaled = robot.clone();
    if let Some(link) = robot.links.first() {
        let _ = mpcfolio_urdf::scale_links("fuzz.urdf", &mut scaled, &[&link.name], 1.5);
    }
    true
}

/// MJCF rewrites: the first byte picks the edits (gravity, and a size scale of the first geom);
/// with no edits the text comes back unchanged, and a rewrite keeps the geoms.
pub fn mjcf_rewrite(data: &[u8]) -> bool {
    let (&mode, rest) = match data.split_first() {
        Some(split) => split,
        None => return false,
    };
    let Ok(xml) = std::str::from_utf8(rest) else {
        return false;
    };
    let Ok(names) = geom_names("fuzz.xml", xml) else {
        let _ = rewrite_mjcf("fuzz.xml", xml, &MjcfEdits::default());
        return false;
    };
    if let Ok(same) = rewrite_mjcf("fuzz.xml", xml, &MjcfEdits::default()) {
        assert_eq!(same, xml, "a rewrite without edits changes nothing");
    }
    let mut edits = MjcfEdits::default();
    if mode & 1 == 1 {
        edits.gravity = Some([0.0, 0.0, -4.9]);
    }
    if let (true, Some(name)) = (mode & 2 == 2, names.first()) {
        edits
            .geom_size_scales
            .push((name.clone(), 0.5 + f64::from(mode >> 2) / 16.0));
    }
    match rewrite_mjcf("fuzz.xml", xml, &edits) {
        Ok(out) => {
            assert_eq!(geom_names("rewritten.xml", &out).ok(), Some(names));
            true
        }
        Err(_) => false,
    }
}
