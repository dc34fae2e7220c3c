//! A perfect plant for core tests: the measured pose is the last setpoint.
#![allow(dead_code)] // each test binary uses a different part of the bench

use hmctr_kinematics::Titan2;
use hmctr_servo::core::{Input, Inputs, ServoCore};
use hmctr_servo::ServoConfig;
use hmctr_titan_link::{Feedback, Setpoint, SetpointFlags, StatusFlags};
use shared_types::{ControllerMode, ExecutiveMode, Segment};

pub const DT_NS: u64 = 1_000_000;

pub fn config() -> ServoConfig {
    ServoConfig::parse("[link]\ndevice = \"/dev/null\"\n", "test").unwrap()
}

pub struct Bench {
    pub core: ServoCore,
    pub now: u64,
    pub fb: Feedback,
    pub last: Setpoint,
    /// Sequence number of the last setpoint "written"; the plant acknowledges it at once.
    pub seq: u16,
}

impl Bench {
    pub fn new(q0: [f64; 6]) -> Self {
        let core = ServoCore::new(Titan2::nominal(), &config());
        let fb = Feedback {
            status: StatusFlags::HYDRAULICS_ON,
            q: q0,
            gripper: 0.5,
            ..Feedback::default()
        };
        Self {
            core,
            now: 1_000_000_000,
            fb,
            last: Setpoint::default(),
            seq: 0,
        }
    }

    /// One cycle with `inputs` (now and feedback filled in); the plant follows the setpoint.
    pub fn step(&mut self, mut inputs: Inputs) -> Setpoint {
        if inputs.feedback.is_none() {
            inputs.feedback = Some(self.fb);
        }
        self.step_as_given(inputs)
    }

    /// One cycle in which no reply reaches the host (lost or cut short on the line); the plant
    /// still follows the setpoint.
    pub fn step_without_reply(&mut self, mut inputs: Inputs) -> Setpoint {
        inputs.feedback = None;
        self.step_as_given(inputs)
    }

    fn step_as_given(&mut self, mut inputs: Inputs) -> Setpoint {
        self.now += DT_NS;
        inputs.now_ns = self.now;
        let sp = self.core.step(&inputs);
        self.seq = self.seq.wrapping_add(1);
        self.core.sent(&sp, self.seq);
        self.fb.ack_seq = self.seq;
        if sp.flags.contains(SetpointFlags::DRIVE) {
            self.fb.q = sp.q;
            self.fb.qd = sp.qd;
            self.fb.gripper = sp.gripper;
        }
        self.last = sp;
        sp
    }

    pub fn mode(&self, mode: ControllerMode, segment_id: u64) -> Option<Input<ExecutiveMode>> {
        Some(Input {
            sample: ExecutiveMode {
                seq: 1,
                stamp_ns: self.now,
                segment_id,
                controller_mode: mode as u8,
                ..Default::default()
            },
            age_ns: 0,
        })
    }
}

pub fn segment(id: u64, q_goal: [f64; 6], duration_s: f64) -> Option<Input<Segment>> {
    Some(Input {
        sample: Segment {
            seq: id,
            segment_id: id,
            q_goal,
            duration_s,
            gripper: 0.7,
            ..Default::default()
        },
        age_ns: 0,
    })
}

/// The simulator's home pose: well inside every range and away from singularities (the
/// mid-range elbow would be the stretched, singular one).
pub fn home(model: &Titan2) -> [f64; 6] {
    let q = [0.0f64, 45.0, -90.0, 45.0, 0.0, 0.0].map(f64::to_radians);
    assert!(model.within_limits(&q.into()));
    q
}
