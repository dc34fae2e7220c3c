use hmctr_domain::{assist_fn, AssistDefinition, AssistPhase, PhaseAxis};
use hmctr_kinematics::Rpy;
use nalgebra::{UnitQuaternion, Vector3};

use crate::{
    AssistError, ConstraintFrame, ForceAssist, LinearAssist, PlanarAssist, Scales, Twist,
    VelocityAssist, Wrench,
};

/// Where the assist is in its procedure (seed §2.4.1.1 and `Assistance.cpp`'s `main`): move
/// the tool onto the plane/line ([`Phase::Approach`], the seed's `LinearMove()` loop), turn it
/// to the task orientation one angle at a time ([`Phase::Align`], `RotationAdjust(k)`), then
/// the task ([`Phase::Task`], `Scaling()`). Phases only move forward; a new definition starts
/// again from the approach. Without a plane or line there is nothing to approach: the chain
/// is in the task phase from the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Approach,
    Align(Angle),
    Task,
}

/// The angle being aligned, in the seed's order (roll, then pitch, then yaw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Angle {
    Roll = 0,
    Pitch = 1,
    Yaw = 2,
}

impl Angle {
    /// The wire value for `AssistedTwist::phase_axis`.
    pub fn axis(self) -> PhaseAxis {
        match self {
            Angle::Roll => PhaseAxis::Roll,
            Angle::Pitch => PhaseAxis::Pitch,
            Angle::Yaw => PhaseAxis::Yaw,
        }
    }
}

/// How far the phase is from its goal, so the operator can be told what is still out of
/// tolerance and by how much (the seed's loops wait silently: an operator sweeping in the
/// alignment phase cannot see which angle holds it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub axis: PhaseAxis,
    /// The distance to the plane or line (m) or the angle's error (rad), a magnitude.
    pub error: f64,
    /// The accuracy that ends the phase, same unit.
    pub tolerance: f64,
}

impl Progress {
    /// Waiting for nothing: the task phase, or no plane or line.
    pub const NONE: Progress = Progress {
        axis: PhaseAxis::None,
        error: 0.0,
        tolerance: 0.0,
    };
}

impl Phase {
    /// The wire value for `AssistedTwist::phase`.
    pub fn wire(self) -> AssistPhase {
        match self {
            Phase::Approach => AssistPhase::Approach,
            Phase::Align(_) => AssistPhase::Align,
            Phase::Task => AssistPhase::Task,
        }
    }
}

/// The seed's `LinearMove()` speed factor along the approach line: 2 while farther than the
/// safe distance from the projection, 0.5 within it (a step; §2.4.1.1 says only "scaled
/// depending on the distance").
pub const APPROACH_FAR_FACTOR: f64 = 2.0;
pub const APPROACH_NEAR_FACTOR: f64 = 0.5;

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssistOutput {
    /// The modified world twist `[vx vy vz wx wy wz]`.
    pub twist: Twist,
    /// Product of all active functions' scales, per axis of the constraint frame
    /// `[x y z rx ry rz]` (the world frame when neither planar nor linear is active). All
    /// functions' scales are diagonal in that frame (velocity assist is isotropic), so the
    /// product is exact.
    pub scales: [f64; 6],
    pub phase: Phase,
    pub progress: Progress,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Constraint {
    None,
    Planar(PlanarAssist),
    Linear(LinearAssist),
}

/// The assist functions an [`AssistDefinition`] selects, applied in the seed's order: force first
/// ("the FAF should be calculated before the other assist functions", §2.4.3), then planar or
/// linear, then velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssistChain {
    force: Option<ForceAssist>,
    constraint: Constraint,
    velocity: Option<VelocityAssist>,
    frame: ConstraintFrame,
    phase: Phase,
    scales: Scales,
    position_accuracy: f64,
    rotation_accuracy: f64,
    safe_distance: f64,
    /// The tool orientation the task wants (the constraint frame's, eqs. 7–9).
    right_rotation: Rpy,
}

const KNOWN: u8 = assist_fn::FORCE | assist_fn::PLANAR | assist_fn::LINEAR | assist_fn::VELOCITY;

