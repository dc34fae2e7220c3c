use hmctr_kinematics::Rpy;
use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::apply_bounded;

/// The constraint frame of a task: its axes X, Y, Z expressed in the world (base) frame are
/// the **columns** of `rotation`, i.e. `rotation` is ᴮ_C R. A base-frame vector maps into the
/// constraint frame with Rᵀ, a constraint-frame vector back to the base with R.
///
/// The seed disagrees (eq. 6 and `Gettransform()` in appendix C): it stores the axes as the
/// **rows** of `Rc`, calls that ᴮ_C R, and then maps a base velocity into the constraint frame
/// with `tranRc = Rcᵀ` (eq. 10: `vcut = tranRc·vmaster`). With rows = axes, Rcᵀ·v is not the
/// components of v along the axes (that is Rc·v); it is v's components used as weights of the
/// axes. The scale is then applied to the wrong direction, and the result is only right when
/// every constraint axis is ± a base axis (as in the seed's own example, plane z = 0). We
/// apply the eqs. 10–13 recipe (`R·S·Rᵀ`) with R's columns being the axes, which is what the
/// text means ("the Z-axis of the constraint frame is scaled").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintFrame {
    /// ᴮ_C R: columns are the frame's X, Y, Z axes in the base frame.
    pub rotation: Rotation3<f64>,
    /// The frame origin in the base frame, m.
    pub origin: Vector3<f64>,
}

impl ConstraintFrame {
    /// The world frame itself (used by force assist alone).
    pub fn world() -> Self {
        Self {
            rotation: Rotation3::identity(),
            origin: Vector3::zeros(),
        }
    }

    /// From three orthonormal, right-handed axes (`z = x × y`), not checked beyond a debug
    /// assertion; callers in this crate build them with cross products.
    pub(crate) fn from_axes(
        x: Vector3<f64>,
        y: Vector3<f64>,
        z: Vector3<f64>,
        origin: Vector3<f64>,
    ) -> Self {
        let m = Matrix3::from_columns(&[x, y, z]);
        debug_assert!((m.determinant() - 1.0).abs() < 1e-6, "{m}");
        Self {
            rotation: Rotation3::from_matrix_unchecked(m),
            origin,
        }
    }

    /// Axis `i` (0 = X, 1 = Y, 2 = Z) in the base frame.
    pub fn axis(&self, i: usize) -> Vector3<f64> {
        self.rotation.matrix().column(i).into_owned()
    }

    /// Base → constraint: Rᵀ·v.
    pub fn to_constraint(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.matrix().transpose() * v
    }

    /// Constraint → base: R·v.
    pub fn to_base(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.matrix() * v
    }

    /// `R · diag(s) · Rᵀ · v`: scales the components of a base-frame vector along the frame
    /// axes (seed eqs. 10–13 / 14–17 with the column convention). Finite for finite input.
    pub fn scale_along_axes(&self, v: [f64; 3], s: [f64; 3]) -> [f64; 3] {
        apply_bounded(v, |v| {
            let c = self.to_constraint(&Vector3::from(v));
            let c = Vector3::new(c.x * s[0], c.y * s[1], c.z * s[2]);
            self.to_base(&c).into()
        })
    }

    /// The tool orientation the seed's initialisation aims at (eqs. 7–9 / 21–23), applied to
    /// this frame's rotation with the project's single RPY convention.
    pub fn rpy(&self) -> Rpy {
        Rpy::from_rotation(&self.rotation)
    }
}
