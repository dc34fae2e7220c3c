//! hmctr-assist: wires iceoryx2 and the assist service loop.

fn main() {
    hmctr_ipc::shutdown::init_logging();
    if let Err(e) = run() {
        tracing::error!("{e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    hmctr_ipc::shutdown::install().map_err(|e| format!("signal handlers: {e}"))?;
    let ipc = hmctr_ipc::Ipc::open("hmctr_assist").map_err(|e| e.to_string())?;
    let mut service = hmctr_assist_service::AssistService::new(&ipc).map_err(|e| e.to_string())?;
    tracing::info!("assist service running");
    service.run();
    tracing::info!(
        published = service.published,
        withheld = service.withheld,
        "assist service stopped"
    );
    Ok(())
}
