use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3, Vector6};

use crate::planar::scale_twist;
use crate::{AssistError, ConstraintFrame, Twist, Wrench};

/// Lowest force-assist scale (seed §2.4.3.1): the tool is never slowed below 10% so it cannot
/// get stuck against a contact.
pub const FORCE_SCALE_FLOOR: f64 = 0.1;

/// Eq. 43's 6×6 force–moment transform `T_f = [[R, 0], [P̂·R, R]]` with `R = ᶜ_S R` and
/// `P̂` the cross-product matrix of `ᶜP_SORG` (the sensor origin in the constraint frame):
/// `ᶜF = R·ˢF`, `ᶜN = ᶜP_SORG × (R·ˢF) + R·ˢN` (moments about the constraint origin).
pub fn force_moment_transform(r_cs: &Rotation3<f64>, p_sorg_c: &Vector3<f64>) -> Matrix6<f64> {
    let r = *r_cs.matrix();
    let pr: Matrix3<f64> = p_sorg_c.cross_matrix() * r;
    let mut t = Matrix6::zeros();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    t.fixed_view_mut::<3, 3>(3, 0).copy_from(&pr);
    t.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    t
}

/// Transforms a wrench sensed in the sensor frame into the constraint frame (eqs. 42–43).
///
/// `sensor_rotation` is ᴮ_S R (columns = sensor axes in the base frame), `sensor_origin`
/// the sensor origin in the base frame. Eq. 42: ᶜ_S R = (ᴮ_C R)⁻¹ · ᴮ_S R; the sensor origin
/// in the constraint frame is ᶜP_SORG = (ᴮ_C R)ᵀ · (p_S − p_C).
pub fn wrench_sensor_to_constraint(
    frame: &ConstraintFrame,
    sensor_rotation: &Rotation3<f64>,
    sensor_origin: &Vector3<f64>,
    wrench: Wrench,
) -> Wrench {
    let r_cs = frame.rotation.inverse() * sensor_rotation;
    let p = frame.to_constraint(&(sensor_origin - frame.origin));
    let w = force_moment_transform(&r_cs, &p) * Vector6::from(wrench);
    w.into()
}

/// Force assist (seed §2.4.3): per constraint-frame axis, scales the commanded velocity down
/// as the sensed wrench approaches the operator's reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceAssist {
    /// Reference wrench in the constraint frame `[fx fy fz mx my mz]` (N, N·m). Forces scale
    /// the linear velocity of the same axis, moments the angular velocity (eq. 36).
    pub reference: Wrench,
    /// `hmctr_domain::force_axis` bits: the axes force assist scales; the others keep scale 1.
    pub axes: u8,
}

impl ForceAssist {
    /// Refuses a non-finite reference.
    pub fn new(reference: Wrench, axes: u8) -> Result<Self, AssistError> {
        if reference.iter().all(|c| c.is_finite()) {
            Ok(Self { reference, axes })
        } else {
            Err(AssistError::non_finite("reference_wrench"))
        }
    }

    /// Scale of one force-assisted axis, eq. 35 and its conditions: `S = (f_ref −
    /// f_sensed)/f_ref`, at least [`FORCE_SCALE_FLOOR`] and at most 1.
    ///
    /// - The floor is eq. 35's first condition. Its second ("f_sensor > f_reference ⇒ 0.1")
    ///   is read along the reference's direction: for a positive reference it is implied by
    ///   the first; for a negative reference the literal comparison would floor every
    ///   contact *weaker* than the reference, contradicting eq. 35, so we do not apply it
    ///   literally (the seed's code, `if (Frc−Fsc) > 0 … else 0.1`, does). Eq. 35 with signs
    ///   handles both directions.
    /// - At most 1: a sensed wrench opposite to the reference (eq. 35 > 1) does not speed the
    ///   tool up — the function only ever "scales down velocities upon encountering forces".
    /// - A zero reference gives the floor: the seed's third condition, "keep this force at
    ///   zero" (its text and its code agree). An axis the definition leaves out of
    ///   [`ForceAssist::axes`] is not force-assisted at all and keeps scale 1 — that is how a
    ///   cutting task holds one force while the planar assist's free directions stay free.
    /// - A non-finite sensed component gives the floor (unknown contact: slow down).
    pub fn axis_scale(reference: f64, sensed: f64) -> f64 {
        if reference == 0.0 || !sensed.is_finite() {
            return FORCE_SCALE_FLOOR;
        }
        let s = (reference - sensed) / reference;
        if s.is_nan() {
            // (±inf)/finite cannot be NaN, but keep the guarantee local.
            return FORCE_SCALE_FLOOR;
        }
        s.clamp(FORCE_SCALE_FLOOR, 1.0)
    }

    /// The six scales for a wrench sensed in the constraint frame: [`Self::axis_scale`] on
    /// the force-assisted axes, 1 on the others.
    pub fn scales(&self, sensed_in_constraint: &Wrench) -> [f64; 6] {
        std::array::from_fn(|i| {
            if self.axes & (1 << i) != 0 {
                Self::axis_scale(self.reference[i], sensed_in_constraint[i])
            } else {
                1.0
            }
        })
    }

    /// Eqs. 37–41: the world twist scaled per axis in `frame`; returns the twist and scales.
    pub fn apply(
        &self,
        frame: &ConstraintFrame,
        twist: Twist,
        sensed_in_constraint: &Wrench,
    ) -> (Twist, [f64; 6]) {
        let s = self.scales(sensed_in_constraint);
        (scale_twist(frame, twist, &s), s)
    }
}
