//! Finds catalogue parts in a merged surface written by `hmctr-autoscan` (its
//! `scan-<id>.ply`), printing every verified match with its continuation, kept or not:
//!
//!     cargo run --release -p hmctr-autoscan --example find_in_ply -- FILE.ply KIND SIZE_IN…

use hmctr_autoscan::{continuation, Entry, Recogniser, RecogniserConfig};
use hmctr_parts::{NominalSize, PartKind};
use hmctr_surface::{ply, FusionConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [file, kind, sizes @ ..] = &args[..] else {
        return Err("usage: find_in_ply FILE.ply KIND SIZE_IN…".into());
    };
    let scene = ply::read_mesh(&mut std::fs::File::open(file)?)?;
    println!(
        "{} vertices, resolution {:.1} mm",
        scene.vertices.len(),
        scene.resolution() * 1e3
    );
    let kind = PartKind::parse(kind)?;
    let entries: Vec<Entry> = sizes
        .iter()
        .map(|s| {
            Ok(Entry {
                kind,
                size: NominalSize::from_inches(s.parse()?)?,
            })
        })
        .collect::<Result<_, Box<dyn std::error::Error>>>()?;
    let mut config = RecogniserConfig {
        max_continuation: 1.0,
        ..RecogniserConfig::with_threads(FusionConfig::default(), 2)
    };
    // Looser verification to see what is near (env: RMS_MM, MIN_OVERLAP).
    let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f32>().ok());
    if let Some(v) = env("RMS_MM") {
        config.matching.max_rms_m = v * 1e-3;
    }
    if let Some(v) = env("MIN_OVERLAP") {
        config.matching.min_overlap = v;
    }
    let (rec, _) = Recogniser::new(&entries, config, &|_| None)?;
    for r in rec.find(&scene, None, &|| false)? {
        let model = hmctr_autoscan::model_mesh(&r.part, &FusionConfig::default())?;
        let placed = model.transformed(&r.part.pose());
        println!(
            "{}  score {:.2} rms {:.2} mm overlap {:.2} continuation {:.2}",
            r.part,
            r.score,
            r.rms_m * 1e3,
            r.overlap,
            continuation(&placed, &scene)
        );
    }
    Ok(())
}
