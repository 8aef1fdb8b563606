//! The F/T sensor client: an async tokio task around the sans-IO [`RdtClient`] that keeps
//! an RDT stream alive and hands the newest sample, the mean since the previous read and
//! the stream health to the RSI cycle.
//!
//! Where the existing drivers fail (reference notes §2), this one:
//! - never blocks the control loop: the cycle reads a wait-free triple buffer
//!   (`triple_buffer` crate over the plain [`Published`] value);
//! - is **pinned** to the sensor: its socket is `connect()`ed to the configured address and
//!   port, so the kernel drops datagrams from anyone else (another port of the sensor's IP
//!   included). The configured address must therefore be the one the device *streams
//!   from*; ATI boxes answer from the port they receive on (49152);
//! - re-sends the start command with exponential backoff while no accepted data arrives
//!   (capped at `max_hold / 4`), and at once when the cycle asks
//!   ([`SensorHandle::request_restart`], a new RSI session);
//! - never presents stale or implausible data as fresh: each reading says whether it is
//!   `usable`; suspect and out-of-order records are counted, never used;
//! - decodes buffered datagrams (any multiple of 36 bytes), counts malformed ones;
//! - gives a decimated mean of *all* samples since the previous read, not one sample in N;
//! - optionally pushes every decoded record into an `rtrb` ring for the recorder (drop and
//!   count when full, never wait).
//!
//! Timers here are tokio's: they pace re-sends and timeouts, never a cycle.
pub mod source;

use std::io::ErrorKind;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::sync::Notify;

use crate::ft::client::{
    ClientConfig, DEFAULT_BACKOFF_INITIAL_NS, DEFAULT_BACKOFF_MAX_NS,
    DEFAULT_RESTART_AFTER_REJECTED, Published, RdtClient, SampleRecord,
};
use crate::ft::health::{HealthConfig, HealthSnapshot, UsabilityPolicy, usable};
use crate::ft::rdt::{Calibration, Command};
use crate::ft::{Sample, Wrench};
use crate::platform::clock;
use crate::platform::shutdown::{Reason, Shutdown};
use crate::time::{Mono, Nanos};

/// Errors of the sensor client; each names the sensor address.
#[derive(Debug, thiserror::Error)]
pub enum SensorError {
    /// The local UDP socket could not be opened.
    #[error("F/T sensor {addr}: cannot open a local UDP socket")]
    Bind {
        /// The sensor's address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The socket could not be connected (pinned) to the sensor's address.
    #[error("F/T sensor {addr}: cannot connect the UDP socket to the sensor address")]
    Connect {
        /// The sensor's address.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    #[error(
        "F/T sensor {addr}: software tare got {got} of {wanted} usable samples within \
         {timeout:?} (received {received} records; is the sensor streaming and status clean?)"
    )]
    /// The start-up software tare did not collect its samples in time.
    TareTimeout {
        /// The sensor's address.
        addr: SocketAddr,
        /// Usable samples collected.
        got: u32,
        /// Samples asked for (`tare_samples`).
        wanted: u32,
        /// Records received in all.
        received: u64,
        /// How long it waited.
        timeout: Duration,
    },
    #[error(
        "F/T sensor {addr}: no usable sample within {timeout:?} after {requests} start \
         requests (received {received} records; wrong address or port, sensor off, or UDP \
         blocked?)"
    )]
    /// No usable sample arrived in time (the wait before READY).
    NotStreaming {
        /// The sensor's address.
        addr: SocketAddr,
        /// How long it waited.
        timeout: Duration,
        /// Records received in all.
        received: u64,
        /// Start commands sent.
        requests: u32,
    },
    /// The sensor task is gone.
    #[error("F/T sensor {addr}: the sensor task has ended (runtime shut down or task panicked)")]
    TaskEnded {
        /// The sensor's address.
        addr: SocketAddr,
    },
    /// The sensor task did not end when asked.
    #[error("F/T sensor {addr}: the sensor task did not stop within {timeout:?}")]
    StopTimeout {
        /// The sensor's address.
        addr: SocketAddr,
        /// How long it waited.
        timeout: Duration,
    },
}

