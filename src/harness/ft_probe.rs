//! `forcegate ft-probe`: read N samples from a real or emulated sensor and report them
//! together with the stream health, as JSON or as a human table.
//!
//! The protocol logic (start, re-send with backoff, bias, classification of every record)
//! is the gateway's own sans-IO [`RdtClient`]; this module only drives it with a blocking
//! UDP socket connected to the sensor, so the probe sees what the gateway would see.
//!
//! [`read_calibration`] asks the device for its scaling first, as third-party clients do
//! (`--calibration auto`): `GET /netftapi2.xml` (then `/netftcalapi.xml`) on its web
//! server, else READCALINFO on its TCP port 49151, else the flags' values; the report
//! says which it used.
use std::fmt;
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream, UdpSocket};
use std::time::Duration;

use crate::ft::calibration::{self, CAL_INFO_LEN, CalInfo, CalibrationError, TCP_PORT, TcpCommand};

use serde::Serialize;

use crate::ft::client::{ClientConfig, RdtClient, RecordFate};
use crate::ft::health::{HealthConfig, SensorModel, UsabilityPolicy};
use crate::ft::rdt::{Calibration, Command};
use crate::platform::clock;
use crate::time::{Mono, Nanos};

/// Errors of the probe; each names the sensor address.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// `--count 0`.
    #[error("ft-probe {addr}: --count must be at least 1")]
    ZeroCount {
        /// The sensor's address.
        addr: SocketAddr,
    },
    /// A socket operation failed.
    #[error("ft-probe {addr}: socket error while {doing}")]
    Socket {
        /// The sensor's address.
        addr: SocketAddr,
        /// What the probe was doing.
        doing: &'static str,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    #[error(
        "ft-probe {addr}: no RDT record within {timeout:?} after {requests} start requests \
         (wrong address or port, sensor off, or UDP 49152 blocked?)"
    )]
    /// Nothing arrived in time.
    NoData {
        /// The sensor's address.
        addr: SocketAddr,
        /// How long it waited.
        timeout: Duration,
        /// Start commands sent.
        requests: u32,
    },
}

/// Why the device's calibration could not be read (`--calibration http|tcp`).
#[derive(Debug, thiserror::Error)]
pub enum CalibrationReadError {
    /// No connection, a timeout, or a short answer.
    #[error("{what} {addr}")]
    Io {
        /// `http` or `tcp`.
        what: &'static str,
        /// Where.
        addr: SocketAddr,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// An HTTP answer that is not `200` with a body.
    #[error("http {addr}: {why}")]
    Http {
        /// Where.
        addr: SocketAddr,
        /// What was wrong.
        why: String,
    },
    /// The answer did not decode.
    #[error("{what} {addr}")]
    Decode {
        /// `http` or `tcp`.
        what: &'static str,
        /// Where.
        addr: SocketAddr,
        /// Why.
        #[source]
        source: CalibrationError,
    },
    /// `--calibration auto`: neither answered (the flags were used).
    #[error("neither the web pages nor the TCP port answered")]
    Neither,
}

/// Where the probe's counts per N and N·m come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationMode {
    /// The given factors (`--counts-per-force`, `--counts-per-torque`).
    #[default]
    Manual,
    /// The device's web pages, else its TCP port, else the given factors.
    Auto,
    /// The web pages only (an error if they do not answer).
    Http,
    /// The TCP port only.
    Tcp,
}

/// The scaling the probe used and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeCalibration {
    /// `flags`, `http://…/netftapi2.xml`, `tcp …:49151 READCALINFO`, …
    pub source: String,
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
}

/// Time allowed to each calibration query (connect, request, answer).
const CALIBRATION_TIMEOUT: Duration = Duration::from_secs(1);
/// Largest HTTP answer read.
const MAX_PAGE: u64 = 64 * 1024;

