//! The whole assist chain (force → planar → velocity) per operator sample, against the
//! planar constraint alone measured in the same run.
//!
//! `cargo bench -p hmctr-assist --bench chain`

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hmctr_assist::AssistChain;
use nalgebra::UnitQuaternion;
use shared_types::{assist_fn, AssistConfig};

fn config(functions: u8) -> AssistConfig {
    AssistConfig {
        functions,
        goal: [1.3, 0.2, 1.2],
        p1: [1.0, 0.1, 1.25],
        p2: [1.05, 0.3, 1.5],
        reference_wrench: [0.0, 0.0, -20.0, 0.0, 0.0, 1.0],
        safe_distance: 0.05,
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.005,
        rotation_accuracy: 0.06,
        ..Default::default()
    }
}

fn bench(c: &mut Criterion) {
    let twist = [0.1, -0.05, 0.08, 0.2, 0.1, -0.3];
    let wrench = [1.0, -2.0, -8.0, 0.1, 0.0, 0.2];
    let tool = [1.1, 0.15, 1.3];
    let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let fpv = assist_fn::FORCE | assist_fn::PLANAR | assist_fn::VELOCITY;

    let chain = AssistChain::from_config(&config(fpv), tool).unwrap();
    c.bench_function("task phase F+P+V (scaling)", |b| {
        b.iter(|| chain.scaling(black_box(twist), black_box(tool), black_box(wrench)))
    });
    let planar = AssistChain::from_config(&config(assist_fn::PLANAR), tool).unwrap();
    c.bench_function("task phase P alone (baseline)", |b| {
        b.iter(|| planar.scaling(black_box(twist), black_box(tool), black_box(wrench)))
    });
    // The full procedure in the alignment phase: the costliest path (Euler angles of the
    // tool, the free axis, the constraint-frame diagonal).
    let mut aligning = AssistChain::from_config(&config(fpv), tool).unwrap();
    let on_plane = aligning.planar().unwrap().projection();
    c.bench_function("procedure F+P+V, align phase (apply)", |b| {
        b.iter(|| {
            aligning.apply(
                black_box(twist),
                black_box(on_plane),
                black_box(&q),
                black_box(wrench),
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
