//! `hmctr-estop-latency`: the e-stop latency at the wire (issue #13) in a running lab
//! (`HMCTR_INSTANCE`): from an e-stop request's publish to the Titan II simulator's read of
//! the first setpoint frame carrying BRAKE, over TRIALS e-stops, each reset before the next.
//! Prints the count, p50/p99/max and the trial rate; exits 1 if a trial timed out or the lab
//! failed. `scripts/bench-estop.sh` runs it with and without a CPU storm. The trials:
//! tests/estop_latency.rs.

#[path = "../estop_latency.rs"]
#[allow(dead_code)] // the tests' `run_while`
mod estop_latency;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use hmctr_ipc::Ipc;

#[derive(Parser)]
#[command(about = "E-stop latency at the wire: request publish to the first braking frame")]
struct Args {
    /// How many e-stops.
    #[arg(default_value_t = 1000)]
    trials: usize,
    /// The Titan II simulator's control socket (default: titan.ctl in the lab's run
    /// directory, /tmp/hmctr-<instance>, as `hmctl up` makes it).
    #[arg(long)]
    control: Option<PathBuf>,
    /// Bound on each wait: for the braking frame, for the reset to clear.
    #[arg(long, default_value_t = 1000)]
    timeout_ms: u64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match measure(&args) {
        Ok(0) => ExitCode::SUCCESS,
        // Some trial timed out (the line printed says how many).
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("hmctr-estop-latency: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Runs the trials and prints the result; returns how many timed out.
fn measure(args: &Args) -> anyhow::Result<usize> {
    let ipc = Ipc::open("hmctr_estop_latency")?;
    let control = args.control.clone().unwrap_or_else(|| {
        let lab = match ipc.instance() {
            "" => "lab",
            name => name,
        };
        std::env::temp_dir()
            .join(format!("hmctr-{lab}"))
            .join("titan.ctl")
    });
    let timeout = Duration::from_millis(args.timeout_ms);
    let mut bench = estop_latency::EstopBench::new(&ipc, &control, timeout)?;
    let run = bench.run(args.trials)?;
    println!("e-stop latency at the wire: {run}");
    Ok(run.timeouts)
}
