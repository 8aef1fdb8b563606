//! Issue 16 over real sockets and a real process death: `serve` with the
//! damping law answers a mock KR C2 paced at 12 ms, is SIGKILLed in the
//! middle of the session, and the same command starts again 0.15 s or 0.6 s
//! later on the same port — what `Restart=on-failure` does. The mock goes on
//! sending every cycle and holds its correction while unanswered (a KR C2
//! whose late limit outlives the outage).
//!
//! - With the state file: every reply the robot receives is within
//!   `max_rate · 3 cycles` of the one it applied before (the restarted process
//!   resumes the correction in force, it does not answer from zero).
//! - The same over TCP: the controller reconnects to the restarted process,
//!   whose new connection from the recorded IP continues the session.
//! - A watchdog kill (the process stalled longer than the restart gap, then
//!   killed): the record is stale, the restart is fail-stop.
//! - Without one (`rsi.state_file = ""`): the restarted process answers no
//!   telegram of the running session (fail-stop); after the controller was
//!   silent for the restart gap, a new session is answered.
//!
//! The sensor (emulator) reads no force, so the damping law moves the tool at
//! Ẋ_d: a correction that grows every cycle, which a restart from zero would
//! step back by millimetres.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use forcegate::rsi::config::RsiConfig;
use forcegate::rsi::framing::Framer;
use forcegate::rsi::telegram::TelegramParser;
use forcegate::sim::ft_device::DeviceConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};

const XML: &str = "rsi_configs/krc2/ethernet_udp.xml";
const XML_TCP: &str = "rsi_configs/krc2/ethernet_tcp.xml";
/// damping.toml: max_rate 50 mm/s × 3 cycles of 12 ms.
const MAX_STEP_MM: f64 = 1.8;
const ROUNDING_MM: f64 = 1e-4;
const CYCLE: Duration = Duration::from_millis(12);

struct Served {
    child: Child,
    log: Arc<Mutex<Vec<String>>>,
}

/// A test that fails half-way leaves no gateway running.
impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The restart gap of the resume cases, cycles: 6 s, for a debug build whose
/// start-up (validation, pre-flight analysis, sensor) takes most of a second
/// on this shared machine — the restarted process must be answering within it.
const GAP_CYCLES: &str = "rsi.restart_gap_cycles=500";

fn serve(port: u16, sensor: SocketAddr, state_file: &str) -> Served {
    let gap = if state_file.is_empty() {
        DEFAULT_GAP
    } else {
        GAP_CYCLES
    };
    serve_on(XML, port, sensor, state_file, gap)
}

/// The shipped restart gap: 100 cycles, 1.2 s.
const DEFAULT_GAP: &str = "rsi.restart_gap_cycles=100";

fn serve_on(xml: &str, port: u16, sensor: SocketAddr, state_file: &str, gap: &str) -> Served {
    let listen = format!("127.0.0.1:{port}");
    let sensor = sensor.to_string();
    let state = format!("rsi.state_file=\"{state_file}\"");
    let mut child = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args([
            "serve",
            "--config",
            "rsi_configs/gateway/damping.toml",
            "--rsi-config",
            xml,
            "--listen",
            &listen,
            "--sensor",
            &sensor,
            "--allow",
            "127.0.0.1",
            "--no-record",
            "--set",
            "rsi.realtime.fifo_priority=0",
            "--set",
            "rsi.realtime.lock_memory=false",
            "--set",
            &state,
            "--set",
            gap,
        ])
        .env("RUST_LOG", "info")
        .env_remove("NOTIFY_SOCKET")
        .env_remove("RUNTIME_DIRECTORY")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("forcegate runs");
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let log = Arc::new(Mutex::new(Vec::new()));
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        assert!(Instant::now() < deadline, "no start-up line: {log:?}");
        let line = lines.next().expect("stderr open").unwrap();
        let up = line.contains("serving RSI (");
        log.lock().unwrap().push(line);
        if up {
            break;
        }
    }
    let sink = log.clone();
    std::thread::spawn(move || {
        for line in lines.map_while(Result::ok) {
            sink.lock().unwrap().push(line);
        }
    });
    Served { child, log }
}

/// The robot: a mock KR C2 that sends every 12 ms (at least) whether or not
/// it was answered, and applies what comes back.
/// The robot's side of the wire: UDP, or a TCP connection it re-opens when
/// the gateway's end goes away (a controller reconnecting to a restarted PC).
enum Wire {
    Udp(UdpSocket),
    Tcp {
        stream: Option<TcpStream>,
        framer: Framer,
    },
}

