//! The simulated sensor head's I/O loop: two pseudo-terminals (PTU, LRF) and an optional
//! control socket, one thread, one [`HeadModel`]; the optional camera renders in a thread
//! of its own ([`super::camera`]) from the pose this loop keeps current.
//!
//! One `poll()` with a 2 ms timeout over both masters and the control socket. Each round
//! feeds each device what the host sent, advances the head to now (the unit moves, the beam
//! follows, the range finder samples) and queues what each device sends. A stalled device
//! neither reads nor sends (PTU replies wait in its queue, LRF samples due meanwhile are
//! lost, as with `hmctr-sim ptu` / `lrf`); an unplugged one has no pty at all, and what the
//! head would send on it is lost.

use std::io::Write;
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use hmctr_scene::Scene;
use nix::errno::Errno;
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use tracing::{info, warn};

use super::camera::{self, CameraShared};
use super::control::{self, Command, Device};
use super::{HeadConfig, HeadModel};
use crate::control_socket::ControlSocket;
use crate::endpoint::{bind_control, create_link, EndpointError, Stall, TxQueue};
use crate::lrf::LrfModel;
use crate::ptu::PtuModel;
use crate::pty::{Link, Pty};
use crate::rng::Rng;
use crate::BoxError;
use hmctr_runtime::signals;

/// Poll timeout while idle: model time resolution.
const IDLE_POLL: Duration = Duration::from_millis(2);
/// Transmit queue limits: the PTU's replies, a few hundred LRF records.
const TX_LIMIT: [usize; 2] = [16 * 1024, 4096];
const READ_CHUNK: usize = 1024;
/// Bound on read() calls per device and round, so a flooding host cannot starve the rest.
const MAX_READS_PER_ROUND: usize = 16;

/// What `hmctr-sim head` was asked to do.
#[derive(Clone, Debug)]
pub struct HeadOptions {
    pub config: HeadConfig,
    pub scene: Scene,
    /// Symlinks to create to the two pty slaves.
    pub ptu_link: PathBuf,
    pub lrf_link: PathBuf,
    /// Optional unix datagram socket: status, faults, unplug/plug.
    pub control: Option<PathBuf>,
    /// Optional stream socket of the stereo camera (without it, no camera).
    pub camera_link: Option<PathBuf>,
}

/// A plugged device: its pty and the link to its slave.
struct Port {
    pty: Pty,
    _link: Link,
}

impl Port {
    fn open(link: &Path) -> Result<Self, EndpointError> {
        let pty = Pty::open_raw().map_err(EndpointError::Pty)?;
        let link = create_link(link, pty.slave_path())?;
        Ok(Self { pty, _link: link })
    }
}

/// One device's serial line.
struct Line {
    device: Device,
    link: PathBuf,
    port: Option<Port>,
    tx: TxQueue,
    stall: Stall,
    garbage: usize,
    bytes_in: u64,
    bytes_out: u64,
    bytes_lost: u64,
    garbage_sent: u64,
}

impl Line {
    fn new(device: Device, link: &Path) -> Result<Self, EndpointError> {
        Ok(Self {
            device,
            link: link.to_owned(),
            port: Some(Port::open(link)?),
            tx: TxQueue::new(TX_LIMIT[device.index()]),
            stall: Stall::default(),
            garbage: 0,
            bytes_in: 0,
            bytes_out: 0,
            bytes_lost: 0,
            garbage_sent: 0,
        })
    }

    fn slave(&self) -> String {
        self.port
            .as_ref()
            .map_or("none".into(), |p| p.pty.slave_path().display().to_string())
    }

    /// Queue what the device sends (injected garbage first); lost if unplugged, or for the
    /// LRF while stalled (its samples are measured and gone).
    fn send(&mut self, out: &[u8], stalled: bool, rng: &mut Rng) {
        if out.is_empty() {
            return;
        }
        if self.port.is_none() || (stalled && self.device == Device::Lrf) {
            self.bytes_lost += out.len() as u64;
            return;
        }
        if self.garbage > 0 {
            let n = std::mem::take(&mut self.garbage);
            let junk: Vec<u8> = (0..n).map(|_| rng.next_u8()).collect();
            if self.tx.push(&junk) {
                self.garbage_sent += n as u64;
            }
        }
        if self.tx.push(out) {
            self.bytes_out += out.len() as u64;
        } else {
            self.bytes_lost += out.len() as u64;
            // A host that stopped reading may have been killed holding TIOCEXCL.
            if let Some(p) = &self.port {
                p.pty.clear_exclusive();
            }
        }
    }

    fn unplug(&mut self) {
        if self.port.take().is_some() {
            info!(device = self.device.name(), "unplugged");
        }
        self.tx = TxQueue::new(TX_LIMIT[self.device.index()]);
    }

