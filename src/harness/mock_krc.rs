//! The mock KR C2's transport: sends `sim::mock_krc` telegrams to the gateway
//! over UDP or TCP and feeds the replies back. Real-time mode paces by
//! absolute deadlines (never tokio timers); lockstep mode sends the next
//! telegram as soon as the reply is in, for fast deterministic tests.
//!
//! Between the mock and the sockets sits the same seeded fault layer as in
//! the lockstep experiments (`sim::link`, [`run_faulty`]): what it decides
//! to deliver goes out on the robot's socket, or — for datagrams "from a
//! stranger" — on a second socket from another port of the robot's IP or
//! from another IP (on loopback: 127.0.0.2); replies on those sockets are
//! counted, never fed to the mock. Over TCP each source is its own connection.

use std::io::{self, Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream, UdpSocket};
use std::os::fd::AsRawFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::platform::clock::{now, sleep_until};
use crate::platform::sys;
use crate::rsi::config::Protocol;
use crate::rsi::framing::Framer;
use crate::sim::link::{FaultSpec, Link, LinkStats, Source};
use crate::sim::mock_krc::{MockKrc, ReplyOutcome};
use crate::time::{Mono, Nanos};

/// How the mock runs.
#[derive(Debug, Clone)]
pub struct MockRun {
    /// Gateway address.
    pub gateway: SocketAddr,
    /// UDP or TCP (the Ethernet config's PROTOCOL).
    pub protocol: Protocol,
    /// Send the next telegram as soon as the reply arrives.
    pub lockstep: bool,
    /// Cycle length in real-time mode.
    pub cycle: Duration,
    /// Stop after this many telegrams (None: until stopped).
    pub cycles: Option<u64>,
    /// Lockstep: how long to wait for a reply before counting it late.
    pub reply_timeout: Duration,
}

/// What happened to the replies, beyond the mock's own counters.
#[derive(Debug, Clone, Default)]
pub struct MockReport {
    /// Rejection messages (first few, for the operator).
    pub invalid_messages: Vec<String>,
    /// What the fault layer did (`replies_to_strangers`: replies that
    /// arrived on a stranger's socket).
    pub link: LinkStats,
}

/// One telegram/reply exchange as seen by the observer.
pub struct Exchange<'a> {
    /// The mock after the reply (or timeout) of this cycle.
    pub mock: &'a MockKrc,
    /// IPOC of the telegram sent in this cycle.
    pub ipoc: u64,
    /// Whether a valid reply for it arrived within the cycle.
    pub answered: bool,
}

enum Wire {
    Udp(UdpSocket),
    Tcp {
        stream: TcpStream,
        framer: Framer,
        buf: Vec<u8>,
    },
}

fn unspecified(gateway: SocketAddr) -> IpAddr {
    if gateway.is_ipv6() {
        IpAddr::V6(std::net::Ipv6Addr::UNSPECIFIED)
    } else {
        IpAddr::V4(Ipv4Addr::UNSPECIFIED)
    }
}

impl Wire {
    /// A connection to the gateway from `local` (port chosen by the OS).
    fn open(run: &MockRun, local: IpAddr) -> io::Result<Self> {
        match run.protocol {
            Protocol::Udp => {
                let s = UdpSocket::bind(SocketAddr::new(local, 0))?;
                s.connect(run.gateway)?;
                s.set_nonblocking(true)?;
                Ok(Wire::Udp(s))
            }
            Protocol::Tcp => {
                let stream = if local.is_unspecified() {
                    TcpStream::connect_timeout(&run.gateway, Duration::from_secs(2))?
                } else {
                    let domain = socket2::Domain::for_address(run.gateway);
                    let s = socket2::Socket::new(
                        domain,
                        socket2::Type::STREAM,
                        Some(socket2::Protocol::TCP),
                    )?;
                    s.bind(&SocketAddr::new(local, 0).into())?;
                    s.connect_timeout(&run.gateway.into(), Duration::from_secs(2))?;
                    s.into()
                };
                stream.set_nodelay(true)?;
                stream.set_nonblocking(true)?;
                Ok(Wire::Tcp {
                    stream,
                    framer: Framer::new("Sen"),
                    buf: vec![0; 16 * 1024],
                })
            }
        }
    }

    fn local_ip(&self) -> io::Result<IpAddr> {
        match self {
            Wire::Udp(s) => s.local_addr().map(|a| a.ip()),
            Wire::Tcp { stream, .. } => stream.local_addr().map(|a| a.ip()),
        }
    }

    fn fd(&self) -> i32 {
        match self {
            Wire::Udp(s) => s.as_raw_fd(),
            Wire::Tcp { stream, .. } => stream.as_raw_fd(),
        }
    }

    fn send(&mut self, bytes: &[u8]) -> io::Result<()> {
        match self {
            Wire::Udp(s) => match s.send(bytes) {
                Ok(_) => Ok(()),
                // Gateway not (yet) listening: the controller keeps sending.
                Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => Ok(()),
                Err(e) => Err(e),
            },
            Wire::Tcp { stream, .. } => {
                stream.set_nonblocking(false)?;
                let r = stream.write_all(bytes);
                stream.set_nonblocking(true)?;
                r
            }
        }
    }

