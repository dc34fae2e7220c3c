//! The reader's loop: poll the master, publish `hmctr/master/state`, turn key presses into
//! stimulus requests (or an e-stop), and keep the LCD on the screen the executive's state calls
//! for, with the answer to the last key and the processes that are down.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use hmctr_ipc::liveness::{self, Census, Process};
use hmctr_ipc::{Ipc, TopicPublisher, TopicSubscriber};
use shared_types::{
    monotonic_ns, AssistedTwist, ControlKind, ControllerMode, EstopAction, EstopRequest,
    EstopSource, ExecutiveControl, ExecutiveMode, ExecutiveRequest, FsmState, MasterState,
    Rejection, RequestSource, ServoState, SubchainState, Text,
};

use crate::arm::MasterArm;
use crate::link::MasterLink;
use crate::menu::{KeyAction, Screen, ASSIST_NOTE_LINE, DOWN_LINE, SERVO_NOTE_LINE};

/// The servo's rejected inputs are counted over windows this long for the LCD's rate.
const REJECTION_WINDOW_NS: u64 = 1_000_000_000;
/// An assisted twist older than this says nothing about the assist now.
const ASSIST_NOTE_AGE_NS: u64 = 200_000_000;

/// The processes the operator depends on whose loss the LCD names (seed B.3.3's screens say
/// nothing of them: without this, a dead assist only shows as an arm that will not move).
pub const WATCHED: [Process; 5] = [
    liveness::SERVO,
    liveness::EXECUTIVE,
    liveness::ASSIST,
    liveness::SENSOR_HEAD,
    liveness::AUTOSCAN,
];

/// How often the lab's nodes are counted for the LCD.
pub const CENSUS_PERIOD: Duration = Duration::from_millis(250);

/// Takes a [`Census`] of the lab every `period` on its own thread (it lists a directory and
/// reads a file per node: never in the serial loop) and hands each to the reader.
pub fn spawn_census(instance: String, period: Duration) -> mpsc::Receiver<Census> {
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .name("census".into())
        .spawn(move || {
            let mut failing = false;
            loop {
                match Census::take(&instance) {
                    Ok(c) => {
                        failing = false;
                        if tx.send(c).is_err() {
                            break;
                        }
                    }
                    Err(e) if !failing => {
                        failing = true;
                        tracing::warn!("cannot count the lab's processes: {e}");
                    }
                    Err(_) => {}
                }
                std::thread::sleep(period);
            }
        })
        .expect("spawn census thread");
    rx
}

/// What a key press asks the executive, sent to the request thread.
#[derive(Debug, Clone, Copy)]
pub enum Ask {
    Stimulus(shared_types::Stimulus),
    SelectAssist(u8),
}

/// Runs requests to the executive on their own thread (a bounded wait there never delays a
/// master sample). Answers come back as one line for the LCD. The thread ends once the
/// sender is dropped (and its request in flight, if any, is answered or times out): join it
/// before the process exits, so that its node leaves the lab as the process does.
pub fn spawn_requester(
    instance: String,
    timeout: Duration,
) -> (
    mpsc::Sender<Ask>,
    mpsc::Receiver<String>,
    std::thread::JoinHandle<()>,
) {
    let (ask_tx, ask_rx) = mpsc::channel::<Ask>();
    let (ans_tx, ans_rx) = mpsc::channel::<String>();
    let thread = std::thread::Builder::new()
        .name("executive-requests".into())
        .spawn(move || {
            let ipc = match Ipc::open_instance("hmctr_minimaster_requests", &instance) {
                Ok(i) => i,
                Err(e) => {
                    let _ = ans_tx.send(format!("no IPC: {e}"));
                    return;
                }
            };
            let mut client = match ipc.client::<ExecutiveControl>() {
                Ok(c) => c,
                Err(e) => {
                    let _ = ans_tx.send(format!("no executive service: {e}"));
                    return;
                }
            };
            for ask in ask_rx {
                let mut req = ExecutiveRequest {
                    source: RequestSource::Master as u8,
                    ..Default::default()
                };
                let what = match ask {
                    Ask::Stimulus(s) => {
                        req.kind = ControlKind::Stimulus as u8;
                        req.stimulus = s as u8;
                        s.name().to_uppercase()
                    }
                    Ask::SelectAssist(f) => {
                        req.kind = ControlKind::SelectAssist as u8;
                        req.assist_functions = f;
                        "ASSIST".to_string()
                    }
                };
                let line = match client.request(req, timeout) {
                    Ok(r) if r.accepted == 1 => format!("{what}: {}", r.message.as_str()),
                    Ok(r) => format!("{what} refused: {}", r.message.as_str()),
                    Err(e) => format!("{what}: no answer ({})", short(&e.to_string())),
                };
                tracing::info!("{line}");
                if ans_tx.send(line).is_err() {
                    break;
                }
            }
        })
        .expect("spawn request thread");
    (ask_tx, ans_rx, thread)
}

