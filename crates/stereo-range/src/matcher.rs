//! Semi-global matching (Hirschmüller 2008, "Stereo processing by semiglobal matching and
//! mutual information") with the right image as reference.
//!
//! # The computation
//!
//! For each right pixel `p` and disparity `d` the matching cost `C(p, d)` is the Hamming
//! distance between the census strings (Zabih & Woodfill 1994) of right pixel `(x, y)` and
//! left pixel `(x + d, y)` over 5 × 5 windows: 24 bits, one per window pixel darker than the
//! centre. Census rather than Birchfield–Tomasi because it depends only on the order of
//! grey levels, so a gain or offset between the cameras costs nothing (Hirschmüller &
//! Scharstein 2009 found it the best cost for SGM), and its costs (0 … 24) fit bytes. A
//! 5 × 5 window scores as 7 × 5 and 9 × 7 ones do on the bench, for three bytes to compare
//! instead of five or eight. Along each path direction `r` SGM accumulates (eq. 13)
//!
//! ```text
//! L_r(p, d) = C(p, d) + min(L_r(p − r, d), L_r(p − r, d ± 1) + P1, min_k L_r(p − r, k) + P2)
//!             − min_k L_r(p − r, k)
//! ```
//!
//! and the winner at `p` is the disparity of least `S(p, d) = Σ_r L_r(p, d)`. It is kept if
//! it is inside the search range (not at an end), unique (below `1 − uniqueness` times the
//! least sum more than one disparity away) and consistent. Consistency is checked on the
//! same sums (section 3.4) the way OpenCV's SGBM does it: each right pixel claims the left
//! pixel its winner matches, the claim with the least sum holds, and a match is kept only if
//! the claim holding its left pixel has a disparity within `max_lr_difference` of its own.
//! Behind a foreground edge, the right pixels that the left lens cannot see claim left
//! pixels that the foreground claims with a better sum, so they are dropped.
//!
//! A parabola through `S` at `d − 1, d, d + 1` gives the sub-pixel disparity, then (with
//! `refine`) one Gauss–Newton step on the grey levels of a 9 × 5 window refines it: census
//! costs locate a match to the pixel, but their parabola is coarse below it (the median
//! error on a fronto-parallel plane drops from about 0.05 px to under 0.01). Regions
//! of a few pixels that differ from everything around them (speckles) are then removed
//! (module `speckle`).
//!
//! # Confidence
//!
//! `(rival − best) / rival`, with `best` the winning sum and `rival` the least sum more than
//! one disparity away: 0 when another disparity fits as well, 1 when nothing else fits at
//! all. A kept match has a confidence above `uniqueness`; a pixel without a match has 0.
//!
//! # Memory and speed
//!
//! Path costs are bytes: `L_r ≤ C + P2 ≤ 24 + 231`, so every path update is saturating
//! 8-bit arithmetic, 32 disparities per AVX2 instruction; the sums over paths are 16-bit.
//! With three or five paths all of them come from the row above or the same row, so one
//! sweep down the image keeps, per worker thread, one row of costs, one of the path from the
//! left and two (previous and current) of each path from above: `4 · width · disparities`
//! bytes with three paths (328 kB at 640 × 480 × 128, which stays in the L2 cache),
//! `8 · width · disparities` with five. Besides them: the two census images (3 bytes a
//! pixel each), the result (8) and the speckle filter (5) — 6.2 MB in all at that size with
//! three paths, 6.5 MB with five ([`Matcher::buffer_bytes`]; a full 16-bit cost volume would
//! be 78.6 MB). Eight paths add a second sweep up the image, which needs the first sweep's
//! sums for every pixel: `2 · width · height · disparities` bytes more (78.6 MB at
//! 640 × 480 × 128). Every buffer is allocated by [`Matcher::new`]: a frame computed on one
//! thread allocates nothing.
//!
//! The inner loops run over disparities on contiguous byte slices, in blocks written so that
//! the compiler vectorises them (see `LANES`); on x86-64 CPUs with AVX2 (checked at run
//! time) the whole sweep is compiled for AVX2 as well, since the baseline SSE2 has no byte
//! shuffle for counting bits and no unsigned 16- and 32-bit minimum.
//!
//! # Threads
//!
//! With `threads` > 1 the image is cut into that many bands of rows, one per thread. A band's
//! vertical and diagonal paths start [`WARMUP_ROWS`] rows above it (below it, for the
//! upward sweep) so that they have run in by its first row; a pixel near a band border can
//! therefore differ from the single-threaded result where a path carries information further
//! than that (untextured areas: 0.5 % of the mock-up's pixels at most, tested).

use std::ops::Range;

use crate::census::{self, PLANES};
use crate::config::{Paths, SgmConfig};
use crate::speckle::Speckles;
use crate::StereoError;

/// Rows a band's sweeps run before reaching the band (see the module notes on threads).
pub const WARMUP_ROWS: usize = 32;

