//! The calibration procedure and the accuracy test against the simulated head's pure model
//! (`hmctr_sim::head::HeadModel`, in simulated time): the same procedures the service runs,
//! the same simulator physics as `hmctr-sim head`, the devices' own protocols (the PTU's
//! position commands, the AccuRange's records through `hmctr_lrf::Parser`), no processes.
//! The process tests (tests/sensor_head.rs) run them again over the real drivers.

use std::path::Path;
use std::time::Duration;

use hmctr_head_frames::HeadGeometry;
use hmctr_lrf::{Command as LrfCommand, Format, Output, OutputMode, Parser, Range, Record, Sample};
use hmctr_ptu::{Axis, Command as PtuCommand};
use hmctr_scene::Scene;
use hmctr_sensor_head::accuracy;
use hmctr_sensor_head::calibration::{self, Targets};
use hmctr_sensor_head::config::CalibrationConfig;
use hmctr_sensor_head::{HeadError, Pointing};
use hmctr_sim::head::{HeadConfig, HeadModel};
use hmctr_sim::lrf::LrfModel;
use hmctr_sim::ptu::PtuModel;

const SIM_HEAD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sim-head.toml");
/// PTU-46-70: 46.2857 arc-seconds per position (config/sim-ptu.toml).
const STEP: f64 = 46.2857 / 3600.0 * std::f64::consts::PI / 180.0;
const TICK: Duration = Duration::from_millis(5);

/// The simulated head driven in simulated time.
struct ModelHead {
    model: HeadModel,
    parser: Parser,
    ranges: Vec<Option<f64>>,
}

impl ModelHead {
    fn new(config: &HeadConfig, scene: Scene, seed: u64) -> Self {
        let mut params = config.lrf.params();
        params.seed = Some(seed);
        let mut model = HeadModel::new(
            PtuModel::new(config.ptu.params()),
            LrfModel::new(params, scene),
            config.true_geometry(),
        );
        let mm = OutputMode::new(Output::Millimetres, Format::Ascii);
        for c in [
            LrfCommand::sample_interval(Duration::from_millis(20)).unwrap(),
            LrfCommand::Output(mm),
        ] {
            model.feed_lrf(&c.encode());
        }
        model.feed_ptu(b"FT ED ");
        for axis in [Axis::Pan, Axis::Tilt] {
            // 50 deg/s, as the service sets it.
            let speed = (50.0f64.to_radians() / STEP).round() as i32;
            model.feed_ptu(
                PtuCommand::Set(axis, hmctr_ptu::SpeedParam::Target, speed)
                    .wire()
                    .as_bytes(),
            );
        }
        Self {
            model,
            parser: Parser::new(),
            ranges: Vec::new(),
        }
    }

    fn advance(&mut self) {
        let (_, lrf) = self.model.advance(TICK);
        self.parser.push(&lrf);
        while let Some(r) = self.parser.next_record() {
            if let Record::Sample {
                sample: Sample::Calibrated(range),
                ..
            } = r
            {
                self.ranges.push(match range {
                    Range::Distance(d) => Some(d),
                    Range::NoReturn => None,
                });
            }
        }
    }
}

impl Pointing for ModelHead {
    fn point(&mut self, pan: f64, tilt: f64) -> Result<(f64, f64), HeadError> {
        let (p, t) = ((pan / STEP).round() as i32, (tilt / STEP).round() as i32);
        for (axis, n) in [(Axis::Pan, p), (Axis::Tilt, t)] {
            self.model
                .feed_ptu(PtuCommand::SetPosition(axis, n).wire().as_bytes());
        }
        let target = (f64::from(p) * STEP, f64::from(t) * STEP);
        const SETTLE_TICKS: u32 = 4000;
        for _ in 0..SETTLE_TICKS {
            self.advance();
            if self.model.ptu().settled() {
                return Ok(target);
            }
        }
        Err(HeadError::NotReached {
            target,
            timeout: TICK * SETTLE_TICKS,
            at: self.model.ptu().true_pan_tilt(),
        })
    }

    fn range(&mut self) -> Result<Option<f64>, HeadError> {
        let start = self.ranges.len();
        const WAIT_TICKS: u32 = 200;
        for _ in 0..WAIT_TICKS {
            self.advance();
            if self.ranges.len() >= start + 2 {
                return Ok(*self.ranges.last().unwrap());
            }
        }
        Err(HeadError::NoSample {
            device: "the simulated LRF".into(),
            timeout: TICK * WAIT_TICKS,
        })
    }
}