fn short(s: &str) -> &str {
    if s.contains("no process serves") {
        "executive not running"
    } else {
        s
    }
}

pub struct Reader {
    pub link: MasterLink,
    pub arm: MasterArm,
    state: TopicPublisher<MasterState>,
    estop: TopicPublisher<EstopRequest>,
    mode: TopicSubscriber<ExecutiveMode>,
    servo: TopicSubscriber<ServoState>,
    assisted: TopicSubscriber<AssistedTwist>,
    asks: mpsc::Sender<Ask>,
    answers: mpsc::Receiver<String>,
    censuses: mpsc::Receiver<Census>,
    link_timeout_ns: u64,
    executive_timeout_ns: u64,
    gripper_rate: f64,
    // State across samples.
    last_sample_ns: u64,
    keys_held: u16,
    gripper: f64,
    assist: u8,
    message: String,
    joints: [f64; 6],
    healthy: bool,
    /// The screen shown and since when: a key that lands just after the screen changed was
    /// meant for the old screen (Next there is Quit here), so it is refused, not obeyed.
    shown: Option<(Screen, Instant)>,
    /// The latest census (None until the first arrives: nothing is called down unseen).
    census: Option<Census>,
    /// Since when each of [`WATCHED`] has been down.
    down_since: [Option<Instant>; WATCHED.len()],
    /// Samples whose twist was scaled down to the limit, since start.
    twists_clipped: u64,
    /// The servo's rejected-input count at the start of the current window (stamp, count),
    /// and the rate and kind over the last whole window.
    rejections: Option<(u64, u64)>,
    servo_note: String,
}

/// How long a new screen must have been up before its keys act (Estop always acts).
pub const SCREEN_SETTLE: Duration = Duration::from_millis(500);

pub struct ReaderConfig {
    pub link_timeout: Duration,
    pub executive_timeout: Duration,
    pub gripper_rate: f64,
}

impl Reader {
    /// `censuses`: from [`spawn_census`].
    pub fn new(
        ipc: &Ipc,
        link: MasterLink,
        arm: MasterArm,
        cfg: ReaderConfig,
        (asks, answers): (mpsc::Sender<Ask>, mpsc::Receiver<String>),
        censuses: mpsc::Receiver<Census>,
    ) -> Result<Self, hmctr_ipc::IpcError> {
        Ok(Self {
            link,
            arm,
            state: ipc.publisher()?,
            estop: ipc.publisher()?,
            mode: ipc.subscriber()?,
            servo: ipc.subscriber()?,
            assisted: ipc.subscriber()?,
            asks,
            answers,
            censuses,
            link_timeout_ns: cfg.link_timeout.as_nanos() as u64,
            executive_timeout_ns: cfg.executive_timeout.as_nanos() as u64,
            gripper_rate: cfg.gripper_rate,
            last_sample_ns: 0,
            keys_held: 0,
            gripper: 0.0,
            assist: 0,
            message: String::new(),
            joints: [0.0; 6],
            healthy: false,
            shown: None,
            census: None,
            down_since: [None; WATCHED.len()],
            twists_clipped: 0,
            rejections: None,
            servo_note: String::new(),
        })
    }

