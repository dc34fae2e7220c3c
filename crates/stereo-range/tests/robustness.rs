//! Bad input gives a typed error or a defined empty result, never a panic, and a frame
//! computed on one thread allocates nothing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use hmctr_stereo::StereoRig;
use hmctr_stereo_range::{Matcher, Paths, SgmConfig, StereoError};
use proptest::prelude::*;

/// Counts the allocations of the thread that asks (the test harness's threads allocate
/// at will meanwhile).
struct Counting;

thread_local! {
    static COUNT: Cell<Option<usize>> = const { Cell::new(None) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // try_with: the thread-local may be gone while a thread exits.
        let _ = COUNT.try_with(|c| c.set(c.get().map(|n| n + 1)));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn allocations<T>(f: impl FnOnce() -> T) -> (T, usize) {
    COUNT.with(|c| c.set(Some(0)));
    let out = f();
    (out, COUNT.with(|c| c.replace(None)).unwrap_or(0))
}

fn noise(n: usize, seed: u32) -> Vec<u8> {
    let mut x = seed | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x >> 24) as u8
        })
        .collect()
}

#[test]
fn computing_a_frame_allocates_nothing() {
    assert_eq!(
        allocations(|| drop(std::hint::black_box(vec![1u8; 8]))).1,
        1
    );
    for paths in [Paths::Three, Paths::Eight] {
        let config = SgmConfig {
            paths,
            ..SgmConfig::default()
        };
        let mut m = Matcher::new(config, 160, 120).unwrap();
        let right = noise(160 * 120, 3);
        // The left image sees everything 20 px further right.
        let left: Vec<u8> = (0..160 * 120)
            .map(|i| if i % 160 >= 20 { right[i - 20] } else { 0 })
            .collect();
        let (d, n) = allocations(|| m.compute(&left, &right).map(|d| d.valid()));
        assert_eq!(n, 0, "{paths:?}: allocations while computing");
        assert!(d.unwrap() > 10_000, "{paths:?}: the shift was matched");
    }
}

#[test]
fn a_shifted_texture_is_matched_at_its_shift() {
    let (w, h, shift) = (200, 60, 17);
    let right = noise(w * h, 9);
    let left: Vec<u8> = (0..w * h)
        .map(|i| if i % w >= shift { right[i - shift] } else { 0 })
        .collect();
    let mut m = Matcher::new(SgmConfig::default(), w, h).unwrap();
    let d = m.compute(&left, &right).unwrap();
    // Away from the borders, where windows are clamped; columns whose match is inside the
    // left image.
    let (columns, rows) = (4..w - shift - 5, 3..h - 3);
    let mut errors = Vec::new();
    for y in rows.clone() {
        for x in columns.clone() {
            errors.extend(d.at(x, y).map(|v| (v - shift as f32).abs()));
        }
    }
    assert!(
        errors.len() > columns.len() * rows.len() * 95 / 100,
        "{}",
        errors.len()
    );
    // An exact integer shift of the same pixels. The refinement interpolates linearly
    // between pixels, which white noise is not, so it strays a little from the integer.
    errors.sort_by(f32::total_cmp);
    let (median, worst) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    assert!(
        median < 0.02 && worst < 0.25,
        "median {median}, worst {worst}"
    );
    assert!(
        (0..h).all(|y| d.at(w - 1, y).is_none()),
        "the right border has no match"
    );
}

#[test]
fn wrong_sizes_and_settings_are_errors() {
    assert_eq!(
        Matcher::new(SgmConfig::default(), 0, 10).unwrap_err(),
        StereoError::EmptyImage {
            width: 0,
            height: 10
        }
    );
    let mut m = Matcher::new(SgmConfig::default(), 20, 10).unwrap();
    let e = m.compute(&[0; 200], &[0; 199]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "right image has 199 pixels, the matcher is for 20×10"
    );
    let bad = [
        SgmConfig {
            num_disparities: 2,
            ..SgmConfig::default()
        },
        SgmConfig {
            p1: 70,
            p2: 64,
            ..SgmConfig::default()
        },
        SgmConfig {
            p2: 240,
            ..SgmConfig::default()
        },
        SgmConfig {
            uniqueness: 1.0,
            ..SgmConfig::default()
        },
        SgmConfig {
            speckle_range: f32::NAN,
            ..SgmConfig::default()
        },
        SgmConfig {
            threads: 0,
            ..SgmConfig::default()
        },
    ];
    for config in bad {
        assert!(
            matches!(Matcher::new(config, 20, 10), Err(StereoError::Config(_))),
            "{config:?}"
        );
    }
    let eight = SgmConfig {
        paths: Paths::Eight,
        ..SgmConfig::default()
    };
    assert!(matches!(
        Matcher::new(eight, usize::MAX / 4, 8),
        Err(StereoError::TooLarge { .. })
    ));
}

