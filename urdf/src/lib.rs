//! Reading and rewriting robot descriptions into morphology and gravity variants.
//!
//! - URDF ([`urdf`]): read with urdf-rs and check ([`parse_urdf`], [`read_urdf`], [`validate`],
//!   [`check_geometry_supported`]), walk the joint tree ([`joint_order`], [`root_link`],
//!   [`children_of`], [`actuated_joints`]), rescale links ([`scale_links`]: geometry, origins,
//!   mass, inertia and child joint origins) and write back ([`write_urdf`]). The types are
//!   urdf-rs's, re-exported as [`urdf_rs`].
//! - MJCF (MuJoCo XML, [`mjcf`]): [`rewrite_mjcf`] scales the `size` of named geoms and sets
//!   `<option gravity>`, changing only those bytes.
//!
//! Nothing in the command line reaches this crate so far.

pub mod mjcf;
pub mod urdf;

pub use mjcf::{geom_names, rewrite_mjcf, MjcfEdits};
pub use urdf::{
    actuated_joints, check_geometry_supported, children_of, joint_order, link_axis, parse_urdf,
    read_urdf, root_link, scale_link_masses, scale_links, stretch_links, validate, validate_tree,
    write_urdf,
};
pub use urdf_rs;
