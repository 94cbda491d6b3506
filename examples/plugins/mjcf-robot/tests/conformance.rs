//! The kit's benchmark checks on the robot, directly and through its FFI objects.

use mpcfolio_core::plugin::Benchmark;
use mpcfolio_example_robot::Arm;
use mpcfolio_plugin_kit::conformance::{benchmark_through_ffi, check_benchmark};
use std::sync::Arc;

#[test]
fn the_robot_passes_the_benchmark_checks() {
    let arm: Arc<dyn Benchmark> = Arc::new(Arm::new("two-link-arm", 2));
    check_benchmark(arm.as_ref()).unwrap();
    let seen_by_host = benchmark_through_ffi(arm.clone()).unwrap();
    check_benchmark(seen_by_host.as_ref()).unwrap();
    assert_eq!(seen_by_host.task(), arm.task());
    assert_eq!(
        seen_by_host.simulator().unwrap().system(),
        arm.simulator().unwrap().system()
    );
}

#[test]
fn the_heavy_tip_is_a_variant_of_the_arm() {
    let heavy = Arm::new("two-link-arm-heavy-tip", 2).heavy_tip();
    check_benchmark(&heavy).unwrap();
    assert_eq!(heavy.variant_of(), Some(("two-link-arm", "HeavyTip")));
}
