//! Calibration against synthetic truth (seed 4.3), through the public API only.
//!
//! The "true" head has the seed's LRF tilt offset (−2.0°), a +0.5° LRF pan offset and a
//! mount off by a few mm and 0.5°. Its spots are placed on grid-panel corners the way
//! an operator does it: jog the PTU (in whole PTU steps) until the spot is on the
//! corner, read the range (0.5 mm sigma, the AccuRange's 0.02 in repeatability).

use hmctr_head_frames::{
    calibrate, Calibration, CalibrationError, ConfigError, GridPanel, HeadGeometry, Observation,
    MIN_OBSERVATIONS,
};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

const SHIPPED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/sensor-head.toml");
/// PTU-46-70 resolution: 185.1428 arc-seconds / 4 (eighth-step) = 46.2857 arc-seconds.
const PTU_STEP: f64 = 46.2857 / 3600.0 * std::f64::consts::PI / 180.0;
const RANGE_SIGMA: f64 = 0.02 * 0.0254;

/// splitmix64 + Box–Muller: a fixed, dependency-free noise source.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

fn nominal() -> HeadGeometry {
    HeadGeometry::load(SHIPPED).unwrap()
}

fn truth() -> HeadGeometry {
    let mut g = nominal();
    g.errors.lrf_tilt_offset = (-2.0f64).to_radians();
    g.errors.lrf_pan_offset = 0.5f64.to_radians();
    let turn = UnitQuaternion::from_scaled_axis(
        Vector3::new(0.3, -0.4, 0.5).normalize() * 0.5f64.to_radians(),
    );
    g.mount = Isometry3::from_parts(
        (g.mount.translation.vector + Vector3::new(0.004, -0.003, 0.005)).into(),
        turn * g.mount.rotation,
    );
    g
}

/// Grid panels set up around the work space: (pan°, tilt°, distance m) of the panel
/// centre as the nominal head sees it, so the set spans pan, tilt and range.
const PANELS: [(f64, f64, f64); 5] = [
    (0.0, 0.0, 0.6),
    (35.0, -25.0, 1.2),
    (-40.0, -50.0, 1.0),
    (70.0, 15.0, 2.3),
    (-90.0, -10.0, 1.6),
];

fn panels() -> Vec<GridPanel> {
    let g = nominal();
    let eye = g.lrf_beam(0.0, 0.0).origin;
    PANELS
        .iter()
        .map(|&(pan, tilt, d)| {
            let centre = g.spot(pan.to_radians(), tilt.to_radians(), d);
            GridPanel::facing(centre, eye, Vector3::z(), 8, 6).unwrap()
        })
        .collect()
}

/// One sighting of `target` by the true head.
fn sight(
    truth: &HeadGeometry,
    panel: &GridPanel,
    target: Point3<f64>,
    rng: &mut Rng,
) -> Observation {
    let aim = truth.aim_at(&target).unwrap();
    let pan = (aim.pan / PTU_STEP).round() * PTU_STEP;
    let tilt = (aim.tilt / PTU_STEP).round() * PTU_STEP;
    // The LRF reads the distance to where its beam meets the panel face.
    let beam = truth.lrf_beam(pan, tilt);
    let n = panel.normal();
    let s = (target - beam.origin).dot(&n) / beam.direction.dot(&n);
    Observation {
        pan,
        tilt,
        range: s + RANGE_SIGMA * rng.gauss(),
        target,
    }
}

fn observations(seed: u64) -> Vec<Observation> {
    let t = truth();
    let mut rng = Rng(seed);
    panels()
        .iter()
        .flat_map(|p| p.corners().into_iter().map(move |c| (p.clone(), c)))
        .map(|(p, c)| sight(&t, &p, c, &mut rng))
        .collect()
}

fn rms_miss(g: &HeadGeometry, obs: &[Observation]) -> f64 {
    let sum: f64 = obs
        .iter()
        .map(|o| (g.spot(o.pan, o.tilt, o.range) - o.target).norm_squared())
        .sum();
    (sum / obs.len() as f64).sqrt()
}

