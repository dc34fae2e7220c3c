use nalgebra::Vector3;

use crate::planar::{in_plane_unit, scale_twist, COINCIDENT};
use crate::{
    check_point, pow2_scale, robust_norm, robust_unit, unscale, AssistError, ConstraintFrame,
    Scales, Twist,
};

/// Linear constraint (seed §2.4.1.3): the tool may move along, and spin about, the line
/// through LP1 and LP2; motion off it is scaled down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearAssist {
    frame: ConstraintFrame,
    lp1: Vector3<f64>,
    scales: Scales,
}

impl LinearAssist {
    /// Builds the line (eq. 18), the projection P₀ of `mip` onto it (eqs. 19–20) and the frame:
    /// origin P₀, Z along the line from LP2 toward LP1 (the seed's code, `a3 = lp1 − lp2`;
    /// LP1 is "the goal point for linear movement"), X from P₀ toward MIP, Y = Z × X.
    ///
    /// If MIP lies on the line, X is the world axis least aligned with the line, made
    /// perpendicular to it. (The seed's fallback `(1, 1, −(a3 + c3)/c3)` is not perpendicular
    /// to the line — it should read `−(a3 + b3)/c3` — and divides by zero when the line is
    /// horizontal.)
    ///
    /// Refuses non-finite input and LP1 = LP2.
    pub fn new(
        lp1: [f64; 3],
        lp2: [f64; 3],
        mip: [f64; 3],
        scales: Scales,
    ) -> Result<Self, AssistError> {
        check_point(&lp1, "lp1")?;
        check_point(&lp2, "lp2")?;
        check_point(&mip, "mip")?;
        scales.validate()?;
        let k = pow2_scale(&[lp1, lp2, mip]);
        let sc = |p: [f64; 3]| Vector3::from(p) / k;
        let (p1, p2, m) = (sc(lp1), sc(lp2), sc(mip));
        let dir = p1 - p2;
        let len = robust_norm(&dir);
        if len * k <= COINCIDENT {
            return Err(AssistError::new(
                "lp1/lp2",
                "are the same point: they do not define a line",
            ));
        }
        let z = robust_unit(&dir).unwrap();
        // Eq. 20 solved for K, with a unit direction.
        let projection = p1 + z * z.dot(&(m - p1));
        let x = in_plane_unit(&z, &(m - projection))
            .filter(|_| robust_norm(&(m - projection)) * k > COINCIDENT)
            .unwrap_or_else(|| {
                let a = z.abs();
                let e = if a.x <= a.y && a.x <= a.z {
                    Vector3::x()
                } else if a.y <= a.z {
                    Vector3::y()
                } else {
                    Vector3::z()
                };
                in_plane_unit(&z, &e).expect("least-aligned axis is not along the line")
            });
        let y = z.cross(&x);
        let projection = unscale(projection, k);
        let p1 = Vector3::from(lp1);
        Ok(Self {
            frame: ConstraintFrame::from_axes(x, y, z, projection),
            lp1: p1,
            scales,
        })
    }

    /// The constraint frame (origin = projection of MIP).
    pub fn frame(&self) -> &ConstraintFrame {
        &self.frame
    }

    /// The projection P₀ of MIP onto the line.
    pub fn projection(&self) -> [f64; 3] {
        self.frame.origin.into()
    }

    /// Unit line direction (the frame's Z, from LP2 toward LP1).
    pub fn direction(&self) -> [f64; 3] {
        self.frame.axis(2).into()
    }

    /// Distance of `p` from the line, m. (The seed's `IsCPOnLine` rotates CP without first
    /// subtracting the origin, sums into an uninitialised array, and `main` loops
    /// `while (IsCPOnLine())`, i.e. while the tool is already on the line.)
    pub fn distance(&self, p: [f64; 3]) -> f64 {
        let l: [f64; 3] = self.lp1.into();
        let k = pow2_scale(&[p, l]);
        let d = Vector3::from(p) / k - self.lp1 / k;
        let z = self.frame.axis(2);
        (robust_norm(&(d - z * z.dot(&d))) * k).min(f64::MAX)
    }

    /// Task phase (eqs. 24–31): in the constraint frame, linear diag(s_lin, s_lin, 1);
    /// angular diag(s_ang, s_ang, 1): tilts off the line (about X and Y) scaled, spin about
    /// the line (Z, the drill axis) free.
    ///
    /// THE SEED DISAGREES: eq. 29 is diag(sX, sPitch, sYaw) and the code calls
    /// `DesignscaleRPY(1, 0.1, 0.1)`, freeing the frame's **X** axis (perpendicular to the
    /// line) and scaling the spin about the line, although the text says "the Roll axis must
    /// be kept on the constraint line" with pitch and yaw scaled, i.e. roll = spin about the
    /// line (frame Z) free — the same (roll, pitch, yaw) vs (X, Y, Z) indexing slip as in
    /// planar. See the test
    /// `seed_linear_angular_frees_x_not_the_line`.
    pub fn task_twist(&self, twist: Twist) -> (Twist, [f64; 6]) {
        let s = self.task_scales();
        (scale_twist(&self.frame, twist, &s), s)
    }

    /// The task-phase scales in the constraint frame `[x y z rx ry rz]`.
    pub fn task_scales(&self) -> [f64; 6] {
        let (l, a) = (self.scales.linear, self.scales.angular);
        [l, l, 1.0, a, a, 1.0]
    }
}
