//! What the parser refuses and accepts, and where its errors point.

use hmctr_domain::assist_fn;
use hmctr_plan::{
    parse, write, Action, AssistFunctions, ParseOptions, Plan, PlanError, WarningKind,
};

const MOVE: &str =
    "move x 1420.8 y 395.5 z 1577.1 roll 9.0 pitch 3.7 yaw -1.0 Gripper 70 TimeDuration 60";

fn opts() -> ParseOptions {
    ParseOptions::new("plan.txt")
}

fn ok(text: &str) -> Plan {
    parse(text, &opts()).unwrap_or_else(|e| panic!("{e}"))
}

fn err(text: &str) -> PlanError {
    match parse(text, &opts()) {
        Ok(p) => panic!("accepted: {p:?}"),
        Err(e) => e,
    }
}

/// `1 move …` with `from` replaced by `to`.
fn move_with(from: &str, to: &str) -> String {
    let line = format!("1 {MOVE}\n");
    assert!(line.contains(from));
    line.replacen(from, to, 1)
}

/// Column (1-based) of `needle` in the first line of `text`.
fn col(text: &str, needle: &str) -> usize {
    text.lines().next().unwrap().find(needle).unwrap() + 1
}

#[test]
fn legacy_typo_error_matches_the_documented_format() {
    let mut text = String::new();
    for n in 1..=17 {
        text.push_str(&format!("{n} {MOVE}\n"));
    }
    text.push_str("18 teleoop_assist\n");
    assert_eq!(
        err(&text).to_string(),
        "plan.txt:18:4: unknown action \"teleoop_assist\", expected move, teleop_manual or \
         teleop_assist (did you mean \"teleop_assist\"?)"
    );
    let plan = parse(&text, &opts().with_legacy_typos()).unwrap();
    assert_eq!(plan.steps[17].action, Action::TeleopAssist(None));
    assert_eq!(plan.warnings.len(), 1);
    assert_eq!(plan.warnings[0].kind, WarningKind::LegacyTypo);
    assert_eq!(plan.warnings[0].line, 18);
}

#[test]
fn legacy_option_does_not_accept_other_typos() {
    let e = parse("1 teleop_asist\n", &opts().with_legacy_typos()).unwrap_err();
    assert_eq!(e.hint.as_deref(), Some("did you mean \"teleop_assist\"?"));
    let e = err("1 mvoe x 1\n");
    assert_eq!(
        (e.column, e.hint.as_deref()),
        (3, Some("did you mean \"move\"?"))
    );
    assert_eq!(err("1 drill\n").hint, None);
}

#[test]
fn misspelt_keys_get_a_suggestion() {
    let t = move_with("TimeDuration", "TimeDuraton");
    let e = err(&t);
    assert_eq!(e.column, col(&t, "TimeDuraton"));
    assert_eq!(e.hint.as_deref(), Some("did you mean \"TimeDuration\"?"));
    assert!(e
        .message
        .starts_with("unknown key \"TimeDuraton\" for move, expected x, y, z"));

    let t = move_with("Gripper", "Griper");
    let e = err(&t);
    assert_eq!(
        e.to_string(),
        format!(
            "plan.txt:1:{}: unknown key \"Griper\" for move, expected x, y, z, roll, pitch, yaw, \
         Gripper, TimeDuration or TimeDur (did you mean \"Gripper\"?)",
            col(&t, "Griper")
        )
    );
    assert_eq!(
        err(&move_with("Gripper", "gripper")).hint.as_deref(),
        Some("did you mean \"Gripper\"?")
    );
}

#[test]
fn missing_and_duplicate_keys() {
    let e = err(&move_with(" yaw -1.0", ""));
    assert_eq!((e.line, e.column), (1, 3));
    assert_eq!(e.message, "move is missing yaw");

    let t = move_with("Gripper 70", "Gripper 70 x 5.0");
    let e = err(&t);
    assert_eq!(e.column, col(&t, "x 5.0"));
    assert_eq!(e.message, "duplicate x in move");
    assert_eq!(e.hint.as_deref(), Some("first given at column 8"));

    let t = move_with("Gripper 70", "Gripper 70 TimeDur 5");
    assert_eq!(err(&t).message, "duplicate duration in move");

    let e = err(&move_with(" TimeDuration 60", " TimeDuration"));
    assert_eq!(e.message, "TimeDuration has no value");
}

