//! Ray-cast cost with catalogue parts in the scene: a 640 × 480 view of the fittings scene
//! (tests/fittings.toml: floor, tee, pipe, two elbows, flange), and the torus segment's
//! intersection alone on rays that all cross its bounding sphere. One thread: a scene query
//! is serial; the renderers parallelise over rows.
//!
//! cargo run --release -p hmctr-scene --example ray_cast_bench -- [--frames 20] [--scene FILE]

use std::time::Instant;

use hmctr_scene::{Scene, Shape};
use nalgebra::{Point3, Unit, Vector3};

const WIDTH: usize = 640;
const HEIGHT: usize = 480;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fittings.toml").to_string();
    let mut frames = 20usize;
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--frames" => frames = value()?.parse()?,
            "--scene" => path = value()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let scene = Scene::load(&path)?;

    // A pinhole view from the sensor head's height at the parts, 66° across.
    let eye = Point3::new(0.2, 0.0, 1.4);
    let forward = (Point3::new(1.5, -0.1, 0.9) - eye).normalize();
    let right = forward.cross(&Vector3::z()).normalize();
    let up = right.cross(&forward);
    let focal = (WIDTH as f64 / 2.0) / (33f64.to_radians().tan());
    let rays: Vec<Unit<Vector3<f64>>> = (0..HEIGHT)
        .flat_map(|v| (0..WIDTH).map(move |u| (u, v)))
        .map(|(u, v)| {
            let x = u as f64 + 0.5 - WIDTH as f64 / 2.0;
            let y = HEIGHT as f64 / 2.0 - (v as f64 + 0.5);
            Unit::new_normalize(forward * focal + right * x + up * y)
        })
        .collect();
    let mut ms = Vec::with_capacity(frames);
    let (mut on_parts, mut brightness) = (0usize, 0.0);
    for _ in 0..frames.max(1) {
        let t = Instant::now();
        on_parts = 0;
        for d in &rays {
            if let Some(hit) = scene.ray_cast(&eye, d, 20.0) {
                brightness += scene.brightness(&hit);
                on_parts += usize::from(
                    scene
                        .parts()
                        .iter()
                        .any(|p| p.surfaces.contains(&hit.surface)),
                );
            }
        }
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let (median, p90, max) = percentiles(&mut ms);
    println!(
        "{path}: {WIDTH}×{HEIGHT} rays, {} surfaces, {on_parts} rays on parts: median {median:.1} ms \
         per view, p90 {p90:.1}, max {max:.1} ({:.0} ns per ray; {} views) [{brightness:.0}]",
        scene.surfaces().len(),
        median * 1e6 / rays.len() as f64,
        ms.len(),
    );

    // The elbow alone: rays from 2 m away aimed within its bounding sphere.
    let elbow = Shape::torus_segment(
        Point3::origin(),
        Vector3::x(),
        Vector3::y(),
        0.078,
        0.044,
        std::f64::consts::FRAC_PI_2,
    )?;
    let cylinder = Shape::cylinder(
        Point3::new(0.0, -0.1, 0.0),
        Point3::new(0.0, 0.1, 0.0),
        0.044,
    )?;
    let o = Point3::new(1.2, -0.9, 1.3);
    let aimed: Vec<Unit<Vector3<f64>>> = (0..10_000)
        .map(|i| {
            let f = i as f64;
            let target = Point3::new(
                0.12 * (f * 0.618).sin(),
                0.12 * (f * 0.377).cos(),
                0.12 * (f * 0.211).sin(),
            );
            Unit::new_normalize(target - o)
        })
        .collect();
    for (name, shape) in [("torus segment", &elbow), ("cylinder", &cylinder)] {
        let mut ns = Vec::with_capacity(50);
        let mut hits = 0;
        for _ in 0..50 {
            let t = Instant::now();
            hits = aimed
                .iter()
                .filter(|d| shape.intersect(&o, d, 10.0).is_some())
                .count();
            ns.push(t.elapsed().as_secs_f64() * 1e9 / aimed.len() as f64);
        }
        let (median, p90, max) = percentiles(&mut ns);
        println!(
            "{name}: median {median:.0} ns per intersect, p90 {p90:.0}, max {max:.0} \
             ({} rays, {hits} hits, 50 batches)",
            aimed.len()
        );
    }
    Ok(())
}

/// Median, 90th percentile and maximum (sorts `v`).
fn percentiles(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), at(1.0))
}
