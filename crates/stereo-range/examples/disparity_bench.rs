//! Speed and accuracy of the semi-global matcher on one thread: median and 90th-percentile
//! milliseconds per frame, and the Middlebury scores (bad-0.5 %, bad-1 %, holes %) against
//! ground truth.
//!
//! cargo run --release -p hmctr-stereo-range --example disparity_bench -- \
//!     [--frames 10] [--paths 3|5|8] [--threads 1] [--write DIR] [--read DIR]...
//!     [--p1 8] [--p2 48] [--uniqueness 0.1] [--no-refine] [--max-lr 1|none] [--disparities 128]
//!     [--speckle 100]
//!
//! Without `--read` it renders `--frames` pairs of the mock-up (config/scene/mockup.toml)
//! from the sensor head at varied poses, with the truth by ray casting (non-occluded pixels
//! only); `--write DIR` saves them as `NNNN-left.pgm`, `NNNN-right.pgm` and `NNNN-truth.pfm`
//! (Middlebury layout) for `bench/opencv_sgbm.py`. `--read DIR` (repeatable) scores the pairs
//! of a directory written so, e.g. the Motorcycle pair that script writes. The search range
//! is OpenCV's in that script: disparities 0 … 127.
//!
//! Besides wall-clock time it prints the thread's CPU time per frame (Linux's schedstat, to
//! a scheduler tick or so), which a busy shared machine inflates much less; the script
//! prints both the same way.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hmctr_scene::Scene;
use hmctr_stereo::{camera_looking_at, pair_paths, read_pgm, write_pair, SimCamera, SimConfig};
use hmctr_stereo_range::truth::Truth;
use hmctr_stereo_range::{bad_pixels, pfm, Matcher, Paths, SgmConfig};
use nalgebra::{Point3, Vector3};

/// One stereo pair with its ground truth (NaN: none).
struct Pair {
    width: usize,
    height: usize,
    left: Vec<u8>,
    right: Vec<u8>,
    truth: Vec<f32>,
}

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let (mut frames, mut write, mut reads) = (10usize, None, Vec::new());
    let mut config = SgmConfig::default();
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--frames" => frames = value()?.parse()?,
            "--threads" => config.threads = value()?.parse()?,
            "--paths" => {
                config.paths = match value()?.as_str() {
                    "3" => Paths::Three,
                    "5" => Paths::Five,
                    "8" => Paths::Eight,
                    other => return Err(format!("--paths 3, 5 or 8, not {other}").into()),
                }
            }
            "--p1" => config.p1 = value()?.parse()?,
            "--p2" => config.p2 = value()?.parse()?,
            "--uniqueness" => config.uniqueness = value()?.parse()?,
            "--no-refine" => config.refine = false,
            "--disparities" => config.num_disparities = value()?.parse()?,
            "--speckle" => config.speckle_size = value()?.parse()?,
            "--max-lr" => config.max_lr_difference = value()?.parse().ok(),
            "--write" => write = Some(PathBuf::from(value()?)),
            "--read" => reads.push(PathBuf::from(value()?)),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    if reads.is_empty() {
        let pairs = render_mockup(frames.max(1))?;
        if let Some(dir) = &write {
            save(dir, &pairs)?;
            println!(
                "wrote {} pairs and their truth to {}",
                pairs.len(),
                dir.display()
            );
        }
        score("mock-up", &pairs, config)?;
    } else {
        for dir in &reads {
            score(&dir.display().to_string(), &load(dir)?, config)?;
        }
    }
    Ok(())
}

/// The mock-up from the sensor head (about 1.3 m up) at the table with the pipes, about 2 m
/// away, from poses spread over ±0.3 m sideways and ±0.1 m in height.
fn render_mockup(frames: usize) -> Result<Vec<Pair>, Error> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scene/mockup.toml"
    );
    let scene = Scene::load(path)?;
    let camera = SimCamera::new(scene.clone(), SimConfig::default());
    let rig = camera.config().rig;
    let k = rig.intrinsics;
    (0..frames)
        .map(|i| {
            let t = i as f64 / frames as f64;
            let phase = std::f64::consts::TAU * t;
            let eye = Point3::new(-0.3, 0.3 * phase.sin(), 1.3 + 0.1 * (2.0 * phase).cos());
            let target = Point3::new(1.55, 0.15 * phase.cos(), 1.0);
            let pose = camera_looking_at(&eye, &target, &Vector3::z());
            let (mut left, mut right) = (vec![0; k.pixels()], vec![0; k.pixels()]);
            camera.render(&pose, i as u64, &mut left, &mut right)?;
            let truth = Truth::render(&scene, &rig, &pose, camera.config().max_range);
            Ok(Pair {
                width: k.width,
                height: k.height,
                left,
                right,
                truth: truth.non_occluded(),
            })
        })
        .collect()
}

