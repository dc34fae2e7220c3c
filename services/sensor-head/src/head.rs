//! The sensor head's devices: the PTU-46-70 and AccuRange 4000 drivers, the geometry that
//! turns their readings into a spot in the world, and their health.
//!
//! Everything runs in the caller's thread and never blocks for long: [`Head::tick`] polls
//! the LRF without waiting and reads the PTU's position at most every `poll`; waits
//! ([`Head::point`], [`Head::range`]) tick while they wait, so the state keeps flowing to the
//! observer (the service publishes it) during a move or a calibration.
//!
//! Device loss: a driver error marks the device unhealthy (logged once); the drivers reopen
//! their device paths by themselves (the PTU at most once a second here, since a stalled
//! unit costs a reply timeout per attempt), so a restarted simulator or a replugged cable
//! is picked up without restarting the service.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use hmctr_head_frames::HeadGeometry;
use hmctr_lrf::{Format, Lrf, Output, OutputMode, Range, Sample, Settings};
use hmctr_ptu::{Axis, Ptu};
use nalgebra::Point3;
use shared_types::SensorHeadState;

use crate::config::{LrfConfig, PtuConfig};

/// Without a fresh LRF sample, the state is still published this often (so a lost device
/// shows as unhealthy).
const HEARTBEAT: Duration = Duration::from_millis(100);
/// Between reopen attempts of a lost PTU.
const PTU_RETRY: Duration = Duration::from_secs(1);
/// Pause between polls while waiting.
const WAIT_SLICE: Duration = Duration::from_millis(2);
/// Position reads while a move is awaited.
const MOVE_POLL: Duration = Duration::from_millis(10);

/// Why the head did not point or read. Angles in rad (the messages say degrees).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HeadError {
    /// The PTU driver failed (device gone, no reply, refused).
    #[error(transparent)]
    Ptu(#[from] hmctr_ptu::Error),
    /// The LRF driver failed.
    #[error(transparent)]
    Lrf(#[from] hmctr_lrf::Error),
    /// The PTU on `device` was lost recently; it is tried again every `retry`.
    #[error("the PTU on {} is not answering (retrying every {retry:?})", device.display())]
    PtuRetrying { device: PathBuf, retry: Duration },
    /// The pointing is beyond the unit's limits (`error` says which axis), not sent.
    #[error("pan {:.3} deg / tilt {:.3} deg: {error}", pan.to_degrees(), tilt.to_degrees())]
    OutOfLimits {
        pan: f64,
        tilt: f64,
        error: hmctr_ptu::Error,
    },
    /// The PTU stopped answering while moving to `pan`, `tilt`.
    #[error(
        "the PTU was lost while moving to pan {:.3} deg, tilt {:.3} deg",
        pan.to_degrees(),
        tilt.to_degrees()
    )]
    LostWhileMoving { pan: f64, tilt: f64 },
    /// The PTU was not at `target` (pan, tilt) within `timeout`, but at `at`.
    #[error(
        "the PTU did not reach pan {:.3} deg, tilt {:.3} deg within {timeout:?} (at {:.3}, {:.3})",
        target.0.to_degrees(),
        target.1.to_degrees(),
        at.0.to_degrees(),
        at.1.to_degrees()
    )]
    NotReached {
        target: (f64, f64),
        timeout: Duration,
        at: (f64, f64),
    },
    /// No LRF sample from `device` within `timeout`.
    #[error("no LRF sample from {} within {timeout:?}", device.display())]
    NoSample { device: PathBuf, timeout: Duration },
    /// The LRF sent a sample that is not a calibrated range.
    #[error("unexpected LRF sample {0:?}")]
    UnexpectedSample(Option<Sample>),
    /// A range was read but the PTU's position was not.
    #[error("the PTU is not answering: no pan/tilt for the spot")]
    NoPosition,
}

/// What the procedures need from a sensor head: point it and read a range. [`Head`]
/// implements it over the real drivers; tests drive the simulator's pure model with it.
pub trait Pointing {
    /// Commands `pan`, `tilt` (rad) and returns once the unit is there, with the angles it
    /// holds (whole PTU steps).
    fn point(&mut self, pan: f64, tilt: f64) -> Result<(f64, f64), HeadError>;
    /// One range measured after the unit settled: `Some(m)`, or `None` for no return.
    fn range(&mut self) -> Result<Option<f64>, HeadError>;
}

