//! `serve` as a production service over loopback: the control-plane runtime
//! around the cycle thread. A served damping law against a mock KR C2 (driven
//! telegram by telegram from the test) and the RDT emulator: `/metrics`
//! counters move while it runs, `/health` goes 503 while the sensor is
//! flagged and back to 200 when it recovers, and a stop returns the report.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use common::Emu;
use forcegate::config::GatewayConfig;
use forcegate::gateway::control_plane::service::{
    self, RecorderTaps, ServiceHooks, ServiceOptions,
};
use forcegate::platform::shutdown::{Reason, Shutdown};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::ft_device::{DeviceConfig, Fault};
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::time::Nanos;

fn get(addr: SocketAddr, path: &str) -> (u16, String) {
    let mut s = TcpStream::connect(addr).expect("metrics server accepts");
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).expect("a response");
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("a status code");
    (status, text)
}

fn metric(body: &str, name: &str) -> f64 {
    body.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.trim().parse().ok())
        .unwrap_or_else(|| panic!("{name} not in /metrics:\n{body}"))
}

/// The mock controller, one telegram per call, waiting for each reply.
struct Robot {
    mock: MockKrc,
    socket: UdpSocket,
    gateway: SocketAddr,
    tx: Vec<u8>,
}

impl Robot {
    /// A default mock on an ephemeral loopback port, talking to `gateway`; replies are
    /// waited for at most 5 s.
    fn new(rsi: &RsiConfig, gateway: SocketAddr) -> Robot {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        Robot {
            mock: MockKrc::new(rsi, MockParams::default()).unwrap(),
            socket,
            gateway,
            tx: Vec::new(),
        }
    }

    fn cycle(&mut self) {
        if self.mock.tick(&mut self.tx).is_none() {
            panic!(
                "the mock stopped RSI: {:?} {:?}",
                self.mock.stop_reason(),
                self.mock.stats()
            );
        }
        self.socket.send_to(&self.tx, self.gateway).unwrap();
        let mut buf = [0u8; 4096];
        let (n, _) = self.socket.recv_from(&mut buf).expect("a reply within 5 s");
        self.mock.on_reply(&buf[..n]);
    }
}

#[test]
fn metrics_move_and_health_follows_the_sensor_during_a_served_law() {
    let emu = Emu::start(DeviceConfig::default(), 7);
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let mut cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/damping.toml"),
        &[
            "rsi.realtime.fifo_priority=0".into(),
            "rsi.realtime.lock_memory=false".into(),
            "rsi.clock_check=false".into(),
            "rsi.allow=[\"127.0.0.1\"]".into(),
            // The robot here runs faster than real time (lockstep over sockets):
            // no IPOC clock check, and
            // its robot-time hold must not turn the outage into a latched stop.
            "sensor.max_hold=\"1h\"".into(),
        ],
    )
    .unwrap();
    cfg.sensor.address = Some(emu.addr);
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop = Shutdown::new();
    let hooks = ServiceHooks {
        on_ready: Box::new(move |rsi, metrics| {
            let _ = ready_tx.send((rsi, metrics));
        }),
        shutdown: stop.clone(),
        signals: false,
    };
    let options = ServiceOptions {
        listen: Some("127.0.0.1:0".parse().unwrap()),
        metrics: Some("127.0.0.1:0".parse().unwrap()),
        preflight_stable: true,
        sensor_wait: Duration::from_secs(5),
        live: None,
        config_file: None,
    };
    let rsi2 = rsi.clone();
    let service = std::thread::spawn(move || {
        service::run(&cfg, &rsi2, options, RecorderTaps::default(), hooks)
    });
    let (gateway, metrics) = ready_rx
        .recv_timeout(Duration::from_secs(10))
        .expect("the service becomes ready");
    let metrics = metrics.expect("metrics address");
    let mut robot = Robot::new(&rsi, gateway);

    for _ in 0..50 {
        robot.cycle();
    }
    let (code, first) = get(metrics, "/metrics");
    assert_eq!(code, 200);
    // The robot has its reply a moment before the cycle thread stores the
    // counter, so a scrape may be one telegram behind, never more (the robot
    // sends the next telegram only after the reply).
    let answered = metric(&first, "forcegate_rsi_answered_total");
    assert!(answered >= 49.0, "{answered}");
    for _ in 0..25 {
        robot.cycle();
    }
    let (_, second) = get(metrics, "/metrics");
    assert!(metric(&second, "forcegate_rsi_answered_total") >= 74.0);
    assert_eq!(
        get(metrics, "/health").0,
        200,
        "fresh sensor during a session"
    );

    // 1,000 connections at once, garbage and half-sent requests on the metrics
    // port: the cycle goes on answering every telegram.
    let flood = std::thread::spawn(move || {
        let mut held = Vec::new();
        for i in 0..1_000 {
            if let Ok(mut c) = TcpStream::connect(metrics) {
                let _ = match i % 3 {
                    0 => c.write_all(b"GET /metrics HTTP/1.1\r\nHost: x"),
                    1 => c.write_all(&[0xff; 512]),
                    _ => Ok(()),
                };
                held.push(c);
            }
        }
        held
    });
    for _ in 0..100 {
        robot.cycle();
    }
    let held = flood.join().expect("flood thread");
    for _ in 0..25 {
        robot.cycle();
    }
    drop(held);
    assert!(robot.mock.stop_reason().is_none());

    // The sensor flags its records: unusable force, /health 503 …
    emu.control.inject(Fault::StatusError {
        status: 0x8000_0000,
        duration_ns: Nanos::from_ns(400_000_000),
    });
    let mut saw_503 = false;
    for _ in 0..2_000 {
        robot.cycle();
        let (code, body) = get(metrics, "/health");
        if code == 503 {
            assert!(body.contains("sensor"), "{body}");
            saw_503 = true;
            break;
        }
    }
    assert!(saw_503, "/health never reported the sensor outage");
    // … and 200 again when the records are clean.
    let mut back = false;
    for _ in 0..2_000 {
        robot.cycle();
        if get(metrics, "/health").0 == 200 {
            back = true;
            break;
        }
    }
    assert!(back, "/health did not recover with the sensor");
    let (_, last) = get(metrics, "/metrics");
    assert!(
        metric(&last, "forcegate_sensor_samples_total") > 0.0,
        "{last}"
    );

    stop.stop(Reason::Requested);
    let outcome = service
        .join()
        .expect("service thread")
        .expect("service ran");
    let sent = robot.mock.stats().sent;
    assert_eq!(outcome.report.session.answered, sent);
    assert_eq!(outcome.report.session.restarts, 0);
    assert_eq!(outcome.metrics, Some(metrics));
    assert!(
        TcpStream::connect(metrics).is_err(),
        "the metrics server stopped"
    );
}

