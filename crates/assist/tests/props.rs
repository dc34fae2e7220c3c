//! Property tests: planar normal attenuation, rigid-rotation invariance, finiteness.

use hmctr_assist::*;
use hmctr_domain::{assist_fn, AssistDefinition};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

fn pt() -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(-10.0..10.0f64)
}

fn tw() -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(-5.0..5.0f64)
}

fn scale() -> impl Strategy<Value = f64> {
    0.0..=1.0f64
}

/// Any finite f64, including huge, tiny and subnormal values.
fn finite() -> impl Strategy<Value = f64> {
    prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO
}

/// Well-conditioned plane points: pairwise ≥ 0.1 apart, angle sin ≥ 0.05.
fn good_plane(g: [f64; 3], a: [f64; 3], b: [f64; 3]) -> bool {
    let (g, a, b) = (Vector3::from(g), Vector3::from(a), Vector3::from(b));
    let (u, w) = (a - g, b - g);
    u.norm() > 0.1
        && w.norm() > 0.1
        && (b - a).norm() > 0.1
        && u.cross(&w).norm() > 0.05 * u.norm() * w.norm()
}

fn v3(a: &[f64]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn rot(r: &Rotation3<f64>, p: [f64; 3]) -> [f64; 3] {
    (r * Vector3::from(p)).into()
}

fn rot_twist(r: &Rotation3<f64>, t: [f64; 6]) -> [f64; 6] {
    let v = r * v3(&t[..3]);
    let w = r * v3(&t[3..]);
    [v.x, v.y, v.z, w.x, w.y, w.z]
}

fn rotation() -> impl Strategy<Value = Rotation3<f64>> {
    prop::array::uniform3(-3.0..3.0f64).prop_map(|a| Rotation3::new(Vector3::from(a)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Task phase: the plane-normal component of v is multiplied by s, the in-plane part is
    /// unchanged; the angular component about the normal is unchanged, the in-plane angular
    /// part is multiplied by s_ang.
    #[test]
    fn planar_normal_scaled_in_plane_kept(
        g in pt(), a in pt(), b in pt(), m in pt(), t in tw(), sl in scale(), sa in scale()
    ) {
        prop_assume!(good_plane(g, a, b));
        let p = PlanarAssist::new(g, a, b, m, Scales { linear: sl, angular: sa }).unwrap();
        let n = Vector3::from(p.normal());
        let (out, _) = p.task_twist(t);
        let (vi, vo) = (v3(&t[..3]), v3(&out[..3]));
        let (wi, wo) = (v3(&t[3..]), v3(&out[3..]));
        let inplane = |v: Vector3<f64>| v - n * n.dot(&v);
        prop_assert!((n.dot(&vo) - sl * n.dot(&vi)).abs() < 1e-9);
        prop_assert!((inplane(vo) - inplane(vi)).norm() < 1e-9);
        prop_assert!((n.dot(&wo) - n.dot(&wi)).abs() < 1e-9);
        prop_assert!((inplane(wo) - sa * inplane(wi)).norm() < 1e-9);
        // The projection is on the plane, the frame orthonormal and right-handed.
        prop_assert!(p.signed_distance(p.projection()).abs() < 1e-9);
        let r = p.frame().rotation.matrix();
        prop_assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-9);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-9);
    }

    /// Linear task phase: along-line and spin components kept, the rest scaled.
    #[test]
    fn linear_line_kept_rest_scaled(
        a in pt(), b in pt(), m in pt(), t in tw(), sl in scale(), sa in scale()
    ) {
        prop_assume!((Vector3::from(a) - Vector3::from(b)).norm() > 0.1);
        let l = LinearAssist::new(a, b, m, Scales { linear: sl, angular: sa }).unwrap();
        let z = Vector3::from(l.direction());
        let (out, _) = l.task_twist(t);
        let off = |v: Vector3<f64>| v - z * z.dot(&v);
        let (vi, vo, wi, wo) = (v3(&t[..3]), v3(&out[..3]), v3(&t[3..]), v3(&out[3..]));
        prop_assert!((z.dot(&vo) - z.dot(&vi)).abs() < 1e-9);
        prop_assert!((off(vo) - sl * off(vi)).norm() < 1e-9);
        prop_assert!((z.dot(&wo) - z.dot(&wi)).abs() < 1e-9);
        prop_assert!((off(wo) - sa * off(wi)).norm() < 1e-9);
        prop_assert!(l.distance(l.projection()) < 1e-9);
    }

    /// Rotating the whole problem (points, MIP, tool, twist) rotates the output; the
    /// constraint-frame scales do not change. Covers the chain with force + planar +
    /// velocity and with linear + velocity.
    #[test]
    fn invariant_under_rigid_rotation(
        g in pt(), a in pt(), b in pt(), m in pt(), tool in pt(), t in tw(),
        wrench in prop::array::uniform6(-30.0..30.0f64),
        reference in prop::array::uniform6(-20.0..20.0f64),
        q in rotation(), linear in any::<bool>(), safe in 0.1..5.0f64,
    ) {
        let functions = if linear {
            prop_assume!((Vector3::from(a) - Vector3::from(b)).norm() > 0.1);
            assist_fn::LINEAR | assist_fn::VELOCITY | assist_fn::FORCE
        } else {
            prop_assume!(good_plane(g, a, b));
            assist_fn::PLANAR | assist_fn::VELOCITY | assist_fn::FORCE
        };
        // Keep MIP off the line / GP off the projection so the frame's X is well defined
        // (the fallbacks pick a world axis, which is deliberately not rotation-invariant).
        let cfg = AssistDefinition {
            goal: g, p1: a, p2: b, reference_wrench: reference, force_axes: hmctr_domain::force_axis::ALL, safe_distance: safe,
            linear_scale: 0.1, angular_scale: 0.1, position_accuracy: 0.01,
            rotation_accuracy: 0.06, functions,
        };
        let c0 = AssistChain::from_config(cfg, m).unwrap();
        let x_ok = if linear {
            c0.linear().unwrap().distance(m) > 0.1
        } else {
            let p = c0.planar().unwrap();
            (Vector3::from(p.goal()) - Vector3::from(p.projection())).norm() > 0.1
        };
        prop_assume!(x_ok);
        let cfg_q = AssistDefinition {
            goal: rot(&q, g), p1: rot(&q, a), p2: rot(&q, b), ..cfg
        };
        let c1 = AssistChain::from_config(cfg_q, rot(&q, m)).unwrap();
        let o0 = c0.scaling(t, tool, wrench);
        let o1 = c1.scaling(rot_twist(&q, t), rot(&q, tool), wrench);
        let expect = rot_twist(&q, o0.twist);
        for i in 0..6 {
            prop_assert!((o1.twist[i] - expect[i]).abs() < 1e-8, "{:?} vs {:?}", o1.twist, expect);
            prop_assert!((o1.scales[i] - o0.scales[i]).abs() < 1e-9);
        }
    }

    /// Every finite input gives a finite output, for every subset of functions.
    #[test]
    fn chain_output_finite_for_finite_input(
        t in prop::array::uniform6(finite()),
        tool in prop::array::uniform3(finite()),
        wrench in prop::array::uniform6(finite()),
        reference in prop::array::uniform6(finite()),
        functions in 0u8..16, linear_scale in scale(), angular_scale in scale(),
        safe in prop::num::f64::POSITIVE,
    ) {
        let planar = functions & assist_fn::PLANAR != 0;
        let functions = if planar { functions & !assist_fn::LINEAR } else { functions };
        let (p1, p2) = if planar { ([1.0, 0.0, 1.0], [0.0, 1.0, 0.0]) } else { ([1.0, 2.0, 3.0], [-1.0, 0.5, 2.0]) };
        let cfg = AssistDefinition {
            goal: [0.3, -0.2, 0.1], p1, p2, reference_wrench: reference, force_axes: hmctr_domain::force_axis::ALL, safe_distance: safe,
            linear_scale, angular_scale, position_accuracy: 0.01, rotation_accuracy: 0.06,
            functions,
        };
        let c = AssistChain::from_config(cfg, [1.0, 2.0, 2.0]).unwrap();
        let o = c.scaling(t, tool, wrench);
        prop_assert!(o.twist.iter().all(|c| c.is_finite()), "{:?}", o.twist);
        prop_assert!(o.scales.iter().all(|c| c.is_finite() && *c >= 0.0 && *c <= 2.0));
    }

    /// Construction from arbitrary finite (possibly degenerate) points either fails with an
    /// error or yields a finite, orthonormal frame and finite outputs.
    #[test]
    fn construction_total(
        g in prop::array::uniform3(finite()), a in prop::array::uniform3(finite()),
        b in prop::array::uniform3(finite()), m in prop::array::uniform3(finite()),
        t in prop::array::uniform6(finite()),
    ) {
        if let Ok(p) = PlanarAssist::new(g, a, b, m, Scales::SEED) {
            let (o, _) = p.task_twist(t);
            prop_assert!(o.iter().all(|c| c.is_finite()));
            prop_assert!(p.frame().rotation.matrix().iter().all(|c| c.is_finite()));
        }
        if let Ok(l) = LinearAssist::new(a, b, m, Scales::SEED) {
            let (o, _) = l.task_twist(t);
            prop_assert!(o.iter().all(|c| c.is_finite()));
            prop_assert!(l.frame().rotation.matrix().iter().all(|c| c.is_finite()));
        }
    }

    /// Velocity scale is monotone non-decreasing in the distance, within [0, 2], 1 at the
    /// safe distance.
    #[test]
    fn velocity_scale_monotone(safe in 0.01..10.0f64, d1 in 0.0..100.0f64, d2 in 0.0..100.0f64) {
        let v = VelocityAssist::new([0.0; 3], safe).unwrap();
        let (lo, hi) = if d1 <= d2 { (d1, d2) } else { (d2, d1) };
        prop_assert!(v.scale_for_distance(lo) <= v.scale_for_distance(hi) + 1e-15);
        prop_assert!((0.0..=2.0).contains(&v.scale_for_distance(d1)));
        prop_assert!((v.scale_for_distance(safe) - 1.0).abs() < 1e-15);
    }

    /// Force scale always within [0.1, 1]: the floor for a zero reference on a
    /// force-assisted axis, 1 on an axis left out.
    #[test]
    fn force_scale_bounds(r in finite(), s in finite(), axes in 0u8..64) {
        let k = ForceAssist::axis_scale(r, s);
        prop_assert!((FORCE_SCALE_FLOOR..=1.0).contains(&k));
        if r == 0.0 { prop_assert_eq!(k, FORCE_SCALE_FLOOR); }
        let f = ForceAssist::new([r; 6], axes).unwrap();
        for (i, k) in f.scales(&[s; 6]).iter().enumerate() {
            if axes & (1 << i) == 0 { prop_assert_eq!(*k, 1.0); }
            else { prop_assert_eq!(*k, ForceAssist::axis_scale(r, s)); }
        }
    }

    /// Eq. 43 agrees with the physics of a rigid body: the transformed wrench does the same
    /// work on any constraint-frame twist as the sensed one does on that twist seen at the
    /// sensor (power is frame-invariant).
    #[test]
    fn wrench_transform_preserves_power(
        q_c in rotation(), q_s in rotation(), oc in pt(), os in pt(),
        w in prop::array::uniform6(-10.0..10.0f64), t in tw(),
    ) {
        let frame = ConstraintFrame { rotation: q_c, origin: Vector3::from(oc) };
        let wc = wrench_sensor_to_constraint(&frame, &q_s, &Vector3::from(os), w);
        // Twist given at the constraint origin in constraint coordinates: (v, ω).
        let (v, om) = (v3(&t[..3]), v3(&t[3..]));
        let p_power = v.dot(&v3(&wc[..3])) + om.dot(&v3(&wc[3..]));
        // The same motion at the sensor origin, in sensor coordinates.
        let r_cs = q_c.inverse() * q_s;
        let p_sc = q_c.inverse() * (Vector3::from(os) - Vector3::from(oc));
        let v_s = r_cs.inverse() * (v + om.cross(&p_sc));
        let om_s = r_cs.inverse() * om;
        let s_power = v_s.dot(&v3(&w[..3])) + om_s.dot(&v3(&w[3..]));
        prop_assert!((p_power - s_power).abs() < 1e-8 * (1.0 + p_power.abs()));
    }
}
