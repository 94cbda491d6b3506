//! The dataset file: an `.npz` archive NumPy reads directly.
//! `states` [S, n] f64, `controls` [S, m] f64, `offsets` [N+1] i64 (trajectory i is rows
//! offsets[i]..offsets[i+1]) and `meta`, a 0-d unicode array holding JSON: the system (state
//! and control names, dt) and the provenance.

use super::{Dataset, Provenance, System, Trajectory};
use crate::{fsutil, Error, Result};
use npyz::npz::{NpzArchive, NpzWriter};
use npyz::zip::write::FileOptions;
use npyz::zip::CompressionMethod;
use npyz::{DType, TypeStr, WriterBuilder};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const FORMAT: &str = "mpcfolio-dataset";
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct Meta {
    format: String,
    version: u32,
    state_names: Vec<String>,
    control_names: Vec<String>,
    dt: f64,
    #[serde(default)]
    provenance: Provenance,
}

pub fn write_npz(dataset: &Dataset, path: &Path) -> Result<()> {
    let system = dataset.system();
    let (n, m) = (system.n() as u64, system.m() as u64);
    let rows = dataset.total_steps() as u64;
    let meta = serde_json::to_string(&Meta {
        format: FORMAT.into(),
        version: FORMAT_VERSION,
        state_names: system.state_names.clone(),
        control_names: system.control_names.clone(),
        dt: system.dt,
        provenance: dataset.provenance.clone(),
    })
    .expect("dataset metadata serialises");
    let mut offsets = Vec::with_capacity(dataset.trajectories().len() + 1);
    offsets.push(0i64);
    for t in dataset.trajectories() {
        offsets.push(offsets.last().unwrap() + t.len() as i64);
    }
    let io = |e: std::io::Error| Error::io(path, e);
    fsutil::write_atomic(path, |w| {
        let mut npz = NpzWriter::new(w);
        // Stored, as `numpy.savez` writes: simulated floats barely compress and deflate costs
        // more time than the simulation.
        let opts = FileOptions::default().compression_method(CompressionMethod::Stored);
        let mut a = npz
            .array::<f64>("states", opts)
            .map_err(io)?
            .default_dtype()
            .shape(&[rows, n])
            .begin_nd()
            .map_err(io)?;
        for t in dataset.trajectories() {
            a.extend(t.states.iter().copied()).map_err(io)?;
        }
        a.finish().map_err(io)?;
        let mut a = npz
            .array::<f64>("controls", opts)
            .map_err(io)?
            .default_dtype()
            .shape(&[rows, m])
            .begin_nd()
            .map_err(io)?;
        for t in dataset.trajectories() {
            a.extend(t.controls.iter().copied()).map_err(io)?;
        }
        a.finish().map_err(io)?;
        let mut a = npz
            .array::<i64>("offsets", opts)
            .map_err(io)?
            .default_dtype()
            .shape(&[offsets.len() as u64])
            .begin_nd()
            .map_err(io)?;
        a.extend(offsets.iter().copied()).map_err(io)?;
        a.finish().map_err(io)?;
        let utf32: TypeStr = format!("<U{}", meta.chars().count().max(1))
            .parse()
            .expect("valid unicode type string");
        let mut a = npz
            .array::<str>("meta", opts)
            .map_err(io)?
            .dtype(DType::Plain(utf32))
            .shape(&[])
            .begin_nd()
            .map_err(io)?;
        a.push(meta.as_str()).map_err(io)?;
        a.finish().map_err(io)?;
        npz.zip_writer().finish().map_err(|e| io(e.into()))?;
        Ok(())
    })
}

pub fn read_npz(path: &Path) -> Result<Dataset> {
    let file = path.display().to_string();
    let bad = |field: &str, msg: String| Error::invalid(file.clone(), field, msg);
    let mut npz = NpzArchive::open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::io(path, e)
        } else {
            bad("archive", format!("not a readable .npz file ({e})"))
        }
    })?;
    // Under cargo-fuzz, mutated inputs would almost never get past a CRC-32, so the fuzzer
    // skips it to reach the readers behind it (the CRC check has its own tests).
    #[cfg(not(fuzzing))]
    verify_checksums(&mut npz, &file)?;
    let meta: String = open(&mut npz, "meta", &file)?
        .into_vec::<String>()
        .map_err(|e| bad("meta", format!("not a unicode string array ({e})")))?
        .into_iter()
        .next()
        .ok_or_else(|| bad("meta", "empty array".into()))?;
    let meta: Meta =
        serde_json::from_str(&meta).map_err(|e| bad("meta", format!("invalid JSON: {e}")))?;
    if meta.format != FORMAT || meta.version > FORMAT_VERSION {
        return Err(bad(
            "meta.format",
            format!(
                "`{}` version {} is not {FORMAT} version ≤ {FORMAT_VERSION}",
                meta.format, meta.version
            ),
        ));
    }
    let system = System {
        state_names: meta.state_names,
        control_names: meta.control_names,
        dt: meta.dt,
    };
    system.validate().map_err(|e| e.in_file(path))?;
    let (n, m) = (system.n(), system.m());
    let states = read_matrix(open(&mut npz, "states", &file)?, "states", n, &file)?;
    let controls = read_matrix(open(&mut npz, "controls", &file)?, "controls", m, &file)?;
    let offsets_file = open(&mut npz, "offsets", &file)?;
    if offsets_file.shape().len() != 1 {
        return Err(bad(
            "offsets",
            format!("shape {:?} is not 1-D", offsets_file.shape()),
        ));
    }
    let offsets: Vec<i64> = offsets_file
        .into_vec::<i64>()
        .map_err(|e| bad("offsets", format!("not an int64 array ({e})")))?;
    let rows = states.len() / n;
    if m > 0 && controls.len() / m != rows {
        return Err(bad(
            "controls",
            format!("{} rows but states has {rows}", controls.len() / m),
        ));
    }
    if offsets.len() < 2 || offsets[0] != 0 || *offsets.last().unwrap() != rows as i64 {
        return Err(bad(
            "offsets",
            format!("must run from 0 to the {rows} rows of states, got {offsets:?}"),
        ));
    }
    let mut trajectories = Vec::with_capacity(offsets.len() - 1);
    for (i, w) in offsets.windows(2).enumerate() {
        if w[1] < w[0] {
            return Err(bad(
                "offsets",
                format!("decrease at index {} ({} → {})", i + 1, w[0], w[1]),
            ));
        }
        let (a, b) = (w[0] as usize, w[1] as usize);
        let t = Trajectory::new(
            &system,
            states[a * n..b * n].to_vec(),
            controls[a * m..b * m].to_vec(),
        )
        .map_err(|e| e.in_file(path))?;
        trajectories.push(t);
    }
    Dataset::new(system, trajectories, meta.provenance).map_err(|e| e.in_file(path))
}

