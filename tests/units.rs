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
        // The kernel's serial workers are root's: no rlimit lets the servo raise them.
        "AmbientCapabilities=CAP_SYS_NICE",
        "User=hmctr",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
    ] {
        assert!(servo.contains(key), "hmctr-servo.service lacks {key}");
    }
    assert!(
        hmctr_lab::unit_value(&servo, "RestrictRealtime").is_none(),
        "the servo runs SCHED_FIFO: no RestrictRealtime="
    );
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
            // Nor take a real-time priority above it.
            "RestrictRealtime=yes",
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

/// The bound `systemd-analyze security` itself draws: below 5.0 it calls a unit "OK" (then
/// "SAFE" below 1.0), from 5.0 "MEDIUM".
const EXPOSURE_OK_BELOW: f64 = 5.0;

/// Each service unit's overall exposure as `systemd-analyze security --offline=true UNIT`
/// reports it (its last line: `→ Overall exposure level for NAME: 1.9 OK 🙂`).
fn exposures() -> Vec<(String, f64)> {
    let dir = config_dir().join("systemd");
    units()
        .into_iter()
        .filter(|(n, _)| n.ends_with(".service"))
        .map(|(name, _)| {
            let out = Command::new("systemd-analyze")
                .args(["security", "--offline=true", "--no-pager"])
                .arg(dir.join(&name))
                .output()
                .expect(
                    "systemd-analyze (Debian package systemd) is on every machine of this project",
                );
            let stdout = String::from_utf8_lossy(&out.stdout);
            let score = stdout
                .lines()
                .find_map(|l| l.split_once("Overall exposure level for "))
                .and_then(|(_, rest)| rest.split_once(": "))
                .and_then(|(unit, rest)| {
                    assert_eq!(unit, name, "systemd-analyze rated another unit");
                    rest.split_whitespace().next()?.parse::<f64>().ok()
                })
                .unwrap_or_else(|| {
                    panic!(
                        "{name}: no overall exposure in systemd-analyze's output:\n{stdout}{}",
                        String::from_utf8_lossy(&out.stderr)
                    )
                });
            (name, score)
        })
        .collect()
}

/// Issue #16: every unit is hardened to "OK" or better.
#[test]
fn every_unit_rates_ok_in_systemd_analyze_security() {
    let scores = exposures();
    assert_eq!(scores.len(), 6, "{scores:?}");
    let over: Vec<String> = scores
        .iter()
        .filter(|(_, s)| *s >= EXPOSURE_OK_BELOW)
        .map(|(n, s)| format!("{n}: exposure {s:.1}, not below {EXPOSURE_OK_BELOW:.1}"))
        .collect();
    assert!(
        over.is_empty(),
        "{}\n(systemd-analyze security --offline=true config/systemd/UNIT lists what is open)",
        over.join("\n")
    );
}

/// The README's table of exposures (section Deploying) says what systemd-analyze measures.
#[test]
fn the_readme_quotes_each_units_exposure() {
    let readme = std::fs::read_to_string(config_dir().join("../README.md")).unwrap();
    for (name, score) in exposures() {
        let row = format!("| `{name}` | ");
        let quoted = readme
            .lines()
            .filter_map(|l| l.strip_prefix(&row))
            .find_map(|rest| rest.split_whitespace().next()?.parse::<f64>().ok());
        assert_eq!(
            quoted.map(|q| format!("{q:.1}")),
            Some(format!("{score:.1}")),
            "README.md's exposure table: {name} measures {score:.1}"
        );
    }
}

