//! What `hmctl echo` prints of a sample: every field an operator can read — enumerations and
//! bit sets by name, units in the key (`q_rad`, `tool_position_m`), no padding — as JSON
//! (`--json`, one object a line) or as `key: value` lines.

use serde_json::{json, Map, Value};
use shared_types::*;

/// A sample as the operator reads it.
pub trait Echo {
    fn echo(&self) -> Value;
}

/// An enumeration's name, or its number when this build does not know it.
fn named<E>(v: u8, decode: impl Fn(u8) -> Option<E>, name: impl Fn(E) -> &'static str) -> Value {
    decode(v).map_or_else(|| json!(format!("unknown ({v})")), |e| json!(name(e)))
}

fn flag(v: u8) -> Value {
    json!(v == 1)
}

impl Echo for MasterState {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "joints_rad": self.joints,
            "twist_m_s_rad_s": self.twist,
            "gripper": self.gripper,
            "bad_frames": self.bad_frames,
            "twists_clipped": self.twists_clipped,
            "buttons": MasterButtons::from_bits_retain(self.buttons)
                .iter_names().map(|(n, _)| n.to_lowercase()).collect::<Vec<_>>(),
            "freeze": flag(self.freeze),
            "link_healthy": flag(self.link_healthy),
        })
    }
}

impl Echo for AssistedTwist {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "source_master_seq": self.source_master_seq,
            "twist_m_s_rad_s": self.twist,
            "scales": self.scales,
            "active": assist_fn::names(self.active),
            "phase": named(self.phase, AssistPhase::from_u8, |p| p.name()),
            "phase_axis": named(self.phase_axis, PhaseAxis::from_u8, |a| a.name()),
            "phase_error_m_or_rad": self.phase_error,
            "phase_tolerance_m_or_rad": self.phase_tolerance,
        })
    }
}

impl Echo for AssistConfig {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "functions": assist_fn::names(self.functions),
            "goal_m": self.goal, "p1_m": self.p1, "p2_m": self.p2,
            "reference_wrench_n_nm": self.reference_wrench,
            "force_axes": shared_types::force_axis::names(self.force_axes),
            "safe_distance_m": self.safe_distance,
            "linear_scale": self.linear_scale,
            "angular_scale": self.angular_scale,
            "position_accuracy_m": self.position_accuracy,
            "rotation_accuracy_rad": self.rotation_accuracy,
        })
    }
}

impl Echo for ExecutiveMode {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "controller_mode": named(self.controller_mode, ControllerMode::from_u8, |m| m.name()),
            "fsm_state": named(self.fsm_state, FsmState::from_u8, |s| s.name()),
            "subchain_state": named(self.subchain_state, SubchainState::from_u8, |s| s.name()),
            "plan_step": self.plan_step,
            "segment_id": self.segment_id,
        })
    }
}

impl Echo for Segment {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "segment_id": self.segment_id,
            "plan_step": self.plan_step,
            "q_goal_rad": self.q_goal,
            "duration_s": self.duration_s,
            "gripper": self.gripper,
        })
    }
}

impl Echo for ServoState {
    fn echo(&self) -> Value {
        let t = &self.timing;
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "mode": named(self.mode, ControllerMode::from_u8, |m| m.name()),
            "motion": named(self.motion, MotionState::from_u8, |m| m.name()),
            "link_healthy": flag(self.link_healthy),
            "estop_latched": flag(self.estop_latched),
            "faults": ServoFaults::from_bits_retain(self.faults).names().collect::<Vec<_>>(),
            "q_rad": self.q, "qd_rad_s": self.qd, "q_cmd_rad": self.q_cmd,
            "tool_position_m": self.tool_position,
            "tool_orientation_xyzw": self.tool_orientation,
            "wrench_n_nm": self.wrench,
            "gripper": self.gripper,
            "segment_id": self.segment_id,
            "segment_progress": self.segment_progress,
            "segment_done": flag(self.segment_done),
            "singularity_scale": self.singularity_scale,
            "timing": {
                "cycles": t.cycles, "overruns": t.overruns,
                "period_error_ns": t.period_error_ns,
                "worst_period_error_ns": t.worst_period_error_ns,
                "cycle_ns": t.cycle_ns, "worst_cycle_ns": t.worst_cycle_ns,
            },
            "rejected_inputs": self.rejected_inputs,
            "last_rejection": named(self.last_rejection, Rejection::from_u8, |r| r.name()),
            "bad_frames": self.bad_frames,
            "link_losses": self.link_losses,
        })
    }
}

impl Echo for EstopRequest {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "action": named(self.action, EstopAction::from_u8, |a| a.name()),
            "source": named(self.source, EstopSource::from_u8, |s| s.name()),
            "reason": self.reason.as_str(),
        })
    }
}

