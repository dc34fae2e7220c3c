//! The simulated lab of `config/lab.toml`: each member a real process, started in the file's
//! order and supervised with the units' policy (a crashed process is started again after the
//! file's restart delay).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

/// Where a lab's binaries, config and runtime files are.
#[derive(Debug, Clone)]
pub struct LabPaths {
    pub bin_dir: PathBuf,
    pub config_dir: PathBuf,
    pub run_dir: PathBuf,
    pub instance: String,
    /// Multiplies every plan move's duration (the executive's `--time-scale`).
    pub time_scale: f64,
}

impl LabPaths {
    /// Binaries beside this executable; config from `HMCTR_CONFIG_DIR`, `./config` or
    /// `/etc/hmctr`; runtime files under `/tmp/hmctr-<instance>`.
    pub fn discover(instance: &str) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().map_err(|e| anyhow!("cannot find hmctl itself: {e}"))?;
        let bin_dir = exe.parent().unwrap_or(Path::new(".")).to_path_buf();
        let config_dir = std::env::var_os("HMCTR_CONFIG_DIR")
            .map(PathBuf::from)
            .or_else(|| Some(PathBuf::from("config")).filter(|p| p.join("servo.toml").exists()))
            .or_else(|| Some(PathBuf::from("/etc/hmctr")).filter(|p| p.join("servo.toml").exists()))
            .ok_or_else(|| anyhow!("no configuration found: set HMCTR_CONFIG_DIR, or run from the repository (./config), or install to /etc/hmctr"))?;
        let name = if instance.is_empty() { "lab" } else { instance };
        let run_dir = std::env::temp_dir().join(format!("hmctr-{name}"));
        Ok(Self {
            bin_dir,
            config_dir,
            run_dir,
            instance: instance.to_string(),
            time_scale: 1.0,
        })
    }

    fn bin(&self, name: &str) -> PathBuf {
        self.bin_dir.join(name)
    }
}

/// One supervised process.
struct Running {
    member: hmctr_lab::Member,
    args: Vec<String>,
    child: Option<Child>,
    restarts: u32,
    died_at: Option<Instant>,
}

/// A running lab.
pub struct Lab {
    paths: LabPaths,
    restart_delay: Duration,
    members: Vec<Running>,
    /// With an external operator: the command that plays it, interactively, for this lab.
    external_operator: Option<String>,
}

impl Lab {
    /// Starts the members of the lab file (`config/lab.toml`) in its order, each once the one
    /// before is up; returns once all are started. `operator` is a script for the simulated
    /// mini-master (without one it holds still), or `external`: the simulated operator is left
    /// out, and the reader waits for one (e.g. an interactive `hmctr-sim minimaster` in another
    /// terminal) on the lab's link path.
    pub fn start(
        paths: LabPaths,
        operator: Option<&Path>,
        progress: &mut dyn FnMut(&str),
    ) -> anyhow::Result<Self> {
        std::fs::create_dir_all(&paths.run_dir)
            .map_err(|e| anyhow!("{}: {e}", paths.run_dir.display()))?;
        let file = hmctr_lab::Lab::load(&paths.config_dir.join(hmctr_lab::LAB_FILE))?;
        let places = hmctr_lab::Places {
            config_dir: paths.config_dir.clone(),
            run_dir: paths.run_dir.clone(),
            time_scale: paths.time_scale,
        };
        let external = operator.is_some_and(|o| o == Path::new("external"));
        // The member left out for an external operator, as the command that stands in for it:
        // this lab's own paths (its instance's run directory), interactive.
        let external_operator = file
            .members
            .iter()
            .find(|m| external && !m.wanted(true))
            .map(|m| {
                std::iter::once(paths.bin(&m.binary).display().to_string())
                    .chain(m.lab_argv(&places))
                    .chain(["--interactive".to_string()])
                    .map(|a| shell_word(&a))
                    .collect::<Vec<_>>()
                    .join(" ")
            });
        let members = file
            .members
            .into_iter()
            .filter(|m| m.wanted(external))
            .map(|member| {
                let mut args = member.lab_argv(&places);
                if let Some(script) = operator.filter(|_| member.operator && !external) {
                    args.extend(["--script".into(), script.display().to_string()]);
                }
                Running {
                    member,
                    args,
                    child: None,
                    restarts: 0,
                    died_at: None,
                }
            })
            .collect();
        let mut lab = Lab {
            paths,
            restart_delay: file.restart_delay,
            members,
            external_operator,
        };
        for i in 0..lab.members.len() {
            progress(&format!("starting {}", lab.members[i].member.name));
            lab.spawn(i)?;
        }
        Ok(lab)
    }

