//! systemd notification over a fake `NOTIFY_SOCKET`: a Unix datagram socket
//! this test binds in a temporary directory.
//!
//! sd-notify learns the socket only from the process environment, and the
//! environment is process-global. So this file is its own test binary with a
//! single `#[test]`: nothing else in the process reads or writes the
//! environment while it changes it. Watchdog pings are counted per heartbeat
//! step the test drives (and, for the background loop, on tokio's paused
//! virtual clock), never against wall-clock thresholds.

// `std::env::set_var` is `unsafe` in edition 2024: this binary runs one test, so
// no other thread reads the environment while it is set.
#![allow(unsafe_code)]

use std::io::ErrorKind;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use forcegate::gateway::control_plane::systemd::Notifier;
use forcegate::gateway::control_plane::telemetry::{Telemetry, TelemetryInfo};

/// Every datagram queued on the fake socket, as text.
fn drain(sock: &UnixDatagram) -> Vec<String> {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match sock.recv(&mut buf) {
            Ok(n) => out.push(String::from_utf8_lossy(&buf[..n]).into_owned()),
            Err(e) if e.kind() == ErrorKind::WouldBlock => return out,
            Err(e) => panic!("fake notify socket: {e}"),
        }
    }
}

fn pings(msgs: &[String]) -> usize {
    msgs.iter().filter(|m| m.as_str() == "WATCHDOG=1\n").count()
}

fn set_env(key: &str, value: &str) {
    // SAFETY: this binary runs one test, on one thread; no other thread
    // reads or writes the environment while it is changed (see module doc).
    unsafe { std::env::set_var(key, value) };
}

struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn ready_status_watchdog_and_stopping_over_a_fake_notify_socket() {
    let telemetry = Arc::new(Telemetry::new(TelemetryInfo {
        law: "damping".into(),
        rsi_cycle: Duration::from_millis(12),
        sensor_required: true,
    }));

    // Not under systemd: every call is a no-op that succeeds.
    assert!(
        std::env::var_os("NOTIFY_SOCKET").is_none(),
        "run outside systemd"
    );
    let mut off = Notifier::from_env(telemetry.clone());
    assert!(!off.is_active());
    off.ready().unwrap();
    off.stopping().unwrap();

    let dir =
        TempDir(std::env::temp_dir().join(format!("forcegate-notify-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0).unwrap();
    let path = dir.0.join("notify.sock");
    let _ = std::fs::remove_file(&path);
    let sock = UnixDatagram::bind(&path).unwrap();
    sock.set_nonblocking(true).unwrap();
    set_env("NOTIFY_SOCKET", path.to_str().unwrap());
    set_env("WATCHDOG_PID", &std::process::id().to_string());
    set_env("WATCHDOG_USEC", "2000000");

    // ---- step by step: the test owns the heartbeat -----------------------
    let mut n = Notifier::from_env(telemetry.clone());
    assert!(n.is_active());
    assert_eq!(n.watchdog_period(), Some(Duration::from_secs(1)));
    n.ready().unwrap();
    assert_eq!(drain(&sock), ["READY=1\n"]);

    for step in 1..=5 {
        telemetry.beat(forcegate::time::Mono::from_ns(step));
        assert!(n.watchdog_tick().unwrap(), "step {step}");
        assert_eq!(drain(&sock), ["WATCHDOG=1\n"], "step {step}");
    }
    // The cycle thread stalls: no heartbeat, no ping, however often asked.
    for _ in 0..5 {
        assert!(!n.watchdog_tick().unwrap());
    }
    assert!(drain(&sock).is_empty());
    telemetry.beat(forcegate::time::Mono::from_ns(6));
    assert!(n.watchdog_tick().unwrap());
    assert_eq!(pings(&drain(&sock)), 1);

    let text = n.status(tokio::time::Instant::now()).unwrap();
    assert_eq!(drain(&sock), [format!("STATUS={text}\n")]);
    assert!(
        text.starts_with("waiting for the controller (damping)"),
        "{text}"
    );
    n.stopping().unwrap();
    assert_eq!(drain(&sock), ["STOPPING=1\n"]);

    // ---- the background loop, on paused virtual time ----------------------
    set_env("WATCHDOG_USEC", "200000");
    let period = Duration::from_millis(100);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .start_paused(true)
        .build()
        .unwrap();
    rt.block_on(async {
        let n = Notifier::from_env(telemetry.clone());
        assert_eq!(n.watchdog_period(), Some(period));
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(n.run(async {
            let _ = stopped.await;
        }));
        // Pings are due at k·period; the test looks at (k + ½)·period, so
        // between two looks exactly one watchdog tick has run.
        tokio::time::sleep(period / 2).await;
        let first = drain(&sock);
        assert_eq!(pings(&first), 0, "{first:?}");
        assert!(first.iter().any(|m| m.starts_with("STATUS=")), "{first:?}");

        let mut beat = 100;
        for step in 0..10 {
            beat += 1;
            telemetry.beat(forcegate::time::Mono::from_ns(beat));
            tokio::time::sleep(period).await;
            assert_eq!(pings(&drain(&sock)), 1, "step {step}");
        }
        // Hung cycle thread: ten periods without a heartbeat, no ping.
        tokio::time::sleep(period * 10).await;
        let stalled = drain(&sock);
        assert_eq!(pings(&stalled), 0, "{stalled:?}");
        // It recovers: pings resume.
        telemetry.beat(forcegate::time::Mono::from_ns(beat + 1));
        tokio::time::sleep(period).await;
        assert_eq!(pings(&drain(&sock)), 1);

        let _ = stop.send(());
        tokio::time::timeout(Duration::from_secs(30), task)
            .await
            .expect("the notifier stops on shutdown")
            .unwrap();
        assert_eq!(
            drain(&sock).last().map(String::as_str),
            Some("STOPPING=1\n")
        );
    });
}
