//! `config/executive.toml`: the executive's state directory, arm model, loop rate and the
//! staleness limits it judges its peers by.

use std::path::{Path, PathBuf};
use std::time::Duration;

use hmctr_runtime::config::{beside, load_toml, ConfigError};
use serde::Deserialize;

use crate::service::Timeouts;

/// A value [`ExecutiveConfig::check`] refuses; the message names the key and the value given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{key} must be a positive number, got {value}")]
    NotPositive { key: &'static str, value: f64 },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecutiveConfig {
    /// Journal and plans live here.
    pub state_dir: PathBuf,
    /// Arm model; relative to this file's directory.
    pub kinematics: PathBuf,
    pub rate_hz: f64,
    /// `hmctr/executive/mode` is published on every change and at least this often.
    pub heartbeat_ms: f64,
    /// Servo state older than this counts as absent for StartAuto / StartTeleop.
    pub servo_timeout_ms: f64,
    /// Likewise the mini-master's state.
    pub master_timeout_ms: f64,
    /// Multiplies every move's duration (1 = as planned; the lab's demo shortens them).
    #[serde(default = "one")]
    pub time_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl ExecutiveConfig {
    /// Reads and checks `path`; the arm model's path becomes relative to its directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: Self = load_toml(path)?;
        cfg.kinematics = beside(path, &cfg.kinematics);
        cfg.check().map_err(|e| ConfigError::invalid(path, e))?;
        Ok(cfg)
    }

    /// Every number must be positive and finite; the error names the key.
    pub fn check(&self) -> Result<(), CheckError> {
        for (key, value) in [
            ("rate_hz", self.rate_hz),
            ("heartbeat_ms", self.heartbeat_ms),
            ("servo_timeout_ms", self.servo_timeout_ms),
            ("master_timeout_ms", self.master_timeout_ms),
            ("time_scale", self.time_scale),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CheckError::NotPositive { key, value });
            }
        }
        Ok(())
    }

    pub fn timeouts(&self) -> Timeouts {
        let ms = |v: f64| Duration::from_secs_f64(v / 1000.0);
        Timeouts {
            servo: ms(self.servo_timeout_ms),
            master: ms(self.master_timeout_ms),
            heartbeat: ms(self.heartbeat_ms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_loads_and_bad_values_are_named() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/executive.toml");
        let cfg = ExecutiveConfig::load(&shipped).unwrap();
        assert!(cfg.kinematics.ends_with("config/titan2.toml"), "{cfg:?}");
        assert_eq!(cfg.time_scale, 1.0);
        assert_eq!(cfg.timeouts().heartbeat, Duration::from_millis(100));
        for (key, bad) in [
            ("rate_hz", 0.0),
            ("heartbeat_ms", f64::NAN),
            ("time_scale", -1.0),
        ] {
            let mut c = cfg.clone();
            match key {
                "rate_hz" => c.rate_hz = bad,
                "heartbeat_ms" => c.heartbeat_ms = bad,
                _ => c.time_scale = bad,
            }
            let e = c.check().unwrap_err();
            assert!(matches!(e, CheckError::NotPositive { key: k, .. } if k == key));
            assert!(e.to_string().starts_with(key), "{e}");
        }
    }
}
