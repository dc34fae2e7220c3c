//! The systemd units verify cleanly (`systemd-analyze verify`, no warning at all) against the
//! built binaries, and carry the settings the design asks for.

use std::process::Command;

use hmctr_system_tests::{bin_path, config_dir};

fn units() -> Vec<(String, String)> {
    let dir = config_dir().join("systemd");
    let mut v: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

/// Issue #16: after a reboot the units failed (226/NAMESPACE): `ReadWritePaths=/tmp/iceoryx2`
/// named a path nothing created. Every path a unit names is optional (`-`), always there
/// (`/dev/shm`), its own `StateDirectory=`, or made at boot by the shipped tmpfiles.d file.
#[test]
fn every_path_a_unit_names_exists_at_boot() {
    let tmpfiles = std::fs::read_to_string(config_dir().join("tmpfiles.d/hmctr.conf")).unwrap();
    let made: Vec<&str> = tmpfiles
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f.len() >= 2 && ["d", "D"].contains(&f[0])).then_some(f[1])
        })
        .collect();
    assert!(made.contains(&"/tmp/iceoryx2"), "{made:?}");
    let mut checked = 0;
    for (name, text) in units() {
        let state_dirs: Vec<String> = hmctr_lab::unit_value(&text, "StateDirectory")
            .map(|v| {
                v.split_whitespace()
                    .map(|d| format!("/var/lib/{d}"))
                    .collect()
            })
            .unwrap_or_default();
        for key in [
            "ReadWritePaths",
            "ReadOnlyPaths",
            "InaccessiblePaths",
            "BindPaths",
        ] {
            let Some(v) = hmctr_lab::unit_value(&text, key) else {
                continue;
            };
            for path in v.split_whitespace() {
                checked += 1;
                let ok = path.starts_with('-')
                    || path == "/dev/shm"
                    || state_dirs.iter().any(|d| d == path)
                    || made.contains(&path);
                assert!(
                    ok,
                    "{name}: {key}={path} may not exist when the unit starts"
                );
            }
        }
    }
    assert!(
        checked >= 6,
        "only {checked} paths found: the check reads nothing"
    );
}

#[test]
fn units_verify_without_a_single_warning() {
    let bin_dir = bin_path("hmctr-servo").parent().unwrap().to_path_buf();
    let tmp = std::env::temp_dir().join(format!("hmctr-units-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut names = Vec::new();
    for (name, text) in units() {
        std::fs::write(
            tmp.join(&name),
            text.replace("/usr/local/bin", &bin_dir.display().to_string()),
        )
        .unwrap();
        names.push(name);
    }
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg("--man=no")
        .args(&names)
        .current_dir(&tmp)
        .output()
        .expect("systemd-analyze (Debian package systemd) is on every machine of this project");
    let _ = std::fs::remove_dir_all(&tmp);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stderr.trim().is_empty(),
        "systemd-analyze verify:\n{stderr}"
    );
}

#[test]
fn the_servo_unit_is_real_time_and_depends_on_nothing() {
    let servo = units()
        .into_iter()
        .find(|(n, _)| n == "hmctr-servo.service")
        .unwrap()
        .1;
    for key in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "CPUSchedulingPolicy=fifo",
        "CPUSchedulingPriority=",
        "CPUAffinity=",
        "LimitMEMLOCK=infinity",
        "User=hmctr",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
    ] {
        assert!(servo.contains(key), "hmctr-servo.service lacks {key}");
    }
    for dep in [
        "After=hmctr-",
        "Requires=hmctr-",
        "BindsTo=",
        "Wants=hmctr-",
    ] {
        assert!(
            !servo.contains(dep),
            "the servo must not depend on another service ({dep})"
        );
    }
}

#[test]
fn the_other_units_cannot_starve_the_servo() {
    for (name, text) in units()
        .into_iter()
        .filter(|(n, _)| n.ends_with(".service") && n != "hmctr-servo.service")
    {
        for key in [
            "CPUQuota=",
            "MemoryMax=",
            "Restart=on-failure",
            "User=hmctr",
            "ProtectSystem=strict",
        ] {
            assert!(text.contains(key), "{name} lacks {key}");
        }
        assert!(
            !text.contains("CPUSchedulingPolicy=fifo"),
            "{name}: only the servo is real time"
        );
    }
}

/// Every notify unit's service speaks the protocol: READY once up, WATCHDOG while its loop
/// turns, silence when the loop stops (SIGSTOP), through a NOTIFY_SOCKET of this test's own.
#[test]
fn the_services_send_ready_and_watchdog_while_their_loops_turn() {
    use std::os::unix::net::UnixDatagram;
    use std::time::{Duration, Instant};
    let instance = hmctr_system_tests::unique_instance("notify2");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let dir = std::env::temp_dir().join(format!("hmctr-test-{instance}"));
    std::fs::create_dir_all(&dir).unwrap();
    // As the lab file runs them, with no devices behind their device paths: the servo too,
    // whose arm is then "powered off" (issue #16: it never sent READY without the arm).
    let services = [
        "hmctr-servo",
        "hmctr-executive",
        "hmctr-minimaster",
        "hmctr-assist",
        "hmctr-sensor-head",
    ];
    for exe in services {
        let sock_path = dir.join(format!("{exe}.sock"));
        let sock = UnixDatagram::bind(&sock_path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let recv_all = |d: Duration| {
            let end = Instant::now() + d;
            let mut got = Vec::new();
            let mut buf = [0u8; 256];
            while Instant::now() < end {
                if let Ok(n) = sock.recv(&mut buf) {
                    got.push(String::from_utf8_lossy(&buf[..n]).to_string());
                }
            }
            got
        };
        let mut cmd = hmctr_system_tests::LabMember::new(exe, &dir, 1.0)
            .command(&instance, &dir.join(format!("{exe}.log")));
        cmd.env("NOTIFY_SOCKET", &sock_path)
            .env("WATCHDOG_USEC", "200000");
        let p = hmctr_system_tests::Proc::spawn(exe, cmd);
        // Start-up may be slow on a loaded machine: READY within a generous bound, then the
        // pings of the next 2.5 s.
        hmctr_system_tests::eventually(Duration::from_secs(20), &format!("{exe}: READY=1"), || {
            recv_all(Duration::from_millis(100))
                .iter()
                .any(|m| m.starts_with("READY=1"))
                .then_some(())
        });
        let got = recv_all(Duration::from_millis(2500));
        let pings = got.iter().filter(|m| m.as_str() == "WATCHDOG=1").count();
        assert!(
            pings >= 8,
            "{exe}: {pings} pings in 2.5 s at 100 ms: {got:?}"
        );
        p.signal(nix::sys::signal::Signal::SIGSTOP);
        let _ = recv_all(Duration::from_millis(100));
        let stopped = recv_all(Duration::from_millis(600));
        assert!(
            !stopped.iter().any(|m| m == "WATCHDOG=1"),
            "{exe} pinged with its loop stopped"
        );
        p.signal(nix::sys::signal::Signal::SIGCONT);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
