//! A peer process for cross-process tests, so that tests can SIGKILL or SIGSTOP "another
//! service":
//! - `twist VX VY VZ WX WY WZ [RATE_HZ]` publishes assisted twists (`nan` is accepted);
//! - `subscribe-state` subscribes to servo state and never reads it.

use std::time::Duration;

use hmctr_ipc::Ipc;
use shared_types::{AssistedTwist, ServoState};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let ipc = Ipc::open("test_peer").expect("open ipc");
    match args.first().map(String::as_str) {
        Some("twist") => {
            let v: Vec<f64> = args[1..7]
                .iter()
                .map(|a| a.parse().expect("number"))
                .collect();
            let rate: f64 = args.get(7).map(|r| r.parse().unwrap()).unwrap_or(200.0);
            let mut p = ipc.publisher::<AssistedTwist>().unwrap();
            println!("READY");
            loop {
                let mut t = AssistedTwist::default();
                t.twist.copy_from_slice(&v);
                let _ = p.publish(t);
                std::thread::sleep(Duration::from_secs_f64(1.0 / rate));
            }
        }
        Some("subscribe-state") => {
            let _sub = ipc.subscriber::<ServoState>().unwrap();
            println!("READY");
            loop {
                std::thread::sleep(Duration::from_secs(3600));
            }
        }
        _ => {
            eprintln!("usage: hmctr-test-peer twist VX VY VZ WX WY WZ [RATE] | subscribe-state");
            std::process::exit(2);
        }
    }
}
