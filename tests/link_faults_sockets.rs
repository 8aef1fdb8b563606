//! Issue 7's source-pinning findings on real loopback sockets: the mock KR C2
//! in lockstep mode (next telegram as soon as the reply is in, bounded reply
//! timeout) behind the `sim::link` fault layer (`harness::mock_krc::run_faulty`),
//! against a running `Gateway`. Strangers send from another port of the
//! robot's IP or from 127.0.0.2. Outcomes do not depend on timing: each
//! injected datagram is sent before the robot's telegram of its cycle, and a
//! pre-start stranger waits for its reply (or 1 s) before the robot starts.
//!
//! These failed on the gateway before the endpoint's admission rules (the
//! first valid sender was latched for the gateway's lifetime; any port of the
//! latched IP was admitted): the robot was locked out (0 of 11 answered), and
//! the squatter kept the TCP connection.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use forcegate::gateway::server::Gateway;
use forcegate::harness::mock_krc::{self as mock_io, MockReport, MockRun};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::link::FaultSpec;
use forcegate::sim::mock_krc::{MockKrc, MockParams, MockStats};

/// Issue 7: a first session is confirmed after 3 consistent telegrams.
const CONFIRMATION: u64 = 3;
const CYCLES: u64 = 60;

struct Run {
    mock: MockStats,
    stopped: Option<String>,
    report: Result<MockReport, String>,
}

fn run(ethernet: &str, faults: &str, before: impl FnOnce(SocketAddr) -> Option<TcpStream>) -> Run {
    let rsi = RsiConfig::load(Path::new(ethernet)).unwrap();
    let gw = Gateway::start(
        &common::unprivileged_config(),
        &rsi,
        Some("127.0.0.1:0".parse().unwrap()),
    )
    .unwrap();
    // Whatever `before` connected stays open while the robot runs.
    let _kept = before(gw.local_addr());
    let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
    let run = MockRun {
        gateway: gw.local_addr(),
        protocol: rsi.protocol,
        lockstep: true,
        cycle: Duration::from_millis(12),
        cycles: Some(CYCLES),
        // A refused robot costs this per cycle until the mock stops RSI
        // (eERXmaxLatePackages = 10).
        reply_timeout: Duration::from_millis(100),
    };
    let spec: FaultSpec = faults.parse().unwrap();
    let stop = AtomicBool::new(false);
    let report = mock_io::run_faulty(&mut mock, &run, &spec, &stop, |_| {}, |_| {})
        .map_err(|e| e.to_string());
    drop(_kept);
    let served = gw.stop().unwrap();
    eprintln!(
        "{faults}: mock {:?} stopped {:?} | {:?} | gateway controller {:?} endpoint {:?} tcp {:?}",
        mock.stats(),
        mock.stop_reason(),
        report.as_ref().map(|r| r.link),
        served.controller,
        served.endpoint,
        served.tcp
    );
    Run {
        mock: mock.stats(),
        stopped: mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
        report,
    }
}

fn findings(r: &Run, what: &str) -> Vec<String> {
    let mut found = Vec::new();
    match &r.report {
        Err(e) => found.push(format!("{what}: the robot's connection failed: {e}")),
        Ok(rep) if rep.link.replies_to_strangers > 0 => found.push(format!(
            "{what}: the gateway answered a stranger {} time(s)",
            rep.link.replies_to_strangers
        )),
        Ok(_) => {}
    }
    if let Some(why) = &r.stopped {
        found.push(format!(
            "{what}: the controller stopped RSI after {} telegrams, {} answered: {why}",
            r.mock.sent, r.mock.replies
        ));
    }
    if r.mock.late > CONFIRMATION {
        found.push(format!(
            "{what}: {} of {} robot telegrams unanswered in their cycle",
            r.mock.late, r.mock.sent
        ));
    }
    found
}

fn verdict(found: Vec<String>) {
    assert!(
        found.is_empty(),
        "{} finding(s):\n{}",
        found.len(),
        found.join("\n")
    );
}

