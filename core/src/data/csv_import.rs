//! Import of recorded trajectories from CSV: either one file per trajectory, or a long format
//! with a trajectory column (the rows of one trajectory are one contiguous block, in file order). Names come from the
//! header.

use super::{Dataset, Provenance, System, Trajectory};
use crate::{Error, Result};
use std::collections::HashMap;
use std::path::PathBuf;

#[derive(Clone, Debug, Default)]
pub struct CsvImport {
    pub files: Vec<PathBuf>,
    /// State columns; by default every column that is not a control, trajectory or time column.
    pub states: Option<Vec<String>>,
    pub controls: Vec<String>,
    pub trajectory_column: Option<String>,
    /// A time column, from which dt is taken when `dt` is not given.
    pub time_column: Option<String>,
    pub dt: Option<f64>,
}

struct Table {
    header: Vec<String>,
    rows: Vec<csv::StringRecord>,
}

fn read_table(path: &PathBuf) -> Result<Table> {
    let file = path.display().to_string();
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| match e.into_kind() {
            csv::ErrorKind::Io(io) => Error::io(path, io),
            other => Error::invalid(&file, "file", format!("{other:?}")),
        })?;
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| Error::invalid(&file, "header", e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        // Line 1 is the header.
        let rec =
            rec.map_err(|e| Error::invalid(&file, format!("line {}", i + 2), e.to_string()))?;
        rows.push(rec);
    }
    Ok(Table { header, rows })
}

fn column(table: &Table, name: &str, file: &str) -> Result<usize> {
    table.header.iter().position(|h| h == name).ok_or_else(|| {
        Error::invalid(
            file,
            format!("column `{name}`"),
            format!("missing; the header has {}", table.header.join(", ")),
        )
    })
}

fn number(rec: &csv::StringRecord, col: usize, name: &str, row: usize, file: &str) -> Result<f64> {
    let cell = rec.get(col).unwrap_or("");
    cell.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| {
            Error::invalid(
                file,
                format!("line {}, column `{name}`", row + 2),
                format!("`{cell}` is not a finite number"),
            )
        })
}

