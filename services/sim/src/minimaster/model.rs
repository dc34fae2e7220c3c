//! [`MasterModel`]: the simulated mini-master's state — joint angles, held
//! keys, freeze button, gripper bands, LCD — and how it becomes a
//! [`Sample`].
//!
//! Pure (no I/O, no clock): the caller passes "now" as a [`Duration`] since
//! the sim started. Key presses release on that clock.

use std::time::Duration;

use hmctr_master_link::{
    Sample, ScreenLine, FUNCTION_KEYS, JOINTS, LCD_COLUMNS, LCD_LINES, SQUEEZE_CLOSED,
    SQUEEZE_NONE, SQUEEZE_OPEN,
};

use super::config::MiniMasterConfig;
use crate::rng::Rng;

/// Default hold of a key press, s.
pub const DEFAULT_KEY_HOLD_S: f64 = 0.2;
/// Longest key hold accepted, s.
pub const MAX_KEY_HOLD_S: f64 = 60.0;

/// The gripper bands on the handle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Squeeze {
    Open,
    Close,
    #[default]
    None,
}

impl Squeeze {
    pub fn parse(word: &str) -> Option<Self> {
        match word {
            "open" => Some(Self::Open),
            "close" => Some(Self::Close),
            "none" => Some(Self::None),
            _ => None,
        }
    }

    /// Wire value.
    pub fn wire(self) -> i8 {
        match self {
            Self::Open => SQUEEZE_OPEN,
            Self::Close => SQUEEZE_CLOSED,
            Self::None => SQUEEZE_NONE,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Open => "open",
            Self::Close => "close",
            Self::None => "none",
        }
    }
}

/// The 8 × 40 character LCD.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Lcd {
    lines: [[u8; LCD_COLUMNS]; LCD_LINES],
}

impl Default for Lcd {
    fn default() -> Self {
        Self {
            lines: [[b' '; LCD_COLUMNS]; LCD_LINES],
        }
    }
}

impl Lcd {
    pub fn apply(&mut self, screen: &ScreenLine) {
        if let Some(l) = self.lines.get_mut(usize::from(screen.line)) {
            *l = screen.text;
        }
    }

    /// Line `i`, 40 characters (space-padded).
    pub fn line(&self, i: usize) -> &str {
        // Lines only ever hold printable ASCII (ScreenLine guarantees it).
        self.lines
            .get(i)
            .and_then(|l| std::str::from_utf8(l).ok())
            .unwrap_or("")
    }

    pub fn lines(&self) -> impl Iterator<Item = &str> {
        (0..LCD_LINES).map(|i| self.line(i))
    }

    /// True if some line contains `text`.
    pub fn contains(&self, text: &str) -> bool {
        self.lines().any(|l| l.contains(text))
    }