    /// The servo's note: its rejected inputs per second over the last whole window, and the
    /// kind of the last one (blank while it rejects none, or is silent).
    fn servo_note(&mut self, now: u64) -> String {
        match self.servo.latest(now) {
            Some(l) if l.age_ns <= REJECTION_WINDOW_NS => {
                let (stamp, count) = (l.sample.stamp_ns, l.sample.rejected_inputs);
                let (t0, n0) = *self.rejections.get_or_insert((stamp, count));
                if stamp.saturating_sub(t0) >= REJECTION_WINDOW_NS {
                    let rate = count.saturating_sub(n0) as f64 / ((stamp - t0) as f64 * 1e-9);
                    let why =
                        Rejection::from_u8(l.sample.last_rejection).unwrap_or(Rejection::None);
                    self.servo_note = crate::menu::servo_note(rate, why);
                    self.rejections = Some((stamp, count));
                }
            }
            _ => {
                self.rejections = None;
                self.servo_note.clear();
            }
        }
        self.servo_note.clone()
    }

    /// What the assist phase waits for, while a fresh assisted twist says so.
    fn assist_note(&mut self, now: u64) -> String {
        self.assisted
            .latest(now)
            .filter(|l| l.age_ns <= ASSIST_NOTE_AGE_NS)
            .map_or_else(String::new, |l| {
                let t = l.sample;
                crate::menu::assist_note(t.phase, t.phase_axis, t.phase_error, t.phase_tolerance)
            })
    }

    /// The screen the executive's state calls for, and whether its mode is fresh.
    fn screen(&mut self, now: u64) -> (Screen, bool) {
        let exec = self
            .mode
            .latest(now)
            .filter(|m| m.age_ns <= self.executive_timeout_ns);
        let screen = Screen::for_state(exec.and_then(|m| {
            let s = m.sample;
            let fsm = FsmState::from_u8(s.fsm_state)?;
            let sub = SubchainState::from_u8(s.subchain_state).unwrap_or(SubchainState::None);
            let teleop = matches!(
                ControllerMode::from_u8(s.controller_mode),
                Some(ControllerMode::Teleop | ControllerMode::Teleopas)
            );
            Some((fsm, sub, teleop))
        }));
        (screen, exec.is_some())
    }

    /// The [`DOWN_LINE`]: which of [`WATCHED`] are down by the latest census, and for how long
    /// the reader has seen each so. A fresh executive mode shows the executive running.
    fn down_line(&mut self, executive_fresh: bool) -> String {
        while let Ok(c) = self.censuses.try_recv() {
            self.census = Some(c);
        }
        let Some(census) = &self.census else {
            return crate::menu::down_line(&[]);
        };
        let now = Instant::now();
        let mut down = Vec::new();
        for (p, since) in WATCHED.iter().zip(self.down_since.iter_mut()) {
            if census.is_down(p, *p == liveness::EXECUTIVE && executive_fresh) {
                let t = *since.get_or_insert_with(|| {
                    tracing::warn!("{} is down", p.binary);
                    now
                });
                down.push((p.short, now - t));
            } else if since.take().is_some() {
                tracing::info!("{} is back", p.binary);
            }
        }
        crate::menu::down_line(&down)
    }

