//! Reading and rewriting URDF and MJCF files into morphology and gravity variants.
//!
//! Not built yet: this crate holds no rewriter, and nothing in the command line reaches it.