/// Sensor client settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// The sensor's RDT address (port 49152 by default on the device). The socket is
    /// connected to it: it must be the address the device streams *from*.
    pub address: SocketAddr,
    /// Counts per N / N·m.
    pub calibration: Calibration,
    /// Model, staleness, rate window, suspect-jump rule.
    pub health: HealthConfig,
    /// Silence after which the start command is re-sent first (default 50 ms); doubled
    /// after each unanswered re-send up to the cap. Must exceed the datagram period.
    pub backoff_initial: Duration,
    /// Configured longest interval between re-sends (default 100 ms); the cap used is
    /// `min(backoff_max, max_hold / 4)`.
    pub backoff_max: Duration,
    /// The cycle's `sensor.max_hold`, if a cycle reads this sensor.
    pub max_hold: Option<Duration>,
    /// Consecutive out-of-order / suspect records that make the client resync (default 50).
    pub restart_after_rejected: u32,
    /// Samples averaged for the software tare at start (0 = no tare).
    pub tare_samples: u32,
    /// How long [`SensorClient::start`] may wait for the tare samples.
    pub startup_timeout: Duration,
    /// Send 0x0042 (set software bias on the device) before streaming.
    pub hardware_bias: bool,
    /// Start command: `StartRealtime` (0x0002, default) or `StartBuffered` (0x0003, bursts
    /// of the device's RDT buffer size; higher latency, fewer datagrams).
    pub stream_command: Command,
}

impl SensorConfig {
    /// Defaults for a sensor at `address`.
    pub fn new(address: SocketAddr) -> SensorConfig {
        SensorConfig {
            address,
            calibration: Calibration::default(),
            health: HealthConfig::default(),
            backoff_initial: DEFAULT_BACKOFF_INITIAL_NS.as_duration(),
            backoff_max: DEFAULT_BACKOFF_MAX_NS.as_duration(),
            max_hold: None,
            restart_after_rejected: DEFAULT_RESTART_AFTER_REJECTED,
            tare_samples: 0,
            startup_timeout: Duration::from_secs(2),
            hardware_bias: false,
            stream_command: Command::StartRealtime,
        }
    }

    fn client_config(&self) -> ClientConfig {
        ClientConfig {
            calibration: self.calibration,
            health: self.health,
            stream_command: self.stream_command,
            sample_count: 0,
            set_bias_first: self.hardware_bias,
            backoff_initial_ns: Nanos::from_duration(self.backoff_initial),
            backoff_max_ns: Nanos::from_duration(self.backoff_max),
            max_hold_ns: self.max_hold.map(Nanos::from_duration),
            restart_after_rejected: self.restart_after_rejected,
            tare_samples: self.tare_samples,
        }
    }
}

/// What the RSI cycle gets from one [`SensorHandle::read`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorReading {
    /// The newest accepted sample (tare subtracted), however old.
    pub latest: Option<Sample>,
    /// Mean of the good samples (new measurement, acceptable status) received since the
    /// previous read, tare subtracted; None if there were none.
    pub mean: Option<Wrench>,
    /// Number of samples in `mean`.
    pub count: u32,
    /// Stream health; `age_ns` is computed at the read's `now`.
    pub health: HealthSnapshot,
    /// `latest` is fresh, status-acceptable and finite, and no device-side bias was lost.
    pub usable: bool,
    /// The device restarted after `hardware_bias` was applied: its bias is gone, so every
    /// value is offset by the old bias. Latched (readings stay unusable): re-biasing
    /// automatically could zero a contact force, so this needs a deliberate restart.
    pub bias_lost: bool,
}

/// Where start-up stands, for the bounded waits of [`SensorClient`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Progress {
    /// A usable (accepted, status-acceptable, finite) sample arrived.
    usable_seen: bool,
    /// The software tare, once complete (zero when none is asked).
    tare: Option<Wrench>,
    tare_got: u32,
    received: u64,
    requests: u32,
    /// The stream's counters as the task ended (after its last record): what a
    /// run's report gives, so it counts every record the recorder was handed.
    final_health: Option<HealthSnapshot>,
    /// The task is gone.
    ended: bool,
}

impl Progress {
    fn ready(&self) -> bool {
        self.usable_seen && self.tare.is_some()
    }
}

/// What the handle, the client and the task share. Everything the cycle thread touches
/// is an atomic or `Notify::notify_one` (no allocation).
struct Signals {
    /// Wakes the task for `restart` or `shutdown`.
    wake: Notify,
    restart: AtomicBool,
    shutdown: Shutdown,
    progress: Mutex<Progress>,
    /// For blocking waiters.
    progress_changed: Condvar,
    /// For async waiters.
    progress_notify: Notify,
}

