//! Helpers shared by the test crates; each crate uses a part of them.
#![allow(dead_code)]

pub mod alloc;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use forcegate::config::GatewayConfig;
use forcegate::gateway::server::{Gateway, ServeReport};
use forcegate::harness::sim_cell::{self, CellReport, Sensor};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::scenario::Scenario;

use forcegate::harness::ft_emulator::{EmulatorControl, FtEmulator, RunningEmulator, SharedWrench};
use forcegate::sim::ft_device::{DeviceConfig, DeviceStats};

/// `forcegate serve`'s arguments for a test process: the shipped `none` law on an
/// ephemeral loopback port, no recording, no real-time privileges, and no IPOC
/// clock check (the tests' mock controllers send as fast as replies come).
pub const SERVE_ARGS: [&str; 12] = [
    "serve",
    "--config",
    "rsi_configs/gateway/none.toml",
    "--listen",
    "127.0.0.1:0",
    "--no-record",
    "--set",
    "rsi.realtime.fifo_priority=0",
    "--set",
    "rsi.realtime.lock_memory=false",
    "--set",
    "rsi.clock_check=false",
];

/// The default gateway config without real-time privileges (no FIFO priority, no
/// memory lock), for a `Gateway` in a test process.
pub fn unprivileged_config() -> GatewayConfig {
    GatewayConfig::parse(
        "[rsi]\nclock_check = false\n[rsi.realtime]\nfifo_priority = 0\nlock_memory = false\n",
        "test",
        std::path::Path::new("."),
        &[],
    )
    .unwrap()
}

/// The served cell on loopback: the RDT emulator for `s`, a `Gateway` on `cfg` reading
/// it, and the simulated cell (mock KR C2 + world) driving the gateway in real time for
/// the scenario's duration. What the cell and the gateway report.
pub fn serve_cell(
    s: &Scenario,
    rsi: &RsiConfig,
    mut cfg: GatewayConfig,
) -> (CellReport, ServeReport) {
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    // The emulator first: the gateway's sensor client connects to it at start.
    let sensor = Sensor::start(s, any).expect("RDT emulator");
    cfg.sensor.address = Some(sensor.local_addr());
    let gw = Gateway::start(&cfg, rsi, None).expect("gateway starts");
    let stop = AtomicBool::new(false);
    let cell = sim_cell::run(s, rsi, gw.local_addr(), &sensor, &stop);
    let report = gw.stop().expect("gateway report");
    drop(sensor);
    (cell.expect("simulated cell runs"), report)
}

/// An RDT emulator on 127.0.0.1:0, serving on its own thread until dropped.
pub struct Emu {
    pub addr: SocketAddr,
    pub wrench: Arc<SharedWrench>,
    pub control: EmulatorControl,
    running: RunningEmulator,
}

impl Emu {
    /// Binds an ephemeral port and starts serving with a fixed noise `seed`.
    pub fn start(config: DeviceConfig, seed: u64) -> Emu {
        let running = FtEmulator::bind("127.0.0.1:0".parse().unwrap(), config, seed)
            .unwrap()
            .spawn()
            .unwrap();
        Emu {
            addr: running.local_addr(),
            wrench: running.wrench().clone(),
            control: running.control().clone(),
            running,
        }
    }

    /// Stops the emulator and returns what the device did.
    pub fn stop(self) -> DeviceStats {
        self.running.stop().unwrap()
    }
}

/// A tokio runtime with one worker thread for a sensor client under test (the client's
/// task runs there while the test thread plays the RSI cycle).
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// A scripted RDT "sensor" on 127.0.0.1:0: a plain socket the test drives record by
/// record, for sequences the emulator would never produce (forged jumps, exact orders).
pub struct FakeSensor {
    pub socket: std::net::UdpSocket,
    pub addr: SocketAddr,
}

impl FakeSensor {
    /// Binds an ephemeral port; receives wait at most 5 s.
    pub fn bind() -> FakeSensor {
        let socket = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        let addr = socket.local_addr().unwrap();
        FakeSensor { socket, addr }
    }

    /// The next request, and who sent it (fails after 5 s).
    pub fn request(&self) -> (forcegate::ft::rdt::Request, SocketAddr) {
        let mut buf = [0u8; 64];
        let (n, from) = self
            .socket
            .recv_from(&mut buf)
            .expect("a request within 5 s");
        (
            forcegate::ft::rdt::Request::decode(&buf[..n]).unwrap(),
            from,
        )
    }

    /// Sends `records` as one datagram to `to`.
    pub fn send(&self, to: SocketAddr, records: &[forcegate::ft::rdt::Record]) {
        let mut out = Vec::new();
        forcegate::ft::rdt::encode_records(records, &mut out);
        self.socket.send_to(&out, to).unwrap();
    }
}
