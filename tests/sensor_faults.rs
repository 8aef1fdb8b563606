//! RDT emulator ↔ the gateway's sensor client over loopback, through every
//! fault the emulator can inject: the gateway's view of the sensor (the
//! `ServeReport.sensor` health) must show each one, the cycle must keep
//! answering the robot, and the law must hold its correction while the force
//! is unusable.
//!
//! Set-up per fault: an `FtEmulator` (1 kHz, one record per datagram) with a
//! constant wrench, a `Gateway` running the shipped damping law with the
//! emulator as its sensor, and the mock KR C2 in lockstep over UDP.
//!
//! The robot side cannot read the gateway's counters while it runs, but it
//! sees the law's output: with damping (eq. 8, Ẋ = (d·Ẋ_d − F)/d_active) the
//! correction along n advances every cycle at a rate fixed by the force the
//! gateway used — 0.12 mm/cycle in free space (F = 0, d_free), 0.0073
//! mm/cycle pressing with F = 30 N (d_contact) — and not at all while the law
//! holds. So every wait is a condition on the correction, polled cycle by
//! cycle with a cycle budget: "held", "advancing at the free rate", and, to
//! prove that samples produced *after* a fault reached the law, a force
//! marker (set F, wait for its rate). No sleeps, no timing assertions; fault
//! durations are wall time inside the emulator only.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use forcegate::config::GatewayConfig;
use forcegate::ft::Wrench;
use forcegate::ft::health::{HealthSnapshot, NETFT_LATCHED_MONITOR};
use forcegate::gateway::server::{Gateway, ServeReport};
use forcegate::harness::ft_emulator::{EmulatorControl, FtEmulator, SharedWrench};
use forcegate::harness::mock_krc::{self as mock_io, Exchange, MockRun};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::ft_device::{DeviceConfig, DeviceStats, Fault};
use forcegate::sim::mock_krc::{MockKrc, MockParams, MockStats};
use forcegate::time::Nanos;

/// Robot cycle of the shipped config, s (the law integrates per IPOC cycle).
const CYCLE_S: f64 = 0.012;
/// damping.toml: d = 5 N·s/mm, Ẋ_d = 10 mm/s, d_free = 5, d_contact = 33.
const D: f64 = 5.0;
const VELOCITY: f64 = 10.0;
const D_FREE: f64 = 5.0;
const D_CONTACT: f64 = 33.0;
/// The marker force, N: above force_on (5 N), below d·Ẋ_d (50 N).
const MARKER_N: f64 = 30.0;
/// Consecutive cycles a rate (or a hold) must show to count.
const STREAK: u32 = 5;
/// Cycle budget of any single wait (lockstep runs thousands per second).
const WAIT_BUDGET: u64 = 300_000;
/// Length of the timed faults (emulator wall time), ns.
const FAULT_NS: u64 = 300_000_000;
/// Net F/T "error summary + RDT error": an error status, never usable.
const STATUS_ERROR: u32 = 0x8010_0000;

/// The faults run one at a time: six emulator/gateway/mock sets at once on a
/// 2-core machine would starve the sensor threads and blur the attribution.
static SERIAL: Mutex<()> = Mutex::new(());

/// How the correction along n moved in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion {
    /// Exactly unchanged: the law is holding.
    Hold,
    /// Free-space rate: F = 0.
    Free,
    /// Pressing rate for F = MARKER_N.
    Press,
    /// Anything else (a switching cycle, a partial sample).
    Other,
}

fn free_step() -> f64 {
    CYCLE_S * (D * VELOCITY) / D_FREE
}

fn press_step() -> f64 {
    CYCLE_S * (D * VELOCITY - MARKER_N) / D_CONTACT
}

fn classify(step: f64) -> Motion {
    // Replies carry 4 decimals: differences are exact to ±1e-4.
    if step == 0.0 {
        Motion::Hold
    } else if (step - free_step()).abs() < 0.01 {
        Motion::Free
    } else if (step - press_step()).abs() < 0.002 {
        Motion::Press
    } else {
        Motion::Other
    }
}

