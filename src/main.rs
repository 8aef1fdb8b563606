//! The `forcegate` command line.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use forcegate::config::{CorrectionMode, GatewayConfig};
use forcegate::gateway::mock_krc::{self as mock_io, MockRun};
use forcegate::gateway::server::Gateway;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};

mod demo;

#[derive(Parser)]
#[command(
    name = "forcegate",
    version,
    about = "Force-control gateway between a KUKA RSI controller and an ATI Net F/T sensor"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the gateway: answer the controller's RSI telegrams every cycle.
    Serve {
        /// Gateway config (TOML), e.g. rsi_configs/gateway/none.toml.
        #[arg(long)]
        config: PathBuf,
        /// Address to listen on (default: IP_NUMBER:PORT of the Ethernet config).
        #[arg(long)]
        listen: Option<SocketAddr>,
        /// Controller-side Ethernet config (KUKA XML); overrides rsi.ethernet_config.
        #[arg(long)]
        rsi_config: Option<PathBuf>,
        /// Force/torque sensor address (ATI Net F/T RDT).
        #[arg(long)]
        sensor: Option<SocketAddr>,
        /// Directory for MCAP recordings.
        #[arg(long, conflicts_with = "no_record")]
        record: Option<PathBuf>,
        /// Do not record.
        #[arg(long)]
        no_record: bool,
        /// Override any config key by dotted path (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Run gateway, mock KR C2 (and later the sensor emulator) over loopback with the embedded default.
    Demo {
        /// Robot time to run.
        #[arg(long, default_value = "3s", value_parser = humantime::parse_duration)]
        duration: Duration,
    },
    /// Mock KR C2: send the telegrams a KR C2 would and move a simulated robot.
    MockKrc {
        /// Controller-side Ethernet config (KUKA XML).
        #[arg(long)]
        rsi_config: PathBuf,
        /// Gateway address (default: IP_NUMBER:PORT of the config).
        #[arg(long)]
        gateway: Option<SocketAddr>,
        /// How the gateway's corrections are applied (must match the gateway).
        #[arg(long, value_enum, default_value_t = CorrectionMode::Absolute)]
        correction: CorrectionMode,
        /// Send the next telegram as soon as the reply arrives.
        #[arg(long)]
        lockstep: bool,
        /// Interpolation cycle.
        #[arg(long, default_value = "12ms", value_parser = humantime::parse_duration)]
        cycle: Duration,
        /// Stop after this many telegrams.
        #[arg(long)]
        cycles: Option<u64>,
        /// Robot time constant T_Rob, s.
        #[arg(long, default_value_t = 0.5)]
        time_constant: f64,
        /// Robot dead time T_d.
        #[arg(long, default_value = "36ms", value_parser = humantime::parse_duration)]
        dead_time: Duration,
        /// eERXmaxLatePackages: consecutive late replies before RSI stops.
        #[arg(long, default_value_t = 10)]
        max_late_consecutive: u32,
        /// eERXmaxLateInPercent over the window.
        #[arg(long, default_value_t = 20.0)]
        max_late_percent: f64,
        /// eERXmaxFieldOfView: window for the percentage, telegrams.
        #[arg(long, default_value_t = 100)]
        window: u32,
        /// Send the RSI 2.2 IPOC-only first telegram.
        #[arg(long)]
        ipoc_only_first: bool,
    },
    /// Validate a config (gateway TOML or controller XML) and print the effective values.
    CheckConfig {
        /// The file to check.
        file: PathBuf,
        /// Override keys of a gateway config (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("forcegate: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(command: Command) -> Result<ExitCode> {
    match command {
        Command::Serve {
            config,
            listen,
            rsi_config,
            sensor,
            record,
            no_record,
            sets,
        } => serve(
            &config, listen, rsi_config, sensor, record, no_record, &sets,
        ),
        Command::Demo { duration } => demo::run(duration),
        Command::MockKrc {
            rsi_config,
            gateway,
            correction,
            lockstep,
            cycle,
            cycles,
            time_constant,
            dead_time,
            max_late_consecutive,
            max_late_percent,
            window,
            ipoc_only_first,
        } => {
            let rsi = RsiConfig::load(&rsi_config)?;
            let mut params = MockParams {
                cycle_ms: u64::try_from(cycle.as_millis()).context("--cycle")?.max(1),
                correction,
                max_late_consecutive,
                max_late_percent,
                window,
                ipoc_only_first,
                ..MockParams::default()
            };
            params.plant.cycle = cycle.as_secs_f64();
            params.plant.time_constant = time_constant;
            params.plant.dead_time = dead_time.as_secs_f64();
            mock_krc(&rsi, params, gateway, lockstep, cycle, cycles)
        }
        Command::CheckConfig { file, sets } => check_config(&file, &sets),
    }
}

fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing signal handler")?;
    }
    Ok(stop)
}

