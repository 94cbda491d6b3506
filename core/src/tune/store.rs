//! Append-only JSON-lines logs and an exclusive lock on a run directory.
//!
//! Every record is one line written with a single `write` and synced before the call returns,
//! so a finished trial survives any later crash. A kill in the middle of a write can leave a
//! final line without its newline: that record was never acknowledged, so opening the log
//! drops it. Any other unreadable line is corruption and an error naming the file and line.

use crate::{Error, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub struct JsonLog {
    path: PathBuf,
    file: File,
}

impl JsonLog {
    /// Opens (creating if absent) and returns the records already there.
    pub fn open<T: DeserializeOwned>(path: &Path) -> Result<(Self, Vec<T>)> {
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        let mut text = String::new();
        file.read_to_string(&mut text)
            .map_err(|e| Error::io(path, e))?;
        let complete = match text.rfind('\n') {
            Some(i) => i + 1,
            None => 0,
        };
        if complete < text.len() {
            // A torn final record: never acknowledged, so it is dropped.
            file.set_len(complete as u64)
                .map_err(|e| Error::io(path, e))?;
            file.seek(SeekFrom::End(0))
                .map_err(|e| Error::io(path, e))?;
        }
        let records = parse_lines(path, &text[..complete])?;
        Ok((
            JsonLog {
                path: path.to_path_buf(),
                file,
            },
            records,
        ))
    }

    pub fn append<T: Serialize>(&mut self, record: &T) -> Result<()> {
        let mut line = serde_json::to_string(record).expect("records serialise");
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|()| self.file.sync_data())
            .map_err(|e| Error::io(&self.path, e))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The complete records of a log, read without opening it for writing (a torn final line,
/// perhaps being written right now by the run, is left alone and not returned).
pub fn read_records<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(path, e)),
    };
    let complete = text.rfind('\n').map_or(0, |i| i + 1);
    parse_lines(path, &text[..complete])
}

/// The records of whole lines; an unreadable one is an error naming the file and line.
fn parse_lines<T: DeserializeOwned>(path: &Path, text: &str) -> Result<Vec<T>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, line)| {
            serde_json::from_str(line).map_err(|e| {
                Error::invalid(
                    path.display().to_string(),
                    format!("line {}", i + 1),
                    e.to_string(),
                )
            })
        })
        .collect()
}

/// An exclusive lock on a run directory, held while a command reads and extends its state, so
/// two commands on one directory never interleave. Released on drop (and by the OS on a kill).
pub struct DirLock {
    _file: File,
}

impl DirLock {
    pub fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(".lock");
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        file.lock().map_err(|e| Error::io(&path, e))?;
        Ok(DirLock { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    #[test]
    fn appends_survive_reopen_and_torn_lines_are_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("trials.jsonl");
        {
            let (mut log, old) = JsonLog::open::<Value>(&p).unwrap();
            assert!(old.is_empty());
            log.append(&json!({"id": 0})).unwrap();
            log.append(&json!({"id": 1})).unwrap();
        }
        // Simulate a kill half-way through a third record.
        let mut f = OpenOptions::new().append(true).open(&p).unwrap();
        f.write_all(b"{\"id\": 2, \"co").unwrap();
        drop(f);
        let (mut log, old) = JsonLog::open::<Value>(&p).unwrap();
        assert_eq!(old, vec![json!({"id": 0}), json!({"id": 1})]);
        log.append(&json!({"id": 2})).unwrap();
        let (_, again) = JsonLog::open::<Value>(&p).unwrap();
        assert_eq!(again.len(), 3);
        assert_eq!(again[2], json!({"id": 2}));
    }

    #[test]
    fn corrupt_complete_lines_are_errors_naming_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("trials.jsonl");
        std::fs::write(&p, "{\"id\": 0}\nnot json\n").unwrap();
        let err = JsonLog::open::<Value>(&p).err().unwrap().to_string();
        assert!(
            err.contains("trials.jsonl") && err.contains("line 2"),
            "{err}"
        );
    }

    #[test]
    fn lock_is_exclusive() {
        let dir = tempfile::tempdir().unwrap();
        let held = DirLock::acquire(dir.path()).unwrap();
        let f = File::options()
            .write(true)
            .open(dir.path().join(".lock"))
            .unwrap();
        assert!(
            f.try_lock().is_err(),
            "a second lock waits while the first is held"
        );
        drop(held);
        assert!(f.try_lock().is_ok());
    }
}