/// One step of a fault script.
#[derive(Debug, Clone, Copy)]
enum Step {
    /// Hand a fault to the emulator.
    Inject(Fault),
    /// Set the contact force the emulator measures, N.
    Force(f64),
    /// Wait until the correction moves like this for STREAK cycles.
    Await(Motion),
}

/// What the observer saw.
#[derive(Debug, Default)]
struct Seen {
    cycles: u64,
    unanswered: u64,
    /// Cycles spent in each completed wait.
    waits: Vec<(Motion, u64)>,
    /// Per `Await(Hold)`: cycles the correction stayed exactly at one value,
    /// and that value (mm along n).
    holds: Vec<(u64, f64)>,
    /// The wait that ran out of budget, if any.
    timed_out: Option<(usize, Motion)>,
}

struct Rig {
    emulator_stop: Arc<AtomicBool>,
    emulator: Option<JoinHandle<DeviceStats>>,
    control: EmulatorControl,
    wrench: Arc<SharedWrench>,
    gateway: Option<Gateway>,
    rsi: RsiConfig,
}

impl Drop for Rig {
    fn drop(&mut self) {
        drop(self.gateway.take());
        self.emulator_stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.emulator.take() {
            let _ = t.join();
        }
    }
}

fn force(f: f64) -> Wrench {
    // n = [0, 0, −1], sensor frame = base frame (fixed_abc 0, no mounting):
    // pressing along n shows as +Fz.
    Wrench::from([0.0, 0.0, f, 0.0, 0.0, 0.0])
}

fn start_rig() -> Rig {
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let config = DeviceConfig {
        output_rate_hz: 1000,
        records_per_packet: 1,
        // A device up for a while (above FT_RESTART_LOW), so a reboot to 0 is
        // a backward jump whenever in the test process it happens.
        initial_ft_sequence: 1_000_000,
        ..DeviceConfig::default()
    };
    let emulator = FtEmulator::bind(any, config, 7).expect("emulator binds");
    let addr = emulator.local_addr();
    let control = emulator.control();
    let wrench = emulator.wrench();
    wrench.set(force(0.0));
    let emulator_stop = Arc::new(AtomicBool::new(false));
    let flag = emulator_stop.clone();
    let emulator = std::thread::Builder::new()
        .name("ft-emulator".into())
        .spawn(move || emulator.run(flag).expect("emulator runs"))
        .expect("emulator thread");

    let sets: Vec<String> = [
        "rsi.listen=\"127.0.0.1:0\"",
        "rsi.realtime.fifo_priority=0",
        "rsi.realtime.lock_memory=false",
        // Lockstep runs hundreds of robot-seconds; in free space the shipped
        // 50 mm approach limit would end the motion this test watches.
        "control.limits.max_correction=1e7",
        // Lockstep robot time runs far faster than the emulator's wall-clock
        // faults: the hold would exceed the shipped max_hold and stop RSI,
        // which is tested on its own (tests/safety_stop.rs).
        "sensor.max_hold=\"1h\"",
        // The mock runs faster than real time: no IPOC clock check.
        "rsi.clock_check=false",
    ]
    .map(String::from)
    .to_vec();
    let mut cfg = GatewayConfig::load(Path::new("rsi_configs/gateway/damping.toml"), &sets)
        .expect("damping.toml");
    assert_eq!(
        (
            cfg.control.damping.d,
            cfg.control.damping.velocity,
            cfg.control.damping.d_free,
            cfg.control.damping.d_contact
        ),
        (D, VELOCITY, Some(D_FREE), Some(D_CONTACT)),
        "the rates this test expects come from damping.toml"
    );
    cfg.sensor.address = Some(addr);
    let rsi = RsiConfig::load(cfg.rsi.ethernet_config.as_ref().expect("ethernet config"))
        .expect("ethernet config loads");
    let gateway = Gateway::start(&cfg, &rsi, None).expect("gateway starts");
    Rig {
        emulator_stop,
        emulator: Some(emulator),
        control,
        wrench,
        gateway: Some(gateway),
        rsi,
    }
}