    /// Reads whatever replies are available into `replies`, in order.
    fn drain(&mut self, replies: &mut Vec<Vec<u8>>, doc: &mut Vec<u8>) -> io::Result<()> {
        match self {
            Wire::Udp(s) => {
                let mut buf = [0u8; 65_536];
                loop {
                    match s.recv(&mut buf) {
                        Ok(n) => replies.push(buf.get(..n).unwrap_or(&[]).to_vec()),
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                        Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => return Ok(()),
                        Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                }
            }
            Wire::Tcp {
                stream,
                framer,
                buf,
            } => {
                loop {
                    match stream.read(buf) {
                        Ok(0) => return Err(io::ErrorKind::ConnectionReset.into()),
                        Ok(n) => framer.push(buf.get(..n).unwrap_or(&[])),
                        Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                        Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(e),
                    }
                }
                // Every complete reply is judged, in order (older ones by IPOC as stale).
                while framer.next_document(doc) {
                    replies.push(doc.clone());
                }
                Ok(())
            }
        }
    }
}

/// The robot's connection and the strangers', each opened when the fault
/// layer first sends from it (so a pre-start stranger can connect first).
struct Wires {
    robot: Option<Wire>,
    stranger_port: Option<Wire>,
    stranger_ip: Option<Wire>,
    replies: Vec<Vec<u8>>,
    doc: Vec<u8>,
}

impl Wires {
    fn new() -> Self {
        Self {
            robot: None,
            stranger_port: None,
            stranger_ip: None,
            replies: Vec::new(),
            doc: Vec::with_capacity(64 * 1024),
        }
    }

    /// The robot's source IP: its socket's, or, before it exists, the one
    /// the OS picks for loopback (127.0.0.1).
    fn robot_ip(&mut self, run: &MockRun) -> io::Result<IpAddr> {
        if self.robot.is_none() && run.gateway.ip().is_loopback() && run.gateway.is_ipv4() {
            return Ok(IpAddr::V4(Ipv4Addr::LOCALHOST));
        }
        self.wire(run, Source::Robot)?.local_ip()
    }

    /// Another host: on IPv4 loopback 127.0.0.2 (any 127/8 address is
    /// local on Linux); elsewhere there is no portable second address.
    fn other_ip(run: &MockRun) -> io::Result<IpAddr> {
        match run.gateway.ip() {
            IpAddr::V4(v4) if v4.is_loopback() => Ok(IpAddr::V4(Ipv4Addr::new(127, 0, 0, 2))),
            other => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "fault stranger-ip needs a second local address; available only with the gateway on IPv4 loopback, not {other}"
                ),
            )),
        }
    }

    fn wire(&mut self, run: &MockRun, source: Source) -> io::Result<&mut Wire> {
        let local = match source {
            Source::Robot if self.robot.is_none() => Some(unspecified(run.gateway)),
            Source::StrangerPort if self.stranger_port.is_none() => Some(self.robot_ip(run)?),
            Source::StrangerIp if self.stranger_ip.is_none() => Some(Self::other_ip(run)?),
            _ => None,
        };
        let slot = match source {
            Source::Robot => &mut self.robot,
            Source::StrangerPort => &mut self.stranger_port,
            Source::StrangerIp => &mut self.stranger_ip,
        };
        if let Some(local) = local {
            *slot = Some(Wire::open(run, local)?);
        }
        slot.as_mut()
            .ok_or_else(|| io::Error::other("socket not open"))
    }

    fn fds(&self) -> Vec<i32> {
        [
            self.robot.as_ref(),
            self.stranger_port.as_ref(),
            self.stranger_ip.as_ref(),
        ]
        .into_iter()
        .flatten()
        .map(Wire::fd)
        .collect()
    }

    /// Reads all sockets; the robot's replies go through the fault layer to
    /// the mock, the strangers' are counted by it.
    fn drain(
        &mut self,
        link: &mut Link,
        mock: &mut MockKrc,
        report: &mut MockReport,
    ) -> io::Result<()> {
        self.drain_from(
            &[Source::StrangerPort, Source::StrangerIp, Source::Robot],
            link,
            mock,
            report,
        )
    }

    fn drain_from(
        &mut self,
        sources: &[Source],
        link: &mut Link,
        mock: &mut MockKrc,
        report: &mut MockReport,
    ) -> io::Result<()> {
        for &source in sources {
            let wire = match source {
                Source::Robot => self.robot.as_mut(),
                Source::StrangerPort => self.stranger_port.as_mut(),
                Source::StrangerIp => self.stranger_ip.as_mut(),
            };
            let Some(wire) = wire else { continue };
            self.replies.clear();
            match wire.drain(&mut self.replies, &mut self.doc) {
                Ok(()) => {}
                // A stranger's connection the gateway closed: nothing to read.
                Err(_) if source != Source::Robot => {}
                Err(e) => return Err(e),
            }
            for r in &self.replies {
                link.reply(source, r);
            }
        }
        self.replies.clear();
        link.take_replies(&mut self.replies);
        for r in &self.replies {
            feed(mock, report, r);
        }
        Ok(())
    }
}

