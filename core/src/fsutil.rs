//! Writes that never leave a half-written file: write to a temporary file in the target's
//! directory, flush, then rename over the target.

use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

pub fn write_atomic<F>(path: &Path, write: F) -> Result<()>
where
    F: FnOnce(&mut std::io::BufWriter<&std::fs::File>) -> Result<()>,
{
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    remove_stale_temporaries(dir);
    let tmp = tempfile::Builder::new()
        .prefix(&format!("{TMP_PREFIX}{}-", std::process::id()))
        .suffix(".tmp")
        .tempfile_in(dir)
        .map_err(|e| Error::io(dir, e))?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file());
        write(&mut w)?;
        w.flush().map_err(|e| Error::io(path, e))?;
    }
    // Temporary files are private (0600); a result file is as readable as any other.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))
            .map_err(|e| Error::io(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// Temporaries are `.mpcfolio-<pid>-<random>.tmp`, beside their target.
const TMP_PREFIX: &str = ".mpcfolio-";

/// Removes the temporaries in `dir` that a process which no longer runs left behind (killed, or
/// stopped by a write fault, mid-write). Best effort: a file that cannot be removed stays.
fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(rest) = name
            .strip_prefix(TMP_PREFIX)
            .and_then(|r| r.strip_suffix(".tmp"))
        else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if !process_alive(pid) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        // Without /proc, keep every temporary rather than risk removing a live one.
        true
    }
}

pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Refuses an output path that names one of the command's inputs (compared as canonical
/// paths, so `./a.csv` and `a.csv` are one file): writing it would destroy the input.
pub fn refuse_overwriting_inputs(output: &Path, inputs: &[&Path], context: &str) -> Result<()> {
    let canonical = |p: &Path| -> Option<std::path::PathBuf> {
        if let Ok(c) = std::fs::canonicalize(p) {
            return Some(c);
        }
        // Not there yet: its directory's canonical form and its name.
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        Some(std::fs::canonicalize(dir).ok()?.join(p.file_name()?))
    };
    let Some(out) = canonical(output) else {
        return Ok(());
    };
    for input in inputs {
        if canonical(input).as_deref() == Some(out.as_path()) {
            return Err(Error::invalid(
                context,
                output.display().to_string(),
                format!(
                    "the output is the input {}: writing it would destroy the input; choose \
                     another output",
                    input.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Memory the machine can give now (Linux's MemAvailable), if known.
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// Refuses a request that needs more memory than is available, before anything is allocated;
/// the error names `field` and both figures.
pub fn check_memory(bytes: u128, context: &str, field: &str) -> Result<()> {
    let Some(available) = available_memory() else {
        return Ok(());
    };
    if bytes > u128::from(available) {
        return Err(Error::invalid(
            context,
            field,
            format!(
                "needs about {} of memory, and {} is available",
                human_bytes(bytes),
                human_bytes(u128::from(available))
            ),
        ));
    }
    Ok(())
}

/// A count of bytes in the largest unit that keeps it ≥ 1 (1.5 GiB).
pub fn human_bytes(bytes: u128) -> String {
    const UNITS: [&str; 7] = ["B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
    let mut v = bytes as f64;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if unit + 1 == UNITS.len() && v >= 1024.0 {
        return format!("{v:.3e} {}", UNITS[unit]);
    }
    format!("{v:.1} {}", UNITS[unit])
}

/// Refuses a count above a documented cap; the error names `field`, the count and the cap.
pub fn check_cap(count: u128, cap: u128, context: &str, field: &str) -> Result<()> {
    if count > cap {
        return Err(Error::invalid(
            context,
            field,
            format!("{count} is more than the cap of {cap}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_requests_are_refused_with_their_figures() {
        assert_eq!(human_bytes(1536), "1.5 KiB");
        assert_eq!(human_bytes(3 << 30), "3.0 GiB");
        let e = check_memory(u128::MAX, "data generate", "--trajs")
            .unwrap_err()
            .to_string();
        assert!(e.contains("--trajs") && e.contains("available"), "{e}");
        check_memory(1024, "x", "y").unwrap();
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.csv");
        std::fs::write(&input, "x\n").unwrap();
        let same = dir.path().join(".").join("in.csv");
        let e = refuse_overwriting_inputs(&same, &[&input], "data import-csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("destroy the input"), "{e}");
        refuse_overwriting_inputs(&dir.path().join("out.npz"), &[&input], "x").unwrap();
    }

    #[test]
    fn a_dead_process_temporaries_are_removed_by_the_next_write_there() {
        let dir = tempfile::tempdir().unwrap();
        // pid_max is at most 2²²: this pid runs nowhere.
        let stale = dir.path().join(".mpcfolio-4999999-a1b2.tmp");
        let live = dir
            .path()
            .join(format!(".mpcfolio-{}-c3d4.tmp", std::process::id()));
        let other = dir.path().join("keep.tmp");
        for f in [&stale, &live, &other] {
            std::fs::write(f, "partial").unwrap();
        }
        write_atomic_bytes(&dir.path().join("out.json"), b"{}").unwrap();
        assert!(!stale.exists(), "a dead process's temporary is removed");
        assert!(live.exists() && other.exists(), "nothing else is touched");
        assert_eq!(std::fs::read(dir.path().join("out.json")).unwrap(), b"{}");
        let e = check_cap(11, 10, "opt ask", "--n").unwrap_err().to_string();
        assert!(e.contains("11") && e.contains("cap of 10"), "{e}");
    }
}