/// Tolerances: LRF tilt offset within 0.01°, LRF pan offset and mount rotation within
/// 0.03° (the pan offset trades against the mount's turn about the pan axis, so its
/// sigma is about 5× the tilt's), mount position within 1 mm; and each estimate within
/// 5 reported sigmas of the truth.
#[test]
fn recovers_offsets_and_mount_from_noisy_sightings() {
    let obs = observations(20030415);
    let (nominal, truth) = (nominal(), truth());
    let before = rms_miss(&nominal, &obs);
    assert!(
        before > 0.02,
        "the nominal head misses by {before} m: errors too small to test"
    );

    let cal = calibrate(&obs, &nominal).unwrap();
    let fit = cal.fit.unwrap();
    println!("{}", cal.to_toml());
    assert_eq!(fit.observations, obs.len());

    let d_pan = cal.lrf_pan_offset - truth.errors.lrf_pan_offset;
    let d_tilt = cal.lrf_tilt_offset - truth.errors.lrf_tilt_offset;
    let d_pos = cal.mount.translation.vector - truth.mount.translation.vector;
    let d_rot = (cal.mount.rotation * truth.mount.rotation.inverse()).scaled_axis();
    assert!(
        d_pan.abs() < 0.03f64.to_radians(),
        "pan offset off by {} deg",
        d_pan.to_degrees()
    );
    assert!(
        d_tilt.abs() < 0.01f64.to_radians(),
        "tilt offset off by {} deg",
        d_tilt.to_degrees()
    );
    assert!(d_pos.norm() < 1e-3, "mount position off by {d_pos}");
    assert!(
        d_rot.norm() < 0.03f64.to_radians(),
        "mount rotation off by {d_rot}"
    );

    let s = fit.std;
    assert!(d_pan.abs() < 5.0 * s.lrf_pan_offset);
    assert!(d_tilt.abs() < 5.0 * s.lrf_tilt_offset);
    for k in 0..3 {
        assert!(
            d_pos[k].abs() < 5.0 * s.mount_position[k],
            "mount position [{k}]"
        );
        assert!(
            d_rot[k].abs() < 5.0 * s.mount_rotation[k],
            "mount rotation [{k}]"
        );
    }
    // Residuals at the noise level: range noise plus up to half a PTU step of pointing.
    assert!(fit.rms < 1e-3 && fit.rms > 0.1e-3, "rms {}", fit.rms);
    assert!((rms_miss(&nominal.calibrated(&cal), &obs) - fit.rms).abs() < 1e-9);
}

/// What the calibration is for: aiming with the estimate at a point it never saw puts
/// the true spot within about a millimetre of it.
#[test]
fn calibrated_head_aims_true() {
    let obs = observations(7);
    let cal = calibrate(&obs, &nominal()).unwrap();
    let (estimate, truth) = (nominal().calibrated(&cal), truth());
    for &(pan, tilt, d) in &[
        (20.0f64, -35.0f64, 1.8),
        (-120.0, 5.0, 1.3),
        (150.0, -60.0, 1.0),
    ] {
        let target = truth.spot(pan.to_radians(), tilt.to_radians(), d);
        let aim = estimate.aim_at(&target).unwrap();
        let nominal_aim = nominal().aim_at(&target).unwrap();
        let miss = |a: &hmctr_head_frames::Aim| {
            let b = truth.lrf_beam(a.pan, a.tilt);
            // Distance from the target to the true beam.
            let v = target - b.origin;
            (v - b.direction.into_inner() * v.dot(&b.direction)).norm()
        };
        assert!(miss(&aim) < 1.5e-3, "calibrated miss {} m", miss(&aim));
        assert!(
            miss(&nominal_aim) > 0.02,
            "nominal miss {} m",
            miss(&nominal_aim)
        );
    }
}

#[test]
fn refuses_too_few_observations() {
    let obs = observations(1);
    let e = calibrate(&obs[..MIN_OBSERVATIONS - 1], &nominal()).unwrap_err();
    assert_eq!(
        e,
        CalibrationError::TooFewObservations {
            got: MIN_OBSERVATIONS - 1,
            need: MIN_OBSERVATIONS
        }
    );
}