/// A connection to `addr` whose connect, reads and writes each give up after
/// [`CALIBRATION_TIMEOUT`].
fn connect(addr: SocketAddr) -> std::io::Result<TcpStream> {
    let s = TcpStream::connect_timeout(&addr, CALIBRATION_TIMEOUT)?;
    s.set_read_timeout(Some(CALIBRATION_TIMEOUT))?;
    s.set_write_timeout(Some(CALIBRATION_TIMEOUT))?;
    Ok(s)
}

/// The error of an I/O failure talking `what` (`http`, `tcp`) to `addr`.
fn io_error(
    what: &'static str,
    addr: SocketAddr,
) -> impl Fn(std::io::Error) -> CalibrationReadError + Copy {
    move |source| CalibrationReadError::Io { what, addr, source }
}

/// `GET path` over HTTP/1.1 (`Connection: close`), bounded in time and size.
fn http_get(addr: SocketAddr, path: &str) -> Result<String, CalibrationReadError> {
    let io = io_error("http", addr);
    let mut s = connect(addr).map_err(io)?;
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    s.write_all(request.as_bytes()).map_err(io)?;
    let mut raw = Vec::new();
    s.take(MAX_PAGE).read_to_end(&mut raw).map_err(io)?;
    let text = String::from_utf8_lossy(&raw);
    let http = |why: String| CalibrationReadError::Http { addr, why };
    let (head, body) = text
        .split_once("\r\n\r\n")
        .ok_or_else(|| http("no complete HTTP answer".into()))?;
    let status = head.lines().next().unwrap_or("");
    if status.split_whitespace().nth(1) != Some("200") {
        return Err(http(format!("{path}: {status}")));
    }
    if head
        .lines()
        .any(|l| l.to_ascii_lowercase().starts_with("transfer-encoding:"))
    {
        return Err(http(format!("{path}: chunked answers are not read")));
    }
    Ok(body.to_string())
}

/// READCALINFO over TCP.
fn tcp_cal_info(addr: SocketAddr) -> Result<crate::ft::rdt::Calibration, CalibrationReadError> {
    let io = io_error("tcp", addr);
    let mut s = connect(addr).map_err(io)?;
    s.write_all(&TcpCommand::read_cal_info()).map_err(io)?;
    let mut b = [0u8; CAL_INFO_LEN];
    s.read_exact(&mut b).map_err(io)?;
    let decode = |source| CalibrationReadError::Decode {
        what: "tcp",
        addr,
        source,
    };
    CalInfo::decode(&b)
        .and_then(|i| i.calibration())
        .map_err(decode)
}

fn http_calibration(
    addr: SocketAddr,
) -> Result<(crate::ft::rdt::Calibration, String), CalibrationReadError> {
    let decode = |source| CalibrationReadError::Decode {
        what: "http",
        addr,
        source,
    };
    match http_get(addr, "/netftapi2.xml") {
        Ok(page) => calibration::parse_netftapi2(&page)
            .map(|c| (c, format!("http://{addr}/netftapi2.xml")))
            .map_err(decode),
        Err(first) => match http_get(addr, "/netftcalapi.xml") {
            Ok(page) => calibration::parse_netftcalapi(&page)
                .map(|c| (c, format!("http://{addr}/netftcalapi.xml")))
                .map_err(decode),
            Err(_) => Err(first),
        },
    }
}