/// Runs `script` against a fresh rig: warm-up (tare, free-space motion), the
/// script, then a force marker proving fresh samples reach the law again.
fn run_fault(script: &[Step]) -> (Seen, ServeReport, DeviceStats) {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = start_rig();
    let mut steps = vec![Step::Await(Motion::Free)];
    steps.extend_from_slice(script);
    steps.extend_from_slice(&[
        Step::Force(MARKER_N),
        Step::Await(Motion::Press),
        Step::Force(0.0),
        Step::Await(Motion::Free),
    ]);
    let gateway_addr = rig.gateway.as_ref().map(Gateway::local_addr).unwrap();
    let params = MockParams {
        // The mock's POSCORR limits must not clip the long free-space run.
        limits: [1e7, 1e7, 1e7, 90.0, 90.0, 90.0],
        ..MockParams::default()
    };
    let mut mock = MockKrc::new(&rig.rsi, params).expect("mock");
    let run = MockRun {
        gateway: gateway_addr,
        protocol: rig.rsi.protocol,
        lockstep: true,
        cycle: Duration::from_millis(12),
        cycles: Some(steps.len() as u64 * WAIT_BUDGET),
        reply_timeout: Duration::from_secs(2),
    };
    let stop = AtomicBool::new(false);
    let mut seen = Seen::default();
    let mut pos = 0usize;
    let mut prev: Option<f64> = None;
    let mut streak = 0u32;
    let mut waited = 0u64;
    let mut held_run = 0u64;
    let mut held_value = 0.0;
    let control = rig.control.clone();
    let wrench = rig.wrench.clone();
    let observe = |x: Exchange<'_>| {
        seen.cycles += 1;
        if !x.answered {
            seen.unanswered += 1;
        }
        // Absolute mode: the mock's total correction; along n = −Z.
        let along = -x.mock.correction()[2];
        let motion = prev.map_or(Motion::Other, |p| classify(along - p));
        prev = Some(along);
        // Instant steps run at once; a wait consumes this cycle.
        while let Some(step) = steps.get(pos).copied() {
            match step {
                Step::Inject(f) => assert!(control.inject(f), "emulator stopped"),
                Step::Force(f) => wrench.set(force(f)),
                Step::Await(Motion::Hold) => {
                    // Done when a hold of at least STREAK cycles ends: the
                    // whole held stretch is recorded.
                    waited += 1;
                    if motion == Motion::Hold {
                        if held_run == 0 {
                            held_value = along;
                        }
                        held_run += 1;
                    } else if held_run >= u64::from(STREAK) {
                        seen.waits.push((Motion::Hold, waited));
                        seen.holds.push((held_run, held_value));
                        waited = 0;
                        held_run = 0;
                        pos += 1;
                    } else {
                        held_run = 0;
                    }
                    if waited > WAIT_BUDGET {
                        seen.timed_out = Some((pos, Motion::Hold));
                        stop.store(true, Ordering::Relaxed);
                    }
                    break;
                }
                Step::Await(want) => {
                    waited += 1;
                    streak = if motion == want { streak + 1 } else { 0 };
                    if streak >= STREAK {
                        seen.waits.push((want, waited));
                        streak = 0;
                        waited = 0;
                        pos += 1;
                    } else if waited > WAIT_BUDGET {
                        seen.timed_out = Some((pos, want));
                        stop.store(true, Ordering::Relaxed);
                    }
                    break;
                }
            }
            pos += 1;
        }
        if pos >= steps.len() {
            stop.store(true, Ordering::Relaxed);
        }
    };
    let report = mock_io::run(&mut mock, &run, &stop, observe).expect("mock runs");
    assert!(
        report.invalid_messages.is_empty(),
        "invalid replies: {:?}",
        report.invalid_messages
    );
    let served = rig.gateway.take().expect("gateway").stop().expect("report");
    rig.emulator_stop.store(true, Ordering::Relaxed);
    let device = rig
        .emulator
        .take()
        .expect("emulator")
        .join()
        .expect("emulator thread");
    eprintln!(
        "{script:?}\n  seen {seen:?}\n  mock {:?}\n  sensor {:?}\n  device {device:?}",
        mock.stats(),
        served.sensor
    );
    assert_eq!(
        seen.timed_out, None,
        "a wait ran out of its {WAIT_BUDGET}-cycle budget (step index, motion); seen {seen:?}"
    );
    check_answered(&seen, &mock.stats(), &served);
    (seen, served, device)
}

