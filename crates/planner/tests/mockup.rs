//! The planner against the simulated lab's mock-up: config/planner.toml, the mock-up's model
//! (config/models/mockup.model) and the nominal Titan II.

use hmctr_kinematics::Titan2;
use hmctr_parts::{NominalSize, Part, PartList, Schedule};
use hmctr_plan::{Action, ParseOptions};
use hmctr_planner::{make, parse_spec, Inputs, Made, PlannerConfig, Refusal, NOMINAL_CONFIG};
use nalgebra::{Point3, UnitQuaternion, Vector3};

const MODEL: &str = include_str!("../../../config/models/mockup.model");
const SPEC: &str = include_str!("../../../config/plans/mockup-cuts.toml");
const SERVO: &str = include_str!("../../../config/servo.toml");

/// The servo's `[motion] position_margin_deg`, rad: it refuses goals closer to a limit.
fn servo_margin() -> f64 {
    let servo: toml::Value = toml::from_str(SERVO).unwrap();
    servo["motion"]["position_margin_deg"]
        .as_float()
        .unwrap()
        .to_radians()
}

struct World {
    config: PlannerConfig,
    model: PartList,
    titan: Titan2,
}

fn world() -> World {
    World {
        config: PlannerConfig::from_toml_str(NOMINAL_CONFIG, "planner.toml").unwrap(),
        model: PartList::parse(MODEL, "mockup.model").unwrap(),
        titan: Titan2::nominal(),
    }
}

fn plan(w: &World, spec: &str) -> Result<Made, Refusal> {
    let spec = parse_spec(spec, "spec.toml").map_err(|problem| Refusal {
        problem,
        report: None,
    })?;
    make(
        &spec,
        Inputs {
            config: &w.config,
            model: w.model.parts(),
            titan: &w.titan,
            joint_margin: servo_margin(),
        },
    )
}

fn made(w: &World, spec: &str) -> Made {
    plan(w, spec).unwrap_or_else(|e| {
        panic!(
            "{e}\n{}",
            e.report.as_ref().map(|r| r.to_string()).unwrap_or_default()
        )
    })
}

fn refused(w: &World, spec: &str) -> String {
    match plan(w, spec) {
        Ok(m) => panic!("planned, but should have been refused:\n{}", m.text),
        Err(e) => e.to_string(),
    }
}

/// The definition of the plan's first assisted step.
fn assisted(m: &Made) -> hmctr_plan::AssistDef {
    m.plan
        .steps
        .iter()
        .find_map(|s| match &s.action {
            Action::TeleopAssist(Some(d)) => Some(d.clone()),
            _ => None,
        })
        .expect("an assisted step with its definition")
}

const HEAD: &str = "model = \"m\"\ntool = \"bandsaw\"\n";

#[test]
fn the_mockup_spec_makes_b14s_structure_and_passes_its_check() {
    let w = world();
    let m = made(&w, SPEC);
    assert!(m.report.is_ok(), "{}", m.report);
    let what: Vec<&str> = m.steps.iter().map(|s| s.what.as_str()).collect();
    // Fetch: approach the stand, grasp, close, lift (B-14 steps 1–4), then its via (5).
    assert!(
        what[..4].iter().all(|w| w.starts_with("fetch bandsaw")),
        "{what:?}"
    );
    assert!(what[4].contains("via point"), "{what:?}");
    // Two autonomous cuts: clear, approach, cut point, final, back, approach, clear.
    for cut in ["cut 1", "cut 2"] {
        let steps: Vec<&&str> = what.iter().filter(|w| w.starts_with(cut)).collect();
        assert_eq!(steps.len(), 7, "{steps:?}");
        assert!(steps[3].ends_with("cut to the final point"), "{steps:?}");
    }
    // The assisted cut: an assist episode with its definition between approach and retract.
    let episodes: Vec<_> = m
        .plan
        .steps
        .iter()
        .filter_map(|s| match &s.action {
            Action::TeleopAssist(d) => Some(d.clone()),
            Action::TeleopManual => panic!("no manual episode was asked for"),
            Action::Move(_) => None,
        })
        .collect();
    assert_eq!(episodes.len(), 1);
    let def = episodes[0]
        .as_ref()
        .expect("the planner writes the definition");
    assert!(def.functions.planar && def.functions.velocity);
    // Return: above the stand, onto it, let go, back away; then park (B-14 steps 20–24).
    let n = what.len();
    assert!(
        what[n - 5..n - 1]
            .iter()
            .all(|w| w.starts_with("return bandsaw")),
        "{what:?}"
    );
    assert_eq!(what[n - 1], "park");
    // Gripper: open to the grasp, closed on the saw from there to the release.
    let grip: Vec<f64> = m
        .plan
        .steps
        .iter()
        .filter_map(|s| match &s.action {
            Action::Move(mv) => Some(mv.gripper),
            _ => None,
        })
        .collect();
    assert_eq!(&grip[..3], &[1.0, 1.0, 0.7]);
    assert_eq!(&grip[grip.len() - 3..], &[1.0, 1.0, 1.0]);
}

