use nalgebra::Vector3;

use crate::{
    check_point, pow2_scale, robust_norm, robust_unit, unscale, AssistError, ConstraintFrame,
    Scales, Twist,
};

/// Points closer than this are the same point, m.
pub(crate) const COINCIDENT: f64 = 1e-9;
/// Three points whose spanning vectors make an angle with |sin| below this are collinear.
pub(crate) const COLLINEAR_SIN: f64 = 1e-9;

/// Planar constraint (seed §2.4.1.1–2.4.1.2): the tool may move and turn within the plane
/// through GP, PP1, PP2; motion out of it is scaled down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarAssist {
    frame: ConstraintFrame,
    goal: Vector3<f64>,
    scales: Scales,
}

impl PlanarAssist {
    /// Builds the plane through `gp`, `pp1`, `pp2` (eqs. 1–2), the projection of `mip` onto it
    /// (eqs. 3–5) and the constraint frame: origin = projection, X toward GP, Z = plane normal
    /// `(PP1 − GP) × (PP2 − GP)` (the seed's `Computetoolplane`), Y = Z × X.
    ///
    /// If the projection coincides with GP (the seed would divide by zero), X points toward
    /// PP1's in-plane direction from GP instead.
    ///
    /// Refuses non-finite input, coincident points and collinear points.
    pub fn new(
        gp: [f64; 3],
        pp1: [f64; 3],
        pp2: [f64; 3],
        mip: [f64; 3],
        scales: Scales,
    ) -> Result<Self, AssistError> {
        check_point(&gp, "gp")?;
        check_point(&pp1, "pp1")?;
        check_point(&pp2, "pp2")?;
        check_point(&mip, "mip")?;
        scales.validate()?;
        // Work on the points divided by a power of two so that nothing overflows for any
        // finite input; directions do not depend on it, lengths are multiplied back.
        let k = pow2_scale(&[gp, pp1, pp2, mip]);
        let sc = |p: [f64; 3]| Vector3::from(p) / k;
        let (g, p1, p2, m) = (sc(gp), sc(pp1), sc(pp2), sc(mip));
        let u = p1 - g;
        let w = p2 - g;
        if robust_norm(&u) * k <= COINCIDENT {
            return Err(AssistError::new("gp/pp1", "are the same point"));
        }
        if robust_norm(&w) * k <= COINCIDENT {
            return Err(AssistError::new("gp/pp2", "are the same point"));
        }
        if robust_norm(&(p2 - p1)) * k <= COINCIDENT {
            return Err(AssistError::new("pp1/pp2", "are the same point"));
        }
        // Collinearity on unit vectors: relative, and free of underflow for tiny spans.
        let (uu, wu) = (robust_unit(&u).unwrap(), robust_unit(&w).unwrap());
        let n = uu.cross(&wu);
        let nn = n.norm();
        if nn <= COLLINEAR_SIN {
            return Err(AssistError::new(
                "gp/pp1/pp2",
                "are collinear: they do not define a plane",
            ));
        }
        let z = robust_unit(&n).unwrap();
        // Eqs. 3–5 with a unit normal: K = −(n·MIP + d), projection = MIP + K·n, d = −n·GP.
        let kk = -z.dot(&(m - g));
        let projection = m + z * kk;
        let x = in_plane_unit(&z, &(g - projection)).unwrap_or_else(|| {
            // uu is not parallel to z (the points are not collinear), so this succeeds.
            in_plane_unit(&z, &uu).expect("pp1 - gp has an in-plane component")
        });
        let y = z.cross(&x);
        let projection = unscale(projection, k);
        let g = Vector3::from(gp);
        Ok(Self {
            frame: ConstraintFrame::from_axes(x, y, z, projection),
            goal: g,
            scales,
        })
    }

    /// The constraint frame (origin = projection of MIP).
    pub fn frame(&self) -> &ConstraintFrame {
        &self.frame
    }

    /// The projection of MIP onto the plane (eqs. 3–5).
    pub fn projection(&self) -> [f64; 3] {
        self.frame.origin.into()
    }

    /// The goal point GP.
    pub fn goal(&self) -> [f64; 3] {
        self.goal.into()
    }

    /// Unit plane normal (the frame's Z).
    pub fn normal(&self) -> [f64; 3] {
        self.frame.axis(2).into()
    }

    /// Signed distance of `p` from the plane along the normal, m (the seed's `IsCPOnplane`
    /// uses its absolute value).
    pub fn signed_distance(&self, p: [f64; 3]) -> f64 {
        let g: [f64; 3] = self.goal.into();
        let k = pow2_scale(&[p, g]);
        let d = (Vector3::from(p) / k - self.goal / k).dot(&self.frame.axis(2));
        (d * k).clamp(-f64::MAX, f64::MAX)
    }

    /// Task phase (eqs. 10–17): in the constraint frame, linear diag(1, 1, s_lin); angular
    /// diag(s_ang, s_ang, 1).
    ///
    /// Angular: the rotations about the frame's X and Y axes tilt the tool (blade) out of the
    /// plane and are scaled; the rotation about the plane normal Z keeps it in the plane and is
    /// free. This follows the text's intent (the blade may turn within the cutting plane, never
    /// out of it). THE SEED DISAGREES: eq. 15 is diag(sRoll, 1, sYaw) and the code calls
    /// `DesignscaleRPY(0.1, 1, 0.1)`, freeing the frame's **Y** axis (its comment: "Pitch can
    /// be free") and scaling the rotation about the normal — i.e. it lets the blade tilt out
    /// of the plane about Y and resists turning within it. The likely cause: the code's
    /// `Initialization()` comment puts the tool's Roll axis along the frame's X, **Pitch along
    /// Z** and Yaw along Y, so "Pitch is free" means "free about the normal" — but the scale
    /// matrix is indexed in (roll, pitch, yaw) order instead of frame-axis (X, Y, Z) order.
    /// See the test `seed_planar_angular_frees_y_not_the_normal`.
    ///
    /// Returns the modified world twist and the per-axis scales in the constraint frame
    /// `[x y z rx ry rz]`.
    pub fn task_twist(&self, twist: Twist) -> (Twist, [f64; 6]) {
        let s = self.task_scales();
        (scale_twist(&self.frame, twist, &s), s)
    }

    /// The task-phase scales in the constraint frame `[x y z rx ry rz]`.
    pub fn task_scales(&self) -> [f64; 6] {
        let (l, a) = (self.scales.linear, self.scales.angular);
        [1.0, 1.0, l, a, a, 1.0]
    }
}

/// The unit component of `v` orthogonal to unit `z`, or None if `v` is (nearly) along `z`.
pub(crate) fn in_plane_unit(z: &Vector3<f64>, v: &Vector3<f64>) -> Option<Vector3<f64>> {
    let v = robust_unit(v)?;
    let p = v - z * z.dot(&v);
    if p.norm() > COLLINEAR_SIN {
        robust_unit(&p)
    } else {
        None
    }
}

/// Applies per-axis constraint-frame scales `s` to a world twist.
pub(crate) fn scale_twist(frame: &ConstraintFrame, t: Twist, s: &[f64; 6]) -> Twist {
    let v = frame.scale_along_axes([t[0], t[1], t[2]], [s[0], s[1], s[2]]);
    let w = frame.scale_along_axes([t[3], t[4], t[5]], [s[3], s[4], s[5]]);
    [v[0], v[1], v[2], w[0], w[1], w[2]]
}
