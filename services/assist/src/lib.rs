//! `hmctr-assist`: the assist chain (force → planar/linear → velocity, `hmctr-assist` the
//! library) applied to every operator twist.
//!
//! For each master sample it publishes one assisted twist with the phase, the active
//! functions and the per-axis scales. When an input it needs is stale — the master, or the
//! servo's tool pose — it publishes nothing: the servo's staleness timeout then holds the arm,
//! which is the only safe guess. A definition the library refuses (collinear points, LP1 =
//! LP2, NaN) is logged and nothing is published until a usable one arrives.

use std::path::{Path, PathBuf};
use std::time::Duration;

use hmctr_assist::{wrench_sensor_to_constraint, AssistChain};
use hmctr_ipc::{Ipc, IpcError, TopicPublisher, TopicSubscriber, TopicWaiter};
use hmctr_kinematics::Titan2;
use hmctr_runtime::config::{beside, load_toml, ConfigError};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use shared_types::{
    monotonic_ns, AssistConfig, AssistedTwist, ControllerMode, ExecutiveMode, MasterState,
    ServoState,
};

/// `config/assist.toml`.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceConfig {
    /// The deployed arm model (its F/T sensor frame); relative to this file's directory.
    pub kinematics: PathBuf,
    /// Servo state older than this is absent: nothing is published.
    pub servo_timeout_ms: f64,
    /// Likewise the mini-master's state.
    pub master_timeout_ms: f64,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            kinematics: PathBuf::from("titan2.toml"),
            servo_timeout_ms: 50.0,
            master_timeout_ms: 100.0,
        }
    }
}

impl ServiceConfig {
    /// Reads and checks `path`; the error names the file and the key.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let mut cfg: Self = load_toml(path)?;
        cfg.kinematics = beside(path, &cfg.kinematics);
        for (key, v) in [
            ("servo_timeout_ms", cfg.servo_timeout_ms),
            ("master_timeout_ms", cfg.master_timeout_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::invalid(
                    path,
                    format!("{key} must be a positive number, got {v}"),
                ));
            }
        }
        Ok(cfg)
    }
}

pub struct AssistService {
    master: TopicSubscriber<MasterState>,
    master_events: TopicWaiter<MasterState>,
    servo: TopicSubscriber<ServoState>,
    config: TopicSubscriber<AssistConfig>,
    mode: TopicSubscriber<ExecutiveMode>,
    out: TopicPublisher<AssistedTwist>,
    chain: Option<(AssistChain, u8)>,
    phase: hmctr_assist::Phase,
    /// For the F/T sensor's place on the arm.
    arm: Titan2,
    /// The definition in force, header zeroed.
    definition: AssistConfig,
    refused: bool,
    last_master_seq: u64,
    pub servo_timeout_ns: u64,
    pub master_timeout_ns: u64,
    pub published: u64,
    pub withheld: u64,
}

impl AssistService {
    /// `arm` is the deployed model (the F/T sensor's place on it); timeouts from `cfg`.
    pub fn new(ipc: &Ipc, arm: Titan2, cfg: &ServiceConfig) -> Result<Self, IpcError> {
        let ns = |ms: f64| (ms * 1e6) as u64;
        Ok(Self {
            master: ipc.subscriber()?,
            master_events: ipc.waiter()?,
            servo: ipc.subscriber()?,
            config: ipc.subscriber()?,
            mode: ipc.subscriber()?,
            out: ipc.publisher()?,
            chain: None,
            phase: hmctr_assist::Phase::Task,
            arm,
            definition: AssistConfig::default(),
            refused: false,
            last_master_seq: 0,
            servo_timeout_ns: ns(cfg.servo_timeout_ms),
            master_timeout_ns: ns(cfg.master_timeout_ms),
            published: 0,
            withheld: 0,
        })
    }

