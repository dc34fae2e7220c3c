//! Iterative closest points, point-to-plane (Chen & Medioni 1992): each model point pairs
//! with its nearest scene point and the pose moves to minimise the distances to the scene's
//! tangent planes. Against point-to-point it converges in a few iterations on smooth
//! surfaces and lets a point slide along the surface instead of being pulled to the
//! neighbouring sample, which is the error at a mesh resolution of several millimetres.
//!
//! Pairs are trimmed: farther than a gate, or with normals more than an angle apart (the far
//! side of a pipe, a floor under it), they are not the same surface; of the rest only the
//! closest fraction counts, so clutter and the unseen part of a model do not pull the pose.

use nalgebra::{
    Isometry3, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::surface::Surface;

/// How ICP refines a pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpConfig {
    /// Iterations at most; it stops earlier when a step moves less than a micrometre.
    pub max_iterations: usize,
    /// Pairs farther apart are not the same surface, m.
    pub max_distance_m: f32,
    /// Largest angle between paired normals, rad.
    pub max_normal_angle_rad: f32,
    /// Fraction of the gated pairs kept, the closest, in (0, 1].
    pub trim_fraction: f32,
    /// Model points used (a seeded random subset when the model has more).
    pub points: usize,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            max_distance_m: 0.02,
            max_normal_angle_rad: 45f32.to_radians(),
            trim_fraction: 0.9,
            points: 2000,
        }
    }
}

/// A refined pose and its RMS point-to-plane distance over the final pairs.
pub(crate) struct Refined {
    pub pose: Isometry3<f64>,
    pub rms_m: f64,
}

struct Pair {
    model: Point3<f64>,
    scene: Point3<f64>,
    normal: Vector3<f64>,
    distance: f32,
}

/// Fewer pairs leave the six pose parameters poorly determined.
const MIN_PAIRS: usize = 12;

/// ICP of the model points `sample` (indices into `model`) onto `scene` from `initial`;
/// `None` when too few pairs are found or the pose leaves finite numbers.
pub(crate) fn refine(
    model: &Surface,
    sample: &[u32],
    scene: &Surface,
    initial: Isometry3<f64>,
    config: &IcpConfig,
) -> Option<Refined> {
    let mut pose = initial;
    for _ in 0..config.max_iterations {
        let step = solve(&pairs(model, sample, scene, &pose, config))?;
        pose = step * pose;
        if step.rotation.angle() < 1e-6 && step.translation.vector.norm() < 1e-6 {
            break;
        }
    }
    let pairs = pairs(model, sample, scene, &pose, config);
    if pairs.len() < MIN_PAIRS {
        return None;
    }
    let squares: f64 = pairs
        .iter()
        .map(|p| (p.model - p.scene).dot(&p.normal).powi(2))
        .sum();
    Some(Refined {
        pose,
        rms_m: (squares / pairs.len() as f64).sqrt(),
    })
}

fn pairs(
    model: &Surface,
    sample: &[u32],
    scene: &Surface,
    pose: &Isometry3<f64>,
    config: &IcpConfig,
) -> Vec<Pair> {
    let cos_normal = (config.max_normal_angle_rad as f64).cos();
    let mut pairs: Vec<Pair> = sample
        .iter()
        .filter_map(|&i| {
            let i = i as usize;
            let p = pose * model.points[i].cast::<f64>();
            let (j, distance) = scene.nearest(&p.cast::<f32>(), config.max_distance_m)?;
            let j = j as usize;
            let normal = scene.normals[j].cast::<f64>();
            let turned = pose.rotation * model.normals[i].cast::<f64>();
            (turned.dot(&normal) >= cos_normal).then(|| Pair {
                model: p,
                scene: scene.points[j].cast(),
                normal,
                distance,
            })
        })
        .collect();
    let keep = ((pairs.len() as f32 * config.trim_fraction).ceil() as usize).min(pairs.len());
    if keep < pairs.len() {
        pairs.select_nth_unstable_by(keep, |a, b| a.distance.total_cmp(&b.distance));
        pairs.truncate(keep);
    }
    pairs
}

/// The small motion (rotation about the pairs' centroid, then translation) that minimises
/// Σ ((p − q)·n)², linearised; `None` for too few pairs or a singular system.
fn solve(pairs: &[Pair]) -> Option<Isometry3<f64>> {
    if pairs.len() < MIN_PAIRS {
        return None;
    }
    // About the centroid, so rotation and translation are about equally well conditioned.
    let c = pairs
        .iter()
        .fold(Vector3::zeros(), |s, p| s + p.model.coords)
        / pairs.len() as f64;
    let (mut a, mut b) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
    for p in pairs {
        let arm = (p.model.coords - c).cross(&p.normal);
        let j = Vector6::new(arm.x, arm.y, arm.z, p.normal.x, p.normal.y, p.normal.z);
        let r = (p.model - p.scene).dot(&p.normal);
        a += j * j.transpose();
        b += j * r;
    }
    // A little damping keeps directions the surface does not fix (along and about a pipe's
    // axis, across a plane) where they are instead of letting them run on rounding noise.
    let damping = 1e-9 * a.trace().max(f64::MIN_POSITIVE);
    let x = (a + Matrix6::identity() * damping).cholesky()?.solve(&(-b));
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let rotation =
        UnitQuaternion::from_rotation_matrix(&Rotation3::new(Vector3::new(x[0], x[1], x[2])));
    let t = c + Vector3::new(x[3], x[4], x[5]) - rotation * c;
    Some(Isometry3::from_parts(Translation3::from(t), rotation))
}