/// A disparity image of the right camera: `values[row · width + col]` is the disparity (left
/// u − right u, pixels) of right pixel `(col, row)`, NaN where there is no match.
/// `confidence` is in 0 … 1 per pixel, 0 where there is no match (see [the module
/// notes](self#confidence)).
#[derive(Debug, Clone, PartialEq)]
pub struct Disparity {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
    pub confidence: Vec<f32>,
}

impl Disparity {
    /// A disparity image without any match.
    pub fn empty(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            values: vec![f32::NAN; width * height],
            confidence: vec![0.0; width * height],
        }
    }

    /// The disparity at pixel (`col`, `row`), if it has one.
    pub fn at(&self, col: usize, row: usize) -> Option<f32> {
        if col >= self.width || row >= self.height {
            return None;
        }
        self.values
            .get(row * self.width + col)
            .copied()
            .filter(|d| d.is_finite())
    }

    /// Pixels with a disparity.
    pub fn valid(&self) -> usize {
        self.values.iter().filter(|d| d.is_finite()).count()
    }

    /// The error if the buffers are not `width × height`.
    pub(crate) fn check(&self) -> Result<(), StereoError> {
        let n = self.width * self.height;
        for (what, len) in [
            ("disparity values", self.values.len()),
            ("disparity confidence", self.confidence.len()),
        ] {
            if len != n {
                return Err(StereoError::Malformed {
                    what,
                    len,
                    width: self.width,
                    height: self.height,
                });
            }
        }
        Ok(())
    }
}

/// A semi-global matcher for rectified 8-bit pairs of one size, owning all its buffers.
#[derive(Debug)]
pub struct Matcher {
    config: SgmConfig,
    width: usize,
    height: usize,
    census_left: Vec<u8>,
    census_right: Vec<u8>,
    workers: Vec<Worker>,
    /// The first sweep's sums over five paths, `(row · width + col) · disparities + i`
    /// (eight paths only; empty for five).
    stored: Vec<u16>,
    speckles: Speckles,
    disparity: Disparity,
}

