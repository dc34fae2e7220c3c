//! Property tests: `write` then `parse` gives the plan back; `parse` never panics.

use hmctr_kinematics::{Joints, Titan2};
use hmctr_plan::{
    check, parse, write, Action, AssistDef, AssistFunctions, CheckOptions, DurationKey, Move,
    MoveStyle, ParseOptions, Plan, Separator, Step, WarningKind,
};
use proptest::prelude::*;

// Values as the parser produces them from numbers printed the seed's way: mm and degrees
// with one decimal, percent and seconds as written. `n / 10.0` is the f64 nearest to the
// decimal, exactly what `"1420.8".parse()` gives; the SI conversion is the parser's.

fn mm(lo: i32, hi: i32) -> impl Strategy<Value = f64> {
    (lo..=hi).prop_map(|n| n as f64 / 10.0 / 1000.0)
}

fn point() -> impl Strategy<Value = [f64; 3]> {
    [mm(-30000, 30000), mm(-30000, 30000), mm(-30000, 30000)]
}

/// N or N·m, one decimal.
fn newtons() -> impl Strategy<Value = f64> {
    (-5000..=5000).prop_map(|n| n as f64 / 10.0)
}

fn deg() -> impl Strategy<Value = f64> {
    (-1800..=1800).prop_map(|n| (n as f64 / 10.0).to_radians())
}

fn style() -> impl Strategy<Value = MoveStyle> {
    (any::<bool>(), any::<bool>()).prop_map(|(tab, long)| MoveStyle {
        separator: if tab {
            Separator::Tab
        } else {
            Separator::Space
        },
        duration_key: if long {
            DurationKey::TimeDuration
        } else {
            DurationKey::TimeDur
        },
    })
}

fn a_move() -> impl Strategy<Value = Move> {
    (
        point(),
        [deg(), deg(), deg()],
        (0..=1000).prop_map(|n| n as f64 / 10.0 / 100.0), // Gripper 0.0–100.0 %
        (1..=9000).prop_map(|n| n as f64 / 10.0),         // 0.1–900 s
        style(),
    )
        .prop_map(|(position_m, rpy_rad, gripper, duration_s, style)| Move {
            position_m,
            rpy_rad,
            gripper,
            duration_s,
            style,
        })
}

/// A valid assist definition: random functions, with what they need and, at random,
/// the optional keys they allow.
fn assist_def() -> impl Strategy<Value = AssistDef> {
    let scale = prop::option::of((1..=100).prop_map(|n| n as f64 / 100.0));
    (
        (any::<bool>(), any::<bool>(), any::<bool>(), any::<bool>()),
        (point(), point(), point(), any::<bool>()),
        (mm(1, 50000), scale.clone(), scale),
        (
            [
                newtons(),
                newtons(),
                newtons(),
                newtons(),
                newtons(),
                newtons(),
            ],
            proptest::option::of(1u8..64),
        ),
    )
        .prop_map(
            |(
                (planar, linear, velocity, force),
                (gp, p1, p2, linear_gp),
                (safe, ls, as_),
                (wrench, axes),
            )| {
                let f = AssistFunctions {
                    planar,
                    linear,
                    velocity,
                    force: force || !(planar || linear || velocity),
                };
                let constrained = f.planar || f.linear;
                AssistDef {
                    functions: f,
                    goal_m: (f.planar || f.velocity || (f.linear && linear_gp)).then_some(gp),
                    p1_m: constrained.then_some(p1),
                    p2_m: constrained.then_some(p2),
                    safe_distance_m: f.velocity.then_some(safe),
                    linear_scale: ls.filter(|_| constrained),
                    angular_scale: as_.filter(|_| constrained),
                    wrench: f.force.then_some(wrench),
                    force_axes: axes.filter(|_| f.force),
                }
            },
        )
        // Random points are almost never collinear; drop the rare case.
        .prop_filter("valid definition", |d| d.validate().is_ok())
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        4 => a_move().prop_map(Action::Move),
        1 => Just(Action::TeleopManual),
        1 => Just(Action::TeleopAssist(None)),
        2 => assist_def().prop_map(|d| Action::TeleopAssist(Some(d))),
    ]
}

