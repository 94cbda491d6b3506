//! mpcfolio-core: the shared vocabulary (systems, trajectories, datasets, tasks), the
//! portfolio-BO core (configuration spaces, surrogates, ask/tell optimisation, greedy portfolios)
//! and the plugin traits every simulator, model class, optimizer and benchmark implements.

pub mod codesign;
pub mod control;
pub mod data;
pub mod error;
pub mod experiment;
pub mod fsutil;
pub mod meta;
pub mod number;
pub mod plugin;
pub mod rng;
pub mod stats;

pub use error::{Error, Result};
pub mod bo;
pub mod portfolio;
pub mod space;
pub mod tune;
