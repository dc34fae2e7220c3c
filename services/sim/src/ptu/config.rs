//! Configuration of the simulated PTU-46-70 (`config/sim-ptu.toml`).
//!
//! Angles in degrees in the file; the model works in the unit's own positions (what the wire
//! carries), converted here with each axis's resolution.

use std::path::Path;

use serde::Deserialize;

use super::model::{AxisParams, PtuParams};

/// Whole file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PtuConfig {
    /// Duration of the self-calibration sweep of `R`, ms.
    pub reset_time_ms: u64,
    /// Echo at power-up.
    pub echo: bool,
    /// Feedback at power-up: "terse" or "verbose".
    pub feedback: String,
    pub pan: AxisConfig,
    pub tilt: AxisConfig,
}

/// One axis.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AxisConfig {
    /// Arc-seconds per position, what `PR`/`TR` answer.
    pub resolution_arcsec: f64,
    /// Position limits (`PN`/`PX`), degrees; 0 must lie between them (reset returns there).
    pub min_deg: f64,
    pub max_deg: f64,
    /// Power-up target speed (`PS`), deg/s.
    pub speed_deg_s: f64,
    /// Power-up base speed (`PB`), deg/s.
    pub base_speed_deg_s: f64,
    /// Power-up acceleration (`PA`), deg/s².
    pub accel_deg_s2: f64,
    /// Hardware speed range: `PL` and `PU` at power-up and the bounds they may be set to.
    pub min_speed_deg_s: f64,
    pub max_speed_deg_s: f64,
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
    /// A value the checks refuse; the message names the field (and, from a file, the file).
    #[error("invalid sim-ptu config: {0}")]
    Invalid(String),
}

impl PtuConfig {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Io(name.clone(), e))?;
        Self::parse(&text).map_err(|e| match e {
            ConfigError::Parse(_, e) => ConfigError::Parse(name, e),
            ConfigError::Invalid(msg) => ConfigError::Invalid(format!("{name}: {msg}")),
            other => other,
        })
    }

    /// Parse and validate TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let cfg: PtuConfig =
            toml::from_str(text).map_err(|e| ConfigError::Parse("<config>".into(), e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let bad = |msg: String| Err(ConfigError::Invalid(msg));
        if !(1..=600_000).contains(&self.reset_time_ms) {
            return bad(format!(
                "reset_time_ms must be within 1..=600000, got {}",
                self.reset_time_ms
            ));
        }
        if !matches!(self.feedback.as_str(), "terse" | "verbose") {
            return bad(format!(
                "feedback must be \"terse\" or \"verbose\", got {:?}",
                self.feedback
            ));
        }
        for (name, a) in [("pan", &self.pan), ("tilt", &self.tilt)] {
            let field = |f: &str| format!("{name}.{f}");
            for (f, v) in [
                ("resolution_arcsec", a.resolution_arcsec),
                ("speed_deg_s", a.speed_deg_s),
                ("accel_deg_s2", a.accel_deg_s2),
                ("min_speed_deg_s", a.min_speed_deg_s),
                ("max_speed_deg_s", a.max_speed_deg_s),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return bad(format!("{} must be a positive number, got {v}", field(f)));
                }
            }
            if !(a.min_deg.is_finite()
                && a.max_deg.is_finite()
                && a.min_deg < 0.0
                && a.max_deg > 0.0)
            {
                return bad(format!(
                    "{} < 0 < {} is required (reset returns to 0), got {} and {}",
                    field("min_deg"),
                    field("max_deg"),
                    a.min_deg,
                    a.max_deg
                ));
            }
            if a.min_speed_deg_s > a.max_speed_deg_s {
                return bad(format!(
                    "{} must not exceed {}",
                    field("min_speed_deg_s"),
                    field("max_speed_deg_s")
                ));
            }
            if !(a.min_speed_deg_s..=a.max_speed_deg_s).contains(&a.speed_deg_s) {
                return bad(format!(
                    "{} = {} is outside min_speed_deg_s..=max_speed_deg_s",
                    field("speed_deg_s"),
                    a.speed_deg_s
                ));
            }
            if !(a.base_speed_deg_s.is_finite()
                && (0.0..=a.max_speed_deg_s).contains(&a.base_speed_deg_s))
            {
                return bad(format!(
                    "{} = {} is outside 0..=max_speed_deg_s",
                    field("base_speed_deg_s"),
                    a.base_speed_deg_s
                ));
            }
            // Whole positions: the wire carries integers.
            let p = a.params();
            if p.min_speed < 1 || p.accel < 1 {
                return bad(format!(
                    "{name}: speeds and acceleration must be at least 1 position/s at {} arc-seconds per position",
                    a.resolution_arcsec
                ));
            }
        }
        Ok(())
    }

    /// The model's view, in positions.
    pub fn params(&self) -> PtuParams {
        PtuParams {
            axes: [self.pan.params(), self.tilt.params()],
            reset_time: self.reset_time_ms as f64 / 1000.0,
            echo: self.echo,
            terse: self.feedback == "terse",
        }
    }
}