pub fn import_csv(spec: &CsvImport) -> Result<Dataset> {
    if spec.files.is_empty() {
        return Err(Error::invalid("csv import", "files", "no CSV file given"));
    }
    let mut names: Option<(Vec<String>, Vec<String>)> = None;
    let mut trajectories = Vec::new();
    let mut dt_seen: Option<(f64, String)> = None;
    for path in &spec.files {
        let file = path.display().to_string();
        let table = read_table(path)?;
        let mut special: Vec<&str> = spec.controls.iter().map(String::as_str).collect();
        special.extend(spec.trajectory_column.as_deref());
        special.extend(spec.time_column.as_deref());
        let states: Vec<String> = match &spec.states {
            Some(s) => s.clone(),
            None => table
                .header
                .iter()
                .filter(|h| !special.contains(&h.as_str()))
                .cloned()
                .collect(),
        };
        if states.is_empty() {
            return Err(Error::invalid(&file, "header", "no state columns"));
        }
        match &names {
            None => names = Some((states.clone(), spec.controls.clone())),
            Some((s, _)) if *s != states => {
                return Err(Error::invalid(
                    &file,
                    "header",
                    format!("state columns {states:?} differ from the first file's {s:?}"),
                ))
            }
            Some(_) => {}
        }
        let state_cols: Vec<usize> = states
            .iter()
            .map(|s| column(&table, s, &file))
            .collect::<Result<_>>()?;
        let control_cols: Vec<usize> = spec
            .controls
            .iter()
            .map(|s| column(&table, s, &file))
            .collect::<Result<_>>()?;
        let traj_col = spec
            .trajectory_column
            .as_deref()
            .map(|c| column(&table, c, &file))
            .transpose()?;
        let time_col = spec
            .time_column
            .as_deref()
            .map(|c| column(&table, c, &file))
            .transpose()?;

        // Group rows by trajectory id, in order of first appearance. The rows of one
        // trajectory must be one block: an id that comes back after another is more likely two
        // recordings given one id than one trajectory, so it is refused, not merged.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        match traj_col {
            None => groups.push((0..table.rows.len()).collect()),
            Some(c) => {
                let mut index: HashMap<String, usize> = HashMap::new();
                for (r, rec) in table.rows.iter().enumerate() {
                    let id = rec.get(c).unwrap_or("").to_string();
                    let next = groups.len();
                    let g = *index.entry(id.clone()).or_insert(next);
                    if g == next {
                        groups.push(Vec::new());
                    } else if g + 1 != groups.len() {
                        let first = groups[g][0];
                        let last = *groups[g].last().expect("a group has rows");
                        return Err(Error::invalid(
                            &file,
                            format!("line {}, column `{}`", r + 2, table.header[c]),
                            format!(
                                "trajectory `{id}` comes back after other trajectories (it \
                                 also has lines {}–{}); the rows of a trajectory must be \
                                 contiguous",
                                first + 2,
                                last + 2
                            ),
                        ));
                    }
                    groups[g].push(r);
                }
            }
        }
        for rows in groups {
            if let Some(tc) = time_col {
                let times: Vec<f64> = rows
                    .iter()
                    .map(|&r| {
                        number(
                            &table.rows[r],
                            tc,
                            spec.time_column.as_deref().unwrap(),
                            r,
                            &file,
                        )
                    })
                    .collect::<Result<_>>()?;
                for (k, w) in times.windows(2).enumerate() {
                    let step = w[1] - w[0];
                    if step.is_nan() || step <= 0.0 {
                        return Err(Error::invalid(
                            &file,
                            format!(
                                "line {}, column `{}`",
                                rows[k + 1] + 2,
                                spec.time_column.as_deref().unwrap()
                            ),
                            format!(
                                "time {} does not come after {}; times must increase",
                                crate::number::short(w[1]),
                                crate::number::short(w[0])
                            ),
                        ));
                    }
                    match &dt_seen {
                        None => dt_seen = Some((step, format!("{file} line {}", rows[k + 1] + 2))),
                        Some((dt, _)) if (step - dt).abs() > 1e-6 * dt.abs().max(1e-12) + 1e-9 => {
                            return Err(Error::invalid(
                                &file,
                                format!("line {}, column `{}`", rows[k + 1] + 2, spec.time_column.as_deref().unwrap()),
                                format!("time step {step} differs from {dt}; rows must be evenly spaced"),
                            ));
                        }
                        Some(_) => {}
                    }
                }
            }
            let mut xs = Vec::with_capacity(rows.len() * state_cols.len());
            let mut us = Vec::with_capacity(rows.len() * control_cols.len());
            for &r in &rows {
                let rec = &table.rows[r];
                for (c, name) in state_cols.iter().zip(&states) {
                    xs.push(number(rec, *c, name, r, &file)?);
                }
                for (c, name) in control_cols.iter().zip(&spec.controls) {
                    us.push(number(rec, *c, name, r, &file)?);
                }
            }
            trajectories.push((xs, us, file.clone()));
        }
    }
    let (state_names, control_names) = names.expect("at least one file");
    let dt = match (spec.dt, &dt_seen) {
        (Some(dt), _) => dt,
        (None, Some((dt, _))) => *dt,
        (None, None) => {
            return Err(Error::invalid(
                "csv import",
                "dt",
                "give the time step (dt), or a time column with at least two rows",
            ))
        }
    };
    let system = System {
        state_names,
        control_names,
        dt,
    };
    // Names come from the first file's header.
    system.validate().map_err(|e| e.in_file(&spec.files[0]))?;
    let mut out = Vec::with_capacity(trajectories.len());
    for (i, (xs, us, file)) in trajectories.into_iter().enumerate() {
        let t = Trajectory::new(&system, xs, us).map_err(|e| e.in_file(&file))?;
        if t.len() < 2 {
            return Err(Error::invalid(
                &file,
                format!("trajectory {i}"),
                format!("has {} row(s); at least 2 are needed", t.len()),
            ));
        }
        out.push(t);
    }
    let mut provenance = Provenance {
        generator: Some("csv-import".into()),
        ..Default::default()
    };
    provenance.extra.insert(
        "files".into(),
        spec.files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .into(),
    );
    Dataset::new(system, out, provenance)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &std::path::Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn long_format_with_time_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "traj,t,x,v,u\n0,0.0,1,2,0.5\n0,0.1,3,4,0.25\n1,0.0,5,6,1\n1,0.1,7,8,0\n1,0.2,9,10,0\n",
        );
        let d = import_csv(&CsvImport {
            files: vec![p],
            controls: vec!["u".into()],
            trajectory_column: Some("traj".into()),
            time_column: Some("t".into()),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(d.system().state_names, vec!["x", "v"]);
        assert!((d.system().dt - 0.1).abs() < 1e-12);
        assert_eq!(d.trajectories().len(), 2);
        assert_eq!(
            d.trajectories()[1].states,
            vec![5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
        );
        assert_eq!(d.trajectories()[0].controls, vec![0.5, 0.25]);
    }

    #[test]
    fn a_trajectory_id_in_two_blocks_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "a.csv",
            "id,x,u\n1,0,0\n1,1,1\n2,0,0\n2,1,1\n1,2,2\n1,3,3\n",
        );
        let e = import_csv(&CsvImport {
            files: vec![p.clone()],
            controls: vec!["u".into()],
            trajectory_column: Some("id".into()),
            dt: Some(0.1),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert_eq!(
            e,
            format!(
                "{}: line 6, column `id`: trajectory `1` comes back after other trajectories \
                 (it also has lines 2–3); the rows of a trajectory must be contiguous",
                p.display()
            )
        );
    }

    #[test]
    fn one_file_per_trajectory() {
        let dir = tempfile::tempdir().unwrap();
        let a = write(dir.path(), "a.csv", "x,u\n1,0\n2,0\n");
        let b = write(dir.path(), "b.csv", "x,u\n3,1\n4,1\n5,1\n");
        let d = import_csv(&CsvImport {
            files: vec![a, b],
            controls: vec!["u".into()],
            dt: Some(0.5),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(d.trajectories().len(), 2);
        assert_eq!(d.trajectories()[1].len(), 3);
    }

    #[test]
    fn bad_cells_and_columns_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "bad.csv", "x,u\n1,0\nfoo,0\n");
        let spec = |files| CsvImport {
            files,
            controls: vec!["u".into()],
            dt: Some(0.1),
            ..Default::default()
        };
        let err = import_csv(&spec(vec![p])).unwrap_err().to_string();
        assert!(
            err.contains("bad.csv") && err.contains("line 3, column `x`") && err.contains("`foo`"),
            "{err}"
        );
        let p = write(dir.path(), "nou.csv", "x,v\n1,0\n2,0\n");
        let err = import_csv(&spec(vec![p])).unwrap_err().to_string();
        assert!(
            err.contains("nou.csv") && err.contains("column `u`") && err.contains("missing"),
            "{err}"
        );
        let p = write(dir.path(), "nan.csv", "x,u\n1,0\nnan,0\n");
        let err = import_csv(&spec(vec![p])).unwrap_err().to_string();
        assert!(
            err.contains("line 3, column `x`") && err.contains("`nan`"),
            "{err}"
        );
        let p = write(dir.path(), "uneven.csv", "t,x,u\n0,1,0\n0.1,1,0\n0.3,1,0\n");
        let err = import_csv(&CsvImport {
            files: vec![p],
            controls: vec!["u".into()],
            time_column: Some("t".into()),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("line 4, column `t`"), "{err}");
    }
}
