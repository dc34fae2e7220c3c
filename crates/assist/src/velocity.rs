use nalgebra::Vector3;

use crate::{apply_bounded, check_point, robust_norm, AssistError, Twist};

/// Default upper bound of the velocity scale. Eq. 32 tends to 2 as the distance grows and
/// never reaches it; the cap only bites on rounding and on an infinite distance (finite
/// points whose difference overflows), and lets an integrator choose a gentler maximum.
pub const VELOCITY_SCALE_CAP: f64 = 2.0;

/// Velocity assist (seed §2.4.2): scales the commanded translation by the distance `d` from
/// the tool to the goal.
///
/// - `d ≥ safe`: `2 − safe/d` (eq. 32), 1 at the safe distance rising toward 2, capped at
///   `max_scale`;
/// - `d < safe`: `d/safe` (eq. 33), 1 at the safe distance falling to 0 at the goal; at
///   `d = 0` the scale is exactly 0 (no division by d is involved, so no NaN).
///
/// THE SEED'S CODE DISAGREES: `Velo::Scaling` and `LinearMove` use `1 − d/safe` inside the
/// safe distance, which is 0 at the safe distance (a step from 1 just outside) and 1 at the
/// goal — it speeds the tool up as it closes on the goal, the opposite of the text's intent.
/// We follow eq. 33.
///
/// Only the linear velocity is scaled (eq. 34 and the code scale V only); angular velocity
/// passes unchanged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityAssist {
    /// Goal point (task location), m.
    pub goal: [f64; 3],
    /// Safe distance, m (> 0).
    pub safe: f64,
    /// Upper bound of the scale, within [1, 2]; [`VELOCITY_SCALE_CAP`] by default.
    pub max_scale: f64,
}

impl VelocityAssist {
    /// Refuses a non-finite goal and a safe distance that is not finite and > 0.
    pub fn new(goal: [f64; 3], safe: f64) -> Result<Self, AssistError> {
        check_point(&goal, "goal")?;
        if !safe.is_finite() {
            return Err(AssistError::non_finite("safe_distance"));
        }
        if safe <= 0.0 {
            return Err(AssistError::new("safe_distance", "must be > 0"));
        }
        Ok(Self {
            goal,
            safe,
            max_scale: VELOCITY_SCALE_CAP,
        })
    }

    /// Eqs. 32–33 for a distance `d` ≥ 0 (m). A non-finite or negative `d` gives 0.
    pub fn scale_for_distance(&self, d: f64) -> f64 {
        let cap = self.max_scale.clamp(1.0, VELOCITY_SCALE_CAP);
        if d.is_nan() || d < 0.0 {
            0.0
        } else if d >= self.safe {
            // d = +inf gives 2 − 0 = 2.
            (2.0 - self.safe / d).min(cap)
        } else {
            d / self.safe
        }
    }

    /// The scale with the tool at `tool` (m). A non-finite tool position gives 0: with the
    /// tool's whereabouts unknown, translation stops.
    pub fn scale_at(&self, tool: [f64; 3]) -> f64 {
        if !tool.iter().all(|c| c.is_finite()) {
            return 0.0;
        }
        let d = robust_norm(&(Vector3::from(tool) - Vector3::from(self.goal)));
        self.scale_for_distance(d)
    }

    /// Eq. 34: the twist with its linear part scaled; returns the twist and the scale.
    pub fn apply(&self, twist: Twist, tool: [f64; 3]) -> (Twist, f64) {
        let s = self.scale_at(tool);
        let v = apply_bounded([twist[0], twist[1], twist[2]], |v| v.map(|c| c * s));
        ([v[0], v[1], v[2], twist[3], twist[4], twist[5]], s)
    }
}
