//! `config/minimaster.toml`. SI units unless a key names its unit.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use hmctr_runtime::config::{beside, load_toml, ConfigError};

use crate::arm::{Encoder, JointFilter, TwistLimit};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MinimasterConfig {
    /// How often the host polls the master, Hz.
    pub rate_hz: f64,
    /// Master arm model (Titan2 format), relative to this file.
    pub master_model: PathBuf,
    /// Slave arm model: its mount rotation maps master motions into the world.
    pub slave_model: PathBuf,
    /// Slave linear motion per master linear motion.
    pub workspace_scale: f64,
    pub link: LinkConfig,
    pub encoders: EncoderConfig,
    pub filter: FilterConfig,
    /// Gripper opening rate while a band is squeezed, fraction per second.
    pub gripper_rate: f64,
    /// `hmctr/executive/mode` older than this: the executive is gone.
    pub executive_timeout_ms: f64,
    /// How long a stimulus request may wait for the executive's answer.
    pub request_timeout_ms: f64,
    /// The fastest handle twist published, slave scale (m/s, rad/s): within the servo's
    /// `motion.max_linear_speed` / `max_angular_speed`, so no master sample is rejected.
    pub twist_limit: TwistLimit,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    pub device: PathBuf,
    pub baud: u32,
    /// A poll unanswered within this is a missed sample.
    pub reply_timeout_ms: f64,
    /// No valid sample for this long: link unhealthy, twist zero.
    pub timeout_ms: f64,
    pub reconnect_ms: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    pub counts_per_rad: [f64; 6],
    /// Counts at joint angle 0.
    pub zero_counts: [f64; 6],
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterConfig {
    pub deadband_counts: f64,
    /// Low-pass weight of the newest sample, 0.5 … 1 (0.5 = one sample of lag at most).
    pub alpha: f64,
}

/// A value the mini-master's checks refuse; each message names the key and the value given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{key} must be a positive number, got {value}")]
    NotPositive { key: &'static str, value: f64 },
    #[error("encoders.counts_per_rad[{joint}] must be finite and non-zero, got {counts}")]
    CountsPerRad { joint: usize, counts: f64 },
    #[error("filter.alpha must be within 0.5 … 1 (more lag than one sample otherwise), got {0}")]
    FilterAlpha(f64),
    #[error("filter.deadband_counts must be ≥ 0")]
    NegativeDeadband(f64),
}

impl MinimasterConfig {
    /// Reads and checks `path`; the arm models' paths become relative to its directory.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let mut c: Self = load_toml(path)?;
        c.check().map_err(|e| ConfigError::invalid(path, e))?;
        c.master_model = beside(path, &c.master_model);
        c.slave_model = beside(path, &c.slave_model);
        Ok(c)
    }

    /// Each joint's encoder calibration.
    pub fn encoders(&self) -> [Encoder; 6] {
        std::array::from_fn(|i| Encoder {
            counts_per_rad: self.encoders.counts_per_rad[i],
            zero: self.encoders.zero_counts[i],
        })
    }

    /// The joint filter. The deadband is set in counts, so it becomes radians per joint
    /// through that joint's own encoder resolution.
    pub fn joint_filter(&self) -> JointFilter {
        let deadband = std::array::from_fn(|i| {
            self.filter.deadband_counts / self.encoders.counts_per_rad[i].abs()
        });
        JointFilter::new(deadband, self.filter.alpha)
    }

    fn check(&self) -> Result<(), CheckError> {
        let pos = |key: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(CheckError::NotPositive { key, value })
            }
        };
        pos("rate_hz", self.rate_hz)?;
        pos("workspace_scale", self.workspace_scale)?;
        pos("gripper_rate", self.gripper_rate)?;
        pos("executive_timeout_ms", self.executive_timeout_ms)?;
        pos("request_timeout_ms", self.request_timeout_ms)?;
        pos("twist_limit.linear", self.twist_limit.linear)?;
        pos("twist_limit.angular", self.twist_limit.angular)?;
        pos("link.reply_timeout_ms", self.link.reply_timeout_ms)?;
        pos("link.timeout_ms", self.link.timeout_ms)?;
        pos("link.reconnect_ms", self.link.reconnect_ms)?;
        for (i, c) in self.encoders.counts_per_rad.iter().enumerate() {
            if !(c.is_finite() && *c != 0.0) {
                return Err(CheckError::CountsPerRad {
                    joint: i,
                    counts: *c,
                });
            }
        }
        if !(0.5..=1.0).contains(&self.filter.alpha) {
            return Err(CheckError::FilterAlpha(self.filter.alpha));
        }
        if self.filter.deadband_counts.is_nan() || self.filter.deadband_counts < 0.0 {
            return Err(CheckError::NegativeDeadband(self.filter.deadband_counts));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> MinimasterConfig {
        MinimasterConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/minimaster.toml"),
        )
        .unwrap()
    }

    /// The reader's twist bound is what keeps the servo from rejecting operator twists (issue
    /// #17): the shipped one must be within the shipped servo's speed limits.
    #[test]
    fn the_twist_limit_is_within_the_servos_speed_limits() {
        let servo: toml::Value = toml::from_str(
            &std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/servo.toml"),
            )
            .unwrap(),
        )
        .unwrap();
        let limit = |k: &str| servo["motion"][k].as_float().unwrap();
        let ours = shipped().twist_limit;
        assert!(ours.linear <= limit("max_linear_speed"), "{ours:?}");
        assert!(ours.angular <= limit("max_angular_speed"), "{ours:?}");
    }

    #[test]
    fn each_joint_s_deadband_follows_its_own_encoder() {
        // Joint 0 has a finer encoder than the rest. The deadband (in counts) must still hold
        // ±1-count dither on every joint: taking joint 0's resolution for all six (the old
        // wiring) made the others' deadband a third of a count, and their dither leaked.
        let mut cfg = shipped();
        cfg.filter.deadband_counts = 1.5;
        cfg.encoders.counts_per_rad = [3000.0, 651.9, 651.9, 651.9, 651.9, -651.9];
        let mut f = cfg.joint_filter();
        let base = [0.3; 6];
        f.step(&base);
        for k in 0..20 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let raw: [f64; 6] =
                std::array::from_fn(|i| base[i] + sign / cfg.encoders.counts_per_rad[i].abs());
            assert_eq!(
                f.step(&raw),
                base,
                "±1 count on any joint must not move the output"
            );
        }
        // Two counts on joint 3 do get through (half a count beyond the deadband).
        let mut raw = base;
        raw[3] += 2.0 / 651.9;
        assert!(f.step(&raw)[3] > base[3]);
        let enc = cfg.encoders();
        assert_eq!(enc[5].counts_per_rad, -651.9);
        assert_eq!(enc[0].zero, cfg.encoders.zero_counts[0]);
    }
}
