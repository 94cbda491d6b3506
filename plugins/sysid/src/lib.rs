//! mpcfolio's built-in model classes: ARX, SINDy, Koopman, MLP, ARMLP and Gaussian processes.
//!
//! Not built yet: this crate holds no model class, and nothing in the command line reaches it.