/// The newest state of the head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadState {
    /// Pan and tilt as the unit last reported them, rad.
    pub pan: f64,
    pub tilt: f64,
    /// The newest range, m (None: no return, or no healthy LRF).
    pub range: Option<f64>,
    /// The spot at that range, world frame (calibrated geometry).
    pub spot: Option<Point3<f64>>,
    pub ptu_healthy: bool,
    pub lrf_healthy: bool,
}

impl HeadState {
    /// The `hmctr/sensor_head/state` sample (header filled by the publisher).
    pub fn to_sample(&self) -> SensorHeadState {
        let spot = self.spot.map_or([0.0; 3], |p| [p.x, p.y, p.z]);
        SensorHeadState {
            pan: self.pan,
            tilt: self.tilt,
            range: self.range.unwrap_or(0.0),
            spot,
            range_valid: u8::from(self.range.is_some() && self.spot.is_some()),
            ptu_healthy: u8::from(self.ptu_healthy),
            lrf_healthy: u8::from(self.lrf_healthy),
            ..Default::default()
        }
    }
}

/// A fresh reading: where the head pointed, the range, the spot and where the LRF was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub pan: f64,
    pub tilt: f64,
    pub range: Option<f64>,
    pub spot: Option<Point3<f64>>,
    /// The LRF origin (beam start), world frame.
    pub sensor: Point3<f64>,
}

/// Receives every new state.
pub type Observer = Box<dyn FnMut(&HeadState)>;

/// The sensor head's two devices and its geometry.
pub struct Head {
    ptu_cfg: PtuConfig,
    ptu: Option<Ptu>,
    ptu_connects: u64,
    ptu_retry_at: Option<Instant>,
    ptu_healthy: bool,
    ptu_down_logged: bool,
    last_ptu_read: Option<Instant>,
    lrf: Lrf,
    lrf_cfg: LrfConfig,
    lrf_healthy: bool,
    lrf_down_logged: bool,
    lrf_samples: u64,
    last_sample_at: Option<Instant>,
    started: Instant,
    geometry: HeadGeometry,
    pan: f64,
    tilt: f64,
    last_state_at: Option<Instant>,
    observer: Option<Observer>,
}

impl Head {
    /// The drivers for the configured devices with `geometry` (the calibrated one). The
    /// devices need not be there yet: they are opened when they appear.
    pub fn new(
        ptu: PtuConfig,
        lrf: LrfConfig,
        geometry: HeadGeometry,
    ) -> Result<Self, hmctr_lrf::Error> {
        let settings = Settings {
            sample_interval: lrf.sample_interval,
            max_range: lrf.max_range,
            // Millimetres: 0.1 mm steps, where inches have 0.254 mm.
            output: OutputMode::new(Output::Millimetres, Format::Ascii),
        };
        let driver = Lrf::new(&lrf.device, lrf.baud, settings)?;
        let mut head = Self {
            ptu_cfg: ptu,
            ptu: None,
            ptu_connects: 0,
            ptu_retry_at: None,
            ptu_healthy: false,
            ptu_down_logged: false,
            last_ptu_read: None,
            lrf: driver,
            lrf_cfg: lrf,
            lrf_healthy: false,
            lrf_down_logged: false,
            lrf_samples: 0,
            last_sample_at: None,
            started: Instant::now(),
            geometry,
            pan: 0.0,
            tilt: 0.0,
            last_state_at: None,
            observer: None,
        };
        head.read_position();
        Ok(head)
    }

    /// Every new state goes to `observer` (the service publishes it).
    pub fn set_observer(&mut self, observer: Observer) {
        self.observer = Some(observer);
    }

    pub fn geometry(&self) -> &HeadGeometry {
        &self.geometry
    }

    /// Use `geometry` from now on (after a calibration).
    pub fn set_geometry(&mut self, geometry: HeadGeometry) {
        self.geometry = geometry;
    }

    pub fn ptu_healthy(&self) -> bool {
        self.ptu_healthy
    }

    pub fn lrf_healthy(&self) -> bool {
        self.lrf_healthy
    }

    /// The newest state.
    pub fn state(&self) -> HeadState {
        let range = if self.lrf_healthy {
            self.lrf.latest().and_then(|r| match r.sample {
                Sample::Calibrated(Range::Distance(d)) => Some(d),
                _ => None,
            })
        } else {
            None
        };
        HeadState {
            pan: self.pan,
            tilt: self.tilt,
            range,
            spot: range.map(|d| self.geometry.spot(self.pan, self.tilt, d)),
            ptu_healthy: self.ptu_healthy,
            lrf_healthy: self.lrf_healthy,
        }
    }

