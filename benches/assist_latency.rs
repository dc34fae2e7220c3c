//! Bench: master sample → assisted twist, across the real `hmctr-assist` process: two
//! iceoryx2 hops (master → assist, assist → servo) plus the chain.
//!
//! This process plays the mini-master reader (publishes `hmctr/master/state` at 200 Hz) and
//! the servo (publishes `hmctr/servo/state` at 1 kHz, receives `hmctr/assist/twist`). The
//! baseline, measured in the same run, puts an echo process in `hmctr-assist`'s place: the
//! same two hops and wake-ups, no chain. The servo itself reads the latest twist once per
//! 1 ms cycle, which adds up to one period on top of both.
//!
//! `cargo run --release -p hmctr-benches --bin hmctr-bench-assist-latency -- [--samples N]`
//! (scripts/bench-assist.sh builds everything and runs it). Prints p50/p90/p99/max in µs.

use std::process::{Child, Command};
use std::time::{Duration, Instant};

use hmctr_ipc::Ipc;
use shared_types::{
    assist_fn, monotonic_ns, AssistConfig, AssistedTwist, ControllerMode, ExecutiveMode, FsmState,
    MasterState, ServoState,
};

const RATE_HZ: f64 = 200.0;

fn percentiles(name: &str, v: &mut [f64]) {
    v.sort_by(|a, b| a.total_cmp(b));
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    println!(
        "{name:<34} n={:<6} p50 {:>7.1} µs  p90 {:>7.1}  p99 {:>7.1}  max {:>8.1}",
        v.len(),
        p(0.5),
        p(0.9),
        p(0.99),
        v[v.len() - 1]
    );
}

/// The baseline peer: republishes every master sample as an assisted twist, unchanged.
fn echo(instance: &str) {
    hmctr_runtime::signals::install().unwrap();
    let ipc = Ipc::open_instance("bench_echo", instance).unwrap();
    let mut sub = ipc.subscriber::<MasterState>().unwrap();
    let wait = ipc.waiter::<MasterState>().unwrap();
    let mut out = ipc.publisher::<AssistedTwist>().unwrap();
    while !hmctr_runtime::signals::stop_requested() {
        let _ = wait.wait(Duration::from_millis(100));
        sub.drain(|m| {
            let _ = out.publish(AssistedTwist {
                source_master_seq: m.seq,
                twist: m.twist,
                ..Default::default()
            });
        });
    }
}

/// Plays master + servo for `n` samples; returns latencies (µs) from publishing a master sample
/// to receiving the twist made from it.
fn measure(instance: &str, n: usize) -> Vec<f64> {
    let ipc = Ipc::open_instance("bench_master", instance).unwrap();
    let mut master = ipc.publisher::<MasterState>().unwrap();
    let mut twists = ipc.subscriber::<AssistedTwist>().unwrap();
    let wait = ipc.waiter::<AssistedTwist>().unwrap();
    // The servo's state, fresh, from its own thread at 1 kHz (the assist withholds otherwise).
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let servo = {
        let (instance, stop) = (instance.to_string(), stop.clone());
        std::thread::spawn(move || {
            let ipc = Ipc::open_instance("bench_servo", &instance).unwrap();
            let mut state = ipc.publisher::<ServoState>().unwrap();
            let mut mode = ipc.publisher::<ExecutiveMode>().unwrap();
            let mut config = ipc.publisher::<AssistConfig>().unwrap();
            let cfg = AssistConfig {
                functions: assist_fn::FORCE | assist_fn::PLANAR | assist_fn::VELOCITY,
                goal: [1.3, 0.2, 1.2],
                p1: [1.0, 0.2, 1.2],
                p2: [1.0, 0.5, 1.2],
                reference_wrench: [0.0, 0.0, -20.0, 0.0, 0.0, 0.0],
                safe_distance: 0.05,
                linear_scale: 0.1,
                angular_scale: 0.1,
                position_accuracy: 0.005,
                rotation_accuracy: 0.06,
                ..Default::default()
            };
            let mut k = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = state.publish(ServoState {
                    tool_position: [1.1, 0.3, 1.2],
                    tool_orientation: [0.0, 0.0, 0.0, 1.0],
                    link_healthy: 1,
                    ..Default::default()
                });
                if k.is_multiple_of(20) {
                    let _ = mode.publish(ExecutiveMode {
                        controller_mode: ControllerMode::Teleopas as u8,
                        fsm_state: FsmState::ManualTeleop as u8,
                        ..Default::default()
                    });
                    let _ = config.publish(cfg);
                }
                k += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    std::thread::sleep(Duration::from_millis(500));
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let mut lat = Vec::with_capacity(n);
    let mut next = Instant::now();
    let mut warm = 50;
    while lat.len() < n {
        let t0 = monotonic_ns();
        let seq = master
            .publish(MasterState {
                twist: [0.1, 0.05, 0.02, 0.0, 0.0, 0.1],
                link_healthy: 1,
                ..Default::default()
            })
            .unwrap();
        let deadline = Instant::now() + Duration::from_millis(50);
        let mut got = None;
        while got.is_none() && Instant::now() < deadline {
            let _ = wait.wait(Duration::from_millis(10));
            twists.drain(|t| {
                if t.source_master_seq == seq {
                    got = Some(monotonic_ns());
                }
            });
        }
        if let Some(t1) = got {
            if warm > 0 {
                warm -= 1;
            } else {
                lat.push((t1 - t0) as f64 / 1e3);
            }
        }
        next += period;
        if let Some(w) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        } else {
            next = Instant::now();
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    servo.join().unwrap();
    lat
}

fn spawn(instance: &str, args: &[&str], program: std::path::PathBuf) -> Child {
    Command::new(program)
        .args(args)
        .env(hmctr_ipc::INSTANCE_ENV, instance)
        .env("HMCTR_LOG", "warn")
        .spawn()
        .expect("spawn")
}

fn stop(mut c: Child) {
    let _ = nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(c.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    );
    let _ = c.wait();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--echo") {
        echo(&args[2]);
        return;
    }
    let n = args
        .iter()
        .position(|a| a == "--samples")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(5000usize);
    let me = std::env::current_exe().unwrap();
    let dir = me.parent().unwrap().to_path_buf();

    let base = format!("benchecho{}", std::process::id());
    let peer = spawn(&base, &["--echo", &base], me.clone());
    let mut one = measure(&base, n);
    stop(peer);

    let inst = format!("benchassist{}", std::process::id());
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/assist.toml");
    let assist = spawn(&inst, &["--config", config], dir.join("hmctr-assist"));
    let mut two = measure(&inst, n);
    stop(assist);

    println!(
        "master sample → twist back, {n} samples at {RATE_HZ} Hz (this machine, {} cores)",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    percentiles("baseline: echo peer (no chain)", &mut one);
    percentiles("hmctr-assist (F + P + V chain)", &mut two);
    let med = |v: &[f64]| v[v.len() / 2];
    println!("median ratio assist / echo: {:.2}", med(&two) / med(&one));
}
