//! `hmctl` as an operator uses it, against a running lab (real processes).

use std::process::Command;
use std::time::Duration;

use hmctr_system_tests::{bin_path, eventually, hmctl, member_pid, ArmLab};

/// `hmctl … --json` output, parsed (it must parse).
fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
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

    // Decoded (issue #17: it printed raw structs, `fsm_state: 0`, `_pad: 0`).
    let (code, out, _) = hmctl(&lab, &["echo", "hmctr/executive/mode"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("--- hmctr/executive/mode")
            && out.contains("fsm_state: Idle")
            && !out.contains("_pad"),
        "{out}"
    );
    let (code, out, _) = hmctl(&lab, &["echo", "hmctr/servo/state", "--json"]);
    assert_eq!(code, 0);
    let v = json(out.lines().next().unwrap_or_default());
    assert_eq!(v["link_healthy"], true, "{out}");
    assert_eq!(v["q_rad"].as_array().map(|a| a.len()), Some(6), "{out}");

    let (code, _, err) = hmctl(&lab, &["echo", "hmctr/nonsense"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("no topic") && err.contains("hmctr/servo/state"),
        "{err}"
    );

    let (code, out, _) = hmctl(&lab, &["status", "--json"]);
    assert_eq!(code, 0, "healthy lab: {out}");
    let v = json(&out);
    assert_eq!(v["healthy"], true, "{out}");
    assert_eq!(v["servo"]["link_healthy"], true, "{out}");
    assert_eq!(v["servo"]["tool_position_m"].as_array().unwrap().len(), 3);
    // No mini-master in this lab: reported absent, which only an essential service makes
    // degraded.
    assert_eq!(v["services"]["minimaster"]["alive"], false, "{out}");
    assert_eq!(v["services"]["executive"]["alive"], true, "{out}");
    // The executive's own state, as data.
    assert_eq!(v["services"]["executive"]["state"]["status"]["fsm"], "Idle");

    // Issue #17: `hmctl … | head -1` aborted (SIGABRT, "internal error … Broken pipe"). A
    // reader that closes the pipe at once ends the command quietly, as any Unix tool.
    for args in [
        &["topics"][..],
        &["plan", "show"],
        &["assist", "show"],
        &["status"],
        &["echo", "hmctr/servo/state", "--count", "50"],
    ] {
        use std::os::unix::process::ExitStatusExt;
        let mut child = Command::new(bin_path("hmctl"))
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !err.contains("internal error") && out.status.signal() != Some(6),
            "{args:?}: {:?} {err}",
            out.status
        );
    }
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
    // Each move with the pose it goes to (issue #17).
    let moves = out.lines().filter(|l| l.contains(" move ")).count();
    let posed = out
        .lines()
        .filter(|l| l.contains(" move ") && l.contains("to x ") && l.contains(" deg"))
        .count();
    assert!(moves == 10 && posed == 10, "{out}");
    let (code, out, _) = hmctl(&lab, &["execute"]);
    assert_eq!(code, 1, "EXECUTE in IDLE is refused");
    assert!(out.contains("refused"), "{out}");
    // status names the loaded plan.
    let (_, out, _) = hmctl(&lab, &["status", "--json"]);
    let status = &json(&out)["services"]["executive"]["state"]["status"];
    assert_eq!(status["plan"], "fig3.plan", "{out}");
    assert_eq!(status["plan_steps"], 10, "{out}");
    assert_eq!(status["steps"][0]["action"], "move", "{out}");
    let (_, out, _) = hmctl(&lab, &["status"]);
    assert!(out.contains("plan fig3.plan step -"), "{out}");
}

