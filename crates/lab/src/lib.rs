//! The lab, described once (`config/lab.toml`): its processes in start order, each with its
//! binary, its own arguments, the arguments only the simulated lab adds, how it says it is
//! up, and the systemd unit that runs it on a lab host. `hmctl up`, the cross-process tests
//! and the unit check read this, so the lab a test starts is the lab an operator starts.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

/// The file's name in a config directory.
pub const LAB_FILE: &str = "lab.toml";

/// Where deployed binaries and config live (what a unit's `ExecStart` names).
pub const DEPLOYED_BIN_DIR: &str = "/usr/local/bin";

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct LabToml {
    restart_delay_s: f64,
    member: Vec<Member>,
}

/// The whole lab.
#[derive(Debug, Clone)]
pub struct Lab {
    /// A process that exits is started again after this long.
    pub restart_delay: Duration,
    /// In start order; stopped in reverse.
    pub members: Vec<Member>,
}

/// One process of the lab.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Member {
    /// How the lab names it (logs, status): `hmctr-servo`, `hmctr-sim titan`.
    pub name: String,
    /// The executable's file name.
    pub binary: String,
    /// Its own arguments (also a deployed unit's).
    #[serde(default)]
    pub args: Vec<String>,
    /// Added in the simulated lab only.
    #[serde(default)]
    pub lab_args: Vec<String>,
    /// A stdout line starting with this means "up".
    #[serde(default)]
    pub ready: Option<String>,
    /// Hardware stand-in, never deployed.
    #[serde(default)]
    pub simulator: bool,
    /// The simulated operator (left out for an external one; a script is appended).
    #[serde(default)]
    pub operator: bool,
    /// The systemd unit running it on a lab host.
    #[serde(default)]
    pub unit: Option<String>,
    /// Where it may run and how nice it is: what its unit says (`CPUAffinity=`, `Nice=`),
    /// applied by the simulated lab too, so perception stays off the servo's CPU there as well.
    #[serde(default)]
    pub limits: Limits,
}

/// The scheduling bounds of a member.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// The CPUs it may run on (empty: any).
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// Its nice value (0: the default).
    #[serde(default)]
    pub nice: i32,
    /// The memory it may take, MiB (its unit's `MemoryMax=`; none: no cap). The simulated lab
    /// caps the process's private writable memory (RLIMIT_DATA): an allocation beyond it is
    /// refused and the process ends, as the OOM killer ends it inside its unit's cgroup.
    #[serde(default)]
    pub memory_mb: Option<u64>,
}

