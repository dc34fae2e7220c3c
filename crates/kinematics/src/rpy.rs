//! Roll/pitch/yaw angles as used by the HMCTR task plan files.
//!
//! Convention (seed report eqs. 7–9 and 21–23): `R = Rz(roll) · Ry(pitch) · Rx(yaw)`,
//! i.e. yaw about the tool X axis (the approach direction), then pitch about Y,
//! then roll about Z, all about fixed (world) axes. This module is the one place in
//! the project that converts between angles and rotations.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// Below this value of `cos(pitch)` the extraction treats the rotation as gimbal-locked.
///
/// Chosen near `sqrt(f64::EPSILON)`: above it the regular formulas lose at most ~1e-8 rad,
/// below it the lock branch (yaw = 0) misrepresents the rotation by at most ~1e-8.
const GIMBAL_LOCK_COS: f64 = 1e-8;

/// Roll, pitch, yaw in radians: `R = Rz(roll) · Ry(pitch) · Rx(yaw)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rpy {
    /// Rotation about world Z (applied last), rad.
    pub roll: f64,
    /// Rotation about world Y, rad; extraction returns it in [-π/2, π/2].
    pub pitch: f64,
    /// Rotation about world X (applied first; about the tool approach axis), rad.
    pub yaw: f64,
}

impl Rpy {
    /// Angles in radians.
    pub fn new(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { roll, pitch, yaw }
    }

    /// Angles in degrees (plan-file units).
    pub fn from_degrees(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Self {
        Self::new(
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            yaw_deg.to_radians(),
        )
    }

    /// `[roll, pitch, yaw]` in degrees.
    pub fn to_degrees(&self) -> [f64; 3] {
        [
            self.roll.to_degrees(),
            self.pitch.to_degrees(),
            self.yaw.to_degrees(),
        ]
    }

    /// Extracts the angles (seed eqs. 21–23).
    ///
    /// pitch = atan2(−r31, √(r11² + r21²)) ∈ [−π/2, π/2], roll = atan2(r21, r11),
    /// yaw = atan2(r32, r33). The report divides both atan2 arguments by cos(pitch);
    /// since cos(pitch) ≥ 0 here that division does not change the angle and is omitted.
    /// (Eq. 9 prints b31, c31: in eq. 6's column notation those are r32, r33, so it
    /// agrees with eq. 23.)
    ///
    /// Gimbal lock (cos(pitch) ≈ 0, approach axis vertical): only roll − yaw (pitch = +90°)
    /// or roll + yaw (pitch = −90°) is defined; we return yaw = 0 and put the whole
    /// rotation about the vertical into roll. Never returns NaN for a finite input.
    pub fn from_rotation(r: &Rotation3<f64>) -> Self {
        let m = r.matrix();
        let cos_pitch = m[(0, 0)].hypot(m[(1, 0)]);
        let pitch = (-m[(2, 0)]).atan2(cos_pitch);
        if cos_pitch < GIMBAL_LOCK_COS {
            // With yaw = 0 the second column is Rz(roll)·ey = (−sin roll, cos roll, 0)
            // for any pitch, so roll follows from r12, r22.
            let roll = (-m[(0, 1)]).atan2(m[(1, 1)]);
            Self::new(roll, pitch, 0.0)
        } else {
            let roll = m[(1, 0)].atan2(m[(0, 0)]);
            let yaw = m[(2, 1)].atan2(m[(2, 2)]);
            Self::new(roll, pitch, yaw)
        }
    }

    /// Same as [`Rpy::from_rotation`] for a unit quaternion.
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::from_rotation(&q.to_rotation_matrix())
    }

