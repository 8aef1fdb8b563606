//! Flags several commands share, declared once and flattened into each command's
//! `Args`: `--set`, the serve overrides (also on `check-config`, so it checks exactly
//! what `serve` would run), the sensor calibration and logging.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::Result;

use forcegate::config::{ConfigError, ServeInputs, Serving};
use forcegate::ft::rdt::Calibration;
use forcegate::gateway::control_plane::logging::{self, LogFormat};

/// `--set KEY=VALUE`, repeatable.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SetArgs {
    /// Override any config or scenario key by its dotted path (repeatable), e.g.
    /// --set control.damping.d=8 --set rsi.cycle=4ms.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `--json` and `--plot DIR` of the offline reports (`analyze`, `experiment`).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ReportArgs {
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// Write CSV and SVG plots into this directory.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// What `serve` takes besides its config file; `check-config` takes the same.
/// A flag writes its key as the last layer (defaults < file < `--set` < flags);
/// the mapping is [`ServeInputs`]'s. A new serve flag goes here and there.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ServeFlags {
    /// Address to listen on (writes rsi.listen; default: IP_NUMBER:PORT of the Ethernet config);
    /// port 0 binds an ephemeral port, named in the start-up line.
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// Controller-side Ethernet config (KUKA XML); writes rsi.ethernet_config.
    #[arg(long)]
    pub rsi_config: Option<PathBuf>,
    /// Force/torque sensor address (ATI Net F/T RDT); writes sensor.address.
    #[arg(long)]
    pub sensor: Option<SocketAddr>,
    /// Commission against a virtual surface: no F/T sensor, every cycle's wrench is
    /// computed from the telegram's RIst against FILE's [environment] (as in
    /// rsi_configs/scenarios/*.toml; the wall's `surface` is measured along
    /// control.contact_direction from the session's start pose). Writes
    /// sensor.virtual_environment; refused together with a sensor address.
    #[arg(long, value_name = "FILE")]
    pub virtual_environment: Option<PathBuf>,
    /// Directory for MCAP recordings; writes record.dir.
    #[arg(long, conflicts_with = "no_record")]
    pub record: Option<PathBuf>,
    /// Do not record (removes record.dir).
    #[arg(long)]
    pub no_record: bool,
    /// The controller's IP, allowed to talk RSI (repeatable); writes rsi.allow. A unicast
    /// address: 0.0.0.0, ::, multicast and broadcast are refused.
    #[arg(long = "allow", value_name = "IP")]
    pub allow: Vec<std::net::IpAddr>,
    /// Serve a force law with no rsi.allow: the first valid sender is the controller.
    #[arg(long)]
    pub latch_first: bool,
    /// /metrics and /health on this address (e.g. 127.0.0.1:9464); writes metrics.listen.
    #[arg(long, value_name = "ADDR")]
    pub metrics: Option<SocketAddr>,
    /// Serve a law the pre-flight analysis calls unstable (warns; the metric says so).
    #[arg(long)]
    pub allow_unstable: bool,
    /// Live view (Foxglove WebSocket, read-only) on this address, e.g. 127.0.0.1:8765;
    /// writes live.listen. In Foxglove: Open connection → Foxglove WebSocket → ws://ADDR.
    #[arg(long, value_name = "ADDR")]
    pub live: Option<SocketAddr>,
    #[command(flatten)]
    pub set: SetArgs,
}

impl ServeFlags {
    /// The library's view of these flags (the flag → key mapping lives there).
    pub fn inputs(&self) -> ServeInputs {
        ServeInputs {
            sets: self.set.sets.clone(),
            listen: self.listen,
            rsi_config: self.rsi_config.clone(),
            sensor: self.sensor,
            virtual_environment: self.virtual_environment.clone(),
            record: self.record.clone(),
            no_record: self.no_record,
            allow: self.allow.clone(),
            latch_first: self.latch_first,
            metrics: self.metrics,
            allow_unstable: self.allow_unstable,
            live: self.live,
        }
    }

    /// The one validation path `serve` and `check-config` share; a virtual
    /// environment file (`sensor.virtual_environment`) is read and validated too.
    pub fn serving(&self, file: &Path) -> Result<Serving, ConfigError> {
        let serving = self.inputs().serving(file)?;
        if let Some(p) = &serving.config.sensor.virtual_environment {
            forcegate::sim::virtual_env::VirtualEnvironment::load(p)?;
        }
        Ok(serving)
    }
}

/// The sensor's calibration and status map (ft-emulator, ft-probe).
#[derive(Debug, Clone, clap::Args)]
pub struct CalibrationArgs {
    /// Counts per N (`cfgcpf` on the sensor's web page), > 0.
    #[arg(long, default_value_t = 1_000_000.0)]
    pub counts_per_force: f64,
    /// Counts per N·m (`cfgcpt`), > 0.
    #[arg(long, default_value_t = 1_000_000.0)]
    pub counts_per_torque: f64,
    /// Status-word bit map.
    #[arg(long, value_enum, default_value_t = ModelArg::NetFt)]
    pub model: ModelArg,
}

impl CalibrationArgs {
    /// The validated calibration (both factors > 0 and finite).
    pub fn calibration(&self) -> Result<Calibration> {
        Ok(Calibration::new(
            self.counts_per_force,
            self.counts_per_torque,
        )?)
    }
}

/// Status-word bit maps on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModelArg {
    /// ATI Net F/T.
    NetFt,
    /// ATI Ethernet Axia.
    Axia,
}

impl From<ModelArg> for forcegate::config::SensorModel {
    fn from(m: ModelArg) -> Self {
        match m {
            ModelArg::NetFt => Self::NetFt,
            ModelArg::Axia => Self::Axia,
        }
    }
}

/// `--log-level` and `--log-format` of the long-running commands.
#[derive(Debug, Clone, clap::Args)]
pub struct LogArgs {
    /// Log filter (RUST_LOG syntax, e.g. info, debug, forcegate=debug,warn); default
    /// RUST_LOG, else info.
    #[arg(long, value_name = "FILTER")]
    pub log_level: Option<String>,
    /// Log line format on stderr.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

impl LogArgs {
    /// Installs the subscriber; call first thing in the command.
    pub fn init(&self) -> Result<()> {
        Ok(logging::init(self.log_level.as_deref(), self.log_format)?)
    }
}

/// A gateway config from `path` with `--set` overrides and `--allow IP` (written to
/// `rsi.allow`, replacing the file's list, as `serve --allow` does), validated: what
/// the commands that serve a move of their own (`identify`, `identify-payload`) run.
pub fn load_gateway(
    path: &Path,
    sets: &[String],
    allow: &[std::net::IpAddr],
) -> Result<forcegate::config::GatewayConfig> {
    let mut layers = forcegate::config::Layers::file(path)?.set(sets)?;
    if !allow.is_empty() {
        let ips = allow
            .iter()
            .map(|ip| toml::Value::String(ip.to_string()))
            .collect();
        layers = layers.flag("--allow", "rsi.allow", toml::Value::Array(ips))?;
    }
    let layered = forcegate::config::GatewayConfig::layered(layers)?;
    Ok(forcegate::config::validate(layered)?.config)
}

/// A duration flag, by the one rule of config files (`"12ms"`, `"1.5s"`).
pub fn duration(s: &str) -> Result<std::time::Duration, String> {
    forcegate::units::duration::parse(s)
}

/// A fraction flag: a number in 0..=1 (`0.2` = 20 %).
pub fn fraction(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number (a fraction 0..1, e.g. 0.2)"))?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "{s} is not within 0..=1 (a fraction, e.g. 0.2 for 20 %)"
        ))
    }
}
