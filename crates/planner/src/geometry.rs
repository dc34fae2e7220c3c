//! The seed's Cut point selection (§2.3, Fig. 10): a part, a cutting plane across its axis at
//! an offset along it, and a flat arrow — the approach direction — that the operator turns
//! about the axis. From these and the tool come the approach point (where velocity scaling
//! begins), the cut point, the final point (where the cut ends) and the tool's orientation.

use hmctr_parts::{Form, Part};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::config::{Tool, ToolKind};

/// Where a cut is, before a tool is chosen: a point on the part's axis, the axis, and the
/// approach direction (the arrow) across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CutPlane {
    /// Where the plane crosses the part's axis, world frame, m.
    pub centre: Point3<f64>,
    /// The part's axis at the cut: the plane's normal.
    pub axis: Unit<Vector3<f64>>,
    /// The direction the tool moves in while it cuts, in the plane.
    pub direction: Unit<Vector3<f64>>,
    /// The part's outer radius there, m.
    pub radius: f64,
    /// Its wall, m.
    pub wall: f64,
}

/// The working point's poses of one cut; the tool frame's X is the direction of the cut and
/// its Z the plane's normal (one of the axis's two senses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CutPoses {
    /// Clear of the part, behind the approach point: where the arm turns to and from the cut.
    pub clear: Isometry3<f64>,
    /// Where velocity scaling begins, before the cut point.
    pub approach: Isometry3<f64>,
    /// The working point just off the part's surface.
    pub cut: Isometry3<f64>,
    /// Where the cut ends: past the far side by the saw's overtravel, or through the wall.
    pub fin: Isometry3<f64>,
}

impl CutPlane {
    /// The cut across `part` at `offset` m from its base end, the arrow pointing away from
    /// `arm_base` at `angle` 0 and turned by `angle` about the axis.
    pub fn new(
        part: &Part,
        offset: f64,
        angle: f64,
        arm_base: &Point3<f64>,
    ) -> Result<Self, String> {
        let length = match part.dimensions().form {
            Form::Pipe => part.length.unwrap_or(0.0),
            _ => {
                return Err(format!(
                    "a {} is a fitting: the planner cuts pipes (cut the pipe beside it)",
                    part.kind
                ))
            }
        };
        if !(offset > 0.0 && offset < length) {
            return Err(format!(
                "{:.1} mm is not inside the pipe, which is {:.1} mm long",
                offset * 1e3,
                length * 1e3
            ));
        }
        let pose = part.pose();
        let axis = Unit::new_normalize(pose.rotation * Vector3::z());
        let centre = pose * Point3::new(0.0, 0.0, offset);
        // The arrow at 0: across the axis, away from the arm (the side the arm reaches from).
        let across = |v: Vector3<f64>| {
            let p = v - axis.into_inner() * v.dot(&axis);
            (p.norm() > 1e-6).then(|| Unit::new_normalize(p))
        };
        let away = across(centre - arm_base)
            .or_else(|| across(Vector3::z()))
            .or_else(|| across(Vector3::x()))
            .expect("the axis is not parallel to both z and x");
        let direction =
            Unit::new_normalize(UnitQuaternion::from_axis_angle(&axis, angle) * away.into_inner());
        let d = part.dimensions();
        Ok(Self {
            centre,
            axis,
            direction,
            radius: d.outer_diameter / 2.0,
            wall: d.wall,
        })
    }

