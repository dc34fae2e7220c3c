//! The mini-master's LCD menu screens (seed B.3.3) and what each key means on each screen.
//!
//! The box has 12 function keys, six on each side of an 8-line × 40-column LCD: key `k` in
//! 0..6 sits left of line `k + 2`, key `k` in 6..12 right of line `k - 4`. Lines 0 and 1 are
//! the title and the screen name, line 7 the answer to the last key (or why it was refused).
//! The seed's screens put Estop on the right of the last menu row; here it is always key 11
//! (bottom right) on every screen, so the operator's hand finds it without reading.
//!
//! The screen follows the executive's state (`hmctr/executive/mode`), not the keys: a key asks
//! the executive for a stimulus; the screen changes when the executive's state does.
//!
//! Line 6 (keys 4 and 10, used by no screen) names, on every screen, the processes the operator
//! depends on that are down, and for how long ([`down_line`]).

use std::time::Duration;

use shared_types::{assist_fn, FsmState, Stimulus, SubchainState};

pub const LINES: usize = 8;
pub const COLUMNS: usize = 40;
pub const KEYS: usize = 12;
/// The Estop key, the same on every screen.
pub const ESTOP_KEY: usize = 11;
/// The line that names the processes that are down: beside keys 4 and 10, which no screen uses.
pub const DOWN_LINE: usize = 6;
/// Lines whose right half (keys 8 and 9) no screen uses: notes that hold while their cause
/// lasts — the servo rejecting inputs ([`SERVO_NOTE_LINE`]), what the assist phase waits for
/// ([`ASSIST_NOTE_LINE`]).
pub const SERVO_NOTE_LINE: usize = 4;
pub const ASSIST_NOTE_LINE: usize = 5;

/// What pressing a key asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyAction {
    /// A stimulus request to the executive.
    Stimulus(Stimulus),
    /// Toggle an assist function for operator teleoperation ([`assist_fn`] bit).
    ToggleAssist(u8),
    /// Latch the e-stop: straight to the servo, whatever the executive is doing.
    Estop,
}

/// The screens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    /// FSM IDLE (Figure B-12).
    Welcome,
    /// FSM AUTOEXEC, not teleoperating (Figure B-13).
    Autoexec,
    /// Teleoperation: MANUAL_TELEOP, or AUTOEXEC's unplanned or planned teleop episodes.
    Teleop { in_plan: bool },
    /// FSM ESTOP.
    Estop,
    /// No fresh `hmctr/executive/mode`: the executive is not running.
    NoExecutive,
}