/// The saw's cutting edge at each cut's final point (from the checked joints, as the arm
/// will be), in the pipe's frame: along its axis and across it along the cut.
#[test]
fn each_cut_crosses_its_pipe_at_the_chosen_offset() {
    let w = world();
    let m = made(&w, SPEC);
    let saw = w.config.tool("bandsaw").unwrap();
    let pipe = &w.model.parts()[0];
    let pose = pipe.pose();
    let axis = pose.rotation * Vector3::z();
    let radius = pipe.dimensions().outer_diameter / 2.0;
    let offsets = [0.85, 0.65];
    for (k, offset) in offsets.iter().enumerate() {
        let number = format!("cut {}", k + 1);
        let i = m
            .steps
            .iter()
            .position(|s| s.what.starts_with(&number) && s.what.ends_with("final point"))
            .unwrap();
        let q = m.report.steps[i].q_goal.unwrap();
        let edge = w.titan.fk(&q) * Point3::from(saw.point);
        let rel = edge - Point3::from(pose.translation.vector);
        let along = rel.dot(&axis);
        assert!(
            (along - offset).abs() < 1e-4,
            "{number}: {along} m along the pipe, not {offset}"
        );
        // Past the far side, by the overtravel (5 mm), within the file's 0.1 mm.
        let (plane, _) = &m.cuts[k];
        let across = (edge - plane.centre).dot(&plane.direction);
        assert!(
            (across - radius - 0.005).abs() < 2e-4,
            "{number}: edge {across} m past the axis"
        );
    }
}

#[test]
fn the_assisted_cuts_definition_is_its_cut_plane() {
    let w = world();
    let m = made(&w, SPEC);
    let def = assisted(&m);
    let (plane, poses) = &m.cuts[2];
    let v = |p: [f64; 3]| Vector3::from(p);
    let (gp, p1, p2) = (
        v(def.goal_m.unwrap()),
        v(def.p1_m.unwrap()),
        v(def.p2_m.unwrap()),
    );
    // The plane through GP, PP1, PP2 has the pipe's axis as its normal …
    let normal = (p1 - gp).cross(&(p2 - gp)).normalize();
    assert!(
        normal.cross(&plane.axis).norm() < 1e-3,
        "normal {normal} axis {:?}",
        plane.axis
    );
    // … and contains the jaw at the approach point: the assist starts in its task phase.
    let saw = w.config.tool("bandsaw").unwrap();
    let jaw = saw.jaw_for(&poses.approach).translation.vector;
    assert!((jaw - gp).dot(&normal).abs() < 2e-4);
    // The constraint frame's X (toward GP) is the cut's direction, its Z the tool's.
    let x = (gp - p1).normalize();
    assert!((x - plane.direction.into_inner()).norm() < 1e-3);
    assert!((poses.approach.rotation * Vector3::z() - normal).norm() < 1e-3);
    // Velocity scaling begins at the approach point: its distance from GP.
    assert!((def.safe_distance_m.unwrap() - (gp - jaw).norm()).abs() < 2e-4);
}

#[test]
fn a_cut_whose_approach_hits_another_part_is_refused_naming_both() {
    let mut w = world();
    // A 2 in pipe parallel to the 3 in one, across the saw's way in: its axis where the
    // blade passes between the clear point and the approach point of the cut at 45°.
    let cut = hmctr_planner::CutPlane::new(
        &w.model.parts()[0],
        0.85,
        45f64.to_radians(),
        &Point3::from(w.titan.mount.translation.vector),
    )
    .unwrap();
    let across = cut.centre - cut.direction.into_inner() * (cut.radius + 0.010 + 0.025 + 0.075);
    let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
    let pipe = Part::pipe(
        NominalSize::Nps2,
        Schedule::Sch40,
        Point3::new(across.x, -0.7, across.z),
        q,
        1.4,
    )
    .unwrap();
    w.model.add(pipe).unwrap();
    let spec = format!(
        "{HEAD}via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n[[cut]]\npart = 1\noffset_mm = 850\napproach_deg = 45\n"
    );
    let e = refused(&w, &spec);
    assert!(e.starts_with("spec.toml:4: cut[1]: "), "{e}");
    assert!(
        e.contains("cut 1 (part 1 (a 3 in pipe))") && e.contains("part 3 (a 2 in pipe)"),
        "{e}"
    );
}