    /// The tool frame's orientation for this cut: X along the cut, Z = `normal_sign` × axis.
    pub fn orientation(&self, normal_sign: f64) -> UnitQuaternion<f64> {
        let x = self.direction.into_inner();
        let z = self.axis.into_inner() * normal_sign.signum();
        let y = z.cross(&x);
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[x, y, z]))
    }

    /// The working point's poses for `tool`, `approach` m before the cut point; refused
    /// with the reason when the tool cannot make this cut.
    pub fn poses(
        &self,
        tool: &Tool,
        approach: f64,
        retreat: f64,
        normal_sign: f64,
    ) -> Result<CutPoses, String> {
        let r = self.orientation(normal_sign);
        let along = |s: f64| {
            Isometry3::from_parts(
                Translation3::from(self.centre.coords + self.direction.into_inner() * s),
                r,
            )
        };
        let od = 2.0 * self.radius;
        match tool.kind {
            ToolKind::Saw(saw) => {
                if saw.throat < od {
                    return Err(format!(
                        "the {} mm part does not fit the {}'s {:.0} mm throat",
                        (od * 1e3).round(),
                        tool.name,
                        saw.throat * 1e3
                    ));
                }
                if saw.depth < od + saw.overtravel {
                    return Err(format!(
                        "the {}'s {:.0} mm depth cannot take a {:.0} mm part through",
                        tool.name,
                        saw.depth * 1e3,
                        od * 1e3
                    ));
                }
                let cut = self.radius + saw.clearance;
                Ok(CutPoses {
                    clear: along(-(cut + approach + retreat)),
                    approach: along(-(cut + approach)),
                    cut: along(-cut),
                    fin: along(self.radius + saw.overtravel),
                })
            }
            ToolKind::Drill(drill) => {
                let through = self.wall + drill.overtravel;
                if drill.bit_length < through + drill.clearance {
                    return Err(format!(
                        "the {}'s {:.0} mm bit is too short for the {:.1} mm wall",
                        tool.name,
                        drill.bit_length * 1e3,
                        self.wall * 1e3
                    ));
                }
                let surface = -self.radius;
                Ok(CutPoses {
                    clear: along(surface - drill.clearance - approach - retreat),
                    approach: along(surface - drill.clearance - approach),
                    cut: along(surface - drill.clearance),
                    fin: along(surface + through),
                })
            }
            ToolKind::Gripper => Err(format!(
                "{} is the bare jaw: it cannot cut (pick a saw or a drill)",
                tool.name
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use hmctr_parts::{NominalSize, Schedule};

    use super::*;
    use crate::config::PlannerConfig;

    fn pipe_along_y() -> Part {
        // The mock-up's 3 in pipe: along +y from (1450, -700, 1180) mm.
        let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
        Part::pipe(
            NominalSize::Nps3,
            Schedule::Sch40,
            Point3::new(1.45, -0.7, 1.18),
            q,
            1.4,
        )
        .unwrap()
    }

    #[test]
    fn the_arrow_points_away_from_the_arm_and_turns_about_the_axis() {
        let base = Point3::new(0.0, 0.0, 0.9);
        let c = CutPlane::new(&pipe_along_y(), 0.5, 0.0, &base).unwrap();
        assert!((c.centre - Point3::new(1.45, -0.2, 1.18)).norm() < 1e-12);
        assert!((c.axis.into_inner() - Vector3::y()).norm() < 1e-12);
        // Away from the arm, across the axis: (1450, 0, 280) normalised.
        let away = Vector3::new(1.45, 0.0, 0.28).normalize();
        assert!((c.direction.into_inner() - away).norm() < 1e-12);
        let turned = CutPlane::new(&pipe_along_y(), 0.5, 90f64.to_radians(), &base).unwrap();
        assert!(turned.direction.dot(&c.direction).abs() < 1e-12);
        assert!(turned.direction.dot(&turned.axis).abs() < 1e-12);
    }

    #[test]
    fn the_saw_cuts_from_clearance_before_the_part_to_overtravel_past_it() {
        let config = PlannerConfig::from_toml_str(crate::NOMINAL_CONFIG, "planner.toml").unwrap();
        let saw = config.tool("bandsaw").unwrap();
        let ToolKind::Saw(s) = saw.kind else { panic!() };
        let c = CutPlane::new(&pipe_along_y(), 0.5, 0.0, &Point3::new(0.0, 0.0, 0.9)).unwrap();
        let p = c.poses(saw, 0.025, 0.15, 1.0).unwrap();
        let along =
            |pose: &Isometry3<f64>| (pose.translation.vector - c.centre.coords).dot(&c.direction);
        assert!((along(&p.cut) + c.radius + s.clearance).abs() < 1e-12);
        assert!((along(&p.approach) - along(&p.cut) + 0.025).abs() < 1e-12);
        assert!((along(&p.clear) - along(&p.approach) + 0.15).abs() < 1e-12);
        assert!((along(&p.fin) - c.radius - s.overtravel).abs() < 1e-12);
        // Every pose in the plane, the tool's X along the cut and its Z the normal.
        for pose in [p.clear, p.approach, p.cut, p.fin] {
            assert!(
                (pose.translation.vector - c.centre.coords)
                    .dot(&c.axis)
                    .abs()
                    < 1e-12
            );
            assert!((pose.rotation * Vector3::x() - c.direction.into_inner()).norm() < 1e-12);
            assert!((pose.rotation * Vector3::z() - c.axis.into_inner()).norm() < 1e-12);
        }
        // A pipe wider than the throat is refused, with both sizes.
        let mut narrow = saw.clone();
        if let ToolKind::Saw(ref mut s) = narrow.kind {
            s.throat = 0.08;
        }
        let e = c.poses(&narrow, 0.025, 0.15, 1.0).unwrap_err();
        assert!(e.contains("89 mm") && e.contains("80 mm throat"), "{e}");
    }

    #[test]
    fn a_cut_outside_the_pipe_or_on_a_fitting_is_refused() {
        let base = Point3::origin();
        let e = CutPlane::new(&pipe_along_y(), 1.5, 0.0, &base).unwrap_err();
        assert!(
            e.contains("1500.0 mm") && e.contains("1400.0 mm long"),
            "{e}"
        );
        let tee = Part::fitting(
            hmctr_parts::PartKind::Tee,
            NominalSize::Nps3,
            Schedule::Sch40,
            Point3::new(1.0, 0.0, 1.0),
            UnitQuaternion::identity(),
        )
        .unwrap();
        let e = CutPlane::new(&tee, 0.05, 0.0, &base).unwrap_err();
        assert!(e.contains("fitting"), "{e}");
    }
}