    /// Handles whatever arrived; returns whether a twist was published.
    pub fn step(&mut self) -> bool {
        let now = monotonic_ns();
        let Some(m) = self.master.latest(now) else {
            return false;
        };
        if m.sample.seq == self.last_master_seq {
            return false;
        }
        self.last_master_seq = m.sample.seq;
        let servo = self
            .servo
            .latest(now)
            .filter(|s| s.age_ns <= self.servo_timeout_ns);
        let fresh_master = m.age_ns <= self.master_timeout_ns && m.sample.link_healthy == 1;
        let (Some(servo), true) = (servo, fresh_master) else {
            self.withheld += 1;
            return false;
        };
        let tool = servo.sample.tool_position;
        if let Some(c) = self.config.latest(now) {
            let mut def = c.sample;
            (def.seq, def.stamp_ns) = (0, 0);
            // The procedure (approach, align, task) starts where the tool is when TELEOPAS
            // begins: until the executive asks for TELEOPAS, the chain is made afresh from the
            // present tool position. The executive's request, not the servo's mode, because a
            // servo that stops for a moment (a stale sample) has not ended the operator's task.
            // A republished, unchanged definition does not restart it; a changed one does.
            let following = self
                .mode
                .latest(now)
                .is_some_and(|m| m.sample.controller_mode == ControllerMode::Teleopas as u8);
            if def != self.definition || !following {
                let changed = def != self.definition;
                self.definition = def;
                self.chain = None;
                self.refused = false;
                if def.functions != 0 {
                    match AssistChain::from_config(&def, tool) {
                        Ok(chain) => {
                            if changed {
                                tracing::info!(
                                    functions = def.functions,
                                    "assist definition in force"
                                );
                            }
                            self.chain = Some((chain, def.functions));
                        }
                        Err(e) => {
                            if changed {
                                tracing::error!("assist definition refused: {e}; no twist until a usable one arrives");
                            }
                            self.refused = true;
                        }
                    }
                }
            }
        }
        if self.refused {
            self.withheld += 1;
            return false;
        }
        let mut t = AssistedTwist {
            source_master_seq: m.sample.seq,
            twist: m.sample.twist,
            scales: [1.0; 6],
            ..Default::default()
        };
        if let Some((chain, functions)) = &mut self.chain {
            let [x, y, z, w] = servo.sample.tool_orientation;
            let orientation = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, x, y, z));
            // The F/T sensor reports in its own frame; force assist wants the constraint frame.
            let tool_pose = Isometry3::from_parts(Vector3::from(tool).into(), orientation);
            let sensor = self.arm.ft_sensor_from_tool(&tool_pose);
            let wrench = wrench_sensor_to_constraint(
                chain.frame(),
                &sensor.rotation.to_rotation_matrix(),
                &sensor.translation.vector,
                servo.sample.wrench,
            );
            let o = chain.apply(m.sample.twist, tool, &orientation, wrench);
            t.twist = o.twist;
            t.scales = o.scales;
            t.phase = o.phase.wire() as u8;
            t.phase_axis = o.progress.axis as u8;
            t.phase_error = o.progress.error;
            t.phase_tolerance = o.progress.tolerance;
            if o.phase != self.phase {
                tracing::info!(from = ?self.phase, to = ?o.phase, "assist phase");
                self.phase = o.phase;
            }
            t.active = *functions;
        }
        if !t.twist.iter().all(|v| v.is_finite()) {
            self.withheld += 1;
            return false;
        }
        let ok = self.out.publish(t).is_ok();
        self.published += ok as u64;
        ok
    }

    /// Runs until SIGTERM: sleeps until a master sample is announced (or 100 ms pass).
    pub fn run(&mut self) {
        let mut watchdog = hmctr_runtime::notify::Watchdog::ready("assisting operator twists");
        while !hmctr_runtime::signals::stop_requested() {
            let _ = self.master_events.wait(Duration::from_millis(100));
            while self.step() {}
            watchdog.tick();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_names_the_deployed_arm_and_bad_timeouts_are_refused() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        let cfg = ServiceConfig::load(&dir.join("assist.toml")).unwrap();
        assert_eq!(cfg.kinematics, dir.join("titan2.toml"));
        let d = ServiceConfig::default();
        assert_eq!(
            (cfg.servo_timeout_ms, cfg.master_timeout_ms),
            (d.servo_timeout_ms, d.master_timeout_ms)
        );
        let bad =
            std::env::temp_dir().join(format!("hmctr-assist-cfg-{}.toml", std::process::id()));
        std::fs::write(
            &bad,
            "kinematics = \"x.toml\"\nservo_timeout_ms = 0\nmaster_timeout_ms = 1\n",
        )
        .unwrap();
        let e = ServiceConfig::load(&bad).unwrap_err().to_string();
        std::fs::remove_file(&bad).unwrap();
        assert!(e.contains("servo_timeout_ms") && e.contains(".toml"), "{e}");
    }
}