impl Matcher {
    /// A matcher for `width` × `height` pairs, with every buffer it needs.
    pub fn new(config: SgmConfig, width: usize, height: usize) -> Result<Self, StereoError> {
        config.validate()?;
        if width == 0 || height == 0 {
            return Err(StereoError::EmptyImage { width, height });
        }
        let n = config.num_disparities;
        let too_large = StereoError::TooLarge {
            width,
            height,
            disparities: n,
        };
        let alloc = |len: Option<usize>| buffer(len, 0u8, &too_large);
        let pixels = width.checked_mul(height);
        let census_len = pixels.and_then(|p| p.checked_mul(PLANES));
        let row_costs = width.checked_mul(n);
        let row_paths = width.checked_mul(n + 2);
        // Path costs are padded (see Penalties::step); the padding is never written again.
        let paths = |len: Option<usize>| buffer(len, PAD, &too_large);
        let band_rows = height.div_ceil(config.threads);
        let workers = (0..height.div_ceil(band_rows))
            .map(|_| -> Result<Worker, StereoError> {
                let rows = || -> Result<PathRows, StereoError> {
                    Ok(PathRows {
                        previous: paths(row_paths)?,
                        current: paths(row_paths)?,
                        previous_min: alloc(Some(width))?,
                        current_min: alloc(Some(width))?,
                    })
                };
                Ok(Worker {
                    cost: alloc(row_costs)?,
                    horizontal: paths(row_paths)?,
                    backward: [paths(Some(n + 2))?, paths(Some(n + 2))?],
                    zeros: alloc(Some(n))?,
                    vertical: (0..config.paths.vertical())
                        .map(|_| rows())
                        .collect::<Result<_, _>>()?,
                    sum: buffer(Some(n), 0u16, &too_large)?,
                    pending: buffer(Some(width), None, &too_large)?,
                    left_best: buffer(Some(width), 0u32, &too_large)?,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let stored = match config.paths {
            Paths::Three | Paths::Five => Vec::new(),
            Paths::Eight => buffer(pixels.and_then(|p| p.checked_mul(n)), 0u16, &too_large)?,
        };
        let pixels = pixels.ok_or(too_large.clone())?;
        Ok(Self {
            config,
            width,
            height,
            census_left: alloc(census_len)?,
            census_right: alloc(census_len)?,
            workers,
            stored,
            speckles: Speckles::new(pixels).ok_or(too_large.clone())?,
            disparity: Disparity {
                width,
                height,
                values: buffer(Some(pixels), f32::NAN, &too_large)?,
                confidence: buffer(Some(pixels), 0.0, &too_large)?,
            },
        })
    }

    pub fn config(&self) -> &SgmConfig {
        &self.config
    }

    /// Bytes of all the matcher's buffers (what a frame needs besides the images).
    pub fn buffer_bytes(&self) -> usize {
        let workers: usize = self.workers.iter().map(Worker::bytes).sum();
        self.census_left.len()
            + self.census_right.len()
            + workers
            + 2 * self.stored.len()
            + self.speckles.bytes()
            + 4 * (self.disparity.values.len() + self.disparity.confidence.len())
    }

    /// The disparity of every right pixel of the rectified pair (`width` × `height` bytes
    /// each, row-major, top row first).
    pub fn compute(&mut self, left: &[u8], right: &[u8]) -> Result<&Disparity, StereoError> {
        let (width, height) = (self.width, self.height);
        for (which, image) in [("left", left), ("right", right)] {
            if image.len() != width * height {
                return Err(StereoError::ImageSize {
                    which,
                    len: image.len(),
                    width,
                    height,
                });
            }
        }
        let threads = self.config.threads;
        let band_rows = height.div_ceil(threads);
        let band = |b: usize| b * band_rows..((b + 1) * band_rows).min(height);
        let census_band = band_rows * PLANES * width;
        let census_jobs = self
            .census_left
            .chunks_mut(census_band)
            .zip(self.census_right.chunks_mut(census_band))
            .enumerate();
        run(threads, census_jobs, |(b, (l, r))| {
            census::transform(left, width, height, band(b), l);
            census::transform(right, width, height, band(b), r);
        });

        let frame = Frame {
            width,
            height,
            left: &self.census_left,
            right: &self.census_right,
            index_bits: index_bits(&self.config),
            left_image: left,
            right_image: right,
            config: &self.config,
        };
        let n = self.config.num_disparities;
        let bands = self.workers.len();
        let jobs = self
            .workers
            .iter_mut()
            .zip(self.disparity.values.chunks_mut(band_rows * width))
            .zip(self.disparity.confidence.chunks_mut(band_rows * width))
            .zip(bands_of(&mut self.stored, band_rows * width * n, bands))
            .enumerate();
        run(
            threads,
            jobs,
            |(b, (((worker, values), confidence), stored))| {
                worker.band(&frame, band(b), values, confidence, stored);
            },
        );

        let c = &self.config;
        self.speckles
            .filter(&mut self.disparity, c.speckle_size, c.speckle_range);
        Ok(&self.disparity)
    }
}

/// Bits of an index into the search range if a sum over the paths, shifted past them, fits
/// in 16 bits: a path cost is at most the matching cost plus P2.
fn index_bits(config: &SgmConfig) -> Option<u32> {
    let bits = usize::BITS - (config.num_disparities - 1).leading_zeros();
    let paths = match config.paths {
        Paths::Three => 3,
        Paths::Five => 5,
        Paths::Eight => 8,
    };
    let most = paths * (usize::from(census::MAX_COST) + usize::from(config.p2));
    (most << bits < usize::from(u16::MAX)).then_some(bits)
}

/// Runs `work` on every job, on up to `threads` threads (the caller's among them).
fn run<J: Send>(threads: usize, jobs: impl Iterator<Item = J>, work: impl Fn(J) + Sync) {
    if threads <= 1 {
        jobs.for_each(work);
        return;
    }
    let work = &work;
    std::thread::scope(|s| {
        let mut jobs = jobs;
        let first = jobs.next();
        for job in jobs {
            s.spawn(move || work(job));
        }
        if let Some(job) = first {
            work(job);
        }
    });
}

/// `count` consecutive pieces of `len` of `buffer`, or `count` empty ones if it is empty.
fn bands_of<T>(buffer: &mut [T], len: usize, count: usize) -> impl Iterator<Item = &mut [T]> {
    buffer
        .chunks_mut(len.max(1))
        .chain(std::iter::repeat_with(<&mut [T]>::default))
        .take(count)
}

/// A zeroed (`value`-filled) buffer of `len`, or `too_large` if it cannot be had.
fn buffer<T: Clone>(
    len: Option<usize>,
    value: T,
    too_large: &StereoError,
) -> Result<Vec<T>, StereoError> {
    let len = len.ok_or_else(|| too_large.clone())?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| too_large.clone())?;
    v.resize(len, value);
    Ok(v)
}

/// What every band reads: the census images and the settings.
struct Frame<'a> {
    width: usize,
    height: usize,
    left: &'a [u8],
    right: &'a [u8],
    /// Bits of a disparity index, if every sum over the paths fits in the rest of 16.
    index_bits: Option<u32>,
    /// The images themselves.
    left_image: &'a [u8],
    right_image: &'a [u8],
    config: &'a SgmConfig,
}

impl Frame<'_> {
    #[inline(always)]
    fn cost_row(&self, y: usize, out: &mut [u8]) {
        let len = PLANES * self.width;
        census::cost_row(
            &self.right[y * len..][..len],
            &self.left[y * len..][..len],
            self.width,
            self.config.min_disparity,
            out,
        );
    }
}

/// One path direction's costs for the previous and the current row, with each pixel's least
/// cost.
#[derive(Debug)]
struct PathRows {
    previous: Vec<u8>,
    current: Vec<u8>,
    previous_min: Vec<u8>,
    current_min: Vec<u8>,
}

impl PathRows {
    /// The current row's costs at `here` (one pixel, without the padding).
    fn at(&self, here: &Range<usize>) -> &[u8] {
        &self.current[here.clone()]
    }
}

/// A band's winner at one pixel, before the left–right check.
#[derive(Debug, Clone, Copy)]
struct Match {
    /// Index into the search range.
    index: u16,
    disparity: f32,
    confidence: f32,
}

/// Where a sweep puts its per-pixel sums, rows counted from the band's first row.
enum Sink<'a> {
    /// Winners into the band's disparities; `stored` (empty, or the first sweep's sums) is
    /// added first.
    Disparities {
        values: &'a mut [f32],
        confidence: &'a mut [f32],
        stored: &'a [u16],
    },
    /// The sums themselves (eight paths' first sweep).
    Store(&'a mut [u16]),
}

/// One thread's buffers, sized for one row.
#[derive(Debug)]
struct Worker {
    /// The row's matching costs, `x · disparities + i`.
    cost: Vec<u8>,
    /// The left-to-right path's costs along the row.
    horizontal: Vec<u8>,
    /// The right-to-left path's costs at the previous and the current pixel.
    backward: [Vec<u8>; 2],
    /// `n` zeros, for summing a single path.
    zeros: Vec<u8>,
    /// From above (below) and, with five or eight paths, above-left (below-left) and
    /// above-right (below-right).
    vertical: Vec<PathRows>,
    /// One pixel's sum over the paths.
    sum: Vec<u16>,
    pending: Vec<Option<Match>>,
    /// Per left pixel of the row, the least `sum << 16 | index` of the right pixels that
    /// see it: its own winner, for the left–right check.
    left_best: Vec<u32>,
}

impl Worker {
    fn bytes(&self) -> usize {
        let rows: usize = self
            .vertical
            .iter()
            .map(|r| r.previous.len() + r.current.len() + r.previous_min.len() * 2)
            .sum();
        self.cost.len()
            + self.horizontal.len()
            + self.backward.iter().map(Vec::len).sum::<usize>()
            + self.zeros.len()
            + rows
            + 2 * self.sum.len()
            + self.pending.len() * std::mem::size_of::<Option<Match>>()
            + 4 * self.left_best.len()
    }

