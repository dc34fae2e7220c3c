//! What recognition and registration cost: the library build (model spin images and PCA),
//! then `find` of the test tee in cluttered scenes (60 % of it in view, 1 mm noise, a floor,
//! a box, a ball and a pipe around it; ~42 000 points), per model found, with the scene's
//! spin images timed apart, then `register` of two views without a guess.
//!
//! cargo run --release -p hmctr-spin-images --example match_bench -- \
//!     [--scenes 20] [--threads 1] [--samples 2000] [--hypotheses 5]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::*;
use hmctr_spin_images::{find, register, spin_images, LibraryConfig, MatchConfig, SpinLibrary};
use nalgebra::{Point3, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut scenes, mut threads, mut samples) = (20usize, 1usize, 2000usize);
    let mut hypotheses = MatchConfig::default().hypotheses;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--scenes" => scenes = value()?.parse()?,
            "--threads" => threads = value()?.parse()?,
            "--samples" => samples = value()?.parse()?,
            "--hypotheses" => hypotheses = value()?.parse()?,

            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let model = tee(RESOLUTION);
    let library_config = LibraryConfig {
        threads,
        ..LibraryConfig::default()
    };
    let mut build_ms = Vec::new();
    let mut library = None;
    for _ in 0..5 {
        let t = Instant::now();
        library = Some(SpinLibrary::build(&model, &library_config)?);
        build_ms.push(ms(t));
    }
    let library = library.ok_or("no library")?;
    println!(
        "library: {} images, {} components, {} bytes; build median {:.1} ms (5 runs)",
        library.len(),
        library.components(),
        library.to_bytes().len(),
        percentile(&mut build_ms, 0.5)
    );

    let config = MatchConfig {
        scene_samples: samples,
        hypotheses,
        threads,
        ..MatchConfig::default()
    };
    let mut rng = Rng::new(2024);
    let (mut find_ms, mut image_ms, mut per_found_ms) = (Vec::new(), Vec::new(), Vec::new());
    let (mut right, mut wrong, mut points) = (0, 0, 0);
    for case in 0..scenes as u64 {
        let axis = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).normalize();
        let angle = std::f64::consts::PI * rng.next_f32() as f64;
        let shift = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * 0.05;
        let truth = pose(axis.cast::<f64>() * angle, shift.cast());
        // Cut along the run, keeping the branch (see the recognition tests).
        let theta = rng.next_f32() * 0.75;
        let side = if rng.next_f32() < 0.5 { -1.0 } else { 1.0 };
        let cut = Vector3::new(0.0, side * theta.cos(), -theta.sin());
        let part = noisy(
            &transform(&keep_fraction(&model, &cut, 0.6), &truth),
            0.001,
            case,
        );
        let scene = merge(&[part, noisy(&clutter(RESOLUTION), 0.001, 1000 + case)]);
        points += scene.vertices.len();
        let t = Instant::now();
        let found = find(&library, &model, &scene, &config)?;
        let elapsed = ms(t);
        find_ms.push(elapsed);
        if !found.is_empty() {
            per_found_ms.push(elapsed / found.len() as f64);
        }
        for m in &found {
            let (rotation, _) = pose_error(&m.pose, &truth);
            if rotation.to_degrees() < 1.0 {
                right += 1
            } else {
                wrong += 1
            }
        }
        // The scene's share of spin images, on the same number of points.
        let vertices: Vec<u32> = (0..scene.vertices.len() as u32)
            .step_by((scene.vertices.len() / samples.max(1)).max(1))
            .take(samples)
            .collect();
        let t = Instant::now();
        spin_images(&scene, &vertices, &library_config.spin, threads)?;
        image_ms.push(ms(t));
    }
    println!(
        "find: {scenes} cluttered scenes of {} points on average, {samples} samples, {threads} thread(s): \
         {right} found right, {wrong} wrong, {} missed",
        points / scenes.max(1),
        scenes - right
    );
    println!(
        "  per scene      median {:.0} ms, p90 {:.0} ms",
        percentile(&mut find_ms, 0.5),
        percentile(&mut find_ms, 0.9)
    );
    println!(
        "  per model found median {:.0} ms, p90 {:.0} ms",
        percentile(&mut per_found_ms, 0.5),
        percentile(&mut per_found_ms, 0.9)
    );
    println!(
        "  of which scene spin images median {:.0} ms, p90 {:.0} ms",
        percentile(&mut image_ms, 0.5),
        percentile(&mut image_ms, 0.9)
    );

    // Registration: two views of the tee, a box and a ball, no guess.
    let world = merge(&[
        model.clone(),
        transform(
            &cuboid(Vector3::new(0.12, 0.1, 0.08), RESOLUTION),
            &pose(Vector3::new(0.0, 0.0, 0.5), Vector3::new(0.1, 0.2, -0.05)),
        ),
        transform(
            &sphere(0.06, RESOLUTION),
            &pose(Vector3::zeros(), Vector3::new(-0.15, -0.2, 0.0)),
        ),
    ]);
    let target = noisy(
        &crop(&view(&world, &Point3::new(0.3, -0.6, 0.6)), |p, _| {
            p.x < 0.12
        }),
        0.001,
        1,
    );
    let left = noisy(
        &crop(&view(&world, &Point3::new(-0.3, -0.6, 0.5)), |p, _| {
            p.x > -0.08
        }),
        0.001,
        2,
    );
    let source = transform(
        &left,
        &pose(Vector3::new(0.4, -1.0, 0.3), Vector3::new(0.2, 0.5, 1.4)),
    );
    let mut register_ms = Vec::new();
    let mut registered = 0;
    for _ in 0..5 {
        let t = Instant::now();
        registered += register(&source, &target, None, &config)?.is_some() as usize;
        register_ms.push(ms(t));
    }
    println!(
        "register: views of {} and {} points, no guess, {} source samples: median {:.0} ms (5 runs, {registered} registered)",
        source.vertices.len(),
        target.vertices.len(),
        config.source_samples,
        percentile(&mut register_ms, 0.5)
    );
    Ok(())
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

fn percentile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * q).round() as usize]
}
