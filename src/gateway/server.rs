//! The gateway process's cycle side: binds the RSI socket, then runs the RSI
//! transport as async tasks on a **current-thread tokio runtime that owns the
//! cycle thread** (best-effort SCHED_FIFO, mlockall, CPU pinning, reported at
//! start). The control plane — signals, metrics, systemd, logs, recording —
//! lives on the caller's multi-thread runtime and talks to the cycle thread
//! only through atomics and the event ring ([`Gateway::take_events`]).
//!
//! No tokio timer paces anything here: the controller's telegrams drive the
//! cycle. The only timer is the ≤ 100 ms heartbeat wake-up that proves the
//! cycle thread alive to the systemd watchdog when no telegrams arrive.

use std::io;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::AtomicU64;
use std::thread::JoinHandle;

use thiserror::Error;

use crate::config::GatewayConfig;
use crate::control::LawKind;
use crate::cycle::CycleOutput;
use crate::cycle::counters::RsiCounters;
use crate::cycle::endpoint::{EndpointError, EndpointStats, RsiEndpoint};
use crate::cycle::event_ring::{EVENT_RING_CAPACITY, EventSink, EventSource, event_ring};
use crate::cycle::record::CycleRecord;
use crate::cycle::turnaround::TurnaroundSummary;
use crate::ft::SampleRecord;
use crate::gateway::control_plane::telemetry::Telemetry;
use crate::gateway::cycle_thread::cycle_io::{CycleSide, GatewayIo};
use crate::gateway::cycle_thread::realtime;
use crate::gateway::cycle_thread::rsi_tcp::{self, TcpStats};
use crate::gateway::cycle_thread::rsi_udp;
use crate::gateway::sensor::source::{self as sensor_source, SensorSource};
use crate::platform::clock;
use crate::platform::shutdown::{Reason, Shutdown};
use crate::rsi::config::{Protocol, RsiConfig};
use crate::rsi::session::SessionStats;