impl Limits {
    /// Applies the bounds to the calling process. Only syscalls, no allocation: safe between
    /// fork and exec (`Command::pre_exec`).
    pub fn apply(&self) -> std::io::Result<()> {
        if !self.cpus.is_empty() {
            let mut set = nix::sched::CpuSet::new();
            for &c in &self.cpus {
                set.set(c).map_err(std::io::Error::from)?;
            }
            nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set)
                .map_err(std::io::Error::from)?;
        }
        if self.nice != 0 {
            // SAFETY: a plain syscall on the calling process.
            if unsafe { nix::libc::setpriority(nix::libc::PRIO_PROCESS, 0, self.nice) } != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        if let Some(mb) = self.memory_mb {
            let bytes = (mb << 20) as nix::libc::rlim_t;
            let limit = nix::libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            // SAFETY: a plain syscall on the calling process with a valid struct.
            if unsafe { nix::libc::setrlimit(nix::libc::RLIMIT_DATA, &limit) } != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(())
    }
}

/// What the placeholders of the arguments stand for in one lab.
#[derive(Debug, Clone)]
pub struct Places {
    /// `{config}`.
    pub config_dir: PathBuf,
    /// `{run}`.
    pub run_dir: PathBuf,
    /// `{time_scale}`.
    pub time_scale: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum LabError {
    #[error(transparent)]
    File(#[from] hmctr_runtime::config::ConfigError),
    #[error("{file}: member {member:?}: {problem}")]
    Member {
        file: String,
        member: String,
        problem: String,
    },
    #[error("{file}: {problem}")]
    Lab { file: String, problem: String },
}

const PLACEHOLDERS: [&str; 3] = ["{config}", "{run}", "{time_scale}"];

impl Lab {
    /// Reads and checks `path`.
    pub fn load(path: &Path) -> Result<Self, LabError> {
        let raw: LabToml = hmctr_runtime::config::load_toml(path)?;
        let file = path.display().to_string();
        if !(raw.restart_delay_s.is_finite() && raw.restart_delay_s >= 0.0) {
            return Err(LabError::Lab {
                file,
                problem: format!(
                    "restart_delay_s must be ≥ 0 seconds, got {}",
                    raw.restart_delay_s
                ),
            });
        }
        for (i, m) in raw.member.iter().enumerate() {
            let fail = |problem: String| LabError::Member {
                file: file.clone(),
                member: m.name.clone(),
                problem,
            };
            if raw.member[..i].iter().any(|o| o.name == m.name) {
                return Err(fail("named twice".into()));
            }
            if m.binary.is_empty() || m.binary.contains('/') {
                return Err(fail(format!(
                    "binary must be a file name, got {:?}",
                    m.binary
                )));
            }
            for (field, args) in [("args", &m.args), ("lab_args", &m.lab_args)] {
                for (k, a) in args.iter().enumerate() {
                    if let Some(p) = unknown_placeholder(a) {
                        return Err(fail(format!(
                            "{field}[{k}]: unknown placeholder {p} (known: {})",
                            PLACEHOLDERS.join(" ")
                        )));
                    }
                }
            }
            if m.simulator && m.unit.is_some() {
                return Err(fail("a simulator is never deployed: no unit".into()));
            }
        }
        Ok(Self {
            restart_delay: Duration::from_secs_f64(raw.restart_delay_s),
            members: raw.member,
        })
    }

    /// The member named `name`.
    pub fn member(&self, name: &str) -> Option<&Member> {
        self.members.iter().find(|m| m.name == name)
    }
}

/// The first `{…}` in `arg` that is not a known placeholder.
fn unknown_placeholder(arg: &str) -> Option<String> {
    let mut rest = arg;
    while let Some(start) = rest.find('{') {
        let end = rest[start..]
            .find('}')
            .map_or(rest.len(), |e| start + e + 1);
        let p = &rest[start..end];
        if !PLACEHOLDERS.contains(&p) {
            return Some(p.to_string());
        }
        rest = &rest[end..];
    }
    None
}

fn expand(arg: &str, config_dir: &Path, places: Option<&Places>) -> String {
    let a = arg.replace("{config}", &config_dir.display().to_string());
    match places {
        Some(p) => a
            .replace("{run}", &p.run_dir.display().to_string())
            .replace("{time_scale}", &p.time_scale.to_string()),
        None => a,
    }
}

impl Member {
    /// The arguments in the simulated lab (`args` then `lab_args`, placeholders filled in).
    pub fn lab_argv(&self, places: &Places) -> Vec<String> {
        self.args
            .iter()
            .chain(&self.lab_args)
            .map(|a| expand(a, &places.config_dir, Some(places)))
            .collect()
    }

    /// A deployed unit's command line: the installed binary and its own arguments with the
    /// installed config directory.
    pub fn exec_start(&self) -> String {
        let config = Path::new(hmctr_runtime::SYSTEM_CONFIG_DIR);
        std::iter::once(format!("{DEPLOYED_BIN_DIR}/{}", self.binary))
            .chain(self.args.iter().map(|a| expand(a, config, None)))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Whether this member must run: an external operator replaces the simulated one.
    pub fn wanted(&self, external_operator: bool) -> bool {
        !(self.operator && external_operator)
    }

    /// The file its stderr goes to in a run directory.
    pub fn log_name(&self) -> String {
        format!("{}.log", self.name.replace(' ', "-"))
    }
}

/// The value of `key=` in a unit file's `[Service]` section (the last one wins, as systemd
/// reads it).
pub fn unit_value<'a>(unit: &'a str, key: &str) -> Option<&'a str> {
    unit_values(unit, key).pop()
}

/// Every value of `key=` in a unit file's `[Service]` section, in order: the keys a unit may
/// give more than once (`DeviceAllow=`, `SystemCallFilter=`).
pub fn unit_values<'a>(unit: &'a str, key: &str) -> Vec<&'a str> {
    let mut section = "";
    let mut found = Vec::new();
    for line in unit.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line;
        } else if section == "[Service]" {
            if let Some(v) = line.strip_prefix(key).and_then(|r| r.strip_prefix('=')) {
                found.push(v.trim());
            }
        }
    }
    found
}

