//! The executive's loop: serve `hmctr/executive/control`, watch the servo and the master,
//! publish the mode on change and as a heartbeat, and the segments and assist definitions the
//! plan calls for.

use std::time::{Duration, Instant};

use hmctr_ipc::{Ipc, IpcError, ServiceServer, TopicPublisher, TopicSubscriber};
use shared_types::{
    monotonic_ns, request_flag, AssistConfig, ControlKind, EstopAction, EstopRequest, EstopSource,
    ExecutiveControl, ExecutiveMode, ExecutiveReply, ExecutiveRequest, MasterState, Segment,
    ServoState, Stimulus, Text,
};

use crate::executor::{Answer, Executor, Outputs};
use crate::fsm::Source;

struct Ports {
    segment: TopicPublisher<Segment>,
    assist: TopicPublisher<AssistConfig>,
    estop: TopicPublisher<EstopRequest>,
}

impl Outputs for Ports {
    fn segment(&mut self, segment: Segment) {
        if self.segment.publish(segment).is_err() {
            tracing::error!("segment {} not published", segment.segment_id);
        }
    }
    fn assist(&mut self, config: AssistConfig) {
        let _ = self.assist.publish(config);
    }
    fn estop(&mut self, reason: &str) {
        let _ = self.estop.publish(EstopRequest {
            action: EstopAction::Stop as u8,
            source: EstopSource::Executive as u8,
            reason: Text::new(reason),
            ..Default::default()
        });
    }
}

pub struct Service {
    pub executor: Executor,
    ports: Ports,
    mode: TopicPublisher<ExecutiveMode>,
    control: ServiceServer<ExecutiveControl>,
    servo: TopicSubscriber<ServoState>,
    master: TopicSubscriber<MasterState>,
    servo_timeout_ns: u64,
    master_timeout_ns: u64,
    heartbeat: Duration,
}

pub struct Timeouts {
    pub servo: Duration,
    pub master: Duration,
    pub heartbeat: Duration,
}

impl Service {
    pub fn new(ipc: &Ipc, executor: Executor, t: Timeouts) -> Result<Self, IpcError> {
        Ok(Self {
            executor,
            ports: Ports {
                segment: ipc.publisher()?,
                assist: ipc.publisher()?,
                estop: ipc.publisher()?,
            },
            mode: ipc.publisher()?,
            control: ipc.server()?,
            servo: ipc.subscriber()?,
            master: ipc.subscriber()?,
            servo_timeout_ns: t.servo.as_nanos() as u64,
            master_timeout_ns: t.master.as_nanos() as u64,
            heartbeat: t.heartbeat,
        })
    }

    fn handle(executor: &mut Executor, ports: &mut Ports, r: &ExecutiveRequest) -> ExecutiveReply {
        let answer = match ControlKind::from_u8(r.kind) {
            Some(ControlKind::Stimulus) => match Stimulus::from_u8(r.stimulus) {
                Some(s) => executor.stimulus(s, Source::Operator, ports),
                None => Answer {
                    accepted: false,
                    message: format!("unknown stimulus {}", r.stimulus),
                    body: String::new(),
                },
            },
            Some(k @ (ControlKind::LoadPlan | ControlKind::CheckPlan)) => executor.load_plan(
                r.name.as_str(),
                r.text.as_str(),
                r.flags & request_flag::LEGACY_TYPOS != 0,
                k == ControlKind::LoadPlan,
            ),
            Some(ControlKind::ShowPlan) => executor.show_plan(),
            Some(ControlKind::Status) => executor.status(),
            Some(ControlKind::SelectAssist) => executor.select_assist(r.assist_functions, ports),
            Some(ControlKind::DefineAssist) => executor.define_assist(r.text.as_str(), ports),
            Some(ControlKind::ShowAssist) => executor.show_assist(),
            Some(ControlKind::PlanText) => executor.plan_text(),
            None => Answer {
                accepted: false,
                message: format!("unknown request kind {}", r.kind),
                body: String::new(),
            },
        };
        if !answer.accepted {
            tracing::info!("refused: {}", answer.message);
        }
        let st = executor.state;
        ExecutiveReply {
            message: Text::new(&answer.message),
            body: Text::new(&answer.body),
            accepted: answer.accepted as u8,
            fsm_state: st.fsm as u8,
            subchain_state: st.sub as u8,
            ..Default::default()
        }
    }

    /// One pass: observe, serve, publish.
    pub fn cycle(&mut self, last_mode: &mut Option<(ExecutiveMode, Instant)>) {
        let now = monotonic_ns();
        let servo = self
            .servo
            .latest(now)
            .filter(|l| l.age_ns <= self.servo_timeout_ns)
            .map(|l| l.sample);
        let master = self
            .master
            .latest(now)
            .is_some_and(|l| l.age_ns <= self.master_timeout_ns && l.sample.link_healthy == 1);
        self.executor
            .observe(servo.as_ref(), master, &mut self.ports);
        let (executor, ports) = (&mut self.executor, &mut self.ports);
        self.control.serve(|r| Self::handle(executor, ports, r));
        let m = self.executor.mode();
        let changed = last_mode.is_none_or(|(prev, t)| prev != m || t.elapsed() >= self.heartbeat);
        if changed {
            let _ = self.mode.publish(m);
            *last_mode = Some((m, Instant::now()));
        }
    }

    pub fn run(&mut self, rate_hz: f64) {
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        let mut last_mode = None;
        let mut watchdog =
            hmctr_runtime::notify::Watchdog::ready("serving hmctr/executive/control");
        while !hmctr_runtime::signals::stop_requested() {
            self.cycle(&mut last_mode);
            watchdog.tick();
            std::thread::sleep(period);
        }
    }
}
