//! The master arm as the host reads it: encoder counts → filtered joint angles → handle pose
//! (master forward kinematics) → handle twist, scaled to the slave's workspace and expressed
//! in the world (slave base mount) frame.

use hmctr_kinematics::{Joints, Titan2};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// Encoder calibration of one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoder {
    pub counts_per_rad: f64,
    /// Counts at joint angle 0.
    pub zero: f64,
}

/// Removes encoder noise without more than one sample of lag.
///
/// A deadband holds the output while the raw angle stays within `deadband` of it (±1-count
/// dither never reaches the twist; one width per joint, since each encoder has its own
/// resolution); past it, a first-order low-pass with weight `alpha ≥ 0.5`
/// follows. A one-pole filter lags a ramp by `(1 − α)/α` samples, so α ≥ 0.5 keeps the lag
/// at one sample or less.
#[derive(Debug, Clone, Copy)]
pub struct JointFilter {
    deadband: [f64; 6],
    alpha: f64,
    out: Option<[f64; 6]>,
}

impl JointFilter {
    pub fn new(deadband_rad: [f64; 6], alpha: f64) -> Self {
        Self {
            deadband: deadband_rad,
            alpha: alpha.clamp(0.5, 1.0),
            out: None,
        }
    }

    pub fn reset(&mut self) {
        self.out = None;
    }

    pub fn step(&mut self, raw: &[f64; 6]) -> [f64; 6] {
        let out = match self.out {
            None => *raw,
            Some(prev) => {
                let mut o = prev;
                for i in 0..6 {
                    let e = raw[i] - prev[i];
                    if e.abs() > self.deadband[i] {
                        // Only the part beyond the deadband moves the output: no step at its edge.
                        let beyond = e - self.deadband[i] * e.signum();
                        o[i] = prev[i] + self.alpha * beyond;
                    }
                }
                o
            }
        };
        self.out = Some(out);
        out
    }
}

/// Master kinematics and the operator's twist.
pub struct MasterArm {
    model: Titan2,
    encoders: [Encoder; 6],
    filter: JointFilter,
    /// Slave linear motion per master linear motion.
    workspace_scale: f64,
    /// Master base → world: the slave's mount rotation, so a push "forward" on the master
    /// moves the slave forward in its own base frame.
    to_world: UnitQuaternion<f64>,
    prev: Option<(Isometry3<f64>, u64)>,
    frozen: bool,
    min_dt: f64,
    limit: TwistLimit,
}

/// The fastest twist the reader publishes (slave scale): m/s and rad/s.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TwistLimit {
    pub linear: f64,
    pub angular: f64,
}

impl TwistLimit {
    pub const NONE: TwistLimit = TwistLimit {
        linear: f64::INFINITY,
        angular: f64::INFINITY,
    };
}

/// One master sample, interpreted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Handle {
    pub joints: [f64; 6],
    /// `[vx, vy, vz, wx, wy, wz]`, world frame, slave scale.
    pub twist: [f64; 6],
    /// The twist was faster than the limit and was scaled down to it.
    pub clipped: bool,
}

impl MasterArm {
    pub fn new(
        model: Titan2,
        encoders: [Encoder; 6],
        filter: JointFilter,
        workspace_scale: f64,
        slave_mount: UnitQuaternion<f64>,
    ) -> Self {
        Self {
            model,
            encoders,
            filter,
            workspace_scale,
            to_world: slave_mount,
            prev: None,
            frozen: false,
            min_dt: 0.0,
            limit: TwistLimit::NONE,
        }
    }

    /// Twists faster than `limit` are scaled down to it as a whole (linear and angular by
    /// one factor, so the motion keeps its direction): no hand moves the master that fast,
    /// so such a sample is a glitch or a jump, and the servo would reject it.
    pub fn with_twist_limit(mut self, limit: TwistLimit) -> Self {
        self.limit = limit;
        self
    }

    /// Never differentiate over less than `dt` seconds (the poll period): a cycle run late
    /// right after a stalled one is closer in time than the samples it compares.
    pub fn with_min_dt(mut self, dt: f64) -> Self {
        self.min_dt = dt;
        self
    }

    /// Joint angles from raw counts (not filtered).
    pub fn joints_from_counts(&self, counts: &[i32; 6]) -> [f64; 6] {
        let mut q = [0.0; 6];
        for (i, e) in self.encoders.iter().enumerate() {
            q[i] = (counts[i] as f64 - e.zero) / e.counts_per_rad;
        }
        q
    }

    /// The handle pose in the master's base frame.
    pub fn handle_pose(&self, joints: &[f64; 6]) -> Isometry3<f64> {
        self.model.fk(&Joints::from(*joints))
    }