/// The robot was answered every cycle, whatever the sensor did.
fn check_answered(seen: &Seen, mock: &MockStats, served: &ServeReport) {
    assert_eq!(seen.unanswered, 0, "cycles without a reply");
    assert_eq!(mock.sent, seen.cycles);
    assert_eq!(mock.replies, mock.sent, "every telegram answered: {mock:?}");
    assert_eq!(mock.invalid, 0);
    assert_eq!(mock.late, 0, "lockstep waits for each reply: {mock:?}");
    assert_eq!(served.session.answered, mock.sent);
    assert_eq!(served.session.missed, 0);
    assert_eq!(served.endpoint.invalid, 0);
}

fn health(r: &ServeReport) -> HealthSnapshot {
    let h = r.sensor.expect("the gateway used the RDT sensor");
    assert!(h.received > 0, "{h:?}");
    assert_eq!(h.malformed, 0, "{h:?}");
    assert_eq!(h.out_of_order, 0, "{h:?}");
    // A restart of the stream (the gateway asks for one when an RSI session
    // begins) sets the device's rdt_sequence back to 1 while records of the
    // old stream may still be in flight on loopback: one of them can then
    // repeat a sequence number of the new stream — counted as a duplicate and
    // not used. That race is the OS's timing, not a fault of the run (seen in
    // about one full-suite run in six); anything beyond it is.
    assert!(h.duplicates <= h.stream_restarts.saturating_sub(1), "{h:?}");
    assert_eq!(h.ft_backward, 0, "{h:?}");
    // The run ends on fresh, clean data (the final marker got through).
    assert!(!h.ft_stalled, "{h:?}");
    h
}

/// After the fault the law held one value for a stretch of cycles, from a
/// correction it had reached by moving (not the start pose), then moved on.
fn check_held(seen: &Seen) {
    let [(cycles, value)] = seen.holds[..] else {
        panic!("expected one hold: {seen:?}");
    };
    assert!(cycles >= u64::from(STREAK), "{seen:?}");
    assert!(value > 0.0, "{seen:?}");
}

/// Toggles the marker `rounds` times: each round needs a sample produced after
/// its `Force` step to reach the law.
fn marker_rounds(rounds: usize) -> Vec<Step> {
    (0..rounds)
        .flat_map(|_| {
            [
                Step::Force(MARKER_N),
                Step::Await(Motion::Press),
                Step::Force(0.0),
                Step::Await(Motion::Free),
            ]
        })
        .collect()
}

#[test]
fn drop_fraction_is_counted_as_lost_and_the_law_keeps_running() {
    // Half the records vanish; each marker round needs a kept record after its
    // set, so 30 rounds drop ≥ 1 record with probability 1 − 2⁻³⁰.
    let mut script = vec![Step::Inject(Fault::DropFraction(0.5))];
    script.extend(marker_rounds(30));
    script.push(Step::Inject(Fault::DropFraction(0.0)));
    let (_, served, device) = run_fault(&script);
    let h = health(&served);
    assert!(device.records_dropped > 0, "{device:?}");
    assert!(h.lost > 0, "drops show as lost records: {h:?}");
    assert!(h.lost <= device.records_dropped, "{h:?} vs {device:?}");
    assert_eq!(h.status_errors, 0, "{h:?}");
    assert_eq!(h.device_restarts, 0, "{h:?}");
    assert_eq!(h.ft_stalls, 0, "{h:?}");
}

