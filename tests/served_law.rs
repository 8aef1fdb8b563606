//! A served law over loopback (`serve` ↔ `sim`) reaches the same steady state
//! as the lockstep experiment: the shipped gateway config runs in a real
//! `Gateway` (RSI thread + RDT sensor client), the simulated cell (mock KR C2 +
//! RDT emulator sharing one world) drives it in real time over 127.0.0.1, and
//! the result is compared with `experiment::run` of the same scenario and law.
//!
//! Not bit-identical by design: the served path sees the force one sensor
//! sample (≈ one cycle) later and under real-time jitter, and replies carry 4
//! decimals instead of 6. Eq. (8) (damping: F = d·Ẋ_d) and the integral law
//! (F → F_d) fix the steady state regardless of delay, so both must settle to
//! the same force. The transients do differ: with damping.toml the served
//! path's extra delay lets the force dip below `force_off` (2 N) after the
//! first rebound (~3.3 s), so it switches back to d_free for a moment, which
//! the lockstep run (minimum ~6 N) never does; hence 9 s runs, compared over
//! a settled last second as well as by the metrics (last 20 %, final sample).
//!
//! Only what does not depend on scheduling is asserted: a loaded machine may
//! deschedule a thread for a cycle or more, so how many replies are late,
//! whether a backlog forms and when exactly contact happens are not tested
//! here. The lockstep equivalent with a deterministic share of late replies
//! and telegrams is `tests/link_faults.rs`
//! (`two_percent_late_replies_leave_the_steady_state_where_the_law_puts_it`);
//! late-reply counts at a real cycle are measured by `tools/bench-turnaround.sh`.

mod common;

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::experiment;
use forcegate::sim::scenario::Scenario;

/// Relative tolerance on the steady-state force (delay + jitter + decimals).
const FORCE_TOLERANCE: f64 = 0.02;
/// The settled window at the end of each run, s of robot time: both paths are
/// within 2 % of their final force by ~7.5 s on the paper's cell.
const SETTLED_WINDOW_S: f64 = 1.0;

struct Case {
    gateway: &'static str,
    scenario: &'static str,
    /// Robot time (= wall time of the served run), s. The shipped laws settle
    /// (±2 %) after ~7 s on the paper's cell (impact at 5–10 mm/s into 82 N/mm
    /// overshoots to 130–230 N first), so 9 s leaves a settled last second.
    duration_s: f64,
    /// The steady-state force the law promises, N.
    expected_force: f64,
}

fn loopback_overrides() -> Vec<String> {
    [
        "rsi.listen=\"127.0.0.1:0\"",
        "rsi.realtime.fifo_priority=0",
        "rsi.realtime.lock_memory=false",
    ]
    .map(String::from)
    .to_vec()
}

/// Mean of `force` over the samples with `t` in the last `window` seconds.
fn settled_mean(t: &[f64], force: &[f64], window: f64) -> f64 {
    let end = t.last().copied().unwrap_or(0.0);
    let tail: Vec<f64> = t
        .iter()
        .zip(force)
        .filter(|(ti, _)| **ti > end - window)
        .map(|(_, f)| *f)
        .collect();
    assert!(!tail.is_empty(), "empty trace");
    tail.iter().sum::<f64>() / tail.len() as f64
}