/// Reads every member to its end, which is where the zip reader compares the CRC-32 (an array
/// parser reads only the bytes its header promises, so a damaged member would pass unseen).
fn verify_checksums<R: std::io::Read + std::io::Seek>(
    npz: &mut NpzArchive<R>,
    file: &str,
) -> Result<()> {
    let zip = npz.zip_archive();
    for i in 0..zip.len() {
        let mut member = zip.by_index(i).map_err(|e| {
            Error::invalid(file, format!("member {i}"), format!("unreadable ({e})"))
        })?;
        let name = member.name().trim_end_matches(".npy").to_string();
        if let Err(e) = std::io::copy(&mut member, &mut std::io::sink()) {
            let why = if e.to_string().contains("checksum") {
                "damaged: its CRC-32 does not match the archive's (the file is corrupt)".to_string()
            } else {
                format!("unreadable ({e})")
            };
            return Err(Error::invalid(file, name, why));
        }
    }
    Ok(())
}

fn open<'a, R: std::io::Read + std::io::Seek>(
    npz: &'a mut NpzArchive<R>,
    name: &str,
    file: &str,
) -> Result<npyz::NpyFile<npyz::zip::read::ZipFile<'a>>> {
    npz.by_name(name)
        .map_err(|e| Error::invalid(file, name, format!("unreadable array ({e})")))?
        .ok_or_else(|| Error::invalid(file, name, "array missing from the archive"))
}

fn read_matrix<R: std::io::Read>(
    array: npyz::NpyFile<R>,
    name: &str,
    cols: usize,
    file: &str,
) -> Result<Vec<f64>> {
    let shape = array.shape().to_vec();
    if shape.len() != 2 || shape[1] as usize != cols {
        return Err(Error::invalid(
            file,
            name,
            format!("shape {shape:?} is not [rows, {cols}] as meta's names say"),
        ));
    }
    if array.order() != npyz::Order::C {
        return Err(Error::invalid(file, name, "Fortran order is not supported"));
    }
    array
        .into_vec::<f64>()
        .map_err(|e| Error::invalid(file, name, format!("not a float64 array ({e})")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Dataset {
        let s = System::new(&["θ", "ω"], &["u"], 0.05).unwrap();
        let t1 =
            Trajectory::new(&s, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0], vec![0.5, -0.5, 0.0]).unwrap();
        let t2 = Trajectory::new(&s, vec![-1.0, 0.25, 7.0, 8.0], vec![1.5, 0.0]).unwrap();
        let mut prov = Provenance {
            benchmark: Some("test".into()),
            seed: Some(3),
            ..Default::default()
        };
        prov.extra.insert("note".into(), "ünïcode ✓".into());
        Dataset::new(s, vec![t1, t2], prov).unwrap()
    }

    #[test]
    fn a_damaged_member_is_refused_naming_the_file_and_the_array() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npz");
        write_npz(&sample(), &p).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        // The states array's data: after its .npy header (the first magic in the archive).
        let magic = bytes.windows(6).position(|w| w == b"\x93NUMPY").unwrap();
        let header = u16::from_le_bytes([bytes[magic + 8], bytes[magic + 9]]) as usize;
        let data = magic + 10 + header;
        bytes[data + 3] ^= 0x40;
        bytes[data + 11] ^= 0x01;
        std::fs::write(&p, &bytes).unwrap();
        let e = read_npz(&p).unwrap_err().to_string();
        assert!(
            e.contains("d.npz") && e.contains("states") && e.contains("CRC-32"),
            "{e}"
        );
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npz");
        let d = sample();
        write_npz(&d, &p).unwrap();
        let back = read_npz(&p).unwrap();
        assert_eq!(back, d);
        assert_eq!(back.content_hash(), d.content_hash());
        let leftovers: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(leftovers.len(), 1, "no temporary file is left behind");
    }

    #[test]
    fn truncated_and_foreign_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npz");
        write_npz(&sample(), &p).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let cut = dir.path().join("cut.npz");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_npz(&cut).unwrap_err().to_string();
        assert!(err.contains("cut.npz"), "{err}");
        let txt = dir.path().join("t.npz");
        std::fs::write(&txt, "hello").unwrap();
        let err = read_npz(&txt).unwrap_err().to_string();
        assert!(err.contains("t.npz: archive: not a readable .npz"), "{err}");
        let err = read_npz(&dir.path().join("missing.npz"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing.npz"), "{err}");
    }
}
