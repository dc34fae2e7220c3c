//! Recognition as the issue measures it (#12): rendered views of the catalogue's parts at
//! random poses, 0.6–2.5 m from the simulated Bumblebee (its noise), on a table with clutter
//! (boxes, and in half the views a second part of another kind) and, in half the views, a
//! board partly in front. Each view goes through the autoscan's own path — dense stereo, the
//! TSDF, marching cubes — and the part's kind is searched for in all its sizes, on one
//! thread. Success: the best match of that kind is the right size at an ADD-S under 10 % of
//! the part's outside diameter. Prints every trial, then per kind the success rate and the
//! median and p90 search time per part.
//!
//!     cargo run --release -p hmctr-autoscan --example recognition_bench -- \
//!         [--trials N] [--seed S] [--kinds tee,elbow90,…] [--write DIR] [--diagnose]
//!
//! `--diagnose` adds, under each trial, what each stage made of the true entry (see
//! `hmctr_spin_images::Diagnosis`): scene points on the part and the fraction of the model
//! visible, samples on the part, correct correspondences, ICP and verification from the true
//! pose (and its continuation), each RANSAC hypothesis's inliers and error after ICP, and
//! every size that was found.
//!
//! `--write DIR` leaves what a peer needs to run on the same views (scripts/bench-recognition.sh
//! runs Open3D's FPFH + RANSAC + ICP on them): `views/<n>.ply` (the view's surface, normals
//! on), `models/<kind>-<size>.ply` (each model in its part frame) and `truth.txt` (one line a
//! view: n, kind, size in inches, outside diameter m, the part frame's position m and
//! orientation w x y z in the world).

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::time::Instant;

use common::noise;
use hmctr_autoscan::{model_mesh, Entry, Recogniser, RecogniserConfig, ViewFusion};
use hmctr_parts::{NominalSize, Part, PartKind};
use hmctr_scene::{Scene, Shape, Surface};
use hmctr_spin_images::{add_s, Diagnosis, XorShift};
use hmctr_stereo::{camera_looking_at, SimCamera, SimConfig, StereoRig};
use hmctr_stereo_range::SgmConfig;
use hmctr_surface::{ply, FusionConfig, Mesh};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector4};

const TABLE_TOP: f64 = 0.8;
/// The success bound on ADD-S, as a fraction of the outside diameter.
const ADD_S_BOUND: f64 = 0.1;

struct Args {
    trials: usize,
    seed: u64,
    kinds: Vec<PartKind>,
    write: Option<std::path::PathBuf>,
    diagnose: bool,
}