fn served_matches_lockstep(case: &Case) {
    let cfg = GatewayConfig::load(Path::new(case.gateway), &loopback_overrides())
        .unwrap_or_else(|e| panic!("{}: {e}", case.gateway));
    assert!(cfg.rsi.listen.is_some_and(|a| a.ip().is_loopback()));
    let mut s = Scenario::load(
        Path::new(case.scenario),
        &[
            format!("duration=\"{}s\"", case.duration_s),
            // A loaded CI machine may deschedule a thread for a while; the mock
            // must not stop RSI over it (lateness is bounded below instead).
            "robot.max_late_consecutive=1000".into(),
            "robot.max_late_percent=100.0".into(),
        ],
    )
    .unwrap_or_else(|e| panic!("{}: {e}", case.scenario));
    // One law on both paths: the gateway config's, with its processing (tare,
    // orientation), so the world's sensor model and the gateway agree.
    s.control = cfg.control.clone();
    s.sensor.processing = cfg.sensor.processing.clone();
    s.sensor.processing.contact_direction = s.control.contact_direction;

    let lockstep = experiment::run(&s).expect("lockstep experiment");

    let ethernet = cfg
        .rsi
        .ethernet_config
        .clone()
        .expect("shipped gateway configs name their Ethernet config");
    let rsi = RsiConfig::load(&ethernet).expect("ethernet config");
    let (cell, report) = common::serve_cell(&s, &rsi, cfg);

    let cycles = (s.duration / s.robot.cycle).round() as u64;
    let served = &cell.metrics;
    let reference = &lockstep.metrics;
    eprintln!(
        "{}: served final {:.3} N steady {:.3} N contact {:?} | lockstep final {:.3} N steady {:.3} N contact {:?} | mock {:?} | gateway late {} max turnaround {:.3} ms | sensor {:?}",
        case.gateway,
        served.final_force_n,
        served.segments[0].steady_state_force_n,
        served.time_to_contact_s,
        reference.final_force_n,
        reference.segments[0].steady_state_force_n,
        reference.time_to_contact_s,
        cell.mock,
        report.session.late,
        report.session.max_turnaround_ns.as_ns() as f64 * 1e-6,
        report.sensor,
    );

    // The robot side: nothing rejected, RSI never stopped, every telegram sent.
    assert!(
        cell.invalid_replies.is_empty(),
        "invalid replies: {:?}",
        cell.invalid_replies
    );
    assert_eq!(cell.stopped, None, "the mock KR C2 stopped RSI");
    assert_eq!(cell.mock.sent, cycles);
    assert_eq!(cell.mock.invalid, 0);
    // The gateway side: every telegram it received was answered, or skipped
    // because a newer one was already queued (a stall's backlog); the IPOC
    // gaps it saw are those skips, not losses.
    assert_eq!(
        report.session.answered + report.session.backlog_skipped,
        cycles,
        "{:?}",
        report.session
    );
    assert!(
        report.session.missed <= report.session.backlog_skipped,
        "{:?}",
        report.session
    );
    assert_eq!(report.endpoint.invalid, 0);
    let health = report.sensor.expect("the gateway used the RDT sensor");
    assert!(health.received > 0, "{health:?}");
    // Loopback loses a datagram only when the gateway's socket buffer overflowed,
    // i.e. when the sensor task was starved (it happened once under a parallel
    // `cargo test` at load 7.8): a scheduling matter, so only a bound is asserted —
    // a stream that really drops (a wrong RDT sequence handling) loses far more.
    assert!(health.lost * 100 <= health.received, "{health:?}");
    assert_eq!(health.status_errors, 0, "{health:?}");
    assert_eq!(health.device_restarts, 0, "{health:?}");

    // Both reach contact ...
    assert!(
        served.time_to_contact_s.is_some() && reference.time_to_contact_s.is_some(),
        "no contact: served {:?}, lockstep {:?}",
        served.time_to_contact_s,
        reference.time_to_contact_s
    );
    // ... and settle on the law's force, within 2 % of it and of each other.
    let served_settled = settled_mean(&cell.trace.t, &cell.trace.true_force, SETTLED_WINDOW_S);
    let ref_settled = settled_mean(
        &lockstep.trace.t,
        &lockstep.trace.true_force,
        SETTLED_WINDOW_S,
    );
    eprintln!(
        "{}: settled (last {SETTLED_WINDOW_S} s) served {served_settled:.3} N, lockstep {ref_settled:.3} N",
        case.gateway
    );
    for (what, f) in [("served", served_settled), ("lockstep", ref_settled)] {
        assert!(
            (f - case.expected_force).abs() <= FORCE_TOLERANCE * case.expected_force,
            "{what}: settled force {f} N, the law promises {} N",
            case.expected_force
        );
    }
    for (what, a, b) in [
        ("settled", served_settled, ref_settled),
        (
            "steady-state (metrics)",
            served.segments[0].steady_state_force_n,
            reference.segments[0].steady_state_force_n,
        ),
        ("final", served.final_force_n, reference.final_force_n),
    ] {
        assert!(
            (a - b).abs() <= FORCE_TOLERANCE * b.abs(),
            "{what} force: served {a} N vs lockstep {b} N"
        );
    }
    assert!(served.stable && reference.stable, "both runs stable");
}

#[test]
fn damping_served_matches_lockstep() {
    served_matches_lockstep(&Case {
        gateway: "rsi_configs/gateway/damping.toml",
        scenario: "rsi_configs/scenarios/fig12_damping_free_space.toml",
        duration_s: 9.0,
        // Eq. (8): F = d·Ẋ_d = 5 N·s/mm · 10 mm/s.
        expected_force: 50.0,
    });
}

#[test]
fn explicit_i_served_matches_lockstep() {
    served_matches_lockstep(&Case {
        gateway: "rsi_configs/gateway/explicit_i.toml",
        scenario: "rsi_configs/scenarios/explicit_i_free_space.toml",
        duration_s: 9.0,
        // The integrator drives F to F_d.
        expected_force: 50.0,
    });
}
