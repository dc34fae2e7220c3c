//! What every HMCTR process repeats, once: its command line ([`ConfigArg`]), logging
//! ([`logging`], one `HMCTR_LOG` for all), SIGTERM/SIGINT/SIGHUP as a flag ([`signals`]),
//! systemd's notify protocol and watchdog ([`notify`]), real-time setup ([`rt`]), the pool
//! allocator that keeps a real-time thread off the system allocator ([`rt_alloc`]),
//! crash-safe files ([`fs`]) and, for the isolation tests, faults injected on request
//! ([`fault`]).
//!
//! A service's `main` is then `hmctr_runtime::main(|_| "info", run)`, with `run` reading the
//! config, opening IPC, building the service and running it.

use std::path::PathBuf;
use std::process::ExitCode;

pub mod alloc_count;
pub mod config;
pub mod fault;
pub mod fs;
pub mod logging;
pub mod notify;
pub mod rt;
pub mod rt_alloc;
pub mod signals;

pub use fs::write_atomic;

/// Where deployed config lives (scripts/install.sh copies `config/` there).
pub const SYSTEM_CONFIG_DIR: &str = "/etc/hmctr";

/// `--config FILE`, flattened into each service's arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArg {
    /// Config file (TOML). Default: the service's file in ./config, else in /etc/hmctr.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl ConfigArg {
    /// The file given, or `file_name` in `./config` (a repository checkout), or in
    /// `/etc/hmctr` (an installed host).
    pub fn path(&self, file_name: &str) -> PathBuf {
        self.config.clone().unwrap_or_else(|| {
            let local = PathBuf::from("config").join(file_name);
            if local.exists() {
                local
            } else {
                PathBuf::from(SYSTEM_CONFIG_DIR).join(file_name)
            }
        })
    }
}

/// Runs a process: parses `A` (clap: `--help`, and a usage error exits 2), starts logging
/// with `default_log(&args)` as the filter unless `HMCTR_LOG` says otherwise, installs the
/// stop signals, starts any fault the environment injects into this binary ([`fault`]), then
/// calls `run`. An error is logged as one line with its causes and exits 1.
pub fn main<A: clap::Parser>(
    default_log: impl FnOnce(&A) -> &'static str,
    run: impl FnOnce(A) -> anyhow::Result<()>,
) -> ExitCode {
    let args = A::parse();
    logging::init(default_log(&args));
    if let Err(e) = signals::install() {
        tracing::error!("cannot install signal handlers: {e}");
        return ExitCode::FAILURE;
    }
    let binary = std::env::args_os()
        .next()
        .map(PathBuf::from)
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_default();
    if let Err(e) = fault::inject_from_env(&binary) {
        tracing::error!("{e}");
        return ExitCode::FAILURE;
    }
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}
