//! One whole servo cycle: poll every input once, step the core, send the setpoint, publish the
//! state. Nothing here waits, allocates or locks (see `tests/cycle_no_alloc.rs`).

use std::os::fd::{FromRawFd, OwnedFd};
use std::sync::atomic::Ordering;
use std::sync::Arc;

use hmctr_ipc::{Ipc, IpcError, Latest, TopicPublisher, TopicSubscriber};
use shared_types::{
    AssistedTwist, EstopRequest, ExecutiveMode, MasterState, Segment, ServoState, Topic,
};

use crate::core::{Input, Inputs, ServoCore};
use crate::events::Shared;
use crate::link::TitanLink;
use crate::rt::CycleTiming;

/// The servo's ports and state, owned by the cycle thread.
pub struct Servo {
    pub core: ServoCore,
    pub link: TitanLink,
    mode: TopicSubscriber<ExecutiveMode>,
    twist: TopicSubscriber<AssistedTwist>,
    master: TopicSubscriber<MasterState>,
    segment: TopicSubscriber<Segment>,
    estop: TopicSubscriber<EstopRequest>,
    state: TopicPublisher<ServoState>,
    shared: Arc<Shared>,
    publish_failures: u64,
}

fn input<T: Topic + Copy>(l: Option<Latest<T>>) -> Option<Input<T>> {
    l.map(|l| Input {
        sample: l.sample,
        age_ns: l.age_ns,
    })
}

impl Servo {
    pub fn new(
        core: ServoCore,
        link: TitanLink,
        ipc: &Ipc,
        shared: Arc<Shared>,
    ) -> Result<Self, IpcError> {
        Ok(Self {
            core,
            link,
            mode: ipc.subscriber()?,
            twist: ipc.subscriber()?,
            master: ipc.subscriber()?,
            segment: ipc.subscriber()?,
            estop: ipc.subscriber()?,
            state: ipc.publisher()?,
            shared,
            publish_failures: 0,
        })
    }

    /// Runs one cycle at `now_ns` with the timing measured so far.
    pub fn run(&mut self, now_ns: u64, timing: &CycleTiming) {
        // A device the supervisor reopened for us.
        if !self.link.is_attached() {
            let fd = self.shared.new_fd.swap(-1, Ordering::AcqRel);
            if fd >= 0 {
                // SAFETY: the supervisor handed over an open descriptor it no longer owns.
                self.link.attach(unsafe { OwnedFd::from_raw_fd(fd) });
            }
        }
        let feedback = self.link.poll();
        self.shared
            .link_detached
            .store(!self.link.is_attached(), Ordering::Relaxed);

        let core = &mut self.core;
        self.estop.drain(|r| core.estop_request(r.action));
        let inputs = Inputs {
            now_ns,
            feedback,
            mode: input(self.mode.latest(now_ns)),
            twist: input(self.twist.latest(now_ns)),
            master: input(self.master.latest(now_ns)),
            segment: input(self.segment.latest(now_ns)),
        };
        let setpoint = self.core.step(&inputs);
        if let Some(seq) = self.link.send(&setpoint) {
            self.core.sent(&setpoint, seq);
        }

        let mut s = ServoState::default();
        self.core.fill_state(&mut s);
        s.timing = timing.now;
        s.bad_frames = self.link.bad_frames();
        if self.state.publish(s).is_err() {
            self.publish_failures += 1;
        }

        self.shared.post(self.core.take_events());
        self.shared
            .link_healthy
            .store(self.core.link_healthy(), Ordering::Relaxed);
        self.shared
            .cycles
            .store(timing.now.cycles, Ordering::Relaxed);
        self.shared
            .overruns
            .store(timing.now.overruns, Ordering::Relaxed);
    }

    pub fn publish_failures(&self) -> u64 {
        self.publish_failures
    }
}

impl Servo {
    /// Runs cycles on absolute deadlines until `shared.stop` is set; returns the timing. The
    /// loop alone is the real-time section of the pool allocator, so its miss count speaks of
    /// the cycles only.
    pub fn run_until_stopped(&mut self, period_ns: u64) -> CycleTiming {
        let mut timing = CycleTiming::new(period_ns);
        hmctr_runtime::rt_alloc::enter_rt_thread();
        let mut deadline = crate::rt::now_ns() + period_ns;
        while !self.shared.stop.load(Ordering::Relaxed) && !hmctr_runtime::signals::stop_requested()
        {
            crate::rt::sleep_until(deadline);
            let woke = crate::rt::now_ns();
            timing.woke(woke as i64 - deadline as i64);
            self.run(woke, &timing);
            let done = crate::rt::now_ns();
            timing.computed(done - woke);
            deadline += period_ns;
            if done > deadline {
                // Missed whole periods: skip them rather than run a burst of late cycles.
                let behind = (done - deadline) / period_ns + 1;
                deadline += behind * period_ns;
            }
        }
        hmctr_runtime::rt_alloc::leave_rt_thread();
        timing
    }
}
