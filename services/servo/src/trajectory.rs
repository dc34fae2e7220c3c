//! Quintic joint-space segments: smooth in position, velocity and acceleration.

/// Time-scaling factors of a rest-to-rest quintic: peak speed = 1.875·h/T, peak acceleration
/// = (10/√3)·h/T².
const PEAK_VEL: f64 = 1.875;
const PEAK_ACC: f64 = 5.773_502_691_896_258;

/// One joint's quintic from `q0` with velocity `v0` (acceleration 0) to `qf` at rest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quintic {
    c: [f64; 6],
    duration: f64,
}

impl Quintic {
    /// `duration` must be positive and finite (checked by the caller).
    pub fn new(q0: f64, v0: f64, qf: f64, duration: f64) -> Self {
        let t = duration;
        let h = qf - q0;
        let (t2, t3) = (t * t, t * t * t);
        Self {
            c: [
                q0,
                v0,
                0.0,
                (20.0 * h - 12.0 * v0 * t) / (2.0 * t3),
                (-30.0 * h + 16.0 * v0 * t) / (2.0 * t3 * t),
                (12.0 * h - 6.0 * v0 * t) / (2.0 * t3 * t2),
            ],
            duration,
        }
    }

    /// Position and velocity at time `t` (clamped to `[0, duration]`).
    pub fn sample(&self, t: f64) -> (f64, f64) {
        let t = t.clamp(0.0, self.duration);
        let c = &self.c;
        let q = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        let v = c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5])));
        (q, v)
    }
}

/// The shortest duration in which a rest-to-rest quintic over `distance` keeps within
/// `max_vel` and `max_acc`.
pub fn min_duration(distance: f64, max_vel: f64, max_acc: f64) -> f64 {
    let h = distance.abs();
    (PEAK_VEL * h / max_vel).max((PEAK_ACC * h / max_acc).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_conditions_hold() {
        let p = Quintic::new(0.2, 0.0, 1.2, 2.0);
        assert_eq!(p.sample(0.0), (0.2, 0.0));
        let (q, v) = p.sample(2.0);
        assert!((q - 1.2).abs() < 1e-12 && v.abs() < 1e-12);
        // Past the end it holds the goal.
        assert!((p.sample(5.0).0 - 1.2).abs() < 1e-12);
    }

    #[test]
    fn starts_with_given_velocity() {
        let p = Quintic::new(0.0, 0.3, 1.0, 3.0);
        let (_, v) = p.sample(0.0);
        assert!((v - 0.3).abs() < 1e-12);
        let (q, v) = p.sample(3.0);
        assert!((q - 1.0).abs() < 1e-12 && v.abs() < 1e-12);
    }

    #[test]
    fn min_duration_keeps_peaks_within_limits() {
        let (h, vmax, amax) = (1.5, 0.8, 2.0);
        let t = min_duration(h, vmax, amax);
        let p = Quintic::new(0.0, 0.0, h, t);
        let n = 10_000;
        let dt = t / n as f64;
        let mut prev_v = 0.0;
        for i in 1..=n {
            let (_, v) = p.sample(i as f64 * dt);
            assert!(v <= vmax * (1.0 + 1e-9), "v {v}");
            assert!(((v - prev_v) / dt).abs() <= amax * 1.001, "a at {i}");
            prev_v = v;
        }
    }
}
