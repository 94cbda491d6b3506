//! Raw bindings to libmujoco 2.2.2 (generated once by bindgen and committed) and to our shim.
#![allow(
    non_upper_case_globals,
    non_camel_case_types,
    non_snake_case,
    dead_code,
    clippy::all,
    // Generated code: its unsafe blocks are bindgen's layout tests and defaults.
    clippy::undocumented_unsafe_blocks
)]

#[cfg(feature = "bindgen")]
include!(concat!(env!("OUT_DIR"), "/bindings.rs"));
#[cfg(not(feature = "bindgen"))]
include!("bindings.rs");