/// Why the gateway could not start or stopped with an error.
#[derive(Debug, Error)]
pub enum ServeError {
    /// The RSI socket could not be bound.
    #[error("cannot bind the RSI {protocol} socket to {addr}")]
    Bind {
        /// UDP or TCP.
        protocol: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// The RSI socket failed while serving, or the runtime could not be built.
    #[error("RSI socket")]
    Io(#[from] io::Error),
    /// The configs do not fit together.
    #[error(transparent)]
    Endpoint(#[from] EndpointError),
    /// The law needs a sensor but none is configured.
    #[error(
        "control.law = {law} needs a force sensor: set sensor.address or pass --sensor (or --virtual-environment FILE)"
    )]
    NoSensor {
        /// The configured law (`control.law` as written).
        law: &'static str,
    },
    /// The sensor client could not start.
    #[error(transparent)]
    Sensor(#[from] crate::gateway::sensor::SensorError),
    /// The virtual environment file (`sensor.virtual_environment`) is unusable.
    #[error("sensor.virtual_environment")]
    VirtualEnvironment(#[source] crate::config::ConfigError),
    /// The virtual environment's sensor model does not fit `[sensor.processing]`.
    #[error("sensor.virtual_environment: the sensor model")]
    VirtualSensor(#[source] crate::ft::processing::ProcessingError),
    /// A virtual environment and a sensor address are exclusive.
    #[error(
        "sensor.virtual_environment = {file} cannot be used together with sensor.address = {address}: remove one of them"
    )]
    VirtualAndSensor {
        /// The virtual environment file.
        file: String,
        /// The sensor's address.
        address: SocketAddr,
    },
    /// The cycle thread panicked (a bug; reported, never silent).
    #[error("the RSI cycle thread panicked")]
    Panicked,
}

/// Everything the gateway counted, for the operator and tests.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ServeReport {
    /// IPOC session counters (cumulative over sessions).
    pub session: SessionStats,
    /// Invalid telegrams, strangers, provisional and clipped replies.
    pub endpoint: EndpointStats,
    /// TCP connection counters (TCP only).
    pub tcp: Option<TcpStats>,
    /// Receive → send turnaround.
    pub turnaround: TurnaroundSummary,
    /// The controller's IP, once a session began.
    pub controller: Option<IpAddr>,
    /// The controller's address (IP and port / connection) of the last session.
    pub peer: Option<SocketAddr>,
    /// Last correction sent (absolute), mm / deg.
    pub last_correction: [f64; 6],
    /// Last actual pose reported by the robot.
    pub last_pose: Option<[f64; 6]>,
    /// Most recent telegram rejection.
    pub last_error: Option<String>,
    /// Real-time set-up refusals (also logged at start).
    pub warnings: Vec<String>,
    /// Sensor stream health at the end (if a sensor was used).
    pub sensor: Option<crate::ft::health::HealthSnapshot>,
    /// Events the control plane's ring had no room for.
    pub events_dropped: u64,
    /// The pre-flight verdict `serve` started with (`None`: not analysed,
    /// e.g. law `none`, or a gateway started by a tool).
    pub preflight_stable: Option<bool>,
    /// What the flight recorder wrote (`serve` with `[record] dir`).
    pub recording: Option<crate::record::RecorderStats>,
    /// What the live view (`--live`) published.
    pub live: Option<crate::record::LiveStats>,
    /// The cell the online identification learnt (T_Rob, T_d, c_E with their
    /// uncertainty), when it runs (approach compensation or adaptive gains).
    pub cell_estimate: Option<crate::ident::CellEstimate>,
}

impl ServeReport {
    /// The RSI counters, in the shape `/metrics` and `/health` read.
    pub fn counters(&self) -> RsiCounters {
        RsiCounters::from_stats(&self.session, &self.endpoint)
    }
}

/// What the production runtime plugs into the cycle thread; every part is
/// optional, so tests and tools can start a bare gateway.
#[derive(Default)]
pub struct Attachments {
    /// The control-plane runtime the sensor task runs on; `None`: the gateway
    /// owns a one-worker runtime for it.
    pub runtime: Option<tokio::runtime::Handle>,
    /// Published for `/metrics`, `/health` and systemd.
    pub telemetry: Option<Arc<Telemetry>>,
    /// Where the cycle's events go; `None`: a ring whose consumer
    /// [`Gateway::take_events`] hands out.
    pub events: Option<EventSink>,
    /// Every decoded RDT record, for the recorder.
    pub sensor_records: Option<rtrb::Producer<SampleRecord>>,
    /// One record per answered telegram, for the recorder, with its drop counter.
    pub cycle_records: Option<(rtrb::Producer<CycleRecord>, Arc<AtomicU64>)>,
}

enum Transport {
    Udp(std::net::UdpSocket),
    Tcp(std::net::TcpListener),
}

/// A running gateway.
pub struct Gateway {
    local: SocketAddr,
    /// A child of the caller's token: the caller's stop reaches the cycle
    /// thread; the gateway's own (`request_stop`, the thread's end) does not
    /// stop the caller.
    shutdown: Shutdown,
    thread: Option<JoinHandle<Result<ServeReport, ServeError>>>,
    sensor: Option<crate::gateway::sensor::SensorClient>,
    /// Runs the sensor task when no control-plane runtime was attached.
    sensor_runtime: Option<tokio::runtime::Runtime>,
    events: Option<EventSource>,
    warnings: Vec<String>,
}

impl Gateway {
    /// Binds and starts the cycle thread. `listen` overrides the config.
    pub fn start(
        cfg: &GatewayConfig,
        rsi: &RsiConfig,
        listen: Option<SocketAddr>,
    ) -> Result<Self, ServeError> {
        Self::start_with(cfg, rsi, listen, &Shutdown::new(), Attachments::default())
    }