impl Wire {
    /// Sends `tx` and waits at most one cycle for one reply into `doc`.
    fn exchange(&mut self, to: SocketAddr, tx: &[u8], doc: &mut Vec<u8>) -> bool {
        match self {
            Wire::Udp(socket) => {
                socket.send_to(tx, to).unwrap();
                let mut buf = [0u8; 4096];
                match socket.recv_from(&mut buf) {
                    Ok((n, _)) => {
                        doc.clear();
                        doc.extend_from_slice(&buf[..n]);
                        true
                    }
                    Err(_) => false,
                }
            }
            Wire::Tcp { stream, framer } => {
                if stream.is_none() {
                    *stream = TcpStream::connect_timeout(&to, CYCLE).ok();
                    framer.clear();
                    if let Some(s) = stream.as_ref() {
                        s.set_read_timeout(Some(CYCLE)).unwrap();
                        s.set_nodelay(true).unwrap();
                    }
                }
                let Some(s) = stream.as_mut() else {
                    return false;
                };
                if s.write_all(tx).is_err() {
                    *stream = None;
                    return false;
                }
                let deadline = Instant::now() + CYCLE;
                let mut buf = [0u8; 4096];
                while Instant::now() < deadline {
                    if framer.next_document(doc) {
                        return true;
                    }
                    match s.read(&mut buf) {
                        Ok(0) | Err(_) if Instant::now() >= deadline => break,
                        Ok(0) => {
                            *stream = None;
                            return false;
                        }
                        Ok(n) => framer.push(&buf[..n]),
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                        Err(e) if e.kind() == std::io::ErrorKind::TimedOut => break,
                        Err(_) => {
                            *stream = None;
                            return false;
                        }
                    }
                }
                framer.next_document(doc)
            }
        }
    }
}

struct Robot {
    mock: MockKrc,
    wire: Wire,
    to: SocketAddr,
    parser: TelegramParser,
    z: usize,
    /// RKorr.Z of the last reply received (what the robot applies).
    applied: Option<f64>,
    /// (cycle, RKorr.Z) of every reply.
    replies: Vec<(u64, f64)>,
    cycle: u64,
}

impl Robot {
    fn new(to: SocketAddr) -> Robot {
        Robot::on(XML, to)
    }

    fn on(xml: &str, to: SocketAddr) -> Robot {
        let rsi = RsiConfig::load(Path::new(xml)).unwrap();
        let layout = rsi.receive_layout();
        let wire = if xml == XML_TCP {
            Wire::Tcp {
                stream: None,
                framer: Framer::new("Sen"),
            }
        } else {
            let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
            socket.set_read_timeout(Some(CYCLE)).unwrap();
            Wire::Udp(socket)
        };
        Robot {
            // It rides out the outage holding its correction.
            mock: MockKrc::new(
                &rsi,
                MockParams {
                    max_late_consecutive: u32::MAX,
                    max_late_percent: 100.0,
                    ..MockParams::default()
                },
            )
            .unwrap(),
            wire,
            to,
            parser: TelegramParser::new(layout.clone(), "Sen"),
            z: layout.slot("RKorr", Some("Z")).unwrap(),
            applied: None,
            replies: Vec::new(),
            cycle: 0,
        }
    }

    /// Cycles until the law has moved the tool by more than 5 mm (a correction
    /// a restart from zero would step back by far more than the bound), at
    /// most 1000 (a loaded machine answers later, not differently).
    fn press(&mut self) {
        for _ in 0..50 {
            self.run(20);
            if self.applied.is_some_and(|z| z < -5.0) {
                return;
            }
        }
        panic!(
            "the set-up is wrong: RKorr.Z {:?} after {} cycles",
            self.applied, self.cycle
        );
    }

