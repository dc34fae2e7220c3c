//! `cargo bench -p hmctr-kinematics --bench ik` — target: `ik` under 10 µs.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use hmctr_kinematics::{pose_from_plan_mm_deg, DlsParams, Joints, Titan2};
use nalgebra::Vector6;

fn bench_ik(c: &mut Criterion) {
    let t = Titan2::nominal();
    // Fig. 3 step 2 of the seed plan, solved from the joint state of step 1.
    let start = pose_from_plan_mm_deg(1420.8, 395.5, 1577.1, 9.0, 3.7, -1.0);
    let target = pose_from_plan_mm_deg(1519.4, 411.2, 1570.6, 9.0, 3.7, -1.0);
    let q_current = t
        .ik(&start, &Joints::new(-0.5, 1.0, -1.5, 0.2, 0.0, 0.0))
        .expect("seed pose reachable");

    c.bench_function("ik (Fig. 3 step 2)", |b| {
        b.iter(|| t.ik(black_box(&target), black_box(&q_current)).unwrap())
    });
    c.bench_function("ik_all (Fig. 3 step 2)", |b| {
        b.iter(|| t.ik_all(black_box(&target)))
    });
    c.bench_function("fk", |b| b.iter(|| t.fk(black_box(&q_current))));
    c.bench_function("jacobian", |b| b.iter(|| t.jacobian(black_box(&q_current))));
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, 0.0, -0.2);
    let params = DlsParams::default();
    c.bench_function("resolved_rate", |b| {
        b.iter(|| t.resolved_rate(black_box(&q_current), black_box(&twist), &params))
    });
}

criterion_group!(benches, bench_ik);
criterion_main!(benches);
