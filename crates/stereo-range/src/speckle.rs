//! Speckle removal: small regions of similar disparity that differ from everything around
//! them are mismatches (typically in occlusions and on thin structures), so they are removed,
//! as OpenCV's `filterSpeckles` does for its SGBM.

use crate::Disparity;

/// The filter's buffers, for one image size (a frame allocates nothing).
#[derive(Debug)]
pub(crate) struct Speckles {
    seen: Vec<bool>,
    /// The pixels of the region being grown; every pixel is in one region, so its capacity
    /// of one image is never exceeded.
    region: Vec<u32>,
}

impl Speckles {
    /// Buffers for images of `pixels`, or `None` if they cannot be had.
    pub fn new(pixels: usize) -> Option<Self> {
        u32::try_from(pixels).ok()?;
        let mut seen = Vec::new();
        seen.try_reserve_exact(pixels).ok()?;
        seen.resize(pixels, false);
        let mut region = Vec::new();
        region.try_reserve_exact(pixels).ok()?;
        Some(Self { seen, region })
    }

    pub fn bytes(&self) -> usize {
        self.seen.len() + 4 * self.region.capacity()
    }

    /// Removes (sets to NaN, confidence 0) every 4-connected region of at most `max_size`
    /// pixels whose neighbours differ by at most `range` px. `disparity` must be of the
    /// size the buffers are for; `max_size` 0 does nothing.
    pub fn filter(&mut self, disparity: &mut Disparity, max_size: usize, range: f32) {
        let (width, values) = (disparity.width, &mut disparity.values);
        if max_size == 0 || values.len() != self.seen.len() {
            return;
        }
        self.seen.fill(false);
        for start in 0..values.len() {
            if self.seen[start] || values[start].is_nan() {
                continue;
            }
            self.region.clear();
            self.region.push(start as u32);
            self.seen[start] = true;
            let mut next = 0;
            while let Some(&p) = self.region.get(next) {
                next += 1;
                let p = p as usize;
                let (x, v) = (p % width, values[p]);
                let neighbours = [
                    (x > 0).then(|| p - 1),
                    (x + 1 < width).then_some(p + 1),
                    p.checked_sub(width),
                    Some(p + width).filter(|&q| q < values.len()),
                ];
                for q in neighbours.into_iter().flatten() {
                    if !self.seen[q] && (values[q] - v).abs() <= range {
                        self.seen[q] = true;
                        self.region.push(q as u32);
                    }
                }
            }
            if self.region.len() <= max_size {
                for &p in &self.region {
                    values[p as usize] = f32::NAN;
                    disparity.confidence[p as usize] = 0.0;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_regions_go_and_large_ones_stay() {
        let (w, h) = (10, 6);
        let mut d = Disparity::empty(w, h);
        // A 5 × 4 plane of 20 px, sloping by 0.5 px a column (within range of its
        // neighbours), a 2-pixel blob of 40 on it and a lone 7 elsewhere.
        for y in 0..4 {
            for x in 0..5 {
                d.values[y * w + x] = 20.0 + 0.5 * x as f32;
                d.confidence[y * w + x] = 0.5;
            }
        }
        d.values[w + 1] = 40.0;
        d.values[w + 2] = 40.5;
        d.values[5 * w + 8] = 7.0;
        let mut s = Speckles::new(w * h).unwrap();
        s.filter(&mut d, 3, 1.0);
        assert!(d.values[w + 1].is_nan() && d.values[w + 2].is_nan());
        assert!(d.values[5 * w + 8].is_nan());
        assert_eq!(d.confidence[5 * w + 8], 0.0);
        assert_eq!(d.valid(), 18, "the plane, less the blob");
        assert_eq!(d.values[3 * w + 4], 22.0);
        // The plane (18 px) is a speckle for a larger size.
        s.filter(&mut d, 18, 1.0);
        assert_eq!(d.valid(), 0);
    }
}
