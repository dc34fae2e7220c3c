//! Configuration of the simulated mini-master (`config/sim-minimaster.toml`).

use std::path::Path;

use hmctr_master_link::JOINTS;
use serde::Deserialize;

/// Whole file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MiniMasterConfig {
    /// Uniform random noise on every count, ± counts.
    #[serde(default)]
    pub encoder_noise_counts: u32,
    /// Start-up pose, degrees.
    pub home_deg: [f64; JOINTS],
    /// How fast a joint follows the interactive keys, degrees per second: a key moves the
    /// handle a step as a hand would, not in one jump between two polls.
    #[serde(default = "default_key_joint_rate")]
    pub key_joint_rate_deg_s: f64,
    /// Exactly six joints, base to wrist.
    pub joints: Vec<MasterJointConfig>,
}

fn default_key_joint_rate() -> f64 {
    20.0
}

/// One joint of the master.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MasterJointConfig {
    pub name: String,
    /// Encoder resolution; count 0 is joint angle 0.
    pub counts_per_rad: f64,
    /// Mechanical stops of the handle, degrees.
    pub min_deg: f64,
    pub max_deg: f64,
}

/// Why a config could not be loaded. Messages name the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file (named) could not be read.
    #[error("cannot read {0}: {1}")]
    Io(String, std::io::Error),
    /// Not TOML, or not this schema; toml's message names the field and shows the line.
    #[error("{0}: {1}")]
    Parse(String, toml::de::Error),
    /// The file (named) has a value the checks refuse.
    #[error("{0}: {1}")]
    Invalid(String, Invalid),
}

/// A value [`MiniMasterConfig`]'s checks refuse; `joint` is `joints[i] (name)`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Invalid {
    #[error("joints: expected {JOINTS} [[joints]] tables, found {0}")]
    JointCount(usize),
    #[error("key_joint_rate_deg_s must be a positive number, got {0}")]
    KeyJointRate(f64),
    #[error("encoder_noise_counts must be at most 1000, got {0}")]
    EncoderNoise(u32),
    #[error("{joint}: counts_per_rad must be > 0")]
    CountsPerRad { joint: String },
    #[error("{joint}: min_deg must be < max_deg")]
    Range { joint: String },
    /// The counts of the whole range would not fit the wire's i32.
    #[error("{joint}: counts_per_rad too large for the range")]
    CountsOverflow { joint: String },
    #[error("home_deg[{index}] = {home} is outside {joint} range {min}..={max}")]
    Home {
        index: usize,
        home: f64,
        joint: String,
        min: f64,
        max: f64,
    },
}

impl MiniMasterConfig {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io(name.clone(), e))?;
        Self::parse_named(&name, &text)
    }

    /// Parse and validate TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        Self::parse_named("<config>", text)
    }

    fn parse_named(name: &str, text: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(name.into(), e))?;
        cfg.validate()
            .map_err(|msg| ConfigError::Invalid(name.into(), msg))?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), Invalid> {
        if self.joints.len() != JOINTS {
            return Err(Invalid::JointCount(self.joints.len()));
        }
        if self.encoder_noise_counts > 1000 {
            return Err(Invalid::EncoderNoise(self.encoder_noise_counts));
        }
        if !(self.key_joint_rate_deg_s.is_finite() && self.key_joint_rate_deg_s > 0.0) {
            return Err(Invalid::KeyJointRate(self.key_joint_rate_deg_s));
        }
        for (i, j) in self.joints.iter().enumerate() {
            let joint = format!("joints[{i}] ({})", j.name);
            if !(j.counts_per_rad.is_finite() && j.counts_per_rad > 0.0) {
                return Err(Invalid::CountsPerRad { joint });
            }
            if !(j.min_deg.is_finite() && j.max_deg.is_finite() && j.min_deg < j.max_deg) {
                return Err(Invalid::Range { joint });
            }
            // The counts of the whole range must fit the wire's i32.
            let worst = j.min_deg.abs().max(j.max_deg.abs()).to_radians() * j.counts_per_rad;
            if worst > f64::from(i32::MAX) / 2.0 {
                return Err(Invalid::CountsOverflow { joint });
            }
            let h = self.home_deg[i];
            if !(j.min_deg..=j.max_deg).contains(&h) {
                return Err(Invalid::Home {
                    index: i,
                    home: h,
                    joint,
                    min: j.min_deg,
                    max: j.max_deg,
                });
            }
        }
        Ok(())
    }

    /// Joint ranges, degrees.
    pub fn ranges_deg(&self) -> [(f64, f64); JOINTS] {
        std::array::from_fn(|i| (self.joints[i].min_deg, self.joints[i].max_deg))
    }

    pub fn counts_per_rad(&self) -> [f64; JOINTS] {
        std::array::from_fn(|i| self.joints[i].counts_per_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../../config/sim-minimaster.toml");

    #[test]
    fn shipped_config_parses() {
        let cfg = MiniMasterConfig::parse(SHIPPED).unwrap();
        assert_eq!(cfg.home_deg, [0.0, 45.0, -90.0, 45.0, 0.0, 0.0]);
        assert_eq!(cfg.joints[2].name, "elbow");
        assert!((cfg.counts_per_rad()[0] - 4096.0 / std::f64::consts::TAU).abs() < 0.01);
    }

    #[test]
    fn errors_name_the_field() {
        let text = format!("bogus = 1\n{SHIPPED}");
        let err = MiniMasterConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");

        let text = SHIPPED.replacen("counts_per_rad = 651.9", "counts_per_rad = 0.0", 1);
        let err = MiniMasterConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("joints[0] (azimuth): counts_per_rad"), "{err}");

        let text = SHIPPED.replacen("[0.0, 45.0,", "[0.0, 145.0,", 1);
        let err = MiniMasterConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("home_deg[1]"), "{err}");
    }
}