impl AxisConfig {
    fn params(&self) -> AxisParams {
        let per_deg = 3600.0 / self.resolution_arcsec;
        let pos = |deg: f64| (deg * per_deg).round() as i32;
        AxisParams {
            resolution_arcsec: self.resolution_arcsec,
            min: pos(self.min_deg),
            max: pos(self.max_deg),
            speed: pos(self.speed_deg_s),
            base_speed: pos(self.base_speed_deg_s),
            accel: pos(self.accel_deg_s2),
            min_speed: pos(self.min_speed_deg_s),
            max_speed: pos(self.max_speed_deg_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub const SHIPPED: &str = include_str!("../../../../config/sim-ptu.toml");

    #[test]
    fn shipped_config_is_the_seed_unit() {
        let cfg = PtuConfig::parse(SHIPPED).unwrap();
        // PTU-46-70: 46.2857 arc-seconds per position (the 46-17.5's 185.1428 / 4).
        assert_eq!(cfg.pan.resolution_arcsec, 46.2857);
        // Seed §4.1.4: pan range 320°.
        assert_eq!(cfg.pan.max_deg - cfg.pan.min_deg, 320.0);
        // Seed §4.1.4: "a tilt of 31 degrees up and 70 degrees down". The same paragraph gives
        // the unit's tilt range as 78° (31 up, 47 down), "altered ... by using a controller
        // command": the simulated unit reports the altered range, 101°, not 78°.
        assert_eq!((cfg.tilt.min_deg, cfg.tilt.max_deg), (-70.0, 31.0));
        assert_ne!(cfg.tilt.max_deg - cfg.tilt.min_deg, 78.0);
        let p = cfg.params();
        assert_eq!(p.axes[1].max, 2411); // 31° / 0.0128571°
        assert_eq!(p.axes[1].min, -5444);
        assert!(p.reset_time > 0.0);
    }

    #[test]
    fn missing_and_unknown_fields_are_named() {
        let text = SHIPPED.replacen("reset_time_ms", "reset_ms", 1);
        let err = PtuConfig::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("reset_ms") || err.contains("reset_time_ms"),
            "{err}"
        );
        let text = format!("bogus_knob = 3\n{SHIPPED}");
        let err = PtuConfig::parse(&text).unwrap_err().to_string();
        assert!(err.contains("bogus_knob"), "{err}");
    }

    #[test]
    fn invalid_values_are_named() {
        let cases = [
            (
                "resolution_arcsec = 46.2857",
                "resolution_arcsec = -1.0",
                "pan.resolution_arcsec",
            ),
            ("feedback = \"verbose\"", "feedback = \"loud\"", "feedback"),
            ("min_deg = -70.0", "min_deg = 5.0", "tilt.min_deg"),
            ("reset_time_ms = 3000", "reset_time_ms = 0", "reset_time_ms"),
        ];
        for (from, to, named) in cases {
            assert!(SHIPPED.contains(from), "{from}");
            let err = PtuConfig::parse(&SHIPPED.replacen(from, to, 1))
                .unwrap_err()
                .to_string();
            assert!(err.contains(named), "{to}: {err}");
        }
    }
}
