//! The assist procedure before the task (seed §2.4.1.1, `Assistance.cpp`'s `main`): approach the
//! plane or line, align roll, pitch and yaw one at a time, then the task scaling.

use std::f64::consts::PI;

use hmctr_assist::{
    Angle, AssistChain, Phase, Progress, APPROACH_FAR_FACTOR, APPROACH_NEAR_FACTOR,
};
use hmctr_domain::{assist_fn, AssistDefinition, PhaseAxis};
use hmctr_kinematics::Rpy;
use nalgebra::{UnitQuaternion, Vector3};

const DT: f64 = 0.005;

/// A plane tilted off every world axis, so frame axes and Euler axes differ.
fn planar() -> AssistDefinition {
    AssistDefinition {
        functions: assist_fn::PLANAR,
        goal: [1.3, 0.2, 1.2],
        p1: [1.0, 0.1, 1.25],
        p2: [1.05, 0.3, 1.5],
        safe_distance: 0.05,
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.005,
        rotation_accuracy: 0.06,
        ..Default::default()
    }
}

fn v(a: &[f64]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn wrap(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

fn rpy_error(want: Rpy, q: &UnitQuaternion<f64>) -> [f64; 3] {
    let have = Rpy::from_quaternion(q);
    [
        wrap(want.roll - have.roll),
        wrap(want.pitch - have.pitch),
        wrap(want.yaw - have.yaw),
    ]
}

#[test]
fn approach_moves_along_the_normal_faster_and_damps_the_rest() {
    let cfg = planar();
    let mip = [1.0, 0.0, 1.6];
    let mut chain = AssistChain::from_config(cfg, mip).unwrap();
    assert_eq!(chain.phase(), Phase::Approach);
    let pa = *chain.planar().unwrap();
    let n = v(&pa.normal());
    // Unit vector from the tool toward the plane.
    let toward = -n * pa.signed_distance(mip).signum();
    let frame = *chain.frame();
    let q = UnitQuaternion::identity();
    // An operator twist heading for the plane, with a bit of everything else.
    let lin = toward * 0.1 + Vector3::new(0.03, -0.05, 0.02);
    let t = [lin.x, lin.y, lin.z, 0.2, 0.1, -0.3];
    let o = chain.apply(t, mip, &q, [0.0; 6]);
    assert_eq!(o.phase, Phase::Approach);
    // Far from the projection (> safe distance): along the normal × 2, in-plane × 0.1.
    let c_in = frame.to_constraint(&v(&t[..3]));
    let c_out = frame.to_constraint(&v(&o.twist[..3]));
    assert!((c_out.z - APPROACH_FAR_FACTOR * c_in.z).abs() < 1e-12);
    assert!((c_out.x - 0.1 * c_in.x).abs() < 1e-12 && (c_out.y - 0.1 * c_in.y).abs() < 1e-12);
    // Rotation is free while approaching.
    assert_eq!(&o.twist[3..], &t[3..]);
    assert!((o.scales[2] - 2.0).abs() < 1e-12 && (o.scales[0] - 0.1).abs() < 1e-12);
    // Near the projection the approach slows to × 0.5.
    let near: [f64; 3] = (v(&pa.projection()) - toward * 0.01).into();
    let o = chain.apply(t, near, &q, [0.0; 6]);
    assert_eq!(o.phase, Phase::Approach);
    assert!((o.scales[2] - APPROACH_NEAR_FACTOR).abs() < 1e-12);
}

/// THE SEED'S CODE doubles the whole normal component during `LinearMove()`, away from the
/// plane too. Only motion toward the plane is helped; away, it is damped like the rest.
#[test]
fn approach_helps_toward_the_plane_only() {
    let cfg = planar();
    let mip = [1.0, 0.0, 1.6];
    let mut chain = AssistChain::from_config(cfg, mip).unwrap();
    let pa = *chain.planar().unwrap();
    let toward = -v(&pa.normal()) * pa.signed_distance(mip).signum();
    let q = UnitQuaternion::identity();
    let push = |k: f64| {
        let l = toward * k;
        [l.x, l.y, l.z, 0.0, 0.0, 0.0]
    };
    let o = chain.apply(push(0.1), mip, &q, [0.0; 6]);
    assert!(
        (v(&o.twist[..3]) - toward * 0.2).norm() < 1e-12,
        "toward × 2"
    );
    let o = chain.apply(push(-0.1), mip, &q, [0.0; 6]);
    assert!(
        (v(&o.twist[..3]) + toward * 0.01).norm() < 1e-12,
        "away × 0.1"
    );
    // What the seed computes: away doubled too.
    let seed_away = -0.1 * APPROACH_FAR_FACTOR;
    assert!(
        seed_away.abs() > 0.1,
        "the seed would move the tool away faster than asked"
    );
}

/// A simulated operator: pushes toward the plane, then turns the tool toward the task
/// orientation, with some cross-talk on every axis as a human hand has. The chain must walk
/// through every phase and leave the tool on the plane and aligned.
#[test]
fn the_procedure_reaches_the_task_with_the_tool_on_the_plane_and_aligned() {
    let cfg = planar();
    let mut p = Vector3::new(1.0, 0.0, 1.6);
    let mut q = UnitQuaternion::from_euler_angles(0.4, -0.3, 0.9);
    let mut chain = AssistChain::from_config(cfg, p.into()).unwrap();
    let want = chain.right_rotation();
    let pa = *chain.planar().unwrap();
    let mut seen = vec![chain.phase()];
    for step in 0..20_000 {
        let d = pa.signed_distance(p.into());
        let n = v(&pa.normal());
        let e = rpy_error(want, &q);
        // Translation toward the plane plus in-plane wander.
        let wobble = (step as f64 * 0.01).sin() * 0.02;
        let lin = -n * d.signum() * 0.05 + Vector3::new(wobble, -wobble, wobble);
        // Turn about world axes in proportion to the error of the angle being aligned; the
        // operator does not know Euler-rate axes, so the rotation is a rough world one.
        let ang = match chain.phase() {
            Phase::Align(Angle::Roll) => Vector3::new(0.05, -0.04, e[0]),
            Phase::Align(Angle::Pitch) => {
                let (s, c) = Rpy::from_quaternion(&q).roll.sin_cos();
                Vector3::new(-s, c, 0.0) * e[1] + Vector3::new(0.05, 0.03, 0.02)
            }
            Phase::Align(Angle::Yaw) => q * Vector3::x() * e[2] + Vector3::new(-0.03, 0.05, 0.02),
            _ => Vector3::new(0.02, 0.02, 0.02),
        };
        let t = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z];
        let o = chain.apply(t, p.into(), &q, [0.0; 6]);
        if *seen.last().unwrap() != o.phase {
            seen.push(o.phase);
        }
        if let Phase::Align(_) = o.phase {
            assert_eq!(
                &o.twist[..3],
                &[0.0; 3],
                "translation is held while aligning"
            );
        }
        if o.phase == Phase::Task {
            break;
        }
        p += v(&o.twist[..3]) * DT;
        q = UnitQuaternion::from_scaled_axis(v(&o.twist[3..]) * DT) * q;
    }
    assert_eq!(
        seen,
        [
            Phase::Approach,
            Phase::Align(Angle::Roll),
            Phase::Align(Angle::Pitch),
            Phase::Align(Angle::Yaw),
            Phase::Task
        ]
    );
    assert!(pa.signed_distance(p.into()).abs() < cfg.position_accuracy);
    // Aligning one angle barely disturbs the others: the cross-talk passed at × 0.1 only.
    let e = rpy_error(want, &q);
    assert!(
        e.iter().all(|x| x.abs() < 2.0 * cfg.rotation_accuracy),
        "{e:?}"
    );
}

/// THE SEED DISAGREES: `RotationAdjust(k)` frees the constraint frame's k-th axis while the loop
/// tests the k-th Euler angle. Off the world axes the freed rotation does not adjust that angle
/// alone. The chain frees the Euler-rate axis instead.
#[test]
fn align_frees_the_axis_that_changes_the_angle() {
    let cfg = planar();
    let mut chain = AssistChain::from_config(cfg, [1.0, 0.0, 1.6]).unwrap();
    let pa = *chain.planar().unwrap();
    let on_plane = pa.projection();
    let want = chain.right_rotation();
    // Tool on the plane, roll off by 0.5 rad, pitch and yaw right.
    let q = Rpy::new(want.roll - 0.5, want.pitch, want.yaw).to_quaternion();
    let step = |w: Vector3<f64>| UnitQuaternion::from_scaled_axis(w * 1e-3) * q;

    // The seed's freed axis: the constraint frame's X.
    let seed_axis = chain.frame().axis(0);
    let e_seed = rpy_error(want, &step(seed_axis));
    let e_now = rpy_error(want, &q);
    let moved_others = (e_seed[1] - e_now[1]).abs() + (e_seed[2] - e_now[2]).abs();
    assert!(
        moved_others > 1e-4,
        "the seed's axis also turns pitch/yaw: {moved_others}"
    );

    // Ours: world Z changes roll alone, and the chain passes it unscaled.
    let o = chain.apply([0.0, 0.0, 0.0, 0.0, 0.0, 0.3], on_plane, &q, [0.0; 6]);
    assert_eq!(o.phase, Phase::Align(Angle::Roll));
    assert!((v(&o.twist[3..]) - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
    let e_ours = rpy_error(want, &step(Vector3::z()));
    assert!((e_ours[1] - e_now[1]).abs() < 1e-9 && (e_ours[2] - e_now[2]).abs() < 1e-9);
    assert!((e_ours[0] - (e_now[0] - 1e-3)).abs() < 1e-9);
    // The seed's axis, commanded by the operator, is damped to its roll component plus 0.1×.
    let o = chain.apply(
        [0.0, 0.0, 0.0, seed_axis.x, seed_axis.y, seed_axis.z],
        on_plane,
        &q,
        [0.0; 6],
    );
    let w = v(&o.twist[3..]);
    let expect = Vector3::z() * seed_axis.z + (seed_axis - Vector3::z() * seed_axis.z) * 0.1;
    assert!((w - expect).norm() < 1e-12, "{w} vs {expect}");
}

/// THE SEED DISAGREES: `abs()` with only `<math.h>` is `int abs(int)` in VC++ 6, so an error of
/// 0.5 rad truncates to 0 and passes the 0.06 rad test; and angles are compared unwrapped.
#[test]
fn align_compares_wrapped_angles_with_fabs() {
    let cfg = planar();
    let mut chain = AssistChain::from_config(cfg, [1.0, 0.0, 1.6]).unwrap();
    let on_plane = chain.planar().unwrap().projection();
    let want = chain.right_rotation();
    let off = |d_roll: f64| Rpy::new(want.roll + d_roll, want.pitch, want.yaw).to_quaternion();
    // 0.5 rad off: the seed's (int)0.5 == 0 would call it aligned; it is not.
    let o = chain.apply([0.0; 6], on_plane, &off(0.5), [0.0; 6]);
    assert_eq!(o.phase, Phase::Align(Angle::Roll));
    assert_eq!((0.5_f64 as i32).abs(), 0, "what the seed's comparison sees");
    // Within accuracy across the ±π seam: wrapped, it is 0.04 rad, not 2π − 0.04.
    let want_roll = want.roll;
    let seam = Rpy::new(want_roll + 2.0 * PI - 0.04, want.pitch, want.yaw).to_quaternion();
    let o = chain.apply([0.0; 6], on_plane, &seam, [0.0; 6]);
    assert_ne!(o.phase, Phase::Align(Angle::Roll), "{:?}", o.phase);
}

#[test]
fn linear_approach_moves_across_the_line() {
    let cfg = AssistDefinition {
        functions: assist_fn::LINEAR,
        p1: [1.2, 0.0, 1.0],
        p2: [1.2, 0.0, 1.4],
        ..planar()
    };
    let mut chain = AssistChain::from_config(cfg, [1.0, 0.0, 1.2]).unwrap();
    let o = chain.apply(
        [0.1, 0.1, 0.1, 0.0, 0.0, 0.0],
        [1.0, 0.0, 1.2],
        &UnitQuaternion::identity(),
        [0.0; 6],
    );
    assert_eq!(o.phase, Phase::Approach);
    // Toward the line (along frame X, which runs through MIP)
    // × 2 at 0.2 m > safe distance; around it (Y) and along it (Z) × 0.1.
    assert_eq!(o.scales, [2.0, 0.1, 0.1, 1.0, 1.0, 1.0]);
    let toward = Vector3::new(1.0, 0.0, 0.0); // world +x: from the tool to the line
    assert!(
        (v(&o.twist[..3]).dot(&toward) - 0.2).abs() < 1e-12,
        "{:?}",
        o.twist
    );
    // On the line and aligned: straight through to the task.
    let q = chain.right_rotation().to_quaternion();
    let o = chain.apply(
        [0.1, 0.1, 0.1, 0.0, 0.0, 0.0],
        [1.2, 0.0, 1.3],
        &q,
        [0.0; 6],
    );
    assert_eq!(o.phase, Phase::Task);
}

#[test]
fn bad_pose_holds_and_does_not_advance() {
    let cfg = planar();
    let mut chain = AssistChain::from_config(cfg, [1.0, 0.0, 1.6]).unwrap();
    let t = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1];
    let o = chain.apply(
        t,
        [f64::NAN, 0.0, 0.0],
        &UnitQuaternion::identity(),
        [0.0; 6],
    );
    assert_eq!(o.phase, Phase::Approach);
    assert_eq!(&o.twist[..3], &[0.0; 3]);
    assert!(o.twist.iter().all(|x| x.is_finite()));
    // In alignment, a garbage orientation holds rotation too.
    let on_plane = chain.planar().unwrap().projection();
    let bad = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    let o = chain.apply(t, on_plane, &bad, [0.0; 6]);
    assert_eq!(o.phase, Phase::Align(Angle::Roll));
    assert_eq!(o.twist, [0.0; 6]);
}

#[test]
fn without_a_constraint_there_is_nothing_to_approach() {
    let cfg = AssistDefinition {
        functions: assist_fn::VELOCITY,
        goal: [1.0, 0.0, 1.0],
        safe_distance: 0.1,
        ..Default::default()
    };
    let mut chain = AssistChain::from_config(cfg, [0.0; 3]).unwrap();
    assert_eq!(chain.phase(), Phase::Task);
    let o = chain.apply(
        [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0; 3],
        &UnitQuaternion::identity(),
        [0.0; 6],
    );
    assert_eq!(o.phase, Phase::Task);
}

#[test]
fn zero_accuracies_with_a_plane_are_refused() {
    let mut cfg = planar();
    cfg.position_accuracy = 0.0;
    let e = AssistChain::from_config(cfg, [1.0, 0.0, 1.6]).unwrap_err();
    assert_eq!(e.field, "position_accuracy", "{e}");
    let mut cfg = planar();
    cfg.rotation_accuracy = 0.0;
    let e = AssistChain::from_config(cfg, [1.0, 0.0, 1.6]).unwrap_err();
    assert_eq!(e.field, "rotation_accuracy", "{e}");
}

/// Issue #17: the operator is told what the phase waits for. Off the plane, the approach
/// reports the distance against the position accuracy; on it, with roll right and pitch off,
/// the alignment reports pitch and its error against the rotation accuracy; in the task phase,
/// nothing.
#[test]
fn each_phase_reports_what_it_waits_for_and_by_how_much() {
    let cfg = planar();
    let start = [1.0, 0.0, 1.6];
    let mut chain = AssistChain::from_config(cfg, start).unwrap();
    let pa = *chain.planar().unwrap();
    let want = chain.right_rotation();
    let right = Rpy::new(want.roll, want.pitch, want.yaw).to_quaternion();
    let still = [0.0; 6];

    let o = chain.apply(still, start, &right, [0.0; 6]);
    assert_eq!(o.phase, Phase::Approach);
    assert_eq!(o.progress.axis, PhaseAxis::Distance);
    assert!((o.progress.error - pa.signed_distance(start).abs()).abs() < 1e-12);
    assert_eq!(o.progress.tolerance, cfg.position_accuracy);

    let off_pitch = Rpy::new(want.roll, want.pitch + 0.2, want.yaw).to_quaternion();
    let o = chain.apply(still, pa.projection(), &off_pitch, [0.0; 6]);
    assert_eq!(
        o.phase,
        Phase::Align(Angle::Pitch),
        "roll was right already"
    );
    assert_eq!(o.progress.axis, PhaseAxis::Pitch);
    assert!((o.progress.error - 0.2).abs() < 1e-9, "{:?}", o.progress);
    assert_eq!(o.progress.tolerance, cfg.rotation_accuracy);

    let o = chain.apply(still, pa.projection(), &right, [0.0; 6]);
    assert_eq!(o.phase, Phase::Task);
    assert_eq!(o.progress, Progress::NONE);
}