#[test]
fn an_unreachable_cut_is_refused_naming_the_joint() {
    let w = world();
    // Level, from across the pipe: the saw is too close to the arm, whose elbow would
    // fold beyond its limit.
    let e = refused(
        &w,
        &format!("{HEAD}[[cut]]\npart = 1\noffset_mm = 650\napproach_deg = 0\n"),
    );
    assert!(
        e.starts_with("spec.toml:6: cut[1]: ") && e.contains("joint 3 (elbow)"),
        "{e}"
    );
    // A pipe 2.6 m out: beyond the arm at every turn of the approach.
    let mut w = w;
    let far = Part::pipe(
        NominalSize::Nps3,
        Schedule::Sch40,
        Point3::new(2.6, 0.0, 1.0),
        UnitQuaternion::identity(),
        0.5,
    );
    w.model.add(far.unwrap()).unwrap();
    let e = refused(&w, &format!("{HEAD}[[cut]]\npart = 3\noffset_mm = 200\n"));
    assert!(
        e.starts_with("spec.toml:3: cut[1]: ")
            && e.contains("at every approach")
            && e.contains("out of reach"),
        "{e}"
    );
}

#[test]
fn spec_mistakes_name_the_line_and_the_field() {
    let w = world();
    let cases = [
        ("[[cut]]\npart = 1\noffset_mm = 1500\n", "spec.toml:5: cut[1].offset_mm: 1500.0 mm is not inside the pipe, which is 1400.0 mm long"),
        ("[[cut]]\npart = 7\noffset_mm = 100\n", "spec.toml:4: cut[1].part: there is no part 7 in the model (2 parts)"),
        ("[[cut]]\npart = 0\noffset_mm = 100\n", "spec.toml:4: cut[1].part: 0: parts are numbered from 1"),
        ("[[cut]]\npart = 1\noffset_mm = 500\nmode = \"auto\"\n", "spec.toml:6: cut[1].mode: unknown mode \"auto\", expected autonomous, teleop or assist"),
        ("[[cut]]\npart = 1\noffset_mm = 500\nmode = \"assist\"\nassist = \"planer\"\n", "spec.toml:7: cut[1].assist: unknown assist function \"planer\""),
        ("[[cut]]\npart = 1\noffset_mm = 500\nmode = \"teleop\"\nassist = \"planar\"\n", "spec.toml:7: cut[1].assist: assist functions are for mode = \"assist\""),
        ("[[cut]]\npart = 1\noffset_mm = 500\ntool = \"hacksaw\"\n", "spec.toml:6: cut[1].tool: no tool \"hacksaw\" in the planner config (it has bandsaw, drill, gripper)"),
        ("[[cut]]\npart = 1\noffset_mm = 500\ntool = \"gripper\"\n", "spec.toml:6: cut[1].tool: gripper is the bare jaw: it cannot cut"),
        ("[[cut]]\npart = 1\noffset_mm = 500\nofset = 3\n", "spec.toml:6: unknown field `ofset`"),
        ("[[cut]]\npart = 1\noffset_mm = 500\nfeed_mm_s = 0\n", "spec.toml:6: cut[1].feed_mm_s: 0 must be a positive number"),
        ("margin_mm = -4\n[[cut]]\npart = 1\noffset_mm = 500\n", "spec.toml:3: margin_mm: -4 must be a positive number"),
    ];
    for (body, expected) in cases {
        let e = refused(&w, &format!("{HEAD}{body}"));
        assert!(
            e.starts_with(expected),
            "\n{body}\ngave  {e}\nwanted {expected}"
        );
    }
    assert!(refused(&w, HEAD).contains("no [[cut]]"));
}

#[test]
fn a_cuts_own_feed_sets_the_time_of_the_cut() {
    let w = world();
    let via = "via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n";
    let cut = "[[cut]]\npart = 1\noffset_mm = 850\nvia_after = [[600, 1000, 1400, 90, 45, 0]]\n";
    let duration = |m: &Made| {
        let i = m
            .steps
            .iter()
            .position(|s| s.what.ends_with("final point"))
            .unwrap();
        match &m.plan.steps[i].action {
            Action::Move(mv) => mv.duration_s,
            _ => unreachable!(),
        }
    };
    let own = made(&w, &format!("{HEAD}{via}{cut}"));
    let slow = made(&w, &format!("{HEAD}{via}{}feed_mm_s = 0.5\n", cut));
    // The saw's feed is 1 mm/s: half of it doubles the cut (both rounded up to 0.1 s).
    assert!(
        (duration(&slow) - 2.0 * duration(&own)).abs() <= 0.2,
        "{} {}",
        duration(&slow),
        duration(&own)
    );
}