    /// One poll period.
    pub fn cycle(&mut self, dt: f64) {
        self.link.ensure_open();
        let sample = self.link.exchange();
        let now = monotonic_ns();
        let (screen, executive_fresh) = self.screen(now);
        if self.shown.is_none_or(|(s, _)| s != screen) {
            self.shown = Some((screen, Instant::now()));
        }

        if let Some(s) = sample {
            if !self.healthy {
                tracing::info!("mini-master link healthy");
                self.arm.reset();
            }
            self.healthy = true;
            self.last_sample_ns = now;
            let handle = self.arm.step(&s.counts, s.freeze, self.link.polled_ns());
            if handle.clipped {
                self.twists_clipped += 1;
            }
            self.joints = handle.joints;
            let squeeze = s.squeeze as f64 / 100.0;
            self.gripper = (self.gripper + squeeze * self.gripper_rate * dt).clamp(0.0, 1.0);
            // Rising edges only: holding a key does not repeat it.
            let pressed = s.keys & !self.keys_held;
            self.keys_held = s.keys;
            for k in 0..crate::menu::KEYS {
                if pressed & (1 << k) != 0 {
                    self.press(screen, k);
                }
            }
            let _ = self.state.publish(MasterState {
                joints: handle.joints,
                twist: handle.twist,
                gripper: self.gripper,
                bad_frames: self.link.bad_frames(),
                twists_clipped: self.twists_clipped,
                buttons: s.keys,
                freeze: s.freeze as u8,
                link_healthy: 1,
                ..Default::default()
            });
        } else if now.saturating_sub(self.last_sample_ns) > self.link_timeout_ns {
            if self.healthy {
                tracing::warn!(
                    "mini-master silent for over {} ms: link unhealthy, twist zero",
                    self.link_timeout_ns / 1_000_000
                );
                self.healthy = false;
                self.keys_held = 0;
                self.arm.reset();
            }
            // Say so every period: consumers must not mistake silence for a still operator.
            let _ = self.state.publish(MasterState {
                joints: self.joints,
                gripper: self.gripper,
                bad_frames: self.link.bad_frames(),
                twists_clipped: self.twists_clipped,
                link_healthy: 0,
                ..Default::default()
            });
        }

        while let Ok(line) = self.answers.try_recv() {
            self.message = line;
        }
        let mut lines = screen.render(self.assist, &self.message);
        lines[DOWN_LINE] = self.down_line(executive_fresh);
        let servo = self.servo_note(now);
        lines[SERVO_NOTE_LINE] = crate::menu::with_note(&lines[SERVO_NOTE_LINE], &servo);
        let assist = self.assist_note(now);
        lines[ASSIST_NOTE_LINE] = crate::menu::with_note(&lines[ASSIST_NOTE_LINE], &assist);
        self.link.show(&lines);
    }

    fn press(&mut self, screen: Screen, key: usize) {
        let action = screen.action(key);
        let settled = self
            .shown
            .is_some_and(|(_, t)| t.elapsed() >= SCREEN_SETTLE);
        if !settled && action != Some(KeyAction::Estop) {
            self.message = "new screen: press again".into();
            tracing::info!("key {key} ignored: the screen changed under it");
            return;
        }
        match action {
            Some(KeyAction::Estop) => {
                // Straight to the servo: no other process in the way.
                let sent = self.estop.publish(EstopRequest {
                    action: EstopAction::Stop as u8,
                    source: EstopSource::Master as u8,
                    reason: Text::new("mini-master Estop key"),
                    ..Default::default()
                });
                self.message = if sent.is_ok() {
                    "ESTOP sent".into()
                } else {
                    "ESTOP publish failed".into()
                };
                tracing::warn!("Estop key pressed");
            }
            Some(KeyAction::Stimulus(s)) => {
                self.message = format!("{}...", s.name().to_uppercase());
                let _ = self.asks.send(Ask::Stimulus(s));
            }
            Some(KeyAction::ToggleAssist(bit)) => {
                self.assist ^= bit;
                self.message = "ASSIST...".into();
                let _ = self.asks.send(Ask::SelectAssist(self.assist));
            }
            // Operators count keys from 1 (the README's table, the simulator's keyboard row).
            None => self.message = format!("key {} does nothing here", key + 1),
        }
    }

    /// Runs until SIGTERM/SIGINT.
    pub fn run(&mut self, rate_hz: f64) {
        let period = Duration::from_secs_f64(1.0 / rate_hz);
        let mut next = Instant::now();
        let mut watchdog = hmctr_runtime::notify::Watchdog::ready("polling the mini-master");
        while !hmctr_runtime::signals::stop_requested() {
            self.cycle(period.as_secs_f64());
            watchdog.tick();
            next += period;
            let now = Instant::now();
            if next > now {
                std::thread::sleep(next - now);
            } else {
                next = now;
            }
        }
    }
}
