//! hmctl: the operator's command-line tool.

mod autoscan;
mod demo;
mod echo;
mod executive;
mod head;
mod lab;
mod planner;
mod plot;
mod record;
mod servo;
mod status;
mod topics;
mod wizard;

use std::process::ExitCode;
use std::time::Duration;

use anyhow::anyhow;
use clap::{Parser, Subcommand};
use hmctr_ipc::Ipc;
use shared_types::{ControlKind, EstopAction, Stimulus};

fn stim(s: Stimulus) -> anyhow::Result<ExitCode> {
    let ok = executive::stimulus(&open()?, s)?;
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

#[derive(Parser)]
#[command(
    name = "hmctl",
    version,
    about = "Operate an HMCTR lab: status, e-stop, motion, the simulated lab"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Every service: alive, age of its last sample, what it reports; exit 1 without a servo,
    /// 2 when degraded (a service missing or in trouble).
    Status {
        /// One JSON object instead of text (keys name their units; NaN is null).
        #[arg(long)]
        json: bool,
    },
    /// Latch the e-stop (goes straight to the servo).
    Estop {
        /// Why, for the servo's log and the recording.
        #[arg(long, default_value = "operator e-stop (hmctl)")]
        reason: String,
    },
    /// Clear a latched e-stop.
    Reset,
    /// Move the arm to a joint goal, in degrees (stands in for the executive).
    Goto {
        /// Azimuth, degrees.
        #[arg(allow_negative_numbers = true, value_name = "AZIMUTH")]
        azimuth: f64,
        /// Shoulder, degrees.
        #[arg(allow_negative_numbers = true, value_name = "SHOULDER")]
        shoulder: f64,
        /// Elbow, degrees.
        #[arg(allow_negative_numbers = true, value_name = "ELBOW")]
        elbow: f64,
        /// Wrist pitch, degrees.
        #[arg(allow_negative_numbers = true, value_name = "PITCH")]
        pitch: f64,
        /// Wrist yaw, degrees.
        #[arg(allow_negative_numbers = true, value_name = "YAW")]
        yaw: f64,
        /// Wrist roll, degrees.
        #[arg(allow_negative_numbers = true, value_name = "ROLL")]
        roll: f64,
        /// Move duration, s.
        #[arg(long, default_value_t = 4.0)]
        duration: f64,
    },
    /// The topic table, and which topics are live.
    Topics,
    /// Print decoded samples of a topic as they arrive.
    Echo {
        /// The topic's name (`hmctl topics` lists them).
        topic: String,
        /// Stop after this many samples.
        #[arg(long, default_value_t = 1)]
        count: usize,
        /// One JSON object a sample, a line each (keys name their units).
        #[arg(long)]
        json: bool,
    },
    /// Measure a topic's rate and the age of its samples.
    Hz {
        /// The topic's name (`hmctl topics` lists them).
        topic: String,
        /// Measuring window, s.
        #[arg(long, default_value_t = 2.0)]
        window: f64,
    },
    /// `status`, refreshed twice a second until Ctrl-C.
    Watch,
    /// Stimulus AUTOEXEC: from IDLE, the plan executor (then `execute`). The executive
    /// answers each stimulus accepted or refused, and why (seed B.2.3).
    Autoexec,
    /// Stimulus TELEOP: from IDLE, manual teleoperation; in AUTOEXEC, an unplanned teleop
    /// episode.
    Teleop,
    /// Stimulus IDLE: back to IDLE (from teleoperation, or from ESTOP after `reset`).
    Idle,
    /// Stimulus EXECUTE: in AUTOEXEC, run the loaded plan from its next step.
    Execute,
    /// Stimulus PAUSE: hold the plan where it is (or end an unplanned teleop episode).
    Pause,
    /// Stimulus CONTINUE: go on with a paused plan.
    Continue,
    /// Stimulus QUIT: abandon the plan and return to IDLE.
    Quit,
    /// Stimulus NEXT: end a planned teleop step (as the mini-master's Next key).
    Next,
    /// Task plans: check, load, show, edit.
    Plan {
        #[command(subcommand)]
        command: PlanCmd,
    },
    /// The operator's assist for teleoperation: define its geometry, clear it, show it.
    Assist {
        #[command(subcommand)]
        command: AssistCmd,
    },
    /// Record every topic's samples to FILE until Ctrl-C (or --duration).
    Record {
        /// The recording to write (`hmctr-record`'s format; `hmctl replay` and `plot` read it).
        file: std::path::PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// Also record the stereo image stream (about 600 KiB per frame).
        #[arg(long)]
        stereo: bool,
    },
    /// Publish a recording's samples again with their timing (into an instance with no
    /// lab running, e.g. `HMCTR_INSTANCE=replay`).
    Replay {
        /// A recording made by `hmctl record`.
        file: std::path::PathBuf,
        /// Play this many times faster.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Render a recording's scaled against non-scaled velocity plots (SVG).
    Plot {
        /// A recording made by `hmctl record`.
        file: std::path::PathBuf,
        /// Directory for the SVG files.
        #[arg(long, default_value = ".")]
        out: std::path::PathBuf,
    },
    /// Start the simulated lab and keep it running until Ctrl-C.
    Up {
        /// Multiply every plan move's duration by this (demos).
        #[arg(long, default_value_t = 1.0)]
        time_scale: f64,
        /// Operator script for the simulated mini-master (see config/operator/), or
        /// `external` to run the master simulator yourself (e.g. interactively); without
        /// one the simulated operator holds still.
        #[arg(long)]
        operator: Option<std::path::PathBuf>,
    },
    /// Run the main job on the simulated lab (starting one if none is running): the seed's
    /// Figure B-14 plan with the scripted operator.
    Demo {
        /// Multiply the plan's move durations by this (never below what the joints allow).
        #[arg(long, default_value_t = demo::DEFAULT_TIME_SCALE)]
        time_scale: f64,
        /// Run on a lab whose arm is not the simulator: the demo moves the arm on its own.
        #[arg(long)]
        real_arm: bool,
        /// Another plan than Figure B-14 (one `hmctl plan make` wrote, say).
        #[arg(long)]
        plan: Option<std::path::PathBuf>,
        /// The scripted operator of the lab the demo starts (default config/operator/b14.txt).
        #[arg(long)]
        operator: Option<std::path::PathBuf>,
    },
    /// The sensor head: point, aim, range, mark spots and model parts, the master part list,
    /// model files, calibration.
    Head {
        #[command(subcommand)]
        command: head::HeadCmd,
    },
    /// Stereo autoscan (seed 4.2.3): the temporary part list of the latest scan.
    Scan {
        #[command(subcommand)]
        command: autoscan::ScanCmd,
    },
    /// The model: accept parts the autoscan found into the master part list.
    Model {
        #[command(subcommand)]
        command: autoscan::ModelCmd,
    },
}

#[derive(Subcommand)]
enum PlanCmd {
    /// The task planner's windows (seed §2.3) as a terminal wizard: writes a plan and the
    /// spec of the answers beside it.
    New,
    /// Plan from a spec (cuts on the model's parts, the tool, modes, via points; see
    /// config/plans/mockup-cuts.toml): writes a checked plan, or says why it cannot.
    Make {
        /// The spec (TOML); its `model` is relative to it.
        spec: std::path::PathBuf,
        /// The plan file to write.
        #[arg(short, long)]
        output: std::path::PathBuf,
    },
    /// Check a plan file against the arm (reach, branch, speeds); loads nothing.
    Check {
        /// The plan file (the seed's format, poses in mm and degrees).
        file: std::path::PathBuf,
        /// Accept the seed's known typos (`teleoop_assist`).
        #[arg(long)]
        legacy: bool,
    },
    /// Check and load a plan file; the loaded plan stays if this one fails.
    Load {
        /// The plan file (the seed's format, poses in mm and degrees).
        file: std::path::PathBuf,
        /// Accept the seed's known typos (`teleoop_assist`).
        #[arg(long)]
        legacy: bool,
    },
    /// The loaded plan with progress.
    Show,
    /// Open the loaded plan in $VISUAL/$EDITOR; load the result only if it passes the check.
    Edit {
        /// Accept the seed's known typos (`teleoop_assist`).
        #[arg(long)]
        legacy: bool,
    },
}

#[derive(Subcommand)]
enum AssistCmd {
    /// Define the assist and select its functions (seed 2.4). Points in mm, world frame.
    /// FUNCTIONS: planar, linear, velocity, force, or several joined by `+`.
    /// planar needs --gp --p1 --p2; linear --p1 --p2; velocity --gp --safe; force --wrench.
    Set {
        /// planar, linear, velocity, force, or several joined by `+`.
        functions: String,
        /// Goal point GP (planar, velocity), mm.
        #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["X", "Y", "Z"])]
        gp: Option<Vec<f64>>,
        /// PP1 (planar) or LP1 (linear), mm.
        #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["X", "Y", "Z"])]
        p1: Option<Vec<f64>>,
        /// PP2 (planar) or LP2 (linear), mm.
        #[arg(long, num_args = 3, allow_negative_numbers = true, value_names = ["X", "Y", "Z"])]
        p2: Option<Vec<f64>>,
        /// Velocity assist safe distance, mm.
        #[arg(long)]
        safe: Option<f64>,
        /// Scale of the constrained translations (seed 0.1).
        #[arg(long)]
        linear_scale: Option<f64>,
        /// Scale of the constrained rotations (seed 0.1).
        #[arg(long)]
        angular_scale: Option<f64>,
        /// Force assist reference wrench in the constraint frame, N and N·m.
        #[arg(long, num_args = 6, allow_negative_numbers = true,
              value_names = ["FX", "FY", "FZ", "MX", "MY", "MZ"])]
        wrench: Option<Vec<f64>>,
        /// The axes force assist scales: fx, fy, fz, mx, my, mz joined by `+`, or all (the
        /// default, as the seed: a zero reference holds that force at zero).
        #[arg(long, value_name = "AXES")]
        force_axes: Option<String>,
    },
    /// Clear the operator's assist definition (teleoperation without assist).
    Off,
    /// The operator's definition, the choice and what the assist service applies.
    Show,
}