    /// Interprets a sample taken at `stamp_ns`. While `freeze` is held the twist is zero; the
    /// first sample after release only re-indexes (the operator re-centred the master), so
    /// releasing never produces a jump.
    pub fn step(&mut self, counts: &[i32; 6], freeze: bool, stamp_ns: u64) -> Handle {
        let joints = self.filter.step(&self.joints_from_counts(counts));
        let pose = self.handle_pose(&joints);
        let mut twist = [0.0; 6];
        if freeze {
            self.frozen = true;
            self.prev = None;
        } else {
            if let Some((prev, t)) = self.prev.filter(|_| !self.frozen) {
                let dt = (stamp_ns.saturating_sub(t) as f64 * 1e-9).max(self.min_dt);
                if dt > 0.0 {
                    twist = self.twist_between(&prev, &pose, dt);
                }
            }
            self.frozen = false;
            self.prev = Some((pose, stamp_ns));
        }
        let clipped = clip(&mut twist, &self.limit);
        Handle {
            joints,
            twist,
            clipped,
        }
    }

    /// The link was lost: forget the last pose so the next sample re-indexes.
    pub fn reset(&mut self) {
        self.prev = None;
        self.filter.reset();
    }

    /// Finite-difference twist from `a` to `b` over `dt`, in the world frame at slave scale.
    pub fn twist_between(&self, a: &Isometry3<f64>, b: &Isometry3<f64>, dt: f64) -> [f64; 6] {
        let v: Vector3<f64> = (b.translation.vector - a.translation.vector) / dt;
        // Rotation from a to b expressed in the base frame: R_b · R_aᵀ.
        let w: Vector3<f64> = (b.rotation * a.rotation.inverse()).scaled_axis() / dt;
        let v = self.to_world * (v * self.workspace_scale);
        let w = self.to_world * w;
        [v.x, v.y, v.z, w.x, w.y, w.z]
    }
}