impl Signals {
    fn lock(&self) -> MutexGuard<'_, Progress> {
        // A poisoned lock only means a waiter panicked; the value is still a plain copy.
        self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn progress(&self) -> Progress {
        *self.lock()
    }

    fn update(&self, f: impl FnOnce(&mut Progress)) {
        let mut p = self.lock();
        let before = *p;
        f(&mut p);
        if *p != before {
            drop(p);
            self.progress_changed.notify_all();
            self.progress_notify.notify_waiters();
        }
    }

    fn wait_blocking(&self, timeout: Duration, done: impl Fn(&Progress) -> bool) -> Progress {
        let guard = self.lock();
        let (p, _) = self
            .progress_changed
            .wait_timeout_while(guard, timeout, |p| !done(p) && !p.ended)
            .unwrap_or_else(|e| e.into_inner());
        *p
    }

    async fn wait_async(&self, timeout: Duration, done: impl Fn(&Progress) -> bool) -> Progress {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            // Register before looking, so a change between the look and the wait is seen.
            let notified = self.progress_notify.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            let p = self.progress();
            if done(&p) || p.ended {
                return p;
            }
            if tokio::time::timeout_at(deadline, notified).await.is_err() {
                return self.progress();
            }
        }
    }

    fn wake(&self) {
        self.wake.notify_one();
    }
}

/// The cycle thread's end. `read` never blocks, never allocates, never locks.
pub struct SensorHandle {
    output: triple_buffer::Output<Published>,
    prev_sums: [i64; 6],
    prev_count: u64,
    calibration: Calibration,
    tare: Wrench,
    policy: UsabilityPolicy,
    signals: Arc<Signals>,
}

impl SensorHandle {
    /// The newest sample, the mean since the previous call, and the health at `now`.
    /// Wait-free: one atomic swap in the triple buffer, then arithmetic on a copy.
    pub fn read(&mut self, now: Mono) -> SensorReading {
        let p = *self.output.read();
        let mut diff = [0i64; 6];
        for ((d, &s), &prev) in diff.iter_mut().zip(&p.sums).zip(&self.prev_sums) {
            *d = s.wrapping_sub(prev);
        }
        let count = p.sum_count.wrapping_sub(self.prev_count);
        self.prev_sums = p.sums;
        self.prev_count = p.sum_count;
        let mean = (count > 0).then(|| {
            let n = count as f64;
            let cal = &self.calibration;
            let mut w = [0.0; 6];
            for (i, (v, &d)) in w.iter_mut().zip(&diff).enumerate() {
                let per = if i < 3 {
                    cal.counts_per_force
                } else {
                    cal.counts_per_torque
                };
                *v = d as f64 / n / per;
            }
            Wrench::from(w) - self.tare
        });
        let mut health = p.health;
        health.age_ns = p.last_rx_ns.map(|t| now.saturating_since(t));
        let usable = !p.bias_lost
            && p.latest
                .is_some_and(|s| usable(now, &s, health.ft_stalled, &self.policy));
        SensorReading {
            latest: p.latest,
            mean,
            count: u32::try_from(count).unwrap_or(u32::MAX),
            health,
            usable,
            bias_lost: p.bias_lost,
        }
    }

    /// Asks the sensor task to re-send the start command at once (a new RSI session must
    /// not wait for a backoff that grew while nobody needed the sensor). Safe from any
    /// thread, tokio or not; allocates nothing: an atomic store and `Notify::notify_one`
    /// (which takes tokio's short internal waiter lock once to wake the task: call it per
    /// session, not per cycle).
    pub fn request_restart(&self) {
        self.signals.restart.store(true, Ordering::Release);
        self.signals.wake();
    }

    /// The software tare subtracted from every value (zero when none was taken).
    pub fn tare(&self) -> Wrench {
        self.tare
    }
}

/// The sensor task's state.
struct Task {
    address: SocketAddr,
    socket: UdpSocket,
    client: RdtClient,
    input: triple_buffer::Input<Published>,
    recorder: Option<rtrb::Producer<SampleRecord>>,
    recorder_dropped: u64,
    signals: Arc<Signals>,
    /// Told once the task has sent Stop and is about to end.
    done: SyncSender<()>,
    /// Start-up waits are over (ready or given up): progress no longer needs updates.
    ready: bool,
    /// Counters and newest arrival as of the last publication, to log transitions only.
    logged: HealthSnapshot,
    logged_rx: Option<Mono>,
    /// Re-sending after silence (logged once per silent spell).
    silent: bool,
}

