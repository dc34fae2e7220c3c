//! Resolved-rate control for teleoperation with assist (runs in the 1 kHz loop).
//!
//! Damped least squares `q̇ = Jᵀ(JJᵀ + λ²I)⁻¹ ẋ`, computed through the SVD of J as
//! `Σ vᵢ σᵢ/(σᵢ² + λ²) uᵢᵀ ẋ`, with λ² growing smoothly from 0 as the smallest singular
//! value falls below a threshold (Nakamura & Hanafusa 1986, Maciejewski & Klein 1988):
//! λ² = (1 − (σ_min/ε)²) λ_max² for σ_min < ε.
//!
//! On top, a velocity scale in [0, 1] in the style of MoveIt Servo: 1 while σ_min is
//! above `sigma_slowdown`, falling linearly to 0 at `sigma_stop` — applied only when the
//! commanded twist moves towards the singularity, so the operator can always back out.
//!
//! Note on units: J mixes m/rad (position rows) and rad/rad (orientation rows), so σ_min
//! is in "mixed" units; the thresholds are tuned for this arm (lever arms ~1–2 m).

use nalgebra::{Matrix6, Vector6};

use crate::model::{Joints, Titan2};

/// Tuning of [`Titan2::resolved_rate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DlsParams {
    /// ε: damping starts when σ_min < ε.
    pub sigma_damping: f64,
    /// λ_max: damping factor reached at σ_min = 0.
    pub lambda_max: f64,
    /// The velocity scale starts falling below 1 when σ_min < this.
    pub sigma_slowdown: f64,
    /// The velocity scale is 0 at or below this σ_min (hard stop); < `sigma_slowdown`.
    pub sigma_stop: f64,
}

impl Default for DlsParams {
    fn default() -> Self {
        Self {
            sigma_damping: 0.05,
            lambda_max: 0.05,
            sigma_slowdown: 0.04,
            sigma_stop: 0.01,
        }
    }
}

impl DlsParams {
    fn is_valid(&self) -> bool {
        let finite = [
            self.sigma_damping,
            self.lambda_max,
            self.sigma_slowdown,
            self.sigma_stop,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0);
        finite && self.sigma_stop < self.sigma_slowdown
    }
}

/// Result of [`Titan2::resolved_rate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSolution {
    /// Joint velocities, rad/s, already multiplied by `scale`.
    pub qd: Joints,
    /// Singularity slow-down factor that was applied, in [0, 1].
    pub scale: f64,
    /// Smallest singular value of the Jacobian at `q`.
    pub sigma_min: f64,
}

impl RateSolution {
    fn stop() -> Self {
        Self {
            qd: Joints::zeros(),
            scale: 0.0,
            sigma_min: 0.0,
        }
    }
}

/// Step along the weakest joint direction used to tell "towards" from "away from"
/// the singularity, rad.
const PROBE_STEP: f64 = 1e-3;

/// Index and value of the smallest entry.
fn argmin(v: &Vector6<f64>) -> (usize, f64) {
    let mut best = (0, v[0]);
    for i in 1..6 {
        if v[i] < best.1 {
            best = (i, v[i]);
        }
    }
    best
}

fn sigma_min_of(j: Matrix6<f64>) -> Option<f64> {
    let svd = j.try_svd_unordered(false, false, 1e-14, 200)?;
    Some(argmin(&svd.singular_values).1)
}

impl Titan2 {
    /// Joint velocities for a tool twist `[v; ω]` (world frame, m/s and rad/s) at `q`.
    ///
    /// Never allocates and never panics; any non-finite input (or an SVD that does not
    /// converge) yields zero velocities with scale 0.
    pub fn resolved_rate(
        &self,
        q: &Joints,
        twist: &Vector6<f64>,
        params: &DlsParams,
    ) -> RateSolution {
        if !q.iter().chain(twist.iter()).all(|v| v.is_finite()) || !params.is_valid() {
            return RateSolution::stop();
        }
        let j = self.jacobian(q);
        let Some(svd) = j.try_svd_unordered(true, true, 1e-14, 200) else {
            return RateSolution::stop();
        };
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return RateSolution::stop();
        };
        let sigma = svd.singular_values;
        let (i_min, sigma_min) = argmin(&sigma);

        let lambda2 = if sigma_min < params.sigma_damping {
            let r = sigma_min / params.sigma_damping;
            (1.0 - r * r) * params.lambda_max * params.lambda_max
        } else {
            0.0
        };
        let mut qd = Joints::zeros();
        for i in 0..6 {
            let denom = sigma[i] * sigma[i] + lambda2;
            if denom > 0.0 {
                let k = sigma[i] / denom * u.column(i).dot(twist);
                qd += v_t.row(i).transpose() * k;
            }
        }

        let mut scale = 1.0;
        if sigma_min < params.sigma_slowdown {
            // Does a small joint step along +v_min (task-space direction +u_min) move
            // away from the singularity? Then "towards" is −u_min.
            let v_min = v_t.row(i_min).transpose();
            let u_min = u.column(i_min);
            let probe = sigma_min_of(self.jacobian(&(q + v_min * PROBE_STEP)));
            let towards_sign = match probe {
                Some(s) if s > sigma_min => -1.0,
                _ => 1.0,
            };
            if towards_sign * u_min.dot(twist) > 0.0 {
                scale = ((sigma_min - params.sigma_stop)
                    / (params.sigma_slowdown - params.sigma_stop))
                    .clamp(0.0, 1.0);
            }
        }
        qd *= scale;
        if !qd.iter().all(|v| v.is_finite()) {
            return RateSolution::stop();
        }
        RateSolution {
            qd,
            scale,
            sigma_min,
        }
    }
}