impl AssistChain {
    /// Builds the chain for the definition `def` with the tool initially at `mip` (m): an
    /// [`AssistDefinition`], or what converts to one — a `&shared_types::AssistConfig` (the
    /// `hmctr/assist/config` sample; the conversion lives on the IPC side, in `shared_types`).
    ///
    /// Field use: planar — GP = `goal`, PP1 = `p1`, PP2 = `p2`; linear — LP1 = `p1`,
    /// LP2 = `p2`; velocity — goal = `goal`, `safe_distance`; force — `reference_wrench` in
    /// the planar/linear constraint frame, or the world frame when neither is active.
    ///
    /// Refuses (naming the field): any non-finite field or MIP, unknown function bits, planar
    /// together with linear, degenerate plane/line points, scales outside [0, 1], a safe
    /// distance ≤ 0 when velocity assist is on, negative accuracies.
    pub fn from_config(
        def: impl Into<AssistDefinition>,
        mip: [f64; 3],
    ) -> Result<Self, AssistError> {
        let cfg: &AssistDefinition = &def.into();
        check_all_finite(cfg, &mip)?;
        if cfg.functions & !KNOWN != 0 {
            return Err(AssistError::new("functions", "has unknown bits"));
        }
        let f = cfg.functions;
        if f & assist_fn::PLANAR != 0 && f & assist_fn::LINEAR != 0 {
            return Err(AssistError::new(
                "functions",
                "selects both planar and linear constraints",
            ));
        }
        if cfg.position_accuracy < 0.0 {
            return Err(AssistError::new("position_accuracy", "must be >= 0"));
        }
        if cfg.rotation_accuracy < 0.0 {
            return Err(AssistError::new("rotation_accuracy", "must be >= 0"));
        }
        let scales = Scales {
            linear: cfg.linear_scale,
            angular: cfg.angular_scale,
        };
        let constraint = if f & assist_fn::PLANAR != 0 {
            Constraint::Planar(
                PlanarAssist::new(cfg.goal, cfg.p1, cfg.p2, mip, scales).map_err(rename_planar)?,
            )
        } else if f & assist_fn::LINEAR != 0 {
            Constraint::Linear(
                LinearAssist::new(cfg.p1, cfg.p2, mip, scales).map_err(rename_linear)?,
            )
        } else {
            Constraint::None
        };
        let force = if f & assist_fn::FORCE != 0 {
            Some(ForceAssist::new(cfg.reference_wrench, cfg.force_axes)?)
        } else {
            None
        };
        let velocity = if f & assist_fn::VELOCITY != 0 {
            Some(VelocityAssist::new(cfg.goal, cfg.safe_distance)?)
        } else {
            None
        };
        let frame = match &constraint {
            Constraint::None => ConstraintFrame::world(),
            Constraint::Planar(p) => *p.frame(),
            Constraint::Linear(l) => *l.frame(),
        };
        let constrained = !matches!(constraint, Constraint::None);
        if constrained && cfg.position_accuracy <= 0.0 {
            return Err(AssistError::new(
                "position_accuracy",
                "must be > 0 with a plane or line: the approach would never end",
            ));
        }
        if constrained && cfg.rotation_accuracy <= 0.0 {
            return Err(AssistError::new(
                "rotation_accuracy",
                "must be > 0 with a plane or line: the alignment would never end",
            ));
        }
        Ok(Self {
            force,
            constraint,
            velocity,
            frame,
            phase: if constrained {
                Phase::Approach
            } else {
                Phase::Task
            },
            scales,
            position_accuracy: cfg.position_accuracy,
            rotation_accuracy: cfg.rotation_accuracy,
            safe_distance: cfg.safe_distance,
            right_rotation: frame.rpy(),
        })
    }

    /// The phase the next [`AssistChain::apply`] starts in.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The tool orientation the alignment aims at (the constraint frame's roll, pitch, yaw).
    pub fn right_rotation(&self) -> Rpy {
        self.right_rotation
    }

