//! The service's config file (`config/sensor-head-service.toml`): devices, geometry, state
//! directory, stereo backend, calibration targets. Units are in the key names (ms, deg, m at
//! this boundary); [`ServiceConfig`] holds SI.

use std::path::{Path, PathBuf};
use std::time::Duration;

use hmctr_head_frames::{Calibration, HeadGeometry};
use hmctr_runtime::config::ConfigError;
use serde::Deserialize;

/// A value [`ServiceConfig::parse`] refuses; the message names the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckError {
    #[error("{key} must be a positive number, got {value}")]
    NotPositive { key: &'static str, value: f64 },
    #[error("{0} must be > 0")]
    ZeroBaud(&'static str),
    #[error("stereo.directory is needed with source = \"files\"")]
    NoStereoDirectory,
    #[error("stereo.device is needed with source = \"stream\"")]
    NoStereoDevice,
    /// `stereo.source` is neither "stream" nor "files": what it is.
    #[error("stereo.source must be \"stream\" or \"files\", got {0:?}")]
    StereoSource(String),
    #[error("stereo.idle_rate_hz must be between 0 and frame_rate_hz, got {0}")]
    IdleRate(f64),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    state_dir: PathBuf,
    geometry: PathBuf,
    scene: PathBuf,
    ptu: RawPtu,
    lrf: RawLrf,
    stereo: RawStereo,
    calibration: CalibrationConfig,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPtu {
    device: PathBuf,
    baud: u32,
    reply_timeout_ms: f64,
    poll_ms: f64,
    speed_deg_s: f64,
    move_timeout_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLrf {
    device: PathBuf,
    baud: u32,
    sample_interval_ms: f64,
    max_range_m: f64,
    /// No sample for this long: the LRF is unhealthy.
    silence_ms: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStereo {
    /// "stream" (a camera process's socket at `device`) or "files" (PGM pairs in
    /// `directory`).
    source: String,
    #[serde(default)]
    device: Option<PathBuf>,
    #[serde(default)]
    directory: Option<PathBuf>,
    frame_rate_hz: f64,
    /// Pairs per second while nobody subscribes (0: none).
    #[serde(default)]
    idle_rate_hz: f64,
    /// Longest wait for one pair, ms.
    #[serde(default = "default_capture_timeout_ms")]
    capture_timeout_ms: f64,
}

fn default_capture_timeout_ms() -> f64 {
    2000.0
}

/// Which surfaces of the scene the calibration procedure may use.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// The grid panel (a `panel` surface): spots on its face and its four edges.
    pub panel: String,
    /// Plane surfaces of the room, for spots spread widely in pan and tilt.
    pub planes: Vec<String>,
}

/// Where the stereo pairs come from.
#[derive(Debug, Clone, PartialEq)]
pub enum StereoBackend {
    /// A camera process behind a socket ([`hmctr_stereo::StreamCamera`]): the simulated
    /// head's, or a site's frame-grabber adapter.
    Stream { device: PathBuf, timeout: Duration },
    /// Play back the PGM pairs of a directory ([`hmctr_stereo::FileSource`]), looping.
    Files(PathBuf),
}

/// When pairs are taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureRate {
    /// Between pairs while someone subscribes.
    pub interval: Duration,
    /// Between pairs while nobody does; `None`: no pairs.
    pub idle_interval: Option<Duration>,
}

/// The PTU link.
#[derive(Debug, Clone, PartialEq)]
pub struct PtuConfig {
    pub device: PathBuf,
    pub baud: u32,
    pub reply_timeout: Duration,
    /// How often the position is read while nothing else asks for it.
    pub poll: Duration,
    /// Target speed of both axes, rad/s (set at every connect).
    pub speed: f64,
    /// Longest a pointing may take.
    pub move_timeout: Duration,
}

/// The LRF link.
#[derive(Debug, Clone, PartialEq)]
pub struct LrfConfig {
    pub device: PathBuf,
    pub baud: u32,
    pub sample_interval: Duration,
    pub max_range: f64,
    pub silence: Duration,
}

/// The whole config, validated, paths resolved against the file's directory.
#[derive(Debug, Clone, PartialEq)]
pub struct ServiceConfig {
    /// Calibration file and model files live here.
    pub state_dir: PathBuf,
    /// The nominal head geometry (`config/sensor-head.toml`).
    pub geometry: PathBuf,
    /// The scene: the calibration's known surfaces.
    pub scene: PathBuf,
    pub ptu: PtuConfig,
    pub lrf: LrfConfig,
    pub stereo: StereoBackend,
    pub capture: CaptureRate,
    pub calibration: CalibrationConfig,
}

/// The head's geometry at start: the nominal file, and the calibration from the state
/// directory when there is one.
#[derive(Debug, Clone)]
pub struct StartGeometry {
    pub nominal: HeadGeometry,
    pub calibration: Option<Calibration>,
}

impl StartGeometry {
    /// What the head points with: the nominal geometry, calibrated if a calibration exists.
    pub fn current(&self) -> HeadGeometry {
        self.calibration
            .as_ref()
            .map_or(self.nominal.clone(), |c| self.nominal.calibrated(c))
    }
}

impl ServiceConfig {
    /// Loads the nominal geometry and the calibration file. A calibration file that is there
    /// but bad stops the start: a silently nominal head would put every spot centimetres off.
    pub fn start_geometry(&self) -> Result<StartGeometry, hmctr_head_frames::ConfigError> {
        let nominal = HeadGeometry::load(&self.geometry)?;
        let file = self.calibration_file();
        let calibration = if file.exists() {
            let c = Calibration::load(&file)?;
            tracing::info!(
                "calibration {}: LRF pan offset {:.3} deg, tilt offset {:.3} deg",
                file.display(),
                c.lrf_pan_offset.to_degrees(),
                c.lrf_tilt_offset.to_degrees()
            );
            Some(c)
        } else {
            tracing::warn!(
                "no calibration file {}: using the nominal geometry",
                file.display()
            );
            None
        };
        Ok(StartGeometry {
            nominal,
            calibration,
        })
    }

    /// The calibration file in the state directory.
    pub fn calibration_file(&self) -> PathBuf {
        self.state_dir.join("calibration.toml")
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses `text` read from `path`; errors name the file and the field (and, for syntax
    /// and type errors, the line).
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let invalid = |e: CheckError| ConfigError::invalid(path, e);
        let raw: RawConfig = toml::from_str(text).map_err(|e| ConfigError::invalid(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let resolve = |p: &Path| {
            if p.is_relative() {
                dir.join(p)
            } else {
                p.to_owned()
            }
        };
        let positive = |key: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(value)
            } else {
                Err(invalid(CheckError::NotPositive { key, value }))
            }
        };
        let ms =
            |key: &'static str, v: f64| positive(key, v).map(|v| Duration::from_secs_f64(v / 1e3));
        for (key, baud) in [("ptu.baud", raw.ptu.baud), ("lrf.baud", raw.lrf.baud)] {
            if baud == 0 {
                return Err(invalid(CheckError::ZeroBaud(key)));
            }
        }
        let stereo = match raw.stereo.source.as_str() {
            "stream" => StereoBackend::Stream {
                device: resolve(
                    raw.stereo
                        .device
                        .as_deref()
                        .ok_or_else(|| invalid(CheckError::NoStereoDevice))?,
                ),
                timeout: ms("stereo.capture_timeout_ms", raw.stereo.capture_timeout_ms)?,
            },
            "files" => StereoBackend::Files(resolve(
                raw.stereo
                    .directory
                    .as_deref()
                    .ok_or_else(|| invalid(CheckError::NoStereoDirectory))?,
            )),
            other => return Err(invalid(CheckError::StereoSource(other.to_string()))),
        };
        let frame_rate = positive("stereo.frame_rate_hz", raw.stereo.frame_rate_hz)?;
        let idle = raw.stereo.idle_rate_hz;
        if !(idle.is_finite() && (0.0..=frame_rate).contains(&idle)) {
            return Err(invalid(CheckError::IdleRate(idle)));
        }
        Ok(Self {
            state_dir: resolve(&raw.state_dir),
            geometry: resolve(&raw.geometry),
            scene: resolve(&raw.scene),
            ptu: PtuConfig {
                device: resolve(&raw.ptu.device),
                baud: raw.ptu.baud,
                reply_timeout: ms("ptu.reply_timeout_ms", raw.ptu.reply_timeout_ms)?,
                poll: ms("ptu.poll_ms", raw.ptu.poll_ms)?,
                speed: positive("ptu.speed_deg_s", raw.ptu.speed_deg_s)?.to_radians(),
                move_timeout: Duration::from_secs_f64(positive(
                    "ptu.move_timeout_s",
                    raw.ptu.move_timeout_s,
                )?),
            },
            lrf: LrfConfig {
                device: resolve(&raw.lrf.device),
                baud: raw.lrf.baud,
                sample_interval: ms("lrf.sample_interval_ms", raw.lrf.sample_interval_ms)?,
                max_range: positive("lrf.max_range_m", raw.lrf.max_range_m)?,
                silence: ms("lrf.silence_ms", raw.lrf.silence_ms)?,
            },
            stereo,
            capture: CaptureRate {
                interval: Duration::from_secs_f64(1.0 / frame_rate),
                idle_interval: (idle > 0.0).then(|| Duration::from_secs_f64(1.0 / idle)),
            },
            calibration: raw.calibration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/sensor-head-service.toml")
    }

    #[test]
    fn shipped_config_parses() {
        let c = ServiceConfig::load(&shipped()).unwrap();
        assert!(c.geometry.ends_with("sensor-head.toml") && c.geometry.exists());
        assert!(c.scene.exists());
        assert!(c.capture.interval >= Duration::from_millis(200));
        // An idle lab takes no pairs.
        assert_eq!(c.capture.idle_interval, None);
        assert_eq!(c.calibration.panel, "grid-panel");
    }

    #[test]
    fn errors_name_the_file_and_field() {
        let text = std::fs::read_to_string(shipped()).unwrap();
        let e = ServiceConfig::parse(&text.replace("poll_ms = 40", "poll_ms = -1"), &shipped())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sensor-head-service.toml") && e.contains("ptu.poll_ms"),
            "{e}"
        );
        let e = ServiceConfig::parse(
            &text.replace("source = \"stream\"", "source = \"cam\""),
            &shipped(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("stereo.source"), "{e}");
        let e = ServiceConfig::parse(
            &text.replace("idle_rate_hz = 0", "idle_rate_hz = 9"),
            &shipped(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("stereo.idle_rate_hz"), "{e}");
        let e = ServiceConfig::parse(&format!("{text}\nbogus = 1\n"), &shipped())
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
    }
}
