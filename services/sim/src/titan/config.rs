//! Configuration of the simulated Titan II plant (`config/sim-titan.toml`).
//!
//! These are the simulated *plant's* hard stops and actuator limits, in
//! degrees. The servo's software limits are configured elsewhere and are
//! tighter; nothing here is meant to be shared with the servo.

use std::path::{Path, PathBuf};

use hmctr_titan_link::JOINTS;
use serde::Deserialize;

use super::model::{JointLimits, Plant};

/// Whole file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TitanConfig {
    /// No valid setpoint for this long → SETPOINT_TIMEOUT + brakes.
    #[serde(default = "default_watchdog_ms")]
    pub watchdog_ms: u64,
    /// First-order servo-valve time constant, ms.
    #[serde(default = "default_valve_tau_ms")]
    pub valve_time_constant_ms: f64,
    /// Joint position-loop gain, 1/s.
    #[serde(default = "default_position_gain")]
    pub position_gain: f64,
    /// Brake deceleration as a multiple of each joint's `max_acc_deg_s2`.
    #[serde(default = "default_brake_decel_scale")]
    pub brake_decel_scale: f64,
    /// Gripper opening rate, fraction per second.
    #[serde(default = "default_gripper_speed")]
    pub gripper_speed: f64,
    /// Start-up pose, degrees.
    pub home_deg: [f64; JOINTS],
    /// Start-up gripper opening, fraction 0..=1.
    #[serde(default)]
    pub home_gripper: f64,
    /// Exactly six joints, base to wrist.
    pub joints: Vec<JointConfig>,
    /// Contact forces against the mock-up scene (none without this table).
    #[serde(default)]
    pub contact: Option<ContactConfig>,
    /// The simulated controller stands for hardware with its own CPU: real-time priority
    /// (below the servo's) keeps a CPU hog at normal priority from starving it, which the
    /// servo would rightly see as a lost arm link.
    #[serde(default)]
    pub realtime: hmctr_runtime::rt::RealtimeConfig,
}

/// `[contact]`: the tool touching the scene, felt by the wrist F/T sensor.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactConfig {
    /// Scene file; a relative path is relative to this config file.
    pub scene: std::path::PathBuf,
    /// Kinematic model (tool point and F/T sensor on the arm); relative as `scene`.
    pub kinematics: std::path::PathBuf,
    /// Tool tip sphere radius, mm.
    pub tool_radius_mm: f64,
    /// Contact stiffness, N/mm.
    pub stiffness_n_per_mm: f64,
    /// Sensor range, N.
    pub max_force_n: f64,
}

/// Why the `[contact]` model could not be built; both name the file.
#[derive(Debug, thiserror::Error)]
pub enum ContactError {
    #[error(transparent)]
    Scene(#[from] hmctr_scene::SceneError),
    #[error("{}: {error}", path.display())]
    Kinematics {
        path: PathBuf,
        error: hmctr_kinematics::KinematicsConfigError,
    },
}

impl ContactConfig {
    /// The model, with scene and kinematics loaded. Errors name the file.
    pub fn model(&self) -> Result<super::contact::ContactModel, ContactError> {
        let scene = hmctr_scene::Scene::load(&self.scene)?;
        let arm = hmctr_kinematics::Titan2::load(&self.kinematics).map_err(|error| {
            ContactError::Kinematics {
                path: self.kinematics.clone(),
                error,
            }
        })?;
        Ok(super::contact::ContactModel::new(
            scene,
            arm,
            super::contact::ContactParams {
                tool_radius: self.tool_radius_mm * 1e-3,
                stiffness: self.stiffness_n_per_mm * 1e3,
                max_force: self.max_force_n,
            },
        ))
    }
}

/// One joint of the simulated plant.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    pub name: String,
    /// Hard stops, degrees.
    pub min_deg: f64,
    pub max_deg: f64,
    /// Actuator speed limit, deg/s.
    pub max_vel_deg_s: f64,
    /// Actuator acceleration limit, deg/s².
    pub max_acc_deg_s2: f64,
}

fn default_watchdog_ms() -> u64 {
    50
}
fn default_valve_tau_ms() -> f64 {
    30.0
}
fn default_position_gain() -> f64 {
    8.0
}
fn default_brake_decel_scale() -> f64 {
    2.0
}
fn default_gripper_speed() -> f64 {
    0.8
}

/// Why a config could not be loaded. Messages name the offending field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file (named) could not be read.
    #[error("cannot read {0}: {1}")]
    Io(String, std::io::Error),
    /// Not TOML, or not this schema; toml's message already names the field and shows the
    /// line.
    #[error("{0}: {1}")]
    Parse(String, toml::de::Error),
    /// A value the checks refuse; the message names the field.
    #[error("invalid sim-titan config: {0}")]
    Invalid(String),
}