fn args() -> Result<Args, String> {
    let mut a = Args {
        trials: 50,
        seed: 1,
        kinds: PartKind::ALL.to_vec(),
        write: None,
        diagnose: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--trials" => a.trials = value()?.parse().map_err(|e| format!("--trials: {e}"))?,
            "--seed" => a.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--kinds" => {
                a.kinds = value()?
                    .split(',')
                    .map(|k| PartKind::parse(k).map_err(|e| format!("--kinds: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--write" => a.write = Some(value()?.into()),
            "--diagnose" => a.diagnose = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(a)
}

fn unit(rng: &mut XorShift) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

fn between(rng: &mut XorShift, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * unit(rng)
}

/// A rotation uniform over SO(3): a normalised 4-D Gaussian (Box–Muller).
fn any_rotation(rng: &mut XorShift) -> UnitQuaternion<f64> {
    let mut gauss = || {
        let (u, v) = (unit(rng).max(1e-12), unit(rng));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(Vector4::new(
        gauss(),
        gauss(),
        gauss(),
        gauss(),
    )))
}

/// The part of `kind` and `size` with the centre of its model at `centre`, turned by `rotation`;
/// and its model's radius about that centre.
fn part_at(
    kind: PartKind,
    size: NominalSize,
    centre: Point3<f64>,
    rotation: UnitQuaternion<f64>,
    fusion: &FusionConfig,
) -> (Part, f64) {
    let template = Entry { kind, size }.template();
    let model = model_mesh(&template, fusion).expect("the catalogue's models build");
    let c = model
        .vertices
        .iter()
        .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
        / model.vertices.len() as f64;
    let radius = model
        .vertices
        .iter()
        .map(|p| (p.coords.cast::<f64>() - c).norm())
        .fold(0.0, f64::max);
    let part = Part {
        position: centre - rotation * c,
        orientation: rotation,
        ..template
    };
    (part, radius)
}

/// One trial's scene: floor, table, the part, clutter and maybe a board in front; the camera.
struct View {
    scene: Scene,
    part: Part,
    camera: Isometry3<f64>,
    distance: f64,
    occluded: bool,
    second: Option<PartKind>,
}

fn view(rng: &mut XorShift, kind: PartKind, n: usize, fusion: &FusionConfig) -> View {
    let size = NominalSize::ALL[rng.below(NominalSize::ALL.len())];
    let rotation = any_rotation(rng);
    // Its radius first, to set it clear of the table.
    let (_, radius) = part_at(kind, size, Point3::origin(), rotation, fusion);
    let centre = Point3::new(
        1.6 + between(rng, -0.1, 0.1),
        between(rng, -0.2, 0.2),
        TABLE_TOP + radius + 0.01,
    );
    let (part, radius) = part_at(kind, size, centre, rotation, fusion);
    let mut scene = common::floor_and_table(1.6, TABLE_TOP, [0.45, 0.7]);
    scene.place("part", part, noise(5 + n as u32)).unwrap();
    // Clutter: two boxes beside it.
    for b in 0..2 {
        let half = Vector3::new(
            between(rng, 0.025, 0.07),
            between(rng, 0.025, 0.07),
            between(rng, 0.025, 0.07),
        );
        let angle = between(rng, 0.0, std::f64::consts::TAU);
        let reach = radius + half.norm() + between(rng, 0.02, 0.15);
        let at = Point3::new(
            centre.x + reach * angle.cos(),
            centre.y + reach * angle.sin(),
            TABLE_TOP + half.z,
        );
        scene.push(Surface {
            name: format!("box{b}"),
            shape: Shape::cuboid(
                at,
                UnitQuaternion::from_euler_angles(0.0, 0.0, between(rng, 0.0, 1.6)),
                half,
            )
            .unwrap(),
            texture: noise(20 + b),
        });
    }
    // In half the views, a second part of another kind.
    let second = (rng.below(2) == 0).then(|| {
        let others: Vec<PartKind> = PartKind::ALL.into_iter().filter(|k| *k != kind).collect();
        let other = others[rng.below(others.len())];
        let size = NominalSize::ALL[rng.below(NominalSize::ALL.len())];
        let rotation = any_rotation(rng);
        let (_, r) = part_at(other, size, Point3::origin(), rotation, fusion);
        let angle = between(rng, 0.0, std::f64::consts::TAU);
        let reach = radius + r + between(rng, 0.05, 0.2);
        let at = Point3::new(
            centre.x + reach * angle.cos(),
            centre.y + reach * angle.sin(),
            TABLE_TOP + r + 0.01,
        );
        let (p, _) = part_at(other, size, at, rotation, fusion);
        scene.place("second", p, noise(40)).unwrap();
        other
    });
    // The camera: 0.6–2.5 m away, from the operator's side, 20–55° above the table.
    let distance = between(rng, 0.6, 2.5);
    let azimuth = between(rng, -1.0, 1.0);
    let elevation = between(rng, 0.35, 0.95);
    let eye = centre
        + distance
            * Vector3::new(
                -elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            );
    let camera = camera_looking_at(&eye, &centre, &Vector3::z());
    // In half the views, a board between, covering a side of the part.
    let occluded = rng.below(2) == 0;
    if occluded {
        let towards = (eye - centre).normalize();
        let side = towards.cross(&Vector3::z()).normalize();
        let sign = if rng.below(2) == 0 { 1.0 } else { -1.0 };
        let at = centre + 0.4 * (eye - centre) + sign * side * radius * between(rng, 0.3, 0.6);
        scene.push(Surface {
            name: "board".into(),
            shape: Shape::cuboid(
                at,
                UnitQuaternion::face_towards(&towards, &Vector3::z()),
                Vector3::new(0.5 * radius, 1.5 * radius, 0.004),
            )
            .unwrap(),
            texture: noise(60),
        });
    }
    View {
        scene,
        part,
        camera,
        distance,
        occluded,
        second,
    }
}

fn iso(p: &Part) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(p.position.coords), p.orientation)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn write_ply(path: &std::path::Path, mesh: &Mesh) -> std::io::Result<()> {
    let mut bytes = Vec::new();
    ply::write_mesh(mesh, &mut bytes).map_err(std::io::Error::other)?;
    std::fs::write(path, bytes)
}

fn print_diagnosis(d: &Diagnosis, continuation: f64) {
    println!(
        "      scene {} pts, {} on part ({} and {} rough), visible {:.2}; samples {} ({} on part); \
         corr {} ({} correct); truth: {}, continuation {:.2}",
        d.scene_points,
        d.on_part,
        d.rough,
        d.rough_on_part,
        d.visible,
        d.samples,
        d.samples_on_part,
        d.correspondences,
        d.correct,
        d.at_truth.map_or("ICP failed".to_string(), |(rms, ov)| format!(
            "rms {:.2} mm overlap {:.2}",
            rms * 1e3,
            ov
        )),
        continuation
    );
    let hyps: Vec<String> = d
        .hypotheses
        .iter()
        .map(|h| {
            let r = h
                .refined
                .map_or("ICP failed".to_string(), |(e, rms, ov, ok)| {
                    format!(
                        "err {:.0} mm rms {:.2} ov {:.2}{}",
                        e * 1e3,
                        rms * 1e3,
                        ov,
                        if ok { " pass" } else { "" }
                    )
                });
            format!("{}/{} {r}", h.correct, h.inliers)
        })
        .collect();
    println!("      hypotheses (correct/inliers): [{}]", hyps.join("; "));
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = args()?;
    let fusion = FusionConfig::default();
    let rig = StereoRig::bumblebee();
    let entries: Vec<Entry> = args
        .kinds
        .iter()
        .flat_map(|&kind| NominalSize::ALL.map(|size| Entry { kind, size }))
        .collect();
    let built = Instant::now();
    let (recogniser, _) =
        Recogniser::new(&entries, RecogniserConfig::with_threads(fusion, 1), &|_| {
            None
        })?;
    println!(
        "{} models and libraries built in {:.1} s (one thread)",
        entries.len(),
        built.elapsed().as_secs_f64()
    );
    if let Some(dir) = &args.write {
        std::fs::create_dir_all(dir.join("views"))?;
        std::fs::create_dir_all(dir.join("models"))?;
        for e in &entries {
            let mesh = model_mesh(&e.template(), &fusion)?;
            write_ply(
                &dir.join("models")
                    .join(format!("{}-{}.ply", e.kind, e.size.inches())),
                &mesh,
            )?;
        }
    }
    let mut truth_file = match &args.write {
        Some(dir) => Some(std::fs::File::create(dir.join("truth.txt"))?),
        None => None,
    };
    let mut rng = XorShift::new(args.seed);
    // Per kind: successes, trials, search ms.
    let mut tally: Vec<(PartKind, usize, usize, Vec<f64>)> =
        args.kinds.iter().map(|&k| (k, 0, 0, Vec::new())).collect();
    println!(
        "trial kind     size  dist m  occl  second    found                     ADD-S mm  bound mm  ms    ok"
    );
    for n in 0..args.trials {
        let k = n % args.kinds.len();
        let kind = args.kinds[k];
        let v = view(&mut rng, kind, n, &fusion);
        let near = (v.distance - 0.7).max(0.3);
        let sgm = SgmConfig {
            threads: 1,
            ..SgmConfig::for_depths(&rig, near, v.distance + 2.0)?
        };
        let camera = SimCamera::new(
            v.scene,
            SimConfig {
                threads: 1,
                noise_seed: n as u64 + 1,
                ..SimConfig::default()
            },
        );
        let pixels = rig.intrinsics.pixels();
        let (mut left, mut right) = (vec![0u8; pixels], vec![0u8; pixels]);
        camera.render(&v.camera, n as u64, &mut left, &mut right)?;
        let mut views = ViewFusion::new(rig, sgm, fusion)?;
        views.add_view(&left, &right, &v.camera, None)?;
        let surface = views.surface();
        let wanted: Vec<Entry> = NominalSize::ALL.map(|size| Entry { kind, size }).to_vec();
        let t0 = Instant::now();
        let found = recogniser.find(&surface, Some(wanted.as_slice()), &|| false)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let od = v.part.dimensions().outer_diameter;
        let model = model_mesh(&v.part, &fusion)?;
        let best = found.iter().find(|f| f.part.kind == kind);
        let err = best.and_then(|b| add_s(&model, &iso(&v.part), &iso(&b.part)));
        let ok = best.is_some_and(|b| b.part.size == v.part.size)
            && err.is_some_and(|e| e < ADD_S_BOUND * od);
        let t = &mut tally[k];
        t.1 += usize::from(ok);
        t.2 += 1;
        t.3.push(ms);
        println!(
            "{n:>5} {:<8} {:>4}  {:>6.2}  {:<4}  {:<8}  {:<24}  {:>8}  {:>8.1}  {ms:>5.0} {}",
            kind.name(),
            v.part.size.inches(),
            v.distance,
            if v.occluded { "yes" } else { "no" },
            v.second.map_or("-", |k| k.name()),
            best.map_or("nothing".to_string(), |b| format!(
                "{} in, score {:.2}",
                b.part.size.inches(),
                b.score
            )),
            err.map_or("-".to_string(), |e| format!("{:.1}", e * 1e3)),
            ADD_S_BOUND * od * 1e3,
            if ok { "yes" } else { "no" },
        );
        if args.diagnose {
            let entry = Entry {
                kind,
                size: v.part.size,
            };
            if let Some((d, cont)) = recogniser.diagnose(&surface, entry, &iso(&v.part))? {
                print_diagnosis(&d, cont);
            }
            let sizes: Vec<String> = found
                .iter()
                .map(|f| format!("{} in {:.2}", f.part.size.inches(), f.score))
                .collect();
            println!("      found: [{}]", sizes.join(", "));
        }
        if let (Some(dir), Some(f)) = (&args.write, truth_file.as_mut()) {
            write_ply(&dir.join("views").join(format!("{n}.ply")), &surface)?;
            let p = v.part.position;
            let q = v.part.orientation;
            writeln!(
                f,
                "{n} {} {} {od} {} {} {} {} {} {} {}",
                kind.name(),
                v.part.size.inches(),
                p.x,
                p.y,
                p.z,
                q.w,
                q.i,
                q.j,
                q.k
            )?;
        }
    }
    println!("\nkind      trials  success  median ms  p90 ms");
    let (mut all_ok, mut all_n, mut all_ms) = (0, 0, Vec::new());
    for (kind, ok, n, ms) in &mut tally {
        ms.sort_by(f64::total_cmp);
        println!(
            "{:<8}  {n:>6}  {:>6.0} %  {:>9.0}  {:>6.0}",
            kind.name(),
            100.0 * *ok as f64 / (*n).max(1) as f64,
            percentile(ms, 0.5),
            percentile(ms, 0.9)
        );
        all_ok += *ok;
        all_n += *n;
        all_ms.extend(ms.iter().copied());
    }
    all_ms.sort_by(f64::total_cmp);
    println!(
        "{:<8}  {all_n:>6}  {:>6.0} %  {:>9.0}  {:>6.0}",
        "all",
        100.0 * all_ok as f64 / all_n.max(1) as f64,
        percentile(&all_ms, 0.5),
        percentile(&all_ms, 0.9)
    );
    Ok(())
}