    /// The disparities of rows `rows` into `values` and `confidence` (those rows only).
    fn band(
        &mut self,
        frame: &Frame,
        rows: Range<usize>,
        values: &mut [f32],
        confidence: &mut [f32],
        stored: &mut [u16],
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { self.band_avx2(frame, rows, values, confidence, stored) };
            return;
        }
        self.band_portable(frame, rows, values, confidence, stored);
    }

    /// [`Worker::band_portable`] compiled for AVX2 (everything it calls is inlined).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn band_avx2(
        &mut self,
        frame: &Frame,
        rows: Range<usize>,
        values: &mut [f32],
        confidence: &mut [f32],
        stored: &mut [u16],
    ) {
        self.band_portable(frame, rows, values, confidence, stored);
    }

    #[inline(always)]
    fn band_portable(
        &mut self,
        frame: &Frame,
        rows: Range<usize>,
        values: &mut [f32],
        confidence: &mut [f32],
        stored: &mut [u16],
    ) {
        let from_above = rows.start.saturating_sub(WARMUP_ROWS)..rows.end;
        match frame.config.paths {
            Paths::Three | Paths::Five => {
                let sink = Sink::Disparities {
                    values,
                    confidence,
                    stored: &[],
                };
                self.sweep(frame, from_above, rows, true, sink);
            }
            Paths::Eight => {
                self.sweep(frame, from_above, rows.clone(), true, Sink::Store(stored));
                let from_below = rows.start..(rows.end + WARMUP_ROWS).min(frame.height);
                let sink = Sink::Disparities {
                    values,
                    confidence,
                    stored,
                };
                self.sweep(frame, from_below, rows, false, sink);
            }
        }
    }

    /// Aggregates `visit` row by row, downward or upward, and reports the rows `report` into
    /// `sink` (the others are warm-up). A downward sweep also runs the horizontal paths.
    #[inline(always)]
    fn sweep(
        &mut self,
        frame: &Frame,
        visit: Range<usize>,
        report: Range<usize>,
        downward: bool,
        mut sink: Sink,
    ) {
        let count = visit.len();
        for i in 0..count {
            let y = if downward {
                visit.start + i
            } else {
                visit.end - 1 - i
            };
            let reported = report.contains(&y);
            frame.cost_row(y, &mut self.cost);
            // Warm-up rows only feed the vertical paths.
            let horizontal = downward && reported;
            self.forward(frame, i == 0, horizontal);
            if reported {
                self.finish(frame, horizontal, y, y - report.start, &mut sink);
            }
            for path in &mut self.vertical {
                std::mem::swap(&mut path.previous, &mut path.current);
                std::mem::swap(&mut path.previous_min, &mut path.current_min);
            }
        }
    }

    /// Left to right along the row: the vertical and diagonal paths (from the previous row
    /// of the sweep) and, if `horizontal`, the path from the left.
    #[inline(always)]
    fn forward(&mut self, frame: &Frame, first_row: bool, horizontal: bool) {
        let (width, n) = (frame.width, frame.config.num_disparities);
        let s = n + 2;
        let penalties = Penalties::of(frame.config);
        let mut horizontal_min = 0;
        for x in 0..width {
            let cost = &self.cost[x * n..][..n];
            for (k, path) in self.vertical.iter_mut().enumerate() {
                let from = match k {
                    0 => Some(x),
                    1 => x.checked_sub(1),
                    _ => (x + 1 < width).then_some(x + 1),
                };
                let previous = from.filter(|_| !first_row).map(|f| {
                    let min = path.previous_min[f];
                    (&path.previous[f * s..][..s], min)
                });
                let out = &mut path.current[x * s..][..s];
                path.current_min[x] = penalties.step(cost, previous, out);
            }
            if horizontal {
                let (before, here) = self.horizontal.split_at_mut(x * s);
                let previous = x
                    .checked_sub(1)
                    .map(|p| (&before[p * s..][..s], horizontal_min));
                horizontal_min = penalties.step(cost, previous, &mut here[..s]);
            }
        }
    }

    /// Right to left along the row: the path from the right (with `horizontal`), the sums
    /// and what `sink` wants of them, for report row `row`.
    #[inline(always)]
    fn finish(&mut self, frame: &Frame, horizontal: bool, y: usize, row: usize, sink: &mut Sink) {
        let (width, n) = (frame.width, frame.config.num_disparities);
        let penalties = Penalties::of(frame.config);
        let check = frame.config.max_lr_difference.is_some();
        self.left_best.fill(u32::MAX);
        let mut backward_min = 0;
        let s = n + 2;
        for x in (0..width).rev() {
            // The path costs of this pixel, without their padding.
            let here = x * s + 1..x * s + 1 + n;
            if horizontal {
                let cost = &self.cost[x * n..][..n];
                let [previous, current] = &mut self.backward;
                let from_right = (x + 1 < width).then_some((&previous[..], backward_min));
                backward_min = penalties.step(cost, from_right, current);
                std::mem::swap(previous, current);
            }
            // The path costs summed, three at a time; `previous` is now this pixel's.
            let (left, right) = (&self.horizontal[here.clone()], &self.backward[0][1..n + 1]);
            match (&self.vertical[..], horizontal) {
                ([up], true) => sum_of_three(&mut self.sum, up.at(&here), left, right),
                ([a, b, c], true) => {
                    sum_of_three(&mut self.sum, a.at(&here), b.at(&here), c.at(&here));
                    add_two(&mut self.sum, left, right);
                }
                ([a, b, c], false) => {
                    sum_of_three(&mut self.sum, a.at(&here), b.at(&here), c.at(&here));
                }
                (paths, _) => {
                    self.sum.fill(0);
                    for p in paths {
                        add_two(&mut self.sum, p.at(&here), &self.zeros);
                    }
                }
            }
            let pixel = (row * width + x) * n;
            match sink {
                Sink::Store(out) => out[pixel..][..n].copy_from_slice(&self.sum),
                Sink::Disparities { stored, .. } => {
                    if let Some(stored) = stored.get(pixel..pixel + n) {
                        add_stored(&mut self.sum, stored);
                    }
                    let (best, kept) = winner(&mut self.sum, x, frame);
                    self.pending[x] = kept;
                    if check {
                        // Right pixel x claims its best left pixel, if no better one has.
                        let left = x + frame.config.min_disparity + (best & 0xFFFF) as usize;
                        if let Some(claim) = self.left_best.get_mut(left) {
                            *claim = (*claim).min(best);
                        }
                    }
                }
            }
        }
        if let Sink::Disparities {
            values, confidence, ..
        } = sink
        {
            let values = &mut values[row * width..][..width];
            let confidence = &mut confidence[row * width..][..width];
            let min_disparity = frame.config.min_disparity;
            let pixels = values.iter_mut().zip(confidence.iter_mut());
            for (x, ((v, c), m)) in pixels.zip(&self.pending).enumerate() {
                let consistent = |m: &&Match| {
                    frame.config.max_lr_difference.is_none_or(|max| {
                        let left = x + min_disparity + usize::from(m.index);
                        self.left_best.get(left).is_some_and(|&back| {
                            let back = (back & 0xFFFF) as usize;
                            back.abs_diff(usize::from(m.index)) <= max
                        })
                    })
                };
                (*v, *c) = m
                    .as_ref()
                    .filter(consistent)
                    .map_or((f32::NAN, 0.0), |m| (m.disparity, m.confidence));
                if v.is_finite() && frame.config.refine {
                    *v = refine(frame, x, y, *v);
                }
            }
        }
    }
}