impl TitanConfig {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io(name.clone(), e))?;
        let mut cfg = Self::parse(&text).map_err(|e| match e {
            ConfigError::Parse(_, e) => ConfigError::Parse(name, e),
            other => other,
        })?;
        if let Some(c) = &mut cfg.contact {
            let dir = path.parent().unwrap_or(Path::new("."));
            c.scene = dir.join(&c.scene);
            c.kinematics = dir.join(&c.kinematics);
        }
        Ok(cfg)
    }

    /// Parse and validate TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let cfg: TitanConfig =
            toml::from_str(text).map_err(|e| ConfigError::Parse("<config>".into(), e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let bad = |msg: String| Err(ConfigError::Invalid(msg));
        self.realtime
            .check()
            .map_err(|e| ConfigError::Invalid(e.to_string()))?;
        if self.joints.len() != JOINTS {
            return bad(format!(
                "joints: expected {JOINTS} [[joints]] tables, found {}",
                self.joints.len()
            ));
        }
        if self.watchdog_ms == 0 {
            return bad("watchdog_ms must be > 0".into());
        }
        for (field, v) in [
            ("valve_time_constant_ms", self.valve_time_constant_ms),
            ("position_gain", self.position_gain),
            ("brake_decel_scale", self.brake_decel_scale),
            ("gripper_speed", self.gripper_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{field} must be a positive number, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.home_gripper) {
            return bad(format!(
                "home_gripper must be within 0..=1, got {}",
                self.home_gripper
            ));
        }
        if let Some(c) = &self.contact {
            for (field, v) in [
                ("contact.tool_radius_mm", c.tool_radius_mm),
                ("contact.stiffness_n_per_mm", c.stiffness_n_per_mm),
                ("contact.max_force_n", c.max_force_n),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(format!("{field} must be a positive number, got {v}"));
                }
            }
        }
        for (i, j) in self.joints.iter().enumerate() {
            let at = format!("joints[{i}] ({})", j.name);
            if !(j.min_deg.is_finite() && j.max_deg.is_finite() && j.min_deg < j.max_deg) {
                return bad(format!("{at}: min_deg must be < max_deg"));
            }
            if !(j.max_vel_deg_s.is_finite() && j.max_vel_deg_s > 0.0) {
                return bad(format!("{at}: max_vel_deg_s must be > 0"));
            }
            if !(j.max_acc_deg_s2.is_finite() && j.max_acc_deg_s2 > 0.0) {
                return bad(format!("{at}: max_acc_deg_s2 must be > 0"));
            }
            let h = self.home_deg[i];
            if !(j.min_deg..=j.max_deg).contains(&h) {
                return bad(format!(
                    "home_deg[{i}] = {h} is outside {at} range {}..={}",
                    j.min_deg, j.max_deg
                ));
            }
        }
        Ok(())
    }

    /// The model's view, in SI units.
    pub fn plant(&self) -> Plant {
        let joints = std::array::from_fn(|i| {
            let j = &self.joints[i];
            JointLimits {
                min: j.min_deg.to_radians(),
                max: j.max_deg.to_radians(),
                max_vel: j.max_vel_deg_s.to_radians(),
                max_acc: j.max_acc_deg_s2.to_radians(),
            }
        });
        Plant {
            joints,
            home: self.home_deg.map(f64::to_radians),
            home_gripper: self.home_gripper,
            watchdog: std::time::Duration::from_millis(self.watchdog_ms),
            valve_tau: self.valve_time_constant_ms / 1000.0,
            position_gain: self.position_gain,
            brake_decel_scale: self.brake_decel_scale,
            gripper_speed: self.gripper_speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../../config/sim-titan.toml");

    #[test]
    fn shipped_config_parses() {
        let cfg = TitanConfig::parse(SHIPPED).unwrap();
        assert_eq!(cfg.watchdog_ms, 50);
        assert_eq!(cfg.joints[1].name, "shoulder");
        let plant = cfg.plant();
        assert!((plant.home[2] + 90f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn missing_field_is_named() {
        let text = SHIPPED.replacen("max_vel_deg_s = 60.0\n", "", 1);
        let err = TitanConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("max_vel_deg_s"), "{err}");
    }

    #[test]
    fn unknown_field_is_named() {
        let text = format!("bogus_knob = 3\n{SHIPPED}");
        let err = TitanConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("bogus_knob"), "{err}");
    }

    #[test]
    fn invalid_value_is_named() {
        let text = SHIPPED.replacen("max_acc_deg_s2 = 250.0", "max_acc_deg_s2 = -1.0", 1);
        let err = TitanConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("joints[2] (elbow): max_acc_deg_s2"), "{err}");

        let text = SHIPPED.replacen("[0.0, 45.0,", "[0.0, 145.0,", 1);
        let err = TitanConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("home_deg[1]"), "{err}");
    }

    #[test]
    fn defaults_apply() {
        let text = SHIPPED.replacen("watchdog_ms = 50\n", "", 1);
        assert_eq!(TitanConfig::parse(&text).unwrap().watchdog_ms, 50);
    }
}
