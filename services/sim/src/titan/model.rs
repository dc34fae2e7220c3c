//! [`HydraulicArm`]: the simulated Titan II plant and its joint controller.
//!
//! Pure (no I/O, no clock): the caller passes "now" as a [`Duration`] since
//! some fixed origin on a monotonic clock.
//!
//! Per joint, each integration step:
//! * **tracking** (DRIVE, no brake, no E-stop, no timeout, no fault):
//!   velocity command `v = qd_ff + position_gain·(q_set − q)`, clamped to the
//!   joint's max velocity; the servo valve follows it as a first-order lag
//!   (`a = (v − qd)/valve_tau`), clamped to the joint's max acceleration.
//! * **holding** (no DRIVE): same valve dynamics with `v = 0` — the valves
//!   centre and the arm comes to rest hydraulically.
//! * **braking** (BRAKE, latched E-stop or setpoint timeout): decelerate at
//!   `brake_decel_scale × max_acc` to rest, then hold; BRAKES_ENGAGED.
//!
//! Hard stops clamp position and kill velocity into the stop; JOINT_LIMIT is
//! reported while any joint sits on one.
//!
//! Latching rules:
//! * SETPOINT_TIMEOUT: set when no setpoint was applied for `watchdog` (the
//!   watchdog is armed by the first setpoint); **cleared by the next valid
//!   setpoint**, no RESET_FAULT needed. So that the host learns it happened,
//!   the reply to that first fresh setpoint still carries the bit; from the
//!   next reply on it is clear. The timeout only engages the brakes, so a
//!   resumed DRIVE setpoint releases them and tracking restarts from the
//!   current position (the host should re-seed its setpoint from feedback).
//! * ESTOP: latched by a setpoint with the ESTOP flag (hydraulics off,
//!   brakes); cleared only by a setpoint with RESET_FAULT and without ESTOP.
//! * FAULT: latched by [`HydraulicArm::inject_fault`]; cleared by RESET_FAULT.

use std::time::Duration;

use hmctr_titan_link::{Feedback, Setpoint, SetpointFlags, StatusFlags, JOINTS};

/// Integration step upper bound. Fine enough for the 20–40 ms valve lag and
/// for the 1 kHz host cycle.
const MAX_STEP: Duration = Duration::from_micros(500);

/// Beyond this gap (e.g. a stopped process) the model does not integrate
/// the whole gap: the arm is at rest long before, so skip ahead.
const MAX_CATCH_UP: Duration = Duration::from_secs(5);

/// Tolerance for "sitting on a hard stop", rad.
const STOP_EPS: f64 = 1e-9;

/// Valve deadband, rad/s: the first-order lag only approaches the commanded
/// velocity asymptotically; closer than this it snaps, so a holding arm
/// really comes to rest.
const VELOCITY_DEADBAND: f64 = 1e-5;

/// Hard stops and actuator limits of one joint, SI.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub min: f64,
    pub max: f64,
    pub max_vel: f64,
    pub max_acc: f64,
}

/// Everything the model needs to know about the plant, SI.
#[derive(Clone, Debug, PartialEq)]
pub struct Plant {
    pub joints: [JointLimits; JOINTS],
    pub home: [f64; JOINTS],
    pub home_gripper: f64,
    pub watchdog: Duration,
    /// Valve time constant, s.
    pub valve_tau: f64,
    /// Position-loop gain, 1/s.
    pub position_gain: f64,
    pub brake_decel_scale: f64,
    /// Gripper rate, fraction/s.
    pub gripper_speed: f64,
}

/// What the actuators are doing in a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Tracking,
    Holding,
    Braking,
}

/// The simulated arm.
#[derive(Clone, Debug)]
pub struct HydraulicArm {
    plant: Plant,
    q: [f64; JOINTS],
    qd: [f64; JOINTS],
    gripper: f64,
    /// Last applied setpoint.
    cmd: Setpoint,
    ack_seq: u16,
    /// Model time.
    now: Duration,
    last_setpoint: Option<Duration>,
    timed_out: bool,
    /// The last applied setpoint ended a timeout: report it once.
    timeout_report: bool,
    estop: bool,
    fault: bool,
    /// Measured wrench. Always zero until a contact model sets it.
    wrench: [f64; 6],
    /// The gripper closes no further than this (something in its jaws: `grip-stop`).
    gripper_stop: f64,
}

