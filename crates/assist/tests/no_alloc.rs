//! `AssistChain::apply` does not allocate.

use nalgebra::UnitQuaternion;
use std::alloc::System;

use hmctr_assist::AssistChain;
use hmctr_domain::{assist_fn, AssistDefinition};
use hmctr_runtime::alloc_count::{allocations, CountingAlloc};

#[global_allocator]
static GLOBAL: CountingAlloc<System> = CountingAlloc(System);

#[test]
fn apply_does_not_allocate() {
    let cfg = AssistDefinition {
        goal: [0.0; 3],
        p1: [1.0, 0.0, 1.0],
        p2: [0.0, 1.0, 0.0],
        reference_wrench: [0.0, 0.0, -20.0, 0.0, 0.0, 0.0],
        force_axes: hmctr_domain::force_axis::ALL,
        safe_distance: 3.0,
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.01,
        rotation_accuracy: 0.06,
        functions: assist_fn::FORCE | assist_fn::PLANAR | assist_fn::VELOCITY,
    };
    let mut c = AssistChain::from_config(cfg, [1.0, 2.0, 2.0]).unwrap();
    let mut acc = 0.0;
    let ((), n) = allocations(|| {
        for i in 0..1000 {
            let x = i as f64 * 1e-3;
            let o = c.scaling(
                [x, 0.3, 0.4, 0.6, 0.1, x],
                [5.0, 4.0, x],
                [0.0, 0.0, -x, 0.0, 0.0, 0.0],
            );
            acc += o.twist[0];
            // The whole procedure: positions sweep through the plane so every phase runs.
            let q = UnitQuaternion::from_euler_angles(x, 0.5 - x, 0.2);
            let o = c.apply(
                [x, 0.3, 0.4, 0.6, 0.1, x],
                [0.5 - x, 0.5 - x, 0.0],
                &q,
                [0.0, 0.0, -x, 0.0, 0.0, 0.0],
            );
            acc += o.twist[3];
        }
    });
    assert!(acc.is_finite());
    assert_eq!(n, 0, "apply allocated");
}
