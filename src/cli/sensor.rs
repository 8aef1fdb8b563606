//! `forcegate ft-emulator` and `forcegate ft-probe`.

use std::net::SocketAddr;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Result, bail};

use forcegate::ft::Wrench;
use forcegate::harness::ft_emulator::{DEFAULT_SEED, FtEmulator};
use forcegate::harness::ft_probe::{self, CalibrationMode, ProbeOptions};
use forcegate::sim::ft_device::{DeviceConfig, Fault};
use forcegate::time::Nanos;

use super::flags::{CalibrationArgs, LogArgs, duration};

/// `forcegate ft-emulator`.
#[derive(Debug, clap::Args)]
pub struct FtEmulatorArgs {
    /// Address to listen on (RDT, UDP).
    #[arg(long, default_value = "0.0.0.0:49152")]
    pub listen: SocketAddr,
    /// Answer the device's TCP calibration commands (READCALINFO, READFT) here;
    /// default: the --listen IP, port 49151.
    #[arg(long, value_name = "ADDR", conflicts_with = "no_tcp")]
    pub tcp: Option<SocketAddr>,
    /// Do not open the TCP calibration port.
    #[arg(long)]
    pub no_tcp: bool,
    /// Serve GET /netftapi2.xml and /netftcalapi.xml (the device's web pages with
    /// its counts per force/torque) on this address; off by default.
    #[arg(long, value_name = "ADDR")]
    pub http: Option<SocketAddr>,
    /// Output rate, Hz (1–7000).
    #[arg(long, default_value_t = 1000)]
    pub rate: u32,
    /// Constant wrench Fx,Fy,Fz,Tx,Ty,Tz in N and N·m.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub wrench: Vec<f64>,
    /// Gaussian noise σ on each force channel, N (torque: σ/100 N·m).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Records per datagram in buffered mode (0x0003).
    #[arg(long, default_value_t = 10)]
    pub records_per_packet: u32,
    /// Drop this fraction (0..1) of records.
    #[arg(long, default_value_t = 0.0, value_parser = super::flags::fraction)]
    pub drop: f64,
    #[command(flatten)]
    pub device: CalibrationArgs,
    /// Noise seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Inject a fault at a time after start (repeatable): silence@5s:2s,
    /// status@3s:1s, freeze@4s:1s, restart@6s, latch@2s, drop@1s:0.2 (fraction).
    #[arg(long = "fault", value_name = "KIND@AT[:ARG]")]
    pub faults: Vec<String>,
    #[command(flatten)]
    pub log: LogArgs,
}

/// `forcegate ft-probe`.
#[derive(Debug, clap::Args)]
pub struct FtProbeArgs {
    /// Sensor address (port 49152 on the device).
    pub addr: SocketAddr,
    /// Samples to read.
    #[arg(long, default_value_t = 10)]
    pub count: u32,
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Send the device's set-bias command first (off by default: see what it really reads).
    #[arg(long)]
    pub bias: bool,
    /// Give up after this long.
    #[arg(long, default_value = "2s", value_parser = duration)]
    pub timeout: Duration,
    /// Where the counts per N and N·m come from: manual (the flags), auto (the
    /// device's netftapi2.xml, else its TCP port 49151, else the flags), http, tcp.
    #[arg(long, value_enum, default_value_t = CalibrationArg::Manual)]
    pub calibration: CalibrationArg,
    /// The device's web server (default: its IP, port 80).
    #[arg(long, value_name = "ADDR")]
    pub http: Option<SocketAddr>,
    /// The device's TCP calibration port (default: its IP, port 49151).
    #[arg(long, value_name = "ADDR")]
    pub tcp: Option<SocketAddr>,
    #[command(flatten)]
    pub device: CalibrationArgs,
}

/// `--calibration` of ft-probe.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum CalibrationArg {
    /// --counts-per-force / --counts-per-torque.
    Manual,
    /// The device's web pages, else its TCP port, else the flags.
    Auto,
    /// The web pages only.
    Http,
    /// The TCP port only.
    Tcp,
}

impl From<CalibrationArg> for CalibrationMode {
    fn from(a: CalibrationArg) -> Self {
        match a {
            CalibrationArg::Manual => CalibrationMode::Manual,
            CalibrationArg::Auto => CalibrationMode::Auto,
            CalibrationArg::Http => CalibrationMode::Http,
            CalibrationArg::Tcp => CalibrationMode::Tcp,
        }
    }
}

/// Parses `KIND@AT[:ARG]` into (time after start, fault).
pub fn parse_fault(spec: &str) -> Result<(Duration, Fault)> {
    let usage = || {
        format!(
            "--fault {spec:?}: expected KIND@AT[:ARG] with KIND silence|status|freeze (ARG = duration), restart, latch, drop (ARG = fraction 0..1)"
        )
    };
    let (kind, rest) = spec
        .split_once('@')
        .ok_or_else(|| anyhow::anyhow!(usage()))?;
    let (at, arg) = match rest.split_once(':') {
        Some((a, b)) => (a, Some(b)),
        None => (rest, None),
    };
    let at = forcegate::units::duration::parse(at).map_err(|_| anyhow::anyhow!(usage()))?;
    let dur = |a: Option<&str>| -> Result<Nanos> {
        let d = forcegate::units::duration::parse(a.unwrap_or("1s"))
            .map_err(|_| anyhow::anyhow!(usage()))?;
        Ok(Nanos::from_duration(d))
    };
    let fault = match kind.trim() {
        "silence" => Fault::Silence {
            duration_ns: dur(arg)?,
        },
        // Net F/T "error summary + analog board error".
        "status" => Fault::StatusError {
            status: 0x9000_0000,
            duration_ns: dur(arg)?,
        },
        "freeze" => Fault::Freeze {
            duration_ns: dur(arg)?,
        },
        "restart" => Fault::Restart,
        "latch" => Fault::LatchMonitor,
        "drop" => {
            let f: f64 = arg
                .unwrap_or("0.1")
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!(usage()))?;
            if !(0.0..=1.0).contains(&f) {
                bail!("{}", usage());
            }
            Fault::DropFraction(f)
        }
        _ => bail!("{}", usage()),
    };
    Ok((at, fault))
}

