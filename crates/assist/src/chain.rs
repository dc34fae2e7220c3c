use shared_types::{assist_fn, AssistConfig};

use crate::{
    AssistError, ConstraintFrame, ForceAssist, LinearAssist, PlanarAssist, Scales, Twist,
    VelocityAssist, Wrench,
};

/// Where the assist is in its procedure (seed §2.4.1.1: approach the plane/line, align
/// roll/pitch/yaw one at a time, then the task).
///
/// Only [`Phase::Task`] exists so far: the approach and alignment phases need the tool's
/// orientation, which [`AssistChain::apply`] does not take yet. Every call runs the task-phase
/// scaling, as the seed's `Scaling()` does once its while loops exit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Task,
}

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
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Constraint {
    None,
    Planar(PlanarAssist),
    Linear(LinearAssist),
}

/// The assist functions an [`AssistConfig`] selects, applied in the seed's order: force first
/// ("the FAF should be calculated before the other assist functions", §2.4.3), then planar or
/// linear, then velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssistChain {
    force: Option<ForceAssist>,
    constraint: Constraint,
    velocity: Option<VelocityAssist>,
    frame: ConstraintFrame,
}

const KNOWN: u8 = assist_fn::FORCE | assist_fn::PLANAR | assist_fn::LINEAR | assist_fn::VELOCITY;

impl AssistChain {
    /// Builds the chain for `cfg` with the tool initially at `mip` (m).
    ///
    /// Field use: planar — GP = `goal`, PP1 = `p1`, PP2 = `p2`; linear — LP1 = `p1`,
    /// LP2 = `p2`; velocity — goal = `goal`, `safe_distance`; force — `reference_wrench` in
    /// the planar/linear constraint frame, or the world frame when neither is active.
    ///
    /// Refuses (naming the field): any non-finite field or MIP, unknown function bits, planar
    /// together with linear, degenerate plane/line points, scales outside [0, 1], a safe
    /// distance ≤ 0 when velocity assist is on, negative accuracies.
    pub fn from_config(cfg: &AssistConfig, mip: [f64; 3]) -> Result<Self, AssistError> {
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
            Some(ForceAssist::new(cfg.reference_wrench)?)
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
        Ok(Self {
            force,
            constraint,
            velocity,
            frame,
        })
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

    /// One cycle: force, then planar/linear, then velocity. `sensed_wrench` is in the
    /// constraint frame (see [`crate::wrench_sensor_to_constraint`]); `tool_position` in m.
    ///
    /// A twist with any non-finite component is replaced by zero (hold); a non-finite tool
    /// position stops translation when velocity assist is on; non-finite wrench components
    /// floor their force-assist axis. The output is always finite. No allocation.
    pub fn apply(
        &mut self,
        twist: Twist,
        tool_position: [f64; 3],
        sensed_wrench: Wrench,
    ) -> AssistOutput {
        let mut t = if twist.iter().all(|c| c.is_finite()) {
            twist
        } else {
            [0.0; 6]
        };
        let mut scales = [1.0; 6];
        let mut fold = |s: &[f64; 6]| {
            for (a, b) in scales.iter_mut().zip(s) {
                *a *= b;
            }
        };
        if let Some(fa) = &self.force {
            let (nt, s) = fa.apply(&self.frame, t, &sensed_wrench);
            t = nt;
            fold(&s);
        }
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
        }
    }
}

fn check_all_finite(cfg: &AssistConfig, mip: &[f64; 3]) -> Result<(), AssistError> {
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

/// Maps the seed's point names to [`AssistConfig`]'s field names.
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
