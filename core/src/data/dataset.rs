use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Named state and control dimensions and the time step between rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct System {
    pub state_names: Vec<String>,
    pub control_names: Vec<String>,
    pub dt: f64,
}

impl System {
    pub fn new(state_names: &[&str], control_names: &[&str], dt: f64) -> Result<Self> {
        let system = System {
            state_names: state_names.iter().map(|s| s.to_string()).collect(),
            control_names: control_names.iter().map(|s| s.to_string()).collect(),
            dt,
        };
        system.validate()?;
        Ok(system)
    }

    pub fn n(&self) -> usize {
        self.state_names.len()
    }

    pub fn m(&self) -> usize {
        self.control_names.len()
    }

    pub fn validate(&self) -> Result<()> {
        check_dt("system", "dt", self.dt)?;
        if self.state_names.is_empty() {
            return Err(Error::invalid(
                "system",
                "state_names",
                "no state dimensions",
            ));
        }
        let mut seen = std::collections::HashSet::new();
        for name in self.state_names.iter().chain(&self.control_names) {
            if name.is_empty() {
                return Err(Error::invalid("system", "names", "an empty dimension name"));
            }
            if !seen.insert(name.as_str()) {
                return Err(Error::invalid(
                    "system",
                    "names",
                    format!("dimension name `{name}` appears twice"),
                ));
            }
        }
        Ok(())
    }
}

/// One trajectory: `states` is T×n and `controls` T×m, both row-major; `controls[t]` is applied
/// at `states[t]`, and the last control row is unused.
/// The longest time step a dataset or simulation may have: an hour. Control of a robot at
/// coarser steps is not what this is for, and a bound keeps step × count arithmetic finite.
pub const MAX_DT: f64 = 3600.0;

