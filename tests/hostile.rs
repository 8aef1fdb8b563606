//! A robot-side peer written from the protocol notes, not from forcegate's
//! encoder: hand-written KR C2 telegrams in real-world variants, hostile
//! datagrams, a backlog, a second sender and TCP reconnects.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::time::Duration;

use forcegate::cycle::endpoint::RsiEndpoint;
use forcegate::gateway::cycle_thread::cycle_io::{CycleSide, GatewayIo};
use forcegate::gateway::cycle_thread::rsi_udp;
use forcegate::gateway::sensor::source::SensorSource;
use forcegate::gateway::server::Gateway;
use forcegate::platform::shutdown::{Reason, Shutdown};
use forcegate::rsi::config::RsiConfig;

use common::unprivileged_config;

fn telegram(ipoc: u64) -> String {
    format!(
        "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"90.0\" C=\"0.0\"/>\
<RSol X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"90.0\" C=\"0.0\"/>\
<AIPos A1=\"0.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"0.0\" A6=\"0.0\"/>\
<ASPos A1=\"0.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"0.0\" A6=\"0.0\"/>\
<Delay D=\"0\"/><IPOC>{ipoc}</IPOC></Rob>"
    )
}

/// Real-world variants of the same telegram.
fn variants(ipoc: u64) -> Vec<String> {
    vec![
        telegram(ipoc),
        // `Type` spelling, CR/LF, tabs, attribute order shuffled, 6 decimals.
        format!(
            "<Rob Type=\"KUKA\">\r\n\t<RIst C=\"0.000000\" B=\"90.000000\" A=\"0.000000\" Z=\"800.000000\" Y=\"0.000000\" X=\"500.000000\" />\r\n\
\t<RSol X=\"500\" Y=\"0\" Z=\"800\" A=\"0\" B=\"90\" C=\"0\"/>\r\n\
\t<AIPos A1=\"0.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"0.0\" A6=\"0.0\"/>\r\n\
\t<ASPos A1=\"0.0\" A2=\"-90.0\" A3=\"90.0\" A4=\"0.0\" A5=\"0.0\" A6=\"0.0\"/>\r\n\
\t<Delay D=\"0\"/>\r\n\t<IPOC>{ipoc}</IPOC>\r\n</Rob>\r\n"
        ),
        // Unknown extra element, missing optional ones.
        format!(
            "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"90.0\" C=\"0.0\"/><Extra V=\"1\"/><IPOC>{ipoc}</IPOC></Rob>"
        ),
    ]
}

fn ipoc_of(reply: &[u8]) -> u64 {
    let s = std::str::from_utf8(reply).expect("utf-8 reply");
    let a = s.find("<IPOC>").expect("IPOC in reply") + 6;
    let b = s.find("</IPOC>").expect("IPOC end");
    s[a..b].parse().expect("numeric IPOC")
}

fn recv(sock: &UdpSocket) -> Vec<u8> {
    let mut buf = [0u8; 65_536];
    let (n, _) = sock.recv_from(&mut buf).expect("reply within the timeout");
    buf[..n].to_vec()
}

fn robot_socket(ip: &str) -> UdpSocket {
    let s = UdpSocket::bind(format!("{ip}:0")).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    s
}

/// The gateway on `ethernet` (a shipped controller config) on an ephemeral
/// loopback port, unprivileged.
fn gateway(ethernet: &str) -> Gateway {
    let rsi = RsiConfig::load(Path::new(ethernet)).unwrap();
    Gateway::start(
        &unprivileged_config(),
        &rsi,
        Some("127.0.0.1:0".parse().unwrap()),
    )
    .unwrap()
}

