//! The Gym robot models (`gym==0.26.2`, `gym/envs/mujoco/assets/`): fetched from PyPI by the
//! set-up into a cache directory, never committed, verified against the SHA-256 sums below.

use mpcfolio_core::{Error, Result};
use sha2::{Digest, Sha256};
use std::path::PathBuf;

pub const GYM_VERSION: &str = "0.26.2";
/// SHA-256 of `gym-0.26.2.tar.gz` on PyPI (checked by scripts/fetch-gym-assets.sh).
pub const GYM_SDIST_SHA256: &str =
    "e0d882f4b54f0c65f203104c24ab8a38b039f1289986803c7d02cdbe214fbcc4";

/// (file, SHA-256) of every model the benchmarks use.
pub const MODEL_FILES: [(&str, &str); 11] = [
    (
        "ant.xml",
        "cd5f83ef0ea35b0969e65d360c5bacd5b74ccaef6b27e4433b5168c605e3e2be",
    ),
    (
        "half_cheetah.xml",
        "11797a5d69e8ac955e89ca6fdd3a0087f1c990094fda401ac51420de1b6c5494",
    ),
    (
        "hopper.xml",
        "eed30df9d9a4511911f58f3efaa7aefc2d17de77b03b8a2e4e21c960f3784862",
    ),
    (
        "humanoid.xml",
        "28ddce0cefce55d9d7f1a54eb4a1f229fda1d4630828a95871e8ae620e367e7f",
    ),
    (
        "humanoidstandup.xml",
        "c135edbf02a7b59a8371ba244e8c27a720aa4d8cf502f68157598e0b1106cb33",
    ),
    (
        "inverted_double_pendulum.xml",
        "57d1254a8c0f5300e6102b086396c5a6ef4c30192d72ed7c0cfae1f6b7187be6",
    ),
    (
        "inverted_pendulum.xml",
        "2c5d541211fe7f4a487f11301f2b4c1cdc0a88e0e8be3b71d0515cda5e7211d4",
    ),
    (
        "pusher.xml",
        "e82298df4e34e6c424f220c20af6247b2f1e86c8820c1ef62e81b5d11b2bfe6e",
    ),
    (
        "reacher.xml",
        "8d3cd344fd96db12f939716e47a84bb67102a349f6e3c0db519c1125bf76fdbc",
    ),
    (
        "swimmer.xml",
        "8b9baf0041aa0665b62ddcdcdd332df9f974549cd2a17d8a132ec7098a9c3fbb",
    ),
    (
        "walker2d.xml",
        "83b35f460ba514454c0355e9b4d54387b08a54a34e82173f5e16dc6444974635",
    ),
];

pub const FETCH_HINT: &str =
    "run `scripts/fetch-gym-assets.sh` (or `make assets`; it downloads gym==0.26.2 from PyPI \
     with pip) or point MPCFOLIO_GYM_ASSETS at a directory holding gym's \
     gym/envs/mujoco/assets/*.xml";

/// `$MPCFOLIO_GYM_ASSETS`, else `$XDG_CACHE_HOME/mpcfolio/gym-0.26.2`, else
/// `~/.cache/mpcfolio/gym-0.26.2`.
pub fn assets_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("MPCFOLIO_GYM_ASSETS") {
        return PathBuf::from(dir);
    }
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(|| PathBuf::from(".cache"));
    cache.join("mpcfolio").join(format!("gym-{GYM_VERSION}"))
}

/// The verified text of one model file, e.g. `hopper.xml`, and its path.
pub fn read_model(file: &str) -> Result<(PathBuf, String)> {
    let expected = MODEL_FILES
        .iter()
        .find(|(f, _)| *f == file)
        .map(|(_, sha)| *sha)
        .ok_or_else(|| Error::invalid("gym assets", file, "not one of gym's model files"))?;
    let path = assets_dir().join(file);
    let bytes = std::fs::read(&path).map_err(|e| {
        Error::invalid(
            path.display().to_string(),
            "gym asset",
            format!("cannot read it ({e}); {FETCH_HINT}"),
        )
    })?;
    let actual = hex(&Sha256::digest(&bytes));
    if actual != expected {
        return Err(Error::invalid(
            path.display().to_string(),
            "SHA-256",
            format!(
                "is {actual}, gym {GYM_VERSION}'s file is {expected}: not the model the \
                 benchmarks are defined on; {FETCH_HINT}"
            ),
        ));
    }
    let text = String::from_utf8(bytes)
        .map_err(|_| Error::invalid(path.display().to_string(), "text", "not UTF-8"))?;
    Ok((path, text))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// True when every model file is present (not verified; `read_model` verifies).
pub fn available() -> bool {
    let dir = assets_dir();
    MODEL_FILES.iter().all(|(f, _)| dir.join(f).is_file())
}