    /// `Rz(roll) · Ry(pitch) · Rx(yaw)`.
    pub fn to_rotation(&self) -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), self.pitch)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), self.yaw)
    }

    /// `Rz(roll) · Ry(pitch) · Rx(yaw)` as a unit quaternion.
    pub fn to_quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.to_rotation())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn rot_angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
        (a.inverse() * b).angle()
    }

    #[test]
    fn single_axis_rotations() {
        let r = Rpy::from_rotation(&Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3));
        assert!((r.roll - 0.3).abs() < 1e-12 && r.pitch.abs() < 1e-12 && r.yaw.abs() < 1e-12);
        let r = Rpy::from_rotation(&Rotation3::from_axis_angle(&Vector3::y_axis(), -0.4));
        assert!(r.roll.abs() < 1e-12 && (r.pitch + 0.4).abs() < 1e-12 && r.yaw.abs() < 1e-12);
        let r = Rpy::from_rotation(&Rotation3::from_axis_angle(&Vector3::x_axis(), 2.9));
        assert!(r.roll.abs() < 1e-12 && r.pitch.abs() < 1e-12 && (r.yaw - 2.9).abs() < 1e-12);
    }

    #[test]
    fn known_composite_matches_euler_order() {
        // nalgebra's from_euler_angles(roll_x, pitch_y, yaw_z) is Rz·Ry·Rx with the
        // opposite naming: our yaw (about X) is its "roll".
        let (roll, pitch, yaw) = (0.7, -0.5, 1.2);
        let expected = Rotation3::from_euler_angles(yaw, pitch, roll);
        let ours = Rpy::new(roll, pitch, yaw).to_rotation();
        assert!(rot_angle_between(&ours, &expected) < 1e-12);
        let back = Rpy::from_rotation(&expected);
        assert!((back.roll - roll).abs() < 1e-12);
        assert!((back.pitch - pitch).abs() < 1e-12);
        assert!((back.yaw - yaw).abs() < 1e-12);
    }

    #[test]
    fn approach_is_rotated_x_axis() {
        // Seed Fig. 3: steps advance along Rz(roll)Ry(pitch)·ex.
        let r = Rpy::from_degrees(9.0, 3.7, -1.0).to_rotation();
        let ex = r * Vector3::x();
        let step = Vector3::new(98.6, 15.7, -6.5);
        assert!(ex.angle(&step) < 0.3f64.to_radians());
    }

    #[test]
    fn gimbal_lock_is_finite_and_exact() {
        for &pitch in &[FRAC_PI_2, -FRAC_PI_2] {
            for &(roll, yaw) in &[(0.3, 0.2), (-2.0, 1.0), (3.0, -3.0)] {
                let r = Rpy::new(roll, pitch, yaw).to_rotation();
                let e = Rpy::from_rotation(&r);
                assert!(e.roll.is_finite() && e.pitch.is_finite() && e.yaw.is_finite());
                assert_eq!(e.yaw, 0.0);
                assert!(rot_angle_between(&e.to_rotation(), &r) < 1e-7);
            }
        }
        // Near lock (on either side of the threshold) the round trip stays accurate.
        for &eps in &[1e-6, 1e-8, 1e-9, 1e-10] {
            let r = Rpy::new(0.4, FRAC_PI_2 - eps, -0.9).to_rotation();
            let e = Rpy::from_rotation(&r);
            assert!(rot_angle_between(&e.to_rotation(), &r) < 1e-7, "eps {eps}");
        }
    }

    #[test]
    fn quaternion_path_agrees() {
        let a = Rpy::new(-1.0, 0.8, 2.5);
        let b = Rpy::from_quaternion(&a.to_quaternion());
        assert!((a.roll - b.roll).abs() < 1e-12);
        assert!((a.pitch - b.pitch).abs() < 1e-12);
        assert!((a.yaw - b.yaw).abs() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn round_trip(roll in -179.9f64..179.9, pitch in -89.0f64..89.0, yaw in -179.9f64..179.9) {
            let a = Rpy::from_degrees(roll, pitch, yaw);
            let b = Rpy::from_rotation(&a.to_rotation());
            proptest::prop_assert!((a.roll - b.roll).abs() < 1e-9);
            proptest::prop_assert!((a.pitch - b.pitch).abs() < 1e-9);
            proptest::prop_assert!((a.yaw - b.yaw).abs() < 1e-9);
        }
    }
}