    /// One operator cycle of the whole procedure: force assist always, then the phase's own
    /// scaling — approach (onto the plane/line), align (one angle at a time), or the task
    /// ([`AssistChain::scaling`]). `orientation` is the tool's (world frame).
    ///
    /// Approach (the seed's `LinearMove()`), in the constraint frame: the motion toward the
    /// plane (along its normal; toward the line for linear) × 2 beyond the safe distance from
    /// the projection and × 0.5 within it, every other translation × `linear_scale`, rotation
    /// free. Done when the tool is within `position_accuracy` of the plane/line
    /// (`IsCPOnplane`).
    ///
    /// THE SEED'S CODE scales the whole normal component by its factor, motion away from the
    /// plane too: an operator not yet heading for the plane would have that motion doubled.
    /// The text says `linemove()` "helps the teleoperator to move the manipulator along a line
    /// from CP to projection"; only motion toward the plane is helped here, motion away is
    /// damped like the rest (test `approach_helps_toward_the_plane_only`).
    ///
    /// Align (`RotationAdjust(k)`), for roll, pitch, yaw in turn until each is within
    /// `rotation_accuracy` of the constraint frame's: translation held (the seed's
    /// `RotationAdjust` leaves `vmodified` zero, so the tool stays on the plane), and only the
    /// rotation that changes that one angle passes; the rest × `angular_scale`.
    ///
    /// THE SEED DISAGREES in three ways, recorded in tests
    /// (`align_frees_the_axis_that_changes_the_angle`, `align_compares_wrapped_angles_with_fabs`):
    /// - `RotationAdjust(k)` frees the constraint frame's axis k, but the loop compares the
    ///   k-th *Euler angle* (roll about world Z, pitch about the once-turned Y, yaw about the
    ///   tool's X). The two agree only when the constraint frame is the world frame; otherwise
    ///   the freed rotation does not move the angle being adjusted (or moves the others). We
    ///   free the Euler-rate axis of angle k, the only rotation that changes it alone.
    /// - The loop uses `abs()` with only `<math.h>` included (VC++ 6): that is `int abs(int)`,
    ///   so any error under 1 rad truncates to 0 and passes the 0.06 rad test. We use |·| on
    ///   reals, as the text means ("until each is within the rotation accuracy").
    /// - The angles are compared without wrapping: roll 179° against −179° is a 358° error.
    ///   We compare the wrapped difference.
    ///
    /// Non-finite input never reaches the output: a bad twist is replaced by zero, a bad
    /// position or orientation holds translation/rotation and the phase where it is.
    pub fn apply(
        &mut self,
        twist: Twist,
        tool_position: [f64; 3],
        orientation: &UnitQuaternion<f64>,
        sensed_wrench: Wrench,
    ) -> AssistOutput {
        if matches!(self.constraint, Constraint::None) {
            return self.scaling(twist, tool_position, sensed_wrench);
        }
        let position_ok = tool_position.iter().all(|c| c.is_finite());
        let rotation_ok = orientation.coords.iter().all(|c| c.is_finite());
        // Advance past every phase whose goal is already met (the seed's while loops).
        loop {
            let next = match self.phase {
                Phase::Approach
                    if position_ok && self.off_by(tool_position) < self.position_accuracy =>
                {
                    Phase::Align(Angle::Roll)
                }
                Phase::Align(a)
                    if rotation_ok
                        && self.angle_error(a, orientation).abs() <= self.rotation_accuracy =>
                {
                    match a {
                        Angle::Roll => Phase::Align(Angle::Pitch),
                        Angle::Pitch => Phase::Align(Angle::Yaw),
                        Angle::Yaw => Phase::Task,
                    }
                }
                _ => break,
            };
            self.phase = next;
        }
        let progress = match self.phase {
            Phase::Approach if position_ok => Progress {
                axis: PhaseAxis::Distance,
                error: self.off_by(tool_position),
                tolerance: self.position_accuracy,
            },
            Phase::Align(a) if rotation_ok => Progress {
                axis: a.axis(),
                error: self.angle_error(a, orientation).abs(),
                tolerance: self.rotation_accuracy,
            },
            _ => Progress::NONE,
        };
        match self.phase {
            Phase::Task => self.scaling(twist, tool_position, sensed_wrench),
            Phase::Approach => {
                let (t, mut scales) = self.force_first(twist, sensed_wrench);
                let near =
                    (Vector3::from(tool_position) - self.frame.origin).norm() <= self.safe_distance;
                let f = if near {
                    APPROACH_NEAR_FACTOR
                } else {
                    APPROACH_FAR_FACTOR
                };
                let l = self.scales.linear;
                // In the constraint frame: the component toward the plane/line × f; every other
                // translation (away from it, along it) × linear_scale.
                let c = self.frame.to_constraint(&Vector3::new(t[0], t[1], t[2]));
                let mut out = t;
                let mut s = [l, l, l, 1.0, 1.0, 1.0];
                if let (true, Some(toward)) = (position_ok, self.toward(tool_position)) {
                    let a = c.dot(&toward);
                    let k = if a > 0.0 { f } else { l };
                    let v = self
                        .frame
                        .to_base(&(toward * (a * k) + (c - toward * a) * l));
                    out[..3].copy_from_slice(v.as_slice());
                    for (i, si) in s.iter_mut().take(3).enumerate() {
                        // Diagonal of l·I + (k − l)·t·tᵀ.
                        *si = l + (k - l) * toward[i] * toward[i];
                    }
                } else {
                    out[..3].fill(0.0);
                }
                fold(&mut scales, &s);
                AssistOutput {
                    twist: out,
                    scales,
                    phase: self.phase,
                    progress,
                }
            }
            Phase::Align(a) => {
                let (t, mut scales) = self.force_first(twist, sensed_wrench);
                let mut out = [0.0; 6];
                let mut s = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
                if rotation_ok {
                    let e = euler_rate_axis(a, orientation);
                    let k = self.scales.angular;
                    let w = Vector3::new(t[3], t[4], t[5]);
                    let along = e * e.dot(&w);
                    let w = along + (w - along) * k;
                    out[3..].copy_from_slice(w.as_slice());
                    // The map k·I + (1 − k)·e·eᵀ seen on the constraint frame's axes.
                    let ec = self.frame.to_constraint(&e);
                    for i in 0..3 {
                        s[3 + i] = k + (1.0 - k) * ec[i] * ec[i];
                    }
                }
                fold(&mut scales, &s);
                AssistOutput {
                    twist: out,
                    scales,
                    phase: self.phase,
                    progress,
                }
            }
        }
    }