/// Scales `t` down as a whole to within `limit`; true when it had to.
fn clip(t: &mut [f64; 6], limit: &TwistLimit) -> bool {
    let lin = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
    let ang = (t[3] * t[3] + t[4] * t[4] + t[5] * t[5]).sqrt();
    let k = (limit.linear / lin).min(limit.angular / ang);
    if k < 1.0 {
        t.iter_mut().for_each(|c| *c *= k);
        true
    } else {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> MasterArm {
        let model = Titan2::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/master-arm.toml"
        ))
        .unwrap();
        let enc = [Encoder {
            counts_per_rad: 651.9,
            zero: 0.0,
        }; 6];
        MasterArm::new(
            model,
            enc,
            JointFilter::new([0.0; 6], 1.0),
            6.9,
            UnitQuaternion::identity(),
        )
    }

    fn counts(q_deg: [f64; 6]) -> [i32; 6] {
        q_deg.map(|d| (d.to_radians() * 651.9).round() as i32)
    }

    #[test]
    fn the_filter_ignores_dither_and_lags_a_ramp_by_at_most_one_sample() {
        let mut f = JointFilter::new([1.5 / 651.9; 6], 0.6);
        let base = [0.3; 6];
        f.step(&base);
        for k in 0..50 {
            let mut raw = base;
            raw[0] += if k % 2 == 0 { 1.0 } else { -1.0 } / 651.9;
            assert_eq!(f.step(&raw), base, "±1 count must not move the output");
        }
        // A ramp of 0.01 rad per sample: after settling the lag is ≤ one sample's worth.
        let mut out = [0.0; 6];
        for k in 1..=100 {
            let mut raw = base;
            raw[0] += 0.01 * k as f64;
            out = f.step(&raw);
        }
        let lag = (base[0] + 1.0) - out[0];
        assert!(lag <= 0.01 + 1.5 / 651.9 + 1e-9, "lag {lag} rad");
    }

    /// Issue #17: an interactive arrow key moved a master joint 2° between two polls, a
    /// twist of metres per second that the servo rejected sample after sample. The reader
    /// scales such a twist down to its limit as a whole, keeps its direction, and says so.
    #[test]
    fn a_twist_no_hand_makes_is_scaled_down_to_the_limit_keeping_its_direction() {
        let limit = TwistLimit {
            linear: 0.5,
            angular: 1.0,
        };
        let mut free = arm();
        let mut bounded = arm().with_twist_limit(limit);
        let q0 = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
        let mut q1 = q0;
        q1[1] += 2.0;
        q1[3] += 2.0;
        for a in [&mut free, &mut bounded] {
            a.step(&counts(q0), false, 0);
        }
        let raw = free.step(&counts(q1), false, 5_000_000);
        let h = bounded.step(&counts(q1), false, 5_000_000);
        let norm = |t: &[f64]| t.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!(
            norm(&raw.twist[..3]) > 1.0,
            "the jump is fast: {:?}",
            raw.twist
        );
        assert!(!raw.clipped && h.clipped);
        assert!(norm(&h.twist[..3]) <= limit.linear + 1e-9);
        assert!(norm(&h.twist[3..]) <= limit.angular + 1e-9);
        let k = h.twist[0] / raw.twist[0];
        for i in 0..6 {
            assert!(
                (h.twist[i] - k * raw.twist[i]).abs() < 1e-9,
                "direction kept: {:?} vs {:?}",
                h.twist,
                raw.twist
            );
        }
        // A slow motion passes untouched.
        let mut q2 = q1;
        q2[1] += 0.05;
        let slow = bounded.step(&counts(q2), false, 10_000_000);
        assert!(!slow.clipped, "{:?}", slow.twist);
    }

    #[test]
    fn twist_is_the_derivative_of_master_fk_scaled_to_the_slave() {
        let mut a = arm();
        let q0 = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
        let mut q1 = q0;
        q1[1] += 1.0;
        a.step(&counts(q0), false, 0);
        let h = a.step(&counts(q1), false, 10_000_000);
        let p0 = a.handle_pose(&a.joints_from_counts(&counts(q0)));
        let p1 = a.handle_pose(&a.joints_from_counts(&counts(q1)));
        let v = (p1.translation.vector - p0.translation.vector) / 0.01 * 6.9;
        for i in 0..3 {
            assert!((h.twist[i] - v[i]).abs() < 1e-9, "{:?} vs {v:?}", h.twist);
        }
        assert!(
            h.twist[4].abs() > 0.1,
            "shoulder pitch turns the handle about y: {:?}",
            h.twist
        );
    }

    /// A cycle run at once after a stalled one compares samples closer in time than the poll
    /// period; differentiating over that would turn one period's motion into a spike.
    #[test]
    fn twist_never_divides_by_less_than_the_poll_period() {
        let mut a = arm().with_min_dt(0.005);
        let q0 = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
        let mut q1 = q0;
        q1[1] += 0.05;
        a.step(&counts(q0), false, 0);
        let late = a.step(&counts(q1), false, 150_000).twist;
        let mut b = arm();
        b.step(&counts(q0), false, 0);
        let nominal = b.step(&counts(q1), false, 5_000_000).twist;
        for i in 0..6 {
            assert!(
                (late[i] - nominal[i]).abs() < 1e-9,
                "{late:?} vs {nominal:?}"
            );
        }
    }

    #[test]
    fn freeze_zeroes_the_twist_and_release_does_not_jump() {
        let mut a = arm();
        let q0 = [0.0, 45.0, -90.0, 45.0, 0.0, 0.0];
        a.step(&counts(q0), false, 0);
        // Frozen while the operator re-centres the master far away.
        let mut q = q0;
        for k in 1..20u64 {
            q[0] += 2.0;
            let h = a.step(&counts(q), true, k * 10_000_000);
            assert_eq!(h.twist, [0.0; 6]);
        }
        // Release: the first sample re-indexes (zero twist), then small motion is small.
        let h = a.step(&counts(q), false, 200_000_000);
        assert_eq!(h.twist, [0.0; 6]);
        q[0] += 0.1;
        let h = a.step(&counts(q), false, 210_000_000);
        let speed = (h.twist[0].powi(2) + h.twist[1].powi(2) + h.twist[2].powi(2)).sqrt();
        assert!(speed < 0.5, "no jump after release: {speed} m/s");
    }

    #[test]
    fn twist_is_rotated_into_the_world_by_the_slave_mount() {
        let model = Titan2::load(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/master-arm.toml"
        ))
        .unwrap();
        let enc = [Encoder {
            counts_per_rad: 651.9,
            zero: 0.0,
        }; 6];
        let mount = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 45f64.to_radians());
        let a = MasterArm::new(model, enc, JointFilter::new([0.0; 6], 1.0), 1.0, mount);
        let p0 = Isometry3::identity();
        let p1 = Isometry3::translation(0.01, 0.0, 0.0);
        let t = a.twist_between(&p0, &p1, 0.01);
        let s = 0.5f64.sqrt();
        assert!(
            (t[0] - s).abs() < 1e-12 && (t[1] - s).abs() < 1e-12 && t[2].abs() < 1e-12,
            "{t:?}"
        );
    }
}