fn config() -> HeadConfig {
    HeadConfig::load(Path::new(SIM_HEAD)).unwrap()
}

fn targets(scene: Scene) -> Targets {
    Targets::from_scene(
        scene,
        &CalibrationConfig {
            panel: "grid-panel".into(),
            planes: vec!["floor".into(), "back-wall".into()],
        },
    )
    .unwrap()
}

/// The stated tolerance of the calibration (BENCHMARKS.md): LRF tilt offset within 0.03°;
/// LRF pan offset within 0.1° (the weakly determined one: it differs from a mount turn
/// about the vertical only by the cosine of the tilt, σ ≈ 0.045° from the fit, 0.03° seen);
/// mount within 3 mm (the LRF's 0.04 in range bias alone moves it by ~1 mm) and 0.1°.
fn check_recovered(c: &hmctr_head_frames::Calibration, truth: &HeadGeometry) {
    let d_pan = (c.lrf_pan_offset - truth.errors.lrf_pan_offset).to_degrees();
    let d_tilt = (c.lrf_tilt_offset - truth.errors.lrf_tilt_offset).to_degrees();
    let d_pos = (c.mount.translation.vector - truth.mount.translation.vector).norm();
    let d_rot = c
        .mount
        .rotation
        .angle_to(&truth.mount.rotation)
        .to_degrees();
    println!(
        "recovered: pan offset {:+.4} deg, tilt offset {:+.4} deg off; mount {:.2} mm, {:.4} deg off",
        d_pan,
        d_tilt,
        d_pos * 1e3,
        d_rot
    );
    assert!(d_tilt.abs() < 0.03, "tilt offset off by {d_tilt} deg");
    assert!(d_pan.abs() < 0.1, "pan offset off by {d_pan} deg");
    assert!(d_pos < 3e-3, "mount off by {} mm", d_pos * 1e3);
    assert!(d_rot < 0.1, "mount rotation off by {d_rot} deg");
}

#[test]
fn calibration_recovers_the_simulated_heads_offsets_and_mount() {
    let c = config();
    let scene = c.load_scene().unwrap();
    let mut head = ModelHead::new(&c, scene.clone(), 42);
    let outcome = calibration::run(&mut head, &c.nominal, &targets(scene)).unwrap();
    println!("{}\n{}", outcome.summary(&c.nominal), outcome.details());
    assert!(outcome.edges >= 6, "{} edges", outcome.edges);
    assert!(outcome.panel_spots >= 10 && outcome.room_spots >= 15);
    check_recovered(&outcome.calibration, &c.true_geometry());
}

#[test]
fn accuracy_meets_the_goal_at_one_to_three_metres() {
    let c = config();
    let pipes = accuracy::seed_layout(&c.nominal);
    let scene = accuracy::scene(&c.load_scene().unwrap(), &pipes);
    let mut head = ModelHead::new(&c, scene.clone(), 7);
    let outcome = calibration::run(&mut head, &c.nominal, &targets(scene)).unwrap();
    let g = c.nominal.calibrated(&outcome.calibration);
    let rows: Vec<accuracy::Row> = pipes
        .iter()
        .map(|p| accuracy::measure(&mut head, &g, p))
        .collect();
    println!("{}", accuracy::table(&rows));
    for r in &rows {
        let e = r.error().unwrap_or_else(|| panic!("{:?}", r.modelled));
        if (1.0..=3.0).contains(&r.range) {
            assert!(e < 0.3 * 0.0254, "{:.1} mm at {:.2} m", e * 1e3, r.range);
        }
    }
    // And the nominal head, uncalibrated, is worse at the workspace: the test can fail.
    let mut worse = 0;
    for p in pipes
        .iter()
        .filter(|p| p.wallpaper == accuracy::Wallpaper::Workspace)
    {
        let r = accuracy::measure(&mut head, &c.nominal, p);
        let calibrated = rows
            .iter()
            .find(|x| x.actual == r.actual && x.size == r.size)
            .unwrap();
        if r.error().is_none_or(|e| e > calibrated.error().unwrap()) {
            worse += 1;
        }
    }
    assert!(
        worse >= 3,
        "only {worse} of 4 workspace pipes worse without calibration"
    );
}
