//! `forcegate serve` as a production service: the main multi-thread tokio
//! runtime around the cycle thread.
//!
//! Order of start-up, so a supervisor's `READY=1` means "serving safely":
//! the config is validated and the pre-flight decided by the caller; then the
//! live view binds (`--live`; a bind failure ends the start) and the recorder
//! thread starts (with a recording, or for the live view alone); the
//! RSI socket is bound and the cycle thread started (its real-time set-up is
//! reported at once); a force law waits (bounded) until the sensor streams;
//! the `/metrics` + `/health` server binds (a bind failure ends the start
//! before READY); then `READY=1`, and the control-plane tasks run: the event
//! logger (rate-limited `tracing` lines, forwarding to the recorder's tap),
//! the systemd notifier (`STATUS=` at 1 Hz, `WATCHDOG=1` only while the cycle
//! thread's heartbeat advances). SIGINT or SIGTERM — or the cycle thread
//! ending on its own — stops everything: `STOPPING=1`, the cycle thread joins,
//! the session report is returned. A signal while start-up still waits for the
//! sensor stops at once too (never ready, no `READY=1`), with the report.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use thiserror::Error;

use crate::config::GatewayConfig;
use crate::control::LawKind;
use crate::cycle::event_ring::{EVENT_RING_CAPACITY, EventSink, event_ring};
use crate::cycle::record::CycleRecord;
use crate::ft::SampleRecord;
use crate::gateway::control_plane::events::{DRAIN_PERIOD, EventLogger};
use crate::gateway::control_plane::http::{HttpConfig, HttpError, HttpServer, serve_http};
use crate::gateway::control_plane::systemd::{Notifier, SystemdError};
use crate::gateway::control_plane::telemetry::{Identity, Telemetry, TelemetryInfo};
use crate::gateway::sensor::SensorError;
use crate::gateway::server::{Attachments, Gateway, ServeError, ServeReport};
use crate::platform::clock;
use crate::platform::shutdown::{Reason, Shutdown};
use crate::record::{
    LiveError, LiveServer, LiveStats, Metadata, RecordError, Recorder, RecorderConfig, Target,
};
use crate::rsi::config::RsiConfig;

/// How often the start-up wait for the sensor says it is still waiting.
const SENSOR_WAIT_LOG: Duration = Duration::from_secs(10);

/// What `serve` decided before the service starts.
#[derive(Debug, Clone)]
pub struct ServiceOptions {
    /// Address to bind instead of the config's.
    pub listen: Option<SocketAddr>,
    /// `/metrics` + `/health` address (`[metrics] listen` or `--metrics`).
    pub metrics: Option<SocketAddr>,
    /// The pre-flight verdict (published as a metric and in the report).
    pub preflight_stable: bool,
    /// How long start-up waits for a force law's sensor to stream
    /// (`sensor.startup_wait`).
    pub sensor_wait: Duration,
    /// The live view's address (`[live] listen` or `--live`).
    pub live: Option<SocketAddr>,
    /// The config file the service was started with (the info metric's
    /// `config_file`; `None`: not from a file).
    pub config_file: Option<String>,
}

/// Taps a flight recorder plugs in (all optional), when the caller runs its
/// own recorder (tests); `serve` passes a [`Recording`] instead.
#[derive(Default)]
pub struct RecorderTaps {
    /// Per answered telegram.
    pub cycle_records: Option<(
        rtrb::Producer<CycleRecord>,
        Arc<std::sync::atomic::AtomicU64>,
    )>,
    /// Every RDT record.
    pub sensor_records: Option<rtrb::Producer<SampleRecord>>,
    /// The gateway's events, after the logger saw them.
    pub events: Option<EventSink>,
}

/// The flight recorder `serve` runs for the session(s): started before the
/// gateway (a directory that cannot be written is an error before READY),
/// its drops published as metrics, stopped (summary written) after the cycle
/// thread ends.
pub struct Recording {
    /// Where and how to record.
    pub config: RecorderConfig,
    /// The run's metadata records.
    pub metadata: Metadata,
}