/// The scaling to read `sensor` with: per `mode`, from the device's web server at
/// `http` (default: its IP, port 80) or its TCP port at `tcp` (default: its IP,
/// port 49151), or `given`. In `Auto` a device that answers neither is read with
/// `given`, and the source says why.
pub fn read_calibration(
    sensor: SocketAddr,
    mode: CalibrationMode,
    http: Option<SocketAddr>,
    tcp: Option<SocketAddr>,
    given: crate::ft::rdt::Calibration,
) -> Result<ProbeCalibration, CalibrationReadError> {
    let http = http.unwrap_or_else(|| SocketAddr::new(sensor.ip(), 80));
    let tcp = tcp.unwrap_or_else(|| SocketAddr::new(sensor.ip(), TCP_PORT));
    let found = |c: crate::ft::rdt::Calibration, source: String| ProbeCalibration {
        source,
        counts_per_force: c.counts_per_force,
        counts_per_torque: c.counts_per_torque,
    };
    let via_tcp = || tcp_cal_info(tcp).map(|c| found(c, format!("tcp {tcp} READCALINFO")));
    match mode {
        CalibrationMode::Manual => Ok(found(given, "flags".into())),
        CalibrationMode::Http => http_calibration(http).map(|(c, s)| found(c, s)),
        CalibrationMode::Tcp => via_tcp(),
        CalibrationMode::Auto => match http_calibration(http) {
            Ok((c, s)) => Ok(found(c, s)),
            Err(h) => match via_tcp() {
                Ok(c) => Ok(c),
                Err(t) => Ok(found(
                    given,
                    format!(
                        "flags (the device did not tell its calibration: {}; {})",
                        crate::error_chain(&h),
                        crate::error_chain(&t)
                    ),
                )),
            },
        },
    }
}

/// Shortest quiet spell after which a running probe stops waiting for lost tail records.
const IDLE_MIN_NS: Nanos = Nanos::from_millis(100);

/// What to read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeOptions {
    /// Records to request (sample_count of the start command).
    pub count: u32,
    /// Send 0x0042 (device bias) before streaming. Off by default: a probe should show
    /// what the sensor really reads.
    pub bias: bool,
    /// Give up after this long.
    pub timeout: Duration,
    /// Counts per N / N·m.
    pub calibration: Calibration,
    /// Status bit map for the flag names.
    pub model: SensorModel,
}

impl Default for ProbeOptions {
    fn default() -> Self {
        ProbeOptions {
            count: 10,
            bias: false,
            timeout: Duration::from_secs(2),
            calibration: Calibration::default(),
            model: SensorModel::NetFt,
        }
    }
}

/// One sample as printed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProbeSample {
    /// RDT sequence number of the record.
    pub rdt_sequence: u32,
    /// The device's sample number.
    pub ft_sequence: u32,
    /// Status word.
    pub status: u32,
    /// N.
    pub force: [f64; 3],
    /// N·m.
    pub torque: [f64; 3],
}

/// Stream health over the probe.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeHealth {
    /// Records received.
    pub received: u64,
    /// Records the device sent that never arrived (sequence gaps).
    pub lost: u64,
    /// Records received twice.
    pub duplicates: u64,
    /// Records older than one already received.
    pub out_of_order: u64,
    /// Samples per second by arrival time.
    pub rate_hz: f64,
    /// Datagrams that were not whole RDT records.
    pub malformed: u64,
    /// Times `ft_sequence` stopped advancing.
    pub ft_stalls: u64,
    /// Times `ft_sequence` went backwards.
    pub ft_backward: u64,
    /// Device restarts seen (sequences starting again).
    pub device_restarts: u64,
    /// Datagrams from another address (0: the socket is connected to the sensor).
    pub foreign: u64,
    /// Records with an implausible forward rdt_sequence jump (not used).
    pub suspect: u64,
    /// Runs of out-of-order / suspect records that restarted the stream.
    pub resyncs: u64,
    /// "Connection refused" (ICMP port unreachable) seen.
    pub refused: u64,
    /// Start commands sent.
    pub start_requests: u32,
    /// Status word of the newest record.
    pub last_status: u32,
    /// Names of the status bits set in `last_status`.
    pub status_flags: Vec<&'static str>,
    /// Records asked for.
    pub requested: u32,
    /// Whether the last requested record arrived before the timeout.
    pub complete: bool,
}

/// The probe's result; serialises as `{"samples": [...], "health": {...}}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProbeReport {
    /// The scaling the samples were read with, and its source.
    pub calibration: ProbeCalibration,
    /// The samples read, in order.
    pub samples: Vec<ProbeSample>,
    /// Stream health over the probe.
    pub health: ProbeHealth,
}