impl HydraulicArm {
    /// At home, at rest, brakes on (the initial command is BRAKE), time 0.
    pub fn new(plant: Plant) -> Self {
        Self {
            q: plant.home,
            qd: [0.0; JOINTS],
            gripper: plant.home_gripper,
            cmd: Setpoint {
                flags: SetpointFlags::BRAKE,
                q: plant.home,
                qd: [0.0; JOINTS],
                gripper: plant.home_gripper,
            },
            ack_seq: 0,
            now: Duration::ZERO,
            last_setpoint: None,
            timed_out: false,
            timeout_report: false,
            estop: false,
            fault: false,
            wrench: [0.0; 6],
            gripper_stop: 0.0,
            plant,
        }
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Joint positions, rad.
    pub fn q(&self) -> [f64; JOINTS] {
        self.q
    }

    /// Joint velocities, rad/s.
    pub fn qd(&self) -> [f64; JOINTS] {
        self.qd
    }

    /// Model time.
    pub fn now(&self) -> Duration {
        self.now
    }

    /// True while the watchdog has tripped and no setpoint arrived since.
    pub fn setpoint_timed_out(&self) -> bool {
        self.timed_out
    }

    /// Hook for a future contact model: the wrench the F/T sensor reports.
    /// Something in the jaws: the gripper closes no further than `opening` (0 … 1; 0: free).
    pub fn set_gripper_stop(&mut self, opening: f64) {
        self.gripper_stop = opening.clamp(0.0, 1.0);
    }

    pub fn set_wrench(&mut self, wrench: [f64; 6]) {
        self.wrench = wrench;
    }

    /// Latch a controller fault (stops tracking, holds) until RESET_FAULT.
    pub fn inject_fault(&mut self) {
        self.fault = true;
    }

    /// Advance to `now`, then apply a setpoint received at `now`.
    pub fn apply_setpoint(&mut self, sp: &Setpoint, seq: u16, now: Duration) {
        self.advance_to(now);
        self.last_setpoint = Some(self.now);
        self.timeout_report = self.timed_out;
        self.timed_out = false;
        if sp.flags.contains(SetpointFlags::ESTOP) {
            self.estop = true;
        } else if sp.flags.contains(SetpointFlags::RESET_FAULT) {
            self.estop = false;
            self.fault = false;
        }
        self.cmd = *sp;
        self.ack_seq = seq;
    }

    /// Integrate the plant up to `now` (no-op if `now` is not later).
    pub fn advance_to(&mut self, now: Duration) {
        if now <= self.now {
            return;
        }
        if now - self.now > MAX_CATCH_UP {
            self.now = now - MAX_CATCH_UP;
        }
        while self.now < now {
            let dt = (now - self.now).min(MAX_STEP);
            self.now += dt;
            self.check_watchdog();
            self.step(dt.as_secs_f64());
        }
    }

    fn check_watchdog(&mut self) {
        if let Some(t) = self.last_setpoint {
            if self.now.saturating_sub(t) > self.plant.watchdog {
                self.timed_out = true;
            }
        }
    }

    fn mode(&self) -> Mode {
        let f = self.cmd.flags;
        if self.estop || self.timed_out || f.contains(SetpointFlags::BRAKE) {
            Mode::Braking
        } else if f.contains(SetpointFlags::DRIVE) && !self.fault {
            Mode::Tracking
        } else {
            Mode::Holding
        }
    }

    fn step(&mut self, dt: f64) {
        let mode = self.mode();
        let p = &self.plant;
        for i in 0..JOINTS {
            let lim = &p.joints[i];
            let (q, qd) = (self.q[i], self.qd[i]);
            let new_qd = match mode {
                Mode::Braking => {
                    let dv = p.brake_decel_scale * lim.max_acc * dt;
                    qd.signum() * (qd.abs() - dv).max(0.0)
                }
                Mode::Tracking | Mode::Holding => {
                    let v_cmd = if mode == Mode::Tracking {
                        (self.cmd.qd[i] + p.position_gain * (self.cmd.q[i] - q))
                            .clamp(-lim.max_vel, lim.max_vel)
                    } else {
                        0.0
                    };
                    let acc = ((v_cmd - qd) / p.valve_tau).clamp(-lim.max_acc, lim.max_acc);
                    // Never overshoot the commanded velocity within one step.
                    let next = qd + acc * dt;
                    if (next - v_cmd) * (qd - v_cmd) <= 0.0
                        || (qd - v_cmd).abs() < VELOCITY_DEADBAND
                    {
                        v_cmd
                    } else {
                        next
                    }
                    .clamp(-lim.max_vel, lim.max_vel)
                }
            };
            // Semi-implicit Euler, then the hard stops.
            let mut new_q = q + new_qd * dt;
            let mut v = new_qd;
            if new_q <= lim.min {
                new_q = lim.min;
                v = v.max(0.0);
            } else if new_q >= lim.max {
                new_q = lim.max;
                v = v.min(0.0);
            }
            self.q[i] = new_q;
            self.qd[i] = v;
        }
        if mode == Mode::Tracking {
            let target = self.cmd.gripper.clamp(0.0, 1.0).max(self.gripper_stop);
            let step = p.gripper_speed * dt;
            self.gripper += (target - self.gripper).clamp(-step, step);
        }
    }

    /// Status flags at the current model time.
    pub fn status(&self) -> StatusFlags {
        let mut s = StatusFlags::empty();
        s.set(StatusFlags::HYDRAULICS_ON, !self.estop);
        s.set(StatusFlags::BRAKES_ENGAGED, self.mode() == Mode::Braking);
        s.set(
            StatusFlags::SETPOINT_TIMEOUT,
            self.timed_out || self.timeout_report,
        );
        s.set(StatusFlags::ESTOP, self.estop);
        s.set(StatusFlags::FAULT, self.fault);
        let at_stop = self
            .q
            .iter()
            .zip(&self.plant.joints)
            .any(|(&q, l)| q <= l.min + STOP_EPS || q >= l.max - STOP_EPS);
        s.set(StatusFlags::JOINT_LIMIT, at_stop);
        s
    }

    /// The feedback message for the current state.
    pub fn feedback(&self) -> Feedback {
        Feedback {
            status: self.status(),
            q: self.q,
            qd: self.qd,
            gripper: self.gripper,
            wrench: self.wrench,
            ack_seq: self.ack_seq,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::titan::TitanConfig;

    const MS: Duration = Duration::from_millis(1);

    fn plant() -> Plant {
        TitanConfig::parse(include_str!("../../../../config/sim-titan.toml"))
            .unwrap()
            .plant()
    }

    fn drive_to(q: [f64; JOINTS]) -> Setpoint {
        Setpoint {
            flags: SetpointFlags::DRIVE,
            q,
            qd: [0.0; JOINTS],
            gripper: 0.0,
        }
    }

    /// Run `ms` host cycles of 1 ms sending `sp`; returns per-cycle (q, qd).
    fn run(arm: &mut HydraulicArm, sp: &Setpoint, ms: u32) -> Vec<([f64; JOINTS], [f64; JOINTS])> {
        (0..ms)
            .map(|k| {
                let t = arm.now() + MS;
                arm.apply_setpoint(sp, k as u16, t);
                (arm.q(), arm.qd())
            })
            .collect()
    }

    #[test]
    fn starts_home_braked_with_hydraulics() {
        let arm = HydraulicArm::new(plant());
        let fb = arm.feedback();
        assert_eq!(fb.q, plant().home);
        assert!(fb
            .status
            .contains(StatusFlags::HYDRAULICS_ON | StatusFlags::BRAKES_ENGAGED));
        assert!(!fb.status.contains(StatusFlags::SETPOINT_TIMEOUT));
        assert_eq!(fb.wrench, [0.0; 6]);
    }

    #[test]
    fn tracks_goal_within_speed_and_accel_limits() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut goal = p.home;
        goal[0] += 40f64.to_radians();
        goal[2] -= 30f64.to_radians();
        let trace = run(&mut arm, &drive_to(goal), 3000);
        let (q, _) = trace.last().unwrap();
        for i in 0..JOINTS {
            assert!((q[i] - goal[i]).abs() < 0.05f64.to_radians(), "joint {i}");
        }
        let mut peak = 0.0f64;
        for w in trace.windows(2) {
            for i in 0..JOINTS {
                let lim = p.joints[i];
                let (v0, v1) = (w[0].1[i], w[1].1[i]);
                assert!(v1.abs() <= lim.max_vel + 1e-12);
                assert!(
                    (v1 - v0).abs() <= lim.max_acc * 1e-3 + 1e-9,
                    "accel joint {i}"
                );
            }
            peak = peak.max(w[1].1[0].abs());
        }
        // A 40° move saturates the 60°/s azimuth.
        assert!((peak - p.joints[0].max_vel).abs() < 1e-9, "peak {peak}");
        assert!(!arm.status().contains(StatusFlags::BRAKES_ENGAGED));
    }

    #[test]
    fn feed_forward_moves_without_position_error() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut sp = drive_to(p.home);
        let v = 10f64.to_radians();
        let mut t = Duration::ZERO;
        for k in 0..1000u16 {
            t += MS;
            sp.q[5] = p.home[5] + v * t.as_secs_f64();
            sp.qd[5] = v;
            arm.apply_setpoint(&sp, k, t);
        }
        assert!((arm.qd()[5] - v).abs() < 1e-3);
        // Lag of a valve with tau 30 ms is well under a degree at 10°/s.
        assert!((arm.q()[5] - sp.q[5]).abs() < 1f64.to_radians());
    }

    #[test]
    fn hard_stop_sets_joint_limit() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut goal = p.home;
        goal[1] = p.joints[1].max + 0.5; // beyond the shoulder stop
        run(&mut arm, &drive_to(goal), 3000);
        assert_eq!(arm.q()[1], p.joints[1].max);
        assert_eq!(arm.qd()[1], 0.0);
        assert!(arm.status().contains(StatusFlags::JOINT_LIMIT));
        // Backing off clears it.
        run(&mut arm, &drive_to(p.home), 3000);
        assert!(!arm.status().contains(StatusFlags::JOINT_LIMIT));
    }