/// Where a unit file disagrees with the lab's member: its `ExecStart` and its restart delay.
pub fn unit_disagreements(lab: &Lab, member: &Member, unit: &str) -> Vec<String> {
    let mut out = Vec::new();
    let want = member.exec_start();
    match unit_value(unit, "ExecStart") {
        Some(have) if have == want => {}
        have => out.push(format!("ExecStart is {have:?}, the lab file says {want:?}")),
    }
    let cpus: Vec<usize> = unit_value(unit, "CPUAffinity")
        .map(|v| {
            v.split_whitespace()
                .filter_map(|c| c.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    if cpus != member.limits.cpus {
        out.push(format!(
            "CPUAffinity is {:?}, the lab file says cpus = {:?}",
            unit_value(unit, "CPUAffinity"),
            member.limits.cpus
        ));
    }
    let nice = unit_value(unit, "Nice").map_or(Some(0), |v| v.parse::<i32>().ok());
    if nice != Some(member.limits.nice) {
        out.push(format!(
            "Nice is {:?}, the lab file says nice = {}",
            unit_value(unit, "Nice"),
            member.limits.nice
        ));
    }
    let memory = unit_value(unit, "MemoryMax").map(memory_mb);
    if memory.clone().transpose() != Ok(member.limits.memory_mb) {
        out.push(format!(
            "MemoryMax is {:?}, the lab file says memory_mb = {:?}",
            unit_value(unit, "MemoryMax"),
            member.limits.memory_mb
        ));
    }
    let delay =
        unit_value(unit, "RestartSec").and_then(|v| v.trim_end_matches('s').parse::<f64>().ok());
    if delay != Some(lab.restart_delay.as_secs_f64()) {
        out.push(format!(
            "RestartSec is {:?}, the lab file says {} s",
            unit_value(unit, "RestartSec"),
            lab.restart_delay.as_secs_f64()
        ));
    }
    out
}

/// A unit's `MemoryMax=` in MiB (`1G`, `512M`, bytes without a suffix).
fn memory_mb(value: &str) -> Result<u64, String> {
    let v = value.trim();
    let (digits, shift) = match v.chars().last() {
        Some('K') => (&v[..v.len() - 1], 10),
        Some('M') => (&v[..v.len() - 1], 20),
        Some('G') => (&v[..v.len() - 1], 30),
        Some('T') => (&v[..v.len() - 1], 40),
        _ => (v, 0),
    };
    digits
        .parse::<u64>()
        .map(|n| (n << shift) >> 20)
        .map_err(|_| format!("MemoryMax={value} is not a size"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(text: &str) -> PathBuf {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("hmctr-lab-{}-{n}.toml", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    fn load_err(text: &str) -> String {
        let p = write(text);
        let e = Lab::load(&p).unwrap_err().to_string();
        std::fs::remove_file(&p).unwrap();
        e
    }

    #[test]
    fn placeholders_expand_for_the_lab_and_for_a_unit() {
        let p = write(
            "restart_delay_s = 1\n[[member]]\nname = \"x\"\nbinary = \"hmctr-x\"\n\
             args = [\"--config\", \"{config}/x.toml\"]\n\
             lab_args = [\"--device\", \"{run}/x.tty\", \"--time-scale\", \"{time_scale}\"]\n",
        );
        let lab = Lab::load(&p).unwrap();
        std::fs::remove_file(&p).unwrap();
        let m = lab.member("x").unwrap();
        let places = Places {
            config_dir: "cfg".into(),
            run_dir: "/tmp/r".into(),
            time_scale: 0.05,
        };
        assert_eq!(
            m.lab_argv(&places),
            [
                "--config",
                "cfg/x.toml",
                "--device",
                "/tmp/r/x.tty",
                "--time-scale",
                "0.05"
            ]
        );
        assert_eq!(
            m.exec_start(),
            "/usr/local/bin/hmctr-x --config /etc/hmctr/x.toml"
        );
    }

    #[test]
    fn a_bad_lab_file_names_the_member_and_the_field() {
        let e = load_err(
            "restart_delay_s = 1\n[[member]]\nname = \"x\"\nbinary = \"b\"\nargs = [\"{cfg}/a\"]\n",
        );
        assert!(
            e.contains("\"x\"") && e.contains("args[0]") && e.contains("{cfg}"),
            "{e}"
        );
        let e = load_err("restart_delay_s = 1\n[[member]]\nname = \"x\"\nbinray = \"b\"\n");
        assert!(e.contains("binray") && e.contains("line"), "{e}");
        let e = load_err(
            "restart_delay_s = 1\n[[member]]\nname = \"x\"\nbinary = \"b\"\n[[member]]\nname = \"x\"\nbinary = \"c\"\n",
        );
        assert!(e.contains("named twice"), "{e}");
        let e = load_err("restart_delay_s = -1\nmember = []\n");
        assert!(e.contains("restart_delay_s"), "{e}");
    }

    #[test]
    fn unit_values_come_from_the_service_section() {
        let unit =
            "[Unit]\nExecStart=/no\n[Service]\nExecStart=/usr/local/bin/a --b\nRestartSec=1s\n";
        assert_eq!(unit_value(unit, "ExecStart"), Some("/usr/local/bin/a --b"));
        assert_eq!(unit_value(unit, "RestartSec"), Some("1s"));
        assert_eq!(unit_value(unit, "Restart"), None);
        let unit = "[Service]\nDeviceAllow=/dev/a rw\nDevicePolicy=closed\nDeviceAllow=/dev/b r\n";
        assert_eq!(unit_values(unit, "DeviceAllow"), ["/dev/a rw", "/dev/b r"]);
        assert_eq!(unit_value(unit, "DeviceAllow"), Some("/dev/b r"));
        assert!(unit_values(unit, "Device").is_empty());
    }

    #[test]
    fn a_units_memory_cap_reads_in_mib() {
        assert_eq!(memory_mb("1G"), Ok(1024));
        assert_eq!(memory_mb("512M"), Ok(512));
        assert_eq!(memory_mb("2097152"), Ok(2));
        assert!(memory_mb("lots").unwrap_err().contains("MemoryMax=lots"));
    }

    /// The cap the lab applies is the kernel's: an allocation beyond it is refused (the same
    /// child without the cap takes it).
    #[test]
    fn the_memory_cap_refuses_an_allocation_beyond_it() {
        let run = |memory_mb: Option<u64>| {
            use std::os::unix::process::CommandExt;
            let limits = Limits {
                memory_mb,
                ..Limits::default()
            };
            let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
            cmd.args(["--exact", "tests::allocate_512_mib_if_asked"])
                .env("HMCTR_LAB_TEST_ALLOCATE", "1");
            // SAFETY: `apply` makes only syscalls (see its doc).
            unsafe { cmd.pre_exec(move || limits.apply()) };
            cmd.output().unwrap().status
        };
        assert!(run(None).success());
        assert!(!run(Some(256)).success());
    }

    /// Run by the test above in a child: takes 512 MiB of private writable memory.
    #[test]
    fn allocate_512_mib_if_asked() {
        if std::env::var_os("HMCTR_LAB_TEST_ALLOCATE").is_some() {
            let v = vec![1u8; 512 << 20];
            assert_eq!(v[v.len() - 1], 1);
        }
    }
}
