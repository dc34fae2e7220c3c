//! Config parsing and validation.

use hmctr_kinematics::{KinematicsConfigError, Titan2};

const NOMINAL: &str = include_str!("../../../config/titan2.toml");

/// The nominal text with the `n`-th (0-based) occurrence of `from` replaced by `to`.
fn edit(from: &str, to: &str, n: usize) -> String {
    let start = NOMINAL
        .match_indices(from)
        .nth(n)
        .unwrap_or_else(|| panic!("{from:?} #{n} not in config"))
        .0;
    format!(
        "{}{}{}",
        &NOMINAL[..start],
        to,
        &NOMINAL[start + from.len()..]
    )
}

fn invalid_field(text: &str) -> String {
    match Titan2::from_toml_str(text) {
        Err(KinematicsConfigError::Invalid { field, reason }) => {
            assert!(!reason.is_empty());
            field
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}

#[test]
fn nominal_loads_and_matches_file() {
    let t = Titan2::nominal();
    assert_eq!(Titan2::from_toml_str(NOMINAL).unwrap(), t);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/titan2.toml");
    assert_eq!(Titan2::load(path).unwrap(), t);
    assert!(NOMINAL.contains("NOMINAL"));
    // SI inside: elbow speed 45 deg/s.
    assert!((t.limits[2].max_vel - 45f64.to_radians()).abs() < 1e-12);
    assert!((t.links[1].a - 0.65).abs() < 1e-12);
}

#[test]
fn missing_file_is_io_error() {
    assert!(matches!(
        Titan2::load("/nonexistent/titan2.toml"),
        Err(KinematicsConfigError::Io { .. })
    ));
}

#[test]
fn nan_is_rejected_with_field_name() {
    // TOML spells NaN as `nan`.
    assert_eq!(
        invalid_field(&edit("a_m = 0.65", "a_m = nan", 0)),
        "joints[1].a_m"
    );
    assert_eq!(
        invalid_field(&edit(
            "xyz_m = [0.0, 0.0, 0.9]",
            "xyz_m = [0.0, inf, 0.9]",
            0
        )),
        "mount.xyz_m[1]"
    );
}

#[test]
fn min_not_below_max_is_rejected() {
    let text = edit("min_deg = -5.0", "min_deg = 105.0", 0);
    assert_eq!(invalid_field(&text), "joints[1].min_deg");
}

#[test]
fn non_positive_speed_and_acceleration_are_rejected() {
    assert_eq!(
        invalid_field(&edit("max_vel_deg_s = 45.0", "max_vel_deg_s = 0.0", 0)),
        "joints[0].max_vel_deg_s"
    );
    assert_eq!(
        invalid_field(&edit("max_acc_deg_s2 = 170.0", "max_acc_deg_s2 = -1.0", 0)),
        "joints[3].max_acc_deg_s2"
    );
}

#[test]
fn structural_constraints_are_enforced() {
    // d2 ≠ 0 (lateral shoulder offset) breaks the planar arm assumption.
    let d2 = edit("d_m = 0.0", "d_m = 0.05", 0);
    assert_eq!(invalid_field(&d2), "joints[1].d_m");
    // α4 must be ±90.
    let a4 = edit("alpha_deg = -90.0", "alpha_deg = -80.0", 0);
    assert_eq!(invalid_field(&a4), "joints[3].alpha_deg");
    // α2 must be 0.
    let a2 = edit("alpha_deg = 0.0", "alpha_deg = 90.0", 0);
    assert_eq!(invalid_field(&a2), "joints[1].alpha_deg");
    // a5 must be 0.
    let a5 = edit("a_m = 0.0", "a_m = 0.1", 0);
    assert_eq!(invalid_field(&a5), "joints[4].a_m");
}

#[test]
fn wrong_joint_order_or_count_is_rejected() {
    let text = edit("name = \"elbow\"", "name = \"ELBOW\"", 0);
    assert_eq!(invalid_field(&text), "joints[2].name");
    let cut = NOMINAL.rfind("[[joints]]").unwrap();
    assert_eq!(invalid_field(&NOMINAL[..cut]), "joints");
}

#[test]
fn schema_errors_name_the_key() {
    let missing = NOMINAL.replacen("theta_offset_deg = 0.0\n", "", 1);
    match Titan2::from_toml_str(&missing) {
        Err(KinematicsConfigError::Parse { message }) => {
            assert!(message.contains("theta_offset_deg"), "{message}")
        }
        other => panic!("expected Parse, got {other:?}"),
    }
    let unknown = NOMINAL.replacen("[tool]\n", "[tool]\nlength_mm = 200\n", 1);
    match Titan2::from_toml_str(&unknown) {
        Err(KinematicsConfigError::Parse { message }) => {
            assert!(message.contains("length_mm"), "{message}")
        }
        other => panic!("expected Parse, got {other:?}"),
    }
}

#[test]
fn errors_display_the_field() {
    let err = Titan2::from_toml_str(&edit("min_deg = -5.0", "min_deg = 105.0", 0)).unwrap_err();
    assert!(err.to_string().contains("joints[1].min_deg"), "{err}");
}
