//! `config/autoscan.toml`: the library cache, the worker threads, the stereo depths, the
//! fusion volume and its memory cap, the scan's waits and what recognition looks for.

use std::path::{Path, PathBuf};
use std::time::Duration;

use hmctr_autoscan::{Entry, RecogniserConfig};
use hmctr_parts::{NominalSize, PartKind};
use hmctr_runtime::config::{beside, load_toml, ConfigError};
use hmctr_stereo::StereoRig;
use hmctr_stereo_range::SgmConfig;
use hmctr_surface::FusionConfig;
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    state_dir: PathBuf,
    threads: usize,
    stereo: RawStereo,
    fusion: RawFusion,
    scan: RawScan,
    recognition: RawRecognition,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStereo {
    near_m: f64,
    far_m: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFusion {
    voxel_mm: f32,
    truncation_mm: f32,
    max_volume_mb: usize,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScan {
    settle_ms: u64,
    pair_timeout_s: f64,
    point_timeout_s: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRecognition {
    kinds: Vec<String>,
    sizes: Vec<f64>,
    max_continuation: f64,
}

/// The whole config, checked, SI.
#[derive(Debug, Clone)]
pub struct AutoscanConfig {
    /// The library cache.
    pub state_dir: PathBuf,
    pub threads: usize,
    pub sgm: SgmConfig,
    pub fusion: FusionConfig,
    pub recogniser: RecogniserConfig,
    /// What a scan looks for when the request names nothing.
    pub entries: Vec<Entry>,
    pub settle: Duration,
    pub pair_timeout: Duration,
    pub point_timeout: Duration,
}

impl AutoscanConfig {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let raw: Raw = load_toml(path)?;
        let bad = |what: String| ConfigError::invalid(path, what);
        if raw.threads == 0 || raw.threads > 64 {
            return Err(bad(format!("threads must be 1 … 64, got {}", raw.threads)));
        }
        let rig = StereoRig::bumblebee();
        let sgm = SgmConfig {
            threads: raw.threads,
            ..SgmConfig::for_depths(&rig, raw.stereo.near_m, raw.stereo.far_m)
                .map_err(|e| bad(format!("[stereo] {e}")))?
        };
        let f = &raw.fusion;
        if !(f.voxel_mm.is_finite() && f.voxel_mm > 0.0 && f.truncation_mm.is_finite()) {
            return Err(bad(format!(
                "[fusion] voxel_mm and truncation_mm must be positive, got {} and {}",
                f.voxel_mm, f.truncation_mm
            )));
        }
        let fusion = FusionConfig {
            voxel_m: f.voxel_mm * 1e-3,
            truncation_m: f.truncation_mm * 1e-3,
            max_bytes: f.max_volume_mb << 20,
        };
        // The volume checks the rest (band against voxel, a cap of at least one block).
        hmctr_surface::TsdfVolume::new(fusion).map_err(|e| bad(format!("[fusion] {e}")))?;
        let mut entries = Vec::new();
        for k in &raw.recognition.kinds {
            let kind = PartKind::parse(k).map_err(|e| bad(format!("[recognition] kinds: {e}")))?;
            for &s in &raw.recognition.sizes {
                let size = NominalSize::from_inches(s)
                    .map_err(|e| bad(format!("[recognition] sizes: {e}")))?;
                entries.push(Entry { kind, size });
            }
        }
        let c = raw.recognition.max_continuation;
        if !(0.0..=1.0).contains(&c) {
            return Err(bad(format!(
                "[recognition] max_continuation must be 0 … 1, got {c}"
            )));
        }
        let secs = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(Duration::from_secs_f64(v))
            } else {
                Err(bad(format!(
                    "[scan] {key} must be a positive number, got {v}"
                )))
            }
        };
        Ok(Self {
            state_dir: beside(path, &raw.state_dir),
            threads: raw.threads,
            sgm,
            fusion,
            recogniser: RecogniserConfig {
                max_continuation: c,
                ..RecogniserConfig::with_threads(fusion, raw.threads)
            },
            entries,
            settle: Duration::from_millis(raw.scan.settle_ms),
            pair_timeout: secs("pair_timeout_s", raw.scan.pair_timeout_s)?,
            point_timeout: secs("point_timeout_s", raw.scan.point_timeout_s)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/autoscan.toml")
    }

    #[test]
    fn shipped_config_loads() {
        let c = AutoscanConfig::load(&shipped()).unwrap();
        assert_eq!(c.entries.len(), 12);
        assert_eq!(c.fusion.max_bytes, 256 << 20);
        assert!(c.sgm.num_disparities >= 128);
    }

    #[test]
    fn errors_name_the_file_and_key() {
        let text = std::fs::read_to_string(shipped()).unwrap();
        let dir = std::env::temp_dir().join(format!("hmctr-autoscan-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (from, to, key) in [
            ("kinds = [\"tee\"", "kinds = [\"valve\"", "kinds"),
            ("sizes = [2, 3, 4]", "sizes = [2, 3, 7]", "sizes"),
            ("threads = 1", "threads = 0", "threads"),
            ("near_m = 0.6", "near_m = 5.0", "[stereo]"),
            (
                "pair_timeout_s = 10",
                "pair_timeout_s = -1",
                "pair_timeout_s",
            ),
        ] {
            assert!(text.contains(from), "{from}");
            let file = dir.join("autoscan.toml");
            std::fs::write(&file, text.replace(from, to)).unwrap();
            let e = AutoscanConfig::load(&file).unwrap_err().to_string();
            assert!(e.contains("autoscan.toml") && e.contains(key), "{key}: {e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
