//! `hmctl` as an operator uses it, against a running lab (real processes).

use std::process::Command;
use std::time::Duration;

use hmctr_system_tests::{bin_path, ArmLab};

fn hmctl(lab: &ArmLab, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(bin_path("hmctl"))
        .args(args)
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn topics_echo_hz_and_status_describe_a_running_lab() {
    let mut lab = ArmLab::start("hmctl");
    lab.start_executive(1.0);
    std::thread::sleep(Duration::from_millis(800));

    let (code, out, _) = hmctl(&lab, &["topics"]);
    assert_eq!(code, 0);
    let servo_line = out
        .lines()
        .find(|l| l.starts_with("hmctr/servo/state"))
        .unwrap();
    assert!(servo_line.contains("live"), "{out}");

    let (code, out, _) = hmctl(&lab, &["hz", "hmctr/servo/state", "--window", "1"]);
    assert_eq!(code, 0, "{out}");
    let rate: f64 = out
        .split(" = ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        (300.0..1100.0).contains(&rate),
        "servo state at {rate} Hz: {out}"
    );

    let (code, out, _) = hmctl(&lab, &["echo", "hmctr/executive/mode"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("ExecutiveMode {") && out.contains("fsm_state"),
        "{out}"
    );

    let (code, _, err) = hmctl(&lab, &["echo", "hmctr/nonsense"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("no topic") && err.contains("hmctr/servo/state"),
        "{err}"
    );

    let (code, out, _) = hmctl(&lab, &["status", "--json"]);
    assert_eq!(code, 0, "healthy lab: {out}");
    assert!(out.contains("\"link_healthy\":true"), "{out}");
}

#[test]
fn plan_commands_print_the_report_and_refuse_bad_plans_with_their_line() {
    let mut lab = ArmLab::start("hmctlplan");
    lab.start_executive(1.0);
    let bad = lab.dir.join("bad.plan");
    std::fs::write(
        &bad,
        "1 move x 1 y 2 z 3 roll 0 pitch 0 yaw 0 Griper 70 TimeDur 5\n",
    )
    .unwrap();
    let fig3 = hmctr_system_tests::config_dir().join("plans/fig3.plan");
    // The executive may still be starting: the first answer can be "not running".
    let mut ok = (1, String::new(), String::new());
    for _ in 0..50 {
        ok = hmctl(&lab, &["plan", "load", fig3.to_str().unwrap()]);
        if ok.0 == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(ok.0, 0, "{} {}", ok.1, ok.2);
    assert!(
        ok.1.contains("fig3.plan loaded") && ok.1.contains("step"),
        "{}",
        ok.1
    );
    let (code, out, _) = hmctl(&lab, &["plan", "load", bad.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(
        out.contains("bad.plan:1:") && out.contains("Gripper"),
        "{out}"
    );
    let (code, out, _) = hmctl(&lab, &["plan", "show"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("fig3.plan (10 steps)"),
        "the loaded plan stays: {out}"
    );
    let (code, out, _) = hmctl(&lab, &["execute"]);
    assert_eq!(code, 1, "EXECUTE in IDLE is refused");
    assert!(out.contains("refused"), "{out}");
}
