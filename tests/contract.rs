//! The contract crosses real processes: every topic's sample arrives in another process
//! byte for byte, and processes built with different layouts refuse to meet.

use std::process::Command;
use std::time::Duration;

use hmctr_ipc::Ipc;
use hmctr_system_tests::{fill_pattern, for_each_topic, unique_instance, Proc};
use shared_types::{topic_table, PlacementDefault, ServoState, Topic, ZeroCopySend};

#[test]
fn every_topic_crosses_processes_unchanged() {
    let instance = unique_instance("contract");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hmctr-contract-peer"));
    cmd.env(hmctr_ipc::INSTANCE_ENV, &instance);
    let mut peer = Proc::spawn("contract-peer", cmd);
    peer.wait_line("READY", Duration::from_secs(10));

    let ipc = Ipc::open_instance("contract_test", &instance).unwrap();
    // Publishers stay alive until the peer has read everything.
    let mut keep: Vec<Box<dyn std::any::Any>> = Vec::new();
    macro_rules! publish {
        ($i:expr, $t:ty) => {{
            let mut p = ipc.publisher::<$t>().unwrap();
            // SAFETY: samples are plain old data; any byte pattern is a valid value.
            p.publish_in_place(|v| unsafe { fill_pattern(v, $i) })
                .unwrap();
            keep.push(Box::new(p));
        }};
    }
    for_each_topic!(publish);

    peer.wait_line("END", Duration::from_secs(15));
    let lines = peer.lines_so_far();
    for t in topic_table() {
        assert!(
            lines.iter().any(|l| l == &format!("OK {}", t.name)),
            "{} did not arrive unchanged; peer said {lines:?}",
            t.name
        );
    }
}

/// A process built with another layout of ServoState under the same version name.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ServoState.v1")]
#[repr(C)]
struct ServoStateDrifted {
    seq: u64,
    stamp_ns: u64,
    q: [f64; 6],
}

/// A process built with the next version of ServoState.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ServoState.v2")]
#[repr(C)]
struct ServoStateV2 {
    seq: u64,
    stamp_ns: u64,
    q: [f64; 6],
}

shared_types::impl_topic!(
    ServoStateDrifted,
    <ServoState as Topic>::NAME,
    <ServoState as Topic>::QOS
);
shared_types::impl_topic!(
    ServoStateV2,
    <ServoState as Topic>::NAME,
    <ServoState as Topic>::QOS
);

#[test]
fn old_and_new_layouts_refuse_to_meet() {
    let instance = unique_instance("layout");
    let ipc = Ipc::open_instance("layout_test", &instance).unwrap();
    let _current = ipc.publisher::<shared_types::ServoState>().unwrap();

    let drifted = ipc
        .subscriber::<ServoStateDrifted>()
        .err()
        .expect("size drift must be refused");
    assert!(drifted.reason.contains("IncompatibleTypes"), "{drifted}");
    assert!(drifted.context.contains("hmctr/servo/state"), "{drifted}");

    let v2 = ipc
        .subscriber::<ServoStateV2>()
        .err()
        .expect("a new version must be refused");
    assert!(v2.reason.contains("IncompatibleTypes"), "{v2}");
}