/// The keys of a `teleop_assist` plan step, from `hmctl assist set`'s options.
fn assist_text(
    functions: &str,
    points: [(&str, &Option<Vec<f64>>); 3],
    numbers: [(&str, Option<f64>); 3],
    wrench: &Option<Vec<f64>>,
    force_axes: &Option<String>,
) -> String {
    let mut t = format!("function {functions}");
    for (key, p) in points {
        if let Some(p) = p {
            t += &format!(" {key} {} {} {}", p[0], p[1], p[2]);
        }
    }
    for (key, v) in numbers {
        if let Some(v) = v {
            t += &format!(" {key} {v}");
        }
    }
    if let Some(w) = wrench {
        t += " wrench";
        for v in w {
            t += &format!(" {v}");
        }
    }
    if let Some(axes) = force_axes {
        t += &format!(" force_axes {axes}");
    }
    t
}

/// The definition `assist set` built, checked here first: a mistake is named by the flag the
/// operator typed (`--p1`), not by a column of text the operator never wrote (issue #17:
/// "assist definition:1:51").
fn check_assist_flags(text: &str) -> anyhow::Result<()> {
    let Err(e) = hmctr_plan::parse_assist_definition(text, "assist set") else {
        return Ok(());
    };
    // The definition's keys are the plan parser's; each is an `assist set` flag.
    let is_key = |w: &str| hmctr_plan::ASSIST_KEYS.iter().any(|(k, _)| *k == w);
    let flag = |key: &str| match key {
        "function" => "FUNCTIONS".to_string(),
        key => format!("--{}", key.replace('_', "-")),
    };
    // The key whose token (or value) the error points at.
    let mut at = "function";
    let mut column = 1;
    for word in text.split(' ') {
        if column > e.column {
            break;
        }
        if is_key(word) {
            at = word;
        }
        column += word.chars().count() + 1;
    }
    // The plan parser's context word for a definition it reads as a plan step.
    let message = e.message.trim_start_matches("teleop_assist: ");
    let words: Vec<String> = message
        .split(' ')
        .map(|w| {
            let bare = w.trim_matches(|c: char| !c.is_ascii_alphanumeric() && c != '_');
            if is_key(bare) && bare != "function" {
                w.replacen(bare, &flag(bare), 1)
            } else {
                w.to_string()
            }
        })
        .collect();
    let hint = e.hint.map(|h| format!(" ({h})")).unwrap_or_default();
    Err(anyhow!(
        "assist set {}: {}{hint}",
        flag(at),
        words.join(" ")
    ))
}

