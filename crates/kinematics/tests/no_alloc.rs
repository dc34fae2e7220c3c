//! fk, jacobian, ik_all, ik and resolved_rate must not touch the heap (1 kHz loop).

use std::alloc::System;

use hmctr_kinematics::{DlsParams, Joints, Titan2};
use hmctr_runtime::alloc_count::{allocations, CountingAlloc};
use nalgebra::Vector6;

#[global_allocator]
static GLOBAL: CountingAlloc<System> = CountingAlloc(System);

#[test]
fn hot_paths_do_not_allocate() {
    let t = Titan2::nominal();
    let q = Joints::new(0.2, 0.6, -1.2, 0.3, 0.4, 0.5);
    let pose = t.fk(&q);
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, 0.0, -0.2);
    let params = DlsParams::default();
    let singular = Joints::new(0.0, 0.3, 0.0, 0.0, 0.3, 0.0);
    // The counter works at all:
    assert!(allocations(|| drop(std::hint::black_box(vec![1u8; 16]))).1 > 0);
    let ((), n) = allocations(|| {
        std::hint::black_box(t.fk(&q));
        std::hint::black_box(t.jacobian(&q));
        std::hint::black_box(t.ik_all(&pose));
        std::hint::black_box(t.ik(&pose, &q).unwrap());
        std::hint::black_box(t.resolved_rate(&q, &twist, &params));
        std::hint::black_box(t.resolved_rate(&singular, &twist, &params));
        std::hint::black_box(t.branch_of(&q));
        // Error paths (DLS fallback, out of reach) as well.
        let far = t.mount * nalgebra::Isometry3::translation(3.0, 0.0, 0.0);
        std::hint::black_box(t.ik(&far, &q).unwrap_err());
        std::hint::black_box(t.ik_dls(&pose, &(q + Joints::repeat(0.05))).unwrap());
    });
    assert_eq!(n, 0, "{n} heap allocations");
}
