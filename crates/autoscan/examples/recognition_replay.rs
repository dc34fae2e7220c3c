//! Replays views that `recognition_bench --write DIR` left, without rendering or stereo:
//! the quick loop for changing the matcher. For each view (all, or `--only 3,7,…`) it
//! searches the part's kind in all sizes, prints the outcome as the bench judges it, and
//! with `--diagnose` what each stage made of the true entry.
//!
//!     cargo run --release -p hmctr-autoscan --example recognition_replay -- DIR \
//!         [--only N,…] [--diagnose] [--samples N] [--smooth-radius M|none] \
//!         [--min-overlap F] [--max-rms M] [--bin M] [--width N] [--icp-points N] [--no-planes]

use std::time::Instant;

use hmctr_autoscan::{Entry, Recogniser, RecogniserConfig};
use hmctr_parts::{NominalSize, PartKind};
use hmctr_spin_images::add_s;
use hmctr_surface::{ply, FusionConfig};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

struct Truth {
    n: usize,
    kind: PartKind,
    size: NominalSize,
    od: f64,
    pose: Isometry3<f64>,
}

fn truths(dir: &std::path::Path) -> Result<Vec<Truth>, Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(dir.join("truth.txt"))?;
    text.lines()
        .map(|line| {
            let w: Vec<&str> = line.split_whitespace().collect();
            let f = |i: usize| -> Result<f64, Box<dyn std::error::Error>> { Ok(w[i].parse()?) };
            Ok(Truth {
                n: w[0].parse()?,
                kind: PartKind::parse(w[1])?,
                size: NominalSize::from_inches(f(2)?)?,
                od: f(3)?,
                pose: Isometry3::from_parts(
                    Translation3::new(f(4)?, f(5)?, f(6)?),
                    UnitQuaternion::from_quaternion(Quaternion::new(f(7)?, f(8)?, f(9)?, f(10)?)),
                ),
            })
        })
        .collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir: std::path::PathBuf = args.next().ok_or("usage: recognition_replay DIR …")?.into();
    let fusion = FusionConfig::default();
    let mut config = RecogniserConfig::with_threads(fusion, 1);
    let (mut only, mut diagnose) = (None::<Vec<usize>>, false);
    while let Some(flag) = args.next() {
        if flag == "--no-planes" {
            config.planes = None;
            continue;
        }
        let mut value = || args.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--only" => {
                only = Some(
                    value()?
                        .split(',')
                        .map(str::parse)
                        .collect::<Result<_, _>>()?,
                )
            }
            "--diagnose" => diagnose = true,
            "--samples" => config.matching.scene_samples = value()?.parse()?,
            "--smooth-radius" => {
                config.matching.smooth_radius_m = match value()?.as_str() {
                    "none" => None,
                    v => Some(v.parse()?),
                }
            }
            "--bin" => config.library.spin.bin_size = Some(value()?.parse()?),
            "--icp-points" => config.matching.icp.points = value()?.parse()?,
            "--width" => config.library.spin.width = value()?.parse()?,
            "--min-overlap" => config.matching.min_overlap = value()?.parse()?,
            "--max-rms" => config.matching.max_rms_m = value()?.parse()?,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let views = truths(&dir)?;
    let kinds: Vec<PartKind> = PartKind::ALL
        .into_iter()
        .filter(|k| views.iter().any(|t| t.kind == *k))
        .collect();
    let entries: Vec<Entry> = kinds
        .iter()
        .flat_map(|&kind| NominalSize::ALL.map(|size| Entry { kind, size }))
        .collect();
    let (recogniser, _) = Recogniser::new(&entries, config, &|_| None)?;
    let (mut ok_total, mut n_total, mut times) = (0, 0, Vec::new());
    for t in &views {
        if only.as_ref().is_some_and(|o| !o.contains(&t.n)) {
            continue;
        }
        let bytes = std::fs::read(dir.join("views").join(format!("{}.ply", t.n)))?;
        let scene = ply::read_mesh(&mut bytes.as_slice())?;
        let wanted: Vec<Entry> = NominalSize::ALL
            .map(|size| Entry { kind: t.kind, size })
            .to_vec();
        let t0 = Instant::now();
        let found = recogniser.find(&scene, Some(wanted.as_slice()), &|| false)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        let model = hmctr_autoscan::model_mesh(
            &Entry {
                kind: t.kind,
                size: t.size,
            }
            .template(),
            &fusion,
        )?;
        let best = found.iter().find(|f| f.part.kind == t.kind);
        let pose = |p: &hmctr_parts::Part| {
            Isometry3::from_parts(Translation3::from(p.position.coords), p.orientation)
        };
        let err = best.and_then(|b| add_s(&model, &t.pose, &pose(&b.part)));
        let ok = best.is_some_and(|b| b.part.size == t.size) && err.is_some_and(|e| e < 0.1 * t.od);
        ok_total += usize::from(ok);
        n_total += 1;
        times.push(ms);
        println!(
            "{:>4} {:<8} {:>4}  found {:<10} ADD-S {:>7}  {ms:>5.0} ms  {}",
            t.n,
            t.kind.name(),
            t.size.inches(),
            best.map_or("nothing".into(), |b| format!("{} in", b.part.size.inches())),
            err.map_or("-".into(), |e| format!("{:.1}", e * 1e3)),
            if ok { "ok" } else { "NO" }
        );
        if diagnose {
            // Each size alone: its best hit, to see how sizes compete.
            for e in &wanted {
                let hits = recogniser.find(&scene, Some(std::slice::from_ref(e)), &|| false)?;
                if let Some(h) = hits.first() {
                    let m = hmctr_autoscan::model_mesh(&e.template(), &fusion)?;
                    let at = add_s(&m, &t.pose, &pose(&h.part)).unwrap_or(f64::NAN);
                    println!(
                        "      {} in: score {:.3} rms {:.2} mm overlap {:.3}, ADD-S (own model) {:.1} mm",
                        e.size.inches(),
                        h.score,
                        h.rms_m * 1e3,
                        h.overlap,
                        at * 1e3
                    );
                }
            }
            let entry = Entry {
                kind: t.kind,
                size: t.size,
            };
            if let Some((d, cont)) = recogniser.diagnose(&scene, entry, &t.pose)? {
                println!("      {d:?}\n      continuation at truth {cont:.2}");
            }
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{ok_total} of {n_total} ok, median {:.0} ms",
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN)
    );
    Ok(())
}