/// Why the service could not start or stopped with an error.
#[derive(Debug, Error)]
pub enum ServiceError {
    /// The control-plane runtime could not be built.
    #[error("cannot start the control-plane runtime")]
    Runtime(#[source] std::io::Error),
    /// The cycle side could not start or failed.
    #[error(transparent)]
    Serve(#[from] ServeError),
    /// The recorder could not start (e.g. the directory is not writable).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The live view could not start (READY is not sent).
    #[error(transparent)]
    Live(#[from] LiveError),
    /// The sensor did not stream in time (READY is not sent).
    #[error("the force law needs a streaming sensor within sensor.startup_wait")]
    Sensor(#[source] SensorError),
    /// The metrics/health server could not bind (READY is not sent).
    #[error(transparent)]
    Http(#[from] HttpError),
    /// systemd could not be told READY.
    #[error(transparent)]
    Systemd(#[from] SystemdError),
    /// Signal handlers could not be installed.
    #[error("cannot install the SIGINT/SIGTERM handlers")]
    Signals(#[source] std::io::Error),
    /// The cycle thread ended on its own: a failure of the RSI socket.
    #[error("the RSI cycle thread ended unexpectedly")]
    CycleEnded,
}

/// The end of a service run.
#[derive(Debug)]
pub struct ServiceOutcome {
    /// The gateway's session report.
    pub report: ServeReport,
    /// The address `/metrics` was served on, if any.
    pub metrics: Option<SocketAddr>,
}

/// Hooks for the caller (the CLI prints the start-up line; tests learn the
/// bound addresses and stop the service).
pub struct ServiceHooks {
    /// Called once serving, with the RSI address and the metrics address.
    pub on_ready: Box<dyn FnOnce(SocketAddr, Option<SocketAddr>) + Send>,
    /// Stop it to stop the service (signals also stop it, with their reason).
    pub shutdown: Shutdown,
    /// Wait for SIGINT/SIGTERM (off in tests that share a process).
    pub signals: bool,
}

impl Default for ServiceHooks {
    fn default() -> Self {
        Self {
            on_ready: Box::new(|_, _| {}),
            shutdown: Shutdown::new(),
            signals: true,
        }
    }
}

/// Runs `serve` until a signal, `hooks.shutdown`, or the cycle thread's end.
pub fn run(
    cfg: &GatewayConfig,
    rsi: &RsiConfig,
    options: ServiceOptions,
    taps: RecorderTaps,
    hooks: ServiceHooks,
) -> Result<ServiceOutcome, ServiceError> {
    run_recording(cfg, rsi, options, taps, None, hooks)
}

/// [`run`] with `serve`'s own recorder (when `recording` is given, `taps` are
/// taken from it).
pub fn run_recording(
    cfg: &GatewayConfig,
    rsi: &RsiConfig,
    options: ServiceOptions,
    mut taps: RecorderTaps,
    recording: Option<Recording>,
    hooks: ServiceHooks,
) -> Result<ServiceOutcome, ServiceError> {
    // The live view binds before anything runs: a bad address ends the start.
    let live = match options.live {
        Some(addr) => {
            let server = LiveServer::start(addr)?;
            tracing::info!(
                "live view on ws://{} (Foxglove: Open connection → Foxglove WebSocket; read-only)",
                server.local_addr()
            );
            Some(server)
        }
        None => None,
    };
    // Without a recording the same recorder thread runs for the live view alone.
    let recording = match recording {
        None if live.is_some() && taps.cycle_records.is_none() => Some(Recording {
            config: RecorderConfig::live_view(cfg),
            metadata: Metadata::new("serve", cfg, ""),
        }),
        None if live.is_some() => {
            tracing::warn!(
                "live view: the caller's own recorder taps are attached, so the live view gets no messages"
            );
            None
        }
        r => r,
    };
    let to_disk = recording
        .as_ref()
        .is_some_and(|r| r.config.target != Target::LiveOnly);
    let recorder = match recording {
        Some(r) => {
            let feed = live.as_ref().map(LiveServer::feed);
            let (recorder, t) = Recorder::start_with_live(r.config, r.metadata, feed)?;
            taps = RecorderTaps {
                cycle_records: Some(t.cycle_records),
                sensor_records: Some(t.sensor_records),
                events: Some(t.events),
            };
            Some(recorder)
        }
        None => None,
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("forcegate-ctl")
        .enable_all()
        .build()
        .map_err(ServiceError::Runtime)?;
    let law = if cfg.script.is_empty() {
        cfg.control.law.name().to_string()
    } else {
        "script".to_string()
    };
    let force_law = cfg.control.law != LawKind::None && cfg.script.is_empty();
    let telemetry = Arc::new(
        Telemetry::new(TelemetryInfo {
            law,
            rsi_cycle: cfg.rsi.cycle,
            sensor_required: force_law,
        })
        .with_identity(identity(cfg, options.config_file.clone())),
    );
    telemetry.store_preflight_stable(options.preflight_stable);
    let options_stable = options.preflight_stable;
    let (sink, source) = event_ring(EVENT_RING_CAPACITY);
    let mut gateway = Gateway::start_with(
        cfg,
        rsi,
        options.listen,
        &hooks.shutdown,
        Attachments {
            runtime: Some(runtime.handle().clone()),
            telemetry: Some(telemetry.clone()),
            events: Some(sink),
            sensor_records: taps.sensor_records,
            cycle_records: taps.cycle_records,
        },
    )?;
    let result = runtime.block_on(serve_control_plane(
        &mut gateway,
        telemetry,
        source,
        taps.events,
        Feeds {
            recorder: recorder.as_ref(),
            to_disk,
            live: live.as_ref(),
        },
        options,
        hooks,
    ));
    // The shutdown order (docs/architecture.md): the cycle thread stops
    // answering (it saw the token stop; asked again here for a start-up that
    // failed), writes its last records and the restart record, and reports;
    // then the sensor task; then the recorder flushes (and the live view ends
    // after it); the caller prints the exit report.
    gateway.request_stop();
    let report = gateway.join();
    runtime.shutdown_timeout(Duration::from_secs(2));
    let recording = match recorder {
        Some(r) => {
            if let Some(h) = report.as_ref().ok().and_then(|r| r.sensor.as_ref()) {
                r.set_sensor_dropped(h.recorder_dropped);
            }
            match r.stop() {
                Ok(stats) => Some(stats),
                Err(e) => {
                    tracing::error!(error = %e, "the recorder did not stop cleanly");
                    None
                }
            }
        }
        None => None,
    };
    // After the recorder: everything it drained was published.
    let live = live.map(|l| LiveStats {
        ring_dropped: recording.as_ref().map_or(0, |s| s.dropped.total()),
        ..l.stop()
    });
    let metrics = result?;
    let mut report = report?;
    report.preflight_stable = Some(options_stable);
    report.recording = recording.filter(|_| to_disk);
    report.live = live;
    Ok(ServiceOutcome { report, metrics })
}

/// What the recorder thread feeds: the files (`to_disk`) and the live view.
struct Feeds<'a> {
    recorder: Option<&'a Recorder>,
    to_disk: bool,
    live: Option<&'a LiveServer>,
}

impl Feeds<'_> {
    /// Their drops and the live view's clients into the telemetry (1 Hz).
    fn publish(&self, telemetry: &Telemetry) {
        let dropped = self.recorder.map_or(0, |r| r.stats().dropped.total());
        if self.to_disk {
            telemetry.store_recorder_drops(dropped);
        }
        if let Some(l) = self.live {
            telemetry.store_live(&LiveStats {
                ring_dropped: dropped,
                ..l.stats()
            });
        }
    }
}

async fn serve_control_plane(
    gateway: &mut Gateway,
    telemetry: Arc<Telemetry>,
    events: crate::cycle::event_ring::EventSource,
    recorder_events: Option<EventSink>,
    feeds: Feeds<'_>,
    options: ServiceOptions,
    hooks: ServiceHooks,
) -> Result<Option<SocketAddr>, ServiceError> {
    // The gateway's token: stopped by `hooks.shutdown` (and so by a signal)
    // or by the cycle thread's own end. Signals are installed first: from here
    // on SIGINT/SIGTERM/SIGHUP stop the service cleanly.
    let shutdown = gateway.shutdown().clone();
    if hooks.signals {
        tokio::spawn(stop_on_signals(hooks.shutdown.clone(), shutdown.clone())?);
    }
    // Monitoring is up before the sensor wait: that is when `/health` has
    // the most to say (503, sensor not streaming).
    let http: Option<HttpServer> = match options.metrics {
        Some(addr) => Some(serve_http(addr, telemetry.clone(), HttpConfig::default()).await?),
        None => None,
    };
    let metrics_addr = http.as_ref().map(HttpServer::local_addr);
    if let Some(sensor) = gateway.sensor() {
        tracing::info!(
            "waiting up to {:?} (sensor.startup_wait) for the sensor at {} to stream (SIGINT/SIGTERM/SIGHUP stops)",
            options.sensor_wait,
            sensor.address()
        );
        // A stop during the wait stops at once: never ready.
        let wait = sensor.streaming(options.sensor_wait);
        tokio::pin!(wait);
        // A person starting the sensor by hand sees that serve is still waiting.
        let started = tokio::time::Instant::now();
        let mut progress = tokio::time::interval_at(started + SENSOR_WAIT_LOG, SENSOR_WAIT_LOG);
        loop {
            tokio::select! {
                r = &mut wait => {
                    r.map_err(ServiceError::Sensor)?;
                    break;
                }
                _ = progress.tick() => {
                    tracing::info!(
                        "still waiting for the sensor at {} to stream ({:.0} s of sensor.startup_wait = {:?})",
                        sensor.address(),
                        started.elapsed().as_secs_f64(),
                        options.sensor_wait
                    );
                }
                () = shutdown.stopped() => {
                    let why = shutdown.reason().unwrap_or(Reason::Requested);
                    tracing::info!(
                        "{why}: stopping before start (still waiting for the sensor to stream; never ready)"
                    );
                    return Ok(None);
                }
            }
        }
    }
    // The logger drains on `wait_for_stop`'s tick: one timer for the control
    // plane while the gateway serves, on a runtime worker.
    let mut logger = EventLogger::new(events).with_telemetry(telemetry.clone());
    if let Some(tap) = recorder_events {
        logger = logger.forward_to(tap);
    }
    let mut notifier = Notifier::from_env(telemetry.clone());
    notifier.ready()?;
    let notifier = tokio::spawn(notifier.run({
        let shutdown = shutdown.clone();
        async move { shutdown.stopped().await }
    }));
    (hooks.on_ready)(gateway.local_addr(), metrics_addr);
    // The watch runs as a task: its timer then wakes one runtime worker, not
    // this thread as well (a `block_on` future's timer costs a cross-thread
    // wake-up and an eventfd write per tick). This thread wakes once a second
    // for the recorder's and the live view's counts, and only when one runs.
    let watch = tokio::spawn(wait_for_stop(shutdown.clone(), logger));
    tokio::pin!(watch);
    let mut second = tokio::time::interval_at(
        tokio::time::Instant::now() + Duration::from_secs(1),
        Duration::from_secs(1),
    );
    let watched = loop {
        tokio::select! {
            r = &mut watch => break r,
            _ = second.tick(), if feeds.recorder.is_some() || feeds.live.is_some() => {
                feeds.publish(&telemetry);
            }
        }
    };
    let logger = match watched {
        Ok(logger) => Some(logger),
        Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
        // Cancelled: the runtime is going down.
        Err(_) => None,
    };
    // STOPPING=1 (the notifier saw the token stop) and the last log lines,
    // then the cycle thread (in `run`).
    let _ = notifier.await;
    if let Some(logger) = logger {
        logger.finish(clock::now());
    }
    if let Some(h) = http {
        h.shutdown().await;
    }
    if shutdown.reason() == Some(Reason::CycleEnded) {
        return Err(ServiceError::CycleEnded);
    }
    Ok(metrics_addr)
}

/// Stops `shutdown` with the first of SIGTERM, SIGINT and SIGHUP (SIGHUP:
/// the terminal or ssh session closed; it stops like SIGTERM, with the Stop
/// sent, the report and `STOPPING=1`, never the default instant death). The
/// handlers are installed when this returns (a signal that arrives before
/// the task runs is kept by its stream); the task ends without a signal once
/// `gateway` (a child of `shutdown`) stopped.
fn stop_on_signals(
    shutdown: Shutdown,
    gateway: Shutdown,
) -> Result<impl Future<Output = ()>, ServiceError> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    use tokio::signal::unix::{SignalKind, signal};
    let on = |n| signal(SignalKind::from_raw(n)).map_err(ServiceError::Signals);
    let (mut term, mut int, mut hup) = (on(SIGTERM)?, on(SIGINT)?, on(SIGHUP)?);
    Ok(async move {
        let sig = tokio::select! {
            Some(()) = term.recv() => SIGTERM,
            Some(()) = int.recv() => SIGINT,
            Some(()) = hup.recv() => SIGHUP,
            () = gateway.stopped() => return,
            else => return,
        };
        shutdown.stop(Reason::Signal(sig));
    })
}

/// Waits for the gateway's token to stop (a signal, `hooks.shutdown`, or the
/// cycle thread's own end), draining the event logger every
/// [`DRAIN_PERIOD`]; hands the logger back.
async fn wait_for_stop(shutdown: Shutdown, mut logger: EventLogger) -> EventLogger {
    // The control plane's only periodic wake-up while the gateway serves: the
    // event ring is drained at a human pace (nothing on the cycle path
    // notifies it), and a stop a signal handler set is seen here too.
    let mut check = tokio::time::interval(DRAIN_PERIOD);
    check.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            () = shutdown.stopped() => break,
            _ = check.tick() => {
                logger.drain(clock::now());
                if shutdown.is_stopped() {
                    break;
                }
            }
        }
    }
    tracing::info!(
        "{}: stopping",
        shutdown.reason().unwrap_or(Reason::Requested)
    );
    logger
}

/// What the info metric and `/health` say about this gateway.
pub fn identity(cfg: &GatewayConfig, config_file: Option<String>) -> Identity {
    let sensor = match (&cfg.sensor.virtual_environment, cfg.sensor.address) {
        (Some(_), _) => "virtual",
        (None, Some(_)) => "ati",
        (None, None) => "none",
    };
    Identity {
        robot_model: cfg.robot.model.name().to_string(),
        config_file: config_file.unwrap_or_default(),
        sensor,
    }
}
