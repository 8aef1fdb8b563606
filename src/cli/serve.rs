//! `forcegate serve`: the gateway as a production service (see
//! `gateway::control_plane::service`): validated exactly as `check-config` validates, then
//! served on the tokio runtime until SIGINT/SIGTERM; the session report goes
//! to stdout as a table (`--json`: one JSON document; under systemd stdout is the
//! journal).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;

use forcegate::config::CorrectionMode;
use forcegate::config::GatewayConfig;
use forcegate::gateway::control_plane::service::{
    self, RecorderTaps, Recording, ServiceHooks, ServiceOptions,
};
use forcegate::record::{Metadata, RecorderConfig, VirtualEnvironmentInfo};

use super::flags::{LogArgs, ServeFlags};

/// `forcegate serve` (its `--help` text is the `Serve` variant's in `main.rs`).
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Gateway config (TOML), e.g. rsi_configs/gateway/none.toml.
    #[arg(long)]
    pub config: PathBuf,
    #[command(flatten)]
    pub flags: ServeFlags,
    /// Print the session report at exit as one JSON document on stdout (every
    /// counter) instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub log: LogArgs,
}

/// Validates (the same path as `check-config`), starts, runs until SIGINT/SIGTERM.
pub fn run(a: ServeArgs) -> Result<ExitCode> {
    a.log.init()?;
    let serving = a.flags.serving(&a.config)?;
    for w in &serving.warnings {
        tracing::warn!("{w}");
    }
    tracing::info!("{}", forcegate::config::render::setpoint(&serving.config));
    let cfg = &serving.config;
    let rsi = &serving.rsi;
    // The verdict itself was checked on the validation path (an unstable law
    // is refused there unless --allow-unstable); here it is published.
    let preflight_stable = super::preflight_stable(cfg);
    let law = cfg.control.law.name();
    let protocol = rsi.protocol;
    let sentype = rsi.sentype.clone();
    // A virtual environment was read and validated on the serving path above.
    let virtual_env = match &cfg.sensor.virtual_environment {
        Some(p) => {
            let (env, text) = forcegate::sim::virtual_env::VirtualEnvironment::load_with_text(p)?;
            Some((p.display().to_string(), text, env.describe()))
        }
        None => None,
    };
    if let Some((file, _, what)) = &virtual_env {
        tracing::warn!(
            "VIRTUAL ENVIRONMENT {file}: no F/T sensor; every cycle's wrench is computed from the telegram's RIst against {what}. The law moves the real robot: nothing is touched, but keep T1 and the limits of a first run"
        );
    }
    let sensor = match (&virtual_env, cfg.sensor.address) {
        (Some((file, ..)), _) => format!("virtual environment {file}"),
        (None, Some(a)) => a.to_string(),
        (None, None) => "none".to_string(),
    };
    let mode = match cfg.rsi.correction {
        CorrectionMode::Absolute => "absolute",
        CorrectionMode::Relative => "relative",
    };
    let hooks = ServiceHooks {
        on_ready: Box::new(move |addr, metrics| {
            let metrics = metrics.map_or(String::new(), |m| {
                format!(", /metrics and /health on http://{m}")
            });
            tracing::info!(
                "serving RSI ({protocol:?}) on {addr} for SENTYPE {sentype:?}, law {law}, sensor {sensor}, {mode} corrections{metrics}; Ctrl-C stops"
            );
        }),
        ..ServiceHooks::default()
    };
    let options = ServiceOptions {
        listen: None,
        metrics: cfg.metrics.listen,
        preflight_stable,
        sensor_wait: cfg.sensor.startup_wait,
        live: cfg.live.listen,
        config_file: Some(a.config.display().to_string()),
    };
    let recording = match RecorderConfig::from_gateway(cfg) {
        Some(config) => {
            let xml = cfg
                .rsi
                .ethernet_config
                .as_ref()
                .and_then(|p| std::fs::read_to_string(p).ok())
                .unwrap_or_default();
            let verdict = if preflight_stable {
                "stable"
            } else {
                "unstable (--allow-unstable)"
            };
            let mut metadata = Metadata::new("serve", cfg, &xml).with_preflight(verdict);
            if let Some((file, toml, description)) = &virtual_env {
                metadata = metadata.with_virtual_environment(VirtualEnvironmentInfo {
                    file: file.clone(),
                    toml: toml.clone(),
                    description: description.clone(),
                });
            }
            tracing::info!("recording every RSI session into {}", config_dir(cfg));
            Some(Recording { config, metadata })
        }
        None => None,
    };
    let outcome =
        service::run_recording(cfg, rsi, options, RecorderTaps::default(), recording, hooks)?;
    let dropped = forcegate::gateway::control_plane::logging::peer_lines_dropped();
    if dropped > 0 {
        tracing::warn!(
            "{dropped} log line(s) of the live view's WebSocket server (its clients' connection errors) were not written: more than {} in {} s",
            forcegate::gateway::control_plane::logging::PEER_LINES_PER_WINDOW,
            forcegate::gateway::control_plane::logging::PEER_WINDOW_MS / 1000
        );
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&outcome.report)?);
    } else {
        print!(
            "{}",
            super::serve_report::table(&outcome.report, cfg.sensor.virtual_environment.as_deref())
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn config_dir(cfg: &GatewayConfig) -> String {
    cfg.record
        .dir
        .as_ref()
        .map_or_else(String::new, |d| d.display().to_string())
}
