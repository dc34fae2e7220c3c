//! The checker's rules, each failing on the right step.

use hmctr_kinematics::{Joints, Titan2};
use hmctr_plan::{
    check, parse, Action, AssistDef, AssistFunctions, CheckOptions, CheckReport, Move,
    ParseOptions, Plan, Step, Verdict,
};

fn home() -> Joints {
    Joints::from_iterator([0.0, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians))
}

fn run(text: &str) -> CheckReport {
    let plan = parse(text, &ParseOptions::new("test.plan")).unwrap();
    let report = check(&plan, &Titan2::nominal(), &home(), &CheckOptions::default());
    println!("{report}");
    report
}

fn error_of(report: &CheckReport, number: u32) -> String {
    match &report.step(number).unwrap().verdict {
        Verdict::Error(e) => e.clone(),
        other => panic!("step {number}: expected an error, got {other:?}\n{report}"),
    }
}

/// Steps other than `bad` are not errors.
fn only_error_on(report: &CheckReport, bad: u32) {
    for s in &report.steps {
        let is_error = matches!(s.verdict, Verdict::Error(_));
        assert_eq!(is_error, s.number == bad, "step {}\n{report}", s.number);
    }
    assert!(!report.is_ok());
}

/// Fig. 3's first three moves (tabs, TimeDuration).
const FIG3_HEAD: &str = "\
1\tmove\tx 1420.8\ty 395.5\tz 1577.1\troll 9.0\tpitch 3.7\tyaw -1.0\tGripper 70\tTimeDuration 60
2\tmove\tx 1519.4\ty 411.2\tz 1570.6\troll 9.0\tpitch 3.7\tyaw -1.0\tGripper 70\tTimeDuration 60
3\tmove\tx 1617.9\ty 426.8\tz 1564.2\troll 9.0\tpitch 3.7\tyaw -1.0\tGripper 70\tTimeDuration 60
";

#[test]
fn out_of_reach_move_is_an_error_on_its_step() {
    let text = format!(
        "{FIG3_HEAD}4 move x 3500.0 y 395.5 z 1577.1 roll 9.0 pitch 3.7 yaw -1.0 Gripper 70 TimeDuration 60\n\
         5 move x 1420.8 y 395.5 z 1577.1 roll 9.0 pitch 3.7 yaw -1.0 Gripper 70 TimeDuration 60\n"
    );
    let report = run(&text);
    only_error_on(&report, 4);
    let e = error_of(&report, 4);
    assert!(
        e.contains("unreachable") && e.contains("out of reach"),
        "{e}"
    );
    assert!(report.step(4).unwrap().q_goal.is_none());
    // The next move is checked from step 3, and says so.
    let Verdict::Warning(w) = &report.step(5).unwrap().verdict else {
        panic!("{report}")
    };
    assert!(
        w.contains("start assumed") && w.contains("checked from step 3"),
        "{w}"
    );
}

#[test]
fn branch_flip_is_an_error_on_its_step() {
    // Step 1: the home pose (shoulder front, elbow up). Step 2: a pose above and behind
    // the base that, within the limits, only the over-the-top (shoulder back) branch
    // reaches (joints ≈ [20, 75, 60, -50, 10, 20]°).
    let text = "\
1 move x 1098.8 y 1098.8 z 1235.4 roll 45.0 pitch 0.0 yaw 0.0 Gripper 70 TimeDur 60
2 move x -100.4 y -51.0 z 2794.0 roll 128.7 pitch -78.8 yaw -43.3 Gripper 70 TimeDur 120
";
    let report = run(text);
    only_error_on(&report, 2);
    let e = error_of(&report, 2);
    assert!(
        e.contains("IK branch changes from shoulder front, elbow up, wrist no-flip (step 1) to shoulder back"),
        "{e}"
    );
    assert!(e.contains("no solution on the old branch"), "{e}");
    assert!(!e.contains("too fast"), "{e}");
}

