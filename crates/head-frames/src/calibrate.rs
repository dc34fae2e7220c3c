//! Calibration (seed 4.3): LRF pan/tilt offsets and the head's mount pose from LRF spots
//! placed on known points, by Levenberg–Marquardt (`hmctr-least-squares`); and the
//! calibration file.

use std::fmt;
use std::path::Path;

use hmctr_least_squares::{solve, Options, Problem, Stop};
use nalgebra::{DMatrix, DVector, Isometry3, Point3, SVector, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{mm, read, ConfigError, MountFile, Source};
use crate::geometry::HeadGeometry;

/// One sighting: the LRF spot was on `target` at these commanded angles and this range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Commanded pan (rad).
    pub pan: f64,
    /// Commanded tilt (rad).
    pub tilt: f64,
    /// Range the LRF read (m).
    pub range: f64,
    /// The known world point the spot was on (e.g. a [`crate::GridPanel`] corner).
    pub target: Point3<f64>,
}

/// What one pointing of the LRF tells about the head, for [`calibrate_sightings`].
///
/// The seed's sighting is a spot placed on a known point ([`Sighting::Point`]), which needs
/// someone (or something) that sees where the spot is. A range finder alone can tell two
/// weaker things: that its spot is somewhere on a known plane (the reading is the distance
/// to it), and that its beam crosses a known edge (the reading steps from one surface to the
/// one behind where the spot leaves a panel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sighting {
    /// The spot was on a known point: 3 equations.
    Point(Observation),
    /// The spot was on the plane through `point` with normal `normal`: 1 equation, the
    /// spot's distance from the plane.
    Plane {
        /// Commanded pan (rad).
        pan: f64,
        /// Commanded tilt (rad).
        tilt: f64,
        /// Range the LRF read (m).
        range: f64,
        /// A point of the plane (world).
        point: Point3<f64>,
        /// The plane's normal (world).
        normal: Unit<Vector3<f64>>,
    },
    /// The beam crossed the line through `line_point` along `line_direction`, which lies in
    /// the plane through `line_point` with normal `normal` (a panel's edge): 1 equation, how
    /// far from the line, across it in the plane, the beam meets the plane. No range: on an
    /// edge the reading mixes the two surfaces.
    Edge {
        /// Commanded pan (rad).
        pan: f64,
        /// Commanded tilt (rad).
        tilt: f64,
        /// A point of the edge (world).
        line_point: Point3<f64>,
        /// The edge's direction (world), in the plane.
        line_direction: Unit<Vector3<f64>>,
        /// Normal of the plane the edge lies in (world).
        normal: Unit<Vector3<f64>>,
    },
}

impl Sighting {
    /// Commanded (pan, tilt), rad.
    pub fn angles(&self) -> (f64, f64) {
        match *self {
            Sighting::Point(o) => (o.pan, o.tilt),
            Sighting::Plane { pan, tilt, .. } | Sighting::Edge { pan, tilt, .. } => (pan, tilt),
        }
    }

    /// How many equations (residuals) it contributes.
    pub fn equations(&self) -> usize {
        match self {
            Sighting::Point(_) => 3,
            Sighting::Plane { .. } | Sighting::Edge { .. } => 1,
        }
    }

    /// Its residuals under geometry `g`, appended to `out`: the spot's offset from the
    /// target (m), its distance from the plane, or the beam's miss across the edge.
    fn residuals(&self, g: &HeadGeometry, out: &mut Vec<f64>) {
        match *self {
            Sighting::Point(o) => {
                out.extend((g.spot(o.pan, o.tilt, o.range) - o.target).iter());
            }
            Sighting::Plane {
                pan,
                tilt,
                range,
                point,
                normal,
            } => out.push(normal.dot(&(g.spot(pan, tilt, range) - point))),
            Sighting::Edge {
                pan,
                tilt,
                line_point,
                line_direction,
                normal,
            } => {
                let beam = g.lrf_beam(pan, tilt);
                // Where the beam meets the plane (checked non-parallel before the fit).
                let s = normal.dot(&(line_point - beam.origin)) / normal.dot(&beam.direction);
                let across = normal.cross(&line_direction).normalize();
                out.push(across.dot(&(beam.at(s) - line_point)));
            }
        }
    }
}