/// Checks a time step: finite, > 0 and at most [`MAX_DT`]; `context` and `field` name it.
pub fn check_dt(context: &str, field: &str, dt: f64) -> Result<()> {
    if dt.is_finite() && dt > 0.0 && dt <= MAX_DT {
        Ok(())
    } else {
        Err(Error::invalid(
            context,
            field,
            format!(
                "must be a number of seconds > 0 and ≤ {MAX_DT}, got {}",
                crate::number::short(dt)
            ),
        ))
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub states: Vec<f64>,
    pub controls: Vec<f64>,
    len: usize,
    // Row widths, kept so row access in hot loops needs no division.
    n: usize,
    m: usize,
}

impl Trajectory {
    /// Checks shapes against the system (finite values are checked by `Dataset::new`).
    pub fn new(system: &System, states: Vec<f64>, controls: Vec<f64>) -> Result<Self> {
        let (n, m) = (system.n(), system.m());
        if !states.len().is_multiple_of(n) {
            return Err(Error::invalid(
                "trajectory",
                "states",
                format!(
                    "{} values is not a whole number of rows of {n}",
                    states.len()
                ),
            ));
        }
        let len = states.len() / n;
        if controls.len() != len * m {
            return Err(Error::invalid(
                "trajectory",
                "controls",
                format!(
                    "{} values, expected {len} rows × {m} = {}",
                    controls.len(),
                    len * m
                ),
            ));
        }
        Ok(Trajectory {
            states,
            controls,
            len,
            n,
            m,
        })
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub fn state(&self, t: usize) -> &[f64] {
        &self.states[t * self.n..(t + 1) * self.n]
    }

    #[inline]
    pub fn control(&self, t: usize) -> &[f64] {
        &self.controls[t * self.m..(t + 1) * self.m]
    }
}

/// Where a dataset came from, kept with it in its file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub benchmark: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Anything else a producer wants to record (e.g. the CSV files imported).
    #[serde(default, skip_serializing_if = "serde_json::Map::is_empty")]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// (min, max) of one dimension.
pub type Range = (f64, f64);

/// A validated set of trajectories of one system.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    system: System,
    trajectories: Vec<Trajectory>,
    pub provenance: Provenance,
}

impl Dataset {
    /// Validates: a valid system, at least one trajectory, each with at least two steps and
    /// only finite values. Errors name the trajectory, row and dimension.
    pub fn new(
        system: System,
        trajectories: Vec<Trajectory>,
        provenance: Provenance,
    ) -> Result<Self> {
        system.validate()?;
        if trajectories.is_empty() {
            return Err(Error::invalid("dataset", "trajectories", "no trajectories"));
        }
        let (n, m) = (system.n(), system.m());
        for (i, traj) in trajectories.iter().enumerate() {
            if traj.n != n || traj.m != m || traj.states.len() != traj.len * n {
                return Err(Error::invalid(
                    "dataset",
                    format!("trajectory {i}"),
                    format!("shape does not match the system ({n} states, {m} controls)"),
                ));
            }
            if traj.len < 2 {
                return Err(Error::invalid(
                    "dataset",
                    format!("trajectory {i}"),
                    format!("has {} step(s); at least 2 are needed", traj.len),
                ));
            }
            check_finite(&traj.states, n, &system.state_names, i, "states")?;
            check_finite(&traj.controls, m, &system.control_names, i, "controls")?;
        }
        Ok(Dataset {
            system,
            trajectories,
            provenance,
        })
    }

    pub fn system(&self) -> &System {
        &self.system
    }

    pub fn trajectories(&self) -> &[Trajectory] {
        &self.trajectories
    }

    pub fn total_steps(&self) -> usize {
        self.trajectories.iter().map(|t| t.len()).sum()
    }

    /// The trajectories at `indices` (repeats allowed, as bootstrap resampling needs).
    pub fn subset(&self, indices: &[usize]) -> Dataset {
        Dataset {
            system: self.system.clone(),
            trajectories: indices
                .iter()
                .map(|&i| self.trajectories[i].clone())
                .collect(),
            provenance: self.provenance.clone(),
        }
    }

    /// Per-dimension (min, max) over all states, then all controls.
    pub fn ranges(&self) -> (Vec<Range>, Vec<Range>) {
        let fold = |dims: usize, rows: &mut dyn Iterator<Item = &[f64]>| {
            let mut r = vec![(f64::INFINITY, f64::NEG_INFINITY); dims];
            for row in rows {
                for (k, v) in row.iter().enumerate() {
                    r[k].0 = r[k].0.min(*v);
                    r[k].1 = r[k].1.max(*v);
                }
            }
            r
        };
        let (n, m) = (self.system.n(), self.system.m());
        let states = fold(
            n,
            &mut self.trajectories.iter().flat_map(|t| t.states.chunks(n)),
        );
        let controls = if m == 0 {
            Vec::new()
        } else {
            fold(
                m,
                &mut self.trajectories.iter().flat_map(|t| t.controls.chunks(m)),
            )
        };
        (states, controls)
    }

    /// SHA-256 over the system and the numbers, independent of provenance and file layout, so
    /// the same data hashes the same however it was produced.
    pub fn content_hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(b"mpcfolio-dataset-v1");
        let put_str = |h: &mut Sha256, s: &str| {
            h.update((s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        };
        h.update((self.system.n() as u64).to_le_bytes());
        for s in &self.system.state_names {
            put_str(&mut h, s);
        }
        h.update((self.system.m() as u64).to_le_bytes());
        for s in &self.system.control_names {
            put_str(&mut h, s);
        }
        h.update(self.system.dt.to_le_bytes());
        h.update((self.trajectories.len() as u64).to_le_bytes());
        for t in &self.trajectories {
            h.update((t.len() as u64).to_le_bytes());
            for v in t.states.iter().chain(&t.controls) {
                // One bit pattern for zero, so -0.0 and 0.0 hash alike.
                let v = if *v == 0.0 { 0.0f64 } else { *v };
                h.update(v.to_le_bytes());
            }
        }
        let digest = h.finalize();
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }
}

fn check_finite(
    values: &[f64],
    dims: usize,
    names: &[String],
    traj: usize,
    what: &str,
) -> Result<()> {
    if let Some(pos) = values.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "dataset",
            format!(
                "{what}[trajectory {traj}, row {}, `{}`]",
                pos / dims,
                names[pos % dims]
            ),
            format!("non-finite value {}", values[pos]),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn system() -> System {
        System::new(&["x", "v"], &["u"], 0.1).unwrap()
    }

    fn traj(s: &System, len: usize, offset: f64) -> Trajectory {
        let states = (0..len * 2).map(|i| i as f64 + offset).collect();
        let controls = (0..len).map(|i| -(i as f64)).collect();
        Trajectory::new(s, states, controls).unwrap()
    }

    #[test]
    fn rejects_bad_systems() {
        assert!(System::new(&["x"], &["u"], 0.0).is_err());
        assert!(System::new(&["x"], &["u"], f64::NAN).is_err());
        let err = System::new(&["x", "x"], &[], 0.1).unwrap_err().to_string();
        assert!(err.contains("`x` appears twice"), "{err}");
    }

    #[test]
    fn rejects_ragged_and_short_and_non_finite() {
        let s = system();
        assert!(Trajectory::new(&s, vec![0.0; 5], vec![0.0; 2]).is_err());
        assert!(Trajectory::new(&s, vec![0.0; 6], vec![0.0; 2]).is_err());
        let short = Trajectory::new(&s, vec![0.0; 2], vec![0.0; 1]).unwrap();
        let err = Dataset::new(s.clone(), vec![short], Provenance::default()).unwrap_err();
        assert!(err.to_string().contains("trajectory 0"), "{err}");
        let mut bad = traj(&s, 3, 0.0);
        bad.states[3] = f64::INFINITY;
        let err = Dataset::new(
            s.clone(),
            vec![traj(&s, 3, 0.0), bad],
            Provenance::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("trajectory 1, row 1, `v`") && err.contains("inf"),
            "{err}"
        );
        assert!(Dataset::new(s, vec![], Provenance::default()).is_err());
    }

    #[test]
    fn hash_depends_on_content_only() {
        let s = system();
        let a = Dataset::new(s.clone(), vec![traj(&s, 4, 0.0)], Provenance::default()).unwrap();
        let mut b = a.clone();
        b.provenance.seed = Some(7);
        assert_eq!(a.content_hash(), b.content_hash());
        let c = Dataset::new(s.clone(), vec![traj(&s, 4, 1e-12)], Provenance::default()).unwrap();
        assert_ne!(a.content_hash(), c.content_hash());
        assert_eq!(a.content_hash().len(), 64);
    }

    #[test]
    fn ranges_cover_all_rows() {
        let s = system();
        let d = Dataset::new(
            s.clone(),
            vec![traj(&s, 3, 0.0), traj(&s, 2, 10.0)],
            Provenance::default(),
        )
        .unwrap();
        let (xs, us) = d.ranges();
        assert_eq!(xs, vec![(0.0, 12.0), (1.0, 13.0)]);
        assert_eq!(us, vec![(-2.0, 0.0)]);
    }
}
