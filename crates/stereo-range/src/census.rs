//! The matching cost: the census transform over a 5 × 5 window and the Hamming distance
//! between census strings (Zabih & Woodfill 1994).
//!
//! Why census and not Birchfield–Tomasi: census depends only on the order of grey levels in
//! the window, so a gain or offset between the two cameras (and the lamp's different angle
//! to each lens) costs nothing, and Hirschmüller & Scharstein (2009, "Evaluation of stereo
//! matching costs on images with radiometric differences") found it the best cost for SGM.
//! Its Hamming distances are small integers (0 … 24), so path costs fit 8-bit lanes.
//!
//! Why 5 × 5: on the mock-up and on Middlebury's Motorcycle it scores as 7 × 5 and 9 × 7
//! windows do (within 0.2 points of bad-0.5 + holes, with SGM and the sub-pixel refinement
//! doing the rest), and its 24 bits are three bytes to count instead of five or eight.
//!
//! Layout: the 62 bits of a pixel are split into [`PLANES`] bytes, and a row of the census
//! image is stored plane by plane (`PLANES` runs of `width` bytes). The cost of one right
//! pixel against a run of left pixels then reads each plane contiguously and counts bits a
//! byte at a time, which vectorises across disparities without any shuffling.

/// Half the window's width and height: 5 × 5 pixels.
const HALF_WIDTH: isize = 2;
const HALF_HEIGHT: isize = 2;
/// Bits per census string: every window pixel but the centre.
const BITS: usize = ((2 * HALF_WIDTH + 1) * (2 * HALF_HEIGHT + 1) - 1) as usize;
/// Bytes per census string.
pub const PLANES: usize = BITS.div_ceil(8);
/// Disparities per block in [`cost_row`]: one AVX2 vector of bytes.
const BLOCK: usize = 32;
/// The largest Hamming distance between two census strings.
pub const MAX_COST: u8 = BITS as u8;

/// The census strings of `rows` of `image` (`width` × `height`, row-major) into `out`
/// (`PLANES × width` bytes per row, for these rows only). A bit is set where the window
/// pixel is darker than the centre; the window is clamped at the image border.
pub fn transform(
    image: &[u8],
    width: usize,
    height: usize,
    rows: std::ops::Range<usize>,
    out: &mut [u8],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above.
        unsafe { transform_avx2(image, width, height, rows, out) };
        return;
    }
    transform_rows(image, width, height, rows, out);
}

/// [`transform_rows`] compiled for AVX2 (32 comparisons per instruction instead of 16).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn transform_avx2(
    image: &[u8],
    width: usize,
    height: usize,
    rows: std::ops::Range<usize>,
    out: &mut [u8],
) {
    transform_rows(image, width, height, rows, out);
}

#[inline(always)]
fn transform_rows(
    image: &[u8],
    width: usize,
    height: usize,
    rows: std::ops::Range<usize>,
    out: &mut [u8],
) {
    for (y, row_out) in rows.zip(out.chunks_exact_mut(PLANES * width)) {
        transform_row(image, width, height, y, row_out);
    }
}

#[inline(always)]
fn transform_row(image: &[u8], width: usize, height: usize, y: usize, out: &mut [u8]) {
    out.fill(0);
    let centre = &image[y * width..][..width];
    // Columns whose whole window is inside the image: plain slices, which vectorise.
    let lo = (HALF_WIDTH as usize).min(width);
    let hi = width.saturating_sub(HALF_WIDTH as usize).max(lo);
    let offsets = (-HALF_HEIGHT..=HALF_HEIGHT)
        .flat_map(|dy| (-HALF_WIDTH..=HALF_WIDTH).map(move |dx| (dy, dx)))
        .filter(|&o| o != (0, 0));
    for (bit_index, (dy, dx)) in offsets.enumerate() {
        let (plane, bit) = (bit_index / 8, bit_index % 8);
        let source_row = (y as isize + dy).clamp(0, height as isize - 1) as usize;
        let source = &image[source_row * width..][..width];
        let plane = &mut out[plane * width..][..width];
        if hi > lo {
            let shifted = &source[(lo as isize + dx) as usize..][..hi - lo];
            for ((o, &q), &c) in plane[lo..hi].iter_mut().zip(shifted).zip(&centre[lo..hi]) {
                *o |= u8::from(q < c) << bit;
            }
        }
        for x in (0..lo).chain(hi..width) {
            let q = source[(x as isize + dx).clamp(0, width as isize - 1) as usize];
            plane[x] |= u8::from(q < centre[x]) << bit;
        }
    }
}