/// TELEOP as the mini-master's key means it (issue #16): from IDLE manual teleoperation; in
/// AUTOEXEC an unplanned teleop episode, the plan held where it is.
fn teleop_stimulus(fsm: &str) -> Stimulus {
    if fsm == shared_types::FsmState::Autoexec.name() {
        Stimulus::Teleop
    } else {
        Stimulus::ManualTeleop
    }
}

fn main() -> ExitCode {
    // An operator never sees a Rust panic or backtrace: one line, and a request to report it.
    std::panic::set_hook(Box::new(|info| {
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        let what = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        // Output into a pipe that was closed (`hmctl up | head -1`) ends the command quietly.
        if what.contains("failed printing to stdout") {
            return;
        }
        eprintln!("hmctl: internal error ({what}{at}); please report it with the command you ran");
    }));
    let cli = Cli::parse();
    // A closed pipe ends the command quietly, as with every Unix tool (`hmctl topics | head
    // -1`): Rust ignores SIGPIPE, so printing would fail and panic. The commands that own a
    // lab or a recording keep ignoring it and stop through their own clean-up.
    if !matches!(
        cli.command,
        Cmd::Up { .. } | Cmd::Demo { .. } | Cmd::Record { .. }
    ) {
        use nix::sys::signal::{signal, SigHandler, Signal};
        // SAFETY: restoring the default disposition installs no handler code.
        let _ = unsafe { signal(Signal::SIGPIPE, SigHandler::SigDfl) };
    }
    match run(cli.command) {
        Ok(code) => code,
        // `{e}`: the message alone, as the operator has always seen it; `{e:#}` would append
        // each source error, which the messages already quote.
        Err(e) => {
            eprintln!("hmctl: {e}");
            ExitCode::FAILURE
        }
    }
}