#[test]
fn a_drill_makes_a_hole_with_linear_assist_along_its_bit() {
    let w = world();
    let spec = "model = \"m\"\ntool = \"drill\"\nvia_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n\
                [[cut]]\npart = 1\noffset_mm = 650\nmode = \"assist\"\nassist = \"linear+velocity\"\n\
                via_after = [[600, 1000, 1400, 90, 45, 0]]\n";
    let m = made(&w, spec);
    let def = assisted(&m);
    let line = Vector3::from(def.p2_m.unwrap()) - Vector3::from(def.p1_m.unwrap());
    let (plane, _) = &m.cuts[0];
    // The line is the bit's way into the pipe, across its axis (within the file's 0.1 mm
    // over the 18.5 mm from the start point to the final point).
    assert!((line.normalize() - plane.direction.into_inner()).norm() < 1e-2);
    assert!(m.steps.iter().any(|s| s.what.starts_with("fetch drill")));
}

#[test]
fn a_second_tool_is_fetched_after_the_first_goes_back() {
    let w = world();
    let spec = format!(
        "{HEAD}via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n\
         [[cut]]\npart = 1\noffset_mm = 850\nvia_after = [[600, 1000, 1400, 90, 45, 0]]\n\
         [[cut]]\npart = 1\noffset_mm = 450\ntool = \"drill\"\nvia_after = [[600, 1000, 1400, 90, 45, 0]]\n"
    );
    let m = made(&w, &spec);
    let order: Vec<&str> = m
        .steps
        .iter()
        .map(|s| s.what.split(':').next().unwrap())
        .collect();
    let first = |p: &str| order.iter().position(|w| w.starts_with(p)).unwrap();
    assert!(first("cut 1") < first("return bandsaw"));
    assert!(first("return bandsaw") < first("fetch drill"));
    assert!(first("fetch drill") < first("cut 2"));
    assert!(first("cut 2") < first("return drill"));
}

/// Every plan the planner writes reads back as itself and passes the plain plan check (what
/// `hmctl plan check` and the executive run) — over a grid of offsets, turns and modes on
/// the mock-up's level pipe, most of which are reachable.
#[test]
fn every_plan_it_writes_parses_round_trips_and_passes_its_check() {
    let w = world();
    let (mut planned, mut tried) = (0, 0);
    for offset in [150, 350, 550, 750, 950, 1150] {
        for angle in [15, 30, 45, 60] {
            for mode in ["autonomous", "teleop", "assist"] {
                tried += 1;
                let spec = format!(
                    "{HEAD}via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n\
                     [[cut]]\npart = 1\noffset_mm = {offset}\napproach_deg = {angle}\nmode = \"{mode}\"\n\
                     via_after = [[600, 1000, 1400, 90, 45, 0]]\n"
                );
                let Ok(m) = plan(&w, &spec) else { continue };
                planned += 1;
                let again = hmctr_plan::parse(&m.text, &ParseOptions::new("made.plan")).unwrap();
                assert_eq!(hmctr_plan::write(&again), m.text);
                assert_eq!(again, m.plan);
                let report = hmctr_plan::check(
                    &again,
                    &w.titan,
                    &hmctr_plan::assumed_start(),
                    &hmctr_plan::CheckOptions::default(),
                );
                assert!(report.is_ok(), "{spec}\n{report}");
            }
        }
    }
    assert!(
        planned * 2 > tried,
        "only {planned} of {tried} specs planned"
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]

    /// The same for any cut on either pipe: what is planned parses, round-trips and passes
    /// the check; what is refused says where.
    #[test]
    fn any_cut_is_planned_and_passes_or_refused_with_its_place(
        part in 1usize..=2,
        offset in 1.0f64..1399.0,
        angle in proptest::option::of(-90.0f64..90.0),
        mode in 0usize..3,
    ) {
        let w = world();
        let angle = angle.map(|a| format!("approach_deg = {a}\n")).unwrap_or_default();
        let mode = ["autonomous", "teleop", "assist"][mode];
        let spec = format!(
            "{HEAD}via_after_fetch = [[100, 1200, 1300, 90, 45, 0]]\n\
             [[cut]]\npart = {part}\noffset_mm = {offset}\n{angle}mode = \"{mode}\"\n\
             via_after = [[600, 1000, 1400, 90, 45, 0]]\n"
        );
        match plan(&w, &spec) {
            Ok(m) => {
                let again = hmctr_plan::parse(&m.text, &ParseOptions::new("made.plan")).unwrap();
                proptest::prop_assert_eq!(hmctr_plan::write(&again), m.text.clone());
                let report = hmctr_plan::check(&again, &w.titan, &hmctr_plan::assumed_start(), &Default::default());
                proptest::prop_assert!(report.is_ok(), "{}\n{}", spec, report);
                proptest::prop_assert!(m.report.is_ok());
            }
            Err(e) => {
                let text = e.to_string();
                proptest::prop_assert!(text.starts_with("spec.toml:") && text.contains("cut[1]"), "{}", text);
            }
        }
    }
}