/// Elements per block in the summing loops below: whole AVX2 vectors of bytes.
const LANES: usize = 32;

// The hot loops work in blocks of LANES, copied into locals and written back whole: the
// compiler then vectorises them without having to prove that the buffers (all in one
// worker, some of them adjacent parts of one row) do not overlap, which it fails to once
// the loops are inlined into the sweep and then falls back to scalar code.

/// `sum = a + b + c`: path costs summed into 16 bits.
#[inline(always)]
fn sum_of_three(sum: &mut [u16], a: &[u8], b: &[u8], c: &[u8]) {
    let n = sum.len();
    let (blocks, rest) = sum.as_chunks_mut::<LANES>();
    let inputs = a.as_chunks::<LANES>().0.iter();
    let inputs = inputs
        .zip(b.as_chunks::<LANES>().0)
        .zip(c.as_chunks::<LANES>().0);
    for (s, ((a, b), c)) in blocks.iter_mut().zip(inputs) {
        let (a, b, c) = (*a, *b, *c);
        let mut out = [0u16; LANES];
        for i in 0..LANES {
            out[i] = widened_sum(a[i], b[i], c[i]);
        }
        *s = out;
    }
    let done = n - rest.len();
    let tails = a[done..].iter().zip(&b[done..]).zip(&c[done..]);
    for (s, ((&a, &b), &c)) in rest.iter_mut().zip(tails) {
        *s = widened_sum(a, b, c);
    }
}