    fn plug(&mut self) -> Result<(), EndpointError> {
        if self.port.is_none() {
            self.port = Some(Port::open(&self.link)?);
            info!(device = self.device.name(), slave = %self.slave(), "plugged");
        }
        Ok(())
    }
}

/// Run the simulator until SIGTERM/SIGINT. Prints `HEAD_SIM_READY <ptu slave> <lrf slave>`
/// on stdout once both ptys, their links and the control socket exist.
pub fn run(opts: &HeadOptions) -> Result<(), BoxError> {
    signals::install().map_err(EndpointError::Signals)?;
    let model = HeadModel::new(
        PtuModel::new(opts.config.ptu.params()),
        LrfModel::new(opts.config.lrf.params(), opts.scene.clone()),
        opts.config.true_geometry(),
    );
    let lines = [
        Line::new(Device::Ptu, &opts.ptu_link)?,
        Line::new(Device::Lrf, &opts.lrf_link)?,
    ];
    let control = opts.control.as_deref().map(bind_control).transpose()?;
    let camera = Arc::new(CameraShared::default());
    let camera_thread = match &opts.camera_link {
        Some(link) => Some(camera::spawn(
            link,
            opts.scene.clone(),
            opts.config.camera.sim_config(),
            camera.clone(),
        )?),
        None => None,
    };
    info!(ptu = %lines[0].slave(), lrf = %lines[1].slave(), "HEAD_SIM_READY");
    {
        let mut out = std::io::stdout().lock();
        writeln!(
            out,
            "HEAD_SIM_READY {} {}",
            lines[0].slave(),
            lines[1].slave()
        )
        .and_then(|()| out.flush())
        .map_err(EndpointError::Stdout)?;
    }
    let mut server = Server {
        model,
        lines,
        rng: Rng::seeded(),
        last: Instant::now(),
        camera,
    };
    server.aim_camera();
    let result = server.run_loop(control.as_ref());
    info!(status = %server.status_line(), "head sim exiting");
    // The camera thread sees the same stop flag (or is stopped by the error's exit).
    if result.is_ok() {
        if let Some(t) = camera_thread {
            let _ = t.join();
        }
    }
    result
}

struct Server {
    model: HeadModel,
    lines: [Line; 2],
    rng: Rng,
    last: Instant,
    camera: Arc<CameraShared>,
}

impl Server {
    /// Where the camera truly looks now (the unit's true angles, the true geometry).
    fn aim_camera(&self) {
        let (pan, tilt) = self.model.true_pan_tilt();
        let pose = self.model.geometry().camera_pose(pan, tilt);
        *self.camera.pose.lock().unwrap_or_else(|e| e.into_inner()) = pose;
    }

    fn run_loop(&mut self, control: Option<&ControlSocket>) -> Result<(), BoxError> {
        let mut buf = [0u8; READ_CHUNK];
        while !signals::stop_requested() {
            let now = Instant::now();
            let mut stalled = [false; 2];
            let mut timeout = IDLE_POLL;
            for (i, line) in self.lines.iter_mut().enumerate() {
                let (s, t) = line.stall.poll(now, IDLE_POLL);
                stalled[i] = s;
                timeout = timeout.min(t);
            }
            // Round up so a sub-millisecond remainder does not busy-spin.
            let timeout_ms = timeout.as_micros().div_ceil(1000).max(1) as u16;

            let (ready, control_ready) = {
                let mut fds = Vec::with_capacity(3);
                let mut slot = [None; 2];
                for (i, line) in self.lines.iter().enumerate() {
                    let Some(port) = line.port.as_ref().filter(|_| !stalled[i]) else {
                        continue;
                    };
                    let mut ev = PollFlags::POLLIN;
                    if !line.tx.is_empty() {
                        ev |= PollFlags::POLLOUT;
                    }
                    slot[i] = Some(fds.len());
                    fds.push(PollFd::new(port.pty.master().as_fd(), ev));
                }
                let control_slot = control.map(|c| {
                    fds.push(PollFd::new(c.as_fd(), PollFlags::POLLIN));
                    fds.len() - 1
                });
                match poll(&mut fds, PollTimeout::from(timeout_ms)) {
                    Ok(_) => {}
                    Err(Errno::EINTR) => continue,
                    Err(e) => return Err(e.into()),
                }
                let ev = |i: Option<usize>| {
                    i.and_then(|i| fds[i].revents())
                        .unwrap_or(PollFlags::empty())
                };
                let readable = PollFlags::POLLIN | PollFlags::POLLHUP | PollFlags::POLLERR;
                (
                    [
                        ev(slot[0]).intersects(readable),
                        ev(slot[1]).intersects(readable),
                    ],
                    !ev(control_slot).is_empty(),
                )
            };

            for device in Device::BOTH {
                if ready[device.index()] {
                    self.read(device, &mut buf, stalled[device.index()])?;
                }
            }
            let now = Instant::now();
            let (ptu_out, lrf_out) = self.model.advance(now - self.last);
            self.last = now;
            self.aim_camera();
            let [ptu, lrf] = &mut self.lines;
            ptu.send(&ptu_out, stalled[0], &mut self.rng);
            lrf.send(&lrf_out, stalled[1], &mut self.rng);
            for (i, line) in self.lines.iter_mut().enumerate() {
                if let (Some(port), false) = (&line.port, stalled[i]) {
                    line.tx.flush(&port.pty)?;
                }
            }
            if control_ready {
                if let Some(c) = control {
                    self.serve_control(c);
                }
            }
        }
        Ok(())
    }

