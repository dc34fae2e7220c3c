//! The seed's system accuracy test (4.3.2, Table 4.3) in the simulator, end to end: a real
//! `hmctr-sim head` process behind two ptys with the twelve test pipes in its scene, the
//! real PTU and LRF drivers ([`Head`]), the calibration procedure, then each pipe modelled
//! from its two end spots (`hmctr_parts::model_pipe`). Prints Table 4.3 as markdown.
//!
//! ```text
//! cargo build --release -p hmctr-sim
//! cargo run --release -p hmctr-sensor-head --example accuracy
//! ```

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hmctr_head_frames::HeadGeometry;
use hmctr_sensor_head::accuracy;
use hmctr_sensor_head::calibration::{self, Targets};
use hmctr_sensor_head::config::ServiceConfig;
use hmctr_sensor_head::Head;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = Path::new(ROOT).join("config");
    let sim = std::env::current_exe()?
        .parent()
        .and_then(Path::parent)
        .map(|d| d.join("hmctr-sim"))
        .filter(|p| p.exists())
        .ok_or("hmctr-sim is not built next to this example: cargo build --release -p hmctr-sim")?;
    let dir = std::env::temp_dir().join(format!("hmctr-accuracy-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;

    // The bench scene and a sim-head config pointing at it (the shipped truth).
    let nominal = HeadGeometry::load(config.join("sensor-head.toml"))?;
    let pipes = accuracy::seed_layout(&nominal);
    let base = std::fs::read_to_string(config.join("scene/mockup.toml"))?;
    let scene_path = dir.join("bench-scene.toml");
    std::fs::write(&scene_path, accuracy::scene_file(&base, &pipes)?)?;
    let mut head_cfg: toml::Table =
        toml::from_str(&std::fs::read_to_string(config.join("sim-head.toml"))?)?;
    for (key, file) in [
        ("ptu", "sim-ptu.toml"),
        ("lrf", "sim-lrf.toml"),
        ("geometry", "sensor-head.toml"),
    ] {
        head_cfg.insert(key.into(), path_value(&config.join(file)));
    }
    head_cfg.insert("scene".into(), path_value(&scene_path));
    let head_path = dir.join("sim-head.toml");
    std::fs::write(&head_path, toml::to_string(&head_cfg)?)?;

    let (ptu_link, lrf_link) = (dir.join("ptu"), dir.join("lrf"));
    let mut child = Command::new(&sim)
        .arg("head")
        .arg("--config")
        .arg(&head_path)
        .arg("--ptu-link")
        .arg(&ptu_link)
        .arg("--lrf-link")
        .arg(&lrf_link)
        .env("HMCTR_LOG", "warn")
        .stdout(Stdio::piped())
        .spawn()?;
    let mut line = String::new();
    BufReader::new(child.stdout.take().ok_or("no stdout")?).read_line(&mut line)?;
    if !line.starts_with("HEAD_SIM_READY") {
        let _ = child.kill();
        return Err(format!("hmctr-sim head said {line:?}").into());
    }

    let result = (|| -> Result<(), Box<dyn std::error::Error>> {
        let mut svc = ServiceConfig::load(&config.join("sensor-head-service.toml"))?;
        svc.ptu.device = ptu_link.clone();
        svc.lrf.device = lrf_link.clone();
        let mut head = Head::new(svc.ptu, svc.lrf, nominal.clone())?;
        let t0 = Instant::now();
        while !(head.ptu_healthy() && head.lrf_healthy()) {
            head.tick();
            if t0.elapsed() > Duration::from_secs(10) {
                return Err("the simulated head's devices did not come up".into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let scene = hmctr_scene::Scene::load(&scene_path)?;
        let targets = Targets::from_scene(scene, &svc.calibration)?;
        let t = Instant::now();
        let outcome = calibration::run(&mut head, &nominal, &targets)?;
        eprintln!(
            "{} ({:.0} s)\n{}",
            outcome.summary(&nominal),
            t.elapsed().as_secs_f64(),
            outcome.details()
        );
        let g = nominal.calibrated(&outcome.calibration);
        let t = Instant::now();
        let rows: Vec<accuracy::Row> = pipes
            .iter()
            .map(|p| {
                let mut row = accuracy::measure(&mut head, &g, p);
                row.aimed = Some(accuracy::measure_aimed(&mut head, &g, p));
                row
            })
            .collect();
        eprintln!("12 pipes modelled in {:.0} s", t.elapsed().as_secs_f64());
        println!("{}", accuracy::table(&rows));
        let worst = |w: accuracy::Wallpaper| {
            rows.iter()
                .filter(|r| r.wallpaper == w)
                .filter_map(accuracy::Row::error)
                .fold(0.0, f64::max)
        };
        println!(
            "Worst absolute error: grid panel {:.1} mm, workspace {:.1} mm (goal: under 7.6 mm at 1-3 m).",
            worst(accuracy::Wallpaper::GridPanel) * 1e3,
            worst(accuracy::Wallpaper::Workspace) * 1e3
        );
        Ok(())
    })();
    let _ = child.kill();
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn path_value(p: &Path) -> toml::Value {
    toml::Value::String(PathBuf::from(p).display().to_string())
}