/// Beams closer than this to parallel with an edge's plane (cosine of the incidence) are
/// refused: where they meet the plane is ill-defined.
const MIN_EDGE_INCIDENCE_COS: f64 = 0.1;

/// Fewest observations [`calibrate`] accepts (3 residuals each, 8 parameters; 4 leaves
/// 4 degrees of freedom for the residual estimate).
pub const MIN_OBSERVATIONS: usize = 4;

const N: usize = 8;
type Params = SVector<f64, N>;

/// Parameter names, in the order of the parameter vector.
const PARAM_NAMES: [&str; N] = [
    "LRF pan offset",
    "LRF tilt offset",
    "mount x",
    "mount y",
    "mount z",
    "mount rotation about world x",
    "mount rotation about world y",
    "mount rotation about world z",
];

/// Columns of the scaled Jacobian whose singular values fall below this fraction of
/// the largest are not determined by the observations.
const DEGENERATE_RATIO: f64 = 1e-6;
/// Bound on the SVD's sweeps in [`check_rank`]: nalgebra's default is unbounded, and never
/// ends on a NaN.
const SVD_MAX_ITERATIONS: usize = 1000;
/// Levenberg–Marquardt as this fit always ran it: 100 iterations, converged at a step below
/// 1e-12 (rad or m, every component) or a relative gain below 1e-14, λ up to 1e10, where
/// no step lowering the cost any more means the minimum to rounding.
const LM: Options = Options {
    max_iterations: 100,
    step_tolerance: 1e-12,
    cost_tolerance: 1e-14,
    lambda_max: 1e10,
    ..Options::DEFAULT
};
/// Central-difference step (rad or m); the residuals are smooth at this scale.
const JACOBIAN_STEP: f64 = 1e-6;

/// One-sigma uncertainties of the estimate, from the fit's residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamStd {
    /// rad.
    pub lrf_pan_offset: f64,
    /// rad.
    pub lrf_tilt_offset: f64,
    /// Mount position (m).
    pub mount_position: Vector3<f64>,
    /// Small mount rotations about the world x, y, z axes (rad).
    pub mount_rotation: Vector3<f64>,
}

/// How well the estimate fits its observations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitStats {
    /// Observations used.
    pub observations: usize,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// RMS distance between predicted spot and target (m).
    pub rms: f64,
    /// Largest such distance (m).
    pub max_residual: f64,
    /// Per-parameter standard deviations.
    pub std: ParamStd,
}

/// The estimated error sources: replaces the LRF offsets and mount of a [`HeadGeometry`].
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// LRF pan offset (rad).
    pub lrf_pan_offset: f64,
    /// LRF tilt offset (rad).
    pub lrf_tilt_offset: f64,
    /// world ← SH.
    pub mount: Isometry3<f64>,
    /// Fit statistics; `None` for a hand-written file.
    pub fit: Option<FitStats>,
}