/// The matching cost of one row: `out[x · n + i]` is the Hamming distance between right
/// pixel `x` and left pixel `x + min_disparity + i`, [`MAX_COST`] where that left pixel is
/// outside the image. `right` and `left` are the census rows (see [`transform`]).
#[inline(always)]
pub fn cost_row(right: &[u8], left: &[u8], width: usize, min_disparity: usize, out: &mut [u8]) {
    let n = out.len() / width.max(1);
    for (x, cost) in out.chunks_exact_mut(n).enumerate() {
        let start = x + min_disparity;
        let inside = width.saturating_sub(start).min(n);
        let (cost, outside) = cost.split_at_mut(inside);
        outside.fill(MAX_COST);
        if inside == 0 {
            continue;
        }
        let (mut r, mut l) = ([0u8; PLANES], [&[][..]; PLANES]);
        for plane in 0..PLANES {
            r[plane] = right[plane * width + x];
            l[plane] = &left[plane * width + start..][..inside];
        }
        // Whole blocks of BLOCK disparities, every plane counted into a local block before
        // it is stored: vectorised at full width without proving the buffers apart.
        let (blocks, rest) = cost.as_chunks_mut::<BLOCK>();
        for (j, c) in blocks.iter_mut().enumerate() {
            let mut block = [0u8; BLOCK];
            for (&r, l) in r.iter().zip(&l) {
                if let Some(l) = l[j * BLOCK..].first_chunk::<BLOCK>() {
                    for i in 0..BLOCK {
                        block[i] = block[i].wrapping_add((r ^ l[i]).count_ones() as u8);
                    }
                }
            }
            *c = block;
        }
        let done = inside - rest.len();
        for (i, c) in rest.iter_mut().enumerate() {
            let bits = r
                .iter()
                .zip(&l)
                .map(|(&r, l)| (r ^ l[done + i]).count_ones() as u8);
            *c = bits.fold(0, u8::wrapping_add);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn census_of(image: &[u8], width: usize, height: usize) -> Vec<u8> {
        let mut out = vec![0; PLANES * width * height];
        transform(image, width, height, 0..height, &mut out);
        out
    }

    /// The census string of pixel (x, y) as a u64, bit i = byte i / 8, bit i % 8.
    fn string(census: &[u8], width: usize, x: usize, y: usize) -> u64 {
        (0..PLANES).fold(0, |s, p| {
            s | u64::from(census[(y * PLANES + p) * width + x]) << (8 * p)
        })
    }

    #[test]
    fn a_bit_is_set_for_each_darker_window_pixel() {
        // 12 × 9: a bright pixel among dark ones, and the pixel right of it.
        let (w, h) = (12, 9);
        let mut image = vec![10u8; w * h];
        image[4 * w + 6] = 200;
        let census = census_of(&image, w, h);
        // Centred on the bright pixel: every other window pixel is darker.
        assert_eq!(string(&census, w, 6, 4), (1u64 << BITS) - 1);
        assert_eq!((BITS, PLANES, MAX_COST), (24, 3, 24));
        // Centred left of it: nothing is darker (the bright one is brighter, the rest equal).
        assert_eq!(string(&census, w, 5, 4), 0);
        // Centred on a dark pixel whose window holds nothing darker: all clear.
        assert_eq!(string(&census, w, 0, 0), 0);
    }

    #[test]
    fn border_windows_repeat_the_edge_pixels() {
        // Ramps: every pixel to the left (above) is darker. Clamping repeats the edge column
        // (row): at the edge itself nothing is darker; one pixel in, the repeated edge pixel
        // fills the whole outside part of the window with darker pixels.
        let (w, h) = (20, 10);
        let across: Vec<u8> = (0..w * h).map(|i| (i % w) as u8 * 10).collect();
        let census = census_of(&across, w, h);
        let (columns, rows) = (HALF_WIDTH as u32, 2 * HALF_HEIGHT as u32 + 1);
        let ones = |x, y| string(&census, w, x, y).count_ones();
        assert_eq!(
            ones(10, 5),
            columns * rows,
            "the darker columns of each row"
        );
        assert_eq!(ones(0, 5), 0);
        assert_eq!(ones(1, 5), columns * rows);
        let down: Vec<u8> = (0..w * h).map(|i| (i / w) as u8 * 10).collect();
        let census = census_of(&down, w, h);
        let (columns, rows) = (2 * HALF_WIDTH as u32 + 1, HALF_HEIGHT as u32);
        let ones = |x, y| string(&census, w, x, y).count_ones();
        assert_eq!(
            ones(10, 5),
            columns * rows,
            "the darker rows of each column"
        );
        assert_eq!(ones(10, 0), 0);
        assert_eq!(ones(10, 1), columns * rows);
    }

    #[test]
    fn cost_is_the_hamming_distance_and_max_outside_the_left_image() {
        let (w, h) = (30, 8);
        let mut x = 7u32;
        let image: Vec<u8> = (0..w * h)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 24) as u8
            })
            .collect();
        let census = census_of(&image, w, h);
        let row = |y: usize| &census[y * PLANES * w..(y + 1) * PLANES * w];
        let (n, dmin) = (6, 3);
        let mut cost = vec![0; w * n];
        cost_row(row(4), row(4), w, dmin, &mut cost);
        for xr in 0..w {
            for i in 0..n {
                let xl = xr + dmin + i;
                let expected = if xl < w {
                    (string(&census, w, xr, 4) ^ string(&census, w, xl, 4)).count_ones() as u8
                } else {
                    MAX_COST
                };
                assert_eq!(cost[xr * n + i], expected, "x {xr}, d {}", dmin + i);
            }
        }
    }
}
