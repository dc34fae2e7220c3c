//! Golden tests from the seed's example inputs (appendix C.4.3, `Assistance.cpp` `main`):
//!
//! ```text
//! LP1 = (1,0,0)  LP2 = (0,0,0)  GP = (0,0,0)  MIP = (1,2,2)  PP1 = (1,0,0)  PP2 = (0,1,0)
//! CP = (5,4,1)   CR = (0.4,0.5,0.2)   Vmaster = (0.2,0.3,0.4)   Wmaster = (0.6,0.1,0.4)
//! SafeDis = 3    RotationAccuracy = 0.06
//! ```
//!
//! The seed works in inches; the numbers are reused here as metres (the maths is linear in
//! length except the velocity scale, which only depends on the ratio d/safe).
//! Expected values are worked by hand in the comments.

use hmctr_assist::*;
use hmctr_domain::{assist_fn, AssistDefinition};
use nalgebra::{Rotation3, Vector3};

const LP1: [f64; 3] = [1.0, 0.0, 0.0];
const LP2: [f64; 3] = [0.0, 0.0, 0.0];
const GP: [f64; 3] = [0.0, 0.0, 0.0];
const MIP: [f64; 3] = [1.0, 2.0, 2.0];
const PP1: [f64; 3] = [1.0, 0.0, 0.0];
const PP2: [f64; 3] = [0.0, 1.0, 0.0];
const CP: [f64; 3] = [5.0, 4.0, 1.0];
const VMASTER: [f64; 3] = [0.2, 0.3, 0.4];
const WMASTER: [f64; 3] = [0.6, 0.1, 0.4];
const SAFE: f64 = 3.0;

fn twist() -> [f64; 6] {
    [
        VMASTER[0], VMASTER[1], VMASTER[2], WMASTER[0], WMASTER[1], WMASTER[2],
    ]
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

macro_rules! assert_close {
    ($a:expr, $b:expr) => {
        assert_close!($a, $b, 1e-12)
    };
    ($a:expr, $b:expr, $tol:expr) => {{
        let (a, b): (&[f64], &[f64]) = (&$a, &$b);
        assert!(close(a, b, $tol), "{:?} != {:?}", a, b);
    }};
}

/// A literal port of the seed's `Scaling()` (appendix C): `Rc` holds the frame axes as ROWS,
/// `vcut = tranRc·v` with `tranRc = Rcᵀ`, `vscaled = diag(s)·vcut`, `vmodified = Rc·vscaled`.
fn seed_scaling(rows: [[f64; 3]; 3], v: [f64; 3], s: [f64; 3]) -> [f64; 3] {
    let mut cut = [0.0; 3];
    for i in 0..3 {
        for j in 0..3 {
            cut[i] += rows[j][i] * v[j]; // tranRc[i][j] = Rc[j][i]
        }
    }
    let scaled = [cut[0] * s[0], cut[1] * s[1], cut[2] * s[2]];
    let mut out = [0.0; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i] += rows[i][j] * scaled[j];
        }
    }
    out
}

fn rows_of(frame: &ConstraintFrame) -> [[f64; 3]; 3] {
    [
        frame.axis(0).into(),
        frame.axis(1).into(),
        frame.axis(2).into(),
    ]
}

// ---------------------------------------------------------------- planar

/// Plane through GP, PP1, PP2: normal (PP1−GP)×(PP2−GP) = (1,0,0)×(0,1,0) = (0,0,1), d = 0:
/// the plane z = 0. Eq. 4: K = −(0·1 + 0·2 + 1·2 + 0)/1 = −2; eq. 5: projection = (1,2,0).
/// X = (GP − projection)/|·| = (−1,−2,0)/√5; Z = (0,0,1);
/// Y = Z×X = (0·0 − 1·(−2), 1·(−1) − 0·0, 0)/√5 = (2,−1,0)/√5.
#[test]
fn planar_frame_from_seed_points() {
    let p = PlanarAssist::new(GP, PP1, PP2, MIP, Scales::SEED).unwrap();
    let r5 = 5f64.sqrt();
    assert_close!(p.projection(), [1.0, 2.0, 0.0]);
    assert_close!(p.normal(), [0.0, 0.0, 1.0]);
    let f = p.frame();
    assert_close!(<[f64; 3]>::from(f.axis(0)), [-1.0 / r5, -2.0 / r5, 0.0]);
    assert_close!(<[f64; 3]>::from(f.axis(1)), [2.0 / r5, -1.0 / r5, 0.0]);
    assert_close!(<[f64; 3]>::from(f.axis(2)), [0.0, 0.0, 1.0]);
    // The base→constraint map is Rᵀ: X itself maps to (1,0,0).
    let x = f.to_constraint(&f.axis(0));
    assert_close!(<[f64; 3]>::from(x), [1.0, 0.0, 0.0]);
    // CP = (5,4,1) is 1 above the plane.
    assert!((p.signed_distance(CP) - 1.0).abs() < 1e-12);
}

