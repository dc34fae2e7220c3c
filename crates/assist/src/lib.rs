//! Computer assistance functions of the seed report (§2.4), as pure math without I/O.
//!
//! Units are SI (m, rad, m/s, rad/s, N, N·m); the seed's code works in inches. Twists are
//! world-frame `[vx vy vz wx wy wz]`, wrenches `[fx fy fz mx my mz]`.
//!
//! - [`ConstraintFrame`]: the frame a task is performed in (seed eq. 6, but see its docs
//!   for the row/column disagreement).
//! - [`PlanarAssist`] (§2.4.1.1–2.4.1.2), [`LinearAssist`] (§2.4.1.3): scale the motions
//!   that leave the plane / line.
//! - [`VelocityAssist`] (§2.4.2, eqs. 32–34): scale the speed by the distance to the goal.
//! - [`ForceAssist`] (§2.4.3, eqs. 35, 42–43): scale each constraint-frame axis by how
//!   close the sensed wrench is to the reference.
//! - [`AssistChain`]: force, then planar or linear, then velocity, from an
//!   [`AssistDefinition`] (plain, from `hmctr-domain`; the `hmctr/assist/config` sample
//!   converts to it on the IPC side, so this crate builds without iceoryx2).
//!
//! Nothing here allocates after construction; every output is finite for finite input.

mod chain;
mod error;
mod force;
mod frame;
mod linear;
mod planar;
mod velocity;

pub use chain::{
    Angle, AssistChain, AssistOutput, Phase, Progress, APPROACH_FAR_FACTOR, APPROACH_NEAR_FACTOR,
};
pub use error::AssistError;
pub use force::{
    force_moment_transform, wrench_sensor_to_constraint, ForceAssist, FORCE_SCALE_FLOOR,
};
pub use frame::ConstraintFrame;
pub use hmctr_domain::AssistDefinition;
pub use linear::LinearAssist;
pub use planar::PlanarAssist;
pub use velocity::{VelocityAssist, VELOCITY_SCALE_CAP};

/// A twist `[vx vy vz wx wy wz]` (m/s, rad/s).
pub type Twist = [f64; 6];
/// A wrench `[fx fy fz mx my mz]` (N, N·m).
pub type Wrench = [f64; 6];

/// Scales of the constrained axes: `linear` for the translations that leave the
/// plane/line, `angular` for the rotations that tilt the tool out of it (seed: 0.1 both).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales {
    pub linear: f64,
    pub angular: f64,
}

impl Scales {
    /// The seed's 0.1 / 0.1.
    pub const SEED: Scales = Scales {
        linear: 0.1,
        angular: 0.1,
    };

    pub(crate) fn validate(&self) -> Result<(), AssistError> {
        check_unit_interval(self.linear, "linear_scale")?;
        check_unit_interval(self.angular, "angular_scale")
    }
}

impl Default for Scales {
    fn default() -> Self {
        Self::SEED
    }
}

pub(crate) fn check_unit_interval(v: f64, field: &'static str) -> Result<(), AssistError> {
    if !v.is_finite() {
        return Err(AssistError::non_finite(field));
    }
    if !(0.0..=1.0).contains(&v) {
        return Err(AssistError::new(field, "must be within [0, 1]"));
    }
    Ok(())
}

pub(crate) fn check_point(p: &[f64; 3], field: &'static str) -> Result<(), AssistError> {
    if p.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(AssistError::non_finite(field))
    }
}

/// Largest magnitude handled without rescaling; above it, inputs are normalised first so
/// that no intermediate overflows (an overflowed intermediate times a zero matrix entry
/// would be NaN).
const RESCALE_ABOVE: f64 = 1e150;

/// Applies a linear, magnitude-bounded map `f` (|f(v)| ≤ k|v| for small k) to `v` without
/// intermediate overflow; results beyond the f64 range saturate at ±f64::MAX.
pub(crate) fn apply_bounded(v: [f64; 3], f: impl Fn([f64; 3]) -> [f64; 3]) -> [f64; 3] {
    let m = v.iter().fold(0.0_f64, |a, c| a.max(c.abs()));
    if m <= RESCALE_ABOVE {
        return f(v);
    }
    let n = [v[0] / m, v[1] / m, v[2] / m];
    let r = f(n);
    r.map(|c| (c * m).clamp(-f64::MAX, f64::MAX))
}

/// A power of two `s` with every |component| of `pts` / s ≤ 2 (1 when they are already
/// ≤ 1), so that differences, norms and cross products of the scaled points cannot overflow.
/// Exact: dividing by a power of two only shifts exponents (barring subnormal underflow of
/// components negligible next to the largest one).
pub(crate) fn pow2_scale(pts: &[[f64; 3]]) -> f64 {
    let m = pts
        .iter()
        .flat_map(|p| p.iter())
        .fold(0.0_f64, |a, c| a.max(c.abs()));
    if m <= 1.0 {
        1.0
    } else {
        // m ≤ f64::MAX < 2^1024 and 2^1024 overflows: cap at 2^1023 (then m/s < 2).
        2.0_f64.powi((m.log2().ceil() as i32).min(1023))
    }
}

/// `v · s` with every component saturated to the f64 range.
pub(crate) fn unscale(v: nalgebra::Vector3<f64>, s: f64) -> nalgebra::Vector3<f64> {
    v.map(|c| (c * s).clamp(-f64::MAX, f64::MAX))
}

/// Euclidean norm without overflow or underflow of the squares.
pub(crate) fn robust_norm(v: &nalgebra::Vector3<f64>) -> f64 {
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return m;
    }
    m * (v / m).norm()
}

/// `v / |v|`, or None for a zero or non-finite `v`.
pub(crate) fn robust_unit(v: &nalgebra::Vector3<f64>) -> Option<nalgebra::Vector3<f64>> {
    let m = v.amax();
    if m == 0.0 || !m.is_finite() {
        return None;
    }
    let w = v / m;
    Some(w / w.norm())
}
