//! One-exchange neighbourhoods for local search (ConfigSpace's
//! `get_one_exchange_neighbourhood`).

use rand::seq::SliceRandom;

use super::{ConfigSpace, Configuration};
use crate::rng::Rng;
use crate::Result;

/// How many neighbours to draw per numeric hyperparameter and how far they reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourhoodOptions {
    /// Neighbours per float (and at most per int) hyperparameter; ConfigSpace's
    /// `num_neighbors`, 4.
    pub numeric: usize,
    /// Standard deviation of the Gaussian step in the normalised [0, 1] space; 0.2.
    pub stdev: f64,
}

impl Default for NeighbourhoodOptions {
    fn default() -> Self {
        NeighbourhoodOptions {
            numeric: 4,
            stdev: 0.2,
        }
    }
}

impl ConfigSpace {
    /// Neighbours of a valid configuration, each changing one active hyperparameter (floats:
    /// Gaussian steps; ints: distinct nearby integers; categoricals: every other choice;
    /// ordinals: the adjacent values). Children that become active take their defaults, those
    /// that become inactive are dropped; forbidden neighbours are skipped. In random order.
    pub fn neighbours(&self, config: &Configuration, rng: &mut Rng) -> Result<Vec<Configuration>> {
        self.neighbours_with(config, rng, NeighbourhoodOptions::default())
    }

    pub fn neighbours_with(
        &self,
        config: &Configuration,
        rng: &mut Rng,
        options: NeighbourhoodOptions,
    ) -> Result<Vec<Configuration>> {
        let base = self.to_vector(config)?;
        let values = self.values_by_column(config)?;
        let neighbours = self.neighbour_vectors(&base, rng, options);
        Ok(neighbours
            .iter()
            .map(|vector| {
                let mut out = Configuration::with_capacity(self.len());
                for (col, &x) in vector.iter().enumerate() {
                    if x.is_nan() {
                        continue;
                    }
                    // Unchanged columns keep the exact value, not a decode of its encoding.
                    let hp = &self.hyperparameters[col];
                    let value = match values[col] {
                        Some(value) if x.to_bits() == base[col].to_bits() => value.clone(),
                        None if x.to_bits() == self.default_units[col].to_bits() => {
                            hp.default_value()
                        }
                        _ => hp.decode(x).expect("neighbour vectors are legal"),
                    };
                    out.push_unique(self.names[col].clone(), value);
                }
                out
            })
            .collect())
    }

    /// [`ConfigSpace::neighbours_with`] on encoded configurations; `vector` must be valid.
    pub fn neighbour_vectors(
        &self,
        vector: &[f64],
        rng: &mut Rng,
        options: NeighbourhoodOptions,
    ) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        let mut units = Vec::new();
        for (col, hp) in self.hyperparameters.iter().enumerate() {
            if vector[col].is_nan() {
                continue;
            }
            hp.neighbour_units(vector[col], options.numeric, options.stdev, rng, &mut units);
            for &unit in &units {
                let mut neighbour = vector.to_vec();
                neighbour[col] = unit;
                self.repair_activity(&mut neighbour);
                if !self.is_forbidden_vector(&neighbour) {
                    out.push(neighbour);
                }
            }
        }
        out.shuffle(rng);
        out
    }
}