/// Why [`calibrate`] gave no estimate.
#[derive(Debug, Clone, PartialEq)]
pub enum CalibrationError {
    /// Not enough observations.
    TooFewObservations {
        /// Given.
        got: usize,
        /// Needed ([`MIN_OBSERVATIONS`]).
        need: usize,
    },
    /// Not enough equations among the sightings of [`calibrate_sightings`] (a point gives
    /// 3, a plane or an edge 1).
    TooFewEquations {
        /// Given.
        got: usize,
        /// Needed ([`MIN_EQUATIONS`]).
        need: usize,
    },
    /// An observation is unusable.
    BadObservation {
        /// Its index in the input.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// All observations share one pan/tilt: their spots lie on one ray, which fixes
    /// neither the mount's rotation about it nor the offsets.
    OneRay,
    /// The observations do not determine some combination of the parameters.
    Degenerate {
        /// Parameters in the undetermined combination.
        parameters: Vec<&'static str>,
        /// Smallest over largest singular value of the scaled Jacobian.
        ratio: f64,
    },
    /// Levenberg–Marquardt did not settle.
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// RMS residual reached (m).
        rms: f64,
    },
    /// A residual or the Jacobian is not finite (a NaN in the head geometry, or an
    /// overflow): no fit is possible.
    NonFinite,
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooFewObservations { got, need } => {
                write!(
                    f,
                    "calibration needs at least {need} observations, got {got}"
                )
            }
            Self::TooFewEquations { got, need } => write!(
                f,
                "calibration needs at least {need} equations (point 3, plane or edge 1), got {got}"
            ),
            Self::BadObservation { index, reason } => write!(f, "observation {index}: {reason}"),
            Self::OneRay => write!(
                f,
                "all observations have the same pan and tilt (one ray): point the LRF at \
                 targets spread in pan and tilt"
            ),
            Self::Degenerate { parameters, ratio } => write!(
                f,
                "the observations do not determine {} (singular value ratio {ratio:.1e}): \
                 spread the targets in pan, tilt and range",
                parameters.join(" / ")
            ),
            Self::NotConverged { iterations, rms } => write!(
                f,
                "calibration did not converge in {iterations} iterations (rms {:.2} mm)",
                rms * 1e3
            ),
            Self::NonFinite => write!(
                f,
                "calibration met a non-finite residual or Jacobian: check the head geometry \
                 and the sightings for NaN or huge values"
            ),
        }
    }
}

impl std::error::Error for CalibrationError {}

/// The geometry `initial` with the eight parameters `p` applied: p = (LRF pan offset,
/// LRF tilt offset, mount translation change (3), mount rotation change as a rotation
/// vector in the world frame (3)). Rotating by `Exp(ω)·R₀` about the SH origin keeps the
/// parameters free of Euler-angle singularities.
fn apply(initial: &HeadGeometry, p: &Params) -> HeadGeometry {
    let mut g = initial.clone();
    g.errors.lrf_pan_offset = p[0];
    g.errors.lrf_tilt_offset = p[1];
    let t = initial.mount.translation.vector + Vector3::new(p[2], p[3], p[4]);
    let r =
        UnitQuaternion::from_scaled_axis(Vector3::new(p[5], p[6], p[7])) * initial.mount.rotation;
    g.mount = Isometry3::from_parts(t.into(), r);
    g
}

fn residuals(initial: &HeadGeometry, p: &Params, sightings: &[Sighting]) -> DVector<f64> {
    let g = apply(initial, p);
    let mut r = Vec::with_capacity(3 * sightings.len());
    for s in sightings {
        s.residuals(&g, &mut r);
    }
    DVector::from_vec(r)
}

fn jacobian(initial: &HeadGeometry, p: &Params, sightings: &[Sighting]) -> DMatrix<f64> {
    let rows = sightings.iter().map(Sighting::equations).sum();
    let mut j = DMatrix::zeros(rows, N);
    for k in 0..N {
        let mut hi = *p;
        let mut lo = *p;
        hi[k] += JACOBIAN_STEP;
        lo[k] -= JACOBIAN_STEP;
        let col = (residuals(initial, &hi, sightings) - residuals(initial, &lo, sightings))
            / (2.0 * JACOBIAN_STEP);
        j.set_column(k, &col);
    }
    j
}