const STRANGER_TELEGRAM: &[u8] = b"<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"90.0\" C=\"0.0\"/><IPOC>1000</IPOC></Rob>";

/// A stranger on `ip` sends one valid telegram to the gateway and waits for
/// its reply (at most 1 s) before the robot starts: the order is fixed, not
/// raced. Returns the stranger's connection (TCP: a squatter does not leave)
/// and its reply, if any.
fn pre_start_stranger(gw: SocketAddr, ip: &str, tcp: bool) -> (Option<TcpStream>, Option<String>) {
    let local: SocketAddr = format!("{ip}:0").parse().unwrap();
    let mut buf = [0u8; 1024];
    if tcp {
        let sock = socket2::Socket::new(
            socket2::Domain::IPV4,
            socket2::Type::STREAM,
            Some(socket2::Protocol::TCP),
        )
        .unwrap();
        sock.bind(&local.into()).unwrap();
        sock.connect(&gw.into()).unwrap();
        let mut s: TcpStream = sock.into();
        s.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        s.write_all(STRANGER_TELEGRAM).unwrap();
        let reply = match s.read(&mut buf) {
            Ok(n) if n > 0 => Some(String::from_utf8_lossy(&buf[..n]).into_owned()),
            _ => None,
        };
        (Some(s), reply)
    } else {
        let s = std::net::UdpSocket::bind(local).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(1))).unwrap();
        s.send_to(STRANGER_TELEGRAM, gw).unwrap();
        let reply = s
            .recv_from(&mut buf)
            .ok()
            .map(|(n, _)| String::from_utf8_lossy(&buf[..n]).into_owned());
        (None, reply)
    }
}

/// With `rsi.allow` empty the first valid sender is, as far as the gateway
/// can know, the controller: its one telegram may be answered, but only with
/// the baseline of a new RSI run (a zero correction). What must not happen is
/// the lock-out: the robot takes over after confirmation and is answered.
fn pre_start(ethernet: &str, ip: &str, tcp: bool, what: &str) {
    let mut reply = None;
    let r = run(ethernet, "", |gw| {
        let (conn, a) = pre_start_stranger(gw, ip, tcp);
        reply = a;
        conn
    });
    let mut found = findings(&r, what);
    if let Some(text) = reply {
        let zero = "<RKorr X=\"0.0000\" Y=\"0.0000\" Z=\"0.0000\" A=\"0.0000\" B=\"0.0000\" C=\"0.0000\"/>";
        if !text.contains(zero) {
            found.push(format!("{what}: the stranger got a non-zero reply: {text}"));
        }
    }
    verdict(found);
}

#[test]
fn udp_a_pre_start_stranger_host_does_not_lock_the_robot_out() {
    // Shipped allow = []: one valid telegram from 127.0.0.2 before the robot's first.
    pre_start(
        "rsi_configs/krc2/ethernet_udp.xml",
        "127.0.0.2",
        false,
        "UDP pre-start stranger host",
    );
}

#[test]
fn udp_a_pre_start_stranger_on_the_controllers_ip_does_not_lock_the_robot_out() {
    // The same from another port of the robot's IP.
    pre_start(
        "rsi_configs/krc2/ethernet_udp.xml",
        "127.0.0.1",
        false,
        "UDP pre-start stranger port",
    );
}

#[test]
fn udp_forged_and_flooding_telegrams_from_another_port_are_not_answered() {
    let r = run(
        "rsi_configs/krc2/ethernet_udp.xml",
        "seed=2,stranger-port@10c:-200,stranger-port@15c:+99,flood@20c..30c:4/150",
        |_| None,
    );
    verdict(findings(&r, "UDP strangers on the controller's IP"));
}

#[test]
fn tcp_a_squatter_that_connects_first_does_not_lock_the_robot_out() {
    // The squatter (127.0.0.2) connects, sends one valid telegram and keeps
    // its connection open while the robot connects.
    pre_start(
        "rsi_configs/krc2/ethernet_tcp.xml",
        "127.0.0.2",
        true,
        "TCP pre-start squatter",
    );
}