/// Waits for the executive to answer (it may still be starting).
fn until_ok(lab: &ArmLab, args: &[&str]) -> (i32, String, String) {
    let mut r = (1, String::new(), String::new());
    for _ in 0..50 {
        r = hmctl(lab, args);
        if r.0 == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    r
}

/// Issue #11: a 400-step plan (about 35 KB, over four requests' worth) passes `plan check` and
/// `plan load` with its whole report; `plan show`, `status --json` and `plan edit` see all of
/// it.
#[test]
fn a_400_step_plan_checks_loads_and_shows_whole() {
    let mut lab = ArmLab::start("hmctllong");
    lab.start_executive(1.0);
    let file = lab.dir.join("long.plan");
    let text = crate::executive::long_plan(400);
    assert!(text.len() > 32 * 1024, "{} bytes", text.len());
    std::fs::write(&file, &text).unwrap();
    let rows = |out: &str| {
        out.lines()
            .filter(|l| l.split_whitespace().nth(2) == Some("move"))
            .count()
    };
    for (cmd, last) in [
        ("check", "long.plan: check passed"),
        ("load", "long.plan loaded"),
    ] {
        // The executive's own check, not hmctl's offline one while it is still starting.
        let (code, out, err) = hmctr_system_tests::eventually(
            Duration::from_secs(10),
            "the executive's check",
            || {
                let r = until_ok(&lab, &["plan", cmd, file.to_str().unwrap()]);
                (!r.1.contains("(offline, no executive running")).then_some(r)
            },
        );
        assert_eq!(code, 0, "{cmd}: {out} {err}");
        assert_eq!(rows(&out), 400, "{cmd}: every row of the report: {out}");
        assert!(
            out.contains("plan OK: 400 steps, 0 with errors, 0 with warnings"),
            "{out}"
        );
        assert_eq!(out.lines().last(), Some(last), "{out}");
    }
    let (code, out, _) = hmctl(&lab, &["plan", "show"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.starts_with("long.plan (400 steps)"), "{out}");
    assert_eq!(out.lines().count(), 401, "{out}");
    assert!(
        out.lines()
            .last()
            .unwrap()
            .trim_start()
            .starts_with("400  move"),
        "{out}"
    );
    let (_, out, _) = hmctl(&lab, &["status", "--json"]);
    let status = &json(&out)["services"]["executive"]["state"]["status"];
    assert_eq!(status["plan_steps"], 400, "{out}");
    assert_eq!(status["steps"].as_array().unwrap().len(), 400, "{out}");
    assert_eq!(status["steps"][399]["number"], 400, "{out}");
    // The plan text comes back whole: an editor that changes nothing changes nothing.
    let out = Command::new(bin_path("hmctl"))
        .args(["plan", "edit"])
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
        .env("EDITOR", "true")
        .env_remove("VISUAL")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&out.stdout);
    assert!(out.contains("no change"), "{out}");
}

/// B.3.1 "inspect, edit, exit, and re-enter the task plan": `plan edit` loads what the editor
/// wrote only if it passes; a broken edit leaves the loaded plan and keeps the copy.
#[test]
fn plan_edit_loads_a_good_edit_and_keeps_the_plan_on_a_bad_one() {
    let mut lab = ArmLab::start("hmctledit");
    lab.start_executive(1.0);
    let fig3 = hmctr_system_tests::config_dir().join("plans/fig3.plan");
    let r = until_ok(&lab, &["plan", "load", fig3.to_str().unwrap()]);
    assert_eq!(r.0, 0, "{r:?}");
    let edit = |lab: &ArmLab, script: &str| {
        let out = Command::new(bin_path("hmctl"))
            .args(["plan", "edit"])
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .env("EDITOR", script)
            .env_remove("VISUAL")
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).to_string(),
        )
    };
    // An editor that drops the last step.
    let (code, out) = edit(&lab, "sed -i '$d'");
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("loaded"), "{out}");
    let (_, shown, _) = hmctl(&lab, &["plan", "show"]);
    assert!(shown.contains("(9 steps)"), "{shown}");
    // An editor that breaks the first line: refused, the 9-step plan stays.
    let (code, out) = edit(&lab, "sed -i '1s/move/mvoe/'");
    assert_eq!(code, 1, "{out}");
    assert!(out.contains(":1:") && out.contains("unchanged"), "{out}");
    let (_, shown, _) = hmctl(&lab, &["plan", "show"]);
    assert!(shown.contains("(9 steps)"), "{shown}");
    // An editor that changes nothing.
    let (code, out) = edit(&lab, "true");
    assert_eq!(code, 0);
    assert!(out.contains("no change"), "{out}");
}

