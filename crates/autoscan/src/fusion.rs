//! One view at a time into the site's surface.

use hmctr_stereo::StereoRig;
use hmctr_stereo_range::{range_image, Matcher, SgmConfig, StereoError};
use hmctr_surface::{FusionConfig, FusionError, Mesh, RangeImage, TsdfVolume};
use nalgebra::Isometry3;

/// A rectangle of the left image, pixels: only what is seen inside it is fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub x: usize,
    pub y: usize,
    pub width: usize,
    pub height: usize,
}

impl Roi {
    fn contains(&self, u: f64, v: f64) -> bool {
        let (x, y) = (self.x as f64, self.y as f64);
        (x..x + self.width as f64).contains(&u) && (y..y + self.height as f64).contains(&v)
    }
}

/// Why a view or a scan could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScanError {
    #[error("stereo: {0}")]
    Stereo(#[from] StereoError),
    #[error("fusion: {0}")]
    Fusion(#[from] FusionError),
    #[error("the pair's camera pose is not known (pan/tilt NaN: the PTU was not answering)")]
    NoPose,
    #[error("the region of interest {0:?} is empty or outside the {1}×{2} image")]
    Roi(Roi, usize, usize),
    #[error("recognition: {0}")]
    Matching(#[from] hmctr_spin_images::MatchError),
    #[error("model {0}: {1}")]
    Model(String, String),
}

/// What one view gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewReport {
    /// Pixels with a range (inside the region of interest).
    pub ranged: usize,
    /// Of those, fused into the volume.
    pub fused: usize,
    /// The volume refused blocks this view needed: its memory cap is reached.
    pub memory_capped: bool,
}

/// The matcher, its buffers and the growing volume of one scan.
pub struct ViewFusion {
    rig: StereoRig,
    matcher: Matcher,
    volume: TsdfVolume,
    views: usize,
}

impl ViewFusion {
    pub fn new(rig: StereoRig, sgm: SgmConfig, fusion: FusionConfig) -> Result<Self, ScanError> {
        let k = rig.intrinsics;
        Ok(Self {
            matcher: Matcher::new(sgm, k.width, k.height)?,
            volume: TsdfVolume::new(fusion)?,
            rig,
            views: 0,
        })
    }

    /// Fuses one rectified pair taken with the camera frame at `camera_pose` (world); with a
    /// region of interest, only the points seen inside it on the left image.
    pub fn add_view(
        &mut self,
        left: &[u8],
        right: &[u8],
        camera_pose: &Isometry3<f64>,
        roi: Option<Roi>,
    ) -> Result<ViewReport, ScanError> {
        let range = self.range(left, right, roi)?;
        self.fuse(&range, camera_pose)
    }

    /// The pair's range image in the camera frame (the first half of [`Self::add_view`]).
    pub fn range(
        &mut self,
        left: &[u8],
        right: &[u8],
        roi: Option<Roi>,
    ) -> Result<RangeImage, ScanError> {
        let k = self.rig.intrinsics;
        if let Some(r) = roi {
            if r.width == 0 || r.height == 0 || r.x >= k.width || r.y >= k.height {
                return Err(ScanError::Roi(r, k.width, k.height));
            }
        }
        let disparity = self.matcher.compute(left, right)?;
        let mut range = range_image(disparity, &self.rig)?;
        if let Some(roi) = roi {
            cut_to_roi(&mut range, disparity.values.as_slice(), roi);
        }
        Ok(range)
    }

    /// Fuses a range image taken with the camera frame at `camera_pose` (the second half).
    pub fn fuse(
        &mut self,
        range: &RangeImage,
        camera_pose: &Isometry3<f64>,
    ) -> Result<ViewReport, ScanError> {
        let finite = camera_pose.translation.vector.iter().all(|v| v.is_finite())
            && camera_pose.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(ScanError::NoPose);
        }
        let stats = self.volume.integrate(range, camera_pose)?;
        self.views += 1;
        Ok(ViewReport {
            ranged: range.valid(),
            fused: stats.points_integrated,
            memory_capped: stats.memory_capped(),
        })
    }

    /// Views fused so far.
    pub fn views(&self) -> usize {
        self.views
    }

    /// Bytes the volume holds.
    pub fn volume_bytes(&self) -> usize {
        self.volume.bytes()
    }

    /// The merged surface (marching cubes over the volume).
    pub fn surface(&self) -> Mesh {
        self.volume.extract_mesh()
    }
}

/// Drops the points seen outside `roi` on the left image: the range image is the right
/// lens's, and right pixel (u, v) with disparity d is left pixel (u + d, v).
fn cut_to_roi(range: &mut RangeImage, disparity: &[f32], roi: Roi) {
    let w = range.width;
    for (i, (p, c)) in range
        .points
        .iter_mut()
        .zip(range.confidence.iter_mut())
        .enumerate()
    {
        let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let d = disparity.get(i).copied().unwrap_or(f32::NAN) as f64;
        if !(d.is_finite() && roi.contains(u + d, v)) {
            *p = nalgebra::Point3::new(f32::NAN, f32::NAN, f32::NAN);
            *c = 0.0;
        }
    }
}
