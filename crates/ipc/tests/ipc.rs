//! The IPC layer's promises, in one process with several nodes.

use std::time::{Duration, Instant};

use hmctr_ipc::Ipc;
use shared_types::{monotonic_ns, ExecutiveMode, MasterState, ServoState};

fn instance(tag: &str) -> String {
    format!("ipc{tag}{}", std::process::id())
}

/// A finished instance leaves nothing: every shared-memory, service, node and event file of
/// it goes with its guard, and another instance's files stay.
#[test]
fn an_instance_guard_removes_every_file_of_its_instance_and_no_other() {
    let (i, other) = (instance("files"), instance("keep"));
    let kept = Ipc::open_instance("keep", &other).unwrap();
    let _kept_pub = kept.publisher::<MasterState>().unwrap();
    {
        let _files = hmctr_ipc::InstanceFiles::new(&i);
        let a = Ipc::open_instance("pub", &i).unwrap();
        let b = Ipc::open_instance("sub", &i).unwrap();
        let mut p = a.publisher::<MasterState>().unwrap();
        let _s = b.subscriber::<MasterState>().unwrap();
        let _w = b.waiter::<MasterState>().unwrap();
        p.publish(MasterState::default()).unwrap();
        assert!(hmctr_ipc::instance_files(&i).len() > 5);
    }
    assert_eq!(
        hmctr_ipc::instance_files(&i),
        Vec::<std::path::PathBuf>::new()
    );
    assert!(!hmctr_ipc::instance_files(&other).is_empty());
    drop((_kept_pub, kept));
    hmctr_ipc::remove_instance_files(&other);
    assert!(hmctr_ipc::instance_files(&other).is_empty());
}

/// A node registers its process in its lab until it is dropped, and only there; a process
/// killed before that stays registered, which is how the lab knows it died (the cross-process
/// test in tests/hmctl.rs kills real ones).
#[test]
fn a_node_registers_its_process_in_its_lab_until_it_stops() {
    use hmctr_ipc::liveness::{Census, ASSIST};
    let (i, other) = (instance("member"), instance("memberx"));
    let _files = (
        hmctr_ipc::InstanceFiles::new(&i),
        hmctr_ipc::InstanceFiles::new(&other),
    );
    assert_eq!(hmctr_ipc::members(&i).unwrap(), Vec::<String>::new());
    let assist = Ipc::open_instance(ASSIST.node, &i).unwrap();
    let _elsewhere = Ipc::open_instance("hmctr_servo", &other).unwrap();
    assert_eq!(
        hmctr_ipc::members(&i).unwrap(),
        vec![ASSIST.node.to_string()]
    );
    let census = Census::take(&i).unwrap();
    assert!(census.alive(&ASSIST) && census.registered(&ASSIST));
    assert!(!census.is_down(&ASSIST, false));
    drop(assist);
    assert_eq!(hmctr_ipc::members(&i).unwrap(), Vec::<String>::new());
    let census = Census::take(&i).unwrap();
    assert!(!census.alive(&ASSIST) && !census.is_down(&ASSIST, false));
}

#[test]
fn latest_gives_the_newest_sample_and_its_age_without_waiting() {
    let i = instance("latest");
    let _files = hmctr_ipc::InstanceFiles::new(&i);
    let a = Ipc::open_instance("pub", &i).unwrap();
    let b = Ipc::open_instance("sub", &i).unwrap();
    let mut p = a.publisher::<MasterState>().unwrap();
    let mut s = b.subscriber::<MasterState>().unwrap();
    assert!(s.latest(monotonic_ns()).is_none(), "nothing published yet");
    for k in 1..=3 {
        p.publish(MasterState {
            buttons: k,
            ..Default::default()
        })
        .unwrap();
    }
    let l = s.latest(monotonic_ns()).unwrap();
    assert_eq!(l.sample.buttons, 3);
    assert_eq!(l.sample.seq, 3);
    assert!(l.fresh);
    assert!(l.age_ns < 1_000_000_000);
    std::thread::sleep(Duration::from_millis(20));
    // No new sample: the same one, older, not fresh.
    let again = s.latest(monotonic_ns()).unwrap();
    assert_eq!(again.sample.seq, 3);
    assert!(!again.fresh);
    assert!(again.age_ns >= 20_000_000);
}

