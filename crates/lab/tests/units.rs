//! The shipped lab file agrees with the shipped systemd units and the installer: one
//! description of the lab, checked wherever another file has to say the same.

use std::path::{Path, PathBuf};

use hmctr_lab::{unit_disagreements, Lab, LAB_FILE};

fn config_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config")
}

fn shipped() -> Lab {
    Lab::load(&config_dir().join(LAB_FILE)).unwrap()
}

#[test]
fn every_unit_runs_what_the_lab_file_says() {
    let lab = shipped();
    let mut problems = Vec::new();
    for m in lab.members.iter().filter(|m| !m.simulator) {
        let Some(unit) = &m.unit else {
            problems.push(format!("{}: a deployed process without a unit", m.name));
            continue;
        };
        let path = config_dir().join("systemd").join(unit);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        for p in unit_disagreements(&lab, m, &text) {
            problems.push(format!("{}: {p}", path.display()));
        }
    }
    // And no unit runs a process the lab does not have.
    for entry in std::fs::read_dir(config_dir().join("systemd")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().to_string();
        if name.ends_with(".service")
            && !lab.members.iter().any(|m| m.unit.as_deref() == Some(&name))
        {
            problems.push(format!("{name}: a unit for no member of {LAB_FILE}"));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_target_wants_every_unit() {
    let lab = shipped();
    let target = std::fs::read_to_string(config_dir().join("systemd/hmctr.target")).unwrap();
    for unit in lab.members.iter().filter_map(|m| m.unit.as_deref()) {
        assert!(target.contains(unit), "hmctr.target does not want {unit}");
    }
}

#[test]
fn the_installer_installs_every_binary_of_the_lab() {
    let lab = shipped();
    let install = std::fs::read_to_string(config_dir().join("../scripts/install.sh")).unwrap();
    let line = install
        .lines()
        .find(|l| l.trim_start().starts_with("bins=("))
        .expect("scripts/install.sh has a bins=(…) list");
    for m in &lab.members {
        assert!(
            line.split(|c: char| c.is_whitespace() || c == '(' || c == ')')
                .any(|w| w == m.binary),
            "scripts/install.sh does not install {} ({})",
            m.binary,
            m.name
        );
    }
}

#[test]
fn a_unit_that_drifted_is_caught() {
    // The check itself can fail: a unit with another config path and restart delay.
    let lab = shipped();
    let servo = lab.member("hmctr-servo").unwrap();
    let drifted = "[Service]\nExecStart=/usr/local/bin/hmctr-servo --config /etc/hmctr/old.toml\nRestartSec=5s\n";
    let p = unit_disagreements(&lab, servo, drifted);
    assert_eq!(p.len(), 3, "{p:?}");
    assert!(
        p[0].contains("old.toml") && p[1].contains("CPUAffinity") && p[2].contains("RestartSec"),
        "{p:?}"
    );
    // The autoscan's unit keeps it off the servo's CPU: a unit that lets it onto every CPU, or
    // runs it at another nice value than the lab does, is caught.
    let scan = lab.member("hmctr-autoscan").unwrap();
    let unit =
        std::fs::read_to_string(config_dir().join("systemd/hmctr-autoscan.service")).unwrap();
    assert!(unit_disagreements(&lab, scan, &unit).is_empty());
    let loose = unit
        .replace("CPUAffinity=0", "CPUAffinity=0 1")
        .replace("Nice=15", "Nice=0");
    let p = unit_disagreements(&lab, scan, &loose);
    assert!(
        p.len() == 2 && p[0].contains("CPUAffinity") && p[1].contains("Nice"),
        "{p:?}"
    );
}

/// What the lab file's limits do to a process: its CPUs and nice value, as the kernel shows.
#[test]
fn a_members_limits_bind_the_process_it_starts() {
    use std::os::unix::process::CommandExt;
    let scan = shipped().member("hmctr-autoscan").unwrap().limits.clone();
    let mut cmd = std::process::Command::new("sh");
    cmd.args([
        "-c",
        "grep Cpus_allowed_list /proc/self/status; cut -d' ' -f19 /proc/self/stat",
    ]);
    // SAFETY: sched_setaffinity and setpriority only, between fork and exec.
    unsafe {
        cmd.pre_exec(move || scan.apply());
    }
    let out = String::from_utf8(cmd.output().unwrap().stdout).unwrap();
    let mut lines = out.lines();
    assert_eq!(
        lines.next().map(|l| l.split_whitespace().last()),
        Some(Some("0")),
        "{out}"
    );
    assert_eq!(lines.next(), Some("15"), "{out}");
}