    /// `n` cycles; each waits for its reply at most one cycle.
    fn run(&mut self, n: u64) {
        let (mut tx, mut doc) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let started = Instant::now();
            self.mock.tick(&mut tx).expect("the mock runs");
            if self.wire.exchange(self.to, &tx, &mut doc) {
                let bytes = &doc[..];
                let t = self.parser.parse(bytes).expect("a valid reply");
                let z = t.value(self.z).expect("RKorr.Z");
                if let Some(a) = self.applied {
                    assert!(
                        (z - a).abs() <= MAX_STEP_MM + ROUNDING_MM,
                        "cycle {}: the reply moves RKorr.Z from {a:.4} (applied) to {z:.4}",
                        self.cycle
                    );
                }
                self.applied = Some(z);
                self.replies.push((self.cycle, z));
                self.mock.on_reply(bytes);
            }
            self.cycle += 1;
            // Never faster than the controller's cycle: IPOCs never lead time.
            if let Some(rest) = CYCLE.checked_sub(started.elapsed()) {
                std::thread::sleep(rest);
            }
        }
    }
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A state file holding a record of another boot: the first `serve` starts
/// normally, as after a reboot. (An empty or missing file would make it
/// fail-stop for the restart gap: a first start cannot be told from a restart
/// whose record was removed.)
fn state_path(name: &str) -> PathBuf {
    use forcegate::cycle::restart::{RECORD_LEN, RecordWriter, Snapshot};
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("forcegate-restart-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("session.state");
    let mut record = vec![0u8; RECORD_LEN];
    let old = Snapshot {
        config_hash: 0,
        boot_id: forcegate::platform::state_file::boot_id() ^ 1,
        written_ns: forcegate::time::Mono::from_ns(1),
        last_rx_ns: forcegate::time::Mono::from_ns(1),
        peer: "127.0.0.1:1".parse().unwrap(),
        tcp: false,
        last_ipoc: 1,
        step: 12,
        cycle_index: 0,
        correction: [0.0; 6],
        start_pose: None,
        bias: None,
        stop: None,
        in_contact: false,
        gain: 0.0,
        setpoint: None,
        cell: None,
    };
    RecordWriter::default().write(&mut record, &old);
    std::fs::write(&path, &record).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    path
}

/// SIGTERM, and wait for the clean exit.
fn terminate(mut s: Served) -> Vec<String> {
    let pid = s.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    s.child.wait().unwrap();
    s.log.lock().unwrap().clone()
}

fn kill(mut s: Served) -> Vec<String> {
    s.child.kill().unwrap();
    s.child.wait().unwrap();
    s.log.lock().unwrap().clone()
}

fn resumes_after(outage: Duration, name: &str) {
    resumes_on(XML, outage, name, kill);
}

/// A press, the first process ended by `stop`, the same command again after
/// `outage`: every reply within the step bound (checked by `Robot::run`), and
/// the session resumed.
fn resumes_on(xml: &str, outage: Duration, name: &str, stop: fn(Served) -> Vec<String>) {
    let emu = common::Emu::start(DeviceConfig::default(), 1);
    let port = free_port();
    let state = state_path(name);
    let state = state.to_str().unwrap();
    let first = serve_on(xml, port, emu.addr, state, GAP_CYCLES);
    let mut robot = Robot::on(xml, SocketAddr::from(([127, 0, 0, 1], port)));
    robot.press();
    let _ = stop(first);
    let down_from = robot.cycle;
    let cycles = (outage.as_millis() / CYCLE.as_millis()) as u64;
    robot.run(cycles);
    let second = serve_on(xml, port, emu.addr, state, GAP_CYCLES);
    robot.run(60);
    let log = kill(second);
    let after: Vec<_> = robot
        .replies
        .iter()
        .filter(|(k, _)| *k >= down_from)
        .collect();
    assert!(
        after.len() >= 5, // fail-stop answers none; a loaded machine may miss a few replies
        "the restarted process resumed the session: {after:?} {log:#?}"
    );
    assert!(
        log.iter()
            .any(|l| l.contains("resumed the running RSI session")),
        "{log:#?}"
    );
    let _ = std::fs::remove_dir_all(Path::new(state).parent().unwrap());
    emu.stop();
}

#[test]
fn sigkill_and_a_restart_after_150_ms_resume_the_correction_in_force() {
    resumes_after(Duration::from_millis(150), "150");
}

#[test]
fn sigkill_and_a_restart_after_600_ms_resume_the_correction_in_force() {
    resumes_after(Duration::from_millis(600), "600");
}

#[test]
fn over_tcp_the_reconnected_controller_resumes_the_correction_in_force() {
    resumes_on(XML_TCP, Duration::from_millis(150), "tcp", kill);
}

/// A watchdog kill: the cycle thread stalls (SIGSTOP here) for longer than
/// the restart gap, then the process is killed and started again. Its state
/// record is stale — the session it names may still be running on a
/// controller with a long late limit — so the new process is fail-stop.
#[test]
fn a_stalled_and_killed_process_restarts_fail_stop() {
    let emu = common::Emu::start(DeviceConfig::default(), 3);
    let port = free_port();
    let state = state_path("stall");
    let state = state.to_str().unwrap();
    // The default gap (100 cycles) for this case: the stall outlives it.
    let first = serve_on(XML, port, emu.addr, state, DEFAULT_GAP);
    let mut robot = Robot::new(SocketAddr::from(([127, 0, 0, 1], port)));
    robot.press();
    let pid = first.child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-STOP", &pid])
            .status()
            .unwrap()
            .success()
    );
    let down_from = robot.cycle;
    robot.run(110);
    let _ = kill(first);
    let second = serve_on(XML, port, emu.addr, state, DEFAULT_GAP);
    robot.run(60);
    let log = kill(second);
    let answered: Vec<_> = robot
        .replies
        .iter()
        .filter(|(k, _)| *k >= down_from)
        .collect();
    assert!(
        answered.is_empty(),
        "a stale record was resumed: {answered:?} {log:#?}"
    );
    assert!(log.iter().any(|l| l.contains("stale_state")), "{log:#?}");
    let _ = std::fs::remove_dir_all(Path::new(state).parent().unwrap());
    emu.stop();
}

