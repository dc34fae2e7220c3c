//! What fusion costs on full-size views: eight 640 × 480 range images of the mock-up (the
//! shapes of config/scene/mockup.toml: floor, back wall, table, grid panel, 3- and 2-inch
//! pipes; perfect range, the Bumblebee's intrinsics, from the sensor head's side of the
//! table) integrated at 4 mm voxels, then marching cubes; also one view's grid mesh and its
//! decimation. Prints medians and percentiles over repeated runs, and the volume's bytes.
//!
//! cargo run --release -p hmctr-surface --example fusion_bench -- \
//!     [--rounds 3] [--voxel 0.004] [--ply fused.ply]

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use common::{looking_at, render, scene_of, Pinhole, Scene, Shape};
use hmctr_surface::{ply, FusionConfig, GridMeshConfig, Mesh, TsdfVolume};
use nalgebra::{Point3, Vector3};

/// config/scene/mockup.toml's surfaces, in the Titan II world frame (x forward, z up), m.
fn mockup() -> Scene {
    scene_of(vec![
        Shape::plane(Point3::origin(), Vector3::z()),
        Shape::plane(Point3::new(2.6, 0.0, 0.0), -Vector3::x()),
        Shape::cuboid(Point3::new(1.55, 0.0, 0.4), Vector3::new(0.7, 1.8, 0.8)),
        Shape::panel(
            Point3::new(2.4, 0.0, 1.3),
            -Vector3::x(),
            Vector3::z(),
            1.0,
            0.8,
        ),
        Shape::cylinder(
            Point3::new(1.45, -0.7, 1.18),
            Point3::new(1.45, 0.7, 1.18),
            0.04445,
        ),
        Shape::cylinder(
            Point3::new(1.65, -0.45, 0.8),
            Point3::new(1.65, -0.45, 1.5),
            0.03015,
        ),
    ])
}

/// "median m (p10 a, p90 b, max c) ms over n".
fn summary(mut ms: Vec<f64>) -> String {
    ms.sort_by(f64::total_cmp);
    let at = |q: f64| ms[((ms.len() - 1) as f64 * q).round() as usize];
    format!(
        "median {:.1} ms (p10 {:.1}, p90 {:.1}, max {:.1}; {} runs)",
        at(0.5),
        at(0.1),
        at(0.9),
        at(1.0),
        ms.len()
    )
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let out = f();
    (out, t.elapsed().as_secs_f64() * 1e3)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut rounds, mut voxel, mut save) = (3usize, 0.004f32, None);
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--rounds" => rounds = value()?.parse()?,
            "--voxel" => voxel = value()?.parse()?,
            "--ply" => save = Some(value()?),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let scene = mockup();
    let cam = Pinhole::bumblebee();
    // The pipes on the table seen from an arc on the arm's side, head height 1.6 … 1.9 m.
    let target = Point3::new(1.5, -0.1, 1.05);
    let poses: Vec<_> = (0..8)
        .map(|k| {
            let a = (-60.0 + 120.0 * k as f64 / 7.0f64).to_radians();
            let eye = Point3::new(
                1.5 - 1.3 * a.cos(),
                -0.1 + 1.3 * a.sin(),
                1.6 + 0.3 * (k % 2) as f64,
            );
            looking_at(eye, target)
        })
        .collect();
    let images: Vec<_> = poses.iter().map(|p| render(&scene, &cam, p)).collect();
    let valid: usize = images.iter().map(|i| i.valid()).sum();
    println!(
        "mock-up: {} views of {}×{}, {:.0} % of pixels with range",
        images.len(),
        cam.width,
        cam.height,
        100.0 * valid as f64 / (images.len() * cam.width * cam.height) as f64
    );

    let config = FusionConfig {
        voxel_m: voxel,
        truncation_m: 3.0 * voxel,
        max_bytes: 1 << 30,
    };
    let mut integrate_ms = Vec::new();
    let (mut points, mut updates) = (0, 0);
    let mut last = None;
    for _ in 0..rounds.max(1) {
        let mut volume = TsdfVolume::new(config)?;
        for (image, pose) in images.iter().zip(&poses) {
            let (stats, ms) = timed(|| volume.integrate(image, pose));
            let stats = stats?;
            if stats.memory_capped() {
                return Err("the 1 GiB cap was reached".into());
            }
            points += stats.points_integrated;
            updates += stats.voxels_updated;
            integrate_ms.push(ms);
        }
        last = Some(volume);
    }
    let volume = last.ok_or("no rounds")?;
    println!(
        "integrate one view ({} mm voxels, {} mm band): {} ({:.1} voxel updates per point)",
        voxel * 1e3,
        config.truncation_m * 1e3,
        summary(integrate_ms),
        updates as f64 / points as f64
    );
    println!(
        "volume after {} views: {} blocks, {:.1} MiB (peak: blocks are never freed)",
        images.len(),
        volume.blocks(),
        volume.bytes() as f64 / (1 << 20) as f64
    );
    let mut mc_ms = Vec::new();
    let mut fused = Mesh::default();
    for _ in 0..rounds.max(1) {
        let (mesh, ms) = timed(|| volume.extract_mesh());
        fused = mesh;
        mc_ms.push(ms);
    }
    println!(
        "marching cubes: {} ({} vertices, {} triangles)",
        summary(mc_ms),
        fused.vertices.len(),
        fused.triangles.len()
    );

    let grid = GridMeshConfig::default();
    let mut mesh_ms = Vec::new();
    let mut decimate_ms = Vec::new();
    let mut view = Mesh::default();
    for _ in 0..rounds.max(1) {
        for image in &images {
            let (mesh, ms) = timed(|| Mesh::from_range_image(image, &grid));
            view = mesh?;
            mesh_ms.push(ms);
            let (_, ms) = timed(|| view.decimated(voxel));
            decimate_ms.push(ms);
        }
    }
    println!(
        "grid mesh of one view: {} (last: {} vertices)",
        summary(mesh_ms),
        view.vertices.len()
    );
    println!(
        "decimate one view's mesh to {} mm: {}",
        voxel * 1e3,
        summary(decimate_ms)
    );

    if let Some(path) = save {
        let mut out = std::io::BufWriter::new(std::fs::File::create(&path)?);
        ply::write_mesh(&fused, &mut out)?;
        println!("saved the fused mesh to {path}");
    }
    Ok(())
}
