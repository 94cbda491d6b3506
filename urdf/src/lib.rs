//! Reading and rewriting robot descriptions into morphology and gravity variants.
//!
//! MJCF (MuJoCo XML) rewriting is built: [`rewrite_mjcf`] scales the `size` of named geoms and
//! sets `<option gravity>`, changing only those bytes. URDF rewriting is not built yet, and
//! nothing in the command line reaches this crate so far.

pub mod mjcf;

pub use mjcf::{geom_names, rewrite_mjcf, MjcfEdits};