/// Refuses a Jacobian whose scaled columns are (nearly) linearly dependent, naming the
/// parameters that make up the undetermined direction; and a non-finite one, on which the
/// SVD would not end.
fn check_rank(j: &DMatrix<f64>) -> Result<(), CalibrationError> {
    if !j.iter().all(|v| v.is_finite()) {
        return Err(CalibrationError::NonFinite);
    }
    let mut scaled = j.clone();
    for (k, mut col) in scaled.column_iter_mut().enumerate() {
        let n = col.norm();
        if n < 1e-12 {
            return Err(CalibrationError::Degenerate {
                parameters: vec![PARAM_NAMES[k]],
                ratio: 0.0,
            });
        }
        col /= n;
    }
    // nalgebra's default tolerance, with a bound on the sweeps.
    let svd = scaled
        .try_svd(false, true, 5.0 * f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or(CalibrationError::Degenerate {
            parameters: PARAM_NAMES.to_vec(),
            ratio: 0.0,
        })?;
    let s = &svd.singular_values;
    let (imin, smin) = s.argmin();
    let smax = s.max();
    let ratio = smin / smax;
    if ratio < DEGENERATE_RATIO {
        let v_t = svd.v_t.as_ref().expect("requested V^T");
        let v = v_t.row(imin);
        let parameters = (0..N)
            .filter(|&k| v[k].abs() > 0.2)
            .map(|k| PARAM_NAMES[k])
            .collect();
        return Err(CalibrationError::Degenerate { parameters, ratio });
    }
    Ok(())
}

fn check_observations(obs: &[Observation]) -> Result<(), CalibrationError> {
    if obs.len() < MIN_OBSERVATIONS {
        return Err(CalibrationError::TooFewObservations {
            got: obs.len(),
            need: MIN_OBSERVATIONS,
        });
    }
    for (index, o) in obs.iter().enumerate() {
        let bad = |reason: String| CalibrationError::BadObservation { index, reason };
        if !(o.pan.is_finite() && o.tilt.is_finite()) {
            return Err(bad(format!(
                "pan {} / tilt {} must be finite",
                o.pan, o.tilt
            )));
        }
        if !(o.range.is_finite() && o.range > 0.0) {
            return Err(bad(format!("range must be > 0 m, got {}", o.range)));
        }
        if !o.target.iter().all(|v| v.is_finite()) {
            return Err(bad(format!("target {} must be finite", o.target)));
        }
    }
    let first = &obs[0];
    if obs
        .iter()
        .all(|o| (o.pan - first.pan).abs() < 1e-9 && (o.tilt - first.tilt).abs() < 1e-9)
    {
        return Err(CalibrationError::OneRay);
    }
    Ok(())
}

/// Estimates the LRF pan and tilt offsets and the mount pose (6) by nonlinear least
/// squares on the spot positions: minimises Σ |spot(pan, tilt, range) − target|².
///
/// `initial` supplies the fixed parts of the chain (Table 4.2 offsets, the LRF position,
/// encoder zeros) and the starting values. Refuses fewer than [`MIN_OBSERVATIONS`]
/// observations, one ray, and any set that leaves a parameter combination undetermined.
pub fn calibrate(
    observations: &[Observation],
    initial: &HeadGeometry,
) -> Result<Calibration, CalibrationError> {
    check_observations(observations)?;
    let sightings: Vec<Sighting> = observations.iter().copied().map(Sighting::Point).collect();
    fit(&sightings, initial)
}

/// Like [`calibrate`], from any mix of [`Sighting`]s: points, planes and edges. What a
/// range finder can find out by itself (spots on known planes, beams across known edges)
/// determines the same eight parameters if the planes face enough ways and the edges pin
/// the rest (a set of planes alone leaves translations along them free: refused as
/// [`CalibrationError::Degenerate`]).
///
/// [`FitStats::rms`] and [`FitStats::max_residual`] are then over the sightings' residuals:
/// distances to points, planes and edges.
pub fn calibrate_sightings(
    sightings: &[Sighting],
    initial: &HeadGeometry,
) -> Result<Calibration, CalibrationError> {
    check_sightings(sightings, initial)?;
    fit(sightings, initial)
}

/// Fewest equations [`calibrate_sightings`] accepts: the parameters plus four, as
/// [`MIN_OBSERVATIONS`] point sightings leave.
pub const MIN_EQUATIONS: usize = N + 4;

fn check_sightings(sightings: &[Sighting], initial: &HeadGeometry) -> Result<(), CalibrationError> {
    let equations: usize = sightings.iter().map(Sighting::equations).sum();
    if equations < MIN_EQUATIONS {
        return Err(CalibrationError::TooFewEquations {
            got: equations,
            need: MIN_EQUATIONS,
        });
    }
    let finite = |p: &Point3<f64>| p.iter().all(|v| v.is_finite());
    for (index, s) in sightings.iter().enumerate() {
        let bad = |reason: String| CalibrationError::BadObservation { index, reason };
        let (pan, tilt) = s.angles();
        if !(pan.is_finite() && tilt.is_finite()) {
            return Err(bad(format!("pan {pan} / tilt {tilt} must be finite")));
        }
        match s {
            Sighting::Point(o) => {
                if !(o.range.is_finite() && o.range > 0.0) {
                    return Err(bad(format!("range must be > 0 m, got {}", o.range)));
                }
                if !finite(&o.target) {
                    return Err(bad(format!("target {} must be finite", o.target)));
                }
            }
            Sighting::Plane {
                range,
                point,
                normal,
                ..
            } => {
                if !(range.is_finite() && *range > 0.0) {
                    return Err(bad(format!("range must be > 0 m, got {range}")));
                }
                if !(finite(point) && normal.iter().all(|v| v.is_finite())) {
                    return Err(bad("plane point and normal must be finite".into()));
                }
            }
            Sighting::Edge {
                line_point,
                line_direction,
                normal,
                ..
            } => {
                if !(finite(line_point)
                    && line_direction.iter().all(|v| v.is_finite())
                    && normal.iter().all(|v| v.is_finite()))
                {
                    return Err(bad("edge point, direction and normal must be finite".into()));
                }
                if normal.dot(line_direction).abs() > 1e-6 {
                    return Err(bad("the edge does not lie in its plane".into()));
                }
                let beam = initial.lrf_beam(pan, tilt);
                if normal.dot(&beam.direction).abs() < MIN_EDGE_INCIDENCE_COS {
                    return Err(bad(format!(
                        "the beam at pan {:.2} deg, tilt {:.2} deg nearly parallels the edge's plane",
                        pan.to_degrees(),
                        tilt.to_degrees()
                    )));
                }
            }
        }
    }
    let first = sightings[0].angles();
    if sightings.iter().all(|s| {
        let (pan, tilt) = s.angles();
        (pan - first.0).abs() < 1e-9 && (tilt - first.1).abs() < 1e-9
    }) {
        return Err(CalibrationError::OneRay);
    }
    Ok(())
}

/// The fit as a least-squares problem over the eight parameters of [`apply`].
struct HeadProblem<'a> {
    initial: &'a HeadGeometry,
    sightings: &'a [Sighting],
}