    /// The 8 lines, right-trimmed, joined by `'\n'`.
    pub fn joined(&self) -> String {
        self.lines()
            .map(str::trim_end)
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// The simulated hand controller.
#[derive(Clone, Debug)]
pub struct MasterModel {
    counts_per_rad: [f64; JOINTS],
    ranges_deg: [(f64, f64); JOINTS],
    noise_counts: u32,
    joints_deg: [f64; JOINTS],
    /// Where the interactive keys have asked the hand to go, and how fast it goes there.
    hand_target_deg: [f64; JOINTS],
    hand_rate_deg_s: f64,
    /// When each key releases (None = not held).
    key_release: [Option<Duration>; FUNCTION_KEYS as usize],
    freeze: bool,
    squeeze: Squeeze,
    lcd: Lcd,
    sample_seq: u16,
}

impl MasterModel {
    pub fn new(cfg: &MiniMasterConfig) -> Self {
        Self {
            counts_per_rad: cfg.counts_per_rad(),
            ranges_deg: cfg.ranges_deg(),
            noise_counts: cfg.encoder_noise_counts,
            joints_deg: cfg.home_deg,
            hand_target_deg: cfg.home_deg,
            hand_rate_deg_s: cfg.key_joint_rate_deg_s,
            key_release: [None; FUNCTION_KEYS as usize],
            freeze: false,
            squeeze: Squeeze::None,
            lcd: Lcd::default(),
            sample_seq: 0,
        }
    }

    pub fn ranges_deg(&self) -> [(f64, f64); JOINTS] {
        self.ranges_deg
    }

    pub fn joints_deg(&self) -> [f64; JOINTS] {
        self.joints_deg
    }

    /// Move the handle; each joint stops at its mechanical range.
    pub fn set_joints_deg(&mut self, deg: [f64; JOINTS]) {
        for (i, d) in deg.into_iter().enumerate() {
            if d.is_finite() {
                let (lo, hi) = self.ranges_deg[i];
                self.joints_deg[i] = d.clamp(lo, hi);
            }
        }
        self.hand_target_deg = self.joints_deg;
    }

    /// An interactive key: joint `j` is to move by `step_deg`; the hand gets there at its rate
    /// ([`follow_hand`](Self::follow_hand)), within the joint's range.
    pub fn nudge_joint(&mut self, j: usize, step_deg: f64) {
        if let (Some(t), true) = (self.hand_target_deg.get_mut(j), step_deg.is_finite()) {
            let (lo, hi) = self.ranges_deg[j];
            *t = (*t + step_deg).clamp(lo, hi);
        }
    }

    /// Moves the joints toward the keys' target for `dt`, at most the hand's rate each; true
    /// while any joint moved.
    pub fn follow_hand(&mut self, dt: Duration) -> bool {
        let max = self.hand_rate_deg_s * dt.as_secs_f64();
        let mut moved = false;
        for (q, t) in self.joints_deg.iter_mut().zip(self.hand_target_deg) {
            let d = (t - *q).clamp(-max, max);
            if d != 0.0 {
                *q += d;
                moved = true;
            }
        }
        moved
    }

    /// Press key `k` at `now` for `hold` (re-pressing extends the hold).
    pub fn press_key(&mut self, k: u8, hold: Duration, now: Duration) {
        if let Some(slot) = self.key_release.get_mut(usize::from(k)) {
            *slot = Some(now + hold);
        }
    }

    /// Held keys at `now` as the wire bit mask.
    pub fn keys(&self, now: Duration) -> u16 {
        self.key_release
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_some_and(|t| now < t))
            .fold(0, |m, (k, _)| m | 1 << k)
    }

    /// Forget released keys; true if any was released (for a redraw).
    pub fn release_keys(&mut self, now: Duration) -> bool {
        let mut changed = false;
        for r in &mut self.key_release {
            if r.is_some_and(|t| now >= t) {
                *r = None;
                changed = true;
            }
        }
        changed
    }

    pub fn freeze(&self) -> bool {
        self.freeze
    }

    pub fn set_freeze(&mut self, on: bool) {
        self.freeze = on;
    }

    pub fn squeeze(&self) -> Squeeze {
        self.squeeze
    }

    pub fn set_squeeze(&mut self, s: Squeeze) {
        self.squeeze = s;
    }

    pub fn lcd(&self) -> &Lcd {
        &self.lcd
    }

    pub fn apply_screen(&mut self, screen: &ScreenLine) {
        self.lcd.apply(screen);
    }

    /// The sample answering a poll now; counts carry the encoder noise.
    pub fn sample(&mut self, now: Duration, rng: &mut Rng) -> Sample {
        let counts = std::array::from_fn(|i| {
            let exact = (self.joints_deg[i].to_radians() * self.counts_per_rad[i]).round();
            // The config check keeps |exact| far inside i32.
            exact as i32 + rng.plus_minus(self.noise_counts)
        });
        let sample = Sample {
            counts,
            keys: self.keys(now),
            freeze: self.freeze,
            squeeze: self.squeeze.wire(),
            sample_seq: self.sample_seq,
        };
        self.sample_seq = self.sample_seq.wrapping_add(1);
        sample
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(noise: u32) -> MasterModel {
        let mut cfg =
            MiniMasterConfig::parse(include_str!("../../../../config/sim-minimaster.toml"))
                .unwrap();
        cfg.encoder_noise_counts = noise;
        MasterModel::new(&cfg)
    }

    #[test]
    fn sample_reports_counts_keys_and_buttons() {
        let mut m = model(0);
        let mut rng = Rng::seeded();
        let ms = Duration::from_millis;
        m.press_key(3, ms(200), ms(100));
        m.set_freeze(true);
        m.set_squeeze(Squeeze::Close);
        let s = m.sample(ms(150), &mut rng);
        assert_eq!(s.counts[1], (45f64.to_radians() * 651.9).round() as i32);
        assert_eq!(s.counts[2], (-90f64.to_radians() * 651.9).round() as i32);
        assert_eq!(s.keys, 1 << 3);
        assert!(s.freeze);
        assert_eq!(s.squeeze, -100);
        assert_eq!(s.sample_seq, 0);
        let s = m.sample(ms(300), &mut rng);
        assert_eq!((s.keys, s.sample_seq), (0, 1));
        assert!(m.release_keys(ms(300)));
        assert!(!m.release_keys(ms(301)));
    }

    #[test]
    fn noise_is_bounded() {
        let mut m = model(2);
        let mut rng = Rng::seeded();
        let exact = (45f64.to_radians() * 651.9).round() as i32;
        for _ in 0..200 {
            let s = m.sample(Duration::ZERO, &mut rng);
            assert!((s.counts[1] - exact).abs() <= 2);
        }
    }

    #[test]
    fn joints_stop_at_the_range() {
        let mut m = model(0);
        m.set_joints_deg([500.0, -500.0, 0.0, f64::NAN, 10.0, 10.0]);
        assert_eq!(m.joints_deg(), [100.0, 0.0, -20.0, 45.0, 10.0, 10.0]);
    }

    /// Issue #17: an arrow key moved a joint 2° between two polls (metres per second at the
    /// slave). Now the hand follows the key at its rate.
    #[test]
    fn a_key_moves_the_joint_at_the_hands_rate() {
        let mut m = model(0);
        let q0 = m.joints_deg()[1];
        m.nudge_joint(1, 2.0);
        m.nudge_joint(1, 2.0);
        assert_eq!(m.joints_deg()[1], q0, "no jump");
        let poll = Duration::from_millis(5);
        assert!(m.follow_hand(poll));
        assert!((m.joints_deg()[1] - (q0 + 20.0 * 0.005)).abs() < 1e-9);
        let mut polls = 1;
        while m.follow_hand(poll) {
            polls += 1;
        }
        assert!((m.joints_deg()[1] - (q0 + 4.0)).abs() < 1e-9);
        assert_eq!(polls, 40, "4° at 20°/s is 0.2 s");
        // Against the stop: the target is clamped to the range.
        m.nudge_joint(1, 1000.0);
        while m.follow_hand(Duration::from_secs(1)) {}
        assert_eq!(m.joints_deg()[1], m.ranges_deg()[1].1);
    }

    #[test]
    fn lcd_lines() {
        let mut lcd = Lcd::default();
        lcd.apply(&ScreenLine::new(2, "HOLDING").unwrap());
        assert!(lcd.contains("HOLD"));
        assert!(!lcd.contains("TELEOP"));
        assert_eq!(lcd.joined(), "\n\nHOLDING\n\n\n\n\n");
        assert_eq!(lcd.line(2).len(), 40);
    }
}