/// `hmctl assist set|show|off`: a definition is checked by the plan parser and by the assist
/// math, published to the assist service in teleop, and refusals leave the old one.
#[test]
fn assist_set_show_and_off() {
    let mut lab = ArmLab::start("hmctlassist");
    lab.start_executive(1.0);
    // Teleop needs a connected mini-master; this operator holds still.
    lab.start_master("0.0 joints 0 45 -90 45 0 0\n120.0 end\n");
    let r = until_ok(&lab, &["assist", "show"]);
    assert_eq!(r.0, 0, "{r:?}");
    assert!(r.1.contains("operator definition: none"), "{}", r.1);

    let planar = [
        "assist", "set", "planar", "--gp", "1300", "200", "1200", "--p1", "1000", "200", "1200",
        "--p2", "1000", "200", "1500",
    ];
    let (code, out, err) = hmctl(&lab, &planar);
    assert_eq!(code, 0, "{out} {err}");
    assert!(out.contains("assist defined: planar"), "{out}");
    // Collinear points: the assist math refuses them, naming the fields; the old one stays.
    let (code, out, err) = hmctl(
        &lab,
        &[
            "assist", "set", "planar", "--gp", "0", "0", "0", "--p1", "1", "1", "1", "--p2", "2",
            "2", "2",
        ],
    );
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("collinear") || err.contains("collinear"),
        "{out} {err}"
    );
    // A key the function needs is missing: named by its flag, before anything is sent.
    let (code, out, err) = hmctl(&lab, &["assist", "set", "linear", "--p1", "1", "2", "3"]);
    assert_eq!(code, 1, "{out}");
    assert!(
        err.contains("--p2") && !err.contains("assist definition:1:"),
        "{err}"
    );
    let (_, out, _) = hmctl(&lab, &["assist", "show"]);
    assert!(
        out.contains("operator definition: function planar gp 1300"),
        "{out}"
    );
    assert!(out.contains("operator choice: planar"), "{out}");

    // In manual teleop the definition is what the assist service gets.
    let r = until_ok(&lab, &["teleop"]);
    assert_eq!(r.0, 0, "{r:?}");
    let (_, out, _) = hmctl(&lab, &["assist", "show"]);
    assert!(
        out.contains("in force: planar") && out.contains("goal 1300.0 200.0 1200.0 mm"),
        "{out}"
    );
    // The topic is latched (DESIGN.md §3): a subscriber that starts after the definition went
    // out still gets it (issue #17: `echo` timed out, and a recording started later had none).
    let (code, out, err) = hmctl(&lab, &["echo", "hmctr/assist/config"]);
    assert_eq!(code, 0, "{out} {err}");
    assert!(
        out.contains("--- hmctr/assist/config") && out.contains("functions: planar"),
        "{out}"
    );
    let (_, out, _) = hmctl(&lab, &["topics"]);
    let line = out
        .lines()
        .find(|l| l.starts_with("hmctr/assist/config"))
        .unwrap();
    assert!(line.contains("latched"), "{out}");
    let (code, out, _) = hmctl(&lab, &["assist", "off"]);
    assert_eq!(code, 0, "{out}");
    let (_, out, _) = hmctl(&lab, &["assist", "show"]);
    assert!(
        out.contains("operator definition: none") && out.contains("in force: none"),
        "{out}"
    );
}

/// `hmctl up` in lab `instance`, once it says the lab is up.
fn hmctl_up(instance: &str) -> hmctr_system_tests::Proc {
    let mut up = Command::new(bin_path("hmctl"));
    up.arg("up")
        .env(hmctr_ipc::INSTANCE_ENV, instance)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir());
    let mut up = hmctr_system_tests::Proc::spawn("hmctl-up", up);
    up.wait_line("[lab] up", Duration::from_secs(90));
    up
}