/// Whether this lab has left anything at all in shared memory or the iceoryx2 directory.
/// A client that finds nothing has no lab to talk to, and opening a node would leave a
/// management file behind (world-writable, issue #17), so it says so and creates nothing.
fn lab_exists() -> bool {
    !hmctr_ipc::instance_files(&hmctr_ipc::instance()).is_empty()
}

fn no_lab() -> anyhow::Error {
    anyhow!(
        "no lab is running (instance {:?}): start one with `hmctl up`",
        hmctr_ipc::instance()
    )
}

/// A connection to the running lab (none: [`no_lab`]; one this user may not use: why).
fn open() -> anyhow::Result<Ipc> {
    if let Some(why) = hmctr_ipc::access_problem(&hmctr_ipc::instance()) {
        return Err(anyhow!(why));
    }
    if !lab_exists() {
        return Err(no_lab());
    }
    open_anyway()
}

/// A connection even where no lab runs (`replay` fills an empty instance).
fn open_anyway() -> anyhow::Result<Ipc> {
    Ipc::open("hmctl").map_err(|e| {
        anyhow!(hmctr_ipc::access_problem(&hmctr_ipc::instance())
            .unwrap_or_else(|| format!("cannot reach the lab: {e}")))
    })
}

fn run(cmd: Cmd) -> anyhow::Result<ExitCode> {
    match cmd {
        Cmd::Status { json } => {
            let report =
                if lab_exists() || hmctr_ipc::access_problem(&hmctr_ipc::instance()).is_some() {
                    status::gather(&open()?, Duration::from_millis(300))?
                } else {
                    status::Report::nothing()
                };
            if json {
                println!("{}", report.json()?);
            } else {
                print!("{}", report.text());
                if report.servo.is_none() {
                    println!(
                        "no servo is running in this lab (instance {:?}): start one with `hmctl up`",
                        hmctr_ipc::instance()
                    );
                }
            }
            Ok(ExitCode::from(report.exit_code()))
        }
        Cmd::Estop { reason } => {
            let ipc = open()?;
            servo::estop(&ipc, EstopAction::Stop, &reason)?;
            let s = servo::wait_state(&ipc, Duration::from_millis(500))?;
            println!(
                "e-stop {}",
                if s.estop_latched == 1 {
                    "latched"
                } else {
                    "sent (servo has not confirmed yet)"
                }
            );
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Reset => {
            let ipc = open()?;
            servo::estop(&ipc, EstopAction::Reset, "operator reset (hmctl)")?;
            let s = servo::wait_state(&ipc, Duration::from_millis(500))?;
            println!(
                "e-stop {}",
                if s.estop_latched == 1 {
                    "still latched"
                } else {
                    "clear: the arm holds until a mode is requested"
                }
            );
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Goto {
            azimuth,
            shoulder,
            elbow,
            pitch,
            yaw,
            roll,
            duration,
        } => {
            let ipc = open()?;
            servo::wait_state(&ipc, Duration::from_millis(500))?;
            let q = [azimuth, shoulder, elbow, pitch, yaw, roll].map(f64::to_radians);
            let id = shared_types::monotonic_ns();
            let timeout = Duration::from_secs_f64(duration * 3.0 + 10.0);
            let r = servo::run_segment(&ipc, id, q, duration, timeout, &mut |s| {
                println!(
                    "  {:5.1}%  q [deg] {}",
                    s.segment_progress * 100.0,
                    fmt_deg(&s.q)
                );
            })?;
            if !r.done {
                return Err(anyhow!(
                    "the move did not finish within {timeout:?} (see `hmctl status`)"
                ));
            }
            println!(
                "reached in {:.2} s, final error {:.3} deg",
                r.elapsed.as_secs_f64(),
                r.final_error_rad.to_degrees()
            );
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Topics => {
            topics::list(&open()?)?;
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Echo { topic, count, json } => {
            hmctr_runtime::signals::install()?;
            topics::echo(&open()?, &topic, count, json)?;
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Hz { topic, window } => {
            hmctr_runtime::signals::install()?;
            let ok = topics::hz(&open()?, &topic, Duration::from_secs_f64(window.max(0.1)))?;
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Watch => {
            hmctr_runtime::signals::install()?;
            let ipc = open()?;
            while !hmctr_runtime::signals::stop_requested() {
                let text = match status::gather(&ipc, Duration::from_millis(200)) {
                    Ok(r) => r.text(),
                    Err(e) => e.to_string(),
                };
                // Clear the screen and home the cursor, then redraw.
                print!("\x1b[2J\x1b[H{text}");
                if executive::show(&ipc, ControlKind::Status).is_err() {
                    println!("executive: not running");
                }
                std::thread::sleep(Duration::from_millis(500));
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Autoexec => stim(Stimulus::Autoexec),
        Cmd::Teleop => {
            let fsm = executive::status(&open()?)?.fsm;
            stim(teleop_stimulus(fsm))
        }
        Cmd::Idle => stim(Stimulus::Idle),
        Cmd::Execute => stim(Stimulus::Execute),
        Cmd::Pause => stim(Stimulus::Pause),
        Cmd::Continue => stim(Stimulus::Continue),
        Cmd::Quit => stim(Stimulus::Quit),
        Cmd::Next => stim(Stimulus::Next),
        // Without an executive to ask, the check runs here with the configured arm model,
        // as `nginx -t` does (issue #16).
        Cmd::Plan {
            command: PlanCmd::New,
        } => {
            let paths = lab::LabPaths::discover(&hmctr_ipc::instance())?;
            Ok(if wizard::run(&paths.config_dir)? {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Plan {
            command: PlanCmd::Make { spec, output },
        } => {
            let paths = lab::LabPaths::discover(&hmctr_ipc::instance())?;
            Ok(if planner::make_plan(&paths.config_dir, &spec, &output)? {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Plan {
            command: PlanCmd::Check { file, legacy },
        } if !executive::running() => {
            let paths = lab::LabPaths::discover(&hmctr_ipc::instance())?;
            let margin = planner::servo_joint_margin(&paths.config_dir)?;
            let ok = executive::check_offline(
                &paths.config_dir.join("titan2.toml"),
                margin,
                &file,
                legacy,
            )?;
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Plan { command } => {
            let ipc = open()?;
            let ok = match command {
                PlanCmd::Check { file, legacy } => executive::plan(&ipc, &file, legacy, false)?,
                PlanCmd::Load { file, legacy } => executive::plan(&ipc, &file, legacy, true)?,
                PlanCmd::Show => executive::show(&ipc, ControlKind::ShowPlan)?,
                PlanCmd::Edit { legacy } => executive::edit_plan(&ipc, legacy)?,
                PlanCmd::Make { .. } | PlanCmd::New => {
                    unreachable!("planned above, without a lab")
                }
            };
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Up {
            operator,
            time_scale,
        } => {
            let mut paths = lab::LabPaths::discover(&hmctr_ipc::instance())?;
            paths.time_scale = time_scale;
            hmctr_runtime::signals::install()?;
            let mut lab =
                lab::Lab::start(paths, operator.as_deref(), &mut |m| println!("[lab] {m}"))?;
            let ipc = open()?;
            servo::wait_state(&ipc, Duration::from_secs(10))?;
            println!(
                "[lab] up (logs in {}). Ctrl-C stops it.",
                lab.paths().run_dir.display()
            );
            if let Some(cmd) = lab.external_operator() {
                println!(
                    "[lab] the operator is yours: the mini-master reader waits for a master. In \
                     another terminal run:\n  {cmd}"
                );
            }
            while !hmctr_runtime::signals::stop_requested() {
                lab.supervise(&mut |m| println!("[lab] {m}"));
                std::thread::sleep(Duration::from_millis(100));
            }
            println!("[lab] stopping");
            lab.stop();
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Assist { command } => {
            let ipc = open()?;
            let ok = match command {
                AssistCmd::Set {
                    functions,
                    gp,
                    p1,
                    p2,
                    safe,
                    linear_scale,
                    angular_scale,
                    wrench,
                    force_axes,
                } => {
                    let text = assist_text(
                        &functions,
                        [("gp", &gp), ("p1", &p1), ("p2", &p2)],
                        [
                            ("safe", safe),
                            ("linear_scale", linear_scale),
                            ("angular_scale", angular_scale),
                        ],
                        &wrench,
                        &force_axes,
                    );
                    check_assist_flags(&text)?;
                    executive::define_assist(&ipc, &text)?
                }
                AssistCmd::Off => executive::define_assist(&ipc, "")?,
                AssistCmd::Show => executive::show(&ipc, ControlKind::ShowAssist)?,
            };
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Record {
            file,
            duration,
            stereo,
        } => {
            hmctr_runtime::signals::install()?;
            let d = duration.map(|s| Duration::from_secs_f64(s.max(0.0)));
            record::record(&open()?, &file, d, stereo)?;
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Replay { file, speed } => {
            if !(speed > 0.0 && speed.is_finite()) {
                return Err(anyhow!("--speed {speed}: must be a positive number"));
            }
            hmctr_runtime::signals::install()?;
            record::replay(&open_anyway()?, &file, speed)?;
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Plot { file, out } => {
            let plotted = plot::plot(&file, &out)?;
            for p in &plotted.written {
                println!("wrote {}", p.display());
            }
            for n in &plotted.notes {
                println!("note: {n}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Demo {
            time_scale,
            real_arm,
            plan,
            operator,
        } => {
            // No lab yet is fine: the demo starts one.
            let choice = demo::Choice {
                plan: plan.map(from_cwd),
                operator: operator.map(from_cwd),
            };
            let ok = demo::run(&open_anyway()?, time_scale, real_arm, &choice)?;
            Ok(if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Cmd::Head { command } => Ok(if head::run(&open()?, command)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }),
        Cmd::Scan { command } => Ok(if autoscan::scan(&open()?, command)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }),
        Cmd::Model { command } => Ok(if autoscan::model(&open()?, command)? {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        }),
    }
}

fn fmt_deg(q: &[f64]) -> String {
    q.iter()
        .map(|x| format!("{:7.2}", x.to_degrees()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `p` made absolute against the working directory (the lab's processes run elsewhere).
fn from_cwd(p: std::path::PathBuf) -> std::path::PathBuf {
    if p.is_absolute() {
        p
    } else {
        std::env::current_dir().map(|d| d.join(&p)).unwrap_or(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Issue #17: `hmctl help` listed `teleop`, `idle`, … with no description, and `plan load
    /// --legacy` had none. Every command, argument and option says what it is.
    #[test]
    fn every_command_and_argument_has_a_description() {
        fn walk(c: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for sub in c.get_subcommands() {
                let here = format!("{path} {}", sub.get_name());
                if sub.get_about().is_none() {
                    missing.push(here.clone());
                }
                for a in sub.get_arguments() {
                    let builtin = matches!(a.get_id().as_str(), "help" | "version");
                    if !builtin && a.get_help().is_none() && a.get_long_help().is_none() {
                        missing.push(format!("{here} <{}>", a.get_id()));
                    }
                }
                walk(sub, &here, missing);
            }
        }
        let mut missing = Vec::new();
        walk(&Cli::command(), "hmctl", &mut missing);
        assert!(missing.is_empty(), "without a description: {missing:#?}");
    }

    #[test]
    fn teleop_in_autoexec_asks_for_an_unplanned_episode() {
        assert_eq!(teleop_stimulus("Autoexec"), Stimulus::Teleop);
        assert_eq!(teleop_stimulus("Idle"), Stimulus::ManualTeleop);
    }

    /// Issue #17: an error in `assist set`'s own flags pointed at "assist definition:1:51".
    #[test]
    fn assist_flag_errors_name_the_flag() {
        let text = |p1: Option<Vec<f64>>, safe: Option<f64>| {
            assist_text(
                "planar",
                [
                    ("gp", &Some(vec![1.0, 2.0, 3.0])),
                    ("p1", &p1),
                    ("p2", &Some(vec![4.0, 5.0, 6.0])),
                ],
                [
                    ("safe", safe),
                    ("linear_scale", None),
                    ("angular_scale", None),
                ],
                &None,
                &None,
            )
        };
        let e = check_assist_flags(&text(None, None))
            .unwrap_err()
            .to_string();
        assert!(e.contains("--p1") && !e.contains(":1:"), "{e}");
        let e = check_assist_flags("function velocity gp 1 2 3 safe -5")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "assist set --safe: velocity: --safe distance must be > 0"
        );
        let e = check_assist_flags("function planar gp 1 2 3 p1 1 2 9 p2 4 5 6 linear_scale 7")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "assist set --linear-scale: --linear-scale must be in (0, 1]"
        );
        let e = check_assist_flags("function force wrench 0 0 -20 0 0 0 force_axes fz+mq")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("assist set --force-axes: unknown force axis \"mq\""),
            "{e}"
        );
        assert!(check_assist_flags(&text(Some(vec![1.0, 2.0, 9.0]), None)).is_ok());
    }

    #[test]
    fn goto_names_its_six_joints_once() {
        let usage = Cli::command()
            .find_subcommand_mut("goto")
            .unwrap()
            .render_usage()
            .to_string();
        assert!(
            usage.contains("<AZIMUTH> <SHOULDER> <ELBOW> <PITCH> <YAW> <ROLL>")
                && !usage.contains("..."),
            "{usage}"
        );
    }
}
