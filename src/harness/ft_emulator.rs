//! UDP RDT server around the sans-IO [`FtDevice`]: `forcegate ft-emulator`; with
//! [`FtEmulator::serve_calibration`] also the device's TCP calibration port (49151)
//! and its `netftapi2.xml` / `netftcalapi.xml` pages ([`crate::harness::ft_calibration`]),
//! telling the same counts per N and N·m the RDT records are scaled with.
//!
//! Paced by absolute deadlines: it waits on the socket (read timeout = time left to the
//! next datagram minus a spin margin, so requests are still served while waiting), then
//! spins the last stretch. Never tokio timers (measured 1.5–2 ms late at 4 ms).
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Duration;

use crate::ft::calibration::{CalInfo, Pages};
use crate::harness::ft_calibration::{Bound, CalibrationStats};
pub use crate::harness::shared_wrench::SharedWrench;
use crate::platform::clock;
use crate::sim::ft_device::{DeviceConfig, DeviceError, DeviceStats, Fault, FtDevice};
use crate::time::Nanos;

/// Errors of the emulator server.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The listening socket could not be bound.
    #[error("ft-emulator: cannot bind UDP {addr}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// Sending or receiving failed.
    #[error("ft-emulator on {addr}: socket error")]
    Socket {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The device model rejected its configuration.
    #[error("ft-emulator")]
    Config(#[from] DeviceError),
    /// The TCP calibration or HTTP port could not be bound.
    #[error("ft-emulator: cannot bind TCP {addr}")]
    BindTcp {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Injects faults into a running emulator from any thread.
#[derive(Clone)]
pub struct EmulatorControl {
    tx: Sender<Fault>,
}

impl EmulatorControl {
    /// Queues a fault; it takes effect at the emulator's next loop turn. Returns false if
    /// the emulator has stopped.
    pub fn inject(&self, fault: Fault) -> bool {
        self.tx.send(fault).is_ok()
    }
}

/// The default seed of [`serve`]: runs are reproducible unless a seed is chosen.
pub const DEFAULT_SEED: u64 = 0x5EED_F0CE;

/// Waiting shorter than this is done by spinning (sleep overshoots by ~50–100 µs).
const SPIN_MARGIN_NS: Nanos = Nanos::from_ns(200_000);
/// Longest single wait, so `stop` and faults are noticed promptly.
const MAX_WAIT_NS: Nanos = Nanos::from_millis(10);

/// A bound emulator, not yet running.
pub struct FtEmulator {
    socket: UdpSocket,
    addr: SocketAddr,
    config: DeviceConfig,
    calibration: Option<Bound>,
    device: FtDevice<SocketAddr>,
    wrench: Arc<SharedWrench>,
    faults: Receiver<Fault>,
    control: EmulatorControl,
}

impl FtEmulator {
    /// Binds `listen` (port 0 for an ephemeral port) and builds the device.
    pub fn bind(
        listen: SocketAddr,
        config: DeviceConfig,
        seed: u64,
    ) -> Result<Self, EmulatorError> {
        let device = FtDevice::new(config, seed)?;
        let socket = UdpSocket::bind(listen).map_err(|source| EmulatorError::Bind {
            addr: listen,
            source,
        })?;
        let addr = socket.local_addr().map_err(|source| EmulatorError::Bind {
            addr: listen,
            source,
        })?;
        let (tx, faults) = channel();
        Ok(FtEmulator {
            socket,
            addr,
            config,
            calibration: None,
            device,
            wrench: Arc::new(SharedWrench::default()),
            faults,
            control: EmulatorControl { tx },
        })
    }

    /// The bound address (tells tests the ephemeral port).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Also answer the device's TCP calibration commands on `tcp` (49151 on a
    /// Net F/T) and serve its web pages on `http`; either may be `None`. Binds now
    /// (an address in use fails here); serving starts with [`run`](Self::run).
    pub fn serve_calibration(
        mut self,
        tcp: Option<SocketAddr>,
        http: Option<SocketAddr>,
    ) -> Result<Self, EmulatorError> {
        let bound = Bound::bind(tcp, http)
            .map_err(|(addr, source)| EmulatorError::BindTcp { addr, source })?;
        self.calibration = Some(bound);
        Ok(self)
    }

    /// Where the TCP calibration commands are answered, if they are.
    pub fn calibration_addr(&self) -> Option<SocketAddr> {
        self.calibration.as_ref().and_then(Bound::tcp_addr)
    }

    /// Where `netftapi2.xml` and `netftcalapi.xml` are served, if they are.
    pub fn http_addr(&self) -> Option<SocketAddr> {
        self.calibration.as_ref().and_then(Bound::http_addr)
    }

    /// What the web pages say: the RDT scaling, rates and calibration index 0.
    pub fn pages(&self) -> Pages {
        Pages {
            product: "forcegate ft-emulator (ATI Net F/T RDT)".into(),
            serial: "FT-EMULATOR".into(),
            index: 0,
            counts_per_force: self.config.calibration.counts_per_force,
            counts_per_torque: self.config.calibration.counts_per_torque,
            rdt_rate_hz: self.config.output_rate_hz,
            internal_rate_hz: self.config.internal_rate_hz,
        }
    }

    /// The world wrench this emulator measures.
    pub fn wrench(&self) -> Arc<SharedWrench> {
        Arc::clone(&self.wrench)
    }

    /// A handle to inject faults while running.
    pub fn control(&self) -> EmulatorControl {
        self.control.clone()
    }

    /// Runs on its own thread until the returned handle is stopped or dropped.
    pub fn spawn(self) -> Result<RunningEmulator, EmulatorError> {
        let (addr, wrench, control) = (self.addr, self.wrench(), self.control());
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("ft-emulator".into())
            .spawn(move || self.run(flag))
            .map_err(|source| EmulatorError::Socket { addr, source })?;
        Ok(RunningEmulator {
            addr,
            wrench,
            control,
            stop,
            thread: Some(thread),
        })
    }

    /// Serves until `stop` is set; returns what the device did.
    pub fn run(self, stop: Arc<AtomicBool>) -> Result<DeviceStats, EmulatorError> {
        self.run_reporting(stop).map(|(d, _)| d)
    }

    /// Like [`run`](Self::run), also returning what the calibration services answered.
    pub fn run_reporting(
        mut self,
        stop: Arc<AtomicBool>,
    ) -> Result<(DeviceStats, Option<CalibrationStats>), EmulatorError> {
        let addr = self.addr;
        let services = match self.calibration.take() {
            Some(b) => {
                let info = CalInfo::of(&self.config.calibration);
                Some(
                    b.serve(info, self.pages(), self.wrench.clone())
                        .map_err(|source| EmulatorError::Socket { addr, source })?,
                )
            }
            None => None,
        };
        let sock_err = |source| EmulatorError::Socket { addr, source };
        let mut out = Vec::with_capacity(40 * 36);
        let mut buf = [0u8; 1500];
        let mut current_timeout = Duration::ZERO;
        while !stop.load(Ordering::Relaxed) {
            let now = clock::now();
            while let Ok(f) = self.faults.try_recv() {
                self.device.inject(now, f);
            }
            let wrench = &self.wrench;
            while let Some((peer, len)) = self.device.poll(now, |_| wrench.get(), &mut out) {
                // A send failure (peer gone) is the peer's problem; the device keeps going.
                let _ = self.socket.send_to(out.get(..len).unwrap_or(&[]), peer);
            }
            let now = clock::now();
            let wait = self
                .device
                .next_deadline()
                .map_or(MAX_WAIT_NS, |d| d.saturating_since(now))
                .min(MAX_WAIT_NS);
            if wait <= SPIN_MARGIN_NS {
                let until = now + wait;
                while clock::now() < until {
                    std::hint::spin_loop();
                }
                continue;
            }
            let timeout = (wait - SPIN_MARGIN_NS).as_duration();
            // Skip the syscall when the timeout barely changed.
            if timeout.abs_diff(current_timeout) > Duration::from_micros(50) {
                self.socket
                    .set_read_timeout(Some(timeout))
                    .map_err(sock_err)?;
                current_timeout = timeout;
            }
            match self.socket.recv_from(&mut buf) {
                Ok((len, from)) => {
                    // Malformed requests are counted by the device and otherwise ignored.
                    let _ =
                        self.device
                            .on_request(clock::now(), from, buf.get(..len).unwrap_or(&[]));
                }
                // A signal (Ctrl-C) interrupts a receive with a timeout even with
                // SA_RESTART; the loop looks at `stop` next.
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                // ICMP "port unreachable" from a vanished client surfaces here on some
                // systems; it is not the emulator's failure.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => {}
                Err(e) => return Err(sock_err(e)),
            }
        }
        Ok((self.device.stats(), services.map(|s| s.stop())))
    }
}

/// Binds `listen` and serves with [`DEFAULT_SEED`] until `stop` is set.
pub fn serve(
    listen: SocketAddr,
    config: DeviceConfig,
    stop: Arc<AtomicBool>,
) -> Result<DeviceStats, EmulatorError> {
    FtEmulator::bind(listen, config, DEFAULT_SEED)?.run(stop)
}

/// An emulator serving on its own thread (`FtEmulator::spawn`).
pub struct RunningEmulator {
    addr: SocketAddr,
    wrench: Arc<SharedWrench>,
    control: EmulatorControl,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Result<DeviceStats, EmulatorError>>>,
}

impl RunningEmulator {
    /// Where it listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The wrench it measures (set it from a world).
    pub fn wrench(&self) -> &Arc<SharedWrench> {
        &self.wrench
    }

    /// Fault injection.
    pub fn control(&self) -> &EmulatorControl {
        &self.control
    }

    /// Stops the thread and returns what the device did.
    pub fn stop(mut self) -> Result<DeviceStats, EmulatorError> {
        self.halt().unwrap_or(Ok(DeviceStats::default()))
    }

    fn halt(&mut self) -> Option<Result<DeviceStats, EmulatorError>> {
        self.stop.store(true, Ordering::Relaxed);
        let t = self.thread.take()?;
        Some(t.join().unwrap_or_else(|_| {
            Err(EmulatorError::Socket {
                addr: self.addr,
                source: std::io::Error::other("emulator thread panicked"),
            })
        }))
    }
}

impl Drop for RunningEmulator {
    fn drop(&mut self) {
        let _ = self.halt();
    }
}
