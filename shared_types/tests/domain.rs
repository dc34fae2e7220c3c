//! The plain definitions re-exported from `hmctr-domain`, and the one conversion from the
//! `hmctr/assist/config` sample to the assist math's definition.

use shared_types::{assist_fn, units, AssistConfig, AssistDefinition, AssistPhase};

#[test]
fn the_config_sample_carries_every_field_of_the_definition() {
    let c = AssistConfig {
        seq: 7,
        stamp_ns: 8,
        goal: [1.0, 2.0, 3.0],
        p1: [4.0, 5.0, 6.0],
        p2: [7.0, 8.0, 9.0],
        reference_wrench: [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
        force_axes: 0b100101,
        safe_distance: 16.0,
        linear_scale: 0.17,
        angular_scale: 0.18,
        position_accuracy: 0.019,
        rotation_accuracy: 0.02,
        functions: assist_fn::PLANAR | assist_fn::VELOCITY,
        ..Default::default()
    };
    let d = AssistDefinition::from(&c);
    assert_eq!(
        d,
        AssistDefinition {
            functions: assist_fn::PLANAR | assist_fn::VELOCITY,
            goal: [1.0, 2.0, 3.0],
            p1: [4.0, 5.0, 6.0],
            p2: [7.0, 8.0, 9.0],
            reference_wrench: [10.0, 11.0, 12.0, 13.0, 14.0, 15.0],
            force_axes: 0b100101,
            safe_distance: 16.0,
            linear_scale: 0.17,
            angular_scale: 0.18,
            position_accuracy: 0.019,
            rotation_accuracy: 0.02,
        }
    );
    assert_eq!(
        AssistDefinition::from(&AssistConfig::default()),
        AssistDefinition::default()
    );
}

#[test]
fn the_re_exports_are_the_domain_definitions_not_copies() {
    let phase: hmctr_domain::AssistPhase = AssistPhase::Align;
    assert_eq!(phase.as_u8(), 2);
    let def: hmctr_domain::AssistDefinition = AssistDefinition::default();
    assert_eq!(def.functions, 0);
    assert_eq!(assist_fn::FORCE, hmctr_domain::assist_fn::FORCE);
    assert_eq!(units::inch_to_m(1.0), hmctr_domain::units::inch_to_m(1.0));
}