#[test]
fn the_search_range_follows_the_depths() {
    let rig = StereoRig::bumblebee();
    let c = SgmConfig::for_depths(&rig, 1.0, 3.0).unwrap();
    // 1 … 3 m is 101.9 … 33.97 px; one to spare each side, the count a multiple of 16.
    assert_eq!((c.min_disparity, c.num_disparities), (32, 80));
    assert!(c.min_disparity as f64 + 1.0 <= rig.disparity_at(3.0));
    let last = (c.min_disparity + c.num_disparities - 1) as f64;
    assert!(last - 1.0 >= rig.disparity_at(1.0));
    for (near, far) in [(3.0, 1.0), (0.0, 2.0), (1.0, f64::NAN), (-1.0, 2.0)] {
        assert!(matches!(
            SgmConfig::for_depths(&rig, near, far),
            Err(StereoError::DepthRange { .. })
        ));
    }
}

#[test]
fn the_documented_buffer_sizes_hold() {
    // The figures in the matcher's module notes, 640 × 480 × 128 disparities.
    let mb = |paths| {
        let config = SgmConfig {
            paths,
            ..SgmConfig::default()
        };
        Matcher::new(config, 640, 480).unwrap().buffer_bytes() as f64 / 1e6
    };
    let (three, five, eight) = (mb(Paths::Three), mb(Paths::Five), mb(Paths::Eight));
    assert!((three - 6.2).abs() < 0.05, "three paths: {three} MB");
    assert!((five - 6.5).abs() < 0.05, "five paths: {five} MB");
    assert!(
        (eight - five - 78.6).abs() < 0.05,
        "eight paths: {eight} MB"
    );
}

fn image(kind: u8, n: usize, seed: u32) -> Vec<u8> {
    match kind {
        0 => vec![0; n],
        1 => vec![200; n],
        _ => noise(n, seed),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn no_panic_and_values_in_range_on_any_images(
        width in 1usize..48,
        height in 1usize..24,
        kinds in (0u8..3, 0u8..3),
        seed in any::<u32>(),
        min_disparity in 0usize..20,
        num_disparities in 3usize..40,
        paths in prop_oneof![Just(Paths::Three), Just(Paths::Five), Just(Paths::Eight)],
        threads in 1usize..4,
        refine in any::<bool>(),
    ) {
        let config = SgmConfig {
            min_disparity,
            num_disparities,
            paths,
            threads,
            refine,
            ..SgmConfig::default()
        };
        let n = width * height;
        let (left, right) = (image(kinds.0, n, seed), image(kinds.1, n, seed ^ 0x5555));
        let mut m = Matcher::new(config, width, height).unwrap();
        let d = m.compute(&left, &right).unwrap();
        prop_assert_eq!((d.width, d.height, d.values.len(), d.confidence.len()), (width, height, n, n));
        let (lo, hi) = (min_disparity as f32, (min_disparity + num_disparities) as f32);
        for (&v, &c) in d.values.iter().zip(&d.confidence) {
            prop_assert!(v.is_nan() || (lo..hi).contains(&v), "{} outside {}..{}", v, lo, hi);
            prop_assert!((0.0..=1.0).contains(&c));
            prop_assert!(!v.is_nan() || c == 0.0);
        }
        if kinds.0 < 2 && kinds.1 < 2 {
            // Constant images (black, or grey): nothing to match.
            prop_assert_eq!(d.valid(), 0);
        }
        // A wrong-sized image is an error, not a panic.
        prop_assert!(m.compute(&left[..n - 1], &right).is_err());
    }
}