fn load_rsi(cfg: &GatewayConfig, flag: Option<PathBuf>) -> Result<RsiConfig> {
    let path = flag
        .or_else(|| cfg.rsi.ethernet_config.clone())
        .context("no controller Ethernet config: pass --rsi-config or set rsi.ethernet_config")?;
    Ok(RsiConfig::load(&path)?)
}

fn serve(
    config: &Path,
    listen: Option<SocketAddr>,
    rsi_config: Option<PathBuf>,
    sensor: Option<SocketAddr>,
    record: Option<PathBuf>,
    no_record: bool,
    sets: &[String],
) -> Result<ExitCode> {
    let mut cfg = GatewayConfig::load(config, sets)?;
    if no_record {
        cfg.record.dir = None;
    } else if record.is_some() {
        cfg.record.dir = record;
    }
    let rsi = load_rsi(&cfg, rsi_config)?;
    if let Some(s) = sensor {
        eprintln!(
            "forcegate: note: --sensor {s} given; the sensor path is not wired into serve yet"
        );
    }
    let stop = stop_on_signals()?;
    let mut gw = Gateway::start_with_stop(&cfg, &rsi, listen, stop.clone())?;
    eprintln!(
        "forcegate: serving RSI ({:?}) on {} for SENTYPE {:?}, {} corrections; Ctrl-C stops",
        rsi.protocol,
        gw.local_addr(),
        rsi.sentype,
        match cfg.rsi.correction {
            CorrectionMode::Absolute => "absolute",
            CorrectionMode::Relative => "relative",
        }
    );
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let report = gw.join()?;
    for w in &report.warnings {
        eprintln!("forcegate: warning: {w}");
    }
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

fn mock_krc(
    rsi: &RsiConfig,
    params: MockParams,
    gateway: Option<SocketAddr>,
    lockstep: bool,
    cycle: Duration,
    cycles: Option<u64>,
) -> Result<ExitCode> {
    let gateway = gateway.unwrap_or_else(|| SocketAddr::new(rsi.ip.into(), rsi.port));
    let mut mock = MockKrc::new(rsi, params)?;
    let stop = stop_on_signals()?;
    let run = MockRun {
        gateway,
        protocol: rsi.protocol,
        lockstep,
        cycle,
        cycles,
        reply_timeout: Duration::from_secs(1),
    };
    eprintln!(
        "mock-krc: sending {:?} telegrams to {gateway} every {cycle:?}{}",
        rsi.protocol,
        if lockstep { " (lockstep)" } else { "" }
    );
    let report = mock_io::run(&mut mock, &run, &stop, |_| {})?;
    let stats = mock.stats();
    for m in &report.invalid_messages {
        eprintln!("mock-krc: invalid reply: {m}");
    }
    if let Some(reason) = mock.stop_reason() {
        for line in reason.controller_messages() {
            eprintln!("KRC: {line}");
        }
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "stats": stats,
            "final_pose": mock.actual_pose(),
            "correction": mock.correction(),
            "stopped": mock.stop_reason().map(|r| format!("{r:?}")),
        }))?
    );
    Ok(if mock.stop_reason().is_some() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn check_config(file: &Path, sets: &[String]) -> Result<ExitCode> {
    let is_xml = file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xml"));
    if is_xml {
        let rsi = RsiConfig::load(file)?;
        println!("{rsi:#?}");
        return Ok(ExitCode::SUCCESS);
    }
    let cfg = GatewayConfig::load(file, sets)?;
    println!(
        "{}",
        toml::to_string_pretty(&cfg).context("printing config")?
    );
    if let Some(p) = &cfg.rsi.ethernet_config {
        match RsiConfig::load(p) {
            Ok(_) => eprintln!(
                "{}: ok (controller config {} ok)",
                file.display(),
                p.display()
            ),
            Err(e) => bail!("{e}"),
        }
    } else {
        eprintln!("{}: ok", file.display());
    }
    Ok(ExitCode::SUCCESS)
}
