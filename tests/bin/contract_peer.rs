//! Peer process of the contract test: subscribes to every topic, prints READY, then reports
//! for each topic whether the sample it received carries the expected byte pattern.

use std::time::{Duration, Instant};

use hmctr_ipc::Ipc;
use hmctr_system_tests::{for_each_topic, has_pattern};
use shared_types::{topic_table, Stamped};

type Poll = Box<dyn FnMut() -> Option<bool>>;

fn main() {
    let ipc = Ipc::open("contract_peer").expect("open ipc");
    let table = topic_table();
    let mut polls: Vec<Poll> = Vec::new();
    macro_rules! subscribe {
        ($i:expr, $t:ty) => {{
            let mut sub = ipc.subscriber::<$t>().expect("subscribe");
            polls.push(Box::new(move || {
                let mut verdict = None;
                sub.drain_ref(|s: &$t| {
                    verdict = Some(s.seq() == 1 && s.stamp_ns() > 0 && has_pattern(s, $i));
                });
                verdict
            }));
        }};
    }
    for_each_topic!(subscribe);
    println!("READY");

    let mut done = [false; shared_types::TOPIC_COUNT];
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && !done.iter().all(|d| *d) {
        for (i, poll) in polls.iter_mut().enumerate() {
            if let Some(ok) = poll() {
                println!("{} {}", if ok { "OK" } else { "MISMATCH" }, table[i].name);
                done[i] = true;
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    for (i, d) in done.iter().enumerate() {
        if !d {
            println!("MISSING {}", table[i].name);
        }
    }
    println!("END");
}
