//! `forcegate serve` as a process under a (fake) systemd: READY=1 once the
//! socket is bound, the controller's telegrams answered, SIGTERM during the
//! session → STOPPING=1, the session report on stdout, exit 0.

mod common;

use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};

fn notify_socket(name: &str) -> (UnixDatagram, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("forcegate-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("notify");
    let sock = UnixDatagram::bind(&path).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    (sock, path)
}

/// Notifications until one contains `want` (bounded by the socket's timeout).
fn wait_for(sock: &UnixDatagram, want: &str, seen: &mut Vec<String>) {
    let mut buf = [0u8; 4096];
    loop {
        let n = sock
            .recv(&mut buf)
            .unwrap_or_else(|e| panic!("no {want} ({seen:?}): {e}"));
        let text = String::from_utf8_lossy(&buf[..n]).into_owned();
        let hit = text.lines().any(|l| l == want);
        seen.push(text);
        if hit {
            return;
        }
    }
}

/// A `serve` process under the fake systemd at `notify`, READY, its stderr
/// drained on a thread.
struct Served {
    child: Child,
    addr: SocketAddr,
    /// Lines read while waiting for the start-up line.
    early: Vec<String>,
    drain: std::thread::JoinHandle<Vec<String>>,
}

impl Served {
    fn start(args: &[&str], notify: &UnixDatagram, envs: &[(&str, &OsStr)]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_forcegate"));
        cmd.args(args)
            .env("RUST_LOG", "info")
            .env_remove("WATCHDOG_PID");
        for (k, v) in envs {
            cmd.env(k, v);
        }
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("forcegate runs");
        wait_for(notify, "READY=1", &mut Vec::new());
        // The bound address from the start-up line.
        let stderr = child.stderr.take().unwrap();
        let mut lines = BufReader::new(stderr).lines();
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut early = Vec::new();
        let addr: SocketAddr = loop {
            assert!(Instant::now() < deadline, "no start-up line");
            let line = lines.next().expect("stderr open").unwrap();
            if let Some(rest) = line.split("serving RSI (Udp) on ").nth(1) {
                break rest.split_whitespace().next().unwrap().parse().unwrap();
            }
            early.push(line);
        };
        // Keep draining stderr so the child never blocks on a full pipe.
        let drain = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
        Self {
            child,
            addr,
            early,
            drain,
        }
    }

    /// `n` telegrams of a mock KR C2, each answered.
    fn exchange(&self, n: usize) {
        let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
        let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let (mut tx, mut buf) = (Vec::new(), [0u8; 4096]);
        for _ in 0..n {
            mock.tick(&mut tx).unwrap();
            socket.send_to(&tx, self.addr).unwrap();
            let (n, _) = socket.recv_from(&mut buf).expect("a reply");
            mock.on_reply(&buf[..n]);
        }
    }

    /// SIGTERM; the process must exit 0. Its stdout and stderr lines.
    fn terminate(self, notify: &UnixDatagram) -> (Vec<u8>, Vec<String>) {
        let pid = i32::try_from(self.child.id()).unwrap();
        assert_eq!(send_sigterm(pid), 0);
        wait_for(notify, "STOPPING=1", &mut Vec::new());
        let out = self.child.wait_with_output().expect("exits");
        let mut log = self.early;
        log.extend(self.drain.join().unwrap());
        assert!(out.status.success(), "exit {:?}: {log:?}", out.status);
        (out.stdout, log)
    }
}

#[test]
fn sigterm_during_a_session_stops_cleanly_with_the_report() {
    let (notify, path) = notify_socket("sigterm");
    let mut args = common::SERVE_ARGS.to_vec();
    args.push("--json");
    let served = Served::start(&args, &notify, &[("NOTIFY_SOCKET", path.as_os_str())]);
    served.exchange(30);
    // SIGTERM during the session.
    let (stdout, _) = served.terminate(&notify);
    let report: serde_json::Value =
        serde_json::from_slice(&stdout).expect("the session report as JSON");
    assert_eq!(report["session"]["answered"], 30, "{report}");
    assert_eq!(report["controller"], "127.0.0.1");
    let _ = std::fs::remove_file(&path);
}

/// Without `--json` the report is a table a person reads, not a JSON dump.
#[test]
fn the_session_report_is_a_table_without_json() {
    let (notify, path) = notify_socket("table");
    let served = Served::start(
        &common::SERVE_ARGS,
        &notify,
        &[("NOTIFY_SOCKET", path.as_os_str())],
    );
    served.exchange(30);
    let (stdout, _) = served.terminate(&notify);
    let table = String::from_utf8_lossy(&stdout);
    assert!(
        table.starts_with("forcegate serve — session report"),
        "{table}"
    );
    assert!(
        table.contains("telegrams received / answered      30 / 30"),
        "{table}"
    );
    assert!(table.contains("127.0.0.1:"), "{table}");
    // law none: no sensor, no recording — said so, not zeros.
    assert!(table.contains("n/a (no sensor used)"), "{table}");
    assert!(!table.trim_start().starts_with('{'), "{table}");
    assert!(table.lines().count() < 30, "{table}");
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_control_plane_warning_is_recorded_in_gateway_log() {
    // A watchdog period below 200 ms makes the systemd task warn once at
    // start-up, before any session: the warning waits for the session's
    // file and lands in its /gateway/log with the module it came from.
    let (notify, path) = notify_socket("ctl-log");
    let dir = path.parent().unwrap().join("recordings");
    let mut args: Vec<&str> = common::SERVE_ARGS
        .iter()
        .copied()
        .filter(|a| *a != "--no-record")
        .collect();
    args.extend(["--record", dir.to_str().unwrap()]);
    let served = Served::start(
        &args,
        &notify,
        &[
            ("NOTIFY_SOCKET", path.as_os_str()),
            ("WATCHDOG_USEC", OsStr::new("50000")),
        ],
    );
    served.exchange(10);
    let (_, log) = served.terminate(&notify);
    assert!(
        log.iter()
            .any(|l| l.contains("WatchdogSec is below 200 ms")),
        "{log:?}"
    );
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a recording");
    let mut logs = GatewayLogs(Vec::new());
    forcegate::record::reader::read_file(&file, &mut logs).unwrap();
    let warning = logs
        .0
        .iter()
        .find(|l| {
            l["message"]
                .as_str()
                .unwrap_or("")
                .contains("WatchdogSec is below 200 ms")
        })
        .unwrap_or_else(|| panic!("not in /gateway/log: {:?}", logs.0));
    assert_eq!(warning["level"], 3, "{warning}");
    assert_eq!(
        warning["name"], "forcegate.gateway.control_plane.systemd",
        "{warning}"
    );
    assert!(
        warning["file"].as_str().unwrap().ends_with("systemd.rs"),
        "{warning}"
    );
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

/// The `/gateway/log` messages of a recording.
struct GatewayLogs(Vec<serde_json::Value>);

impl forcegate::record::reader::Visitor for GatewayLogs {
    fn message(
        &mut self,
        msg: &forcegate::record::reader::Message<'_>,
    ) -> Result<(), serde_json::Error> {
        if msg.topic.topic == "/gateway/log" {
            self.0.push(serde_json::from_slice(msg.data)?);
        }
        Ok(())
    }
}

/// SIGTERM through the `kill` command (no `unsafe` in tests).
fn send_sigterm(pid: i32) -> i32 {
    Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status()
        .map_or(-1, |s| s.code().unwrap_or(-1))
}
