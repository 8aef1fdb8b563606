//! Ctrl-C (SIGINT) on every long-running command stops it cleanly: exit 0 and its
//! statistics on stdout. Each process is started on loopback with ephemeral ports,
//! the test waits for its start-up line (not for a time), sends SIGINT with
//! `kill -INT`, and waits for the exit (bounded: killed after 60 s).

mod common;

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

const BIN: &str = env!("CARGO_BIN_EXE_forcegate");

struct Run {
    child: Child,
    stderr: mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Run {
    fn start(args: &[&str]) -> Run {
        let mut child = Command::new(BIN)
            .args(args)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("forcegate starts");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Run {
            child,
            stderr: rx,
            seen: Vec::new(),
        }
    }

    /// Waits for a stderr line containing `text` (the command is up).
    fn wait_for(&mut self, text: &str) {
        loop {
            match self.stderr.recv_timeout(Duration::from_secs(60)) {
                Ok(line) => {
                    let found = line.contains(text);
                    self.seen.push(line);
                    if found {
                        return;
                    }
                }
                Err(_) => {
                    let _ = self.child.kill();
                    panic!("no {text:?} on stderr; saw {:#?}", self.seen);
                }
            }
        }
    }

    /// SIGINT, then the exit code and stdout.
    fn interrupt(self) -> (Option<i32>, String, Vec<String>) {
        self.signal("-INT")
    }

    /// `kill SIGNAL` (`-INT`, `-TERM`, `-HUP`), then the exit code and stdout.
    fn signal(mut self, signal: &str) -> (Option<i32>, String, Vec<String>) {
        let pid = self.child.id().to_string();
        let status = Command::new("kill")
            .args([signal, &pid])
            .status()
            .expect("kill runs");
        assert!(status.success());
        let (tx, rx) = mpsc::channel();
        let mut child = self.child;
        let mut out = child.stdout.take().expect("stdout");
        std::thread::spawn(move || {
            let mut s = String::new();
            let _ = out.read_to_string(&mut s);
            let code = child.wait().ok().and_then(|s| s.code());
            let _ = tx.send((code, s, child));
        });
        let (code, stdout, _) = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(r) => r,
            Err(_) => panic!("did not exit within 60 s of {signal}; saw {:#?}", self.seen),
        };
        // The child has exited: read its stderr to EOF (a non-blocking drain raced the
        // reader thread and lost the last lines under load).
        self.seen.extend(self.stderr.iter());
        (code, stdout, self.seen)
    }
}

fn assert_clean(
    what: &str,
    (code, stdout, stderr): (Option<i32>, String, Vec<String>),
    stats: &str,
) {
    assert_eq!(
        code,
        Some(0),
        "{what}: exit code after SIGINT\nstdout: {stdout}\nstderr: {stderr:#?}"
    );
    assert!(
        stdout.contains(stats),
        "{what}: no {stats:?} in stdout: {stdout}\nstderr: {stderr:#?}"
    );
    assert!(
        !stderr.iter().any(|l| l.contains("Interrupted system call")),
        "{what}: {stderr:#?}"
    );
}

#[test]
fn ft_emulator_stops_on_sigint_with_stats() {
    let mut r = Run::start(&[
        "ft-emulator",
        "--listen",
        "127.0.0.1:0",
        "--tcp",
        "127.0.0.1:0",
        "--http",
        "127.0.0.1:0",
    ]);
    r.wait_for("ATI RDT on");
    assert_clean("ft-emulator", r.interrupt(), "\"requests\"");
}

#[test]
fn mock_krc_stops_on_sigint_with_stats() {
    // No gateway listens: every reply is late, which the mock is told to tolerate.
    let mut r = Run::start(&[
        "mock-krc",
        "--rsi-config",
        "rsi_configs/krc2/ros_rsi_ethernet_ak.xml",
        "--gateway",
        "127.0.0.1:9",
        "--max-late-consecutive",
        "100000000",
        "--max-late-percent",
        "100",
    ]);
    r.wait_for("mock-krc: sending");
    assert_clean("mock-krc", r.interrupt(), "\"sent\"");
}

#[test]
fn sim_stops_on_sigint_with_stats() {
    let mut r = Run::start(&[
        "sim",
        "--scenario",
        "rsi_configs/scenarios/demo.toml",
        "--gateway",
        "127.0.0.1:9",
        "--sensor-listen",
        "127.0.0.1:0",
        "--set",
        "duration=\"1h\"",
        "--set",
        "robot.max_late_consecutive=100000000",
        "--set",
        "robot.max_late_percent=100.0",
    ]);
    r.wait_for("sim: scenario");
    assert_clean("sim", r.interrupt(), "telegrams");
}

#[test]
fn serve_stops_on_sigint_with_its_report() {
    let mut r = Run::start(&common::SERVE_ARGS);
    r.wait_for("serving RSI");
    assert_clean("serve", r.interrupt(), "session report");
}

#[test]
fn serve_stops_on_sighup_with_its_report() {
    // A closed terminal or ssh session: the default action would kill serve
    // on the spot, without a Stop, a report or STOPPING=1 (review finding).
    let mut r = Run::start(&common::SERVE_ARGS);
    r.wait_for("serving RSI");
    assert_clean("serve", r.signal("-HUP"), "session report");
}

#[test]
fn serve_stops_on_sigterm_while_waiting_for_a_silent_sensor() {
    // The sensor address is a socket that never answers: start-up waits for it.
    let sensor = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let sensor = sensor.local_addr().unwrap().to_string();
    let mut r = Run::start(&[
        "serve",
        "--config",
        "rsi_configs/gateway/damping.toml",
        "--listen",
        "127.0.0.1:0",
        "--allow",
        "127.0.0.1",
        "--sensor",
        &sensor,
        "--no-record",
        "--set",
        "rsi.realtime.fifo_priority=0",
        "--set",
        "rsi.realtime.lock_memory=false",
    ]);
    r.wait_for("for the sensor at");
    let (code, stdout, stderr) = r.signal("-TERM");
    assert!(
        stderr
            .iter()
            .any(|l| l.contains("SIGTERM: stopping before start")),
        "{stderr:#?}"
    );
    assert!(
        !stderr.iter().any(|l| l.contains("serving RSI")),
        "{stderr:#?}"
    );
    assert_clean("serve", (code, stdout, stderr), "session report");
}

#[test]
fn demo_stops_on_sigint_with_its_table() {
    let mut r = Run::start(&["demo", "--duration", "1h"]);
    r.wait_for("demo: gateway on");
    assert_clean("demo", r.interrupt(), "interrupted (SIGINT/SIGTERM)");
}