/// The servo's syscall filter lets through what it does: SCHED_FIFO and affinity for its cycle
/// thread, the kernel workers' priorities, mlockall.
#[test]
fn the_servos_syscall_filter_allows_its_real_time_setup() {
    let out = Command::new("systemd-analyze")
        .args(["syscall-filter", "--no-pager"])
        .output()
        .expect("systemd-analyze");
    // `@group` headers, then one member (a call or a nested `@group`) per indented line.
    let mut groups: std::collections::HashMap<String, Vec<String>> = Default::default();
    let mut current = String::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        if line.starts_with('@') {
            current = line.trim().to_string();
        } else if let Some(member) = line.strip_prefix("    ").map(str::trim) {
            if !member.is_empty() && !member.starts_with('#') && !current.is_empty() {
                groups
                    .entry(current.clone())
                    .or_default()
                    .push(member.to_string());
            }
        }
    }
    fn expand(groups: &std::collections::HashMap<String, Vec<String>>, name: &str) -> Vec<String> {
        match groups.get(name) {
            Some(members) => members.iter().flat_map(|m| expand(groups, m)).collect(),
            None => vec![name.to_string()],
        }
    }
    assert!(
        expand(&groups, "@system-service").len() > 100,
        "no groups read from systemd-analyze syscall-filter"
    );
    let servo = units()
        .into_iter()
        .find(|(n, _)| n == "hmctr-servo.service")
        .unwrap()
        .1;
    let (mut allowed, mut denied) = (Vec::new(), Vec::new());
    for v in hmctr_lab::unit_values(&servo, "SystemCallFilter") {
        let (list, v) = match v.strip_prefix('~') {
            Some(v) => (&mut denied, v),
            None => (&mut allowed, v),
        };
        list.extend(v.split_whitespace().flat_map(|g| expand(&groups, g)));
    }
    assert!(!allowed.is_empty(), "the servo has no syscall allow list");
    for call in [
        "sched_setscheduler",
        "sched_getscheduler",
        "sched_getparam",
        "sched_setaffinity",
        "mlockall",
    ] {
        assert!(
            allowed.iter().any(|c| c == call) && !denied.iter().any(|c| c == call),
            "hmctr-servo.service's SystemCallFilter= refuses {call}"
        );
    }
}

/// `stereo.device` is the camera process's Unix socket (`source = "stream"`), not a device
/// node: no udev rule, no `DeviceAllow=`.
const SOCKET_KEYS: &[&str] = &["stereo.device"];

/// A deployed process: its unit, and the `device` keys of the default config its unit starts
/// it with (`--config {config}/servo.toml`), by dotted key (`link.device`).
struct Deployed {
    unit: String,
    text: String,
    config: String,
    devices: Vec<(String, String)>,
    lab_args: Vec<String>,
}

impl Deployed {
    /// The device nodes its config names (not the sockets).
    fn nodes(&self) -> Vec<&str> {
        let mut v: Vec<&str> = self
            .devices
            .iter()
            .filter(|(k, _)| !SOCKET_KEYS.contains(&k.as_str()))
            .map(|(_, p)| p.as_str())
            .collect();
        v.sort();
        v
    }
}

fn deployed() -> Vec<Deployed> {
    fn device_keys(v: &toml::Value, at: &str, out: &mut Vec<(String, String)>) {
        if let toml::Value::Table(t) = v {
            for (k, v) in t {
                let key = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match v {
                    toml::Value::String(s) if k == "device" => out.push((key, s.clone())),
                    _ => device_keys(v, &key, out),
                }
            }
        }
    }
    let out: Vec<Deployed> = hmctr_system_tests::lab_file()
        .members
        .into_iter()
        .filter_map(|m| {
            let unit = m.unit?;
            let config = m
                .args
                .iter()
                .skip_while(|a| *a != "--config")
                .nth(1)
                .and_then(|a| a.strip_prefix("{config}/"))
                .unwrap_or_else(|| panic!("{}: no --config {{config}}/FILE in lab.toml", m.name))
                .to_string();
            let toml_text = std::fs::read_to_string(config_dir().join(&config)).unwrap();
            let mut devices = Vec::new();
            device_keys(&toml_text.parse().unwrap(), "", &mut devices);
            let text = std::fs::read_to_string(config_dir().join("systemd").join(&unit)).unwrap();
            Some(Deployed {
                unit,
                text,
                config,
                devices,
                lab_args: m.lab_args,
            })
        })
        .collect();
    assert_eq!(out.len(), 6, "the lab file's deployed members");
    out
}

/// One `KEY{attr}OP"value"` of a udev rule.
#[derive(Debug)]
struct UdevItem {
    key: String,
    op: String,
    value: String,
}