/// How many queued datagrams one wake-up drains before publishing (bounded work, so a
/// flood cannot delay publication or the timers indefinitely).
const DRAIN_MAX: usize = 64;
/// Pause after an unexpected socket error, so a persistent one cannot spin the task.
const ERROR_PAUSE: Duration = Duration::from_millis(5);
/// Bound of [`SensorClient::stop`].
const STOP_TIMEOUT: Duration = Duration::from_secs(2);

enum Wake {
    Signal,
    Timer,
    Datagram(std::io::Result<(usize, SocketAddr)>),
}

impl Task {
    async fn run(mut self) {
        let mut buf = vec![0u8; 65_536];
        loop {
            let now = clock::now();
            if self.signals.shutdown.is_stopped() {
                self.client.stop();
            }
            if self.signals.restart.swap(false, Ordering::AcqRel) {
                tracing::debug!(sensor = %self.address, "restart requested: re-sending start");
                self.client.restart_stream(now);
            }
            self.transmit(now).await;
            self.publish(clock::now());
            let at = match self.client.poll_timeout() {
                Some(at) => Some(at),
                None if self.signals.shutdown.is_stopped() => break, // Stop sent
                // Nothing timed is pending (a client streaming until stopped always has a
                // re-send deadline); wait for data or a signal only.
                None => None,
            };
            let wait = at.map_or(Duration::ZERO, |at| {
                at.saturating_since(clock::now()).as_duration()
            });
            let wake = tokio::select! {
                biased;
                () = self.signals.wake.notified() => Wake::Signal,
                r = self.socket.recv_from(&mut buf) => Wake::Datagram(r),
                () = tokio::time::sleep(wait), if at.is_some() => Wake::Timer,
            };
            match wake {
                Wake::Signal | Wake::Timer => {}
                Wake::Datagram(first) => self.receive(first, &mut buf).await,
            }
        }
        let last = self.publish(clock::now());
        self.signals.update(|p| {
            p.final_health = Some(last);
            p.ended = true;
        });
        let _ = self.done.try_send(());
    }

