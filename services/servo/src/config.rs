//! `config/servo.toml`: everything the servo can be told. SI units except keys ending in
//! `_deg` / `_ms`, which say their unit.

use std::path::{Path, PathBuf};

use hmctr_kinematics::DlsParams;
use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoConfig {
    /// Cycle rate, Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// The arm model; relative paths are relative to this file's directory.
    #[serde(default = "default_kinematics")]
    pub kinematics: PathBuf,
    pub link: LinkConfig,
    #[serde(default)]
    pub realtime: RealtimeConfig,
    #[serde(default)]
    pub timeouts: TimeoutConfig,
    #[serde(default)]
    pub motion: MotionConfig,
    #[serde(default)]
    pub dls: DlsConfig,
}

fn default_rate() -> f64 {
    1000.0
}
fn default_kinematics() -> PathBuf {
    PathBuf::from("titan2.toml")
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Serial device of the arm controller (the simulator's pty symlink in the lab).
    pub device: PathBuf,
    /// Line rate. An 86-byte feedback frame every millisecond is 0.86 Mbit/s on 8N1.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Feedback older than this makes the link stale: brake and hold.
    #[serde(default = "default_link_timeout")]
    pub timeout_ms: f64,
    /// How often to try reopening a lost device.
    #[serde(default = "default_reconnect")]
    pub reconnect_ms: f64,
    /// After an operator e-stop reset, RESET_FAULT goes to the controller for at most this long
    /// while it still reports its own e-stop (and that report does not re-latch ours meanwhile).
    /// A controller still reporting ESTOP after this refused the reset: ours latches again.
    #[serde(default = "default_reset_confirm")]
    pub reset_confirm_ms: f64,
}
fn default_baud() -> u32 {
    2_000_000
}
fn default_link_timeout() -> f64 {
    50.0
}
fn default_reconnect() -> f64 {
    500.0
}
fn default_reset_confirm() -> f64 {
    1000.0
}

pub use hmctr_runtime::rt::{RealtimeConfig, RealtimeError};

/// Staleness limits per input: older than this counts as absent.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeoutConfig {
    /// `hmctr/executive/mode` (published on change and as a heartbeat).
    pub mode_ms: f64,
    /// `hmctr/assist/twist` (TELEOPAS source).
    pub twist_ms: f64,
    /// `hmctr/master/state` (TELEOP source).
    pub master_ms: f64,
}
impl Default for TimeoutConfig {
    fn default() -> Self {
        Self {
            mode_ms: 300.0,
            twist_ms: 50.0,
            master_ms: 50.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// A stale source brings the arm to rest within this time, s.
    pub stop_time_s: f64,
    /// Commands stay this far inside each joint's range.
    pub position_margin_deg: f64,
    /// A segment is done when every joint is within this of its goal.
    pub settle_tolerance_deg: f64,
    /// ... and the gripper within this of its target opening (a fraction of the full 0 … 1
    /// opening).
    pub gripper_settle_tolerance: f64,
    /// Position gain of the joint tracking, 1/s: the commanded velocity per radian of position
    /// error. At most `rate_hz` (more would close more than the whole error in one cycle); the
    /// default closes the error in about five cycles at 1 kHz.
    pub position_gain: f64,
    /// TELEOP: slave joint increment per master joint increment.
    pub teleop_scale: [f64; 6],
    /// TELEOPAS: twists faster than this are rejected as implausible, m/s.
    pub max_linear_speed: f64,
    /// TELEOPAS: likewise, rad/s.
    pub max_angular_speed: f64,
    /// Segments longer than this are rejected as implausible, s.
    pub max_segment_s: f64,
}
impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            stop_time_s: 0.3,
            position_margin_deg: 2.0,
            settle_tolerance_deg: 0.5,
            gripper_settle_tolerance: 0.02,
            position_gain: 200.0,
            teleop_scale: [1.0; 6],
            max_linear_speed: 1.0,
            max_angular_speed: 2.0,
            max_segment_s: 3600.0,
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DlsConfig {
    pub sigma_damping: f64,
    pub lambda_max: f64,
    pub sigma_slowdown: f64,
    pub sigma_stop: f64,
}
impl Default for DlsConfig {
    fn default() -> Self {
        let d = DlsParams::default();
        Self {
            sigma_damping: d.sigma_damping,
            lambda_max: d.lambda_max,
            sigma_slowdown: d.sigma_slowdown,
            sigma_stop: d.sigma_stop,
        }
    }
}
impl DlsConfig {
    pub fn params(&self) -> DlsParams {
        DlsParams {
            sigma_damping: self.sigma_damping,
            lambda_max: self.lambda_max,
            sigma_slowdown: self.sigma_slowdown,
            sigma_stop: self.sigma_stop,
        }
    }
}

/// A config file that could not be used, with where and why.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ConfigError(pub String);

/// A value the servo's checks refuse; each message names the key and the value given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{key} must be a positive number, got {value}")]
    NotPositive { key: &'static str, value: f64 },
    #[error("rate_hz {0} is above 10 kHz")]
    RateAbove10kHz(f64),
    #[error(
        "motion.gripper_settle_tolerance must be in (0, 1] (a fraction of the opening), got {0}"
    )]
    GripperSettleTolerance(f64),
    #[error("motion.position_gain {gain} /s is above rate_hz {rate_hz}: it would close more than the whole error in one cycle")]
    GainAboveRate { gain: f64, rate_hz: f64 },
    #[error("motion.position_margin_deg must be ≥ 0, got {0}")]
    PositionMargin(f64),
    #[error("motion.teleop_scale[{joint}] = {scale} is not a plausible scale")]
    TeleopScale { joint: usize, scale: f64 },
    #[error(transparent)]
    Realtime(#[from] RealtimeError),
    #[error("dls: need 0 ≤ sigma_stop < sigma_slowdown and lambda_max ≥ 0")]
    Dls,
}

impl ServoConfig {
    /// Parses and checks `text`; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: ServoConfig =
            toml::from_str(text).map_err(|e| ConfigError(format!("{origin}: {e}")))?;
        cfg.check()
            .map_err(|e| ConfigError(format!("{origin}: {e}")))?;
        Ok(cfg)
    }

