//! mpcfolio's built-in optimizers: LQR, iLQR, MPPI, CEM and direct transcription.
//!
//! Not built yet: this crate holds no optimizer, and nothing in the command line reaches it.
