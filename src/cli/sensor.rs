//! `forcegate ft-emulator` and `forcegate ft-probe`.

use std::net::SocketAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Result, bail};

use forcegate::config::SensorModel;
use forcegate::ft::Wrench;
use forcegate::ft::rdt::Calibration;
use forcegate::gateway::ft_emulator::{DEFAULT_SEED, FtEmulator};
use forcegate::gateway::ft_probe::{self, ProbeOptions};
use forcegate::sim::ft_device::{DeviceConfig, Fault};

/// Emulator options from the command line.
pub struct EmulatorArgs {
    /// Where to listen.
    pub listen: SocketAddr,
    /// Output rate, Hz.
    pub rate: u32,
    /// Constant wrench Fx Fy Fz Tx Ty Tz (N, N·m).
    pub wrench: Vec<f64>,
    /// Gaussian noise σ on forces, N.
    pub noise: f64,
    /// Records per datagram in buffered mode.
    pub records_per_packet: u32,
    /// Drop this fraction of records.
    pub drop: f64,
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
    /// Status bit map.
    pub model: SensorModel,
    /// Noise seed.
    pub seed: Option<u64>,
}

/// Runs the RDT emulator until SIGINT/SIGTERM.
pub fn emulator(a: EmulatorArgs, stop: Arc<AtomicBool>) -> Result<ExitCode> {
    let w: [f64; 6] = match a.wrench.len() {
        0 => [0.0; 6],
        6 => [
            a.wrench[0],
            a.wrench[1],
            a.wrench[2],
            a.wrench[3],
            a.wrench[4],
            a.wrench[5],
        ],
        n => bail!("--wrench takes six values Fx,Fy,Fz,Tx,Ty,Tz (got {n})"),
    };
    let config = DeviceConfig {
        model: a.model,
        calibration: Calibration::new(a.counts_per_force, a.counts_per_torque)?,
        output_rate_hz: a.rate,
        records_per_packet: a.records_per_packet,
        noise_force_n: a.noise,
        noise_torque_nm: a.noise / 100.0,
        ..DeviceConfig::default()
    };
    let emu = FtEmulator::bind(a.listen, config, a.seed.unwrap_or(DEFAULT_SEED))?;
    emu.wrench().set(Wrench::from(w));
    if a.drop > 0.0 {
        emu.control().inject(Fault::DropFraction(a.drop));
    }
    eprintln!(
        "ft-emulator: ATI RDT on {} at {} Hz, wrench {:?}; Ctrl-C stops",
        emu.local_addr(),
        a.rate,
        w
    );
    let stats = emu.run(stop)?;
    eprintln!("ft-emulator: {stats:?}");
    Ok(ExitCode::SUCCESS)
}

/// Reads samples from a sensor and prints them with the stream health.
pub fn probe(
    addr: SocketAddr,
    count: u32,
    json: bool,
    bias: bool,
    timeout: Duration,
    calibration: Calibration,
    model: SensorModel,
) -> Result<ExitCode> {
    let opts = ProbeOptions {
        count,
        bias,
        timeout,
        calibration,
        model,
    };
    let report = ft_probe::probe(addr, &opts)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}