#[test]
fn udp_variants_hostile_datagrams_and_a_stranger() {
    let gw = gateway("rsi_configs/krc2/ethernet_udp.xml");
    let addr = gw.local_addr();
    let robot = robot_socket("127.0.0.1");
    let stranger = robot_socket("127.0.0.2");
    let mut ipoc = 1_000_000u64;
    let hostile: Vec<Vec<u8>> = vec![
        b"".to_vec(),
        b"\xff\xfe\x00garbage".to_vec(),
        b"<Rob TYPE=\"KUKA\"><RIst X=\"nan\"/><IPOC>5</IPOC></Rob>".to_vec(),
        b"<Rob TYPE=\"KUKA\"><RIst X=\"1.0\"/></Rob>".to_vec(),
        b"<!DOCTYPE Rob [<!ENTITY x \"y\">]><Rob><IPOC>&x;</IPOC></Rob>".to_vec(),
        b"<Rob TYPE=\"KUKA\"><RIst X=\"1,5\"/><IPOC>7</IPOC></Rob>".to_vec(),
        b"<Rob TYPE=\"KUKA\"><IPOC>12".to_vec(),
        vec![b'<'; 60_000],
    ];
    for round in 0..400 {
        for variant in 0..3 {
            let v = &variants(ipoc)[variant];
            robot.send_to(v.as_bytes(), addr).unwrap();
            let reply = recv(&robot);
            assert_eq!(ipoc_of(&reply), ipoc, "round {round}");
            let text = String::from_utf8(reply).unwrap();
            assert!(text.starts_with("<Sen Type=\"ImFree\">"), "{text}");
            assert!(text.contains("<RKorr X=\"0.0000\" Y=\"0.0000\" Z=\"0.0000\" A=\"0.0000\" B=\"0.0000\" C=\"0.0000\"/>"), "{text}");
            ipoc += 12;
        }
        let h = &hostile[round % hostile.len()];
        robot.send_to(h, addr).unwrap();
        // The stranger sends perfectly valid telegrams and must get nothing.
        stranger
            .send_to(telegram(ipoc + 5).as_bytes(), addr)
            .unwrap();
    }
    // Everything the gateway would have sent the stranger was sent before the
    // robot's last reply arrived; nothing may be waiting.
    stranger.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 1024];
    assert!(
        stranger.recv_from(&mut buf).is_err(),
        "the stranger got a reply"
    );
    let report = gw.stop().unwrap();
    assert_eq!(report.session.answered, 1200);
    assert!(report.endpoint.strangers >= 399, "{report:?}");
    // A hostile datagram is either parsed and rejected, or skipped because
    // the next telegram was already queued behind it.
    assert!(
        report.endpoint.invalid + report.session.backlog_skipped >= 399,
        "{report:?}"
    );
    assert_eq!(report.controller, Some("127.0.0.1".parse().unwrap()));
}

#[test]
fn ipoc_only_first_telegram_is_answered_and_harmless() {
    let gw = gateway("rsi_configs/krc2/ethernet_udp.xml");
    let robot = robot_socket("127.0.0.1");
    robot
        .send_to(
            b"<Rob TYPE=\"KUKA\"><IPOC>4711</IPOC></Rob>",
            gw.local_addr(),
        )
        .unwrap();
    assert_eq!(ipoc_of(&recv(&robot)), 4711);
    robot
        .send_to(telegram(4723).as_bytes(), gw.local_addr())
        .unwrap();
    assert_eq!(ipoc_of(&recv(&robot)), 4723);
    let report = gw.stop().unwrap();
    assert_eq!(report.session.ipoc_only, 1);
}