    /// Reads `path`; the kinematics path becomes relative to its directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError(format!("{}: {e}", path.display())))?;
        let mut cfg = Self::parse(&text, &path.display().to_string())?;
        if cfg.kinematics.is_relative() {
            let dir = path.parent().unwrap_or(Path::new("."));
            cfg.kinematics = dir.join(&cfg.kinematics);
        }
        Ok(cfg)
    }

    fn check(&self) -> Result<(), CheckError> {
        let positive = |key: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(CheckError::NotPositive { key, value })
            }
        };
        positive("rate_hz", self.rate_hz)?;
        if self.rate_hz > 10_000.0 {
            return Err(CheckError::RateAbove10kHz(self.rate_hz));
        }
        positive("link.timeout_ms", self.link.timeout_ms)?;
        positive("link.reconnect_ms", self.link.reconnect_ms)?;
        positive("link.reset_confirm_ms", self.link.reset_confirm_ms)?;
        positive("timeouts.mode_ms", self.timeouts.mode_ms)?;
        positive("timeouts.twist_ms", self.timeouts.twist_ms)?;
        positive("timeouts.master_ms", self.timeouts.master_ms)?;
        positive("motion.stop_time_s", self.motion.stop_time_s)?;
        positive(
            "motion.settle_tolerance_deg",
            self.motion.settle_tolerance_deg,
        )?;
        let g = self.motion.gripper_settle_tolerance;
        if !(g.is_finite() && g > 0.0 && g <= 1.0) {
            return Err(CheckError::GripperSettleTolerance(g));
        }
        positive("motion.position_gain", self.motion.position_gain)?;
        if self.motion.position_gain > self.rate_hz {
            return Err(CheckError::GainAboveRate {
                gain: self.motion.position_gain,
                rate_hz: self.rate_hz,
            });
        }
        positive("motion.max_linear_speed", self.motion.max_linear_speed)?;
        positive("motion.max_angular_speed", self.motion.max_angular_speed)?;
        positive("motion.max_segment_s", self.motion.max_segment_s)?;
        let m = self.motion.position_margin_deg;
        if !(m.is_finite() && m >= 0.0) {
            return Err(CheckError::PositionMargin(m));
        }
        for (i, s) in self.motion.teleop_scale.iter().enumerate() {
            if !s.is_finite() || s.abs() > 10.0 {
                return Err(CheckError::TeleopScale {
                    joint: i,
                    scale: *s,
                });
            }
        }
        self.realtime.check()?;
        let d = &self.dls;
        if !(d.sigma_stop >= 0.0 && d.sigma_stop < d.sigma_slowdown && d.lambda_max >= 0.0) {
            return Err(CheckError::Dls);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = "[link]\ndevice = \"/dev/null\"\n";

    #[test]
    fn defaults_fill_in() {
        let c = ServoConfig::parse(MIN, "t.toml").unwrap();
        assert_eq!(c.rate_hz, 1000.0);
        assert_eq!(c.link.baud, 2_000_000);
        assert_eq!(c.timeouts.twist_ms, 50.0);
    }

    #[test]
    fn errors_name_file_and_field() {
        let e = ServoConfig::parse(&format!("rate_hz = -5\n{MIN}"), "servo.toml").unwrap_err();
        assert!(e.0.contains("servo.toml") && e.0.contains("rate_hz"), "{e}");
        let e =
            ServoConfig::parse(&format!("{MIN}[motion]\nstop_tme_s = 1\n"), "s.toml").unwrap_err();
        assert!(e.0.contains("stop_tme_s"), "{e}");
        let e = ServoConfig::parse(&format!("{MIN}[realtime]\nfifo_priority = 120\n"), "s")
            .unwrap_err();
        assert!(e.0.contains("fifo_priority"), "{e}");
    }

    #[test]
    fn shipped_config_parses() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/servo.toml");
        let c = ServoConfig::load(&path).unwrap();
        assert!(c.kinematics.ends_with("titan2.toml"));
        hmctr_kinematics::Titan2::load(&c.kinematics).unwrap();
    }
}