#[test]
fn a_metrics_port_in_use_is_an_error_naming_it_before_ready() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/none.toml"),
        &[
            "rsi.realtime.fifo_priority=0".into(),
            "rsi.realtime.lock_memory=false".into(),
        ],
    )
    .unwrap();
    let ready = Arc::new(AtomicBool::new(false));
    let flag = ready.clone();
    let hooks = ServiceHooks {
        on_ready: Box::new(move |_, _| flag.store(true, Ordering::Relaxed)),
        shutdown: Shutdown::new(),
        signals: false,
    };
    let options = ServiceOptions {
        listen: Some("127.0.0.1:0".parse().unwrap()),
        metrics: Some(addr),
        preflight_stable: true,
        sensor_wait: Duration::from_secs(1),
        live: None,
        config_file: None,
    };
    let err = service::run(&cfg, &rsi, options, RecorderTaps::default(), hooks)
        .expect_err("a taken port is refused");
    assert_eq!(
        err.to_string(),
        format!("metrics/health server: cannot listen on {addr}")
    );
    assert!(!ready.load(Ordering::Relaxed), "READY came before the bind");
}

#[test]
fn serve_records_its_session_through_the_service() {
    let dir = std::env::temp_dir().join(format!("forcegate-service-rec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/none.toml"),
        &[
            "rsi.realtime.fifo_priority=0".into(),
            "rsi.realtime.lock_memory=false".into(),
            // Lockstep over sockets, faster than real time.
            "rsi.clock_check=false".into(),
            format!("record.dir={:?}", dir.display().to_string()),
        ],
    )
    .unwrap();
    let recording =
        forcegate::record::RecorderConfig::from_gateway(&cfg).map(|config| service::Recording {
            config,
            metadata: forcegate::record::Metadata::new("serve", &cfg, ""),
        });
    assert!(recording.is_some());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let stop = Shutdown::new();
    let hooks = ServiceHooks {
        on_ready: Box::new(move |rsi, _| {
            let _ = ready_tx.send(rsi);
        }),
        shutdown: stop.clone(),
        signals: false,
    };
    let options = ServiceOptions {
        listen: Some("127.0.0.1:0".parse().unwrap()),
        metrics: None,
        preflight_stable: true,
        sensor_wait: Duration::from_secs(1),
        live: None,
        config_file: None,
    };
    let (c, r2) = (cfg.clone(), rsi.clone());
    let service = std::thread::spawn(move || {
        service::run_recording(&c, &r2, options, RecorderTaps::default(), recording, hooks)
    });
    let gateway = ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
    let mut robot = Robot::new(&rsi, gateway);
    for _ in 0..40 {
        robot.cycle();
    }
    stop.stop(Reason::Requested);
    let outcome = service.join().unwrap().expect("service ran");
    let rec = outcome
        .report
        .recording
        .expect("recording stats in the report");
    assert_eq!(rec.cycles, outcome.report.session.answered, "{rec:?}");
    assert_eq!(rec.files.len(), 1, "{rec:?}");
    assert!(rec.files[0].starts_with(&dir));
    assert!(rec.failed.is_none(), "{rec:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