#[test]
fn too_short_duration_is_an_error_on_its_step() {
    let text = FIG3_HEAD.replace(
        "3\tmove\tx 1617.9\ty 426.8\tz 1564.2\troll 9.0\tpitch 3.7\tyaw -1.0\tGripper 70\tTimeDuration 60",
        "3\tmove\tx 1617.9\ty 426.8\tz 1564.2\troll 9.0\tpitch 3.7\tyaw -1.0\tGripper 70\tTimeDuration 0.3",
    );
    let report = run(&text);
    only_error_on(&report, 3);
    let e = error_of(&report, 3);
    assert!(e.starts_with("too fast in 0.3 s: "), "{e}");
    assert!(e.contains("needs at least"), "{e}");
    let s3 = report.step(3).unwrap();
    assert!(
        s3.peak_joint_speed_fraction.unwrap() > 1.0 || s3.peak_joint_acc_fraction.unwrap() > 1.0
    );

    // The duration it asks for is enough, and a little less is not.
    let needed: f64 = e
        .rsplit("needs at least ")
        .next()
        .unwrap()
        .trim_end_matches(" s")
        .parse()
        .unwrap();
    let with = |t: f64| {
        let mut lines: Vec<String> = FIG3_HEAD.lines().map(String::from).collect();
        lines[2] = lines[2].replace("TimeDuration 60", &format!("TimeDuration {t:.1}"));
        run(&(lines.join("\n") + "\n"))
    };
    assert!(with(needed).is_ok());
    assert!(!with(needed - 0.1).is_ok());
}

#[test]
fn speed_limit_uses_the_quintic_peak_factors() {
    // A pure azimuth turn of 90° (max_vel 45°/s, max_acc 115°/s²): speed needs
    // T ≥ 1.875·90/45 = 3.75 s, acceleration T ≥ sqrt(5.7735·90/115) = 2.13 s.
    let titan = Titan2::nominal();
    let mut q1 = home();
    q1[0] = 90f64.to_radians();
    let [x, y, z, roll, pitch, yaw] = hmctr_kinematics::pose_to_plan_mm_deg(&titan.fk(&q1));
    let line = |t: f64| {
        format!(
            "1 move x {x} y {y} z {z} roll {roll} pitch {pitch} yaw {yaw} Gripper 70 TimeDur {t}\n"
        )
    };
    let r = run(&line(3.8));
    assert!(r.is_ok(), "{r}");
    let f = r.step(1).unwrap().peak_joint_speed_fraction.unwrap();
    assert!((f - 3.75 / 3.8).abs() < 1e-6, "{f}");
    let e = error_of(&run(&line(3.7)), 1);
    assert!(
        e.contains("azimuth peaks at 45.6°/s (limit 45.0°/s)"),
        "{e}"
    );
    assert!(e.contains("needs at least 3.8 s"), "{e}");
}

#[test]
fn bad_gripper_is_an_error_on_its_step() {
    // The parser refuses Gripper > 100, so build the plan in code (a planner bug).
    let mut plan = parse(FIG3_HEAD, &ParseOptions::default()).unwrap();
    let Action::Move(m) = &mut plan.steps[1].action else {
        unreachable!()
    };
    m.gripper = 1.2;
    let report = check(&plan, &Titan2::nominal(), &home(), &CheckOptions::default());
    only_error_on(&report, 2);
    assert_eq!(error_of(&report, 2), "gripper 120% outside 0–100%");

    // A tool that must not open past 60 %: every Fig. 3 move (70 %) is refused.
    let plan = parse(FIG3_HEAD, &ParseOptions::default()).unwrap();
    let options = CheckOptions {
        gripper_range: [0.0, 0.6],
        ..CheckOptions::default()
    };
    let report = check(&plan, &Titan2::nominal(), &home(), &options);
    assert_eq!(report.errors(), 3, "{report}");
}

#[test]
fn joint_margin_option_is_applied() {
    let plan = parse(FIG3_HEAD, &ParseOptions::default()).unwrap();
    let titan = Titan2::nominal();
    let ok = check(
        &plan,
        &titan,
        &home(),
        &CheckOptions {
            joint_margin_rad: 5f64.to_radians(),
            ..Default::default()
        },
    );
    assert!(ok.is_ok(), "{ok}");
    let tight = check(
        &plan,
        &titan,
        &home(),
        &CheckOptions {
            joint_margin_rad: 60f64.to_radians(),
            ..Default::default()
        },
    );
    assert_eq!(tight.errors(), 3, "{tight}");
    let Verdict::Error(e) = &tight.steps[0].verdict else {
        unreachable!()
    };
    assert!(e.contains("within 60.0° of its range"), "{e}");
}

