//! Configuration of the simulated AccuRange 4000 (`config/sim-lrf.toml`): the file's mm,
//! inches, feet and degrees become the model's SI numbers ([`LrfParams`]) here.

use std::path::{Path, PathBuf};

use hmctr_scene::Scene;
use nalgebra::{Point3, Unit, Vector3};
use serde::Deserialize;

use super::model::LrfParams;

const MM: f64 = 1e-3;
const INCH: f64 = 0.0254;
const FOOT: f64 = 12.0 * INCH;

/// §4.1.3: "an accuracy of 0.1 inch" — the calibration bias must stay within it.
pub const ACCURACY_IN: f64 = 0.1;
/// An ASCII inch reading has at most three integer digits (`[DD]D.DD`).
const MAX_USEFUL_RANGE_FT: f64 = 999.99 / 12.0;

/// Whole file.
#[derive(Clone, Debug, PartialEq)]
pub struct LrfConfig {
    /// The scene file, resolved against the config file's directory.
    pub scene: PathBuf,
    pub baud: u32,
    pub beam: BeamConfig,
    pub sensor: SensorConfig,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    scene: PathBuf,
    #[serde(default = "default_baud")]
    baud: u32,
    beam: BeamConfig,
    sensor: SensorConfig,
}

/// The standalone beam pose, world frame.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BeamConfig {
    pub origin_mm: [f64; 3],
    /// Any length; normalised.
    pub direction: [f64; 3],
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SensorConfig {
    pub useful_range_ft: f64,
    pub calibration_bias_in: f64,
    pub repeatability_in: f64,
    pub exit_diameter_mm: f64,
    pub divergence_mrad: f64,
    pub spot_rays: usize,
    pub max_incidence_deg: f64,
    pub min_return_fraction: f64,
    #[serde(default)]
    pub seed: Option<u64>,
}

fn default_baud() -> u32 {
    9600
}

/// Why a config could not be loaded; the message names the file and the field (and, for
/// syntax and type errors, the line).
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not TOML, or not this schema; toml's message names the field and shows the line.
    #[error("{}: {error}", path.display())]
    Parse {
        path: PathBuf,
        error: toml::de::Error,
    },
    #[error("{}: {problem}", path.display())]
    Invalid { path: PathBuf, problem: Invalid },
    /// The scene the file names (the scene error names its file).
    #[error(transparent)]
    Scene(#[from] hmctr_scene::SceneError),
}

/// A value [`LrfConfig`]'s checks refuse, by `[table] field`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Invalid {
    #[error("baud must be > 0")]
    Baud,
    #[error("[beam] origin_mm must be finite")]
    BeamOrigin,
    #[error("[beam] direction must be a finite, non-zero vector")]
    BeamDirection,
    #[error(
        "[sensor] useful_range_ft must be within (0, {MAX_USEFUL_RANGE_FT:.2}] (three integer \
         digits of inches), got {0}"
    )]
    UsefulRange(f64),
    #[error(
        "[sensor] calibration_bias_in must be within ±{ACCURACY_IN} in (the seed's accuracy, \
         §4.1.3), got {0}"
    )]
    CalibrationBias(f64),
    #[error("[sensor] {field} must be ≥ 0, got {value}")]
    Negative { field: &'static str, value: f64 },
    #[error("[sensor] spot_rays must be within 1 ..= 1024, got {0}")]
    SpotRays(usize),
    #[error("[sensor] max_incidence_deg must be within (0, 90], got {0}")]
    MaxIncidence(f64),
    #[error("[sensor] min_return_fraction must be within (0, 1], got {0}")]
    MinReturnFraction(f64),
}

