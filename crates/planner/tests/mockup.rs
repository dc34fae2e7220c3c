//! The planner against the simulated lab's mock-up: config/planner.toml, the mock-up's model
//! and the nominal Titan II.

use hmctr_kinematics::Titan2;
use hmctr_parts::PartList;
use hmctr_planner::{make, parse_spec, Inputs, PlannerConfig, NOMINAL_CONFIG};

const MODEL: &str = include_str!("../../../config/models/mockup.model");
const SPEC: &str = include_str!("../../../config/plans/mockup-cuts.toml");

fn inputs_for<'a>(config: &'a PlannerConfig, model: &'a PartList, titan: &'a Titan2) -> Inputs<'a> {
    Inputs {
        config,
        model: model.parts(),
        titan,
    }
}

#[test]
fn the_mockup_spec_makes_a_plan_that_passes_its_check() {
    let config = PlannerConfig::from_toml_str(NOMINAL_CONFIG, "planner.toml").unwrap();
    let model = PartList::parse(MODEL, "mockup.model").unwrap();
    let titan = Titan2::nominal();
    let spec = parse_spec(SPEC, "mockup-cuts.toml").unwrap();
    let made = match make(&spec, inputs_for(&config, &model, &titan)) {
        Ok(m) => m,
        Err(e) => panic!(
            "{e}\n{}",
            e.report.as_ref().map(|r| r.to_string()).unwrap_or_default()
        ),
    };
    println!("{}\n{}", made.text, made.report);
    for (s, p) in made.plan.steps.iter().zip(&made.steps) {
        println!("{:>3} {}", s.number, p.what);
    }
    assert!(made.report.is_ok());
}

#[test]
#[ignore]
fn debug_ik() {
    use nalgebra::Point3;
    let config = PlannerConfig::from_toml_str(NOMINAL_CONFIG, "planner.toml").unwrap();
    let model = PartList::parse(MODEL, "mockup.model").unwrap();
    let titan = Titan2::nominal();
    let saw = config.tool("bandsaw").unwrap();
    for off in [0.45, 0.65, 0.85] {
        for ang in [-60.0f64, -30.0, 0.0, 30.0, 60.0] {
            let c = hmctr_planner::CutPlane::new(
                &model.parts()[0],
                off,
                ang.to_radians(),
                &Point3::new(0.0, 0.0, 0.9),
            )
            .unwrap();
            for sign in [1.0, -1.0] {
                let p = c.poses(saw, 0.025, 0.15, sign).unwrap();
                let jaw = saw.jaw_for(&p.approach);
                let r = titan.ik(&jaw, &hmctr_plan::assumed_start());
                println!(
                    "off {off} ang {ang} sign {sign} jaw {:?} -> {:?}",
                    hmctr_kinematics::pose_to_plan_mm_deg(&jaw),
                    r.map(|q| q.map(f64::to_degrees))
                );
            }
        }
    }
}