#[test]
fn bad_numbers_name_their_key() {
    let t = move_with("395.5", "39x5.5");
    let e = err(&t);
    assert_eq!(e.message, "y: \"39x5.5\" is not a number");
    assert_eq!(e.column, col(&t, "39x5.5"));
    for bad in ["inf", "NaN", "-infinity", "1e999"] {
        let e = err(&move_with("1577.1", bad));
        assert_eq!(e.message, format!("z: \"{bad}\" is not a finite number"));
    }
}

#[test]
fn gripper_and_duration_ranges() {
    let t = move_with("Gripper 70", "Gripper 120");
    let e = err(&t);
    assert_eq!(e.message, "Gripper 120 is outside 0–100 (percent open)");
    assert_eq!(e.column, col(&t, "120"));
    assert!(err(&move_with("Gripper 70", "Gripper -1"))
        .message
        .contains("outside 0–100"));
    ok(&move_with("Gripper 70", "Gripper 0"));
    ok(&move_with("Gripper 70", "Gripper 100"));
    assert_eq!(
        err(&move_with("TimeDuration 60", "TimeDuration 0")).message,
        "TimeDuration must be > 0 s, got 0"
    );
    assert!(err(&move_with("TimeDuration 60", "TimeDuration -5"))
        .message
        .contains("> 0"));
}

#[test]
fn step_numbers_increase_and_gaps_warn() {
    let e = err(&format!("2 {MOVE}\n2 {MOVE}\n"));
    assert_eq!((e.line, e.column), (2, 1));
    assert_eq!(e.message, "step 2 after step 2: step numbers must increase");
    assert!(err(&format!("3 {MOVE}\n\n2 {MOVE}\n"))
        .to_string()
        .starts_with("plan.txt:3:1: step 2 after step 3"));
    assert_eq!(
        err(&format!("0 {MOVE}\n")).message,
        "step numbers start at 1"
    );
    assert_eq!(
        err(&format!("{MOVE}\n")).message,
        "expected a step number, got \"move\""
    );
    assert_eq!(
        err("1.5 teleop_manual\n").message,
        "expected a step number, got \"1.5\""
    );
    assert!(err("7\n").message.starts_with("step 7 has no action"));

    let plan = ok(&format!(
        "1 {MOVE}\n4 teleop_manual\n5 teleop_manual\n6 teleop_manual\n9 {MOVE}\n"
    ));
    let w: Vec<(usize, &str)> = plan
        .warnings
        .iter()
        .map(|w| (w.line, w.message.as_str()))
        .collect();
    assert_eq!(
        w,
        [
            (2, "steps 2–3 missing before step 4"),
            (5, "steps 7–8 missing before step 9")
        ]
    );
    assert_eq!(
        ok(&format!("3 {MOVE}\n")).warnings[0].message,
        "steps 1–2 missing before step 3"
    );
}

#[test]
fn trailing_garbage_is_refused() {
    let t = move_with("TimeDuration 60", "TimeDuration 60 61");
    let e = err(&t);
    assert_eq!(e.column, col(&t, "61"));
    assert_eq!(e.message, "unexpected \"61\" where a move key was expected");
    assert!(err(&move_with("TimeDuration 60", "TimeDuration 60 ;"))
        .message
        .starts_with("unknown key \";\""));
    let e = err("1 teleop_manual now\n");
    assert_eq!(
        (e.column, e.message.as_str()),
        (17, "unexpected \"now\": teleop_manual takes no keys")
    );
}

#[test]
fn comments_blank_lines_and_line_endings() {
    let text = format!("# plan for the pipe cut\n\n1 {MOVE}  # approach\r\n   \n\t2 teleop_manual\r\n#3 teleop_manual\n");
    let plan = ok(&text);
    assert_eq!(plan.steps.len(), 2);
    assert_eq!((plan.steps[0].line, plan.steps[1].line), (3, 5));
    assert!(plan.warnings.is_empty());
    assert_eq!(err("").message, "the plan has no steps");
    assert_eq!(err("# nothing\n\n").message, "the plan has no steps");
}

#[test]
fn columns_count_characters_and_tabs() {
    // A tab is one column; é is one column although two bytes.
    let t = "1\tmove\tx 1420.8\ty é\n";
    let e = err(t);
    assert_eq!(e.column, 19);
    let t = "1 move x ü y é\n";
    assert_eq!(err(t).column, 10);
}

const ASSIST: &str = "18 teleop_assist function planar gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 \
                      p2 1238.3 -31.8 1180.7 safe 50 linear_scale 0.1 angular_scale 0.1 wrench 0 0 20 0 0 0";

