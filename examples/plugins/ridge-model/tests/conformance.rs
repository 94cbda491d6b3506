//! The kit's conformance checks on the model class, directly and through its FFI objects.

use mpcfolio_core::data::Dataset;
use mpcfolio_core::plugin::conformance::check_model_class;
use mpcfolio_core::space::Configuration;
use mpcfolio_example_ridge::Ridge;
use mpcfolio_plugin_kit::conformance::{data_of_linear_system, through_ffi};

#[test]
fn ridge_passes_the_conformance_checks() {
    let data: Dataset = data_of_linear_system(7);
    let no_delta = Configuration::new()
        .with("alpha", 1e-3)
        .with("delta", false);
    check_model_class(&Ridge, &data, std::slice::from_ref(&no_delta)).unwrap();
    // The same checks on the class as the host sees it, across the FFI boundary.
    check_model_class(
        through_ffi(std::sync::Arc::new(Ridge)).as_ref(),
        &data,
        &[no_delta],
    )
    .unwrap();
}
