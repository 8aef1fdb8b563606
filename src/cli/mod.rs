//! The `forcegate` commands: each has its clap `Args` struct and its `run` in its own
//! file; flags several commands share (`--set`, the serve overrides, the sensor
//! calibration, logging) are declared once in [`flags`] and flattened. `main.rs`
//! only parses and dispatches.
//!
//! To add a flag to a command, add a field to its `Args` struct; to add one to every
//! command that shares a group (e.g. a serve override, which `check-config` must see
//! too), add it to the group in [`flags`].

pub mod analyze;
pub mod check_config;
pub mod demo;
pub mod experiment;
pub mod flags;
pub mod identify;
pub mod identify_payload;
pub mod mock_krc;
pub mod report;
pub mod sensor;
pub mod serve;
pub mod serve_report;
pub mod sim;

use anyhow::{Context, Result};
use forcegate::platform::shutdown::Shutdown;

/// The process's shutdown token, stopped by SIGINT, SIGTERM and SIGHUP (a
/// closed terminal stops cleanly too).
pub fn stop_on_signals() -> Result<Shutdown> {
    Shutdown::on_signals().context("installing signal handler")
}

/// Whether the pre-flight analysis (`forcegate analyze`; the validation path
/// refuses to serve an unstable law) finds `cfg`'s force law stable on its
/// `[cell]`. No force law (or a script) is stable.
pub fn preflight_stable(cfg: &forcegate::config::GatewayConfig) -> bool {
    let force_law = cfg.control.law != forcegate::control::LawKind::None && cfg.script.is_empty();
    !force_law
        || forcegate::analysis::report::analyze(&cfg.control, &cfg.cell)
            .is_ok_and(|p| p.stable_discrete)
}

/// Starts the live view (`--live`) on `addr`, with the start-up line.
pub fn start_live(
    addr: Option<std::net::SocketAddr>,
) -> Result<Option<forcegate::record::LiveServer>> {
    let Some(addr) = addr else { return Ok(None) };
    let server = forcegate::record::LiveServer::start(addr)?;
    tracing::info!(
        "live view on ws://{} (Foxglove: Open connection → Foxglove WebSocket; read-only)",
        server.local_addr()
    );
    Ok(Some(server))
}

/// Stops the live view with a line of what it published.
pub fn stop_live(live: Option<forcegate::record::LiveServer>, what: &str) {
    if let Some(l) = live {
        let s = l.stop();
        tracing::info!("{what}: the live view published {} messages", s.published);
    }
}

/// How an error is shown: one line (or one block), the chain once, each cause once.
pub fn error_line(e: &anyhow::Error) -> String {
    format!("forcegate: error: {e:#}")
}