    /// Unit direction from the tool to the nearest point of the plane/line, in the constraint
    /// frame; None on it.
    fn toward(&self, p: [f64; 3]) -> Option<Vector3<f64>> {
        let c = self
            .frame
            .to_constraint(&(Vector3::from(p) - self.frame.origin));
        let v = match self.constraint {
            Constraint::Linear(_) => Vector3::new(-c.x, -c.y, 0.0),
            _ => Vector3::new(0.0, 0.0, -c.z),
        };
        let n = v.norm();
        (n > 0.0 && n.is_finite()).then(|| v / n)
    }

    /// Distance from the plane or line, m.
    fn off_by(&self, p: [f64; 3]) -> f64 {
        match &self.constraint {
            Constraint::Planar(pa) => pa.signed_distance(p).abs(),
            Constraint::Linear(la) => la.distance(p),
            Constraint::None => 0.0,
        }
    }

    /// Right minus current angle `a`, wrapped to (−π, π].
    fn angle_error(&self, a: Angle, orientation: &UnitQuaternion<f64>) -> f64 {
        let now = Rpy::from_quaternion(orientation);
        let (want, have) = match a {
            Angle::Roll => (self.right_rotation.roll, now.roll),
            Angle::Pitch => (self.right_rotation.pitch, now.pitch),
            Angle::Yaw => (self.right_rotation.yaw, now.yaw),
        };
        wrap(want - have)
    }

    fn force_first(&self, twist: Twist, sensed_wrench: Wrench) -> (Twist, [f64; 6]) {
        let t = if twist.iter().all(|c| c.is_finite()) {
            twist
        } else {
            [0.0; 6]
        };
        match &self.force {
            Some(fa) => fa.apply(&self.frame, t, &sensed_wrench),
            None => (t, [1.0; 6]),
        }
    }

    /// The frame the scales and the force reference are expressed in.
    pub fn frame(&self) -> &ConstraintFrame {
        &self.frame
    }

    pub fn planar(&self) -> Option<&PlanarAssist> {
        match &self.constraint {
            Constraint::Planar(p) => Some(p),
            _ => None,
        }
    }

    pub fn linear(&self) -> Option<&LinearAssist> {
        match &self.constraint {
            Constraint::Linear(l) => Some(l),
            _ => None,
        }
    }

    pub fn force(&self) -> Option<&ForceAssist> {
        self.force.as_ref()
    }

