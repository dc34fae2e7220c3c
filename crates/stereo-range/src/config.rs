//! The matcher's settings, with defaults that mirror OpenCV's usual StereoSGBM settings where
//! the two have the same knob (uniqueness 10 %, left–right difference 1 px, speckles of up
//! to 100 px within 2 px), so that the two can be compared on the same problem. The
//! penalties P1 = 10 and P2 = 64 (census bits) were chosen on the bench's mock-up views and
//! Middlebury's Motorcycle; results change little between P2 32 and 96.

use hmctr_stereo::StereoRig;

use crate::census::MAX_COST;
use crate::StereoError;

/// Along how many paths SGM aggregates the matching cost (Hirschmüller 2008, section 3.3).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Paths {
    /// From the left, the right and above: one sweep down the image, as OpenCV's
    /// MODE_SGBM_3WAY. With the refinement on the grey levels it scores as well as five
    /// paths on the mock-up and on Middlebury's Motorcycle (see the bench), and costs less.
    Three,
    /// From the left, the right, above-left, above and above-right: one sweep down the
    /// image (OpenCV's MODE_SGBM uses these five).
    Five,
    /// The five, then below-left, below and below-right in a second sweep up the image. The
    /// first sweep's sums are kept for the whole image (2 bytes per pixel and disparity).
    Eight,
}

impl Paths {
    /// Paths from the previous row of a sweep: straight, and with Five and Eight the two
    /// diagonals.
    pub(crate) fn vertical(self) -> usize {
        match self {
            Paths::Three => 1,
            Paths::Five | Paths::Eight => 3,
        }
    }
}

/// Semi-global matching settings. Disparities are in pixels, left u − right u.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SgmConfig {
    /// The smallest disparity searched.
    pub min_disparity: usize,
    /// How many disparities are searched: `min_disparity … min_disparity + num_disparities − 1`.
    /// A match at either end of the range is rejected (it may lie beyond it), so a depth
    /// range needs a disparity to spare on each side ([`SgmConfig::for_depths`] adds them).
    pub num_disparities: usize,
    pub paths: Paths,
    /// Penalty for a disparity step of one pixel between neighbours along a path (slanted
    /// surfaces), in census bits.
    pub p1: u8,
    /// Penalty for a larger step (depth edges), in census bits; above `p1` and at most
    /// [`SgmConfig::MAX_P2`], so that path costs stay 8-bit.
    pub p2: u8,
    /// A match is kept only if its cost is below `(1 − uniqueness)` × the lowest cost more
    /// than one disparity away (OpenCV's uniquenessRatio / 100). 0 … 1.
    pub uniqueness: f32,
    /// Refine the sub-pixel parabola's disparity on the grey levels (one Gauss–Newton step
    /// over a 9 × 5 window, see the matcher's notes): much closer below a pixel on textured
    /// surfaces, for about a sixth more time.
    pub refine: bool,
    /// Left–right consistency: a match is kept only if the left pixel it matches is
    /// claimed by no right pixel with a better winner whose disparity differs by more than
    /// this (px). `None`: no check.
    pub max_lr_difference: Option<usize>,
    /// Regions of similar disparity of at most this many pixels are removed (speckles);
    /// 0: no speckle filter.
    pub speckle_size: usize,
    /// Neighbours whose disparities differ by at most this (px) are in one region.
    pub speckle_range: f32,
    /// Worker threads (row bands); 1 computes on the caller's thread.
    pub threads: usize,
}

impl Default for SgmConfig {
    fn default() -> Self {
        Self {
            min_disparity: 0,
            num_disparities: 128,
            paths: Paths::Three,
            p1: 10,
            p2: 64,
            uniqueness: 0.1,
            refine: true,
            max_lr_difference: Some(1),
            speckle_size: 100,
            speckle_range: 2.0,
            threads: 1,
        }
    }
}

impl SgmConfig {
    /// The largest `p2`: a path cost is at most the matching cost plus `p2`, and stays in a
    /// byte.
    pub const MAX_P2: u8 = u8::MAX - MAX_COST;

    /// The default settings searching the disparities of depths `near_m` … `far_m` seen by
    /// `rig`, with one disparity to spare at each end; the count is rounded up to a multiple
    /// of 16 (whole vectors in the inner loops), which only extends the near end.
    pub fn for_depths(rig: &StereoRig, near_m: f64, far_m: f64) -> Result<Self, StereoError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(near_m) && ok(far_m) && near_m < far_m) {
            return Err(StereoError::DepthRange {
                near: near_m,
                far: far_m,
            });
        }
        let (low, high) = (rig.disparity_at(far_m), rig.disparity_at(near_m));
        if !(low.is_finite() && high.is_finite() && low >= 0.0 && high < 1e6) {
            return Err(StereoError::Config(
                "the rig gives no usable disparity range for these depths",
            ));
        }
        let min_disparity = (low.floor() as usize).saturating_sub(1);
        let needed = high.ceil() as usize + 2 - min_disparity;
        Ok(Self {
            min_disparity,
            num_disparities: needed.div_ceil(16) * 16,
            ..Self::default()
        })
    }

    /// Checks every setting; the matcher refuses a configuration that fails this.
    pub fn validate(&self) -> Result<(), StereoError> {
        let problem = if self.num_disparities < 3 {
            "num_disparities must be at least 3: a minimum needs a neighbour on each side"
        } else if self.num_disparities > usize::from(u16::MAX) {
            "num_disparities must be at most 65535"
        } else if self.p1 == 0 || self.p1 >= self.p2 {
            "p1 must be positive and below p2"
        } else if self.p2 > Self::MAX_P2 {
            "p2 must be at most SgmConfig::MAX_P2 (path costs are 8-bit)"
        } else if !(0.0..1.0).contains(&self.uniqueness) {
            "uniqueness must be in 0 … 1 (excluded)"
        } else if !(self.speckle_range.is_finite() && self.speckle_range >= 0.0) {
            "speckle_range must be a finite number of pixels, at least 0"
        } else if self.threads == 0 {
            "threads must be at least 1"
        } else {
            return Ok(());
        };
        Err(StereoError::Config(problem))
    }
}