    /// Polls both devices without waiting; hands a new state to the observer on every LRF
    /// sample (and at least every 100 ms).
    pub fn tick(&mut self) {
        self.poll_lrf();
        if self
            .last_ptu_read
            .is_none_or(|t| t.elapsed() >= self.ptu_cfg.poll)
        {
            self.read_position();
        }
    }

    fn poll_lrf(&mut self) {
        let now = Instant::now();
        if let Err(e) = self.lrf.poll() {
            self.lrf_unhealthy(&e.to_string());
        }
        let samples = self.lrf.stats().samples;
        let fresh = samples != self.lrf_samples;
        if fresh {
            self.lrf_samples = samples;
            self.last_sample_at = Some(now);
            if !self.lrf_healthy {
                tracing::info!(
                    "LRF healthy: samples from {}",
                    self.lrf_cfg.device.display()
                );
                self.lrf_healthy = true;
                self.lrf_down_logged = false;
            }
        } else {
            let since = now - self.last_sample_at.unwrap_or(self.started);
            if since > self.lrf_cfg.silence {
                self.lrf_unhealthy(&format!("no sample for {since:.1?}"));
            }
        }
        if fresh || self.last_state_at.is_none_or(|t| t.elapsed() >= HEARTBEAT) {
            self.last_state_at = Some(now);
            let state = self.state();
            if let Some(o) = self.observer.as_mut() {
                o(&state);
            }
        }
    }

    fn lrf_unhealthy(&mut self, why: &str) {
        if !self.lrf_down_logged {
            tracing::warn!("LRF unhealthy: {why}");
            self.lrf_down_logged = true;
        }
        self.lrf_healthy = false;
    }

    fn ptu_unhealthy(&mut self, why: &str) {
        if !self.ptu_down_logged {
            tracing::warn!("PTU unhealthy: {why}");
            self.ptu_down_logged = true;
        } else {
            tracing::debug!("PTU still unhealthy: {why}");
        }
        self.ptu_healthy = false;
        self.ptu_retry_at = Some(Instant::now() + PTU_RETRY);
    }

    /// The driver, opened if need be (at most once per [`PTU_RETRY`] while unhealthy), with
    /// the configured speed set after every (re)connect.
    /// Whether a lost PTU is not to be tried again yet.
    fn ptu_retry_pending(&self) -> bool {
        !self.ptu_healthy && self.ptu_retry_at.is_some_and(|t| Instant::now() < t)
    }

    fn ptu(&mut self) -> Result<&mut Ptu, HeadError> {
        if self.ptu_retry_pending() {
            return Err(HeadError::PtuRetrying {
                device: self.ptu_cfg.device.clone(),
                retry: PTU_RETRY,
            });
        }
        if self.ptu.is_none() {
            match Ptu::open(
                &self.ptu_cfg.device,
                self.ptu_cfg.baud,
                self.ptu_cfg.reply_timeout,
            ) {
                Ok(p) => self.ptu = Some(p),
                Err(e) => {
                    self.ptu_unhealthy(&e.to_string());
                    return Err(e.into());
                }
            }
        }
        let Some(ptu) = self.ptu.as_mut() else {
            unreachable!("opened above")
        };
        Ok(ptu)
    }

    /// After a (re)connect the unit has its power-up speeds: set ours.
    fn configure_after_connect(&mut self) -> Result<(), hmctr_ptu::Error> {
        let speed = self.ptu_cfg.speed;
        let Some(ptu) = self.ptu.as_mut() else {
            return Ok(());
        };
        let connects = ptu.stats().connects;
        if connects == self.ptu_connects {
            return Ok(());
        }
        for axis in Axis::BOTH {
            let (lo, hi) = ptu.speed_limits(axis);
            ptu.set_speed(axis, speed.clamp(lo, hi))?;
        }
        self.ptu_connects = connects;
        tracing::info!(
            "PTU connected on {} (connect {connects})",
            self.ptu_cfg.device.display()
        );
        Ok(())
    }