#[test]
fn a_waiter_sleeps_until_a_publisher_notifies_or_the_deadline() {
    let i = instance("wait");
    let _files = hmctr_ipc::InstanceFiles::new(&i);
    let a = Ipc::open_instance("pub", &i).unwrap();
    let b = Ipc::open_instance("sub", &i).unwrap();
    let waiter = b.waiter::<ExecutiveMode>().unwrap();
    let t = Instant::now();
    assert!(
        !waiter.wait(Duration::from_millis(100)).unwrap(),
        "woke without a publish"
    );
    assert!(t.elapsed() >= Duration::from_millis(90));

    let publisher = std::thread::spawn(move || {
        let mut p = a.publisher::<ExecutiveMode>().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        p.publish(ExecutiveMode::default()).unwrap();
        std::thread::sleep(Duration::from_millis(200));
    });
    let t = Instant::now();
    assert!(
        waiter.wait(Duration::from_secs(5)).unwrap(),
        "not woken by the publish"
    );
    assert!(t.elapsed() < Duration::from_secs(2));
    publisher.join().unwrap();
}

#[test]
fn polled_only_topics_refuse_a_waiter() {
    // servo/state has no event service: the servo never makes a syscall to notify.
    let i = instance("noevent");
    let _files = hmctr_ipc::InstanceFiles::new(&i);
    let b = Ipc::open_instance("sub", &i).unwrap();
    let e = b.waiter::<ServoState>().err().expect("refused");
    assert!(e.reason.contains("poll"), "{e}");
}

#[test]
fn instances_never_meet() {
    let (left, right) = (instance("left"), instance("right"));
    let _files = (
        hmctr_ipc::InstanceFiles::new(&left),
        hmctr_ipc::InstanceFiles::new(&right),
    );
    let a = Ipc::open_instance("pub", &left).unwrap();
    let b = Ipc::open_instance("sub", &right).unwrap();
    let mut p = a.publisher::<MasterState>().unwrap();
    let mut s = b.subscriber::<MasterState>().unwrap();
    p.publish(MasterState::default()).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert!(
        s.latest(monotonic_ns()).is_none(),
        "a sample crossed instances"
    );
}

#[test]
fn instance_names_are_sanitised_for_file_names() {
    std::env::set_var(hmctr_ipc::INSTANCE_ENV, "lab-1/../x y");
    assert_eq!(hmctr_ipc::instance(), "lab1xy");
    std::env::remove_var(hmctr_ipc::INSTANCE_ENV);
    assert_eq!(hmctr_ipc::instance(), "");
}

#[test]
fn a_request_gets_its_answer_and_a_missing_server_is_named() {
    use shared_types::{ExecutiveControl, ExecutiveReply, ExecutiveRequest, Stamped, Text};
    let i = instance("rr");
    let _files = hmctr_ipc::InstanceFiles::new(&i);
    let client_node = Ipc::open_instance("client", &i).unwrap();
    let mut client = client_node.client::<ExecutiveControl>().unwrap();
    let e = client
        .request(ExecutiveRequest::default(), Duration::from_millis(100))
        .unwrap_err();
    assert!(e.to_string().contains("hmctr/executive/control"), "{e}");

    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let stop2 = stop.clone();
    let i2 = i.clone();
    let server = std::thread::spawn(move || {
        let node = Ipc::open_instance("server", &i2).unwrap();
        let server = node.server::<ExecutiveControl>().unwrap();
        while !stop2.load(std::sync::atomic::Ordering::Relaxed) {
            server.serve(|r| ExecutiveReply {
                accepted: 1,
                message: Text::new(&format!("stimulus {}", r.stimulus)),
                ..Default::default()
            });
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    // Until the server thread is up (bounded; a loaded machine may take a while), each
    // attempt is a request of its own.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let mut attempts = 0;
    let reply = loop {
        attempts += 1;
        let r = ExecutiveRequest {
            stimulus: 5,
            ..Default::default()
        };
        match client.request(r, Duration::from_secs(2)) {
            Err(e)
                if e.to_string().contains("no server") || format!("{e:?}").contains("NoServer") =>
            {
                assert!(
                    std::time::Instant::now() < deadline,
                    "no server within 20 s"
                );
                std::thread::sleep(Duration::from_millis(10));
            }
            other => break other.unwrap(),
        }
    };
    assert_eq!(reply.accepted, 1);
    assert_eq!(reply.message.as_str(), "stimulus 5");
    assert_eq!(
        reply.seq(),
        1 + attempts,
        "the answer carries the request's sequence number"
    );
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    server.join().unwrap();
}