impl Problem for HeadProblem<'_> {
    type Params = Params;

    fn residuals(&mut self, p: &Params) -> Option<DVector<f64>> {
        Some(residuals(self.initial, p, self.sightings))
    }

    fn jacobian(&mut self, p: &Params) -> Option<DMatrix<f64>> {
        Some(jacobian(self.initial, p, self.sightings))
    }

    fn step(&mut self, p: &Params, delta: &DVector<f64>) -> Option<Params> {
        (delta.len() == N).then(|| p + Params::from_column_slice(delta.as_slice()))
    }
}

/// Levenberg–Marquardt on checked sightings.
fn fit(obs: &[Sighting], initial: &HeadGeometry) -> Result<Calibration, CalibrationError> {
    let mut p = Params::zeros();
    p[0] = initial.errors.lrf_pan_offset;
    p[1] = initial.errors.lrf_tilt_offset;
    check_rank(&jacobian(initial, &p, obs))?;

    let mut problem = HeadProblem {
        initial,
        sightings: obs,
    };
    let solution = solve(&mut problem, p, &LM);
    let (p, r, cost, iterations) = (
        solution.params,
        solution.residuals,
        solution.cost,
        solution.iterations,
    );
    let rms = (cost / obs.len() as f64).sqrt();
    match solution.stop {
        // Damping exhausted: no step lowers the cost any more, the minimum to rounding.
        Stop::Converged | Stop::DampingExhausted => {}
        Stop::NonFiniteResidual | Stop::NonFiniteJacobian => {
            return Err(CalibrationError::NonFinite)
        }
        Stop::MaxIterations | Stop::Singular | Stop::ShapeMismatch => {
            return Err(CalibrationError::NotConverged { iterations, rms })
        }
    }
    // Each sighting's miss: the norm of its residuals.
    let mut per_sighting = Vec::with_capacity(obs.len());
    let mut row = 0;
    for s in obs {
        let n = s.equations();
        per_sighting.push(r.rows(row, n).norm());
        row += n;
    }
    let j = jacobian(initial, &p, obs);
    check_rank(&j)?;
    let dof = (row - N) as f64;
    let cov = j
        .tr_mul(&j)
        .try_inverse()
        .ok_or(CalibrationError::Degenerate {
            parameters: PARAM_NAMES.to_vec(),
            ratio: 0.0,
        })?
        * (cost / dof);
    let sd = |k: usize| cov[(k, k)].max(0.0).sqrt();
    let g = apply(initial, &p);
    Ok(Calibration {
        lrf_pan_offset: g.errors.lrf_pan_offset,
        lrf_tilt_offset: g.errors.lrf_tilt_offset,
        mount: g.mount,
        fit: Some(FitStats {
            observations: obs.len(),
            iterations,
            rms,
            max_residual: per_sighting.iter().copied().fold(0.0, f64::max),
            std: ParamStd {
                lrf_pan_offset: sd(0),
                lrf_tilt_offset: sd(1),
                mount_position: Vector3::new(sd(2), sd(3), sd(4)),
                mount_rotation: Vector3::new(sd(5), sd(6), sd(7)),
            },
        }),
    })
}

