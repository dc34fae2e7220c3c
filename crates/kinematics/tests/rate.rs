//! Resolved-rate (damped least squares) helper.

use hmctr_kinematics::{DlsParams, Joints, Titan2};
use nalgebra::Vector6;
use proptest::prelude::*;

fn params() -> DlsParams {
    DlsParams::default()
}

#[test]
fn tracks_the_twist_far_from_singularities() {
    let t = Titan2::nominal();
    let q = Joints::new(0.2, 0.6, -1.2, 0.3, 0.4, 0.5);
    let twist = Vector6::new(0.05, -0.02, 0.03, 0.1, 0.0, -0.2);
    let r = t.resolved_rate(&q, &twist, &params());
    assert_eq!(r.scale, 1.0);
    assert!(
        r.sigma_min > params().sigma_damping,
        "sigma_min {}",
        r.sigma_min
    );
    assert!((t.jacobian(&q) * r.qd - twist).norm() < 1e-9);
}

/// Elbow almost stretched: the radial direction is (nearly) singular.
fn nearly_stretched(elbow: f64) -> Joints {
    Joints::new(0.0, 0.3, elbow, 0.0, 0.3, 0.0)
}

/// Unit twist pointing from the shoulder to the tool (stretching the arm).
fn outward_twist(t: &Titan2, q: &Joints) -> Vector6<f64> {
    let frames = t.frames(q);
    let radial = (t.fk(q).translation.vector - frames[1].translation.vector).normalize() * 0.05;
    Vector6::new(radial.x, radial.y, radial.z, 0.0, 0.0, 0.0)
}

#[test]
fn scale_falls_to_zero_towards_stretched_elbow() {
    let t = Titan2::nominal();
    let mut last_scale = 1.0;
    let mut last_sigma = f64::INFINITY;
    for elbow_deg in [-20.0, -8.0, -4.0, -2.0, -1.0, -0.3, -0.05, 0.0] {
        let q = nearly_stretched(f64::to_radians(elbow_deg));
        let r = t.resolved_rate(&q, &outward_twist(&t, &q), &params());
        assert!(r.qd.iter().all(|v| v.is_finite()));
        assert!(
            r.scale <= last_scale + 1e-12,
            "scale must not grow as sigma falls"
        );
        assert!(r.sigma_min <= last_sigma);
        assert!((0.0..=1.0).contains(&r.scale));
        last_scale = r.scale;
        last_sigma = r.sigma_min;
    }
    assert_eq!(last_scale, 0.0);
    assert!(last_sigma < 1e-9);
    let far = t.resolved_rate(
        &nearly_stretched(-0.5),
        &outward_twist(&t, &nearly_stretched(-0.5)),
        &params(),
    );
    assert_eq!(far.scale, 1.0);
}

#[test]
fn moving_away_from_singularity_is_not_slowed() {
    let t = Titan2::nominal();
    let q = nearly_stretched(f64::to_radians(-1.0));
    let inward = -outward_twist(&t, &q);
    let r = t.resolved_rate(&q, &inward, &params());
    assert_eq!(r.scale, 1.0);
    assert!(r.qd.norm() > 0.0);
    // Bounded by damping even though sigma_min is tiny.
    assert!(r.qd.amax() < 10.0, "{:?}", r.qd);
}

#[test]
fn damping_bounds_joint_speed_at_singularity() {
    let t = Titan2::nominal();
    let q = nearly_stretched(1e-7);
    let r = t.resolved_rate(&q, &Vector6::new(0.0, 0.0, 0.1, 0.0, 0.0, 0.1), &params());
    assert!(r.qd.iter().all(|v| v.is_finite()));
    assert!(r.qd.amax() < 100.0);
}

#[test]
fn non_finite_input_gives_zero() {
    let t = Titan2::nominal();
    let q = Joints::new(0.2, 0.6, -1.2, 0.3, 0.4, 0.5);
    for (q, tw) in [
        (q, Vector6::repeat(f64::NAN)),
        (Joints::repeat(f64::INFINITY), Vector6::repeat(0.1)),
    ] {
        let r = t.resolved_rate(&q, &tw, &params());
        assert_eq!(r.qd, Joints::zeros());
        assert_eq!(r.scale, 0.0);
    }
    let bad = DlsParams {
        sigma_stop: 1.0,
        ..params()
    };
    assert_eq!(t.resolved_rate(&q, &Vector6::repeat(0.1), &bad).scale, 0.0);
}

proptest! {
    #[test]
    fn finite_for_any_finite_input(
        q in proptest::collection::vec(-1e3f64..1e3, 6),
        tw in proptest::collection::vec(-1e3f64..1e3, 6),
    ) {
        let t = Titan2::nominal();
        let r = t.resolved_rate(&Joints::from_column_slice(&q), &Vector6::from_column_slice(&tw), &params());
        prop_assert!(r.qd.iter().all(|v| v.is_finite()));
        prop_assert!((0.0..=1.0).contains(&r.scale));
        prop_assert!(r.sigma_min.is_finite());
    }
}