/// Runs the RDT emulator until SIGINT/SIGTERM.
pub fn emulator(a: FtEmulatorArgs) -> Result<ExitCode> {
    a.log.init()?;
    let stop = super::stop_on_signals()?;
    let w: [f64; 6] = if a.wrench.is_empty() {
        [0.0; 6]
    } else {
        <[f64; 6]>::try_from(a.wrench.as_slice()).map_err(|_| {
            anyhow::anyhow!(
                "--wrench takes six values Fx,Fy,Fz,Tx,Ty,Tz (got {})",
                a.wrench.len()
            )
        })?
    };
    let config = DeviceConfig {
        model: a.device.model.into(),
        calibration: a.device.calibration()?,
        output_rate_hz: a.rate,
        records_per_packet: a.records_per_packet,
        noise_force_n: a.noise,
        noise_torque_nm: a.noise / 100.0,
        ..DeviceConfig::default()
    };
    let mut schedule = a
        .faults
        .iter()
        .map(|f| parse_fault(f))
        .collect::<Result<Vec<_>>>()?;
    schedule.sort_by_key(|(at, _)| *at);
    let tcp = if a.no_tcp {
        None
    } else {
        Some(a.tcp.unwrap_or_else(|| {
            SocketAddr::new(a.listen.ip(), forcegate::ft::calibration::TCP_PORT)
        }))
    };
    let emu = FtEmulator::bind(a.listen, config, a.seed.unwrap_or(DEFAULT_SEED))?
        .serve_calibration(tcp, a.http)?;
    if !schedule.is_empty() {
        let control = emu.control();
        let stop = stop.clone();
        std::thread::spawn(move || {
            let start = std::time::Instant::now();
            for (at, fault) in schedule {
                while start.elapsed() < at {
                    if stop.is_stopped() {
                        return;
                    }
                    std::thread::sleep(
                        Duration::from_millis(10).min(at.saturating_sub(start.elapsed())),
                    );
                }
                tracing::info!("ft-emulator: injecting {fault:?}");
                control.inject(fault);
            }
        });
    }
    emu.wrench().set(Wrench::from(w));
    if a.drop > 0.0 {
        emu.control().inject(Fault::DropFraction(a.drop));
    }
    let tcp = emu
        .calibration_addr()
        .map_or("off".to_string(), |a| a.to_string());
    let http = emu.http_addr().map_or("off".to_string(), |a| {
        format!("http://{a}/netftapi2.xml and /netftcalapi.xml")
    });
    let c = config.calibration;
    tracing::info!(
        "ft-emulator: ATI RDT on {} at {} Hz ({} counts/N, {} counts/N·m), TCP calibration on {tcp}, HTTP {http}, wrench {:?}; Ctrl-C stops",
        emu.local_addr(),
        a.rate,
        c.counts_per_force,
        c.counts_per_torque,
        w
    );
    let (device, calibration) = emu.run_reporting(stop.flag().clone())?;
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({
            "device": device,
            "calibration": calibration,
        }))?
    );
    Ok(ExitCode::SUCCESS)
}

/// Reads samples from a sensor and prints them with the stream health.
pub fn probe(a: FtProbeArgs) -> Result<ExitCode> {
    let scaling = ft_probe::read_calibration(
        a.addr,
        a.calibration.into(),
        a.http,
        a.tcp,
        a.device.calibration()?,
    )?;
    let opts = ProbeOptions {
        count: a.count,
        bias: a.bias,
        timeout: a.timeout,
        calibration: forcegate::ft::rdt::Calibration::new(
            scaling.counts_per_force,
            scaling.counts_per_torque,
        )?,
        model: a.device.model.into(),
    };
    let mut report = ft_probe::probe(a.addr, &opts)?;
    report.calibration = scaling;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs() {
        assert!(
            matches!(parse_fault("silence@5s:2s").unwrap(), (at, Fault::Silence { duration_ns }) if at == Duration::from_secs(5) && duration_ns == Nanos::from_millis(2_000))
        );
        assert!(matches!(
            parse_fault("restart@1s").unwrap().1,
            Fault::Restart
        ));
        assert!(
            matches!(parse_fault("drop@0s:0.25").unwrap().1, Fault::DropFraction(f) if f == 0.25)
        );
        assert!(parse_fault("drop@0s:2").is_err());
        assert!(parse_fault("drop@0s:nan").is_err());
        assert!(parse_fault("boom@1s").is_err());
        assert!(parse_fault("silence").is_err());
    }

    #[test]
    fn drop_is_a_fraction() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            args: FtEmulatorArgs,
        }
        let parse = |v: &str| {
            Cli::try_parse_from(["ft-emulator".to_string(), format!("--drop={v}")])
                .map(|c| c.args.drop)
        };
        assert_eq!(parse("0.25").unwrap(), 0.25);
        assert_eq!(parse("1").unwrap(), 1.0);
        for bad in ["2", "-0.1", "NaN", "inf", "x"] {
            let e = parse(bad)
                .err()
                .unwrap_or_else(|| panic!("--drop {bad} accepted"))
                .to_string();
            assert!(e.contains("--drop"), "{e}");
        }
    }
}