/// Plans with step gaps of 0–2; `line` is where the writer will put each step.
fn plan() -> impl Strategy<Value = (Plan, usize)> {
    prop::collection::vec((1u32..=3, action()), 1..25).prop_map(|items| {
        let mut number = 0;
        let mut gaps = 0;
        let steps = items
            .into_iter()
            .enumerate()
            .map(|(i, (step, action))| {
                number += step;
                gaps += usize::from(step > 1);
                Step {
                    number,
                    action,
                    line: i + 1,
                }
            })
            .collect();
        (
            Plan {
                steps,
                warnings: vec![],
            },
            gaps,
        )
    })
}

fn strip_lines(steps: &[Step]) -> Vec<Step> {
    steps
        .iter()
        .cloned()
        .map(|s| Step { line: 0, ..s })
        .collect()
}

fn si_values(a: &Action) -> Vec<f64> {
    match a {
        Action::Move(m) => [
            m.position_m.as_slice(),
            m.rpy_rad.as_slice(),
            &[m.gripper, m.duration_s],
        ]
        .concat(),
        _ => vec![],
    }
}

/// `cases` cases, no regression files written into the source tree.
fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(500))]

    #[test]
    fn write_then_parse_gives_the_plan_back((plan, gaps) in plan()) {
        let text = write(&plan);
        let back = parse(&text, &ParseOptions::new("written.plan"))
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        prop_assert_eq!(&back.steps, &plan.steps, "{}", text);
        prop_assert!(back.warnings.iter().all(|w| w.kind == WarningKind::StepGap));
        prop_assert_eq!(back.warnings.len(), gaps);
        // And writing is stable.
        prop_assert_eq!(write(&back), text);
    }

    /// Values not on the printed grid come back within the writer's 9 decimals
    /// (≤ 0.5e-9 file units: 5e-13 m, 9e-12 rad, 5e-12 gripper, 5e-10 s).
    #[test]
    fn off_grid_values_round_trip_within_the_writer_precision(
        position_m in [-30.0..30.0f64, -30.0..30.0f64, -30.0..30.0f64],
        rpy_rad in [-3.2..3.2f64, -3.2..3.2f64, -3.2..3.2f64],
        gripper in 0.0..=1.0f64,
        duration_s in 0.001..1000.0f64,
    ) {
        let plan = Plan {
            steps: vec![Step {
                number: 1,
                action: Action::Move(Move::new(position_m, rpy_rad, gripper, duration_s)),
                line: 1,
            }],
            warnings: vec![],
        };
        let text = write(&plan);
        let back = parse(&text, &ParseOptions::default()).unwrap_or_else(|e| panic!("{e}\n{text}"));
        let (a, b) = (si_values(&plan.steps[0].action), si_values(&back.steps[0].action));
        for (x, y) in a.iter().zip(&b) {
            prop_assert!((x - y).abs() <= 1e-9, "{} vs {} in {}", x, y, text);
        }
    }

    #[test]
    fn parse_never_panics_on_random_bytes(
        bytes in prop::collection::vec(any::<u8>(), 0..600),
        legacy in any::<bool>(),
    ) {
        let text = String::from_utf8_lossy(&bytes);
        let options = ParseOptions { file_name: "fuzz".into(), legacy_typos: legacy };
        let _ = parse(&text, &options);
    }

    /// Token soup near the grammar; whatever it accepts writes back to the same steps.
    #[test]
    fn parse_never_panics_on_token_soup(text in soup(), legacy in any::<bool>()) {
        let options = ParseOptions { file_name: "soup".into(), legacy_typos: legacy };
        if let Ok(plan) = parse(&text, &options) {
            let again = parse(&write(&plan), &ParseOptions::default())
                .unwrap_or_else(|e| panic!("{e}\n{text:?}"));
            prop_assert_eq!(strip_lines(&again.steps), strip_lines(&plan.steps));
        }
    }
}

const SOUP_WORDS: &[&str] = &[
    "1",
    "2",
    "3",
    "7",
    "18",
    "0",
    "-1",
    "4294967296",
    "12.5",
    "-265.0",
    "0.07",
    "1e3",
    "70",
    "100",
    "101",
    "inf",
    "NaN",
    "-0",
    "move",
    "teleop_manual",
    "teleop_assist",
    "teleoop_assist",
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "Gripper",
    "Griper",
    "TimeDuration",
    "TimeDur",
    "function",
    "planar",
    "linear",
    "velocity",
    "force",
    "planar+velocity",
    "force+",
    "+",
    "gp",
    "p1",
    "p2",
    "safe",
    "linear_scale",
    "angular_scale",
    "wrench",
    "#",
    "é",
    "\r",
];