/// SIGTERM (`systemctl stop`, `systemctl restart`) while the controller is
/// still running RSI: the record stays, and the next start resumes.
#[test]
fn a_clean_stop_during_a_session_keeps_the_record_for_the_next_start() {
    resumes_on(XML, Duration::from_millis(150), "sigterm", terminate);
}

/// A clean stop once the controller has stopped RSI (silent for the restart
/// gap) clears the record: the next start is a normal one, and a robot program
/// that starts RSI right away is answered (the loopback recipe of the README).
#[test]
fn a_clean_stop_after_the_session_ended_clears_the_record() {
    let emu = common::Emu::start(DeviceConfig::default(), 5);
    let port = free_port();
    let state = state_path("cleared");
    let state = state.to_str().unwrap();
    let first = serve_on(XML, port, emu.addr, state, DEFAULT_GAP);
    let mut robot = Robot::new(SocketAddr::from(([127, 0, 0, 1], port)));
    robot.run(40);
    assert!(robot.applied.is_some());
    // RSI stopped; the gateway is stopped more than the gap (1.2 s) later.
    std::thread::sleep(Duration::from_millis(1_500));
    let _ = terminate(first);
    assert!(
        std::fs::read(state).unwrap().iter().all(|&b| b == 0),
        "the record is cleared"
    );
    let second = serve_on(XML, port, emu.addr, state, DEFAULT_GAP);
    let mut next = Robot::new(SocketAddr::from(([127, 0, 0, 1], port)));
    next.run(30);
    let log = kill(second);
    assert!(next.replies.len() >= 5, "{:?} {log:#?}", next.replies);
    let _ = std::fs::remove_dir_all(Path::new(state).parent().unwrap());
    emu.stop();
}

#[test]
fn without_a_state_file_the_restarted_process_is_fail_stop() {
    let emu = common::Emu::start(DeviceConfig::default(), 2);
    let port = free_port();
    let first = serve(port, emu.addr, "");
    // Without a state file even the first start is fail-stop: a process that
    // cannot tell a restart from a first start answers only a session it saw
    // begin after the restart gap of silence.
    std::thread::sleep(Duration::from_millis(1_500));
    let mut robot = Robot::new(SocketAddr::from(([127, 0, 0, 1], port)));
    robot.press();
    let _ = kill(first);
    let down_from = robot.cycle;
    robot.run(12);
    let second = serve(port, emu.addr, "");
    robot.run(60);
    let answered: Vec<_> = robot
        .replies
        .iter()
        .filter(|(k, _)| *k >= down_from)
        .collect();
    assert!(
        answered.is_empty(),
        "fail-stop answered the running session: {answered:?}"
    );
    // The controller stops (its late limit) and, after the restart gap
    // (100 cycles), starts a new session: that one is answered.
    std::thread::sleep(Duration::from_millis(1_500));
    let mut next = Robot::new(SocketAddr::from(([127, 0, 0, 1], port)));
    next.run(20);
    let log = kill(second);
    assert!(
        next.replies.len() >= 3,
        "the new session is answered: {:?} {log:#?}",
        next.replies
    );
    assert!(log.iter().any(|l| l.contains("fail-stop")), "{log:#?}");
    emu.stop();
}