/// Linear: the normal is world z, so diag(1,1,0.1) in the frame gives (0.2, 0.3, 0.04).
/// Angular: X and Y span the world xy-plane, both scaled 0.1, Z free: the xy part of W is
/// scaled, (0.6, 0.1, 0.4) → (0.06, 0.01, 0.4).
#[test]
fn planar_task_golden() {
    let p = PlanarAssist::new(GP, PP1, PP2, MIP, Scales::SEED).unwrap();
    let (out, s) = p.task_twist(twist());
    assert_close!(out, [0.2, 0.3, 0.04, 0.06, 0.01, 0.4]);
    assert_close!(s, [1.0, 1.0, 0.1, 0.1, 0.1, 1.0]);
}

/// Records the disagreement with the seed's `DesignscaleRPY(0.1, 1, 0.1)`: it frees the
/// frame's Y axis (2,−1,0)/√5 — a tilt of the blade OUT of the plane z = 0 — and scales the
/// turn about the normal.
///
/// The seed's literal code on the example: wcut = Rcᵀ·W = 0.6·X + 0.1·Y + 0.4·Z
///   = ((−0.6 + 0.2)/√5, (−1.2 − 0.1)/√5, 0.4) = (−0.4/√5, −1.3/√5, 0.4);
/// scaled (0.1, 1, 0.1): (−0.04/√5, −1.3/√5, 0.04); Rc·that:
///   x = X·(…) = (0.04 + 2.6)/5 = 0.528, y = Y·(…) = (−0.08 + 1.3)/5 = 0.244, z = 0.04.
/// So the seed passes most of the out-of-plane rotation (wx, wy) and cuts the in-plane turn
/// wz from 0.4 to 0.04. Ours: (0.06, 0.01, 0.4).
#[test]
fn seed_planar_angular_frees_y_not_the_normal() {
    let p = PlanarAssist::new(GP, PP1, PP2, MIP, Scales::SEED).unwrap();
    let seed = seed_scaling(rows_of(p.frame()), WMASTER, [0.1, 1.0, 0.1]);
    assert_close!(seed, [0.528, 0.244, 0.04]);
    let (ours, _) = p.task_twist(twist());
    assert_close!(ours[3..], [0.06, 0.01, 0.4]);
    // The seed's linear result agrees here only because the normal is a base axis:
    // vcut = Rcᵀ·V = (0.4/√5, −0.7/√5, 0.4) → (…, 0.04) → Rc·: (0.2, 0.3, 0.04).
    let seed_v = seed_scaling(rows_of(p.frame()), VMASTER, [1.0, 1.0, 0.1]);
    assert_close!(seed_v, [0.2, 0.3, 0.04]);
}