#[test]
fn udp_backlog_answers_only_the_newest() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = unprivileged_config();
    let socket = rsi_udp::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr: SocketAddr = socket.local_addr().unwrap();
    let robot = robot_socket("127.0.0.1");
    // Queue five telegrams before the gateway reads anything (a stall),
    // followed by garbage and by a stale repeat: the newest *valid* one wins.
    for k in 0..5u64 {
        robot
            .send_to(telegram(1_000 + 12 * k).as_bytes(), addr)
            .unwrap();
    }
    robot.send_to(b"junk", addr).unwrap();
    robot.send_to(telegram(1_012).as_bytes(), addr).unwrap();
    let stop = Shutdown::new();
    let flag = stop.clone();
    let mut side = CycleSide {
        endpoint: RsiEndpoint::new(&rsi, &cfg).unwrap(),
        io: GatewayIo::new(SensorSource::None),
    };
    let server = std::thread::spawn(move || {
        // The cycle thread's runtime, as `serve` builds it.
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_io()
            .enable_time()
            .build()
            .unwrap();
        runtime
            .block_on(async {
                let socket = tokio::net::UdpSocket::from_std(socket)?;
                rsi_udp::serve(socket, &mut side, flag).await
            })
            .unwrap();
        side.endpoint.session_stats()
    });
    assert_eq!(
        ipoc_of(&recv(&robot)),
        1_048,
        "only the newest valid telegram is answered"
    );
    robot.send_to(telegram(1_060).as_bytes(), addr).unwrap();
    assert_eq!(ipoc_of(&recv(&robot)), 1_060);
    stop.stop(Reason::Requested);
    let stats = server.join().unwrap();
    assert_eq!(
        stats.backlog_skipped, 5,
        "four older and one stale valid telegram"
    );
    assert_eq!(stats.answered, 2);
}