/// Reads `options.count` records from the sensor at `addr` (re-sending the start command
/// with backoff while nothing arrives), then sends Stop. Finishes early, incomplete, when
/// the stream has been quiet for 20 sample periods (at least 100 ms): the tail was lost.
pub fn probe(addr: SocketAddr, options: &ProbeOptions) -> Result<ProbeReport, ProbeError> {
    if options.count == 0 {
        return Err(ProbeError::ZeroCount { addr });
    }
    let sock = |doing| {
        move |source| ProbeError::Socket {
            addr,
            doing,
            source,
        }
    };
    let local: IpAddr = match addr {
        SocketAddr::V4(_) => Ipv4Addr::UNSPECIFIED.into(),
        SocketAddr::V6(_) => Ipv6Addr::UNSPECIFIED.into(),
    };
    let socket = UdpSocket::bind((local, 0)).map_err(sock("binding"))?;
    // Pinned like the gateway's client: only the sensor's own address gets through.
    socket.connect(addr).map_err(sock("connecting"))?;
    let mut client = RdtClient::new(ClientConfig {
        calibration: options.calibration,
        health: HealthConfig {
            policy: UsabilityPolicy {
                model: options.model,
                ..UsabilityPolicy::default()
            },
            ..HealthConfig::default()
        },
        stream_command: Command::StartRealtime,
        sample_count: options.count,
        set_bias_first: options.bias,
        ..ClientConfig::default()
    });
    let start = clock::now();
    let deadline = start.saturating_add(Nanos::from_duration(options.timeout));
    let mut samples = Vec::with_capacity(options.count.min(100_000) as usize);
    let (mut first_t, mut last_t) = (None, Mono::ZERO);
    let mut buf = vec![0u8; 65_536];
    loop {
        let now = clock::now();
        flush(&socket, &mut client, now).map_err(sock("sending a request"))?;
        if client.complete() || now >= deadline {
            break;
        }
        // Once the stream runs, a quiet spell of many sample periods means the tail was
        // lost: finish instead of waiting for the whole timeout.
        let idle_at = match (first_t, samples.len()) {
            (Some(t0), n @ 2..) => {
                let period = last_t.saturating_since(t0) / (n as u64 - 1);
                Some(last_t.saturating_add((period * 20).max(IDLE_MIN_NS)))
            }
            _ => None,
        };
        if idle_at.is_some_and(|t| now > t) {
            break;
        }
        let wake = [client.poll_timeout(), idle_at, Some(deadline)]
            .into_iter()
            .flatten()
            .min()
            .unwrap_or(deadline);
        // A zero timeout means "block forever" to the OS: wait at least 100 µs.
        let wait = wake
            .saturating_since(now)
            .max(Nanos::from_ns(100_000))
            .as_duration();
        socket
            .set_read_timeout(Some(wait))
            .map_err(sock("setting the timeout"))?;
        match socket.recv(&mut buf) {
            Ok(len) => {
                let now = clock::now();
                // Malformed datagrams are counted by the client's health.
                let _ = client.handle_datagram_with(now, buf.get(..len).unwrap_or(&[]), |r| {
                    if r.fate != RecordFate::Accepted {
                        return;
                    }
                    first_t.get_or_insert(now);
                    last_t = now;
                    samples.push(ProbeSample {
                        rdt_sequence: r.rdt_sequence,
                        ft_sequence: r.ft_sequence,
                        status: r.status,
                        force: r.wrench.force.into(),
                        torque: r.wrench.torque.into(),
                    });
                });
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) => {}
            // ICMP port unreachable for our own request (one per ICMP: no spin).
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => client.on_refused(),
            Err(e) => return Err(sock("receiving")(e)),
        }
    }
    // The sensor stops by itself after sample_count; Stop covers a partial run.
    client.stop();
    let _ = flush(&socket, &mut client, clock::now());
    if samples.is_empty() {
        return Err(ProbeError::NoData {
            addr,
            timeout: options.timeout,
            requests: client.requests(),
        });
    }
    let snap = client.snapshot(clock::now());
    // The request defines the end of the stream, so records missing at the end are known
    // losses too (Health only sees gaps between records that arrived).
    let max_rdt = samples.iter().map(|s| s.rdt_sequence).max().unwrap_or(0);
    let trailing = u64::from(options.count.saturating_sub(max_rdt));
    let rate_hz = match (first_t, samples.len()) {
        (Some(t0), n) if n >= 2 && last_t > t0 => {
            (n - 1) as f64 * 1e9 / last_t.saturating_since(t0).as_ns() as f64
        }
        _ => 0.0,
    };
    Ok(ProbeReport {
        calibration: ProbeCalibration {
            source: "flags".into(),
            counts_per_force: options.calibration.counts_per_force,
            counts_per_torque: options.calibration.counts_per_torque,
        },
        health: ProbeHealth {
            received: snap.received,
            lost: snap.lost + trailing,
            duplicates: snap.duplicates,
            out_of_order: snap.out_of_order,
            rate_hz,
            malformed: snap.malformed,
            ft_stalls: snap.ft_stalls,
            ft_backward: snap.ft_backward,
            device_restarts: snap.device_restarts,
            foreign: snap.foreign,
            suspect: snap.suspect,
            resyncs: snap.resyncs,
            refused: snap.refused,
            start_requests: client.requests(),
            last_status: snap.last_status,
            status_flags: options.model.status_flags(snap.last_status).collect(),
            requested: options.count,
            complete: client.complete(),
        },
        samples,
    })
}