#[test]
fn the_briefs_assist_example_parses_and_warns_about_unused_keys() {
    // `safe` belongs to velocity and `wrench` to force: with planar alone they are kept
    // but warned about, which catches a forgotten function.
    let plan = ok(ASSIST);
    let kinds: Vec<WarningKind> = plan.warnings.iter().map(|w| w.kind).collect();
    assert_eq!(kinds, [WarningKind::StepGap, WarningKind::UnusedAssistKey]);
    assert_eq!(
        plan.warnings[1].message,
        "safe and wrench are not used by function planar"
    );
    let Action::TeleopAssist(Some(def)) = &plan.steps[0].action else {
        panic!()
    };
    assert_eq!(def.unused_keys(), ["safe", "wrench"]);
    assert_eq!(def.functions_bits(), assist_fn::PLANAR);

    let full = ASSIST.replace("function planar", "function planar+velocity+force");
    // Teleop lines are written with the separator of the move before them.
    let full = format!("17 {MOVE}\n{full}\n");
    let plan = ok(&full);
    assert!(plan.warnings.iter().all(|w| w.kind == WarningKind::StepGap));
    let Action::TeleopAssist(Some(def)) = &plan.steps[1].action else {
        panic!()
    };
    assert_eq!(
        def.functions,
        AssistFunctions {
            planar: true,
            linear: false,
            velocity: true,
            force: true
        }
    );
    assert_eq!(
        def.functions_bits(),
        assist_fn::PLANAR | assist_fn::VELOCITY | assist_fn::FORCE
    );
    assert!((def.goal_m.unwrap()[0] - 1.2883).abs() < 1e-12);
    assert!((def.p2_m.unwrap()[2] - 1.1807).abs() < 1e-12);
    assert!((def.safe_distance_m.unwrap() - 0.05).abs() < 1e-12);
    assert_eq!(def.linear_scale, Some(0.1));
    assert_eq!(def.wrench, Some([0.0, 0.0, 20.0, 0.0, 0.0, 0.0]));
    assert_eq!(write(&plan), full);
}

/// `force_axes` names the axes force assist scales; left out, all six (the seed's default).
#[test]
fn force_axes_read_and_write_back() {
    let text = "1 teleop_assist function force wrench 0 0 -20 0 0 0 force_axes fz+mx\n";
    let plan = parse(text, &ParseOptions::new("p")).unwrap();
    let Action::TeleopAssist(Some(def)) = &plan.steps[0].action else {
        panic!()
    };
    let (fz, mx) = (
        hmctr_domain::force_axis::bit("fz").unwrap(),
        hmctr_domain::force_axis::bit("mx").unwrap(),
    );
    assert_eq!(def.force_axes, Some(fz | mx));
    // Written back (with the writer's separator), it reads as the same plan.
    let again = parse(&write(&plan), &ParseOptions::new("p")).unwrap();
    assert_eq!(again.steps, plan.steps);
    let all = parse(
        "1 teleop_assist function force wrench 0 0 -20 0 0 0 force_axes all\n",
        &ParseOptions::new("p"),
    )
    .unwrap();
    let Action::TeleopAssist(Some(def)) = &all.steps[0].action else {
        panic!()
    };
    assert_eq!(def.force_axes, Some(hmctr_domain::force_axis::ALL));
    // Without +force the key is noticed as unused.
    let stray = parse(
        "1 teleop_assist function linear p1 0 0 0 p2 0 0 100 force_axes fz\n",
        &ParseOptions::new("p"),
    )
    .unwrap();
    assert!(
        stray.warnings[0].message.contains("force_axes"),
        "{:?}",
        stray.warnings
    );
}

