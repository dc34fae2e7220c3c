//! Logs to stderr, filtered by one variable for every process, `HMCTR_LOG` (tracing's
//! `EnvFilter` syntax, e.g. `debug` or `info,hmctr_servo=debug`); coloured only on a terminal.
//! iceoryx2 logs through `tracing` too, so its messages arrive here.

/// The variable that sets the log filter of every HMCTR process.
pub const LOG_ENV: &str = "HMCTR_LOG";

/// Installs the subscriber; `default` is the filter when `HMCTR_LOG` is unset or invalid.
/// A second call is a no-op (tests).
pub fn init(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_env(LOG_ENV)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}
