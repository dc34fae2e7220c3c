//! Inverse kinematics: closed form (up to 8 solutions) with a damped-least-squares
//! fallback near singularities.
//!
//! Closed form, using the structure (d2..d5 = 0, a5 = a6 = 0, α2 = α3 = α6 = 0):
//! 1. Flange pose in DH frame 0: `mount⁻¹ · target · tool⁻¹`. The wrist centre `w`
//!    (where the yaw and roll axes meet, DH origin 4 = 5) is the flange origin minus
//!    d6 along the roll axis `a` (flange z = tool approach).
//! 2. All joint origins and the yaw axis lie in the vertical arm plane through the
//!    azimuth axis, so the azimuth points at `w`: θ1 = atan2(wy, wx) or that + π.
//! 3. The yaw axis z4 is ⟂ to the pitch axes (normal n of the arm plane) and ⟂ to the
//!    roll axis: z4 = ±(n × a)/|n × a|. Then x4 = s4·(n × z4) (s4 = sign α4) and the
//!    wrist-pitch point is o3 = w − a4·x4.
//! 4. Shoulder/elbow: planar two-link problem from o1 to o3, elbow ±.
//! 5. Wrist pitch, yaw and roll: angles of the known x4, x5, x6 in frames 3, 4, 5.

use std::f64::consts::{PI, TAU};
use std::fmt;

use nalgebra::{Isometry3, Matrix6, Vector3};

use crate::model::{pose_error, Joints, Titan2};

/// Tolerance of the final check `fk(q) == target`: metres for position, radians
/// for orientation.
pub const IK_TOLERANCE: f64 = 1e-6;

/// Below this |n × a| (sine of the angle between roll axis and pitch axes) or this
/// horizontal wrist-centre distance (m) the closed form is not used.
const SINGULAR_EPS: f64 = 1e-9;

/// Iteration cap of the damped-least-squares fallback.
const DLS_MAX_ITERS: usize = 100;

/// Which of the (up to) 8 closed-form solutions a joint vector is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Branch {
    /// Wrist centre in front of or behind the azimuth axis (relative to the azimuth
    /// direction x1).
    pub shoulder: Shoulder,
    /// Elbow above or below the shoulder–wrist-pitch line (world vertical sense).
    pub elbow: Elbow,
    /// Approach pointing along (NoFlip, |yaw| < 90°) or against (Flip) the wrist link.
    pub wrist: Wrist,
}

/// Shoulder branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Shoulder {
    /// Wrist centre on the +x1 side of the azimuth axis.
    Front,
    /// Arm reaching over the top, wrist centre on the −x1 side.
    Back,
}

/// Elbow branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Elbow {
    /// Elbow above the shoulder–wrist-pitch line.
    Up,
    /// Elbow below it.
    Down,
}

/// Wrist branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Wrist {
    /// Roll axis has a negative component along the wrist link (|yaw| > 90°).
    Flip,
    /// Roll axis has a non-negative component along the wrist link.
    NoFlip,
}

/// One closed-form solution. `q` has every angle wrapped to (−π, π]; it is not
/// checked against the joint limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint angles, rad.
    pub q: Joints,
    /// Which branch it is.
    pub branch: Branch,
}

/// Fixed-capacity (8) list of closed-form solutions; no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolutions {
    len: usize,
    items: [IkSolution; 8],
}

impl IkSolutions {
    fn new() -> Self {
        let empty = IkSolution {
            q: Joints::zeros(),
            branch: Branch {
                shoulder: Shoulder::Front,
                elbow: Elbow::Up,
                wrist: Wrist::NoFlip,
            },
        };
        Self {
            len: 0,
            items: [empty; 8],
        }
    }

    fn push(&mut self, s: IkSolution) {
        if self.len < self.items.len() {
            self.items[self.len] = s;
            self.len += 1;
        }
    }

    /// Number of solutions (0..=8).
    pub fn len(&self) -> usize {
        self.len
    }

    /// No solution.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The solutions as a slice.
    pub fn as_slice(&self) -> &[IkSolution] {
        &self.items[..self.len]
    }

    /// Iterates over the solutions.
    pub fn iter(&self) -> std::slice::Iter<'_, IkSolution> {
        self.as_slice().iter()
    }
}