/// Issue #17: the README's interactive-operator command hard-coded `/tmp/hmctr-lab` and failed
/// for any other lab. `hmctl up --operator external` prints the command for this lab (its own
/// run directory), and the reader waits for a master on that very path.
#[test]
fn up_with_an_external_operator_prints_the_command_for_this_lab() {
    let instance = hmctr_system_tests::unique_instance("upext");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let mut up = Command::new(bin_path("hmctl"));
    up.args(["up", "--operator", "external"])
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir());
    let mut up = hmctr_system_tests::Proc::spawn("hmctl-up", up);
    let ready = up.wait_line("[lab] up (logs in ", Duration::from_secs(90));
    let run_dir = ready
        .trim_start_matches("[lab] up (logs in ")
        .split(")")
        .next()
        .unwrap()
        .to_string();
    up.wait_line("[lab] the operator is yours", Duration::from_secs(5));
    let cmd = up.wait_line("  ", Duration::from_secs(5));
    let words: Vec<&str> = cmd.split_whitespace().collect();
    assert!(
        words[0].ends_with("/hmctr-sim") && std::path::Path::new(words[0]).exists(),
        "{cmd}"
    );
    assert!(
        words.contains(&"minimaster") && words.contains(&"--interactive"),
        "{cmd}"
    );
    let link = words[words.iter().position(|w| *w == "--link").unwrap() + 1];
    assert_eq!(link, format!("{run_dir}/minimaster.tty"), "{cmd}");
    let config = words[words.iter().position(|w| *w == "--config").unwrap() + 1];
    assert!(std::path::Path::new(config).is_file(), "{cmd}");
}

/// `hmctl up` brings the whole simulated lab up; `hmctl status` names every service; a
/// SIGKILLed service shows as the gap it is, and the supervisor brings it back.
#[test]
fn up_restarts_a_killed_service_and_status_shows_the_gap_and_the_recovery() {
    let instance = hmctr_system_tests::unique_instance("up");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let mut up = hmctl_up(&instance);
    let status = |args: &[&str]| {
        let out = Command::new(bin_path("hmctl"))
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &instance)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).to_string(),
        )
    };
    // Every service is there (the lab's simulated operator holds still).
    let mut healthy = (0, String::new());
    for _ in 0..50 {
        healthy = status(&["status"]);
        if healthy.0 == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert_eq!(healthy.0, 0, "{}", healthy.1);
    for name in ["servo", "executive", "minimaster", "assist", "sensor-head"] {
        let line = healthy
            .1
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or("");
        assert!(line.contains(" ok "), "{name}: {}", healthy.1);
    }
    let (_, out) = status(&["status", "--json"]);
    assert_eq!(json(&out)["services"]["executive"]["alive"], true, "{out}");

    // Kill the executive: status reports it missing and the lab degraded…
    let pid = member_pid(&instance, "hmctr-executive").expect("executive pid");
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGKILL).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (code, out) = status(&["status"]);
    let line = out
        .lines()
        .find(|l| l.starts_with("executive"))
        .unwrap_or("");
    assert_eq!(code, 2, "{out}");
    assert!(line.contains("DOWN"), "{out}");
    assert!(out.starts_with("DOWN: hmctr-executive"), "{out}");
    // …and the supervisor restarts it after a second, as systemd would.
    up.wait_line("[lab] hmctr-executive restarted", Duration::from_secs(20));
    let mut back = (2, String::new());
    for _ in 0..50 {
        back = status(&["status"]);
        if back.0 == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert_eq!(back.0, 0, "{}", back.1);
    let new_pid = member_pid(&instance, "hmctr-executive").expect("executive back");
    assert_ne!(new_pid, pid);
    up.signal(nix::sys::signal::Signal::SIGINT);
    assert!(
        up.wait_exit(Duration::from_secs(30)).is_some(),
        "hmctl up did not stop"
    );
    assert!(
        member_pid(&instance, "hmctr-servo").is_none(),
        "the servo outlived the lab"
    );
}