/// Frame convention: plane through (0,0,0), (1,0,1), (0,1,0). Normal = (1,0,1)×(0,1,0)
/// = (0·0 − 1·1, 1·0 − 1·0, 1·1 − 0·0) = (−1,0,1), unit (−1,0,1)/√2.
/// v = (0,1,2) = (−1,0,1) [normal, √2·n] + (1,0,1) + (0,1,0) [in-plane].
/// Expected: 0.1·(−1,0,1) + (1,0,1) + (0,1,0) = (0.9, 1, 1.1).
///
/// The seed's code (axes as rows, `vcut = tranRc·v`) computes Rc·S·Rcᵀ·v instead of
/// Rcᵀ·S·Rc·v: that scales along the *columns* of Rc, which are not the frame axes unless Rc
/// is symmetric (e.g. every axis ± a base axis). Here, with MIP = (1,2,2), the seed
/// attenuates the wrong direction and leaks normal motion.
#[test]
fn frame_convention_scales_the_true_normal() {
    let p = PlanarAssist::new(
        [0.0; 3],
        [1.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        MIP,
        Scales::SEED,
    )
    .unwrap();
    let h = 0.5f64.sqrt();
    assert_close!(p.normal(), [-h, 0.0, h]);
    let (out, _) = p.task_twist([0.0, 1.0, 2.0, 0.0, 0.0, 0.0]);
    assert_close!(out[..3], [0.9, 1.0, 1.1]);
    let n = Vector3::new(-h, 0.0, h);
    let vin = Vector3::new(0.0, 1.0, 2.0);
    let vout = Vector3::new(out[0], out[1], out[2]);
    assert!((n.dot(&vout) - 0.1 * n.dot(&vin)).abs() < 1e-12);
    let inplane = |v: Vector3<f64>| v - n * n.dot(&v);
    assert!((inplane(vout) - inplane(vin)).norm() < 1e-12);

    let seed = seed_scaling(rows_of(p.frame()), [0.0, 1.0, 2.0], [1.0, 1.0, 0.1]);
    let seed_v = Vector3::from(seed);
    assert!(
        (n.dot(&seed_v) - 0.1 * n.dot(&vin)).abs() > 0.1,
        "the seed's convention happens to agree: {seed:?}"
    );
}

/// MIP projecting onto GP: X would be zero in the seed (division by zero); ours falls back
/// to PP1's direction from GP.
#[test]
fn planar_projection_at_goal_falls_back_to_pp1() {
    let p = PlanarAssist::new(GP, PP1, PP2, [0.0, 0.0, 3.0], Scales::SEED).unwrap();
    assert_close!(p.projection(), [0.0, 0.0, 0.0]);
    assert_close!(<[f64; 3]>::from(p.frame().axis(0)), [1.0, 0.0, 0.0]);
    assert_close!(<[f64; 3]>::from(p.frame().axis(1)), [0.0, 1.0, 0.0]);
}

#[test]
fn planar_refuses_degenerate_points() {
    let e = PlanarAssist::new(GP, [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], MIP, Scales::SEED).unwrap_err();
    assert_eq!(e.field, "gp/pp1/pp2");
    let e = PlanarAssist::new(GP, GP, PP2, MIP, Scales::SEED).unwrap_err();
    assert_eq!(e.field, "gp/pp1");
    let e = PlanarAssist::new(GP, PP1, PP1, MIP, Scales::SEED).unwrap_err();
    assert_eq!(e.field, "pp1/pp2");
    let e = PlanarAssist::new(GP, PP1, PP2, [f64::NAN, 0.0, 0.0], Scales::SEED).unwrap_err();
    assert_eq!(e.field, "mip");
    let bad = Scales {
        linear: 1.5,
        angular: 0.1,
    };
    assert_eq!(
        PlanarAssist::new(GP, PP1, PP2, MIP, bad).unwrap_err().field,
        "linear_scale"
    );
    assert!(e.to_string().contains("mip"));
}

// ---------------------------------------------------------------- linear

/// Line LP1 = (1,0,0), LP2 = origin: the x axis. Eq. 20: K = (MIP−LP1)·(LP2−LP1)/|LP2−LP1|²
/// = (0,2,2)·(−1,0,0)/1 = 0 → P₀ = LP1 = (1,0,0).
/// Z = LP1 − LP2 = (1,0,0); X = MIP − P₀ = (0,2,2) → (0,1,1)/√2;
/// Y = Z×X = (0·1 − 0·1, 0·0 − 1·1, 1·1 − 0·0)/√2 = (0,−1,1)/√2.
/// Task: V along the line (0.2) kept, perpendicular (0.3, 0.4) × 0.1 → (0.2, 0.03, 0.04);
/// W spin about the line (0.6) kept, tilts × 0.1 → (0.6, 0.01, 0.04).
#[test]
fn linear_golden() {
    let l = LinearAssist::new(LP1, LP2, MIP, Scales::SEED).unwrap();
    let h = 0.5f64.sqrt();
    assert_close!(l.projection(), [1.0, 0.0, 0.0]);
    assert_close!(l.direction(), [1.0, 0.0, 0.0]);
    assert_close!(<[f64; 3]>::from(l.frame().axis(0)), [0.0, h, h]);
    assert_close!(<[f64; 3]>::from(l.frame().axis(1)), [0.0, -h, h]);
    let (out, s) = l.task_twist(twist());
    assert_close!(out, [0.2, 0.03, 0.04, 0.6, 0.01, 0.04]);
    assert_close!(s, [0.1, 0.1, 1.0, 0.1, 0.1, 1.0]);
    // CP = (5,4,1) is √(16 + 1) from the x axis.
    assert!((l.distance(CP) - 17f64.sqrt()).abs() < 1e-12);
}

/// Records two disagreements with the seed's linear `Scaling()`:
///
/// 1. `DesignscaleRPY(1, 0.1, 0.1)` frees the frame's X axis (0,1,1)/√2, perpendicular to the
///    line, and scales the spin about the line. Literal code: wline = Rlᵀ·W
///    = 0.6·X + 0.1·Y + 0.4·Z = (0.4, 0.5/√2, 0.7/√2); scaled (1, 0.1, 0.1):
///    (0.4, 0.05/√2, 0.07/√2); Rl·: x = X·(…) = 0.025 + 0.035 = 0.06,
///    y = Y·(…) = −0.025 + 0.035 = 0.01, z = Z·(…) = 0.4 → (0.06, 0.01, 0.4):
///    the drill spin wx is cut from 0.6 to 0.06 and the tilt wz passes.
/// 2. The row convention (see `ConstraintFrame`): the frame is not symmetric here, so even
///    the linear part is wrong. vline = 0.2·X + 0.3·Y + 0.4·Z = (0.4, −0.1/√2, 0.5/√2);
///    scaled (0.1, 0.1, 1): (0.04, −0.01/√2, 0.5/√2); Rl·: x = −0.005 + 0.25 = 0.245,
///    y = 0.005 + 0.25 = 0.255, z = 0.04 → (0.245, 0.255, 0.04): motion along the line
///    (0.2) is changed and off-line motion (0.3 in y) nearly passes. Ours: (0.2, 0.03, 0.04).
#[test]
fn seed_linear_angular_frees_x_not_the_line() {
    let l = LinearAssist::new(LP1, LP2, MIP, Scales::SEED).unwrap();
    let rows = rows_of(l.frame());
    assert_close!(
        seed_scaling(rows, WMASTER, [1.0, 0.1, 0.1]),
        [0.06, 0.01, 0.4]
    );
    assert_close!(
        seed_scaling(rows, VMASTER, [0.1, 0.1, 1.0]),
        [0.245, 0.255, 0.04]
    );
    let (ours, _) = l.task_twist(twist());
    assert_close!(ours, [0.2, 0.03, 0.04, 0.6, 0.01, 0.04]);
}

#[test]
fn linear_refuses_coincident_points_and_handles_mip_on_line() {
    let e = LinearAssist::new(LP1, LP1, MIP, Scales::SEED).unwrap_err();
    assert_eq!(e.field, "lp1/lp2");
    // MIP on a horizontal line: the seed's fallback divides by c3 = 0.
    let l = LinearAssist::new(LP1, LP2, [0.5, 0.0, 0.0], Scales::SEED).unwrap();
    let x = l.frame().axis(0);
    assert!(x.dot(&Vector3::x()).abs() < 1e-12 && (x.norm() - 1.0).abs() < 1e-12);
    let (out, _) = l.task_twist(twist());
    assert_close!(out, [0.2, 0.03, 0.04, 0.6, 0.01, 0.04]);
}

// ---------------------------------------------------------------- velocity

/// GP = 0, CP = (5,4,1): d = √42 ≈ 6.4807 > 3, eq. 32: 2 − 3/√42 ≈ 1.537090.
/// V = (0.2, 0.3, 0.4) × 1.537090 = (0.307418, 0.461127, 0.614836); W unchanged.
#[test]
fn velocity_golden_far() {
    let v = VelocityAssist::new(GP, SAFE).unwrap();
    let (out, s) = v.apply(twist(), CP);
    let k = 2.0 - 3.0 / 42f64.sqrt();
    assert!((s - k).abs() < 1e-12 && (s - 1.537090).abs() < 1e-6);
    assert_close!(out, [0.2 * k, 0.3 * k, 0.4 * k, 0.6, 0.1, 0.4]);
    assert_close!(out[..3], [0.307418, 0.461127, 0.614836], 1e-6);
}

/// Inside the safe distance: eq. 33 gives d/safe; the seed's code gives 1 − d/safe.
/// d = 1, safe = 3: eq. 33 → 1/3; code → 2/3. Just inside (d = 3 − 1e-9): eq. 33 → ≈1
/// (continuous with eq. 32's 1 at d = safe); code → ≈0 (a step from 1 to 0).
/// At the goal: eq. 33 → 0, code → 1 (full speed into the goal).
#[test]
fn velocity_inside_follows_eq33_not_the_code() {
    let v = VelocityAssist::new(GP, SAFE).unwrap();
    let seed_code = |d: f64| {
        if d >= SAFE {
            2.0 - SAFE / d
        } else {
            1.0 - d / SAFE
        }
    };
    assert!((v.scale_for_distance(1.0) - 1.0 / 3.0).abs() < 1e-15);
    assert!((seed_code(1.0) - 2.0 / 3.0).abs() < 1e-15);
    let near = SAFE - 1e-9;
    assert!((v.scale_for_distance(near) - 1.0).abs() < 1e-9);
    assert!(seed_code(near) < 1e-9);
    assert_eq!(v.scale_for_distance(SAFE), 1.0);
    assert_eq!(v.scale_for_distance(0.0), 0.0);
    assert_eq!(seed_code(0.0), 1.0);
    let (out, s) = v.apply(twist(), GP);
    assert_eq!(s, 0.0);
    assert_close!(out, [0.0, 0.0, 0.0, 0.6, 0.1, 0.4]);
}

#[test]
fn velocity_far_is_capped_and_edge_cases_are_finite() {
    let mut v = VelocityAssist::new(GP, SAFE).unwrap();
    assert_eq!(v.scale_for_distance(f64::INFINITY), 2.0);
    assert!(v.scale_for_distance(1e300) <= 2.0);
    v.max_scale = 1.5;
    assert_eq!(v.scale_for_distance(1e6), 1.5);
    assert!((v.scale_for_distance(4.0) - 1.25).abs() < 1e-15);
    // Difference overflows to +inf: capped, finite.
    let (out, s) = v.apply(twist(), [f64::MAX, -f64::MAX, 0.0]);
    assert_eq!(s, 1.5);
    assert!(out.iter().all(|c| c.is_finite()));
    assert_eq!(v.scale_at([f64::NAN, 0.0, 0.0]), 0.0);
    assert_eq!(
        VelocityAssist::new(GP, 0.0).unwrap_err().field,
        "safe_distance"
    );
    assert_eq!(
        VelocityAssist::new(GP, f64::NAN).unwrap_err().field,
        "safe_distance"
    );
}

// ---------------------------------------------------------------- force

/// Reference fz = −20 N (pressing down), the others 0, every axis force-assisted (the
/// seed's default).
/// sensed fz = −10: (−20 + 10)/−20 = 0.5; −19: 0.05 → floor 0.1; −25: −0.25 → 0.1;
/// +5 (pulling away): 1.25 → capped at 1; a zero-reference axis: 0.1, the seed's third
/// condition ("keep this force at zero"); an axis left out of the definition: 1.
#[test]
fn force_scales_eq35() {
    let all = hmctr_domain::force_axis::ALL;
    let f = ForceAssist::new([0.0, 0.0, -20.0, 0.0, 0.0, 0.0], all).unwrap();
    let s = f.scales(&[3.0, 0.0, -10.0, 0.0, 1.0, 0.0]);
    assert_close!(s, [0.1, 0.1, 0.5, 0.1, 0.1, 0.1]);
    // Only fz force-assisted: the others are free.
    let fz = hmctr_domain::force_axis::bit("fz").unwrap();
    let f = ForceAssist::new([0.0, 0.0, -20.0, 0.0, 0.0, 0.0], fz).unwrap();
    assert_close!(
        f.scales(&[3.0, 0.0, -10.0, 0.0, 1.0, 0.0]),
        [1.0, 1.0, 0.5, 1.0, 1.0, 1.0]
    );
    assert!((ForceAssist::axis_scale(-20.0, -19.0) - 0.1).abs() < 1e-15);
    assert_eq!(ForceAssist::axis_scale(-20.0, -25.0), 0.1);
    assert_eq!(ForceAssist::axis_scale(-20.0, 5.0), 1.0);
    assert_eq!(ForceAssist::axis_scale(10.0, 5.0), 0.5);
    assert_eq!(ForceAssist::axis_scale(10.0, 15.0), 0.1);
    assert_eq!(ForceAssist::axis_scale(10.0, f64::NAN), 0.1);
    assert_eq!(ForceAssist::axis_scale(0.0, 0.0), 0.1);
    assert_eq!(
        ForceAssist::new([f64::NAN; 6], all).unwrap_err().field,
        "reference_wrench"
    );
}

/// The seed's own force example (appendix C.3.2, `main` of the force assist code): its
/// frames, reference (5, 10, 0, 0, 0, 0), sensed wrench and sensor origin. The seed's code,
/// ported line for line here (`Force::buildTf` and the scale loop of `VelocityModify`),
/// against the library with every axis force-assisted — the seed's default: the four zero
/// references hold those axes at 0.1.
#[test]
fn the_seeds_force_example_reproduces_under_the_default() {
    let rbc = [[0.866, -0.5, 0.0], [0.5, 0.866, 0.0], [0.0, 0.0, 1.0]];
    let rbs = [
        [0.933, 0.067, 0.354],
        [0.067, 0.933, -0.354],
        [-0.354, 0.354, 0.866],
    ];
    let frc = [5.0, 10.0, 0.0, 0.0, 0.0, 0.0];
    let fss = [1.0, 6.0, -0.25, 3.0, -0.25, -0.25];
    let csorg = [1.0, 0.0, 0.2];
    // The seed: Rcs = Rcb·Rbs; Tf = [[Rcs, 0], [P·Rcs, Rcs]]; Fsc = Tf·Fss.
    let mul = |a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]| -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
    };
    let rcb: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| rbc[j][i]));
    let rcs = mul(&rcb, &rbs);
    let p = [
        [0.0, -csorg[2], csorg[1]],
        [csorg[2], 0.0, -csorg[0]],
        [-csorg[1], csorg[0], 0.0],
    ];
    let mid = mul(&p, &rcs);
    let mut tf = [[0.0; 6]; 6];
    for i in 0..3 {
        for j in 0..3 {
            tf[i][j] = rcs[i][j];
            tf[i + 3][j + 3] = rcs[i][j];
            tf[i + 3][j] = mid[i][j];
        }
    }
    let fsc: [f64; 6] = std::array::from_fn(|i| (0..6).map(|j| tf[i][j] * fss[j]).sum());
    let seed_scale: [f64; 6] = std::array::from_fn(|i| {
        if frc[i] == 0.0 {
            0.1
        } else if frc[i] - fsc[i] > 0.0 {
            ((frc[i] - fsc[i]) / frc[i]).max(0.1)
        } else {
            0.1
        }
    });
    // The library: the constraint frame ᴮ_C R = rbc at the origin, the sensor ᴮ_S R = rbs at
    // ᴮ_C R · csorg (so that ᶜP_SORG = csorg).
    let m = |r: [[f64; 3]; 3]| {
        Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_fn(|i, j| r[i][j]))
    };
    let frame = ConstraintFrame {
        rotation: m(rbc),
        origin: Vector3::zeros(),
    };
    let sensed =
        wrench_sensor_to_constraint(&frame, &m(rbs), &(m(rbc) * Vector3::from(csorg)), fss);
    // Forces exactly; moments to the seed's three decimals: its rotations are rounded, so
    // ᴮ_C Rᵀ·ᴮ_C R is 1e-4 off the identity and the library's ᶜP_SORG (from the sensor's
    // base position) is not quite `csorg`.
    assert_close!(sensed[..3], fsc[..3], 1e-12);
    assert_close!(sensed[3..], fsc[3..], 1e-3);
    let f = ForceAssist::new(frc, hmctr_domain::force_axis::ALL).unwrap();
    assert_close!(f.scales(&sensed), seed_scale, 1e-12);
    // What that is: fx and fy scaled by how close the sensed force is to the reference,
    // the zero-reference axes at the floor.
    assert!(seed_scale[0] > 0.1 && seed_scale[0] < 1.0, "{seed_scale:?}");
    assert_eq!(&seed_scale[2..], &[0.1; 4]);
}