impl HeadGeometry {
    /// This geometry with the calibrated LRF offsets and mount.
    pub fn calibrated(&self, c: &Calibration) -> HeadGeometry {
        let mut g = self.clone();
        g.errors.lrf_pan_offset = c.lrf_pan_offset;
        g.errors.lrf_tilt_offset = c.lrf_tilt_offset;
        g.mount = c.mount;
        g
    }
}

// ---- the calibration file -------------------------------------------------------

/// The file format version this code reads and writes.
const VERSION: i64 = 1;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CalibrationFile {
    version: i64,
    lrf: LrfFile,
    mount: MountFile,
    #[serde(skip_serializing_if = "Option::is_none")]
    fit: Option<FitFile>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LrfFile {
    pan_offset_deg: f64,
    tilt_offset_deg: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FitFile {
    observations: usize,
    iterations: usize,
    rms_mm: f64,
    max_residual_mm: f64,
    std_lrf_pan_offset_deg: f64,
    std_lrf_tilt_offset_deg: f64,
    std_mount_xyz_mm: [f64; 3],
    /// Small rotations about world x, y, z.
    std_mount_rotation_deg: [f64; 3],
}

const HEADER: &str = "\
# Sensor head calibration (hmctr_head_frames::calibrate, seed 4.3): the estimated LRF
# pan/tilt offsets and the mount (world <- SH; rpy_deg = [roll, pitch, yaw],
# R = Rz(roll) * Ry(pitch) * Rx(yaw)). Replaces those values of config/sensor-head.toml.
# [fit]: residuals and one-sigma uncertainties (std_mount_rotation_deg: small rotations
# about world x, y, z).
";

fn deg3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x.to_degrees(), v.y.to_degrees(), v.z.to_degrees()]
}