/// A mostly well-formed step after its number: `move` with its keys in random order,
/// a teleop step with or without an assist definition.
fn body() -> impl Strategy<Value = (&'static str, Vec<String>)> {
    // Mostly numbers every key accepts; the mutation below brings in the bad ones.
    let number = prop::sample::select(vec![
        "1", "12.5", "-265.0", "0.07", "1e3", "70", "100", "-0", "50", "0.5",
    ]);
    let move_keys = Just(vec![
        "x",
        "y",
        "z",
        "roll",
        "pitch",
        "yaw",
        "Gripper",
        "TimeDuration",
    ])
    .prop_shuffle();
    let a_move = (
        move_keys,
        prop::collection::vec(number.clone(), 8),
        any::<bool>(),
    )
        .prop_map(|(keys, values, short)| {
            keys.iter()
                .zip(values)
                .flat_map(|(k, v)| {
                    let k = if *k == "TimeDuration" && short {
                        "TimeDur"
                    } else {
                        k
                    };
                    [k.to_string(), v.to_string()]
                })
                .collect::<Vec<_>>()
        });
    let assist = prop::sample::select(vec![
        "function velocity gp 1 2 3 safe 50",
        "function linear p1 0 0 0 p2 100 0 0 linear_scale 0.5",
        "function planar+force gp 0 0 0 p1 100 0 0 p2 0 100 0 wrench 0 0 20 0 0 0",
        "function force wrench 1 2 3 4 5 6",
    ])
    .prop_map(|s| s.split(' ').map(String::from).collect::<Vec<_>>());
    prop_oneof![
        3 => (Just("move"), a_move),
        1 => (Just("teleop_manual"), Just(vec![])),
        1 => (Just("teleop_assist"), Just(vec![])),
        2 => (Just("teleop_assist"), assist),
        1 => (Just("teleoop_assist"), Just(vec![])),
    ]
}

/// Step lines with mostly increasing numbers, mostly well-formed, and at random one word
/// of the body replaced, removed or inserted; random separators.
fn soup() -> impl Strategy<Value = String> {
    let word = prop::sample::select(SOUP_WORDS.to_vec());
    let sep = prop::sample::select(vec![" ", " ", "\t", "  "]);
    let mutation = prop::option::weighted(0.3, (0usize..3, any::<prop::sample::Index>(), word));
    let increment = prop::sample::select(vec![1u32, 1, 1, 1, 2, 3, 0]);
    let line = (increment, body(), mutation, sep);
    prop::collection::vec(line, 0..6).prop_map(|lines| {
        let mut number: i64 = 0;
        let mut out = String::new();
        for (step, (action, mut body), mutation, sep) in lines {
            number += i64::from(step); // 0 = a repeated number
            if let Some((kind, at, w)) = mutation {
                let i = at.index(body.len() + 1);
                match kind {
                    0 if i < body.len() => body[i] = w.to_string(),
                    1 if i < body.len() => {
                        body.remove(i);
                    }
                    _ => body.insert(i, w.to_string()),
                }
            }
            out.push_str(&format!("{number}{sep}{action}"));
            for t in body {
                out.push_str(sep);
                out.push_str(&t);
            }
            out.push('\n');
        }
        out
    })
}

/// The soup is not all rejected at the first token: enough of it parses to exercise
/// the write-back property.
#[test]
fn token_soup_is_sometimes_accepted() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let strategy = soup();
    let n = 2000;
    let accepted = (0..n)
        .filter(|_| {
            let text = strategy.new_tree(&mut runner).unwrap().current();
            parse(&text, &ParseOptions::default().with_legacy_typos()).is_ok()
        })
        .count();
    println!("{accepted} of {n} soups accepted");
    assert!(accepted * 10 > n, "{accepted} of {n}");
}

proptest! {
    #![proptest_config(config(64))]

    /// The checker gives one report per step and never panics, whatever the poses.
    #[test]
    fn check_never_panics((plan, _) in plan()) {
        let titan = Titan2::nominal();
        let home = Joints::from_iterator([0.0, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians));
        let report = check(&plan, &titan, &home, &CheckOptions::default());
        prop_assert_eq!(report.steps.len(), plan.steps.len());
        let _ = report.to_string();
    }
}