/// The rule lines of a udev rules file, each split into its items, as udev(7) reads them. A
/// mistake udev would only log and skip (an unknown key, a match written as an assignment)
/// is an error here, with its line.
fn parse_udev_rules(text: &str) -> Result<Vec<(usize, Vec<UdevItem>)>, String> {
    // The keys this file uses, by what they may do.
    const MATCH: &[&str] = &["SUBSYSTEM", "ENV"];
    const ASSIGN: &[&str] = &["SYMLINK", "GROUP", "MODE"];
    let mut rules = Vec::new();
    for (i, line) in text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut items = Vec::new();
        let mut rest = line;
        loop {
            rest = rest.trim_start_matches([' ', ',']);
            if rest.is_empty() {
                break;
            }
            let name_end = rest
                .find(|c: char| !(c.is_ascii_uppercase() || c == '_'))
                .unwrap_or(rest.len());
            let (name, mut after) = rest.split_at(name_end);
            let mut key = name.to_string();
            if let Some(a) = after.strip_prefix('{') {
                let close = a
                    .find('}')
                    .ok_or(format!("line {i}: no }} after {name}{{"))?;
                key = format!("{name}{{{}}}", &a[..close]);
                after = &a[close + 1..];
            }
            let op = ["==", "!=", "+=", ":=", "="]
                .into_iter()
                .find(|op| after.starts_with(op))
                .ok_or(format!("line {i}: no operator after {key}"))?;
            let quoted = after[op.len()..]
                .strip_prefix('"')
                .ok_or(format!("line {i}: {key}{op} without a quoted value"))?;
            let close = quoted
                .find('"')
                .ok_or(format!("line {i}: {key}{op} value not closed"))?;
            let (allowed, what) = match op {
                "==" | "!=" => (MATCH, "a match"),
                _ => (ASSIGN, "an assignment"),
            };
            if !allowed.contains(&name) {
                return Err(format!("line {i}: {key}{op}: {name} is not {what} key"));
            }
            rest = &quoted[close + 1..];
            if !(rest.is_empty() || rest.starts_with([',', ' '])) {
                return Err(format!("line {i}: {key}{op} value runs on"));
            }
            items.push(UdevItem {
                key,
                op: op.to_string(),
                value: quoted[..close].to_string(),
            });
        }
        rules.push((i, items));
    }
    Ok(rules)
}

/// The names config/udev/99-hmctr.rules creates (`/dev/hmctr/arm`), each checked: a tty matched
/// by its USB adapter's vendor, model and serial number, for the group hmctr only.
fn udev_names() -> Vec<String> {
    let text = std::fs::read_to_string(config_dir().join("udev/99-hmctr.rules")).unwrap();
    let rules = parse_udev_rules(&text).unwrap_or_else(|e| panic!("99-hmctr.rules: {e}"));
    let mut names = Vec::new();
    let mut adapters = Vec::new();
    for (line, items) in &rules {
        let get = |key: &str, op: &str| -> Vec<&str> {
            items
                .iter()
                .filter(|it| it.key == key && it.op == op)
                .map(|it| it.value.as_str())
                .collect()
        };
        let at = format!("99-hmctr.rules line {line}");
        assert_eq!(get("SUBSYSTEM", "=="), ["tty"], "{at}");
        let identity: Vec<&str> = [
            "ENV{ID_VENDOR_ID}",
            "ENV{ID_MODEL_ID}",
            "ENV{ID_SERIAL_SHORT}",
        ]
        .iter()
        .map(|k| match get(k, "==")[..] {
            [v] if !v.is_empty() => v,
            _ => panic!("{at}: matches no single {k}"),
        })
        .collect();
        assert!(
            !adapters.contains(&identity),
            "{at}: a second rule for the adapter {identity:?}"
        );
        adapters.push(identity);
        assert_eq!(get("GROUP", "="), ["hmctr"], "{at}");
        assert_eq!(get("MODE", "="), ["0660"], "{at}");
        let link = match get("SYMLINK", "+=")[..] {
            [l] => l,
            _ => panic!("{at}: not one SYMLINK+="),
        };
        let name = format!("/dev/{link}");
        assert!(
            link.starts_with("hmctr/") && !names.contains(&name),
            "{at}: {name}"
        );
        names.push(name);
    }
    assert!(names.len() >= 4, "{names:?}");
    names.sort();
    names
}