/// Access: the lab's shared memory is its own user's (iceoryx2 keeps it owner-only). Someone
/// else running hmctl gets a clear permission error naming the owner and what to do — never
/// a crash. Switching users needs root, which CI has; elsewhere the test says so and passes
/// nothing off as checked.
#[test]
fn an_outsider_gets_a_clear_permission_error() {
    use std::os::unix::process::CommandExt;
    if !nix::unistd::Uid::effective().is_root() {
        eprintln!("SKIPPED: needs root to run hmctl as another user");
        return;
    }
    let lab = ArmLab::start("hmctlperm");
    for args in [&["status"][..], &["topics"], &["estop"], &["plan", "show"]] {
        let out = Command::new(bin_path("hmctl"))
            .args(args)
            .env(hmctr_ipc::INSTANCE_ENV, &lab.instance)
            .uid(65534)
            .gid(65534)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("permission denied") && err.contains("belongs to user root"),
            "{args:?}: {err}"
        );
        assert!(err.contains("sudo -u root hmctl"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // The lab's own user still gets in.
    let (code, _, _) = hmctl(&lab, &["status"]);
    assert_ne!(code, 1);
}

/// The rest of the operator's commands against a lab, with their error paths: e-stop and reset,
/// stimuli accepted and refused, `watch`, record → replay into an empty instance → echo, and
/// what hmctl says with no lab at all.
#[test]
fn estop_reset_stimuli_watch_replay_and_no_lab() {
    let mut lab = ArmLab::start("hmctlmore");
    lab.start_executive(1.0);
    let fig3 = hmctr_system_tests::config_dir().join("plans/fig3.plan");
    let r = until_ok(&lab, &["plan", "load", fig3.to_str().unwrap()]);
    assert_eq!(r.0, 0, "{r:?}");
    let (code, out, _) = hmctl(&lab, &["autoexec"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("AUTOEXEC: accepted"), "{out}");
    // Refused, with the way out.
    let (code, out, _) = hmctl(&lab, &["idle"]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("IDLE: refused") && out.contains("Quit to leave"),
        "{out}"
    );
    let (code, out, _) = hmctl(&lab, &["quit"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("QUIT: accepted"), "{out}");
    // Refused, with the reason: no plan to execute.
    let (code, out, _) = hmctl(&lab, &["next"]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("NEXT: refused"), "{out}");

    let (code, out, _) = hmctl(&lab, &["estop", "--reason", "test"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("e-stop latched"), "{out}");
    let (code, out, _) = hmctl(&lab, &["status"]);
    assert_eq!(code, 2, "a latched e-stop is degraded: {out}");
    assert!(out.contains("e-stop latched"), "{out}");
    let (code, out, _) = hmctl(&lab, &["reset"]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("e-stop clear"), "{out}");
    // Reset, but the executive is still in ESTOP: the lab cannot move yet, and status says
    // what it needs (issue #17: it exited 0 here).
    let (code, out, _) = hmctl(&lab, &["status"]);
    assert_eq!(code, 2, "still in ESTOP: {out}");
    assert!(
        out.contains("`hmctl idle` lets the arm move again"),
        "{out}"
    );
    let (code, out, _) = hmctl(&lab, &["idle"]);
    assert_eq!(code, 0, "{out}");
    let (code, out, _) = hmctl(&lab, &["status"]);
    assert_eq!(code, 0, "IDLE again: {out}");

    // watch redraws until Ctrl-C.
    let mut watch = Command::new(bin_path("hmctl"));
    watch
        .arg("watch")
        .env(hmctr_ipc::INSTANCE_ENV, &lab.instance);
    let mut w = hmctr_system_tests::Proc::spawn("hmctl-watch", watch);
    w.wait_line("servo", Duration::from_secs(5));
    w.signal(nix::sys::signal::Signal::SIGINT);
    assert_eq!(w.wait_exit(Duration::from_secs(5)), Some(0));

    // Record a second of the lab, replay it where nothing runs, and see it there.
    let file = lab.dir.join("short.rec");
    let (code, out, err) = hmctl(&lab, &["record", file.to_str().unwrap(), "--duration", "1"]);
    assert_eq!(code, 0, "{out} {err}");
    assert!(out.contains("hmctr/servo/state"), "{out}");
    let empty = hmctr_system_tests::unique_instance("replay");
    let _files = hmctr_ipc::InstanceFiles::new(&empty);
    let mut replay = Command::new(bin_path("hmctl"));
    replay
        .args(["replay", file.to_str().unwrap()])
        .env(hmctr_ipc::INSTANCE_ENV, &empty);
    let mut replay = hmctr_system_tests::Proc::spawn("hmctl-replay", replay);
    // Once the replay has opened its lab: a client finding no lab at all says so and leaves.
    eventually(Duration::from_secs(10), "the replay's lab", || {
        (!hmctr_ipc::instance_files(&empty).is_empty()).then_some(())
    });
    let echo = Command::new(bin_path("hmctl"))
        .args(["echo", "hmctr/servo/state"])
        .env(hmctr_ipc::INSTANCE_ENV, &empty)
        .output()
        .unwrap();
    let echoed = String::from_utf8_lossy(&echo.stdout);
    assert!(
        echoed.contains("--- hmctr/servo/state") && echoed.contains("link_healthy: true"),
        "{echoed}"
    );
    assert_eq!(replay.wait_exit(Duration::from_secs(10)), Some(0));
    // Replaying into the running lab is refused: the servo already publishes its state.
    let (code, _, err) = hmctl(&lab, &["replay", file.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(
        err.contains("cannot publish") && err.contains("HMCTR_INSTANCE"),
        "{err}"
    );
    // A file that is not a recording.
    let (code, _, err) = hmctl(&lab, &["plot", "/etc/hostname"]);
    assert_eq!(code, 1);
    assert!(err.contains("not an HMCTR recording"), "{err}");

    // This lab's arm is no simulator the demo can find (no controller answers in the lab's
    // run directory): the demo refuses to move it by itself (issue #16).
    let (code, _, err) = hmctl(&lab, &["demo"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("not the simulator") && err.contains("--real-arm"),
        "{err}"
    );

    // No lab at all: say so and what to do.
    let nothing = hmctr_system_tests::unique_instance("nolab");
    let _files = hmctr_ipc::InstanceFiles::new(&nothing);
    let out = Command::new(bin_path("hmctl"))
        .arg("status")
        .env(hmctr_ipc::INSTANCE_ENV, &nothing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("no servo is running") && text.contains("hmctl up"),
        "{text}"
    );
    let out = Command::new(bin_path("hmctl"))
        .arg("teleop")
        .env(hmctr_ipc::INSTANCE_ENV, &nothing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no lab is running") && err.contains("hmctl up"),
        "{err}"
    );
    // A plan is checked without a lab too, with the configured arm (issue #16).
    let fig3 = hmctr_system_tests::config_dir().join("plans/fig3.plan");
    let out = Command::new(bin_path("hmctl"))
        .args(["plan", "check", fig3.to_str().unwrap()])
        .env(hmctr_ipc::INSTANCE_ENV, &nothing)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.contains("plan OK: 10 steps") && text.contains("check passed (offline"),
        "{text}"
    );
    let bad = lab.dir.join("offline-bad.plan");
    std::fs::write(
        &bad,
        "1 move x 1 y 2 z 3 roll 0 pitch 0 yaw 0 Griper 70 TimeDur 5\n",
    )
    .unwrap();
    let out = Command::new(bin_path("hmctl"))
        .args(["plan", "check", bad.to_str().unwrap()])
        .env(hmctr_ipc::INSTANCE_ENV, &nothing)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(
        text.contains("offline-bad.plan:1:") && text.contains("Gripper"),
        "{text}"
    );
    // A client that finds no lab creates nothing (it left a world-writable iceoryx2
    // management file in /dev/shm, issue #17).
    assert_eq!(
        hmctr_ipc::instance_files(&nothing),
        Vec::<std::path::PathBuf>::new(),
        "files left by clients of no lab"
    );
}

/// README's first command: `hmctl demo` on a fresh lab runs B-14 to the end, one teleop
/// episode with planar assist, and prints the summary with the assist deviation. It does so
/// on a loaded host (issue #13): with a busy loop at normal priority on every core, the arm
/// link never drops and the plan never pauses (the simulated controller stands for hardware
/// with its own CPU: real-time below the servo). Its journal shows every step issued and
/// completed exactly once.
#[test]
fn the_demo_runs_figure_b14_with_planar_assist_even_under_a_cpu_hog_on_every_core() {
    let instance = hmctr_system_tests::unique_instance("demo");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let _hog = hmctr_system_tests::CpuHog::on_every_cpu();
    let mut demo = Command::new(bin_path("hmctl"));
    demo.arg("demo")
        .env(hmctr_ipc::INSTANCE_ENV, &instance)
        .env("HMCTR_CONFIG_DIR", hmctr_system_tests::config_dir());
    let mut demo = hmctr_system_tests::Proc::spawn("hmctl-demo", demo);
    let summary = demo.wait_line("[demo] summary:", Duration::from_secs(400));
    let dev = demo.wait_line("[demo] assist deviation", Duration::from_secs(10));
    let exit = demo.wait_exit(Duration::from_secs(30));
    let lines = demo.lines_so_far().join("\n");
    assert_eq!(exit, Some(0), "{lines}");
    assert!(summary.contains("23 plan steps"), "{lines}");
    assert!(summary.contains("e-stop clear"), "{lines}");
    assert!(summary.contains("link losses 0,"), "{lines}");
    assert!(summary.contains("pauses 0,"), "{lines}");
    hmctr_system_tests::assert_assist_held(&dev);
    assert!(lines.contains("step 18  teleop with assist"), "{lines}");
    // The demo's own lab keeps its run directory (logs, journal) under /tmp/hmctr-<instance>.
    let run = std::env::temp_dir().join(format!("hmctr-{instance}"));
    let journal = hmctr_executive::journal::Journal::load(&run.join("state"))
        .unwrap()
        .expect("the demo's journal");
    let _ = std::fs::remove_dir_all(&run);
    // Step 8 of the seed's plan is commented out.
    let steps: Vec<u32> = (1..=24).filter(|n| *n != 8).collect();
    assert_eq!(journal.issued, steps, "{lines}");
    assert_eq!(journal.completed, steps, "{lines}");
}

/// A lab lives as long as the hmctl that started it: SIGKILL hmctl (no chance to clean up)
/// and every member of its lab ends too, none left loading the machine.
#[test]
fn a_killed_hmctl_up_takes_its_whole_lab_with_it() {
    let instance = hmctr_system_tests::unique_instance("upkill");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let mut up = hmctl_up(&instance);
    let members = hmctr_system_tests::lab_file().members;
    for m in &members {
        assert!(
            member_pid(&instance, &m.binary).is_some(),
            "{} is not running",
            m.name
        );
    }
    up.signal(nix::sys::signal::Signal::SIGKILL);
    up.wait_exit(Duration::from_secs(5));
    hmctr_system_tests::eventually(
        Duration::from_secs(10),
        "the lab ends with its hmctl",
        || {
            members
                .iter()
                .all(|m| member_pid(&instance, &m.binary).is_none())
                .then_some(())
        },
    );
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("hmctr-{instance}")));
}

/// A lab stopped as an operator stops it (Ctrl-C to `hmctl up`: SIGTERM to each member) leaves
/// nothing in shared memory or in iceoryx2's directory: every process closes every node it
/// opened, its threads' ones too, before it exits. Only iceoryx2's own management segment of
/// the instance stays (`…global_mgmt`, one per instance, made by the first node and kept by
/// design; a test instance's `InstanceFiles` removes it).
#[test]
fn a_lab_stopped_cleanly_leaves_no_iceoryx2_files() {
    let instance = hmctr_system_tests::unique_instance("clean");
    let _files = hmctr_ipc::InstanceFiles::new(&instance);
    let mut up = hmctl_up(&instance);
    // Up and talking: every member has opened its nodes and services.
    let mut status = Command::new(bin_path("hmctl"));
    status.arg("status").env(hmctr_ipc::INSTANCE_ENV, &instance);
    hmctr_system_tests::eventually(Duration::from_secs(30), "a healthy lab", || {
        status.output().unwrap().status.success().then_some(())
    });
    assert!(!hmctr_ipc::instance_files(&instance).is_empty());
    up.signal(nix::sys::signal::Signal::SIGINT);
    assert_eq!(up.wait_exit(Duration::from_secs(30)), Some(0));
    let left: Vec<_> = hmctr_ipc::instance_files(&instance)
        .into_iter()
        .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:#?}");
    let _ = std::fs::remove_dir_all(std::env::temp_dir().join(format!("hmctr-{instance}")));
}

/// The LCD's line naming the processes that are down (`DOWN: ASSIST 2s`), if it shows one.
fn lcd_down(lab: &ArmLab) -> Option<String> {
    let lcd = lab.master.as_ref().expect("a mini-master").lcd();
    lcd.lines()
        .find(|l| l.starts_with("DOWN:"))
        .map(|l| l.trim_end().to_string())
}

/// Issue #13: the operator is told which process is down. A SIGKILLed assist service, then a
/// SIGKILLed executive, are named on the mini-master's LCD and first by `hmctl status` (exit 2,
/// `--json` the same) within a bound, for as long as they are down; once each is back, the
/// name goes and the lab is healthy again.
#[test]
fn the_lcd_and_status_name_a_killed_process_until_it_is_back() {
    let mut lab = ArmLab::start("down");
    lab.start_executive(1.0);
    lab.start_assist();
    lab.start_master("0.0 joints 0 45 -90 45 0 0\n600.0 end\n");
    let healthy = |lab: &ArmLab, what: &str| {
        eventually(Duration::from_secs(30), what, || {
            let (code, out, _) = hmctl(lab, &["status"]);
            (code == 0 && !out.contains("DOWN") && lcd_down(lab).is_none()).then_some(())
        })
    };
    healthy(&lab, "a healthy lab with nothing down");

    for (process, short) in [("hmctr-assist", "ASSIST"), ("hmctr-executive", "EXEC")] {
        match process {
            "hmctr-assist" => lab.assist = None,
            _ => lab.executive = None,
        }
        // The reader counts the lab's nodes four times a second.
        let line = eventually(
            Duration::from_secs(5),
            &format!("the LCD names {short}"),
            || lcd_down(&lab),
        );
        assert!(
            line.starts_with(&format!("DOWN: {short} ")) && !line.contains(','),
            "only {short} is down: {line:?}"
        );
        // Named first, and again on the next look: iceoryx2 has long cleaned the dead node up
        // by then, the lab still knows the process ran here.
        let first = format!("DOWN: {process} (no node");
        for _ in 0..2 {
            let (code, out, _) = eventually(
                Duration::from_secs(10),
                &format!("status names {process}"),
                || Some(hmctl(&lab, &["status"])).filter(|r| r.1.starts_with(&first)),
            );
            assert_eq!(code, 2, "degraded: {out}");
            assert_eq!(out.matches("DOWN:").count(), 1, "{out}");
        }
        let (code, out, _) = hmctl(&lab, &["status", "--json"]);
        let v = json(&out);
        assert_eq!(code, 2, "{out}");
        assert_eq!(v["exit_code"], 2, "{out}");
        assert_eq!(v["down"].as_array().map(Vec::len), Some(1), "{out}");
        assert_eq!(v["down"][0]["process"], process, "{out}");
        assert!(lcd_down(&lab).is_some_and(|l| l.contains(short)));

        match process {
            "hmctr-assist" => lab.start_assist(),
            _ => lab.start_executive(1.0),
        }
        healthy(&lab, &format!("{process} back, nothing down"));
    }
}