/// `sum += a + b`.
#[inline(always)]
fn add_two(sum: &mut [u16], a: &[u8], b: &[u8]) {
    let n = sum.len();
    let (blocks, rest) = sum.as_chunks_mut::<LANES>();
    let inputs = a
        .as_chunks::<LANES>()
        .0
        .iter()
        .zip(b.as_chunks::<LANES>().0);
    for (s, (a, b)) in blocks.iter_mut().zip(inputs) {
        let (a, b, mut out) = (*a, *b, *s);
        for i in 0..LANES {
            out[i] = out[i].wrapping_add(widened_sum(a[i], b[i], 0));
        }
        *s = out;
    }
    let done = n - rest.len();
    for (s, (&a, &b)) in rest.iter_mut().zip(a[done..].iter().zip(&b[done..])) {
        *s = s.wrapping_add(widened_sum(a, b, 0));
    }
}

/// `sum += stored`.
#[inline(always)]
fn add_stored(sum: &mut [u16], stored: &[u16]) {
    let n = sum.len();
    let (blocks, rest) = sum.as_chunks_mut::<LANES>();
    for (s, t) in blocks.iter_mut().zip(stored.as_chunks::<LANES>().0) {
        let (t, mut out) = (*t, *s);
        for i in 0..LANES {
            out[i] = out[i].wrapping_add(t[i]);
        }
        *s = out;
    }
    let done = n - rest.len();
    for (s, &t) in rest.iter_mut().zip(&stored[done..]) {
        *s = s.wrapping_add(t);
    }
}

/// `a + b + c` in 16 bits (cannot overflow; wrapping keeps checked builds vectorised).
#[inline(always)]
fn widened_sum(a: u8, b: u8, c: u8) -> u16 {
    u16::from(a)
        .wrapping_add(u16::from(b))
        .wrapping_add(u16::from(c))
}

/// The winner of one right pixel `x` from its sums over the search range, if it is kept.
#[inline(always)]
fn winner(sum: &mut [u16], x: usize, frame: &Frame) -> (u32, Option<Match>) {
    let c = frame.config;
    // The least sum and, on ties, the least index, in one vectorisable reduction of
    // `sum << bits | index`: in 16 bits where every sum fits (twice the lanes of 32).
    let packed = match frame.index_bits {
        Some(bits) => {
            let least = sum
                .iter()
                .zip(0u16..)
                .fold(u16::MAX, |m, (&s, i)| m.min(s << bits | i));
            let best = least & ((1 << bits) - 1);
            let cost = sum.get(usize::from(best)).copied().unwrap_or(u16::MAX);
            u32::from(cost) << 16 | u32::from(best)
        }
        None => sum
            .iter()
            .zip(0u32..)
            .fold(u32::MAX, |m, (&s, i)| m.min(u32::from(s) << 16 | i)),
    };
    (
        packed,
        kept(sum, packed, x, c.min_disparity, frame.width, c.uniqueness),
    )
}

/// The winner `packed` (`sum << 16 | index`) of right pixel `x` if it is kept.
#[inline(always)]
fn kept(
    sum: &mut [u16],
    packed: u32,
    x: usize,
    min_disparity: usize,
    width: usize,
    uniqueness: f32,
) -> Option<Match> {
    let n = sum.len();
    let best = (packed & 0xFFFF) as usize;
    // At an end of the range the true minimum may lie beyond it; a left pixel outside the
    // image is no match.
    if best == 0 || best + 1 >= n || x + min_disparity + best >= width {
        return None;
    }
    // The least sum more than one disparity away: the winner and its neighbours set aside
    // for one plain reduction over whole vectors (masks or split ranges leave the compiler
    // scalar code).
    let around: [u16; 3] = [sum[best - 1], sum[best], sum[best + 1]];
    sum[best - 1..=best + 1].fill(u16::MAX);
    let rival = sum.iter().fold(u16::MAX, |m, &s| m.min(s));
    sum[best - 1..=best + 1].copy_from_slice(&around);
    let rival = f32::from(rival);
    let cost = f32::from(sum[best]);
    if cost >= (1.0 - uniqueness) * rival {
        return None;
    }
    let (before, after) = (f32::from(sum[best - 1]), f32::from(sum[best + 1]));
    let curvature = before + after - 2.0 * cost;
    let offset = if curvature > 0.0 {
        (before - after) / (2.0 * curvature)
    } else {
        0.0
    };
    Some(Match {
        index: best as u16,
        disparity: (min_disparity + best) as f32 + offset,
        confidence: (rival - cost) / rival,
    })
}