#[test]
fn assist_definitions_are_validated() {
    let cases: [(&str, &str); 16] = [
        (
            "1 teleop_assist function force wrench 0 0 -20 0 0 0 force_axes fz+mq",
            "unknown force axis \"mq\", expected fx, fy, fz, mx, my, mz joined by +, or all",
        ),
        (
            "1 teleop_assist function force wrench 0 0 -20 0 0 0 force_axes fz+fz",
            "force axis fz given twice",
        ),
        (
            "1 teleop_assist function planr",
            "unknown assist function \"planr\", expected planar, linear, velocity or force",
        ),
        (
            "1 teleop_assist function planar+",
            "empty function name in \"planar+\"",
        ),
        (
            "1 teleop_assist function linear+linear",
            "function linear given twice",
        ),
        (
            "1 teleop_assist gp 1 2 3",
            "teleop_assist: no assist function selected",
        ),
        (
            "1 teleop_assist function planar gp 0 0 0 p1 100 0 0",
            "teleop_assist: function planar needs p2",
        ),
        (
            "1 teleop_assist function planar gp 0 0 0 p1 100 0 0 p2 200 0 0.5",
            "teleop_assist: planar: gp, p1 and p2 are collinear, they define no plane",
        ),
        (
            "1 teleop_assist function planar gp 0 0 0 p1 0 0 0.5 p2 0 100 0",
            "teleop_assist: planar: p1 coincides with gp",
        ),
        (
            "1 teleop_assist function linear p1 5 5 5 p2 5 5 5.5",
            "teleop_assist: linear: p1 and p2 coincide, they define no line",
        ),
        (
            "1 teleop_assist function velocity gp 0 0 0",
            "teleop_assist: function velocity needs safe",
        ),
        (
            "1 teleop_assist function velocity gp 0 0 0 safe 0",
            "teleop_assist: velocity: safe distance must be > 0",
        ),
        (
            "1 teleop_assist function force",
            "teleop_assist: function force needs wrench",
        ),
        (
            "1 teleop_assist function force wrench 0 0 20 0 0 inf",
            "wrench: \"inf\" is not a finite number",
        ),
        (
            "1 teleop_assist function linear p1 0 0 0 p2 100 0 0 linear_scale 1.5",
            "teleop_assist: linear_scale must be in (0, 1]",
        ),
        (
            "1 teleop_assist function linear p1 0 0 p2 100 0 0",
            "p1: \"p2\" is not a number",
        ),
    ];
    for (text, message) in cases {
        let e = err(text);
        assert_eq!(e.message, message, "{text}");
    }
    let e = err("1 teleop_assist function planr");
    assert_eq!(
        (e.column, e.hint.as_deref()),
        (26, Some("did you mean \"planar\"?"))
    );
    let e = err("1 teleop_assist function planar+velocty");
    assert_eq!(
        (e.column, e.hint.as_deref()),
        (33, Some("did you mean \"velocity\"?"))
    );
    let e = err("1 teleop_assist function linear p1 0 0 0 p2 100 0");
    assert_eq!(e.message, "p2 needs 3 numbers, got 2");
    let e = err("1 teleop_assist function force wrnch 0 0 20 0 0 0");
    assert_eq!(e.hint.as_deref(), Some("did you mean \"wrench\"?"));
    // Two-letter keys are only suggested for a difference in case.
    assert_eq!(err("1 teleop_assist function linear gpp 1 2 3").hint, None);
    assert_eq!(
        err("1 teleop_assist function linear GP 1 2 3")
            .hint
            .as_deref(),
        Some("did you mean \"gp\"?")
    );
    let e = err("1 teleop_assist function linear p1 0 0 0 p2 100 0 0 function force");
    assert_eq!(
        (e.message.as_str(), e.hint.as_deref()),
        (
            "duplicate function in teleop_assist",
            Some("first given at column 17")
        )
    );

    // Linear may name its goal point; velocity alone needs only gp and safe.
    ok("1 teleop_assist function linear gp 50 0 0 p1 0 0 0 p2 100 0 0");
    ok("1 teleop_assist function velocity gp 0 0 0 safe 50");
    ok("1\tteleop_assist\tfunction force\twrench 0 0 -20 0 0 0");
    let plan = ok("1 teleop_assist function velocity gp 0 0 0 safe 50 linear_scale 0.5");
    assert_eq!(
        plan.warnings[0].message,
        "linear_scale is not used by function velocity"
    );
}

#[test]
fn an_assist_definition_alone_parses_and_names_its_faults() {
    let d = hmctr_plan::parse_assist_definition(
        "function planar gp 1288.3 -32.1 1082.3 p1 1238.3 -31.8 1080.7 p2 1238.3 -31.8 1200",
        "hmctl assist set",
    )
    .unwrap();
    assert_eq!(d.goal_m.unwrap()[0], 1.2883);
    let e = hmctr_plan::parse_assist_definition("function planar gp 1 2 3 p1 4 5 6", "set")
        .unwrap_err();
    assert!(e.to_string().contains("p2"), "{e}");
    let e = hmctr_plan::parse_assist_definition("function planer gp 1 2 3", "set").unwrap_err();
    assert!(e.to_string().starts_with("set:1:"), "{e}");
    let e = hmctr_plan::parse_assist_definition("", "set").unwrap_err();
    assert!(e.to_string().contains("empty assist definition"), "{e}");
}