    /// Handles the datagram that woke the task and drains what else is queued.
    async fn receive(&mut self, first: std::io::Result<(usize, SocketAddr)>, buf: &mut [u8]) {
        let mut next = Some(first);
        let mut handled = 0;
        while let Some(r) = next.take() {
            match r {
                Ok((len, from)) => {
                    let now = clock::now();
                    if from == self.address {
                        self.on_datagram(now, buf.get(..len).unwrap_or(&[]));
                    } else {
                        self.client.on_foreign();
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                // ICMP port unreachable for our own request: nobody listens there (yet).
                // One error per ICMP, so this cannot spin; the backoff asks again.
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => self.client.on_refused(),
                Err(e) => {
                    tracing::debug!(sensor = %self.address, error = %e, "receive failed");
                    tokio::time::sleep(ERROR_PAUSE).await;
                    return;
                }
            }
            handled += 1;
            if handled < DRAIN_MAX {
                next = Some(self.socket.try_recv_from(buf));
            }
        }
    }

    fn on_datagram(&mut self, now: Mono, bytes: &[u8]) {
        let recorder = &mut self.recorder;
        let dropped = &mut self.recorder_dropped;
        let result = self.client.handle_datagram_with(now, bytes, |rec| {
            if let Some(ring) = recorder.as_mut() {
                if ring.push(*rec).is_err() {
                    *dropped += 1;
                }
            }
        });
        if let Err(e) = result {
            tracing::debug!(sensor = %self.address, error = %e, "malformed RDT datagram");
        }
    }

    async fn transmit(&mut self, now: Mono) {
        while let Some(req) = self.client.poll_transmit(now) {
            match self.socket.send(&req.encode()).await {
                Ok(_) => {}
                Err(e) if e.kind() == ErrorKind::ConnectionRefused => self.client.on_refused(),
                // A failed start is retried by the backoff like a lost one.
                Err(e) => tracing::debug!(
                    sensor = %self.address, command = ?req.command, error = %e, "send failed"
                ),
            }
        }
    }

    /// Hands the stream's state to the cycle thread; returns its counters.
    fn publish(&mut self, now: Mono) -> HealthSnapshot {
        let mut p = self.client.published(now);
        p.health.recorder_dropped = self.recorder_dropped;
        self.log_transitions(&p);
        self.input.write(p);
        if !self.ready {
            let policy = self.client.config().health.policy;
            let usable_seen = p
                .latest
                .is_some_and(|s| policy.status_ok(s.status) && s.wrench.is_finite());
            let (tare, tare_got, requests) = (
                self.client.tare(),
                self.client.tare_progress(),
                self.client.requests(),
            );
            self.signals.update(|q| {
                q.usable_seen |= usable_seen;
                q.tare = tare;
                q.tare_got = tare_got;
                q.received = p.health.received;
                q.requests = requests;
            });
            self.ready = self.signals.progress().ready();
        }
        p.health
    }

    /// One line per state change, never per record.
    fn log_transitions(&mut self, p: &Published) {
        let (h, was, addr) = (&p.health, self.logged, self.address);
        let fresh_data = p.last_rx_ns != self.logged_rx;
        if self.logged_rx.is_none() && fresh_data {
            tracing::info!(sensor = %addr, "F/T sensor streaming");
        }
        if h.reconnects > was.reconnects && !self.silent {
            self.silent = true;
            tracing::warn!(sensor = %addr, "F/T sensor silent: re-sending the start command");
        } else if self.silent && fresh_data {
            self.silent = false;
            tracing::info!(sensor = %addr, lost = h.lost, "F/T sensor streaming again");
        }
        if h.resyncs > was.resyncs {
            tracing::warn!(
                sensor = %addr, out_of_order = h.out_of_order, suspect = h.suspect,
                "F/T sensor: run of out-of-order or suspect records, stream restarted"
            );
        }
        if h.suspect > was.suspect && was.suspect == 0 {
            tracing::warn!(sensor = %addr, "F/T sensor: implausible rdt_sequence jump ignored");
        }
        self.logged = *h;
        self.logged_rx = p.last_rx_ns;
    }
}

impl Drop for Task {
    fn drop(&mut self) {
        // Also when the runtime drops the task unfinished: waiters must not hang.
        self.signals.update(|p| p.ended = true);
    }
}

/// The running client. Dropping it asks the task to send Stop and end (without waiting);
/// [`SensorClient::stop`] waits for it.
pub struct SensorClient {
    address: SocketAddr,
    local_addr: SocketAddr,
    signals: Arc<Signals>,
    done: Receiver<()>,
    tare_samples: u32,
}

fn unspecified(addr: &SocketAddr) -> IpAddr {
    match addr {
        SocketAddr::V4(_) => Ipv4Addr::UNSPECIFIED.into(),
        SocketAddr::V6(_) => Ipv6Addr::UNSPECIFIED.into(),
    }
}

impl SensorClient {
    /// Opens a UDP socket connected to `config.address`, spawns the sensor task on
    /// `runtime` (which sends set-bias if configured, then the start command) and returns
    /// the client and the cycle's handle. With `tare_samples > 0` it blocks until the
    /// software tare is taken (bounded by `startup_timeout`; the tare samples are not part
    /// of the handle's first mean); otherwise it returns at once — use
    /// [`SensorClient::wait_streaming`] or [`SensorClient::streaming`] to wait for data.
    ///
    /// `recorder`, if given, receives every decoded record (accepted or not); when it is
    /// full the record is dropped and counted (`health.recorder_dropped`).
    ///
    /// Call it from outside `runtime`'s own threads when a tare is asked (it blocks).
    pub fn start(
        config: SensorConfig,
        runtime: &tokio::runtime::Handle,
        recorder: Option<rtrb::Producer<SampleRecord>>,
    ) -> Result<(SensorClient, SensorHandle), SensorError> {
        let addr = config.address;
        let bind_err = |source| SensorError::Bind { addr, source };
        let std_socket = std::net::UdpSocket::bind((unspecified(&addr), 0)).map_err(bind_err)?;
        // Pinned: the kernel now delivers only datagrams from exactly this address.
        std_socket
            .connect(addr)
            .map_err(|source| SensorError::Connect { addr, source })?;
        std_socket.set_nonblocking(true).map_err(bind_err)?;
        let local_addr = std_socket.local_addr().map_err(bind_err)?;
        let socket = {
            let _in_runtime = runtime.enter();
            UdpSocket::from_std(std_socket).map_err(bind_err)?
        };
        let signals = Arc::new(Signals {
            wake: Notify::new(),
            restart: AtomicBool::new(false),
            shutdown: Shutdown::new(),
            progress: Mutex::new(Progress::default()),
            progress_changed: Condvar::new(),
            progress_notify: Notify::new(),
        });
        let (input, mut output) = triple_buffer::triple_buffer(&Published::default());
        let (done_tx, done) = sync_channel(1);
        let task = Task {
            address: addr,
            socket,
            client: RdtClient::new(config.client_config()),
            input,
            recorder,
            recorder_dropped: 0,
            signals: Arc::clone(&signals),
            done: done_tx,
            ready: false,
            logged: HealthSnapshot::default(),
            logged_rx: None,
            silent: false,
        };
        tracing::info!(sensor = %addr, local = %local_addr, "F/T sensor client starting");
        runtime.spawn(task.run());
        let client = SensorClient {
            address: addr,
            local_addr,
            signals: Arc::clone(&signals),
            done,
            tare_samples: config.tare_samples,
        };
        let mut tare = Wrench::ZERO;
        if config.tare_samples > 0 {
            let p = signals.wait_blocking(config.startup_timeout, |p| p.tare.is_some());
            match p.tare {
                Some(t) => tare = t,
                None if p.ended => return Err(SensorError::TaskEnded { addr }),
                None => {
                    return Err(SensorError::TareTimeout {
                        addr,
                        got: p.tare_got,
                        wanted: config.tare_samples,
                        received: p.received,
                        timeout: config.startup_timeout,
                    });
                }
            }
        }
        // Whatever arrived so far (the tare samples) is not part of the first mean.
        let now = *output.read();
        let handle = SensorHandle {
            output,
            prev_sums: now.sums,
            prev_count: now.sum_count,
            calibration: config.calibration,
            tare,
            policy: config.health.policy,
            signals,
        };
        Ok((client, handle))
    }

    /// The local address of the client socket (the sensor streams to it).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// The sensor address the socket is connected to.
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Blocks until the sensor streams — a usable sample arrived and the software tare (if
    /// asked) is taken — or `timeout` passes. For synchronous callers; from async code use
    /// [`SensorClient::streaming`].
    pub fn wait_streaming(&self, timeout: Duration) -> Result<(), SensorError> {
        let p = self.signals.wait_blocking(timeout, Progress::ready);
        self.verdict(p, timeout)
    }

    /// [`SensorClient::wait_streaming`] for async callers (e.g. the control plane, before
    /// it sends systemd `READY=1`).
    pub async fn streaming(&self, timeout: Duration) -> Result<(), SensorError> {
        let p = self.signals.wait_async(timeout, Progress::ready).await;
        self.verdict(p, timeout)
    }

    fn verdict(&self, p: Progress, timeout: Duration) -> Result<(), SensorError> {
        let addr = self.address;
        if p.ready() {
            Ok(())
        } else if p.ended {
            Err(SensorError::TaskEnded { addr })
        } else if self.tare_samples > 0 && p.usable_seen {
            Err(SensorError::TareTimeout {
                addr,
                got: p.tare_got,
                wanted: self.tare_samples,
                received: p.received,
                timeout,
            })
        } else {
            Err(SensorError::NotStreaming {
                addr,
                timeout,
                received: p.received,
                requests: p.requests,
            })
        }
    }

    /// Asks the task to re-send the start command at once (as
    /// [`SensorHandle::request_restart`]).
    pub fn restart_stream(&self) {
        self.signals.restart.store(true, Ordering::Release);
        self.signals.wake();
    }

    /// Sends Stop to the sensor and ends the task; waits (bounded) until it has. Blocks
    /// the calling thread: call it from outside the runtime's worker threads. Returns
    /// the stream's final counters (every record up to the end, which a snapshot the
    /// cycle thread took earlier misses).
    pub fn stop(self) -> Result<Option<HealthSnapshot>, SensorError> {
        self.signal_shutdown();
        match self.done.recv_timeout(STOP_TIMEOUT) {
            Ok(()) => Ok(self.signals.progress().final_health),
            Err(RecvTimeoutError::Disconnected) => {
                // Ended without its goodbye: the runtime dropped it, or it panicked.
                Err(SensorError::TaskEnded { addr: self.address })
            }
            Err(RecvTimeoutError::Timeout) => Err(SensorError::StopTimeout {
                addr: self.address,
                timeout: STOP_TIMEOUT,
            }),
        }
    }

    fn signal_shutdown(&self) {
        self.signals.shutdown.stop(Reason::Requested);
        self.signals.wake();
    }
}

impl Drop for SensorClient {
    fn drop(&mut self) {
        self.signal_shutdown();
    }
}