/// Half the width and height of the refinement window: 9 × 5 pixels (it scores as 9 × 7
/// on the bench, for five rows instead of seven).
const REFINE_HALF_WIDTH: usize = 4;
const REFINE_HALF_HEIGHT: usize = 2;

/// Columns the refinement reads per window row: the window's 9 in whole 16-lane vectors.
const REFINE_LANES: usize = 16;

/// Disparity `d` of right pixel (`x`, `y`) refined by one Gauss–Newton step (Lucas & Kanade
/// 1981) on the sum of squared differences between the right window and the left one at
/// `x + d`, linearly interpolated, with each window's mean removed (so a brightness offset
/// between the cameras does not bias it). The census costs' parabola is pixel-accurate but
/// coarse below a pixel; the grey levels themselves resolve a tenth of one on textured
/// surfaces. The step is at most half a pixel: a larger one means the linear model failed.
/// Pixels whose window (or its match) is not wholly inside the image keep `d`.
///
/// With `k = ⌊d⌋`, `t = d − k`, `a = L(u + k)`, `b = L(u + k + 1)`, `g = b − a` and
/// `e = a + t·g − R(u)`, every sum the step needs is an integer sum over the window of
/// `a − R`, `g`, `(a − R)·g` and `g²`, plus `t` times another; they are summed per lane
/// over the window rows and across the lanes at the end.
#[inline(always)]
fn refine(frame: &Frame, x: usize, y: usize, d: f32) -> f32 {
    let width = frame.width;
    let k = d.floor();
    let (t, k) = (d - k, k as usize);
    let (Some(first), Some(rows)) = (
        x.checked_sub(REFINE_HALF_WIDTH),
        y.checked_sub(REFINE_HALF_HEIGHT),
    ) else {
        return d;
    };
    let rows = rows..y + REFINE_HALF_HEIGHT + 1;
    if first + k + REFINE_LANES + 1 > width || rows.end > frame.height {
        return d;
    }
    let inside: [i16; REFINE_LANES] =
        std::array::from_fn(|i| if i <= 2 * REFINE_HALF_WIDTH { -1 } else { 0 });
    let mut diff = [0i16; REFINE_LANES];
    let mut grad = [0i16; REFINE_LANES];
    let mut diff_grad = [0i32; REFINE_LANES];
    let mut grad_grad = [0i32; REFINE_LANES];
    for v in rows {
        let row = v * width + first;
        let right: [u8; REFINE_LANES] = frame.right_image[row..][..REFINE_LANES]
            .try_into()
            .unwrap_or([0; REFINE_LANES]);
        let left: [u8; REFINE_LANES + 1] = frame.left_image[row + k..][..REFINE_LANES + 1]
            .try_into()
            .unwrap_or([0; REFINE_LANES + 1]);
        for i in 0..REFINE_LANES {
            let a = i16::from(left[i]);
            let e = (a - i16::from(right[i])) & inside[i];
            let g = (i16::from(left[i + 1]) - a) & inside[i];
            diff[i] += e;
            grad[i] += g;
            diff_grad[i] += i32::from(e) * i32::from(g);
            grad_grad[i] += i32::from(g) * i32::from(g);
        }
    }
    let total = |v: &[i32]| v.iter().sum::<i32>() as f32;
    let n = ((2 * REFINE_HALF_WIDTH + 1) * (2 * REFINE_HALF_HEIGHT + 1)) as f32;
    let (diff, grad) = (total(&diff.map(i32::from)), total(&grad.map(i32::from)));
    let (diff_grad, grad_grad) = (total(&diff_grad), total(&grad_grad));
    // Σ(e − ē)(g − ḡ) and Σ(g − ḡ)², with e = (a − R) + t·g.
    let num = diff_grad + t * grad_grad - (diff + t * grad) * grad / n;
    let den = grad_grad - grad * grad / n;
    if den <= 1.0 {
        return d; // no texture along the rows: nothing to refine on
    }
    d + (-num / den).clamp(-0.5, 0.5)
}

#[derive(Debug, Clone, Copy)]
struct Penalties {
    p1: u8,
    p2: u8,
}

impl Penalties {
    fn of(config: &SgmConfig) -> Self {
        Self {
            p1: config.p1,
            p2: config.p2,
        }
    }