fn feed(mock: &mut MockKrc, report: &mut MockReport, bytes: &[u8]) {
    if let ReplyOutcome::Invalid(msg) = mock.on_reply(bytes) {
        if report.invalid_messages.len() < 20 {
            report.invalid_messages.push(msg);
        }
    }
}

/// Runs the mock until it stops RSI, `run.cycles` telegrams were sent, or
/// `stop` is set. `observe` sees every cycle after its reply window closed.
pub fn run(
    mock: &mut MockKrc,
    run: &MockRun,
    stop: &AtomicBool,
    observe: impl FnMut(Exchange<'_>),
) -> io::Result<MockReport> {
    run_with(mock, run, stop, |_| {}, observe)
}

/// Like [`run`], with `on_tick` called right after the robot moved and
/// before its telegram is sent (a shared world updates its sensor here).
pub fn run_with(
    mock: &mut MockKrc,
    run: &MockRun,
    stop: &AtomicBool,
    on_tick: impl FnMut(&MockKrc),
    observe: impl FnMut(Exchange<'_>),
) -> io::Result<MockReport> {
    run_faulty(mock, run, &FaultSpec::default(), stop, on_tick, observe)
}

/// Like [`run_with`], with the link faults of `faults` between the mock and
/// the gateway (robot time = telegrams sent × cycle, so the same spec and
/// seed make the same decisions as in a lockstep experiment).
pub fn run_faulty(
    mock: &mut MockKrc,
    run: &MockRun,
    faults: &FaultSpec,
    stop: &AtomicBool,
    mut on_tick: impl FnMut(&MockKrc),
    mut observe: impl FnMut(Exchange<'_>),
) -> io::Result<MockReport> {
    let mut wires = Wires::new();
    // The robot's socket exists before its first telegram (a bind or
    // connect error shows at once), unless a stranger must come first.
    let stranger_first = faults
        .faults
        .iter()
        .any(|f| f.kind.injects() && f.from.cycle(Nanos::from_ns(1)) == 0);
    if !stranger_first {
        wires.wire(run, Source::Robot)?;
    }
    let mut report = MockReport::default();
    let mut out = Vec::with_capacity(64 * 1024);
    let cycle = Nanos::from_ns(run.cycle.as_nanos() as u64);
    let mut link = Link::new(faults, cycle);
    let mut arriving = Vec::new();
    let mut deadline = now();
    let mut sent = 0u64;
    while !stop.load(Ordering::Relaxed) && run.cycles.is_none_or(|n| sent < n) {
        let Some(ipoc) = mock.tick(&mut out) else {
            break;
        };
        on_tick(mock);
        link.recycle(&mut arriving);
        link.transmit(
            Mono::ZERO.saturating_add(cycle.saturating_mul(sent)),
            &out,
            &mut arriving,
        );
        for d in &arriving {
            wires.wire(run, d.source)?.send(&d.bytes)?;
        }
        sent += 1;
        let replied_before = mock.stats().replies;
        if run.lockstep {
            let give_up = now() + Nanos::from_ns(run.reply_timeout.as_nanos() as u64);
            while mock.stats().replies == replied_before && !stop.load(Ordering::Relaxed) {
                let now = now();
                if now >= give_up {
                    break;
                }
                let wait_ms =
                    (give_up.saturating_since(now).as_ns() / 1_000_000).clamp(1, 50) as i32;
                if sys::poll_readable(&wires.fds(), wait_ms)? != 0 {
                    wires.drain(&mut link, mock, &mut report)?;
                }
            }
        } else {
            deadline += cycle;
            loop {
                let now = now();
                if now + Nanos::from_millis(1) > deadline {
                    break;
                }
                let wait_ms = (deadline.saturating_since(now).as_ns() / 1_000_000)
                    .saturating_sub(1)
                    .max(1) as i32;
                if sys::poll_readable(&wires.fds(), wait_ms)? != 0 {
                    wires.drain(&mut link, mock, &mut report)?;
                }
            }
            sleep_until(deadline);
            wires.drain(&mut link, mock, &mut report)?;
            // Fell behind by more than a cycle (machine stalled): keep the
            // cadence from now instead of bursting telegrams.
            let now = now();
            if now > deadline + cycle {
                deadline = now;
            }
        }
        let answered = mock.stats().replies > replied_before;
        observe(Exchange {
            mock,
            ipoc,
            answered,
        });
    }
    // Replies to strangers still on their way are counted too.
    if wires.stranger_port.is_some() || wires.stranger_ip.is_some() {
        let _ = sys::poll_readable(&wires.fds(), 1)?;
        wires.drain_from(
            &[Source::StrangerPort, Source::StrangerIp],
            &mut link,
            mock,
            &mut report,
        )?;
    }
    report.link = link.stats();
    Ok(report)
}