/// The check above refuses what udev would log and skip (each error as `udevadm test` reports
/// it for the line).
#[test]
fn the_udev_rules_check_refuses_what_udev_would_skip() {
    let good = r#"SUBSYSTEM=="tty", ENV{ID_SERIAL_SHORT}=="A1", SYMLINK+="hmctr/arm", MODE="0660""#;
    assert_eq!(parse_udev_rules(good).unwrap()[0].1.len(), 4);
    for (bad, udev_says) in [
        (
            r#"SUBSYSTEM=="tty", SYMLNK+="hmctr/arm""#,
            "Invalid key 'SYMLNK'",
        ),
        (
            r#"SUBSYSTEM=="tty", MODE=="0660""#,
            "Invalid operator for MODE.",
        ),
        (
            r#"ENV{ID_MODEL_ID}="6001", SYMLINK+="x""#,
            "(sets ID_MODEL_ID, matches nothing)",
        ),
        (
            r#"ENV{ID_MODEL_ID}=="6001, SYMLINK+="x""#,
            "Invalid key/value pair",
        ),
        (
            r#"SUBSYSTEM=="tty", SYMLINK+="x"y"#,
            "Invalid key/value pair",
        ),
    ] {
        assert!(
            parse_udev_rules(bad).is_err(),
            "{bad}: udev says {udev_says}"
        );
    }
}

/// Every device a default config names is a name the udev rules create, and every name they
/// create is one a config uses.
#[test]
fn the_udev_rules_create_every_device_the_default_configs_name() {
    let names = udev_names();
    let mut named: Vec<String> = Vec::new();
    for d in deployed() {
        for node in d.nodes() {
            assert!(
                names.iter().any(|n| n == node),
                "config/{}: {node} is no name config/udev/99-hmctr.rules creates ({names:?})",
                d.config
            );
            named.push(node.to_string());
        }
    }
    named.sort();
    assert_eq!(
        named, names,
        "a udev rule no config uses, or a device named twice"
    );
}

/// A unit whose config names no device gets a private /dev. One that opens devices opens them
/// by the files' group (the udev rules' `hmctr`, 0660) and has no device ACL: systemd resolves
/// `DeviceAllow=` names once, at the unit's start, so an adapter that enumerates later at
/// boot, or comes back under another ttyUSB number, would be refused until a restart.
#[test]
fn a_unit_opening_no_device_has_a_private_dev_and_one_opening_devices_no_device_acl() {
    for d in deployed() {
        let acl = hmctr_lab::unit_values(&d.text, "DeviceAllow");
        let policy = hmctr_lab::unit_value(&d.text, "DevicePolicy");
        let private = hmctr_lab::unit_value(&d.text, "PrivateDevices");
        if d.nodes().is_empty() {
            assert_eq!(private, Some("yes"), "{}: opens no device", d.unit);
        } else {
            assert!(
                acl.is_empty() && policy.is_none() && private != Some("yes"),
                "{}: opens {:?} (config/{}) but has DeviceAllow={acl:?}, DevicePolicy={policy:?}, \
                 PrivateDevices={private:?}",
                d.unit,
                d.nodes(),
                d.config
            );
        }
    }
}

/// The default configs name the lab host's devices; the simulated lab must replace every one
/// (serial devices and sockets alike) with its own under the run directory.
#[test]
fn the_simulated_lab_replaces_every_device_a_default_config_names() {
    let mut checked = 0;
    for d in deployed() {
        let overrides: Vec<&[String]> = d
            .lab_args
            .windows(2)
            .filter(|w| w[0] == "--device" || w[0].ends_with("-device"))
            .collect();
        for w in &overrides {
            assert!(
                w[1].starts_with("{run}/"),
                "lab.toml: {} {} {} is not the lab's own",
                d.unit,
                w[0],
                w[1]
            );
        }
        assert_eq!(
            overrides.len(),
            d.devices.len(),
            "lab.toml's lab_args for {} replace {:?}, config/{} names {:?}",
            d.unit,
            overrides,
            d.config,
            d.devices
        );
        checked += d.devices.len();
    }
    assert!(checked >= 5, "only {checked} device keys found");
}