    pub fn velocity(&self) -> Option<&VelocityAssist> {
        self.velocity.as_ref()
    }

    /// The task phase alone (the seed's `Scaling()` once its loops have exited): force, then
    /// planar/linear, then velocity. `sensed_wrench` is in the
    /// constraint frame (see [`crate::wrench_sensor_to_constraint`]); `tool_position` in m.
    ///
    /// A twist with any non-finite component is replaced by zero (hold); a non-finite tool
    /// position stops translation when velocity assist is on; non-finite wrench components
    /// floor their force-assist axis. The output is always finite. No allocation.
    pub fn scaling(
        &self,
        twist: Twist,
        tool_position: [f64; 3],
        sensed_wrench: Wrench,
    ) -> AssistOutput {
        let (mut t, mut scales) = self.force_first(twist, sensed_wrench);
        let mut fold = |s: &[f64; 6]| fold(&mut scales, s);
        match &self.constraint {
            Constraint::None => {}
            Constraint::Planar(p) => {
                let (nt, s) = p.task_twist(t);
                t = nt;
                fold(&s);
            }
            Constraint::Linear(l) => {
                let (nt, s) = l.task_twist(t);
                t = nt;
                fold(&s);
            }
        }
        if let Some(v) = &self.velocity {
            let (nt, s) = v.apply(t, tool_position);
            t = nt;
            fold(&[s, s, s, 1.0, 1.0, 1.0]);
        }
        AssistOutput {
            twist: t,
            scales,
            phase: Phase::Task,
            progress: Progress::NONE,
        }
    }
}

fn fold(scales: &mut [f64; 6], s: &[f64; 6]) {
    for (a, b) in scales.iter_mut().zip(s) {
        *a *= b;
    }
}

/// `x` wrapped to (−π, π].
fn wrap(x: f64) -> f64 {
    let y = x.rem_euclid(std::f64::consts::TAU);
    if y > std::f64::consts::PI {
        y - std::f64::consts::TAU
    } else {
        y
    }
}

/// The world-frame rotation axis that changes Euler angle `a` alone at `orientation`
/// (R = Rz(roll)·Ry(pitch)·Rx(yaw): ω = roll̇·z + pitcḣ·Rz·y + yaẇ·Rz·Ry·x).
fn euler_rate_axis(a: Angle, orientation: &UnitQuaternion<f64>) -> Vector3<f64> {
    let rpy = Rpy::from_quaternion(orientation);
    match a {
        Angle::Roll => Vector3::z(),
        Angle::Pitch => {
            let (s, c) = rpy.roll.sin_cos();
            Vector3::new(-s, c, 0.0)
        }
        Angle::Yaw => orientation * Vector3::x(),
    }
}

fn check_all_finite(cfg: &AssistDefinition, mip: &[f64; 3]) -> Result<(), AssistError> {
    let fin = |s: &[f64]| s.iter().all(|c| c.is_finite());
    let checks: [(&'static str, bool); 10] = [
        ("goal", fin(&cfg.goal)),
        ("p1", fin(&cfg.p1)),
        ("p2", fin(&cfg.p2)),
        ("reference_wrench", fin(&cfg.reference_wrench)),
        ("safe_distance", cfg.safe_distance.is_finite()),
        ("linear_scale", cfg.linear_scale.is_finite()),
        ("angular_scale", cfg.angular_scale.is_finite()),
        ("position_accuracy", cfg.position_accuracy.is_finite()),
        ("rotation_accuracy", cfg.rotation_accuracy.is_finite()),
        ("mip", fin(mip)),
    ];
    for (field, ok) in checks {
        if !ok {
            return Err(AssistError::non_finite(field));
        }
    }
    Ok(())
}

/// Maps the seed's point names to [`AssistDefinition`]'s field names.
fn rename_planar(e: AssistError) -> AssistError {
    let field = match e.field {
        "gp/pp1" => "goal/p1",
        "gp/pp2" => "goal/p2",
        "pp1/pp2" => "p1/p2",
        "gp/pp1/pp2" => "goal/p1/p2",
        other => other,
    };
    AssistError { field, ..e }
}

fn rename_linear(e: AssistError) -> AssistError {
    let field = match e.field {
        "lp1/lp2" => "p1/p2",
        other => other,
    };
    AssistError { field, ..e }
}
