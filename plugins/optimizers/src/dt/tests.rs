use super::*;

#[test]
fn space_defaults() {
    let c = DirectTranscription.space().default_valid();
    let s = DtSettings::from_configuration(&c).unwrap();
    assert_eq!(
        s,
        DtSettings {
            horizon: 10,
            iterations: 5
        }
    );
    let needs = DirectTranscription.needs();
    assert!(needs.differentiable_cost && needs.handles_state_bounds);
    assert!(!needs.linear_model && !needs.quadratic_cost);
}