    /// One step along a path (eq. 13 above): the path's costs at a pixel from the pixel's
    /// matching `cost` and the path's costs and their least at the previous pixel (`None`
    /// where the path starts). Returns the least of the new costs.
    ///
    /// Path costs are padded, `[PAD, L(0), …, L(n − 1), PAD]` for `n` disparities, so that
    /// `L(d − 1)` and `L(d + 1)` exist for every `d` and the loop is whole vectors.
    #[inline(always)]
    fn step(self, cost: &[u8], previous: Option<(&[u8], u8)>, out: &mut [u8]) -> u8 {
        let n = cost.len();
        let out = &mut out[1..n + 1];
        match previous {
            None => {
                out.copy_from_slice(cost);
                out.iter().fold(u8::MAX, |m, &v| m.min(v))
            }
            Some((previous, previous_min)) => {
                let jump = previous_min.saturating_add(self.p2);
                let p1 = self.p1;
                // No underflow: every candidate is at least previous_min.
                let path = |c: u8, below: u8, same: u8, above: u8| {
                    let best = same
                        .min(below.saturating_add(p1))
                        .min(above.saturating_add(p1))
                        .min(jump);
                    c.saturating_add(best.wrapping_sub(previous_min))
                };
                // Whole blocks, read before they are written (see LANES).
                let mut least = [u8::MAX; LANES];
                let (blocks, rest) = out.as_chunks_mut::<LANES>();
                let costs = cost.as_chunks::<LANES>().0;
                for (j, (o, c)) in blocks.iter_mut().zip(costs).enumerate() {
                    let Some(p) = previous[j * LANES..].first_chunk::<{ LANES + 2 }>() else {
                        break;
                    };
                    let mut block = [0; LANES];
                    for i in 0..LANES {
                        block[i] = path(c[i], p[i], p[i + 1], p[i + 2]);
                        least[i] = least[i].min(block[i]);
                    }
                    *o = block;
                }
                let done = n - rest.len();
                let tail = previous[done..].windows(3).zip(&cost[done..]);
                for (o, (p, &c)) in rest.iter_mut().zip(tail) {
                    *o = path(c, p[0], p[1], p[2]);
                }
                let least = least.iter().fold(u8::MAX, |m, &v| m.min(v));
                rest.iter().fold(least, |m, &v| m.min(v))
            }
        }
    }
}

/// The padding of path costs: no cost is cheaper from beyond the search range.
const PAD: u8 = u8::MAX;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_step_follows_the_recurrence() {
        let p = Penalties { p1: 3, p2: 10 };
        let cost = [5, 1, 4, 7, 2];
        let previous = [PAD, 20, 9, 30, 30, 0, PAD];
        let mut out = [PAD; 7];
        let min = p.step(&cost, Some((&previous, 0)), &mut out);
        // Per d: min(prev[d], prev[d ± 1] + P1, min + P2) − min.
        let expected = [
            5 + 10, // least of 20, neighbour 9 + P1 = 12 and the jump 0 + P2 = 10
            1 + 9,
            4 + 10, // 9 + 3 = 12, jump 10
            7 + 3,  // prev[4] = 0, + P1
            2,
        ];
        assert_eq!(out[1..6], expected);
        assert_eq!((out[0], out[6]), (PAD, PAD), "the padding stays");
        assert_eq!(min, 2);
        // Where the path starts, it is the cost.
        assert_eq!(p.step(&cost, None, &mut out), 1);
        assert_eq!(out[1..6], cost);
    }

    #[test]
    fn the_winner_needs_a_unique_interior_minimum() {
        let config = SgmConfig {
            min_disparity: 10,
            num_disparities: 6,
            ..SgmConfig::default()
        };
        let frame = Frame {
            width: 100,
            height: 1,
            left: &[],
            right: &[],
            index_bits: index_bits(&config),
            left_image: &[],
            right_image: &[],
            config: &config,
        };
        let m = winner(&mut [50, 40, 20, 30, 50, 60], 0, &frame).1.unwrap();
        // Parabola through (1, 40), (2, 20), (3, 30): vertex at 2 + (40 − 30) / (2 · 30).
        assert!(
            (m.disparity - (12.0 + 1.0 / 6.0)).abs() < 1e-6,
            "{}",
            m.disparity
        );
        // The rival is 50 (40 is a neighbour of the winner): 1 − 20 / 50.
        assert!((m.confidence - 0.6).abs() < 1e-6, "{}", m.confidence);
        assert_eq!(m.index, 2);
        // A rival as good within 10 %: rejected; at an end of the range: rejected.
        assert!(winner(&mut [50, 40, 20, 30, 21, 60], 0, &frame).1.is_none());
        assert!(winner(&mut [10, 40, 20, 30, 50, 60], 0, &frame).1.is_none());
        assert!(winner(&mut [50, 40, 20, 30, 50, 6], 0, &frame).1.is_none());
        // The left pixel (x + 12) would be outside the image.
        assert!(winner(&mut [50, 40, 20, 30, 50, 60], 88, &frame)
            .1
            .is_none());
        assert!(winner(&mut [50, 40, 20, 30, 50, 60], 87, &frame)
            .1
            .is_some());
        // Flat: no match.
        assert!(winner(&mut [0; 6], 0, &frame).1.is_none());
    }
}