#[test]
fn tcp_batch_with_garbage_last_answers_the_valid_one() {
    let gw = gateway("rsi_configs/krc2/ethernet_tcp.xml");
    let mut s = TcpStream::connect(gw.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut batch = telegram(2_000).into_bytes();
    batch.extend_from_slice(b"<Rob TYPE=\"KUKA\"><IPOC>zz</IPOC></Rob>");
    s.write_all(&batch).unwrap();
    let mut pending = Vec::new();
    assert_eq!(ipoc_of(&read_reply(&mut s, &mut pending)), 2_000);
    drop(s);
    let report = gw.stop().unwrap();
    assert_eq!(report.session.answered, 1);
    assert_eq!(report.endpoint.invalid, 1);
}

fn read_reply(stream: &mut TcpStream, pending: &mut Vec<u8>) -> Vec<u8> {
    let mut buf = [0u8; 4096];
    loop {
        if let Some(end) = pending.windows(6).position(|w| w == b"</Sen>") {
            let doc: Vec<u8> = pending.drain(..end + 6).collect();
            return doc;
        }
        let n = stream.read(&mut buf).expect("reply within the timeout");
        assert!(n > 0, "gateway closed the connection");
        pending.extend_from_slice(&buf[..n]);
    }
}

#[test]
fn tcp_a_connection_that_sends_only_garbage_is_closed() {
    // Review finding: 36 MB of `x` kept a connection open for good (and at
    // full speed starved the controller's). After 64 KiB without a valid
    // telegram the gateway closes it.
    let gw = gateway("rsi_configs/krc2/ethernet_tcp.xml");
    let mut s = TcpStream::connect(gw.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let junk = vec![b'x'; 8 * 1024];
    let mut closed = false;
    for _ in 0..64 {
        if s.write_all(&junk).is_err() {
            closed = true;
            break;
        }
    }
    if !closed {
        // The close shows as EOF (or a reset) on the read side.
        let mut buf = [0u8; 64];
        closed = matches!(s.read(&mut buf), Ok(0) | Err(_));
    }
    assert!(
        closed,
        "the connection is still open after 512 KiB of garbage"
    );
    // A telegram on a new connection is still answered.
    let mut t = TcpStream::connect(gw.local_addr()).unwrap();
    t.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    t.write_all(telegram(3_000).as_bytes()).unwrap();
    let mut pending = Vec::new();
    assert_eq!(ipoc_of(&read_reply(&mut t, &mut pending)), 3_000);
    drop(t);
    let report = gw.stop().unwrap();
    assert!(report.tcp.map(|t| t.refused) >= Some(1), "{:?}", report.tcp);
}

#[test]
fn tcp_valid_telegrams_between_junk_do_not_reset_the_junk_budget() {
    // Final review: 60 KiB of junk, one valid telegram, again and again kept
    // a connection open (169 MB). The budget is the connection's lifetime.
    let gw = gateway("rsi_configs/krc2/ethernet_tcp.xml");
    let mut s = TcpStream::connect(gw.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let junk = vec![b'x'; 40 * 1024];
    let mut answered = 0;
    let mut pending = Vec::new();
    let mut buf = [0u8; 4096];
    for k in 0..16u64 {
        let mut chunk = junk.clone();
        chunk.extend_from_slice(telegram(5_000 + 12 * k).as_bytes());
        if s.write_all(&chunk).is_err() {
            break;
        }
        // One chunk at a time: its reply, or the end of the connection.
        let replied = loop {
            if pending.windows(6).any(|w| w == b"</Sen>") {
                pending.clear();
                break true;
            }
            match s.read(&mut buf) {
                Ok(0) | Err(_) => break false,
                Ok(n) => pending.extend_from_slice(&buf[..n]),
            }
        };
        if !replied {
            break;
        }
        answered += 1;
    }
    assert!(answered < 16, "never closed: {answered} chunks answered");
    let report = gw.stop().unwrap();
    assert!(report.tcp.map(|t| t.refused) >= Some(1), "{:?}", report.tcp);
}

#[test]
fn tcp_split_writes_batches_and_reconnects() {
    let gw = gateway("rsi_configs/krc2/ethernet_tcp.xml");
    let addr = gw.local_addr();
    let mut ipoc = 50_000u64;
    for connection in 0..3 {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        s.set_nodelay(true).unwrap();
        let mut pending = Vec::new();
        for k in 0..300 {
            let t = &variants(ipoc)[k % 3];
            if k % 2 == 0 {
                // Split one telegram across several writes.
                for chunk in t.as_bytes().chunks(7) {
                    s.write_all(chunk).unwrap();
                }
            } else {
                s.write_all(t.as_bytes()).unwrap();
            }
            assert_eq!(
                ipoc_of(&read_reply(&mut s, &mut pending)),
                ipoc,
                "connection {connection}"
            );
            ipoc += 12;
        }
        // Garbage on the stream does not kill the connection.
        s.write_all(b"\n\nnot xml</Rob>\n").unwrap();
        s.write_all(telegram(ipoc).as_bytes()).unwrap();
        assert_eq!(ipoc_of(&read_reply(&mut s, &mut pending)), ipoc);
        ipoc += 12;
        // The robot restarts RSI: it drops the connection (next loop
        // iteration connects again), and its IPOC clock restarts lower.
        ipoc = ipoc
            .saturating_sub(100_000)
            .max(1_000 + connection as u64 * 10_000);
    }
    let report = gw.stop().unwrap();
    assert_eq!(report.session.answered, 3 * 301);
    assert_eq!(report.tcp.map(|t| t.connections), Some(3));
}

#[test]
fn tcp_reconnect_while_old_connection_is_still_open() {
    let gw = gateway("rsi_configs/krc2/ethernet_tcp.xml");
    let addr = gw.local_addr();
    let mut old = TcpStream::connect(addr).unwrap();
    old.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut pending = Vec::new();
    old.write_all(telegram(100).as_bytes()).unwrap();
    assert_eq!(ipoc_of(&read_reply(&mut old, &mut pending)), 100);
    // The controller reconnects without closing the old socket (it crashed).
    let mut new = TcpStream::connect(addr).unwrap();
    new.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut pending2 = Vec::new();
    new.write_all(telegram(112).as_bytes()).unwrap();
    assert_eq!(ipoc_of(&read_reply(&mut new, &mut pending2)), 112);
    drop(old);
    let report = gw.stop().unwrap();
    assert_eq!(report.session.answered, 2);
}

#[test]
fn duplicates_and_stale_telegrams_are_answered_without_running_the_law_twice() {
    let gw = gateway("rsi_configs/krc2/ethernet_udp.xml");
    let robot = robot_socket("127.0.0.1");
    for ipoc in [1_000u64, 1_012, 1_012, 1_024, 1_000, 1_036] {
        robot
            .send_to(telegram(ipoc).as_bytes(), gw.local_addr())
            .unwrap();
        assert_eq!(ipoc_of(&recv(&robot)), ipoc);
    }
    let report = gw.stop().unwrap();
    assert_eq!(report.session.answered, 6);
    assert_eq!(report.session.duplicates, 1);
    assert_eq!(report.session.stale, 1);
}
