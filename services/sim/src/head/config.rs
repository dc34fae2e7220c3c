//! Configuration of the simulated sensor head (`config/sim-head.toml`).
//!
//! It names the PTU and LRF configs (their own files, as for `hmctr-sim ptu` / `lrf`), the
//! nominal head geometry (`config/sensor-head.toml`, what the host believes) and, in
//! `[truth]`, how the simulated head really differs from it. Relative paths are taken from
//! the file's directory. Degrees and millimetres in the file, SI out.

use std::path::{Path, PathBuf};

use hmctr_head_frames::HeadGeometry;
use hmctr_scene::Scene;
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::lrf::LrfConfig;
use crate::ptu::PtuConfig;

/// Largest LRF offset or mount turn the truth may have, degrees: beyond it the "nominal"
/// geometry would not be nominal any more.
const MAX_ERROR_DEG: f64 = 10.0;
/// Largest mount shift, mm.
const MAX_SHIFT_MM: f64 = 200.0;

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    ptu: PathBuf,
    lrf: PathBuf,
    geometry: PathBuf,
    #[serde(default)]
    scene: Option<PathBuf>,
    truth: TruthConfig,
    #[serde(default)]
    camera: CameraConfig,
}

/// The simulated Bumblebee's rendering (`[camera]`; every key optional).
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Render threads (0: one per core). One leaves the other core to the servo.
    pub threads: usize,
    /// Sensor noise, grey levels (standard deviation).
    pub noise_sd: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            threads: 1,
            noise_sd: hmctr_stereo::SimConfig::default().noise_sd,
        }
    }
}

impl CameraConfig {
    /// The renderer's settings: the calibrated Bumblebee with these.
    pub fn sim_config(&self) -> hmctr_stereo::SimConfig {
        hmctr_stereo::SimConfig {
            threads: self.threads,
            noise_sd: self.noise_sd,
            ..Default::default()
        }
    }
}

/// How the simulated head differs from the nominal geometry.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TruthConfig {
    pub lrf_pan_offset_deg: f64,
    pub lrf_tilt_offset_deg: f64,
    /// True mount = nominal shifted by this (world frame)…
    pub mount_shift_mm: [f64; 3],
    /// … and turned by this rotation vector (world x, y, z; degrees) about the SH origin.
    pub mount_turn_deg: [f64; 3],
}

/// Whole file, validated; paths resolved.
#[derive(Debug, Clone)]
pub struct HeadConfig {
    pub ptu: PtuConfig,
    pub lrf: LrfConfig,
    /// What the host believes (the nominal geometry file).
    pub nominal: HeadGeometry,
    /// The scene the beam is cast into (the LRF config's, unless `scene` replaces it).
    pub scene_path: PathBuf,
    pub truth: TruthConfig,
    pub camera: CameraConfig,
}