/// Why inverse kinematics failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkError {
    /// Target pose or current joints contain NaN or infinity.
    NonFinite,
    /// For the requested orientation, the wrist-pitch point is `distance` (m) from the
    /// shoulder pivot but upper arm + forearm only span [|a2 − a3|, a2 + a3]; `reach`
    /// is the violated bound.
    OutOfReach {
        /// Shoulder pivot to wrist-pitch point, m.
        distance: f64,
        /// The violated bound, m.
        reach: f64,
    },
    /// Every solution violates a joint limit; this is the smallest violation found.
    JointLimit {
        /// Joint index, 0-based.
        joint: usize,
        /// Joint name (see [`crate::JOINT_NAMES`]).
        name: &'static str,
        /// Required angle, rad (wrapped to (−π, π]).
        value: f64,
        /// Lower limit, rad.
        min: f64,
        /// Upper limit, rad.
        max: f64,
    },
    /// The target is at (or numerically too close to) a singularity and the iterative
    /// fallback did not converge.
    Singular,
    /// The iterative fallback ended with this residual (m, rad).
    NotConverged {
        /// Residual position error, m.
        position_error: f64,
        /// Residual orientation error, rad.
        orientation_error: f64,
    },
}

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::NonFinite => write!(f, "IK: non-finite target or current joints"),
            Self::OutOfReach { distance, reach } => write!(
                f,
                "IK: out of reach: wrist-pitch point {distance:.4} m from shoulder, bound {reach:.4} m"
            ),
            Self::JointLimit {
                joint,
                name,
                value,
                min,
                max,
            } => write!(
                f,
                "IK: joint {} ({name}) would be {:.2} deg, range [{:.2}, {:.2}] deg",
                joint + 1,
                value.to_degrees(),
                min.to_degrees(),
                max.to_degrees()
            ),
            Self::Singular => write!(f, "IK: target is at a singularity"),
            Self::NotConverged {
                position_error,
                orientation_error,
            } => write!(
                f,
                "IK: did not converge (residual {position_error:.3e} m, {orientation_error:.3e} rad)"
            ),
        }
    }
}

impl std::error::Error for IkError {}

/// What the closed form ran into, for error reporting.
#[derive(Debug, Default)]
struct Diagnostics {
    singular: bool,
    /// Smallest reach violation seen: (distance, violated bound).
    reach: Option<(f64, f64)>,
}

impl Diagnostics {
    fn note_reach(&mut self, distance: f64, bound: f64) {
        let worse = |(d, b): (f64, f64)| (d - b).abs();
        if self
            .reach
            .is_none_or(|old| worse((distance, bound)) < worse(old))
        {
            self.reach = Some((distance, bound));
        }
    }
}

/// Angle wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w > PI {
        w - TAU
    } else {
        w
    }
}

fn isometry_is_finite(t: &Isometry3<f64>) -> bool {
    t.translation.vector.iter().all(|v| v.is_finite())
        && t.rotation.coords.iter().all(|v| v.is_finite())
}

fn pose_matches(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    let e = pose_error(a, b);
    e.fixed_rows::<3>(0).norm() <= IK_TOLERANCE && e.fixed_rows::<3>(3).norm() <= IK_TOLERANCE
}

impl Titan2 {
    /// All closed-form solutions for a tool pose in the world frame (up to 8), each
    /// verified with `fk`. Joint limits are not applied. Empty at singularities
    /// (wrist centre on the azimuth axis, roll axis parallel to the pitch axes) and
    /// out of reach. Does not allocate.
    pub fn ik_all(&self, target: &Isometry3<f64>) -> IkSolutions {
        self.ik_closed_form(target).0
    }

