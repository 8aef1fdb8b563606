//! Issue 16, the restart-state record at the endpoint and the file (the
//! review's findings): what a restarted endpoint does with a record when the
//! first telegram after the restart is not the recorded controller continuing
//! its run, with a record it could never have written, in relative mode; and
//! what the state file refuses (a symbolic link, a file others may write, a
//! file another gateway holds). Deterministic: no sockets, no clock.

use std::net::SocketAddr;
use std::path::Path;

use forcegate::config::{CorrectionMode, GatewayConfig};
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::cycle::restart::{RECORD_LEN, Snapshot, Startup};
use forcegate::platform::state_file::StateFile;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::time::Mono;

const CYCLE_NS: u64 = 12_000_000;

fn rsi() -> RsiConfig {
    RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap()
}

fn config(sets: &[&str]) -> GatewayConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    GatewayConfig::load(Path::new("rsi_configs/gateway/none.toml"), &sets).unwrap()
}

/// A session of `n` telegrams on a fresh endpoint; the endpoint, the mock
/// (to go on sending) and the time of the last telegram.
fn session(cfg: &GatewayConfig, n: u64) -> (RsiEndpoint, MockKrc, u64) {
    session_on(&rsi(), cfg, n)
}

/// [`session`] with the controller XML `rsi`.
fn session_on(rsi: &RsiConfig, cfg: &GatewayConfig, n: u64) -> (RsiEndpoint, MockKrc, u64) {
    let rsi = rsi.clone();
    let mut ep = RsiEndpoint::new(&rsi, cfg).unwrap();
    let mut mock = MockKrc::new(
        &rsi,
        MockParams {
            max_late_consecutive: u32::MAX,
            max_late_percent: 100.0,
            ..MockParams::default()
        },
    )
    .unwrap();
    let (mut tx, mut out) = (Vec::new(), Vec::new());
    let mut now = 0;
    for k in 0..n {
        now = (k + 1) * CYCLE_NS;
        mock.tick(&mut tx).unwrap();
        let h = ep.exchange(
            Mono::from_ns(now),
            SIMULATED_CONTROLLER,
            &tx,
            &mut { SensorInput::NONE },
            &mut out,
        );
        if h.replied() {
            mock.on_reply(&out);
        }
    }
    (ep, mock, now)
}

fn restarted(cfg: &GatewayConfig, snap: Snapshot, now: u64) -> RsiEndpoint {
    let mut ep = RsiEndpoint::new(&rsi(), cfg).unwrap();
    ep.start(Mono::from_ns(now), Startup::Resume(Box::new(snap)));
    ep
}

/// The next `n` telegrams of `mock` from `from`, from `now` on: how many were answered.
fn answered(ep: &mut RsiEndpoint, mock: &mut MockKrc, from: SocketAddr, now: u64, n: u64) -> u64 {
    let (mut tx, mut out) = (Vec::new(), Vec::new());
    (1..=n)
        .filter(|k| {
            mock.tick(&mut tx).unwrap();
            ep.exchange(
                Mono::from_ns(now + k * CYCLE_NS),
                from,
                &tx,
                &mut { SensorInput::NONE },
                &mut out,
            )
            .replied()
        })
        .count() as u64
}

#[test]
fn the_recorded_controller_continuing_resumes() {
    let cfg = config(&[]);
    let (ep, mut mock, now) = session(&cfg, 50);
    let snap = ep
        .snapshot(Mono::from_ns(now), 1)
        .expect("a session to record");
    let mut next = restarted(&cfg, snap, now);
    assert_eq!(
        answered(&mut next, &mut mock, SIMULATED_CONTROLLER, now, 20),
        20
    );
    assert_eq!(next.stats().resumed, 1);
}

#[test]
fn another_source_first_after_the_restart_is_fail_stop_not_a_takeover() {
    let cfg = config(&[]);
    let (ep, mut mock, now) = session(&cfg, 50);
    let snap = ep.snapshot(Mono::from_ns(now), 1).unwrap();
    let mut next = restarted(&cfg, snap, now);
    // Long after the recorded telegram (beyond the peer timeout), another
    // port of the controller's IP sends first.
    let later = now + 150 * CYCLE_NS;
    let other: SocketAddr = "127.0.0.1:49153".parse().unwrap();
    assert_eq!(answered(&mut next, &mut mock, other, later, 10), 0);
    assert!(next.stats().fail_stop > 0);
    // And the recorded controller is not answered either while it keeps sending.
    let later = later + 10 * CYCLE_NS;
    assert_eq!(
        answered(&mut next, &mut mock, SIMULATED_CONTROLLER, later, 30),
        0
    );
}