    #[test]
    fn brake_stops_hard_and_holds() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut goal = p.home;
        goal[0] += 1.5;
        run(&mut arm, &drive_to(goal), 800);
        let v0 = arm.qd()[0];
        assert!(v0 > 0.9 * p.joints[0].max_vel);
        let mut brake = drive_to(goal);
        brake.flags |= SetpointFlags::BRAKE;
        let stop_ms = (v0 / (p.brake_decel_scale * p.joints[0].max_acc) * 1000.0).ceil() as u32;
        run(&mut arm, &brake, stop_ms + 1);
        assert_eq!(arm.qd(), [0.0; JOINTS]);
        assert!(arm.status().contains(StatusFlags::BRAKES_ENGAGED));
        let q = arm.q();
        run(&mut arm, &brake, 500);
        assert_eq!(arm.q(), q);
    }

    #[test]
    fn without_drive_the_arm_holds() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut goal = p.home;
        goal[3] += 0.5;
        run(&mut arm, &drive_to(goal), 200);
        let mut idle = drive_to(goal);
        idle.flags = SetpointFlags::empty();
        run(&mut arm, &idle, 1000);
        assert_eq!(arm.qd(), [0.0; JOINTS]);
        let q = arm.q();
        run(&mut arm, &idle, 300);
        assert_eq!(arm.q(), q);
        assert!((q[3] - goal[3]).abs() > 0.1, "must not have kept tracking");
        assert!(!arm.status().contains(StatusFlags::BRAKES_ENGAGED));
    }

    #[test]
    fn watchdog_brakes_and_fresh_setpoint_clears() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut goal = p.home;
        goal[0] += 1.0;
        run(&mut arm, &drive_to(goal), 300);
        let t = arm.now();
        arm.advance_to(t + p.watchdog - MS);
        assert!(!arm.status().contains(StatusFlags::SETPOINT_TIMEOUT));
        arm.advance_to(t + p.watchdog + MS);
        let s = arm.status();
        assert!(s.contains(StatusFlags::SETPOINT_TIMEOUT | StatusFlags::BRAKES_ENGAGED));
        arm.advance_to(t + Duration::from_secs(1));
        assert_eq!(arm.qd(), [0.0; JOINTS]);
        // Fresh setpoint: reported once, then cleared; tracking again.
        let t = arm.now() + MS;
        arm.apply_setpoint(&drive_to(goal), 1, t);
        assert!(arm.status().contains(StatusFlags::SETPOINT_TIMEOUT));
        assert!(!arm.setpoint_timed_out());
        run(&mut arm, &drive_to(goal), 20);
        let s = arm.status();
        assert!(!s.intersects(StatusFlags::SETPOINT_TIMEOUT | StatusFlags::BRAKES_ENGAGED));
        assert!(arm.qd()[0] > 0.0);
    }

    #[test]
    fn estop_latches_until_reset() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut sp = drive_to(p.home);
        sp.flags |= SetpointFlags::ESTOP;
        run(&mut arm, &sp, 5);
        let s = arm.status();
        assert!(s.contains(StatusFlags::ESTOP | StatusFlags::BRAKES_ENGAGED));
        assert!(!s.contains(StatusFlags::HYDRAULICS_ON));
        run(&mut arm, &drive_to(p.home), 5);
        assert!(arm.status().contains(StatusFlags::ESTOP), "latched");
        let mut reset = drive_to(p.home);
        reset.flags |= SetpointFlags::RESET_FAULT;
        run(&mut arm, &reset, 1);
        assert!(!arm
            .status()
            .intersects(StatusFlags::ESTOP | StatusFlags::BRAKES_ENGAGED));
    }

    #[test]
    fn injected_fault_holds_until_reset() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        arm.inject_fault();
        let mut goal = p.home;
        goal[0] += 1.0;
        run(&mut arm, &drive_to(goal), 100);
        assert!(arm.status().contains(StatusFlags::FAULT));
        assert_eq!(arm.q(), p.home);
        let mut reset = drive_to(goal);
        reset.flags |= SetpointFlags::RESET_FAULT;
        run(&mut arm, &reset, 100);
        assert!(!arm.status().contains(StatusFlags::FAULT));
        assert!(arm.q()[0] > p.home[0]);
    }

    #[test]
    fn a_gripper_stop_keeps_the_jaws_from_closing_past_it() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut sp = drive_to(p.home);
        sp.gripper = 1.0;
        run(&mut arm, &sp, 3000);
        arm.set_gripper_stop(0.4);
        sp.gripper = 0.1;
        run(&mut arm, &sp, 3000);
        let g = arm.feedback().gripper;
        assert!((g - 0.4).abs() < 1e-9, "{g}");
        arm.set_gripper_stop(0.0);
        run(&mut arm, &sp, 3000);
        assert!((arm.feedback().gripper - 0.1).abs() < 1e-9);
    }

    #[test]
    fn gripper_rate_limited() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        let mut sp = drive_to(p.home);
        sp.gripper = 1.0;
        run(&mut arm, &sp, 500);
        // The first millisecond still ran under the initial BRAKE command.
        let g = arm.feedback().gripper;
        assert!((g - p.gripper_speed * 0.499).abs() < 1e-9, "{g}");
        run(&mut arm, &sp, 2000);
        assert_eq!(arm.feedback().gripper, 1.0);
    }

    #[test]
    fn ack_seq_and_long_gaps() {
        let p = plant();
        let mut arm = HydraulicArm::new(p.clone());
        arm.apply_setpoint(&drive_to(p.home), 4242, Duration::from_millis(3));
        assert_eq!(arm.feedback().ack_seq, 4242);
        // A huge gap must not take forever.
        arm.advance_to(Duration::from_secs(100_000));
        assert_eq!(arm.now(), Duration::from_secs(100_000));
        // Time going backwards is ignored.
        arm.advance_to(Duration::from_secs(1));
        assert_eq!(arm.now(), Duration::from_secs(100_000));
    }
}