#[test]
fn teleop_steps_pass_and_the_next_start_is_assumed() {
    let text = format!(
        "{FIG3_HEAD}4 teleop_manual\n5 teleop_assist function linear p1 1500 400 1500 p2 1600 400 1500\n\
         6 move x 1519.4 y 411.2 z 1570.6 roll 9.0 pitch 3.7 yaw -1.0 Gripper 70 TimeDuration 60\n\
         7 move x 1420.8 y 395.5 z 1577.1 roll 9.0 pitch 3.7 yaw -1.0 Gripper 70 TimeDuration 60\n"
    );
    let report = run(&text);
    assert!(report.is_ok(), "{report}");
    assert_eq!(report.step(4).unwrap().verdict, Verdict::Ok);
    assert_eq!(report.step(5).unwrap().verdict, Verdict::Ok);
    assert!(report.step(5).unwrap().note.contains("assist linear"));
    let Verdict::Warning(w) = &report.step(6).unwrap().verdict else {
        panic!("{report}")
    };
    assert_eq!(
        w,
        "start assumed: arm position unknown after teleop step 5, checked from step 3"
    );
    assert_eq!(report.step(7).unwrap().verdict, Verdict::Ok);
    assert_eq!(report.warnings(), 1);
}

#[test]
fn unused_assist_keys_warn_on_their_step() {
    let text = format!("{FIG3_HEAD}4 teleop_assist function linear p1 1500 400 1500 p2 1600 400 1500 wrench 0 0 20 0 0 0\n");
    let report = run(&text);
    assert!(report.is_ok());
    assert_eq!(
        report.step(4).unwrap().verdict,
        Verdict::Warning("wrench is not used by function linear".into())
    );
}

#[test]
fn numbering_and_assist_rules_hold_for_plans_built_in_code() {
    let m = Move::new([1.4208, 0.3955, 1.5771], [0.157, 0.065, -0.017], 0.7, 60.0);
    let bad_assist = AssistDef {
        functions: AssistFunctions {
            planar: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let plan = Plan {
        steps: vec![
            Step {
                number: 2,
                action: Action::Move(m.clone()),
                line: 1,
            },
            Step {
                number: 2,
                action: Action::Move(m.clone()),
                line: 2,
            },
            Step {
                number: 3,
                action: Action::TeleopAssist(Some(bad_assist)),
                line: 3,
            },
            Step {
                number: 4,
                action: Action::Move(Move {
                    duration_s: 0.0,
                    ..m
                }),
                line: 4,
            },
        ],
        warnings: vec![],
    };
    let report = check(&plan, &Titan2::nominal(), &home(), &CheckOptions::default());
    println!("{report}");
    assert!(matches!(&report.steps[0].verdict, Verdict::Warning(w) if w == "step 1 missing"));
    assert!(matches!(&report.steps[1].verdict, Verdict::Error(e) if e.contains("must increase")));
    assert!(
        matches!(&report.steps[2].verdict, Verdict::Error(e) if e == "assist definition: function planar needs gp")
    );
    assert!(matches!(&report.steps[3].verdict, Verdict::Error(e) if e.starts_with("duration 0 s")));
}

#[test]
fn report_table_is_readable() {
    let text = format!("{FIG3_HEAD}5 teleop_manual\n");
    let table = run(&text).to_string();
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines[0], "step  line  action         verdict  reason");
    assert!(
        lines[1].starts_with("   1     1  move           ok       peak "),
        "{}",
        lines[1]
    );
    assert_eq!(
        lines[4],
        "   5     4  teleop_manual  WARNING  step 4 missing; operator episode (pure teleoperation)"
    );
    assert_eq!(lines[5], "plan OK: 4 steps, 0 with errors, 1 with warnings");
}