/// Sends everything the client has to send now. "Connection refused" (an ICMP answer to
/// an earlier request) is counted, not fatal: the backoff asks again.
fn flush(socket: &UdpSocket, client: &mut RdtClient, now: Mono) -> std::io::Result<()> {
    while let Some(req) = client.poll_transmit(now) {
        match socket.send(&req.encode()) {
            Ok(_) => {}
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => client.on_refused(),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

impl fmt::Display for ProbeReport {
    /// A table of the samples, then the health lines.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
            "rdt_seq", "ft_seq", "status", "Fx N", "Fy N", "Fz N", "Tx N·m", "Ty N·m", "Tz N·m"
        )?;
        for s in &self.samples {
            let [fx, fy, fz] = s.force;
            let [tx, ty, tz] = s.torque;
            writeln!(
                f,
                "{:>10} {:>10} 0x{:08X} {fx:>10.4} {fy:>10.4} {fz:>10.4} {tx:>10.5} {ty:>10.5} {tz:>10.5}",
                s.rdt_sequence, s.ft_sequence, s.status
            )?;
        }
        let h = &self.health;
        writeln!(
            f,
            "received {} of {} requested{} | lost {} | duplicates {} | out of order {} | \
             suspect {} | malformed {} | foreign {}",
            h.received,
            h.requested,
            if h.complete {
                ""
            } else {
                " (INCOMPLETE: timed out)"
            },
            h.lost,
            h.duplicates,
            h.out_of_order,
            h.suspect,
            h.malformed,
            h.foreign
        )?;
        writeln!(
            f,
            "rate {:.1} Hz | ft stalls {} | ft backward {} | device restarts {}",
            h.rate_hz, h.ft_stalls, h.ft_backward, h.device_restarts
        )?;
        let flags = if h.status_flags.is_empty() {
            "ok".to_owned()
        } else {
            h.status_flags.join(", ")
        };
        writeln!(f, "last status 0x{:08X}: {flags}", h.last_status)?;
        let c = &self.calibration;
        write!(
            f,
            "calibration: {} counts/N, {} counts/N·m from {}",
            c.counts_per_force, c.counts_per_torque, c.source
        )
    }
}