impl LrfConfig {
    /// Read, parse and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate `text`, read from `path` (named in errors; a relative scene path
    /// is taken from its directory).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let raw: RawConfig = toml::from_str(text).map_err(|error| ConfigError::Parse {
            path: path.to_path_buf(),
            error,
        })?;
        let scene = match path.parent() {
            Some(dir) if raw.scene.is_relative() => dir.join(&raw.scene),
            _ => raw.scene.clone(),
        };
        let cfg = LrfConfig {
            scene,
            baud: raw.baud,
            beam: raw.beam,
            sensor: raw.sensor,
        };
        cfg.validate().map_err(|problem| ConfigError::Invalid {
            path: path.to_path_buf(),
            problem,
        })?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), Invalid> {
        let s = &self.sensor;
        if self.baud == 0 {
            return Err(Invalid::Baud);
        }
        if !self.beam.origin_mm.iter().all(|v| v.is_finite()) {
            return Err(Invalid::BeamOrigin);
        }
        if self.beam_direction().is_none() {
            return Err(Invalid::BeamDirection);
        }
        if !(s.useful_range_ft > 0.0 && s.useful_range_ft <= MAX_USEFUL_RANGE_FT) {
            return Err(Invalid::UsefulRange(s.useful_range_ft));
        }
        if s.calibration_bias_in.is_nan() || s.calibration_bias_in.abs() > ACCURACY_IN {
            return Err(Invalid::CalibrationBias(s.calibration_bias_in));
        }
        for (field, v) in [
            ("repeatability_in", s.repeatability_in),
            ("exit_diameter_mm", s.exit_diameter_mm),
            ("divergence_mrad", s.divergence_mrad),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Invalid::Negative { field, value: v });
            }
        }
        if !(1..=1024).contains(&s.spot_rays) {
            return Err(Invalid::SpotRays(s.spot_rays));
        }
        if !(s.max_incidence_deg > 0.0 && s.max_incidence_deg <= 90.0) {
            return Err(Invalid::MaxIncidence(s.max_incidence_deg));
        }
        if !(s.min_return_fraction > 0.0 && s.min_return_fraction <= 1.0) {
            return Err(Invalid::MinReturnFraction(s.min_return_fraction));
        }
        Ok(())
    }

    /// The standalone beam origin, m.
    pub fn beam_origin(&self) -> Point3<f64> {
        Point3::from(self.beam.origin_mm.map(|v| v * MM))
    }

    /// The standalone beam direction (None if it is not a usable vector).
    pub fn beam_direction(&self) -> Option<Unit<Vector3<f64>>> {
        let d = Vector3::from(self.beam.direction);
        if !d.iter().all(|v| v.is_finite()) {
            return None;
        }
        Unit::try_new(d, 1e-12)
    }

    /// The model's numbers, SI.
    pub fn params(&self) -> LrfParams {
        let s = &self.sensor;
        LrfParams {
            useful_range: s.useful_range_ft * FOOT,
            bias: s.calibration_bias_in * INCH,
            repeatability: s.repeatability_in * INCH,
            exit_diameter: s.exit_diameter_mm * MM,
            divergence: s.divergence_mrad * 1e-3,
            spot_rays: s.spot_rays,
            max_incidence: s.max_incidence_deg.to_radians(),
            min_return_fraction: s.min_return_fraction,
            baud: self.baud,
            seed: s.seed,
        }
    }

    /// The scene named in the file.
    pub fn load_scene(&self) -> Result<Scene, ConfigError> {
        Ok(Scene::load(&self.scene)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SHIPPED: &str = include_str!("../../../../config/sim-lrf.toml");

    fn shipped_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim-lrf.toml")
    }

    fn parse(text: &str) -> Result<LrfConfig, ConfigError> {
        LrfConfig::parse(text, &shipped_path())
    }

    #[test]
    fn shipped_config_parses_and_its_scene_loads() {
        let cfg = LrfConfig::load(&shipped_path()).unwrap();
        assert_eq!(cfg.baud, 9600);
        let p = cfg.params();
        assert!((p.useful_range - 15.24).abs() < 1e-9, "50 ft");
        assert!((p.repeatability - 0.000508).abs() < 1e-12, "0.02 in");
        // Figure 40: the spot is almost 1 inch across at 2.3 m.
        let d = p.spot_diameter(2.3);
        assert!(d > 0.9 * INCH && d <= 1.0 * INCH, "{d}");
        let scene = cfg.load_scene().unwrap();
        assert!(scene.surface("grid-panel").is_some());
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let text = SHIPPED.replacen("repeatability_in = 0.02\n", "", 1);
        let e = parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("sim-lrf.toml") && e.contains("repeatability_in"),
            "{e}"
        );

        let text = format!("bogus_knob = 3\n{SHIPPED}");
        let e = parse(&text).unwrap_err().to_string();
        assert!(e.contains("bogus_knob"), "{e}");

        let text = SHIPPED.replacen("calibration_bias_in = 0.04", "calibration_bias_in = 0.2", 1);
        let e = parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("calibration_bias_in") && e.contains("0.1"),
            "{e}"
        );

        let text = SHIPPED.replacen("direction = [1, 0, 0]", "direction = [0, 0, 0]", 1);
        let e = parse(&text).unwrap_err().to_string();
        assert!(e.contains("[beam] direction"), "{e}");

        let text = SHIPPED.replacen("spot_rays = 16", "spot_rays = 0", 1);
        assert!(parse(&text).unwrap_err().to_string().contains("spot_rays"));

        let text = SHIPPED.replacen("useful_range_ft = 50", "useful_range_ft = 100", 1);
        assert!(parse(&text)
            .unwrap_err()
            .to_string()
            .contains("useful_range_ft"));
    }

    #[test]
    fn relative_scene_is_taken_from_the_config_directory() {
        let cfg = LrfConfig::parse(SHIPPED, Path::new("/etc/hmctr/sim-lrf.toml")).unwrap();
        assert_eq!(cfg.scene, Path::new("/etc/hmctr/scene/mockup.toml"));
        let e = cfg.load_scene().unwrap_err().to_string();
        assert!(e.contains("/etc/hmctr/scene/mockup.toml"), "{e}");
    }
}
