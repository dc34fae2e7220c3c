//! The executive's loop: serve `hmctr/executive/control`, watch the servo and the master,
//! publish the mode on change and as a heartbeat, and the segments and assist definitions the
//! plan calls for.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use hmctr_ipc::{Ipc, IpcError, ServiceServer, TopicPublisher, TopicSubscriber};
use shared_types::{
    fit_message, monotonic_ns, AssistConfig, ControlKind, EstopAction, EstopRequest, EstopSource,
    ExecutiveControl, ExecutiveMode, ExecutiveReply, ExecutiveRequest, KeptReplies, MasterState,
    RequestFlags, Segment, ServoState, StepStatus, Stimulus, Text, TextAssembly, TextPart,
    KEPT_REPLIES, STEP_PAGE,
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
    talk: Conversation,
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
            talk: Conversation::new(),
        })
    }

    /// One pass: observe, serve, publish.
    pub fn cycle(&mut self, last_mode: &mut Option<(ExecutiveMode, Instant)>) {
        // The latched topics (DESIGN.md §3): the definition in force exists from the start,
        // and a subscriber that arrives later gets the last sample (iceoryx2 hands history
        // over only when the publisher sends or updates its connections).
        if self.ports.assist.last_seq() == 0 {
            let _ = self.ports.assist.publish(self.executor.assist_in_force());
        }
        self.ports.assist.deliver_history();
        self.ports.segment.deliver_history();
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
        let (executor, ports, talk) = (&mut self.executor, &mut self.ports, &mut self.talk);
        self.control.serve(|r| talk.handle(executor, ports, r));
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

/// Texts arriving in parts that are not whole yet, at most this many at once (the oldest is
/// dropped).
const MAX_UPLOADS: usize = 4;

/// A text arriving in parts, and the request it belongs to.
struct Upload {
    kind: u8,
    name: String,
    flags: u8,
    text: TextAssembly,
}

/// What a request's text part came to.
enum Received {
    /// The whole text; the first part's name and flags when it came in several.
    Whole {
        text: String,
        first: Option<(String, u8)>,
    },
    /// More parts are to come: the answer says how far it got.
    Partial(Answer),
    /// The part was refused, and why.
    Refused(String),
}

/// A reply too long for one sample, kept until its parts are fetched.
struct Kept {
    id: u64,
    head: ExecutiveReply,
    body: String,
    steps: Vec<StepStatus>,
    parts: u32,
}

/// The request-response side of the executive: reassembling texts sent in parts, answering,
/// and handing out long replies part by part (the protocol is `shared_types::TextPart`'s).
pub struct Conversation {
    uploads: VecDeque<Upload>,
    kept: KeptReplies<Kept>,
}

impl Default for Conversation {
    fn default() -> Self {
        Self::new()
    }
}

impl Conversation {
    pub fn new() -> Self {
        Self {
            uploads: VecDeque::new(),
            kept: KeptReplies::default(),
        }
    }

    /// Answers one request.
    pub fn handle(
        &mut self,
        executor: &mut Executor,
        ports: &mut dyn Outputs,
        r: &ExecutiveRequest,
    ) -> ExecutiveReply {
        let kind = ControlKind::from_u8(r.kind);
        if kind == Some(ControlKind::ReplyPart) {
            return self.reply_part(executor, r.reply_id, r.reply_part);
        }
        // Requests that carry a text wait for all of it.
        let mut name = r.name.as_str().to_string();
        let mut flags = r.flags;
        let text = match kind {
            Some(ControlKind::LoadPlan | ControlKind::CheckPlan | ControlKind::DefineAssist) => {
                match self.receive(r) {
                    Received::Refused(why) => return self.reply(executor, Answer::no(why), false),
                    Received::Partial(progress) => return self.reply(executor, progress, false),
                    Received::Whole { text, first } => {
                        if let Some((n, f)) = first {
                            (name, flags) = (n, f);
                        }
                        text
                    }
                }
            }
            _ => String::new(),
        };
        let answer = match kind {
            Some(ControlKind::Stimulus) => match Stimulus::from_u8(r.stimulus) {
                Some(s) => executor.stimulus(s, Source::Operator, ports),
                None => Answer::no(format!("unknown stimulus {}", r.stimulus)),
            },
            Some(k @ (ControlKind::LoadPlan | ControlKind::CheckPlan)) => executor.load_plan(
                &name,
                &text,
                RequestFlags::from_bits_retain(flags).contains(RequestFlags::LEGACY_TYPOS),
                k == ControlKind::LoadPlan,
            ),
            Some(ControlKind::ShowPlan) => executor.show_plan(),
            Some(ControlKind::Status) => executor.status(),
            Some(ControlKind::SelectAssist) => executor.select_assist(r.assist_functions, ports),
            Some(ControlKind::DefineAssist) => executor.define_assist(&text, ports),
            Some(ControlKind::ShowAssist) => executor.show_assist(),
            Some(ControlKind::PlanText) => executor.plan_text(),
            Some(ControlKind::ReplyPart) => unreachable!("answered above"),
            None => Answer::no(format!("unknown request kind {}", r.kind)),
        };
        if !answer.accepted {
            tracing::info!("refused: {}", answer.message);
        }
        let steps = matches!(kind, Some(ControlKind::Status | ControlKind::ShowPlan));
        self.reply(executor, answer, steps)
    }

    /// The request's text, once all of it has arrived.
    fn receive(&mut self, r: &ExecutiveRequest) -> Received {
        let p = &r.text;
        if p.count() <= 1 {
            return match TextAssembly::start(p) {
                Ok(a) => Received::Whole {
                    text: a.into_text(),
                    first: None,
                },
                Err(e) => Received::Refused(e.to_string()),
            };
        }
        if p.part == 0 {
            let text = match TextAssembly::start(p) {
                Ok(a) => a,
                Err(e) => return Received::Refused(e.to_string()),
            };
            self.uploads
                .retain(|u| u.text.transfer_id() != p.transfer_id);
            if self.uploads.len() == MAX_UPLOADS {
                self.uploads.pop_front();
            }
            self.uploads.push_back(Upload {
                kind: r.kind,
                name: r.name.as_str().to_string(),
                flags: r.flags,
                text,
            });
            return Received::Partial(Answer::ok(format!("part 1 of {} received", p.count())));
        }
        let Some(i) = self
            .uploads
            .iter()
            .position(|u| u.text.transfer_id() == p.transfer_id)
        else {
            // Let the assembly word the refusal (no such transfer in progress).
            return Received::Refused(TextAssembly::start(p).map(|_| ()).unwrap_err().to_string());
        };
        let u = &mut self.uploads[i];
        if u.kind != r.kind {
            let was = ControlKind::from_u8(u.kind).map_or("?", |k| k.name());
            let now = ControlKind::from_u8(r.kind).map_or("?", |k| k.name());
            self.uploads.remove(i);
            return Received::Refused(format!(
                "transfer {}: part {} is a {now} request, part 1 was {was}; the transfer is \
                 dropped: send the text again from its first part",
                p.transfer_id,
                p.part + 1
            ));
        }
        match u.text.push(p) {
            Err(e) => {
                self.uploads.remove(i);
                Received::Refused(e.to_string())
            }
            Ok(false) => Received::Partial(Answer::ok(format!(
                "part {} of {} received",
                p.part + 1,
                p.count()
            ))),
            Ok(true) => {
                let u = self.uploads.remove(i).expect("found above");
                Received::Whole {
                    text: u.text.into_text(),
                    first: Some((u.name, u.flags)),
                }
            }
        }
    }

    /// The reply to an answer, with the executive's state; part 0 of it when the body or the
    /// steps do not fit in one (the rest is kept for [`Conversation::reply_part`]).
    fn reply(&mut self, executor: &Executor, answer: Answer, steps: bool) -> ExecutiveReply {
        let (message, body) = fit_message(&answer.message, &answer.body);
        let mut head = ExecutiveReply {
            message,
            accepted: answer.accepted as u8,
            ..Default::default()
        };
        executor.fill_state(&mut head);
        let steps = if steps {
            executor.step_statuses()
        } else {
            Vec::new()
        };
        let parts = TextPart::split(&body, 0)
            .len()
            .max(steps.len().div_ceil(STEP_PAGE))
            .max(1) as u32;
        let id = self.kept.transfer_id(parts);
        let kept = Kept {
            id,
            head,
            body,
            steps,
            parts,
        };
        let first = page(&kept, 0);
        self.kept.keep(id, kept);
        first
    }

    /// Part `k` of the kept reply `id`.
    fn reply_part(&self, executor: &Executor, id: u64, k: u32) -> ExecutiveReply {
        let Some(kept) = self.kept.get(id) else {
            let mut r = ExecutiveReply {
                message: fit_message(
                    &format!(
                        "reply {id} is not kept (only the last {KEPT_REPLIES} long replies \
                         are, and not across a restart): ask again"
                    ),
                    "",
                )
                .0,
                ..Default::default()
            };
            executor.fill_state(&mut r);
            return r;
        };
        if k >= kept.parts {
            let mut r = kept.head;
            r.accepted = 0;
            r.message = Text::new(&format!(
                "reply {id} has {} parts, there is no part {}",
                kept.parts,
                k + 1
            ));
            return r;
        }
        page(kept, k)
    }
}

/// Part `k` of a reply: its body part and its page of steps.
fn page(kept: &Kept, k: u32) -> ExecutiveReply {
    let mut r = kept.head;
    let pieces = TextPart::split(&kept.body, 0);
    let mut body = pieces.get(k as usize).copied().unwrap_or_default();
    body.transfer_id = kept.id;
    body.part = k;
    body.parts = kept.parts;
    r.body = body;
    let first = (k as usize * STEP_PAGE).min(kept.steps.len());
    let page = &kept.steps[first..(first + STEP_PAGE).min(kept.steps.len())];
    r.steps[..page.len()].copy_from_slice(page);
    r.steps_first = first as u32;
    r.steps_len = page.len() as u32;
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use hmctr_kinematics::Titan2;
    use shared_types::{FsmState, StepState, TEXT_PART_MAX};

    struct Nowhere;
    impl Outputs for Nowhere {
        fn segment(&mut self, _: Segment) {}
        fn assist(&mut self, _: AssistConfig) {}
        fn estop(&mut self, _: &str) {}
    }

    fn fixture(name: &str) -> String {
        std::fs::read_to_string(format!(
            "{}/../../config/plans/{name}",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap()
    }

    /// Figure B-14's moves over and over, numbered 1…`steps`: every pose reachable, every
    /// move one the seed's plan makes (the last one leads back to its first).
    fn long_plan(steps: usize) -> String {
        let b14 = fixture("fig_b14.plan");
        let moves: Vec<&str> = b14
            .lines()
            .filter_map(|l| l.split_once(' ').map(|(_, rest)| rest))
            .filter(|rest| rest.starts_with("move "))
            .collect();
        (0..steps)
            .map(|i| format!("{} {}\n", i + 1, moves[i % moves.len()]))
            .collect()
    }

    fn executor(tag: &str) -> Executor {
        let dir = std::env::temp_dir().join(format!("hmctr-exsvc-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        Executor::new(Titan2::nominal(), dir, 1.0).0
    }

    fn load_part(p: TextPart, name: &str) -> ExecutiveRequest {
        ExecutiveRequest {
            kind: ControlKind::LoadPlan as u8,
            text: p,
            name: Text::new(name),
            ..Default::default()
        }
    }

    /// The whole of a reply: its body and steps, fetching every part after the first.
    fn whole(
        talk: &mut Conversation,
        ex: &mut Executor,
        first: ExecutiveReply,
    ) -> (String, Vec<StepStatus>) {
        let mut body = TextAssembly::start(&first.body).unwrap();
        let mut steps = first.step_page().to_vec();
        for k in 1..first.body.count() {
            let r = talk.handle(
                ex,
                &mut Nowhere,
                &ExecutiveRequest {
                    kind: ControlKind::ReplyPart as u8,
                    reply_id: first.body.transfer_id,
                    reply_part: k,
                    ..Default::default()
                },
            );
            assert_eq!(r.accepted, 1, "{}", r.message.as_str());
            assert_eq!(r.steps_first as usize, steps.len());
            body.push(&r.body).unwrap();
            steps.extend_from_slice(r.step_page());
        }
        assert!(body.is_whole());
        (body.into_text(), steps)
    }

    #[test]
    fn a_400_step_plan_loads_in_parts_and_its_report_and_steps_come_back_whole() {
        let mut ex = executor("long");
        let mut talk = Conversation::new();
        let text = long_plan(400);
        assert!(text.len() > 4 * TEXT_PART_MAX, "{} bytes", text.len());
        let parts = TextPart::split(&text, 77);
        let n = parts.len();
        let mut last = None;
        for (k, p) in parts.into_iter().enumerate() {
            let r = talk.handle(&mut ex, &mut Nowhere, &load_part(p, "long.plan"));
            assert_eq!(r.accepted, 1, "{}", r.message.as_str());
            if k + 1 < n {
                assert_eq!(
                    r.message.as_str(),
                    format!("part {} of {n} received", k + 1)
                );
            }
            last = Some(r);
        }
        let r = last.unwrap();
        assert_eq!(r.message.as_str(), "long.plan loaded");
        assert!(r.body.count() > 1, "a 400-row report does not fit one part");
        let (report, _) = whole(&mut talk, &mut ex, r);
        assert!(report.len() > TEXT_PART_MAX);
        assert_eq!(report.lines().count(), 402, "header, 400 rows, summary");
        assert!(report.ends_with("plan OK: 400 steps, 0 with errors, 0 with warnings"));

        // Status: the state as fields, the steps page by page.
        let s = talk.handle(
            &mut ex,
            &mut Nowhere,
            &ExecutiveRequest {
                kind: ControlKind::Status as u8,
                ..Default::default()
            },
        );
        assert_eq!(s.fsm_state, FsmState::Idle as u8);
        assert_eq!(s.plan_name.as_str(), "long.plan");
        assert_eq!((s.plan_steps, s.cursor, s.step_in_progress), (400, 0, 0));
        assert_eq!(s.body.count(), 2, "400 steps are two pages");
        let (_, steps) = whole(&mut talk, &mut ex, s);
        assert_eq!(steps.len(), 400);
        assert!(steps
            .iter()
            .enumerate()
            .all(|(i, s)| s.number == i as u32 + 1 && s.state == StepState::Pending as u8));

        // The plan text comes back whole too (`hmctl plan edit`).
        let p = talk.handle(
            &mut ex,
            &mut Nowhere,
            &ExecutiveRequest {
                kind: ControlKind::PlanText as u8,
                ..Default::default()
            },
        );
        assert_eq!(whole(&mut talk, &mut ex, p).0, text);
    }

    #[test]
    fn a_gap_a_stray_part_or_a_cut_part_is_refused_and_the_loaded_plan_stays() {
        let mut ex = executor("gap");
        let mut talk = Conversation::new();
        let fig3 = TextPart::whole(&fixture("fig3.plan")).unwrap();
        let r = talk.handle(&mut ex, &mut Nowhere, &load_part(fig3, "fig3.plan"));
        assert_eq!(r.accepted, 1, "{}", r.message.as_str());
        let parts = TextPart::split(&long_plan(400), 5);
        let n = parts.len();
        // A gap: part 3 after part 1; the transfer is then gone, so part 2 is refused too.
        assert_eq!(
            talk.handle(&mut ex, &mut Nowhere, &load_part(parts[0], "l"))
                .accepted,
            1
        );
        let r = talk.handle(&mut ex, &mut Nowhere, &load_part(parts[2], "l"));
        assert_eq!(r.accepted, 0);
        let all = format!("{} {}", r.message.as_str(), r.body.text.as_str());
        assert!(
            all.contains(&format!("part 3 of {n} arrived where part 2 was expected")),
            "{all}"
        );
        let r = talk.handle(&mut ex, &mut Nowhere, &load_part(parts[1], "l"));
        assert_eq!(r.accepted, 0);
        // A part cut short by its sender.
        let mut cut = parts[0];
        cut.len += 10;
        let r = talk.handle(&mut ex, &mut Nowhere, &load_part(cut, "l"));
        assert_eq!(r.accepted, 0);
        // A kept reply that does not exist.
        let r = talk.handle(
            &mut ex,
            &mut Nowhere,
            &ExecutiveRequest {
                kind: ControlKind::ReplyPart as u8,
                reply_id: 12345,
                reply_part: 1,
                ..Default::default()
            },
        );
        assert_eq!(r.accepted, 0);
        assert!(
            r.message.as_str().contains("not kept"),
            "{}",
            r.message.as_str()
        );
        // Every refusal left fig3 loaded.
        assert_eq!(r.plan_name.as_str(), "fig3.plan");
        assert_eq!(r.plan_steps, 10);
    }

    #[test]
    fn a_message_too_long_for_its_field_arrives_whole_in_the_body() {
        let mut ex = executor("longmsg");
        let mut talk = Conversation::new();
        let name = format!("{}.plan", "n".repeat(50));
        let bad = TextPart::whole("1 move x 1 y 2 z 3 roll 0 pitch 0 yaw 0 Griper 70 TimeDur 5\n");
        let r = talk.handle(&mut ex, &mut Nowhere, &load_part(bad.unwrap(), &name));
        assert_eq!(r.accepted, 0);
        assert!(r.message.as_str().ends_with(" …"), "{}", r.message.as_str());
        assert!(
            r.body
                .checked()
                .unwrap()
                .contains("(did you mean \"Gripper\"?)"),
            "{}",
            r.body.text.as_str()
        );
    }
}