    /// The production start: the control plane's runtime, telemetry, event
    /// sink and recorder taps attached; the cycle thread stops when `shutdown`
    /// does (or when [`request_stop`](Self::request_stop) is called).
    pub fn start_with(
        cfg: &GatewayConfig,
        rsi: &RsiConfig,
        listen: Option<SocketAddr>,
        shutdown: &Shutdown,
        attach: Attachments,
    ) -> Result<Self, ServeError> {
        let addr = listen
            .or(cfg.rsi.listen)
            .unwrap_or_else(|| SocketAddr::new(IpAddr::V4(rsi.ip), rsi.port));
        let transport = match rsi.protocol {
            Protocol::Udp => {
                Transport::Udp(rsi_udp::bind(addr).map_err(|source| ServeError::Bind {
                    protocol: "UDP",
                    addr,
                    source,
                })?)
            }
            Protocol::Tcp => {
                Transport::Tcp(rsi_tcp::bind(addr).map_err(|source| ServeError::Bind {
                    protocol: "TCP",
                    addr,
                    source,
                })?)
            }
        };
        let local = match &transport {
            Transport::Udp(s) => s.local_addr()?,
            Transport::Tcp(l) => l.local_addr()?,
        };
        let endpoint = RsiEndpoint::new(rsi, cfg)?;
        let mut sensor_runtime = None;
        let (client, sensor) = match (cfg.sensor.address, &cfg.sensor.virtual_environment) {
            (Some(address), Some(file)) => {
                return Err(ServeError::VirtualAndSensor {
                    file: file.display().to_string(),
                    address,
                });
            }
            (None, Some(file)) => {
                let env = crate::sim::virtual_env::VirtualEnvironment::load(file)
                    .map_err(ServeError::VirtualEnvironment)?;
                let v = crate::sim::virtual_env::VirtualSensor::new(&env, cfg)
                    .map_err(ServeError::VirtualSensor)?;
                (None, SensorSource::Virtual(Box::new(v)))
            }
            (Some(addr), None) => {
                let handle = match attach.runtime {
                    Some(h) => h,
                    None => {
                        // One worker is plenty for one UDP socket and its timers.
                        let runtime = tokio::runtime::Builder::new_multi_thread()
                            .worker_threads(1)
                            .thread_name("ft-sensor")
                            .enable_all()
                            .build()?;
                        let h = runtime.handle().clone();
                        sensor_runtime = Some(runtime);
                        h
                    }
                };
                let (client, reader) =
                    sensor_source::start(addr, &cfg.sensor, &handle, attach.sensor_records)?;
                (Some(client), SensorSource::Rdt(reader))
            }
            (None, None) if cfg.control.law != LawKind::None && cfg.script.is_empty() => {
                return Err(ServeError::NoSensor {
                    law: cfg.control.law.name(),
                });
            }
            (None, None) => (None, SensorSource::None),
        };
        let (sink, source) = match attach.events {
            Some(sink) => (sink, None),
            None => {
                let (sink, source) = event_ring(EVENT_RING_CAPACITY);
                (sink, Some(source))
            }
        };
        let mut endpoint = endpoint;
        let state = crate::gateway::cycle_thread::restart_state::start(
            cfg,
            rsi.protocol,
            addr,
            &mut endpoint,
        );
        let mut io = GatewayIo::new(sensor);
        io.state = state;
        io.events = Some(sink);
        io.telemetry = attach.telemetry;
        if let Some((ring, dropped)) = attach.cycle_records {
            io.records = Some(ring);
            io.records_dropped = dropped;
        }
        let side = CycleSide { endpoint, io };
        let rt = cfg.rsi.realtime.clone();
        let shutdown = shutdown.child();
        let signal = shutdown.clone();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("rsi-cycle".into())
            .spawn(move || {
                // However the body ends, a panic included: the gateway's
                // token says so (the first reason stays: a stop asked for
                // before is not turned into a failure).
                let _ended = StopOnDrop(signal.clone());
                let warnings = realtime::apply(&rt);
                let _ = ready_tx.send(warnings.clone());
                cycle_thread(transport, side, signal, warnings)
            })?;
        // The real-time set-up happens on the cycle thread itself; its
        // refusals are reported now, once, not at shutdown.
        let warnings = ready_rx.recv().unwrap_or_default();
        for w in &warnings {
            tracing::warn!("{w}");
        }
        Ok(Self {
            local,
            shutdown,
            thread: Some(thread),
            sensor: client,
            sensor_runtime,
            events: source,
            warnings,
        })
    }