/// One key's label and meaning on a screen.
type Slot = Option<(&'static str, KeyAction)>;

const fn s(label: &'static str, a: KeyAction) -> Slot {
    Some((label, a))
}
use KeyAction::{Estop as E, Stimulus as St, ToggleAssist as T};

impl Screen {
    /// The screen for the executive's state (FSM, subchain, whether a teleoperation mode is in
    /// force); `None` when the executive is gone.
    pub fn for_state(executive: Option<(FsmState, SubchainState, bool)>) -> Screen {
        match executive {
            None => Screen::NoExecutive,
            Some((FsmState::Idle, _, _)) => Screen::Welcome,
            Some((FsmState::ManualTeleop, _, _)) => Screen::Teleop { in_plan: false },
            Some((FsmState::Estop, _, _)) => Screen::Estop,
            Some((FsmState::Autoexec, SubchainState::UnplanTeleop, _)) => {
                Screen::Teleop { in_plan: true }
            }
            // A planned teleop step (teleop_manual / teleop_assist): a teleop mode in force.
            Some((FsmState::Autoexec, _, true)) => Screen::Teleop { in_plan: true },
            Some((FsmState::Autoexec, _, false)) => Screen::Autoexec,
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Screen::Welcome => "-----WELCOME-----",
            Screen::Autoexec => "-----CURRENT STATE: AUTO-----",
            Screen::Teleop { in_plan: false } => "-----CURRENT STATE: TELEOP-----",
            Screen::Teleop { in_plan: true } => "-----AUTO: TELEOP EPISODE-----",
            Screen::Estop => "-----E-STOP-----",
            Screen::NoExecutive => "-----EXECUTIVE NOT RUNNING-----",
        }
    }

    /// The 12 key slots of this screen.
    pub fn keys(self) -> [Slot; KEYS] {
        let mut k: [Slot; KEYS] = [None; KEYS];
        match self {
            Screen::Welcome => {
                k[0] = s("Teleop", St(Stimulus::ManualTeleop));
                k[1] = s("Autoexec", St(Stimulus::Autoexec));
                k[2] = s("Idle", St(Stimulus::Idle));
            }
            Screen::Autoexec => {
                k[0] = s("Execute", St(Stimulus::Execute));
                k[1] = s("Pause", St(Stimulus::Pause));
                k[2] = s("Teleop", St(Stimulus::Teleop));
                k[3] = s("Continue", St(Stimulus::Continue));
                k[6] = s("Quit", St(Stimulus::Quit));
            }
            Screen::Teleop { in_plan } => {
                k[0] = s("Planar", T(assist_fn::PLANAR));
                k[1] = s("Linear", T(assist_fn::LINEAR));
                k[2] = s("Velocity", T(assist_fn::VELOCITY));
                k[3] = s("Force", T(assist_fn::FORCE));
                if in_plan {
                    // Ends the episode: NEXT for a planned one, PAUSE back from an unplanned one
                    // (the executive refuses whichever does not apply, and says why).
                    k[6] = s("Next", St(Stimulus::Next));
                    k[7] = s("Pause", St(Stimulus::Pause));
                } else {
                    k[6] = s("Idle", St(Stimulus::Idle));
                }
            }
            Screen::Estop => {
                k[0] = s("Idle", St(Stimulus::Idle));
            }
            Screen::NoExecutive => {}
        }
        k[ESTOP_KEY] = s("Estop", E);
        k
    }

    /// What `key` means here.
    pub fn action(self, key: usize) -> Option<KeyAction> {
        self.keys().get(key).copied().flatten().map(|(_, a)| a)
    }

    /// The LCD text: title, screen name, key rows, then `message` on the last line. `assist`
    /// (active [`assist_fn`] bits) is shown on teleoperation screens.
    pub fn render(self, assist: u8, message: &str) -> [String; LINES] {
        let keys = self.keys();
        let mut lines: [String; LINES] = Default::default();
        lines[0] = centre("SCHILLING DEVELOPMENT");
        lines[1] = fit(self.title());
        for row in 0..6 {
            let left = keys[row].map(|(l, _)| format!("<-{l}")).unwrap_or_default();
            let right = keys[row + 6]
                .map(|(l, _)| format!("{l}->"))
                .unwrap_or_default();
            let left = if matches!(self, Screen::Teleop { .. }) && row < 4 {
                let bit = [
                    assist_fn::PLANAR,
                    assist_fn::LINEAR,
                    assist_fn::VELOCITY,
                    assist_fn::FORCE,
                ][row];
                format!("{left}{}", if assist & bit != 0 { " [on]" } else { "" })
            } else {
                left
            };
            lines[row + 2] = two_sided(&left, &right);
        }
        if self == Screen::NoExecutive {
            lines[3] = fit("  only Estop works; start the executive");
        }
        // Key 5 is never used: its line carries the answer beside the Estop label.
        let estop = "Estop->";
        let msg: String = message.chars().take(COLUMNS - estop.len() - 1).collect();
        lines[7] = two_sided(&msg, estop);
        lines
    }
}

/// The [`DOWN_LINE`] text: each process that is down (its short name) and how long it has been,
/// `DOWN: EXEC 3s, ASSIST 12s`; blank when none is. When the times do not fit, the names alone
/// (all five fit); the names are what the operator must not miss.
pub fn down_line(down: &[(&str, Duration)]) -> String {
    if down.is_empty() {
        return fit("");
    }
    let with_times: Vec<String> = down
        .iter()
        .map(|(name, d)| format!("{name} {}", since(*d)))
        .collect();
    let line = format!("DOWN: {}", with_times.join(", "));
    if line.chars().count() <= COLUMNS {
        return fit(&line);
    }
    let names: Vec<&str> = down.iter().map(|(name, _)| *name).collect();
    fit(&format!("DOWN: {}", names.join(", ")))
}

/// A duration in the largest whole unit, as briefly as the LCD needs: `3s`, `12m`, `2h`.
fn since(d: Duration) -> String {
    match d.as_secs() {
        s @ 0..60 => format!("{s}s"),
        s @ 60..3600 => format!("{}m", s / 60),
        s => format!("{}h", s / 3600),
    }
}

/// `line` with `note` on its right half (the line's own text kept on the left).
pub fn with_note(line: &str, note: &str) -> String {
    two_sided(line.trim_end(), note)
}

/// The servo's note: `REJECTS 52/s TWIST TOO FAST`; blank when it rejects nothing.
pub fn servo_note(rejected_per_s: f64, why: shared_types::Rejection) -> String {
    if rejected_per_s > 0.0 {
        format!("REJECTS {rejected_per_s:.0}/s {}", why.short())
    } else {
        String::new()
    }
}

/// The assist's note in ASCII: `ALIGN pitch 7.3deg>3.4deg`, `APPROACH 42.0 mm>5.0 mm`;
/// blank in the task phase or without a plane or line.
pub fn assist_note(phase: u8, axis: u8, error: f64, tolerance: f64) -> String {
    use shared_types::{AssistPhase, PhaseAxis};
    match (AssistPhase::from_u8(phase), PhaseAxis::from_u8(axis)) {
        (Some(p), Some(a)) if a != PhaseAxis::None => {
            shared_types::phase_progress(p, a, error, tolerance)
                .replace('°', "deg")
                .replace(" > ", ">")
        }
        _ => String::new(),
    }
}

fn fit(s: &str) -> String {
    let mut t: String = s.chars().take(COLUMNS).collect();
    while t.chars().count() < COLUMNS {
        t.push(' ');
    }
    t
}

fn centre(s: &str) -> String {
    let pad = COLUMNS.saturating_sub(s.len()) / 2;
    fit(&format!("{}{s}", " ".repeat(pad)))
}

fn two_sided(left: &str, right: &str) -> String {
    let right: String = right.chars().take(COLUMNS).collect();
    let room = COLUMNS - right.chars().count();
    let left: String = left.chars().take(room).collect();
    let gap = COLUMNS - left.chars().count() - right.chars().count();
    format!("{left}{}{right}", " ".repeat(gap))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn welcome_is_figure_b12() {
        let l = Screen::Welcome.render(0, "");
        assert!(l[0].contains("SCHILLING DEVELOPMENT"));
        assert!(l[1].starts_with("-----WELCOME-----"));
        assert!(
            l[2].starts_with("<-Teleop")
                && l[3].starts_with("<-Autoexec")
                && l[4].starts_with("<-Idle")
        );
        assert!(l[7].ends_with("Estop->"));
        assert!(l.iter().all(|x| x.chars().count() == COLUMNS));
    }

    #[test]
    fn autoexec_is_figure_b13() {
        let l = Screen::Autoexec.render(0, "");
        assert!(l[1].contains("CURRENT STATE: AUTO"));
        assert!(l[2].starts_with("<-Execute") && l[2].ends_with("Quit->"));
        assert!(
            l[3].starts_with("<-Pause")
                && l[4].starts_with("<-Teleop")
                && l[5].starts_with("<-Continue")
        );
    }

    #[test]
    fn estop_is_key_11_on_every_screen() {
        for screen in [
            Screen::Welcome,
            Screen::Autoexec,
            Screen::Teleop { in_plan: false },
            Screen::Teleop { in_plan: true },
            Screen::Estop,
            Screen::NoExecutive,
        ] {
            assert_eq!(
                screen.action(ESTOP_KEY),
                Some(KeyAction::Estop),
                "{screen:?}"
            );
            assert!(screen.render(0, "refused: no plan loaded")[7].ends_with("Estop->"));
        }
    }

    #[test]
    fn the_answer_is_shown_on_the_last_line() {
        let l = Screen::Welcome.render(0, "refused: servo not running");
        assert!(l[7].starts_with("refused: servo not running"), "{}", l[7]);
    }

    #[test]
    fn the_teleop_screen_shows_the_active_assist() {
        let l = Screen::Teleop { in_plan: false }.render(assist_fn::PLANAR, "");
        assert!(l[2].starts_with("<-Planar [on]"), "{}", l[2]);
        assert!(l[3].starts_with("<-Linear") && !l[3].contains("[on]"));
    }

    const SCREENS: [Screen; 6] = [
        Screen::Welcome,
        Screen::Autoexec,
        Screen::Teleop { in_plan: false },
        Screen::Teleop { in_plan: true },
        Screen::Estop,
        Screen::NoExecutive,
    ];

    #[test]
    fn no_screen_has_a_key_or_text_on_the_down_line() {
        for screen in SCREENS {
            let keys = screen.keys();
            assert!(
                keys[DOWN_LINE - 2].is_none() && keys[DOWN_LINE + 4].is_none(),
                "{screen:?}"
            );
            assert!(
                screen.render(assist_fn::PLANAR, "m")[DOWN_LINE]
                    .trim()
                    .is_empty(),
                "{screen:?}"
            );
        }
    }

    /// Issue #17: the README's key table said "0 Teleop" where the keyboard's `1` is Teleop.
    /// The README numbers keys 1–12, as the keyboard row and the reader's messages do: each
    /// key it names on a screen is that screen's key of that label here (index + 1).
    #[test]
    fn the_readmes_key_table_is_this_menu_counted_from_one() {
        let readme = include_str!("../../../README.md");
        let screens = [
            ("| WELCOME", Screen::Welcome),
            ("| CURRENT STATE: AUTO", Screen::Autoexec),
            (
                "| TELEOP (MANUAL_TELEOP)",
                Screen::Teleop { in_plan: false },
            ),
            ("| AUTO: TELEOP EPISODE", Screen::Teleop { in_plan: true }),
            ("| E-STOP", Screen::Estop),
        ];
        let mut checked = 0;
        for (row, screen) in screens {
            let line = readme
                .lines()
                .find(|l| l.starts_with(row))
                .unwrap_or_else(|| panic!("README has no row {row}"));
            let cell = line.rsplit('|').nth(1).unwrap();
            for part in cell.split(',') {
                let mut words = part.split_whitespace();
                let (Some(n), Some(label)) = (words.next(), words.next()) else {
                    continue;
                };
                let (Ok(n), true) = (n.parse::<usize>(), label.starts_with(char::is_uppercase))
                else {
                    continue;
                };
                let here = screen.keys()[n - 1].map(|(l, _)| l);
                assert_eq!(here, Some(label), "README: {row} key {n}");
                checked += 1;
            }
        }
        assert!(
            checked >= 12,
            "only {checked} keys read from the README's table"
        );
        assert!(readme.contains("Key 12 is Estop on every screen"));
        assert_eq!(ESTOP_KEY + 1, 12);
    }

    #[test]
    fn no_screen_has_a_key_beside_the_notes() {
        for screen in [
            Screen::Welcome,
            Screen::Autoexec,
            Screen::Teleop { in_plan: true },
            Screen::Teleop { in_plan: false },
            Screen::Estop,
            Screen::NoExecutive,
        ] {
            let keys = screen.keys();
            assert!(keys[SERVO_NOTE_LINE + 4].is_none() && keys[ASSIST_NOTE_LINE + 4].is_none());
        }
    }

    /// Issue #17: the LCD shows what the alignment waits for and the servo's rejections, beside
    /// the teleop screen's own labels, within 40 columns.
    #[test]
    fn the_notes_fit_beside_the_teleop_labels() {
        let lines = Screen::Teleop { in_plan: true }.render(0xf, "");
        let assist = assist_note(
            shared_types::AssistPhase::Align as u8,
            shared_types::PhaseAxis::Pitch as u8,
            0.1274,
            0.0593,
        );
        assert_eq!(assist, "ALIGN pitch 7.3deg>3.4deg");
        let l = with_note(&lines[ASSIST_NOTE_LINE], &assist);
        assert_eq!(l.chars().count(), COLUMNS);
        assert!(l.starts_with("<-Force [on]") && l.ends_with(&assist), "{l}");
        let servo = servo_note(52.4, shared_types::Rejection::TwistTooFast);
        assert_eq!(servo, "REJECTS 52/s TWIST FAST");
        let l = with_note(&lines[SERVO_NOTE_LINE], &servo);
        assert!(
            l.starts_with("<-Velocity [on]") && l.ends_with(&servo),
            "{l}"
        );
        assert_eq!(servo_note(0.0, shared_types::Rejection::TwistTooFast), "");
        assert_eq!(
            assist_note(3, 0, 0.0, 0.0),
            "",
            "the task phase waits for nothing"
        );
    }

    #[test]
    fn the_down_line_names_each_process_and_how_long() {
        assert_eq!(down_line(&[]).trim(), "");
        let l = down_line(&[("EXEC", Duration::from_millis(3400))]);
        assert_eq!(l.trim_end(), "DOWN: EXEC 3s");
        assert_eq!(l.chars().count(), COLUMNS);
        let l = down_line(&[
            ("EXEC", Duration::from_secs(59)),
            ("ASSIST", Duration::from_secs(125)),
            ("HEAD", Duration::from_secs(7300)),
        ]);
        assert_eq!(l.trim_end(), "DOWN: EXEC 59s, ASSIST 2m, HEAD 2h");
    }

    #[test]
    fn when_the_times_do_not_fit_the_names_do() {
        let all: Vec<(&str, Duration)> = ["SERVO", "EXEC", "ASSIST", "HEAD", "SCAN"]
            .into_iter()
            .map(|n| (n, Duration::from_secs(45)))
            .collect();
        let l = down_line(&all);
        assert_eq!(l.trim_end(), "DOWN: SERVO, EXEC, ASSIST, HEAD, SCAN");
        assert_eq!(l.chars().count(), COLUMNS);
    }

    #[test]
    fn screens_follow_the_executive() {
        use FsmState::*;
        assert_eq!(Screen::for_state(None), Screen::NoExecutive);
        assert_eq!(
            Screen::for_state(Some((Idle, SubchainState::None, false))),
            Screen::Welcome
        );
        assert_eq!(
            Screen::for_state(Some((Autoexec, SubchainState::Pause, false))),
            Screen::Autoexec
        );
        assert_eq!(
            Screen::for_state(Some((Autoexec, SubchainState::UnplanTeleop, false))),
            Screen::Teleop { in_plan: true }
        );
        assert_eq!(
            Screen::for_state(Some((Autoexec, SubchainState::Exec, true))),
            Screen::Teleop { in_plan: true }
        );
        assert_eq!(
            Screen::for_state(Some((ManualTeleop, SubchainState::None, false))),
            Screen::Teleop { in_plan: false }
        );
        assert_eq!(
            Screen::for_state(Some((Estop, SubchainState::None, false))),
            Screen::Estop
        );
    }
}
