//! A `forcegate serve` child process for tests that need the real binary: its
//! RSI and metrics addresses from the start-up line, plain HTTP GETs of
//! `/metrics` and `/health`, and SIGTERM with the JSON report. Loopback only;
//! every wait is bounded. Included with `#[path]` by the crates that use it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// `serve` with the damping law on an ephemeral loopback port, unprivileged, no
/// IPOC clock check (a lockstep mock sends faster than real time) and no restart
/// record, then `extra`.
pub fn damping_serve_args<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut a = vec![
        "serve",
        "--config",
        "rsi_configs/gateway/damping.toml",
        "--listen",
        "127.0.0.1:0",
        "--allow",
        "127.0.0.1",
        "--set",
        "rsi.realtime.fifo_priority=0",
        "--set",
        "rsi.realtime.lock_memory=false",
        "--set",
        "rsi.clock_check=false",
        "--set",
        "rsi.state_file=\"\"",
    ];
    a.extend_from_slice(extra);
    a
}

/// A running `forcegate serve`.
pub struct Served {
    child: Child,
    /// The bound RSI address.
    pub rsi: SocketAddr,
    /// The bound `/metrics` + `/health` address, if served.
    pub metrics: Option<SocketAddr>,
    lines: mpsc::Receiver<String>,
    early: Vec<String>,
}

/// The bound RSI address and metrics address of the start-up line.
fn startup_line(line: &str) -> Option<(SocketAddr, Option<SocketAddr>)> {
    let rest = line.split("serving RSI (Udp) on ").nth(1)?;
    let rsi = rest.split_whitespace().next()?.parse().ok()?;
    let metrics = line
        .split("/metrics and /health on http://")
        .nth(1)
        .and_then(|m| m.split([';', ' ']).next())
        .and_then(|m| m.parse().ok());
    Some((rsi, metrics))
}

impl Served {
    /// Starts `forcegate ARGS` (from the package root) and waits — at most 60 s
    /// — for its start-up line; panics with its stderr when it exits instead.
    pub fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_forcegate"))
            .args(args)
            .env("RUST_LOG", "info")
            .env_remove("NOTIFY_SOCKET")
            .env_remove("WATCHDOG_USEC")
            .env_remove("WATCHDOG_PID")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("forcegate runs");
        let stderr = child.stderr.take().expect("stderr");
        let (tx, lines) = mpsc::channel();
        // Drains stderr so the child never blocks on a full pipe.
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut early = Vec::new();
        loop {
            match lines.recv_timeout(Duration::from_secs(60)) {
                Ok(line) => {
                    let hit = startup_line(&line);
                    early.push(line);
                    if let Some((rsi, metrics)) = hit {
                        return Self {
                            child,
                            rsi,
                            metrics,
                            lines,
                            early,
                        };
                    }
                }
                Err(_) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("serve {args:?} gave no start-up line: {early:#?}");
                }
            }
        }
    }

    /// The stderr lines up to the start-up line.
    pub fn early_lines(&self) -> &[String] {
        &self.early
    }

    /// `GET path` on the metrics address: (status code, body).
    pub fn get(&self, path: &str) -> (u16, String) {
        http_get(self.metrics.expect("serve runs with --metrics"), path)
    }

    /// SIGTERM; the process must exit 0. Its stdout and every stderr line.
    pub fn terminate(mut self) -> (String, Vec<String>) {
        let pid = self.child.id().to_string();
        let status = Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .expect("kill runs");
        assert!(status.success(), "kill -TERM {pid}");
        let mut stdout = String::new();
        if let Some(mut out) = self.child.stdout.take() {
            out.read_to_string(&mut stdout).expect("stdout");
        }
        let status = self.child.wait().expect("exits");
        let mut log = std::mem::take(&mut self.early);
        log.extend(self.lines.try_iter());
        assert!(status.success(), "serve exited {status:?}: {log:#?}");
        (stdout, log)
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        // A failing test leaves no gateway running.
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A plain HTTP/1.1 GET on loopback (bounded by 10 s timeouts): (status, body).
pub fn http_get(addr: SocketAddr, path: &str) -> (u16, String) {
    assert!(addr.ip().is_loopback(), "tests talk to loopback only");
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(10)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.set_write_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).expect("response");
    let text = String::from_utf8_lossy(&raw).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").expect("HTTP head and body");
    let code = head
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .expect("status code");
    // hyper may answer with chunked transfer encoding.
    let body = if head
        .to_ascii_lowercase()
        .contains("transfer-encoding: chunked")
    {
        dechunk(body)
    } else {
        body.to_string()
    };
    (code, body)
}

fn dechunk(mut s: &str) -> String {
    let mut out = String::new();
    while let Some((size, rest)) = s.split_once("\r\n") {
        let n = usize::from_str_radix(size.trim(), 16).expect("chunk size");
        if n == 0 {
            break;
        }
        out.push_str(&rest[..n]);
        s = &rest[n..];
        s = s.strip_prefix("\r\n").unwrap_or(s);
    }
    out
}

/// Runs `forcegate mock-krc --lockstep` against `gateway` for `cycles` telegrams
/// (extra `args` appended) and returns its JSON statistics.
pub fn mock_krc_lockstep(gateway: SocketAddr, cycles: u64, args: &[&str]) -> serde_json::Value {
    assert!(gateway.ip().is_loopback());
    let out = Command::new(env!("CARGO_BIN_EXE_forcegate"))
        .args([
            "mock-krc",
            "--rsi-config",
            "rsi_configs/krc2/ethernet_udp.xml",
            "--gateway",
            &gateway.to_string(),
            "--lockstep",
            "--cycles",
            &cycles.to_string(),
        ])
        .args(args)
        .output()
        .expect("mock-krc runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "mock-krc: {:?}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("mock-krc JSON: {e}\n{stdout}"))
}