#[test]
fn refuses_spots_on_one_ray() {
    let t = truth();
    let obs: Vec<Observation> = (1..=12)
        .map(|k| {
            let range = 0.5 + 0.2 * k as f64;
            Observation {
                pan: 0.3,
                tilt: -0.2,
                range,
                target: t.spot(0.3, -0.2, range),
            }
        })
        .collect();
    assert_eq!(
        calibrate(&obs, &nominal()).unwrap_err(),
        CalibrationError::OneRay
    );
}

/// A real design mistake: with the LRF on the pan axis, level shots (tilt 0) cannot
/// tell an LRF pan offset from a mount turn about the pan axis.
#[test]
fn refuses_level_shots_when_pan_offset_and_mount_yaw_coincide() {
    let mut on_axis = nominal();
    on_axis.lrf_in_camera.x = -(on_axis.tilt_in_pan.x + on_axis.camera_in_tilt.x);
    on_axis.lrf_in_camera.z = -on_axis.camera_in_tilt.z;
    let obs: Vec<Observation> = (0..20)
        .map(|k| {
            let (pan, range) = ((-60.0 + 6.0 * k as f64).to_radians(), 0.8 + 0.1 * k as f64);
            Observation {
                pan,
                tilt: 0.0,
                range,
                target: on_axis.spot(pan, 0.0, range) + Vector3::new(1e-4, 0.0, 0.0),
            }
        })
        .collect();
    match calibrate(&obs, &on_axis).unwrap_err() {
        CalibrationError::Degenerate { parameters, .. } => {
            assert!(parameters.contains(&"LRF pan offset"), "{parameters:?}");
            assert!(
                parameters.contains(&"mount rotation about world z"),
                "{parameters:?}"
            );
        }
        other => panic!("expected Degenerate, got {other:?}"),
    }
    // Add shots at other tilts and the same head is calibratable.
    let mut more = obs.clone();
    for k in 0..10 {
        let (pan, tilt) = (
            (-50.0 + 10.0 * k as f64).to_radians(),
            (-60.0 + 8.0 * k as f64).to_radians(),
        );
        more.push(Observation {
            pan,
            tilt,
            range: 1.2,
            target: on_axis.spot(pan, tilt, 1.2),
        });
    }
    assert!(calibrate(&more, &on_axis).is_ok());
}

#[test]
fn refuses_bad_observations() {
    let mut obs = observations(2);
    obs[5].range = -1.0;
    let e = calibrate(&obs, &nominal()).unwrap_err();
    assert!(
        matches!(e, CalibrationError::BadObservation { index: 5, .. }),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("observation 5: range"), "{e}");
    obs[5].range = 1.0;
    obs[9].target.y = f64::NAN;
    let e = calibrate(&obs, &nominal()).unwrap_err();
    assert!(
        matches!(e, CalibrationError::BadObservation { index: 9, .. }),
        "{e:?}"
    );
}

#[test]
fn calibration_file_round_trip() {
    let cal = calibrate(&observations(3), &nominal()).unwrap();
    let dir = std::env::temp_dir().join(format!("hmctr-head-frames-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("calibration.toml");
    cal.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("version = 1"), "{text}");
    let tilt_deg: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("tilt_offset_deg = "))
        .expect("tilt_offset_deg in the file")
        .parse()
        .unwrap();
    assert!((tilt_deg + 2.0).abs() < 0.05, "degrees in the file: {text}");
    let back = Calibration::load(&path).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!((back.lrf_pan_offset - cal.lrf_pan_offset).abs() < 1e-12);
    assert!((back.lrf_tilt_offset - cal.lrf_tilt_offset).abs() < 1e-12);
    assert!((back.mount.translation.vector - cal.mount.translation.vector).norm() < 1e-12);
    assert!(back.mount.rotation.angle_to(&cal.mount.rotation) < 1e-12);
    let (a, b) = (back.fit.unwrap(), cal.fit.unwrap());
    assert_eq!(
        (a.observations, a.iterations),
        (b.observations, b.iterations)
    );
    assert!(
        (a.rms - b.rms).abs() < 1e-15
            && (a.std.mount_rotation - b.std.mount_rotation).norm() < 1e-15
    );
}

