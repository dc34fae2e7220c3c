//! `config/minimaster.toml`. SI units unless a key names its unit.

use std::path::{Path, PathBuf};

use serde::Deserialize;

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

impl MinimasterConfig {
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut c: Self = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        c.check().map_err(|e| format!("{}: {e}", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        for p in [&mut c.master_model, &mut c.slave_model] {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        }
        Ok(c)
    }

    fn check(&self) -> Result<(), String> {
        let pos = |n: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{n} must be a positive number, got {v}"))
            }
        };
        pos("rate_hz", self.rate_hz)?;
        pos("workspace_scale", self.workspace_scale)?;
        pos("gripper_rate", self.gripper_rate)?;
        pos("executive_timeout_ms", self.executive_timeout_ms)?;
        pos("request_timeout_ms", self.request_timeout_ms)?;
        pos("link.reply_timeout_ms", self.link.reply_timeout_ms)?;
        pos("link.timeout_ms", self.link.timeout_ms)?;
        pos("link.reconnect_ms", self.link.reconnect_ms)?;
        for (i, c) in self.encoders.counts_per_rad.iter().enumerate() {
            if !(c.is_finite() && *c != 0.0) {
                return Err(format!(
                    "encoders.counts_per_rad[{i}] must be finite and non-zero, got {c}"
                ));
            }
        }
        if !(0.5..=1.0).contains(&self.filter.alpha) {
            return Err(format!(
                "filter.alpha must be within 0.5 … 1 (more lag than one sample otherwise), got {}",
                self.filter.alpha
            ));
        }
        if self.filter.deadband_counts.is_nan() || self.filter.deadband_counts < 0.0 {
            return Err("filter.deadband_counts must be ≥ 0".into());
        }
        Ok(())
    }
}
