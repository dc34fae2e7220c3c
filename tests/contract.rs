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
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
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
            p.publish_in_place(|v| fill_pattern(v, $i)).unwrap();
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
#[type_name("hmctr.ServoState.v2")]
#[repr(C)]
struct ServoStateDrifted {
    seq: u64,
    stamp_ns: u64,
    q: [f64; 6],
}

/// A process built with the next version of ServoState.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend, PlacementDefault)]
#[type_name("hmctr.ServoState.v3")]
#[repr(C)]
struct ServoStateNext {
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
    ServoStateNext,
    <ServoState as Topic>::NAME,
    <ServoState as Topic>::QOS
);

#[test]
fn old_and_new_layouts_refuse_to_meet() {
    let instance = unique_instance("layout");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let ipc = Ipc::open_instance("layout_test", &instance).unwrap();
    let _current = ipc.publisher::<shared_types::ServoState>().unwrap();

    let drifted = ipc
        .subscriber::<ServoStateDrifted>()
        .err()
        .expect("size drift must be refused");
    assert!(drifted.reason.contains("IncompatibleTypes"), "{drifted}");
    assert!(drifted.context.contains("hmctr/servo/state"), "{drifted}");

    let v2 = ipc
        .subscriber::<ServoStateNext>()
        .err()
        .expect("a new version must be refused");
    assert!(v2.reason.contains("IncompatibleTypes"), "{v2}");
}

/// The values of `[messaging_pattern.<pattern>]` in the static config iceoryx2 wrote for the
/// service `name` of `instance` (TOML, one `key = value` a line).
fn service_qos(instance: &str, name: &str, pattern: &str) -> Vec<(String, String)> {
    let config = hmctr_ipc::instance_config(instance).unwrap();
    let dir = std::path::PathBuf::from(config.global.service_dir().to_string());
    let prefix = format!("hmctr{instance}_");
    let table = format!("[messaging_pattern.{pattern}]");
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        let Ok(text) = std::fs::read_to_string(e.path()) else {
            continue;
        };
        if !text.contains(&format!("service_name = {name:?}")) || !text.contains(&table) {
            continue;
        }
        let mut out = Vec::new();
        let mut inside = false;
        for line in text.lines().map(str::trim) {
            if line.starts_with('[') {
                inside = line == table;
            } else if let (true, Some((k, v))) = (inside, line.split_once('=')) {
                out.push((k.trim().to_string(), v.trim().to_string()));
            }
        }
        return out;
    }
    panic!("no {pattern} service {name} in {}", dir.display());
}

fn assert_qos(got: &[(String, String)], key: &str, want: impl ToString, what: &str) {
    let v = got.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str());
    assert_eq!(
        v,
        Some(want.to_string().as_str()),
        "{what}: {key} on the wire differs from the contract table ({got:?})"
    );
}

/// What iceoryx2 was asked for is the table's QoS, for every topic, its event service and
/// every request service (the table is the one source; this catches a literal elsewhere).
#[test]
fn services_carry_the_qos_of_the_contract_table() {
    use shared_types::{request_table, EVENT_QOS};
    let instance = unique_instance("qos");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let ipc = Ipc::open_instance("qos_test", &instance).unwrap();
    let mut keep: Vec<Box<dyn std::any::Any>> = Vec::new();
    macro_rules! open {
        ($i:expr, $t:ty) => {{
            keep.push(Box::new(ipc.subscriber::<$t>().unwrap()));
            if <$t as Topic>::QOS.event {
                keep.push(Box::new(ipc.waiter::<$t>().unwrap()));
            }
        }};
    }
    for_each_topic!(open);
    keep.push(Box::new(
        ipc.client::<shared_types::ExecutiveControl>().unwrap(),
    ));
    keep.push(Box::new(
        ipc.client::<shared_types::SensorHeadControl>().unwrap(),
    ));
    keep.push(Box::new(
        ipc.client::<shared_types::AutoscanControl>().unwrap(),
    ));
    assert_eq!(
        request_table().len(),
        3,
        "a new request service: open it above"
    );

    for t in topic_table() {
        let got = service_qos(&instance, t.name, "PublishSubscribe");
        assert_qos(&got, "history_size", t.qos.history, t.name);
        let deepest = t.qos.buffer.max(t.qos.record_buffer);
        assert_qos(&got, "subscriber_max_buffer_size", deepest, t.name);
        assert_qos(&got, "max_publishers", t.qos.max_publishers, t.name);
        assert_qos(&got, "max_subscribers", t.qos.max_subscribers, t.name);
        assert_qos(&got, "max_nodes", t.qos.max_nodes, t.name);
        assert_qos(&got, "enable_safe_overflow", true, t.name);
        if t.qos.event {
            let got = service_qos(&instance, t.name, "Event");
            assert_qos(&got, "max_notifiers", EVENT_QOS.max_notifiers, t.name);
            assert_qos(&got, "max_listeners", EVENT_QOS.max_listeners, t.name);
            assert_qos(&got, "max_nodes", EVENT_QOS.max_nodes, t.name);
        }
    }
    for s in request_table() {
        let got = service_qos(&instance, s.name, "RequestResponse");
        assert_qos(&got, "max_clients", s.qos.max_clients, s.name);
        assert_qos(&got, "max_servers", s.qos.max_servers, s.name);
        assert_qos(&got, "max_nodes", s.qos.max_nodes, s.name);
        let q = s.qos.max_active_requests_per_client;
        assert_qos(&got, "max_active_requests_per_client", q, s.name);
        let q = s.qos.max_response_buffer_size;
        assert_qos(&got, "max_response_buffer_size", q, s.name);
        assert_qos(&got, "enable_safe_overflow_for_requests", true, s.name);
        assert_qos(&got, "enable_safe_overflow_for_responses", true, s.name);
    }
}