#[test]
fn hand_written_calibration_without_fit() {
    let text = "version = 1\n[lrf]\npan_offset_deg = 0.0\ntilt_offset_deg = -2.0\n\
                [mount]\nxyz_mm = [0.0, 0.0, 1800.0]\nrpy_deg = [0.0, 0.0, 90.0]\n";
    let c = Calibration::from_toml_str(text, "hand.toml").unwrap();
    assert!((c.lrf_tilt_offset.to_degrees() + 2.0).abs() < 1e-12);
    assert!((c.mount.translation.vector.z - 1.8).abs() < 1e-12);
    assert!(c.fit.is_none());
    let again = Calibration::from_toml_str(&c.to_toml(), "again").unwrap();
    assert!(again.fit.is_none() && (again.lrf_tilt_offset - c.lrf_tilt_offset).abs() < 1e-15);
    assert!(again.mount.rotation.angle_to(&c.mount.rotation) < 1e-12);
}

#[test]
fn bad_calibration_files_say_what_and_where() {
    let good = "version = 1\n[lrf]\npan_offset_deg = 0.0\ntilt_offset_deg = -2.0\n\
                [mount]\nxyz_mm = [0.0, 0.0, 1800.0]\nrpy_deg = [0.0, 0.0, 90.0]\n";
    let field = |text: &str| match Calibration::from_toml_str(text, "c.toml").unwrap_err() {
        ConfigError::Invalid { field, .. } => field,
        other => panic!("expected Invalid, got {other:?}"),
    };
    assert_eq!(
        field(&good.replace("version = 1", "version = 2")),
        "version"
    );
    assert_eq!(field(&good.replace("version = 1\n", "")), "version");
    assert_eq!(field(&good.replace("-2.0", "nan")), "lrf.tilt_offset_deg");
    assert_eq!(field(&good.replace("1800.0", "inf")), "mount.xyz_mm[2]");

    let e = Calibration::from_toml_str(&good.replace("tilt_offset_deg", "tilt_deg"), "c.toml")
        .unwrap_err();
    let s = e.to_string();
    assert!(
        matches!(e, ConfigError::Parse { .. }) && s.starts_with("c.toml: "),
        "{s}"
    );
    assert!(s.contains("tilt_deg") && s.contains("line 4"), "{s}");

    let e = Calibration::from_toml_str("version = 1\n[lrf\n", "c.toml").unwrap_err();
    assert!(matches!(e, ConfigError::Parse { .. }), "{e:?}");
    let e = Calibration::load("/nonexistent/cal.toml").unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }) && e.to_string().contains("/nonexistent/cal.toml"));
}

/// A NaN in the head geometry (observations are checked, the geometry is taken as given)
/// makes every residual and the Jacobian NaN. The fit used to never return: nalgebra's
/// SVD in the rank check sweeps forever on a NaN, and the Levenberg–Marquardt loop raised
/// its damping without bound whenever J'J could not be factored. Now it is an error, and
/// so is a range so wild that the sums of squares overflow.
#[test]
fn non_finite_geometry_or_wild_range_ends_with_an_error() {
    let obs = observations(11);
    for field in 0..3 {
        let mut g = nominal();
        match field {
            0 => g.lrf_in_camera.y = f64::NAN,
            1 => g.errors.tilt_zero = f64::NAN,
            _ => g.errors.lrf_pan_offset = f64::INFINITY,
        }
        let e = calibrate(&obs, &g).unwrap_err();
        assert_eq!(e, CalibrationError::NonFinite, "field {field}");
        assert!(e.to_string().contains("non-finite"), "{e}");
    }
    let mut wild = obs.clone();
    wild[7].range = 1e300;
    match calibrate(&wild, &nominal()) {
        Err(
            CalibrationError::NonFinite
            | CalibrationError::Degenerate { .. }
            | CalibrationError::NotConverged { .. },
        ) => {}
        Err(e) => panic!("unexpected error {e:?}"),
        Ok(c) => {
            // If it fits at all, within the iteration bound.
            let fit = c.fit.unwrap();
            assert!(fit.iterations <= 100 && fit.rms.is_finite(), "{fit:?}");
        }
    }
}
