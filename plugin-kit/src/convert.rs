//! Conversions between the native vocabulary and the FFI types, shared by both sides.

use crate::ffi::{FfiDataset, FfiResult, FfiRng};
use abi_stable::std_types::{RErr, ROk, RString, RVec};
use mpcfolio_core::data::{Dataset, Provenance, System, Trajectory};
use mpcfolio_core::rng::Rng;
use mpcfolio_core::space::{ConfigSpace, Configuration, ValidConfig};
use rand_chacha::rand_core::SeedableRng;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Runs `f`, turning a panic into an error: no panic may unwind across the boundary.
pub fn guard<T>(what: &str, f: impl FnOnce() -> Result<T, String>) -> FfiResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => ROk(v),
        Ok(Err(e)) => RErr(RString::from(e)),
        Err(payload) => RErr(RString::from(format!(
            "{what} panicked: {}",
            panic_message(payload.as_ref())
        ))),
    }
}

pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(a panic without a message)".into()
    }
}

pub fn to_json_text<T: serde::Serialize + ?Sized>(v: &T) -> Result<RString, String> {
    serde_json::to_string(v)
        .map(RString::from)
        .map_err(|e| e.to_string())
}

pub fn parse_json(what: &str, text: &str) -> Result<serde_json::Value, String> {
    serde_json::from_str(text).map_err(|e| format!("{what} is not valid JSON ({e}): {text:.200}"))
}

pub fn from_json<T: serde::de::DeserializeOwned>(
    what: &str,
    v: &serde_json::Value,
) -> Result<T, String> {
    serde_json::from_value(v.clone()).map_err(|e| format!("{what}: {e}: {v:.200}"))
}

pub fn config_from_text(space: &ConfigSpace, text: &str) -> Result<Configuration, String> {
    let json = parse_json("configuration", text)?;
    space
        .configuration_from_json(&json)
        .map_err(|e| e.to_string())
}

/// A configuration from JSON text, checked against its space (a plugin's entry points take
/// only checked ones).
pub fn checked_config(space: &ConfigSpace, text: &str) -> Result<ValidConfig, String> {
    let config = config_from_text(space, text)?;
    space.check(&config).map_err(|e| e.to_string())
}

/// A configuration from JSON text, with the hyperparameters it leaves out at their defaults
/// (for options such as a simulator's, where a partial configuration is the usual call).
pub fn config_with_defaults(space: &ConfigSpace, text: &str) -> Result<Configuration, String> {
    let json = parse_json("configuration", text)?;
    let object = json
        .as_object()
        .ok_or_else(|| format!("configuration: expected an object, got {json:.200}"))?;
    let mut full = space.default_configuration().to_json();
    if let Some(full) = full.as_object_mut() {
        for (k, v) in object {
            full.insert(k.clone(), v.clone());
        }
    }
    space
        .configuration_from_json(&full)
        .map_err(|e| e.to_string())
}

pub fn dataset_to_ffi(data: &Dataset) -> Result<FfiDataset, String> {
    let mut states = Vec::new();
    let mut controls = Vec::new();
    let mut lengths = Vec::new();
    for traj in data.trajectories() {
        states.extend_from_slice(&traj.states);
        controls.extend_from_slice(&traj.controls);
        lengths.push(traj.len() as u64);
    }
    Ok(FfiDataset {
        system: to_json_text(data.system())?,
        provenance: to_json_text(&data.provenance)?,
        states: RVec::from(states),
        controls: RVec::from(controls),
        lengths: RVec::from(lengths),
    })
}

pub fn dataset_from_ffi(data: &FfiDataset) -> Result<Dataset, String> {
    let system: System = from_json("dataset system", &parse_json("system", &data.system)?)?;
    let provenance: Provenance = from_json(
        "dataset provenance",
        &parse_json("provenance", &data.provenance)?,
    )?;
    let (n, m) = (system.n(), system.m());
    let rows: u64 = data.lengths.iter().sum();
    if data.states.len() as u64 != rows * n as u64 || data.controls.len() as u64 != rows * m as u64
    {
        return Err(format!(
            "dataset: {} state and {} control values for {rows} rows of {n} states and {m} controls",
            data.states.len(),
            data.controls.len()
        ));
    }
    let mut trajectories = Vec::with_capacity(data.lengths.len());
    let mut row = 0usize;
    for &len in data.lengths.iter() {
        let len = len as usize;
        let states = data.states[row * n..(row + len) * n].to_vec();
        let controls = data.controls[row * m..(row + len) * m].to_vec();
        trajectories.push(Trajectory::new(&system, states, controls).map_err(|e| e.to_string())?);
        row += len;
    }
    Dataset::new(system, trajectories, provenance).map_err(|e| e.to_string())
}

pub fn rng_to_ffi(rng: &Rng) -> FfiRng {
    let pos = rng.get_word_pos();
    FfiRng {
        seed: rng.get_seed(),
        stream: rng.get_stream(),
        word_pos_lo: pos as u64,
        word_pos_hi: (pos >> 64) as u64,
    }
}

pub fn rng_from_ffi(r: &FfiRng) -> Rng {
    let mut rng = Rng::from_seed(r.seed);
    rng.set_stream(r.stream);
    rng.set_word_pos(word_pos(r));
    rng
}

pub fn word_pos(r: &FfiRng) -> u128 {
    (u128::from(r.word_pos_hi) << 64) | u128::from(r.word_pos_lo)
}

/// Flat (lower, upper) pairs.
pub fn bounds_to_flat(bounds: &[(f64, f64)]) -> RVec<f64> {
    bounds.iter().flat_map(|&(lo, hi)| [lo, hi]).collect()
}

pub fn bounds_from_flat(flat: &[f64]) -> Vec<(f64, f64)> {
    flat.chunks(2).map(|p| (p[0], p[1])).collect()
}

/// A string field of a JSON object, named in the error.
pub fn str_field<'a>(what: &str, v: &'a serde_json::Value, field: &str) -> Result<&'a str, String> {
    v.get(field)
        .and_then(|f| f.as_str())
        .ok_or_else(|| format!("{what}: field `{field}` is missing or not a string"))
}

pub fn bool_field(
    what: &str,
    v: &serde_json::Value,
    obj: &str,
    field: &str,
) -> Result<bool, String> {
    v.get(obj)
        .and_then(|o| o.get(field))
        .and_then(|f| f.as_bool())
        .ok_or_else(|| format!("{what}: field `{obj}.{field}` is missing or not a bool"))
}

pub fn space_field(what: &str, v: &serde_json::Value) -> Result<ConfigSpace, String> {
    let space = v
        .get("space")
        .ok_or_else(|| format!("{what}: field `space` is missing"))?;
    ConfigSpace::from_json(space).map_err(|e| format!("{what}: field `space`: {e}"))
}