    pub fn paths(&self) -> &LabPaths {
        &self.paths
    }

    /// The command an external operator runs for this lab (`hmctl up --operator external`).
    pub fn external_operator(&self) -> Option<&str> {
        self.external_operator.as_deref()
    }

    fn spawn(&mut self, i: usize) -> anyhow::Result<()> {
        let log = self.paths.run_dir.join(self.members[i].member.log_name());
        let m = &mut self.members[i];
        let bin = self.paths.bin(&m.member.binary);
        let log_file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .map_err(|e| anyhow!("{}: {e}", log.display()))?;
        let mut cmd = Command::new(&bin);
        // A lab lives as long as its hmctl: however hmctl ends (Ctrl-C, SIGKILL, a panic),
        // the kernel sends each member SIGTERM, so no lab is left running on its own.
        // Its CPUs and nice value are its unit's (lab.toml `limits`): perception stays off the
        // servo's CPU in the simulated lab too.
        let limits = m.member.limits.clone();
        // SAFETY: prctl, sched_setaffinity and setpriority are async-signal-safe and allocate
        // nothing, and nothing else runs between fork and exec.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || {
                nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from)?;
                limits.apply()
            });
        }
        cmd.args(&m.args)
            .env(hmctr_ipc::INSTANCE_ENV, &self.paths.instance)
            .stdin(Stdio::null())
            .stderr(log_file)
            .stdout(if m.member.ready.is_some() {
                Stdio::piped()
            } else {
                Stdio::null()
            });
        let mut child = cmd
            .spawn()
            .map_err(|e| anyhow!("cannot start {}: {e} ({})", m.member.name, bin.display()))?;
        if let Some(ready) = &m.member.ready {
            use std::io::BufRead;
            let out = child.stdout.take().expect("piped");
            let mut line = String::new();
            std::io::BufReader::new(out)
                .read_line(&mut line)
                .map_err(|e| anyhow!("{}: {e}", m.member.name))?;
            if !line.starts_with(ready.as_str()) {
                let _ = child.kill();
                let _ = child.wait();
                return Err(anyhow!(
                    "{} did not start (see {})",
                    m.member.name,
                    log.display()
                ));
            }
        }
        m.child = Some(child);
        m.died_at = None;
        Ok(())
    }

    /// Restarts members that exited, the lab file's delay after they did (the units'
    /// RestartSec).
    pub fn supervise(&mut self, progress: &mut dyn FnMut(&str)) {
        let delay = self.restart_delay;
        for i in 0..self.members.len() {
            let m = &mut self.members[i];
            if let Some(child) = &mut m.child {
                if let Ok(Some(status)) = child.try_wait() {
                    progress(&format!(
                        "{} exited ({status}); restarting in {} s",
                        m.member.name,
                        delay.as_secs_f64()
                    ));
                    m.child = None;
                    m.died_at = Some(Instant::now());
                }
            }
            if m.child.is_none() && m.died_at.is_some_and(|t| t.elapsed() >= delay) {
                m.restarts += 1;
                let name = m.member.name.clone();
                match self.spawn(i) {
                    Ok(()) => progress(&format!("{name} restarted")),
                    Err(e) => progress(&e.to_string()),
                }
            }
        }
    }

    /// Stops everything: services first, simulators last, SIGTERM then SIGKILL.
    pub fn stop(&mut self) {
        for m in self.members.iter_mut().rev() {
            if let Some(mut child) = m.child.take() {
                let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
                let deadline = Instant::now() + Duration::from_secs(3);
                while Instant::now() < deadline {
                    if let Ok(Some(_)) = child.try_wait() {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                let _ = child.kill();
                let _ = child.wait();
            }
        }
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        self.stop();
    }
}

/// `a` as one shell word (quoted when it holds anything but plain path characters).
fn shell_word(a: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "/._-+=:,".contains(c);
    if !a.is_empty() && a.chars().all(plain) {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}

/// Whether a simulator answers on its control socket `socket` (a datagram socket; `status`).
pub fn sim_answers(socket: &Path) -> bool {
    use std::os::unix::net::UnixDatagram;
    let me = std::env::temp_dir().join(format!("hmctl-probe-{}", std::process::id()));
    let _ = std::fs::remove_file(&me);
    let Ok(sock) = UnixDatagram::bind(&me) else {
        return false;
    };
    let answered = sock
        .set_read_timeout(Some(Duration::from_millis(500)))
        .is_ok()
        && sock.send_to(b"status", socket).is_ok()
        && sock.recv(&mut [0u8; 4096]).is_ok_and(|n| n > 0);
    let _ = std::fs::remove_file(&me);
    answered
}