    fn ik_closed_form(&self, target: &Isometry3<f64>) -> (IkSolutions, Diagnostics) {
        let mut sols = IkSolutions::new();
        let mut diag = Diagnostics::default();
        if !isometry_is_finite(target) {
            return (sols, diag);
        }
        let l = &self.links;
        let flange = self.mount.inverse() * target * self.tool.inverse();
        let approach = flange.rotation * Vector3::z();
        let flange_x = flange.rotation * Vector3::x();
        let w = flange.translation.vector - l[5].d * approach;

        let rho = w.x.hypot(w.y);
        if rho < SINGULAR_EPS {
            diag.singular = true;
            return (sols, diag);
        }
        let phi = w.y.atan2(w.x);
        let s4 = l[3].alpha.sin().signum();
        let s5 = l[4].alpha.sin().signum();
        let (a2, a3, a4) = (l[1].a, l[2].a, l[3].a);

        for theta1 in [phi, phi + PI] {
            let q1 = theta1 - l[0].theta_offset;
            let t01 = l[0].transform(q1);
            let n = t01.rotation * Vector3::z();
            let n_x_a = n.cross(&approach);
            let sin_na = n_x_a.norm();
            if sin_na < SINGULAR_EPS {
                diag.singular = true;
                continue;
            }
            for wrist_sign in [1.0, -1.0] {
                let z4 = n_x_a * (wrist_sign / sin_na);
                let x4 = n.cross(&z4) * s4;
                let o3 = w - x4 * a4;
                // Wrist-pitch point in frame 1; its z (out of the arm plane) is ~0.
                let p = t01.inverse_transform_point(&o3.into());
                let dist2 = p.x * p.x + p.y * p.y;
                let c3 = (dist2 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + 1e-12 {
                    let bound = if c3 > 0.0 { a2 + a3 } else { (a2 - a3).abs() };
                    diag.note_reach(dist2.sqrt(), bound);
                    continue;
                }
                let c3 = c3.clamp(-1.0, 1.0);
                for elbow_sign in [1.0, -1.0] {
                    let theta3 = elbow_sign * c3.acos();
                    let (s3, c3) = theta3.sin_cos();
                    let theta2 = p.y.atan2(p.x) - (a3 * s3).atan2(a2 + a3 * c3);
                    let q2 = theta2 - l[1].theta_offset;
                    let q3 = theta3 - l[2].theta_offset;
                    let t03 = t01 * l[1].transform(q2) * l[2].transform(q3);
                    let (x3, y3) = (t03.rotation * Vector3::x(), t03.rotation * Vector3::y());
                    let theta4 = x4.dot(&y3).atan2(x4.dot(&x3));
                    let q4 = theta4 - l[3].theta_offset;
                    let t04 = t03 * l[3].transform(q4);
                    let x5 = z4.cross(&approach) * s5;
                    let (x4f, y4f) = (t04.rotation * Vector3::x(), t04.rotation * Vector3::y());
                    let theta5 = x5.dot(&y4f).atan2(x5.dot(&x4f));
                    let q5 = theta5 - l[4].theta_offset;
                    let t05 = t04 * l[4].transform(q5);
                    let (x5f, y5f) = (t05.rotation * Vector3::x(), t05.rotation * Vector3::y());
                    let theta6 = flange_x.dot(&y5f).atan2(flange_x.dot(&x5f));
                    let q6 = theta6 - l[5].theta_offset;
                    let q = Joints::new(wrap(q1), wrap(q2), wrap(q3), wrap(q4), wrap(q5), wrap(q6));
                    if pose_matches(&self.fk(&q), target) {
                        sols.push(IkSolution {
                            q,
                            branch: self.branch_of(&q),
                        });
                    } else {
                        // Lost accuracy: close to a singularity.
                        diag.singular = true;
                    }
                }
            }
        }
        (sols, diag)
    }

    /// The closed-form branch a joint vector belongs to (see [`Branch`]).
    pub fn branch_of(&self, q: &Joints) -> Branch {
        // Work in DH frame 0 so the mount does not matter.
        let mut f = [Isometry3::identity(); 6];
        for i in 0..5 {
            f[i + 1] = f[i] * self.links[i].transform(q[i]);
        }
        let z0 = Vector3::z();
        let x1 = f[1].rotation * Vector3::x();
        let o = |i: usize| f[i].translation.vector;
        let w = o(5);
        let front = w.dot(&x1) >= 0.0;
        // Outward horizontal direction of the arm, then the plane normal it implies.
        let outward = if front { x1 } else { -x1 };
        let view_normal = outward.cross(&z0);
        let turn = (o(2) - o(1)).cross(&(o(3) - o(2)));
        let elbow = if turn.dot(&view_normal) < 0.0 {
            Elbow::Up
        } else {
            Elbow::Down
        };
        let approach = (f[5] * self.links[5].transform(q[5])).rotation * Vector3::z();
        let x4 = f[4].rotation * Vector3::x();
        let wrist = if approach.dot(&x4) >= 0.0 {
            Wrist::NoFlip
        } else {
            Wrist::Flip
        };
        Branch {
            shoulder: if front {
                Shoulder::Front
            } else {
                Shoulder::Back
            },
            elbow,
            wrist,
        }
    }

    /// The equivalent of `q` (per joint, ± multiples of 2π) that is within limits and
    /// nearest to `q_current`; `Err` names the first joint with no such equivalent.
    pub fn nearest_within_limits(&self, q: &Joints, q_current: &Joints) -> Result<Joints, IkError> {
        let mut out = *q;
        for i in 0..6 {
            let lim = &self.limits[i];
            let v = q[i];
            let k_min = ((lim.min - v) / TAU).ceil();
            let k_max = ((lim.max - v) / TAU).floor();
            if !v.is_finite() || k_min > k_max {
                return Err(IkError::JointLimit {
                    joint: i,
                    name: crate::config::JOINT_NAMES[i],
                    value: wrap(v),
                    min: lim.min,
                    max: lim.max,
                });
            }
            // Distance to q_current is convex in k, so clamping the unconstrained
            // optimum is optimal.
            let k = ((q_current[i] - v) / TAU).round().clamp(k_min, k_max);
            out[i] = v + k * TAU;
        }
        Ok(out)
    }

    /// Weighted joint distance used to pick among solutions: Σ (Δq_i / max_vel_i)², i.e.
    /// roughly "time to get there" squared.
    pub fn joint_distance(&self, a: &Joints, b: &Joints) -> f64 {
        (0..6)
            .map(|i| ((a[i] - b[i]) / self.limits[i].max_vel).powi(2))
            .sum()
    }

    /// Inverse kinematics: the within-limits solution closest to `q_current`
    /// (see [`Titan2::joint_distance`]), checked with `fk` to [`IK_TOLERANCE`].
    /// Falls back to damped least squares from `q_current` when the closed form fails
    /// numerically. Does not allocate.
    pub fn ik(&self, target: &Isometry3<f64>, q_current: &Joints) -> Result<Joints, IkError> {
        if !isometry_is_finite(target) || !q_current.iter().all(|v| v.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let (sols, diag) = self.ik_closed_form(target);
        let mut best: Option<(f64, Joints)> = None;
        let mut limit_error: Option<(f64, IkError)> = None;
        for s in sols.iter() {
            match self.nearest_within_limits(&s.q, q_current) {
                Ok(q) => {
                    let cost = self.joint_distance(&q, q_current);
                    if best.is_none_or(|(c, _)| cost < c) {
                        best = Some((cost, q));
                    }
                }
                Err(e) => {
                    let excess = self.limit_excess(&s.q);
                    if limit_error.is_none_or(|(x, _)| excess < x) {
                        limit_error = Some((excess, e));
                    }
                }
            }
        }
        if let Some((_, q)) = best {
            return Ok(q);
        }
        // Out of reach / out of limits with a clean closed form: nothing to iterate for.
        if !diag.singular {
            if let Some((_, e)) = limit_error {
                return Err(e);
            }
            if let Some((distance, reach)) = diag.reach {
                return Err(IkError::OutOfReach { distance, reach });
            }
        }
        // The closed form lost (some) solutions to a singularity: iterate from q_current.
        let dls = self
            .ik_dls(target, q_current)
            .and_then(|q| self.nearest_within_limits(&q, q_current));
        match dls {
            Ok(q) => Ok(q),
            Err(e) => Err(match (limit_error, diag.reach) {
                (Some((_, limit)), _) => limit,
                (None, _) if diag.singular => IkError::Singular,
                (None, Some((distance, reach))) => IkError::OutOfReach { distance, reach },
                (None, None) => e,
            }),
        }
    }

    /// Total amount (rad) by which the nearest 2π-equivalents of `q` violate the limits.
    fn limit_excess(&self, q: &Joints) -> f64 {
        (0..6)
            .map(|i| {
                let lim = &self.limits[i];
                let v = wrap(q[i]);
                [v - TAU, v, v + TAU]
                    .iter()
                    .map(|&x| (lim.min - x).max(x - lim.max).max(0.0))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum()
    }

    /// Damped-least-squares IK from `q_start` (fixed iteration cap); succeeds when the
    /// residual is within [`IK_TOLERANCE`]. Joint limits are not applied.
    pub fn ik_dls(&self, target: &Isometry3<f64>, q_start: &Joints) -> Result<Joints, IkError> {
        const LAMBDA2: f64 = 1e-6;
        const MAX_STEP: f64 = 0.3; // rad, per joint and iteration
        let mut q = *q_start;
        let mut e = pose_error(&self.fk(&q), target);
        for _ in 0..DLS_MAX_ITERS {
            if e.fixed_rows::<3>(0).norm() < 1e-12 && e.fixed_rows::<3>(3).norm() < 1e-12 {
                break;
            }
            let j = self.jacobian(&q);
            let jjt = j * j.transpose() + Matrix6::identity() * LAMBDA2;
            let Some(chol) = jjt.cholesky() else { break };
            let mut dq = j.transpose() * chol.solve(&e);
            let biggest = dq.amax();
            if biggest > MAX_STEP {
                dq *= MAX_STEP / biggest;
            }
            q += dq;
            e = pose_error(&self.fk(&q), target);
        }
        let (pe, oe) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if pe <= IK_TOLERANCE && oe <= IK_TOLERANCE && q.iter().all(|v| v.is_finite()) {
            Ok(q.map(wrap))
        } else {
            Err(IkError::NotConverged {
                position_error: pe,
                orientation_error: oe,
            })
        }
    }
}