    /// Reads the unit's position now; marks the PTU healthy or not.
    fn read_position(&mut self) {
        self.last_ptu_read = Some(Instant::now());
        if self.ptu_retry_pending() {
            return;
        }
        let result = self
            .ptu()
            .and_then(|p| p.position().map_err(HeadError::from));
        let result = result.and_then(|pt| {
            self.configure_after_connect()
                .map(|()| pt)
                .map_err(HeadError::from)
        });
        match result {
            Ok((pan, tilt)) => {
                (self.pan, self.tilt) = (pan, tilt);
                if !self.ptu_healthy {
                    tracing::info!("PTU healthy");
                }
                self.ptu_healthy = true;
                self.ptu_down_logged = false;
            }
            Err(e) => self.ptu_unhealthy(&e.to_string()),
        }
    }

    /// Ticks until `done` or `timeout`; false on timeout.
    fn wait(&mut self, timeout: Duration, mut done: impl FnMut(&mut Self) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            self.tick();
            if done(self) {
                return true;
            }
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(WAIT_SLICE);
        }
    }

    /// Points the head at `pan`, `tilt` (rad) and returns once the unit reports it is there,
    /// with the angles it holds (whole steps). Refused beyond the unit's limits.
    pub fn point(&mut self, pan: f64, tilt: f64) -> Result<(f64, f64), HeadError> {
        let timeout = self.ptu_cfg.move_timeout;
        let ptu = self.ptu()?;
        let step = [Axis::Pan, Axis::Tilt].map(|a| ptu.axis(a).rad_per_position());
        let target = [(Axis::Pan, pan), (Axis::Tilt, tilt)].map(|(a, v)| {
            ptu.axis(a)
                .position_for(a, v)
                .map(|p| ptu.axis(a).to_rad(p.into()))
        });
        let [Ok(tp), Ok(tt)] = target.clone() else {
            let e = target
                .into_iter()
                .find_map(Result::err)
                .unwrap_or_else(|| unreachable!("one of the two failed"));
            return Err(HeadError::OutOfLimits {
                pan,
                tilt,
                error: e,
            });
        };
        if let Err(e) = ptu.set_pan_tilt(pan, tilt) {
            self.ptu_unhealthy(&e.to_string());
            return Err(e.into());
        }
        let deadline = Instant::now() + timeout;
        loop {
            self.poll_lrf();
            self.read_position();
            if !self.ptu_healthy {
                return Err(HeadError::LostWhileMoving { pan: tp, tilt: tt });
            }
            if (self.pan - tp).abs() < step[0] / 2.0 && (self.tilt - tt).abs() < step[1] / 2.0 {
                return Ok((tp, tt));
            }
            if Instant::now() >= deadline {
                return Err(HeadError::NotReached {
                    target: (tp, tt),
                    timeout,
                    at: (self.pan, self.tilt),
                });
            }
            std::thread::sleep(MOVE_POLL);
        }
    }

    /// One range measured after this call: the first sample to arrive may have been
    /// measured before (it was on the line), so the second is taken.
    pub fn range(&mut self) -> Result<Option<f64>, HeadError> {
        self.poll_lrf();
        let start = self.lrf_samples;
        let timeout = (self.lrf_cfg.sample_interval * 10).max(self.lrf_cfg.silence)
            + Duration::from_millis(500);
        if !self.wait(timeout, |h| h.lrf_samples >= start + 2) {
            return Err(HeadError::NoSample {
                device: self.lrf_cfg.device.clone(),
                timeout,
            });
        }
        match self.lrf.latest().map(|r| r.sample) {
            Some(Sample::Calibrated(Range::Distance(d))) => Ok(Some(d)),
            Some(Sample::Calibrated(Range::NoReturn)) => Ok(None),
            other => Err(HeadError::UnexpectedSample(other)),
        }
    }

    /// A fresh reading where the head points now.
    pub fn reading(&mut self) -> Result<Reading, HeadError> {
        let range = self.range()?;
        self.read_position();
        if !self.ptu_healthy {
            return Err(HeadError::NoPosition);
        }
        let beam = self.geometry.lrf_beam(self.pan, self.tilt);
        Ok(Reading {
            pan: self.pan,
            tilt: self.tilt,
            range,
            spot: range.map(|d| beam.at(d)),
            sensor: beam.origin,
        })
    }
}

impl Pointing for Head {
    fn point(&mut self, pan: f64, tilt: f64) -> Result<(f64, f64), HeadError> {
        Head::point(self, pan, tilt)
    }

    fn range(&mut self) -> Result<Option<f64>, HeadError> {
        Head::range(self)
    }
}
