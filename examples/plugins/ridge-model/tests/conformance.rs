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

#[test]
fn ridge_models_drive_lqr_in_a_short_closed_loop() {
    use mpcfolio_plugin_kit::conformance::{check_closed_loop, optimizer_through_ffi};
    use std::sync::Arc;
    let data = data_of_linear_system(3);
    let lqr = mpcfolio_optimizers::lqr::Lqr;
    check_closed_loop(&Ridge, &lqr, &data, 30).unwrap();
    // Both sides across the boundary: the optimizer plugin plans with the host's model.
    let ridge = through_ffi(Arc::new(Ridge));
    let lqr = optimizer_through_ffi(Arc::new(lqr));
    check_closed_loop(ridge.as_ref(), lqr.as_ref(), &data, 30).unwrap();
}