/// Eqs. 42–43. Constraint frame = world; sensor rotated +90° about z, origin (0,0,1).
/// ˢF = (1,0,0) → ᶜF = Rz(90°)·(1,0,0) = (0,1,0).
/// ᶜN = ᶜP × ᶜF + R·ˢN = (0,0,1)×(0,1,0) + Rz(90°)·(0,0,2)
///    = (0·0 − 1·1, 1·0 − 0·0, 0) + (0,0,2) = (−1, 0, 2).
/// Then the constraint frame of the planar example (X = (−1,−2,0)/√5, origin (1,2,0)) with
/// the sensor axis-aligned at (1,2,1): ᶜ_S R = Rcᵀ, ᶜP = Rcᵀ·(0,0,1) = (0,0,1);
/// ˢF = (0,0,−10) (world down) → ᶜF = (0,0,−10) (Z is world z), moment 0 (P ∥ F).
#[test]
fn wrench_transform_eq43() {
    let w = wrench_sensor_to_constraint(
        &ConstraintFrame::world(),
        &Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        &Vector3::new(0.0, 0.0, 1.0),
        [1.0, 0.0, 0.0, 0.0, 0.0, 2.0],
    );
    assert_close!(w, [0.0, 1.0, 0.0, -1.0, 0.0, 2.0], 1e-12);

    let p = PlanarAssist::new(GP, PP1, PP2, MIP, Scales::SEED).unwrap();
    let w = wrench_sensor_to_constraint(
        p.frame(),
        &Rotation3::identity(),
        &Vector3::new(1.0, 2.0, 1.0),
        [0.0, 0.0, -10.0, 0.0, 0.0, 0.0],
    );
    assert_close!(w, [0.0, 0.0, -10.0, 0.0, 0.0, 0.0], 1e-12);
    // A sideways world force (1,0,0) at the sensor: ᶜF = Rcᵀ·(1,0,0) = (X_x, Y_x, Z_x)
    // = (−1/√5, 2/√5, 0); ᶜN = (0,0,1) × ᶜF = (−ᶜF_y, ᶜF_x, 0) = (−2/√5, −1/√5, 0).
    let w = wrench_sensor_to_constraint(
        p.frame(),
        &Rotation3::identity(),
        &Vector3::new(1.0, 2.0, 1.0),
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    let r5 = 5f64.sqrt();
    assert_close!(
        w,
        [-1.0 / r5, 2.0 / r5, 0.0, -2.0 / r5, -1.0 / r5, 0.0],
        1e-12
    );
}

// ---------------------------------------------------------------- chain

fn seed_config(functions: u8) -> AssistDefinition {
    AssistDefinition {
        goal: GP,
        p1: PP1,
        p2: PP2,
        reference_wrench: [0.0, 0.0, -20.0, 0.0, 0.0, 0.0],
        force_axes: hmctr_domain::force_axis::ALL,
        safe_distance: SAFE,
        linear_scale: 0.1,
        angular_scale: 0.1,
        position_accuracy: 0.01,
        rotation_accuracy: 0.06,
        functions,
    }
}

/// Force + planar + velocity on the seed example, tool at CP, sensed fz = −10 N in the
/// constraint frame (Z = world z here), force assist on fz only (the other axes left free,
/// as a cutting task does):
/// force: z × 0.5 → planar: z × 0.1, wx, wy × 0.1 → velocity: V × k, k = 2 − 3/√42.
/// V = (0.2k, 0.3k, 0.4·0.05·k) = (0.307418, 0.461127, 0.030742); W = (0.06, 0.01, 0.4).
/// Scales [k, k, 0.05k, 0.1, 0.1, 1]. With every axis force-assisted (the seed's default)
/// the zero references add the floor on every other axis.
#[test]
fn chain_force_planar_velocity_golden() {
    let f = assist_fn::FORCE | assist_fn::PLANAR | assist_fn::VELOCITY;
    let mut cfg = seed_config(f);
    cfg.force_axes = hmctr_domain::force_axis::bit("fz").unwrap();
    let c = AssistChain::from_config(cfg, MIP).unwrap();
    let out = c.scaling(twist(), CP, [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]);
    let k = 2.0 - 3.0 / 42f64.sqrt();
    assert_close!(out.twist, [0.2 * k, 0.3 * k, 0.02 * k, 0.06, 0.01, 0.4]);
    assert_close!(out.scales, [k, k, 0.05 * k, 0.1, 0.1, 1.0]);
    assert_eq!(out.phase, Phase::Task);
    let all = AssistChain::from_config(seed_config(f), MIP).unwrap();
    let out = all.scaling(twist(), CP, [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]);
    assert_close!(out.scales, [0.1 * k, 0.1 * k, 0.05 * k, 0.01, 0.01, 0.1]);
}

#[test]
fn chain_linear_and_subsets() {
    let mut cfg = seed_config(assist_fn::LINEAR);
    cfg.p1 = LP1;
    cfg.p2 = LP2;
    let c = AssistChain::from_config(cfg, MIP).unwrap();
    let out = c.scaling(twist(), CP, [0.0; 6]);
    assert_close!(out.twist, [0.2, 0.03, 0.04, 0.6, 0.01, 0.04]);

    // No function: pass-through.
    let c = AssistChain::from_config(seed_config(0), MIP).unwrap();
    let out = c.scaling(twist(), CP, [0.0; 6]);
    assert_close!(out.twist, twist());
    assert_close!(out.scales, [1.0; 6]);

    // Force alone on fz: world frame, fz −10 of −20 halves vz.
    let mut cfg = seed_config(assist_fn::FORCE);
    cfg.force_axes = hmctr_domain::force_axis::bit("fz").unwrap();
    let c = AssistChain::from_config(cfg, MIP).unwrap();
    let out = c.scaling(twist(), CP, [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]);
    assert_close!(out.twist, [0.2, 0.3, 0.2, 0.6, 0.1, 0.4]);
    // On every axis (the seed's default): the zero references hold the rest at 0.1.
    let c = AssistChain::from_config(seed_config(assist_fn::FORCE), MIP).unwrap();
    let out = c.scaling(twist(), CP, [0.0, 0.0, -10.0, 0.0, 0.0, 0.0]);
    assert_close!(out.twist, [0.02, 0.03, 0.2, 0.06, 0.01, 0.04]);

    // Non-finite twist: hold.
    let c = AssistChain::from_config(seed_config(assist_fn::PLANAR), MIP).unwrap();
    let out = c.scaling([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], CP, [0.0; 6]);
    assert_close!(out.twist, [0.0; 6]);
}

#[test]
fn chain_refuses_bad_definitions_naming_the_field() {
    let err = |cfg: AssistDefinition| AssistChain::from_config(cfg, MIP).unwrap_err().field;
    let mut c = seed_config(assist_fn::PLANAR);
    c.p2 = [2.0, 0.0, 0.0];
    assert_eq!(err(c), "goal/p1/p2");
    let mut c = seed_config(assist_fn::LINEAR);
    c.p2 = c.p1;
    assert_eq!(err(c), "p1/p2");
    assert_eq!(
        err(seed_config(assist_fn::PLANAR | assist_fn::LINEAR)),
        "functions"
    );
    assert_eq!(err(seed_config(0x80)), "functions");
    let mut c = seed_config(assist_fn::VELOCITY);
    c.safe_distance = 0.0;
    assert_eq!(err(c), "safe_distance");
    // NaN anywhere, even in a field the selected functions do not use.
    let mut c = seed_config(assist_fn::VELOCITY);
    c.reference_wrench[4] = f64::NAN;
    assert_eq!(err(c), "reference_wrench");
    let mut c = seed_config(0);
    c.rotation_accuracy = f64::INFINITY;
    assert_eq!(err(c), "rotation_accuracy");
    assert_eq!(
        AssistChain::from_config(seed_config(0), [0.0, f64::NAN, 0.0])
            .unwrap_err()
            .field,
        "mip"
    );
    let mut c = seed_config(assist_fn::PLANAR);
    c.angular_scale = -0.1;
    assert_eq!(err(c), "angular_scale");
}

/// The seed's initialisation orientation (eqs. 7–9) for the planar example's frame, via the
/// project's RPY convention: R = Rz(roll)·Ry(pitch)·Rx(yaw) with columns X, Y, Z.
/// R = [[−1/√5, 2/√5, 0], [−2/√5, −1/√5, 0], [0, 0, 1]]: pitch = atan2(0, 1) = 0,
/// roll = atan2(r21, r11) = atan2(−2, −1) ≈ −2.0344, yaw = atan2(r32, r33) = 0.
#[test]
fn frame_rpy() {
    let p = PlanarAssist::new(GP, PP1, PP2, MIP, Scales::SEED).unwrap();
    let rpy = p.frame().rpy();
    assert!((rpy.roll - (-2f64).atan2(-1.0)).abs() < 1e-12);
    assert!(rpy.pitch.abs() < 1e-12 && rpy.yaw.abs() < 1e-12);
}

/// Regression (found by `props::construction_total`): spans of 1e103 and 1e136 m overflowed
/// the squares in the normal's norm (the frame came out as zeros), and a 6e73 m line next to
/// a 2e234 m MIP underflowed them. Construction now works on points divided by a power of
/// two and normalises by the largest component first.
#[test]
fn extreme_magnitudes_give_orthonormal_frames() {
    let p = PlanarAssist::new(
        [0.0; 3],
        [0.0, 0.0, 3.4763843485978195e103],
        [1.6283559366961795e136, 0.0, 0.0],
        [0.0; 3],
        Scales::SEED,
    )
    .unwrap();
    assert_close!(p.normal(), [0.0, 1.0, 0.0]);
    let l = LinearAssist::new(
        [0.0; 3],
        [0.0, 6.057824542624741e73, 0.0],
        [0.0, 0.0, 2.3707159747046458e234],
        Scales::SEED,
    )
    .unwrap();
    assert_close!(l.direction(), [0.0, -1.0, 0.0]);
    assert_close!(<[f64; 3]>::from(l.frame().axis(0)), [0.0, 0.0, 1.0]);
    let p = PlanarAssist::new(
        [f64::MAX, 0.0, 0.0],
        [-f64::MAX, 0.0, 0.0],
        [0.0, f64::MAX, 0.0],
        [0.0, 0.0, -f64::MAX],
        Scales::SEED,
    )
    .unwrap();
    assert!(p.projection().iter().all(|c| c.is_finite()));
    assert!(p.signed_distance([0.0, 0.0, f64::MAX]).is_finite());
}