impl Calibration {
    /// The file text: version 1, degrees and mm.
    pub fn to_toml(&self) -> String {
        let file = CalibrationFile {
            version: VERSION,
            lrf: LrfFile {
                pan_offset_deg: self.lrf_pan_offset.to_degrees(),
                tilt_offset_deg: self.lrf_tilt_offset.to_degrees(),
            },
            mount: MountFile::from_isometry(&self.mount),
            fit: self.fit.map(|f| FitFile {
                observations: f.observations,
                iterations: f.iterations,
                rms_mm: f.rms * 1e3,
                max_residual_mm: f.max_residual * 1e3,
                std_lrf_pan_offset_deg: f.std.lrf_pan_offset.to_degrees(),
                std_lrf_tilt_offset_deg: f.std.lrf_tilt_offset.to_degrees(),
                std_mount_xyz_mm: (f.std.mount_position * 1e3).into(),
                std_mount_rotation_deg: deg3(&f.std.mount_rotation),
            }),
        };
        let body = toml::to_string(&file).expect("a calibration always serialises");
        format!("{HEADER}{body}")
    }

    /// Parses a calibration file's text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Self, ConfigError> {
        let src = Source(source);
        // The version first, so a newer file is refused as such, not as unknown keys.
        let table: toml::Table = toml::from_str(text).map_err(|e| src.parse(e))?;
        match table.get("version") {
            None => return Err(src.invalid("version", format!("missing (expected {VERSION})"))),
            Some(toml::Value::Integer(VERSION)) => {}
            Some(v) => {
                return Err(src.invalid(
                    "version",
                    format!("unsupported version {v}, this build reads version {VERSION}"),
                ))
            }
        }
        let f: CalibrationFile = toml::from_str(text).map_err(|e| src.parse(e))?;
        src.check("lrf.pan_offset_deg", f.lrf.pan_offset_deg, 45.0)?;
        src.check("lrf.tilt_offset_deg", f.lrf.tilt_offset_deg, 45.0)?;
        f.mount.check(&src, "mount")?;
        let fit = match f.fit {
            None => None,
            Some(x) => {
                for (key, v) in [
                    ("fit.rms_mm", x.rms_mm),
                    ("fit.max_residual_mm", x.max_residual_mm),
                    ("fit.std_lrf_pan_offset_deg", x.std_lrf_pan_offset_deg),
                    ("fit.std_lrf_tilt_offset_deg", x.std_lrf_tilt_offset_deg),
                ] {
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(src.invalid(key, format!("must be finite and >= 0, got {v}")));
                    }
                }
                src.check3("fit.std_mount_xyz_mm", &x.std_mount_xyz_mm, f64::MAX)?;
                src.check3(
                    "fit.std_mount_rotation_deg",
                    &x.std_mount_rotation_deg,
                    f64::MAX,
                )?;
                let r = x.std_mount_rotation_deg;
                Some(FitStats {
                    observations: x.observations,
                    iterations: x.iterations,
                    rms: x.rms_mm * 1e-3,
                    max_residual: x.max_residual_mm * 1e-3,
                    std: ParamStd {
                        lrf_pan_offset: x.std_lrf_pan_offset_deg.to_radians(),
                        lrf_tilt_offset: x.std_lrf_tilt_offset_deg.to_radians(),
                        mount_position: mm(x.std_mount_xyz_mm),
                        mount_rotation: Vector3::new(
                            r[0].to_radians(),
                            r[1].to_radians(),
                            r[2].to_radians(),
                        ),
                    },
                })
            }
        };
        Ok(Calibration {
            lrf_pan_offset: f.lrf.pan_offset_deg.to_radians(),
            lrf_tilt_offset: f.lrf.tilt_offset_deg.to_radians(),
            mount: f.mount.to_isometry(),
            fit,
        })
    }

    /// Reads a calibration file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        Self::from_toml_str(&read(path)?, &path.display().to_string())
    }

    /// Writes the file atomically (temporary file, fsync, rename): a crash leaves the
    /// old calibration or the new one, never half of either.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), ConfigError> {
        let path = path.as_ref();
        // Durable as well as whole: fsync of the file and of its directory.
        hmctr_runtime::write_atomic(path, self.to_toml().as_bytes())
            .map_err(|e| Source(&path.display().to_string()).io(e))
    }
}