/// Why the config could not be used; the message names the file and the field (or the
/// file it names that could not be used).
#[derive(Debug, thiserror::Error)]
pub enum HeadConfigError {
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
    /// A `[truth]` value (`field`, with its index for an array) beyond ±`max`.
    #[error("{}: [truth] {field} must be within ±{max}, got {value}", path.display())]
    Truth {
        path: PathBuf,
        field: String,
        max: f64,
        value: f64,
    },
    #[error("{}: [camera] noise_sd must be a non-negative number of grey levels, got {value}", path.display())]
    Camera { path: PathBuf, value: f64 },
    /// The PTU config the file names (boxed: a config error holds a parser error).
    #[error("{}: ptu: {error}", path.display())]
    Ptu {
        path: PathBuf,
        error: Box<crate::ptu::ConfigError>,
    },
    /// The LRF config the file names (boxed as `Ptu`).
    #[error("{}: lrf: {error}", path.display())]
    Lrf {
        path: PathBuf,
        error: Box<crate::lrf::ConfigError>,
    },
    /// The nominal geometry file the file names.
    #[error("{}: geometry: {error}", path.display())]
    Geometry {
        path: PathBuf,
        error: hmctr_head_frames::ConfigError,
    },
    /// The scene (the scene error names its file).
    #[error(transparent)]
    Scene(#[from] hmctr_scene::SceneError),
}

impl HeadConfig {
    /// Reads the file and the files it names.
    pub fn load(path: &Path) -> Result<Self, HeadConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| HeadConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses `text`, read from `path` (relative paths are taken from its directory).
    pub fn parse(text: &str, path: &Path) -> Result<Self, HeadConfigError> {
        let at = || path.to_path_buf();
        let raw: RawConfig =
            toml::from_str(text).map_err(|error| HeadConfigError::Parse { path: at(), error })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| {
            if p.is_relative() {
                dir.join(p)
            } else {
                p.to_owned()
            }
        };
        if !(raw.camera.noise_sd.is_finite() && raw.camera.noise_sd >= 0.0) {
            return Err(HeadConfigError::Camera {
                path: at(),
                value: raw.camera.noise_sd,
            });
        }
        let t = &raw.truth;
        for (field, v) in [
            ("lrf_pan_offset_deg", t.lrf_pan_offset_deg),
            ("lrf_tilt_offset_deg", t.lrf_tilt_offset_deg),
        ] {
            if !(v.is_finite() && v.abs() <= MAX_ERROR_DEG) {
                return Err(HeadConfigError::Truth {
                    path: at(),
                    field: field.into(),
                    max: MAX_ERROR_DEG,
                    value: v,
                });
            }
        }
        for (field, v, max) in [
            ("mount_shift_mm", t.mount_shift_mm, MAX_SHIFT_MM),
            ("mount_turn_deg", t.mount_turn_deg, MAX_ERROR_DEG),
        ] {
            if let Some((i, x)) = v
                .iter()
                .enumerate()
                .find(|(_, x)| !(x.is_finite() && x.abs() <= max))
            {
                return Err(HeadConfigError::Truth {
                    path: at(),
                    field: format!("{field}[{i}]"),
                    max,
                    value: *x,
                });
            }
        }
        let ptu = PtuConfig::load(&resolve(&raw.ptu)).map_err(|e| HeadConfigError::Ptu {
            path: at(),
            error: Box::new(e),
        })?;
        let lrf = LrfConfig::load(&resolve(&raw.lrf)).map_err(|e| HeadConfigError::Lrf {
            path: at(),
            error: Box::new(e),
        })?;
        let nominal = HeadGeometry::load(resolve(&raw.geometry))
            .map_err(|error| HeadConfigError::Geometry { path: at(), error })?;
        let scene_path = raw.scene.as_deref().map_or(lrf.scene.clone(), resolve);
        Ok(Self {
            ptu,
            lrf,
            nominal,
            scene_path,
            truth: raw.truth,
            camera: raw.camera,
        })
    }

    /// The simulated head's true geometry: the nominal one with the truth applied.
    pub fn true_geometry(&self) -> HeadGeometry {
        let t = &self.truth;
        let mut g = self.nominal.clone();
        g.errors.lrf_pan_offset = t.lrf_pan_offset_deg.to_radians();
        g.errors.lrf_tilt_offset = t.lrf_tilt_offset_deg.to_radians();
        let shift = Vector3::from(t.mount_shift_mm) * 1e-3;
        let turn =
            UnitQuaternion::from_scaled_axis(Vector3::from(t.mount_turn_deg.map(f64::to_radians)));
        g.mount = Isometry3::from_parts(
            (g.mount.translation.vector + shift).into(),
            turn * g.mount.rotation,
        );
        g
    }

    pub fn load_scene(&self) -> Result<Scene, HeadConfigError> {
        Ok(Scene::load(&self.scene_path)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sim-head.toml")
    }

    #[test]
    fn shipped_config_loads_with_the_seeds_tilt_offset() {
        let c = HeadConfig::load(&shipped_path()).unwrap();
        let t = c.true_geometry();
        assert!((t.errors.lrf_tilt_offset.to_degrees() + 2.0).abs() < 1e-12);
        // The truth differs from the nominal mount, but only slightly.
        let d = (t.mount.translation.vector - c.nominal.mount.translation.vector).norm();
        assert!(d > 1e-3 && d < 0.02, "{d}");
        let a = t
            .mount
            .rotation
            .angle_to(&c.nominal.mount.rotation)
            .to_degrees();
        assert!(a > 0.05 && a < 1.0, "{a}");
        assert!(c.load_scene().unwrap().surface("grid-panel").is_some());
    }

    #[test]
    fn errors_name_the_file_and_field() {
        let text = std::fs::read_to_string(shipped_path()).unwrap();
        let bad = text.replacen("lrf_tilt_offset_deg = -2.0", "lrf_tilt_offset_deg = 20", 1);
        let e = HeadConfig::parse(&bad, &shipped_path())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sim-head.toml") && e.contains("lrf_tilt_offset_deg"),
            "{e}"
        );
        let bad = text.replacen("ptu = \"sim-ptu.toml\"", "ptu = \"nope.toml\"", 1);
        let e = HeadConfig::parse(&bad, &shipped_path())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ptu") && e.contains("nope.toml"), "{e}");
        let e = HeadConfig::parse("bogus = 1\n", &shipped_path())
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
    }
}