/// CPU time this thread has run, ns (Linux).
fn thread_cpu_ns() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    stat.split_whitespace().next()?.parse().ok()
}

fn truth_path(dir: &Path, number: u64) -> PathBuf {
    dir.join(format!("{number:04}-truth.pfm"))
}

fn save(dir: &Path, pairs: &[Pair]) -> Result<(), Error> {
    std::fs::create_dir_all(dir)?;
    for (i, p) in pairs.iter().enumerate() {
        write_pair(dir, i as u64, p.width, p.height, &p.left, &p.right)?;
        std::fs::write(
            truth_path(dir, i as u64),
            pfm::encode(p.width, p.height, &p.truth)?,
        )?;
    }
    Ok(())
}

/// Pairs 0, 1, … of `dir`, up to the first number missing.
fn load(dir: &Path) -> Result<Vec<Pair>, Error> {
    let mut pairs = Vec::new();
    for number in 0.. {
        let (l, r) = pair_paths(dir, number);
        if !l.exists() {
            break;
        }
        let (left, right) = (read_pgm(&l)?, read_pgm(&r)?);
        let truth = pfm::decode(&std::fs::read(truth_path(dir, number))?)?;
        if (left.width, left.height) != (right.width, right.height)
            || (truth.width, truth.height) != (left.width, left.height)
        {
            return Err(format!("pair {number} in {}: sizes differ", dir.display()).into());
        }
        pairs.push(Pair {
            width: left.width,
            height: left.height,
            left: left.pixels,
            right: right.pixels,
            truth: truth.values,
        });
    }
    if pairs.is_empty() {
        return Err(format!("no pairs in {}", dir.display()).into());
    }
    Ok(pairs)
}

/// Matches every pair (several times if there are few, for the timing) and prints the scores
/// pooled over the pairs.
fn score(name: &str, pairs: &[Pair], config: SgmConfig) -> Result<(), Error> {
    let mut matcher: Option<Matcher> = None;
    let (mut ms, mut cpu_ms) = (Vec::new(), Vec::new());
    let (mut truth, mut bad_half, mut bad_one, mut holes) = (0, 0, 0, 0);
    let runs = 10usize.div_ceil(pairs.len());
    for p in pairs {
        let m = match &mut matcher {
            Some(m) if (m.config(), p.width, p.height) == (&config, p.width, p.height) => m,
            slot => slot.insert(Matcher::new(config, p.width, p.height)?),
        };
        for _ in 0..runs {
            let (t, cpu) = (Instant::now(), thread_cpu_ns());
            m.compute(&p.left, &p.right)?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            if let (Some(a), Some(b)) = (cpu, thread_cpu_ns()) {
                cpu_ms.push((b - a) as f64 / 1e6);
            }
        }
        let d = m.compute(&p.left, &p.right)?;
        let half = bad_pixels(d, &p.truth, 0.5)?;
        let one = bad_pixels(d, &p.truth, 1.0)?;
        truth += half.with_truth;
        bad_half += half.bad;
        bad_one += one.bad;
        holes += half.holes;
    }
    ms.sort_by(f64::total_cmp);
    cpu_ms.sort_by(f64::total_cmp);
    let percent = |n: usize| 100.0 * n as f64 / truth.max(1) as f64;
    let p = &pairs[0];
    let bytes = matcher.as_ref().map_or(0, Matcher::buffer_bytes);
    println!(
        "{name}: {} pairs {}×{}, {:?} paths, {} thread(s), {:.1} MB of buffers",
        pairs.len(),
        p.width,
        p.height,
        config.paths,
        config.threads,
        bytes as f64 / 1e6
    );
    let median = |v: &[f64]| v.get(v.len() / 2).copied().unwrap_or(f64::NAN);
    let p90 = |v: &[f64]| v.get(v.len() * 9 / 10).copied().unwrap_or(f64::NAN);
    println!(
        "  {:.1} ms median, {:.1} ms p90 per frame ({} runs); CPU {:.1} ms median, {:.1} ms p90",
        median(&ms),
        p90(&ms),
        ms.len(),
        median(&cpu_ms),
        p90(&cpu_ms)
    );
    println!(
        "  bad-0.5 {:.2} %  bad-1 {:.2} %  holes {:.2} %  bad-0.5 + holes {:.2} %",
        percent(bad_half),
        percent(bad_one),
        percent(holes),
        percent(bad_half + holes)
    );
    Ok(())
}