    fn read(&mut self, device: Device, buf: &mut [u8], stalled: bool) -> Result<(), Errno> {
        for _ in 0..MAX_READS_PER_ROUND {
            let line = &mut self.lines[device.index()];
            let Some(port) = &line.port else {
                return Ok(());
            };
            let Some(n) = port.pty.read_some(buf)? else {
                return Ok(());
            };
            line.bytes_in += n as u64;
            let out = match device {
                Device::Ptu => self.model.feed_ptu(&buf[..n]),
                Device::Lrf => self.model.feed_lrf(&buf[..n]),
            };
            let line = &mut self.lines[device.index()];
            line.send(&out, stalled, &mut self.rng);
            if let Some(port) = &line.port {
                line.tx.flush(&port.pty)?;
            }
        }
        Ok(())
    }

    fn serve_control(&mut self, control: &ControlSocket) {
        control.serve(|text| match control::parse(text) {
            Ok(Command::Status) => self.status_line(),
            Ok(cmd) => {
                info!(command = %text.trim(), "control");
                let result = match cmd {
                    Command::Garbage(d, n) => {
                        self.lines[d.index()].garbage = n;
                        Ok(())
                    }
                    Command::Stall(d, ms) => {
                        self.lines[d.index()].stall.start(Duration::from_millis(ms));
                        Ok(())
                    }
                    Command::Unplug(d) => {
                        self.lines[d.index()].unplug();
                        Ok(())
                    }
                    Command::Plug(d) => self.lines[d.index()].plug(),
                    Command::Status => unreachable!("answered above"),
                };
                match result {
                    Ok(()) => "ok".into(),
                    Err(e) => {
                        warn!(command = %text.trim(), "control: {e}");
                        format!("error: {e}")
                    }
                }
            }
            Err(e) => {
                warn!(command = %text.trim(), "control: {e}");
                format!("error: {e}")
            }
        });
    }

    fn status_line(&self) -> String {
        let (pan, tilt) = self.model.true_pan_tilt();
        let beam = self.model.beam();
        let (spot, true_mm, surface) = match self.model.true_hit() {
            Some(h) => (
                format!(
                    "{:.3},{:.3},{:.3}",
                    h.point.x * 1e3,
                    h.point.y * 1e3,
                    h.point.z * 1e3
                ),
                format!("{:.3}", h.distance * 1e3),
                self.model.lrf().scene().surfaces()[h.surface].name.clone(),
            ),
            None => ("none".into(), "none".into(), "none".into()),
        };
        let (o, d) = (beam.origin * 1e3, beam.direction);
        let p = self.model.ptu().counters();
        let l = self.model.lrf().counters();
        let s = self.model.lrf().settings();
        let plugged = |i: usize| {
            if self.lines[i].port.is_some() {
                "plugged"
            } else {
                "unplugged"
            }
        };
        format!(
            "ok pan_deg={:.4} tilt_deg={:.4} spot_mm={spot} true_mm={true_mm} surface={surface} \
             beam={:.3},{:.3},{:.3},{:.6},{:.6},{:.6} ptu={} lrf={} ptu_slave={} lrf_slave={} \
             ptu_busy={} ptu_commands={} ptu_refused={} lrf_samples={} lrf_commands={} \
             lrf_interval_us={} lrf_max_range_in={} lrf_output={} bytes_in={},{} \
             bytes_out={},{} bytes_lost={},{} garbage_sent={},{} camera_frames={} \
             camera_clients={}",
            pan.to_degrees(),
            tilt.to_degrees(),
            o.x,
            o.y,
            o.z,
            d.x,
            d.y,
            d.z,
            plugged(0),
            plugged(1),
            self.lines[0].slave(),
            self.lines[1].slave(),
            self.model.ptu().busy(),
            p.commands,
            p.refused,
            l.samples,
            l.commands,
            s.interval_us,
            s.max_range_in,
            s.mode.name(),
            self.lines[0].bytes_in,
            self.lines[1].bytes_in,
            self.lines[0].bytes_out,
            self.lines[1].bytes_out,
            self.lines[0].bytes_lost,
            self.lines[1].bytes_lost,
            self.lines[0].garbage_sent,
            self.lines[1].garbage_sent,
            self.camera.frames.load(Ordering::Relaxed),
            self.camera.clients.load(Ordering::Relaxed),
        )
    }
}