impl Echo for SensorHeadState {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "pan_rad": self.pan, "tilt_rad": self.tilt,
            "range_m": (self.range_valid == 1).then_some(self.range),
            "spot_m": (self.range_valid == 1).then_some(self.spot),
            "ptu_healthy": flag(self.ptu_healthy),
            "lrf_healthy": flag(self.lrf_healthy),
        })
    }
}

impl Echo for StereoFrame {
    fn echo(&self) -> Value {
        let mean = |img: &[u8]| img.iter().map(|&p| p as u64).sum::<u64>() / img.len() as u64;
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "pan_rad": self.pan, "tilt_rad": self.tilt,
            "camera_position_m": self.camera_position,
            "camera_orientation_xyzw": self.camera_orientation,
            "exposure_ns": self.exposure_ns,
            "image": format!("{STEREO_WIDTH}x{STEREO_HEIGHT} 8-bit pair"),
            "left_mean_grey": mean(&self.left),
            "right_mean_grey": mean(&self.right),
        })
    }
}

impl Echo for PartList {
    fn echo(&self) -> Value {
        let n = (self.count as usize).min(MAX_PARTS);
        let parts: Vec<Value> = self.parts[..n]
            .iter()
            .enumerate()
            .map(|(id, p)| {
                json!({
                    "id": id, "catalogue_index": p.kind,
                    "size_m": p.size, "position_m": p.position,
                    "orientation_xyzw": p.orientation, "score": p.score,
                })
            })
            .collect();
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "scan_id": self.scan_id, "count": self.count, "parts": parts,
        })
    }
}

impl Echo for AutoscanState {
    fn echo(&self) -> Value {
        json!({
            "seq": self.seq, "stamp_ns": self.stamp_ns,
            "scan_id": self.scan_id,
            "stage": named(self.stage, ScanStage::from_u8, |s| s.name()),
            "view": self.view, "views": self.views,
            "elapsed_s": self.elapsed_s,
            "parts_found": self.parts_found,
            "volume_bytes": self.volume_bytes,
            "volume_cap_bytes": self.volume_cap_bytes,
            "message": self.message.as_str(),
        })
    }
}

/// `key: value` lines, nested objects indented; numbers as Rust prints them.
pub fn text(name: &str, v: &Value) -> String {
    fn scalar(v: &Value) -> String {
        match v {
            Value::String(s) => s.clone(),
            Value::Array(a) if a.iter().all(|x| !x.is_object()) => {
                format!("[{}]", a.iter().map(scalar).collect::<Vec<_>>().join(", "))
            }
            Value::Null => "-".into(),
            other => other.to_string(),
        }
    }
    fn lines(m: &Map<String, Value>, indent: usize, out: &mut String) {
        for (k, v) in m {
            let pad = " ".repeat(indent);
            match v {
                Value::Object(inner) => {
                    out.push_str(&format!("{pad}{k}:\n"));
                    lines(inner, indent + 2, out);
                }
                Value::Array(a) if a.iter().any(Value::is_object) => {
                    out.push_str(&format!("{pad}{k}:\n"));
                    for item in a {
                        if let Value::Object(inner) = item {
                            out.push_str(&format!("{pad}  -\n"));
                            lines(inner, indent + 4, out);
                        }
                    }
                }
                _ => out.push_str(&format!("{pad}{k}: {}\n", scalar(v))),
            }
        }
    }
    let mut out = format!("--- {name}\n");
    if let Value::Object(m) = v {
        lines(m, 0, &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue #17: echo printed raw structs (`fsm_state: 0`, `_pad: 0`). Enumerations read as
    /// names, padding is left out, units are in the keys.
    #[test]
    fn a_sample_reads_by_name_without_padding() {
        let m = ExecutiveMode {
            fsm_state: FsmState::Autoexec as u8,
            subchain_state: SubchainState::Pause as u8,
            controller_mode: ControllerMode::Pause as u8,
            plan_step: 7,
            ..Default::default()
        };
        let v = m.echo();
        assert_eq!(v["fsm_state"], "Autoexec");
        assert_eq!(v["subchain_state"], "Pause");
        let t = text("hmctr/executive/mode", &v);
        assert!(
            t.contains("fsm_state: Autoexec") && !t.contains("_pad"),
            "{t}"
        );

        let s = ServoState {
            faults: (ServoFaults::ESTOP | ServoFaults::NOT_ARMED).bits(),
            last_rejection: 200,
            ..Default::default()
        };
        let v = s.echo();
        assert_eq!(v["faults"], json!(["estop", "not-armed"]));
        assert_eq!(v["last_rejection"], "unknown (200)");
        assert!(v.get("q_rad").is_some() && v.get("_pad").is_none());
        let t = text("hmctr/servo/state", &v);
        assert!(t.contains("timing:\n  cycles: 0"), "{t}");

        let c = AssistConfig {
            functions: assist_fn::PLANAR | assist_fn::VELOCITY,
            ..Default::default()
        };
        assert_eq!(c.echo()["functions"], "planar+velocity");
    }
}