#[test]
fn silence_holds_the_law_and_reconnects() {
    let (seen, served, device) = run_fault(&[
        Step::Inject(Fault::Silence {
            duration_ns: Nanos::from_ns(FAULT_NS),
        }),
        Step::Await(Motion::Hold),
    ]);
    check_held(&seen);
    let h = health(&served);
    // Silent past the 50 ms backoff: the client re-sent its start command
    // (ignored while the link was down), and the stream resumed with a gap.
    assert!(h.reconnects >= 1, "{h:?}");
    assert!(h.stream_restarts >= 2, "{h:?}");
    assert!(device.ignored_requests >= 1, "{device:?}");
    assert!(h.lost > 0, "{h:?}");
    assert_eq!(h.status_errors, 0, "{h:?}");
    assert_eq!(h.device_restarts, 0, "{h:?}");
    assert_eq!(h.ft_stalls, 0, "{h:?}");
}

#[test]
fn status_error_holds_the_law_and_is_counted() {
    let (seen, served, _) = run_fault(&[
        Step::Inject(Fault::StatusError {
            status: STATUS_ERROR,
            duration_ns: Nanos::from_ns(FAULT_NS),
        }),
        Step::Await(Motion::Hold),
    ]);
    check_held(&seen);
    let h = health(&served);
    assert!(h.status_errors > 0, "{h:?}");
    assert_eq!(h.status_warnings, 0, "{h:?}");
    // Clean again at the end.
    assert_eq!(h.last_status, 0, "{h:?}");
    assert_eq!(h.device_restarts, 0, "{h:?}");
    assert_eq!(h.ft_stalls, 0, "{h:?}");
}

#[test]
fn freeze_is_counted_as_a_stall_and_the_fresh_values_stay_in_use() {
    // The usability rule is fresh + status-clean + finite: a frozen
    // ft_sequence is reported (ft_stalls) but its fresh records are still used,
    // so the law keeps following the force through the freeze.
    let mut script = vec![Step::Inject(Fault::Freeze {
        duration_ns: Nanos::from_ns(FAULT_NS),
    })];
    script.extend(marker_rounds(3));
    let (seen, served, _) = run_fault(&script);
    assert!(seen.holds.is_empty(), "{seen:?}");
    let h = health(&served);
    // Records kept coming with a frozen ft_sequence: one stall episode.
    assert_eq!(h.ft_stalls, 1, "{h:?}");
    assert_eq!(h.lost, 0, "{h:?}");
    assert_eq!(h.status_errors, 0, "{h:?}");
    assert_eq!(h.device_restarts, 0, "{h:?}");
}

#[test]
fn restart_holds_the_law_then_the_client_restarts_the_stream() {
    let (seen, served, _) = run_fault(&[Step::Inject(Fault::Restart), Step::Await(Motion::Hold)]);
    check_held(&seen);
    let h = health(&served);
    // The rebooted device streams nothing until asked: the client's backoff
    // re-sends the start command, and ft_sequence restarting low is seen.
    assert!(h.reconnects >= 1, "{h:?}");
    assert_eq!(h.device_restarts, 1, "{h:?}");
    assert_eq!(h.status_errors, 0, "{h:?}");
    assert_eq!(h.ft_stalls, 0, "{h:?}");
}

#[test]
fn latched_monitor_is_a_warning_and_stays_usable() {
    // 0x80010000 records a user threshold crossing; the measurement is valid
    // (accept_latched_monitor), so the law must keep following the force.
    let mut script = vec![Step::Inject(Fault::LatchMonitor)];
    script.extend(marker_rounds(3));
    let (seen, served, _) = run_fault(&script);
    assert!(seen.holds.is_empty());
    let h = health(&served);
    assert!(h.status_warnings > 0, "{h:?}");
    assert_eq!(h.status_errors, 0, "{h:?}");
    // Latched until a 0x0041 request, which the client never sends.
    assert_eq!(h.last_status, NETFT_LATCHED_MONITOR, "{h:?}");
    assert_eq!(h.device_restarts, 0, "{h:?}");
}