#[test]
fn a_new_rsi_run_of_the_recorded_controller_is_fail_stop() {
    let cfg = config(&[]);
    let (ep, _, now) = session(&cfg, 50);
    let snap = ep.snapshot(Mono::from_ns(now), 1).unwrap();
    let mut next = restarted(&cfg, snap, now);
    // The robot program restarted RSI: its first telegram carries only the
    // IPOC, which continues by the time passed (a millisecond timestamp).
    let ipoc = snap.last_ipoc + 12 * 10;
    let first = format!("<Rob TYPE=\"KUKA\"><IPOC>{ipoc}</IPOC></Rob>");
    let mut out = Vec::new();
    let h = next.exchange(
        Mono::from_ns(now + 10 * CYCLE_NS),
        SIMULATED_CONTROLLER,
        first.as_bytes(),
        &mut { SensorInput::NONE },
        &mut out,
    );
    assert_eq!(h, Handled::Ignored);
    assert_eq!(next.stats().fail_stop, 1);
    assert_eq!(next.stats().resumed, 0);
}

#[test]
fn a_record_beyond_the_configs_limits_is_not_resumed() {
    let cfg = config(&[]);
    let (ep, mut mock, now) = session(&cfg, 50);
    let mut snap = ep.snapshot(Mono::from_ns(now), 1).unwrap();
    snap.correction[2] = -(cfg.control.limits.max_correction + 1.0);
    let mut next = restarted(&cfg, snap, now);
    assert_eq!(
        answered(&mut next, &mut mock, SIMULATED_CONTROLLER, now, 20),
        0
    );
    assert!(next.stats().fail_stop > 0);
}

#[test]
fn relative_corrections_are_recorded_but_never_resumed() {
    let cfg = config(&["rsi.correction=\"relative\""]);
    assert_eq!(cfg.rsi.correction, CorrectionMode::Relative);
    let (ep, mut mock, now) = session(&cfg, 50);
    // Recorded, so that a restart knows a session was running ...
    let snap = ep
        .snapshot(Mono::from_ns(now), 1)
        .expect("a running session is recorded");
    // ... and is fail-stop, not a normal start: a robot with HOLDON re-applied
    // the last increment while unanswered, so the record is not what it applies.
    let mut next = restarted(&cfg, snap, now);
    assert_eq!(
        answered(&mut next, &mut mock, SIMULATED_CONTROLLER, now, 20),
        0
    );
    assert_eq!(next.stats().resumed, 0);
    assert!(next.stats().fail_stop > 0);
}

#[test]
fn axis_corrections_are_recorded_but_never_resumed() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ros_rsi_ethernet_ak.xml")).unwrap();
    let cfg = config(&[]);
    let (ep, mut mock, now) = session_on(&rsi, &cfg, 50);
    let snap = ep
        .snapshot(Mono::from_ns(now), 1)
        .expect("a running session is recorded");
    let mut next = RsiEndpoint::new(&rsi, &cfg).unwrap();
    next.start(Mono::from_ns(now), Startup::Resume(Box::new(snap)));
    assert_eq!(
        answered(&mut next, &mut mock, SIMULATED_CONTROLLER, now, 20),
        0
    );
    assert!(next.stats().fail_stop > 0);
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("forcegate-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn the_state_file_refuses_links_shared_and_open_files() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("file");
    let target = dir.join("target");
    std::fs::write(&target, vec![7u8; 3200]).unwrap();
    let link = dir.join("link.state");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let e = StateFile::open(&link, RECORD_LEN)
        .err()
        .expect("a link is refused");
    assert!(e.to_string().contains("symbolic link"), "{e}");
    assert_eq!(
        std::fs::read(&target).unwrap().len(),
        3200,
        "the target is untouched"
    );

    let shared = dir.join("shared.state");
    std::fs::write(&shared, vec![0u8; RECORD_LEN]).unwrap();
    std::fs::set_permissions(&shared, std::fs::Permissions::from_mode(0o666)).unwrap();
    let e = StateFile::open(&shared, RECORD_LEN)
        .err()
        .expect("group/other-writable is refused");
    assert!(e.to_string().contains("writable by group or others"), "{e}");

    let own = dir.join("own.state");
    let held = StateFile::open(&own, RECORD_LEN).expect("a new file is created");
    let e = StateFile::open(&own, RECORD_LEN)
        .err()
        .expect("a held file is refused");
    assert!(e.to_string().contains("in use"), "{e}");
    drop(held);
    StateFile::open(&own, RECORD_LEN).expect("free again once the holder is gone");
    let _ = std::fs::remove_dir_all(&dir);
}