    /// The bound address (useful with port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The cycle thread's events, for one consumer, when no sink was attached.
    pub fn take_events(&mut self) -> Option<EventSource> {
        self.events.take()
    }

    /// The sensor client, if the law uses one.
    pub fn sensor(&self) -> Option<&crate::gateway::sensor::SensorClient> {
        self.sensor.as_ref()
    }

    /// What the real-time set-up of the cycle thread was refused (SCHED_FIFO,
    /// mlockall, pinning), known when `start` returns (and logged then, once).
    pub fn realtime_warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Whether the cycle thread has ended on its own (an I/O failure of the
    /// RSI socket itself): the caller must stop and report, not sit silently.
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// The gateway's token: stopped by the caller's, by
    /// [`request_stop`](Self::request_stop), or with
    /// [`Reason::CycleEnded`] when the cycle thread ends on its own.
    pub fn shutdown(&self) -> &Shutdown {
        &self.shutdown
    }

    /// Asks the cycle thread to stop, at once.
    pub fn request_stop(&self) {
        self.shutdown.stop(Reason::Requested);
    }

    /// Stops the cycle thread and returns its report.
    pub fn stop(mut self) -> Result<ServeReport, ServeError> {
        self.request_stop();
        self.join()
    }

    /// Waits for the cycle thread to end (after a stop was asked for).
    pub fn join(&mut self) -> Result<ServeReport, ServeError> {
        let mut report = match self.thread.take() {
            Some(t) => t.join().map_err(|_| ServeError::Panicked)?,
            None => Ok(ServeReport::default()),
        };
        if let Some(client) = self.sensor.take() {
            // The sensor outlives the cycle thread by a few records (which the
            // recorder gets): the report counts them too.
            let last = client.stop()?;
            if let (Ok(r), Some(last)) = (report.as_mut(), last)
                && r.sensor.is_some()
            {
                r.sensor = Some(last);
            }
        }
        report
    }
}

impl Drop for Gateway {
    fn drop(&mut self) {
        self.request_stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(client) = self.sensor.take() {
            let _ = client.stop();
        }
        if let Some(runtime) = self.sensor_runtime.take() {
            // Never blocks, so a Gateway may be dropped inside async code too.
            runtime.shutdown_background();
        }
    }
}

/// Stops its token with [`Reason::CycleEnded`] when dropped.
struct StopOnDrop(Shutdown);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.stop(Reason::CycleEnded);
    }
}

/// The cycle thread's body: its own current-thread runtime, the transport's
/// tasks, and the report when they end.
fn cycle_thread(
    transport: Transport,
    mut side: CycleSide,
    stop: Shutdown,
    warnings: Vec<String>,
) -> Result<ServeReport, ServeError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .enable_time()
        .build()?;
    let mut tcp = TcpStats::default();
    let is_tcp = matches!(transport, Transport::Tcp(_));
    let served: io::Result<()> = runtime.block_on(async {
        match transport {
            Transport::Udp(s) => {
                let socket = tokio::net::UdpSocket::from_std(s)?;
                rsi_udp::serve(socket, &mut side, stop).await
            }
            Transport::Tcp(l) => {
                let listener = tokio::net::TcpListener::from_std(l)?;
                rsi_tcp::serve(listener, &mut side, stop, &mut tcp).await
            }
        }
    });
    drop(runtime);
    served?;
    side.io.close_state(clock::now(), &side.endpoint);
    side.tick();
    let CycleSide {
        endpoint: e,
        io: mut r,
    } = side;
    let (state, out): (_, CycleOutput) = e.last();
    let sensor = r.sensor.read(clock::now()).1;
    let peer = e.peer();
    Ok(ServeReport {
        session: e.session_stats(),
        endpoint: e.stats(),
        tcp: is_tcp.then_some(tcp),
        turnaround: r.turnaround.summary(),
        controller: peer.map(|p| p.ip()),
        peer,
        last_correction: out.absolute,
        last_pose: state.actual,
        last_error: e.last_error().map(|e| e.to_string()),
        warnings,
        sensor,
        events_dropped: r.events_dropped(),
        preflight_stable: None,
        recording: None,
        live: None,
        cell_estimate: e.cell_estimate(),
    })
}
