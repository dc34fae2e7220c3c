//! The seed's two plan files (report Fig. 3 and Fig. B-14): parsing, writing back and
//! checking them on the nominal Titan II from its home joints.

use hmctr_kinematics::{Joints, Titan2};
use hmctr_plan::{
    check, parse, write, Action, CheckOptions, DurationKey, ParseOptions, Separator, Verdict,
    WarningKind,
};

const FIG3: &str = include_str!("../../../config/plans/fig3.plan");
const FIG_B14: &str = include_str!("../../../config/plans/fig_b14.plan");

/// The Titan II's home joints, `[0, 45, -90, 45, 0, 0]` degrees.
fn home() -> Joints {
    Joints::from_iterator([0.0, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians))
}

fn legacy() -> ParseOptions {
    ParseOptions::new("fig_b14.plan").with_legacy_typos()
}

/// The fixtures are the seed's figures, byte for byte (checked when the seed is there).
#[test]
fn fixtures_are_the_seed_figures() {
    let seed = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/seed/hmctr-final-report.txt"
    );
    let Ok(report) = std::fs::read_to_string(seed) else {
        eprintln!("seed report not found at {seed}; skipped");
        return;
    };
    for fixture in [FIG3, FIG_B14] {
        assert!(fixture.ends_with('\n'));
        for line in fixture.lines() {
            assert!(
                report.lines().any(|l| l == line),
                "fixture line not in the seed: {line:?}"
            );
        }
    }
    // Fig. 3 is exactly the 10 tab-separated lines before its caption.
    let lines: Vec<&str> = report.lines().collect();
    let caption = lines
        .iter()
        .position(|l| *l == "Figure 3 Sample task plan.")
        .unwrap();
    let fig3: String = lines[caption - 11..caption - 1]
        .iter()
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(fig3, FIG3);
}

#[test]
fn fig3_parses_and_writes_back_byte_for_byte() {
    let plan = parse(FIG3, &ParseOptions::new("fig3.plan")).unwrap();
    assert_eq!(plan.steps.len(), 10);
    assert!(plan.warnings.is_empty(), "{:?}", plan.warnings);
    let Action::Move(m) = &plan.steps[0].action else {
        panic!("step 1 is a move")
    };
    assert_eq!(m.style.separator, Separator::Tab);
    assert_eq!(m.style.duration_key, DurationKey::TimeDuration);
    assert!((m.position_m[0] - 1.4208).abs() < 1e-12);
    assert!((m.rpy_rad[0] - 9f64.to_radians()).abs() < 1e-12);
    assert!((m.gripper - 0.7).abs() < 1e-12);
    assert_eq!(m.duration_s, 60.0);
    assert_eq!(write(&plan), FIG3);
}

#[test]
fn fig_b14_is_refused_strictly_with_a_hint() {
    let e = parse(FIG_B14, &ParseOptions::new("fig_b14.plan")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "fig_b14.plan:17:4: unknown action \"teleoop_assist\", expected move, teleop_manual \
         or teleop_assist (did you mean \"teleop_assist\"?)"
    );
}

#[test]
fn fig_b14_parses_with_legacy_typos_and_writes_back_corrected() {
    let plan = parse(FIG_B14, &legacy()).unwrap();
    assert_eq!(plan.steps.len(), 23);
    let numbers: Vec<u32> = plan.steps.iter().map(|s| s.number).collect();
    assert_eq!(
        numbers,
        [1, 2, 3, 4, 5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24]
    );
    assert_eq!(plan.steps[6].action, Action::TeleopManual);
    assert_eq!(plan.steps[16].action, Action::TeleopAssist(None));
    let kinds: Vec<(usize, WarningKind)> = plan.warnings.iter().map(|w| (w.line, w.kind)).collect();
    assert_eq!(
        kinds,
        [(8, WarningKind::StepGap), (17, WarningKind::LegacyTypo)]
    );
    assert_eq!(plan.warnings[0].message, "step 8 missing before step 9");
    let Action::Move(m) = &plan.steps[0].action else {
        panic!("step 1 is a move")
    };
    assert_eq!(m.style.separator, Separator::Space);
    assert_eq!(m.style.duration_key, DurationKey::TimeDur);

    // The writer keeps everything but the typo.
    let corrected = FIG_B14.replace("18 teleoop_assist", "18 teleop_assist");
    assert_ne!(corrected, FIG_B14);
    assert_eq!(write(&plan), corrected);
    let again = parse(&corrected, &ParseOptions::new("corrected.plan")).unwrap();
    assert_eq!(again.steps, plan.steps);
}

#[test]
fn fig3_passes_the_check_from_home() {
    let plan = parse(FIG3, &ParseOptions::new("fig3.plan")).unwrap();
    let titan = Titan2::nominal();
    let report = check(&plan, &titan, &home(), &CheckOptions::default());
    println!("{report}");
    assert!(report.is_ok(), "{report}");
    assert_eq!(report.warnings(), 0, "{report}");
    for s in &report.steps {
        assert!(s.q_goal.is_some());
        assert!(s.peak_joint_speed_fraction.unwrap() <= 1.0);
    }
}

#[test]
fn fig_b14_passes_the_check_from_home() {
    let plan = parse(FIG_B14, &legacy()).unwrap();
    let titan = Titan2::nominal();
    let report = check(&plan, &titan, &home(), &CheckOptions::default());
    println!("{report}");
    assert!(report.is_ok(), "{report}");
    // Step 9: the gap and the start after the manual episode; 18: the typo; 19: the
    // start after the assisted episode.
    let warned: Vec<u32> = report
        .steps
        .iter()
        .filter(|s| matches!(s.verdict, Verdict::Warning(_)))
        .map(|s| s.number)
        .collect();
    assert_eq!(warned, [9, 18, 19], "{report}");
    let Verdict::Warning(w9) = &report.step(9).unwrap().verdict else {
        unreachable!()
    };
    assert!(w9.contains("step 8 missing"), "{w9}");
    assert!(w9.contains("start assumed"), "{w9}");
    assert!(w9.contains("checked from step 6"), "{w9}");
}
