//! Reader latency: from the last byte of a master sample written on the pty to the
//! `hmctr/master/state` sample received over iceoryx2, through the real `hmctr-minimaster`
//! process. The bench plays the mini-master on the pty's master side. Baseline in the same
//! run: the pty alone (write on one side, read on the other).
//!
//! `cargo bench -p hmctr-minimaster --bench reader_latency` prints p50/p99/max in µs.

use std::os::fd::{AsFd, AsRawFd};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hmctr_master_link::{encode_sample, Decoder, Message, Sample, MAX_FRAME};
use shared_types::{monotonic_ns, MasterState};

const SAMPLES: usize = 2000;

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

fn raw(fd: impl AsFd) {
    let mut t = nix::sys::termios::tcgetattr(&fd).unwrap();
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(&fd, nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
}

fn main() {
    let dir = std::env::temp_dir().join(format!("hmctr-bench-mm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    // Baseline: the pty alone.
    let pty = nix::pty::openpty(None, None).unwrap();
    raw(&pty.slave);
    let mut base = Vec::new();
    let mut buf = [0u8; 256];
    let frame = [0xA5u8; 38];
    for _ in 0..SAMPLES {
        let t = Instant::now();
        nix::unistd::write(&pty.master, &frame).unwrap();
        let mut got = 0;
        while got < frame.len() {
            got += nix::unistd::read(pty.slave.as_raw_fd(), &mut buf).unwrap();
        }
        base.push(t.elapsed().as_secs_f64() * 1e6);
    }

    // The reader, on a pty whose master side is us.
    let pty = nix::pty::openpty(None, None).unwrap();
    raw(&pty.slave);
    let slave_path =
        std::fs::read_link(format!("/proc/self/fd/{}", pty.slave.as_raw_fd())).unwrap();
    let link = dir.join("minimaster.tty");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&slave_path, &link).unwrap();
    let instance = format!("benchmm{}", std::process::id());
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/minimaster.toml");
    let mut reader = Command::new(env!("CARGO_BIN_EXE_hmctr-minimaster"))
        .args(["--config", config, "--device"])
        .arg(&link)
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .env("HMCTR_LOG", "warn")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ipc = hmctr_ipc::Ipc::open_instance("bench", &instance).unwrap();
    let mut sub = ipc.subscriber::<MasterState>().unwrap();

    let mut decoder = Decoder::new();
    let mut out = [0u8; MAX_FRAME];
    let mut lat = Vec::new();
    let mut last_seq = 0;
    let deadline = Instant::now() + Duration::from_secs(60);
    while lat.len() < SAMPLES && Instant::now() < deadline {
        // Wait for polls; answer only the newest (an older one has timed out at the reader).
        let Ok(n) = nix::unistd::read(pty.master.as_raw_fd(), &mut buf) else {
            continue;
        };
        decoder.push(&buf[..n]);
        let mut newest = None;
        while let Some(m) = decoder.next_message() {
            if let Message::Poll { seq } = m {
                newest = Some(seq);
            }
        }
        let Some(seq) = newest else { continue };
        let sample = Sample {
            counts: [100, 29_000, -58_000, 29_000, 0, 0],
            ..Default::default()
        };
        let n = encode_sample(&sample, seq, &mut out);
        nix::unistd::write(&pty.master, &out[..n]).unwrap();
        let written = monotonic_ns();
        // Spin until the reader has published it.
        let spin_end = Instant::now() + Duration::from_millis(20);
        while Instant::now() < spin_end {
            if let Some(l) = sub.latest(monotonic_ns()) {
                if l.sample.seq != last_seq {
                    last_seq = l.sample.seq;
                    if l.sample.link_healthy == 1 {
                        lat.push(monotonic_ns().saturating_sub(written) as f64 / 1e3);
                    }
                    break;
                }
            }
            // Let the reader run if it shares this core.
            std::thread::yield_now();
        }
    }
    let _ = reader.kill();
    let _ = reader.wait();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        lat.len() > SAMPLES / 2,
        "only {} samples measured",
        lat.len()
    );
    let (b50, b99) = (percentile(&mut base, 0.5), percentile(&mut base, 0.99));
    let (l50, l99, lmax) = (
        percentile(&mut lat, 0.5),
        percentile(&mut lat, 0.99),
        percentile(&mut lat, 1.0),
    );
    println!(
        "pty alone (baseline):        p50 {b50:7.1} µs  p99 {b99:7.1} µs  ({} samples)",
        base.len()
    );
    println!("pty → reader → iceoryx2:     p50 {l50:7.1} µs  p99 {l99:7.1} µs  max {lmax:.1} µs  ({} samples)", lat.len());
    println!("ratio p50 reader / pty:      {:.1}", l50 / b50);
}
