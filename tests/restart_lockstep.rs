//! Issue 16 in lockstep: the gateway process dies during a steady 50 N press
//! (damping.toml on the paper's cell) and a new one starts 0.15 s or 0.6 s
//! later, as `Restart=on-failure` does after a crash or a watchdog kill — a
//! `gateway-crash` fault of `sim::link`'s spec, deterministic, no sockets.
//!
//! The robot holds its last correction while unanswered (a KR C2 until its
//! late limit; here the limit is raised so the robot outlives the outage,
//! the case the issue measured: RKorr.Z −3.61 → 0.00 mm in one reply).
//! Asserted on what the robot and the world see:
//! - with the state record (`resume`): no reply moves the correction by more
//!   than `max_rate · 3 cycles` from the one the robot applies, the true
//!   force stays within 50 ± 10 N, the run goes on to its end;
//! - without it (`cold`): the new process answers no telegram of the session
//!   that was running (fail-stop), so the robot's correction never moves.

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::rsi::config::RsiConfig;
use forcegate::rsi::telegram::TelegramParser;
use forcegate::sim::experiment::{self, Exchange, Observer, Outcome};
use forcegate::sim::link::Source;
use forcegate::sim::scenario::Scenario;

const DAMPING: &str = "rsi_configs/gateway/damping.toml";
const FREE_SPACE: &str = "rsi_configs/scenarios/fig12_damping_free_space.toml";
/// The damping press has settled at 50 N by then.
const CRASH_S: f64 = 10.0;
const PRESS_N: f64 = 50.0;
const BAND_N: f64 = 10.0;
/// Replies carry 4 decimals: two roundings of 0.00005 mm.
const ROUNDING_MM: f64 = 1e-4;

struct Replies {
    parser: TelegramParser,
    z: usize,
    /// (cycle, RKorr.Z) of every reply to the robot.
    sent: Vec<(u64, f64)>,
}

impl Observer for Replies {
    fn exchange(&mut self, x: &Exchange<'_>) {
        if x.source != Source::Robot {
            return;
        }
        if let Some(bytes) = x.reply {
            let t = self.parser.parse(bytes).expect("valid reply");
            self.sent.push((x.cycle, t.value(self.z).expect("RKorr.Z")));
        }
    }
}

fn run(outage_s: f64, mode: &str) -> (Outcome, Replies, GatewayConfig, Scenario) {
    let gw = GatewayConfig::load(Path::new(DAMPING), &[]).unwrap_or_else(|e| panic!("{e}"));
    let until = CRASH_S + outage_s;
    let mut s = Scenario::load(
        Path::new(FREE_SPACE),
        &[
            "duration=\"14s\"".into(),
            format!("link.faults=\"gateway-crash@{CRASH_S}s..{until}s:{mode}\""),
        ],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    s.control = gw.control.clone();
    s.sensor.processing = gw.sensor.processing.clone();
    s.sensor.processing.contact_direction = s.control.contact_direction;
    let mut robot = s.mock_params();
    // The robot rides out the outage holding its correction.
    robot.max_late_consecutive = 10_000;
    robot.max_late_percent = 100.0;
    let rsi = RsiConfig::parse(experiment::ETHERNET_CONFIG, "ethernet_udp.xml").unwrap();
    let layout = rsi.receive_layout();
    let mut replies = Replies {
        parser: TelegramParser::new(layout.clone(), "Sen"),
        z: layout.slot("RKorr", Some("Z")).unwrap(),
        sent: Vec::new(),
    };
    let out = experiment::run_with(&s, &gw, robot, &mut replies).expect("lockstep run");
    (out, replies, gw, s)
}

fn crash_cycle(s: &Scenario) -> u64 {
    // As the spec counts it: the first cycle at or after the time.
    (CRASH_S / s.robot.cycle).ceil() as u64
}

fn resumes_bumplessly(outage_s: f64) {
    let (out, rec, gw, s) = run(outage_s, "resume");
    let bound = gw.control.limits.max_rate * 3.0 * s.robot.cycle;
    let k0 = crash_cycle(&s);
    let before = rec.sent.iter().rev().find(|(k, _)| *k < k0).unwrap().1;
    let after = rec
        .sent
        .iter()
        .find(|(k, _)| *k >= k0)
        .expect("the new process answers the running session");
    eprintln!(
        "outage {outage_s} s: RKorr.Z {before:.4} before the crash, {:.4} at cycle {} after",
        after.1, after.0
    );
    assert!(
        before < -1.0,
        "the set-up is wrong: no correction in force before the crash ({before})"
    );
    for w in rec.sent.windows(2) {
        let step = (w[1].1 - w[0].1).abs();
        assert!(
            step <= bound + ROUNDING_MM,
            "outage {outage_s} s: the robot applied a step of {step:.4} mm (bound {bound:.4}) at cycle {}",
            w[1].0
        );
    }
    let expected = (s.duration / s.robot.cycle).round() as usize;
    assert_eq!(out.trace.t.len(), expected, "{:?}", out.stopped);
    assert!(out.stopped.is_none(), "{:?}", out.stopped);
    for (t, f) in out.trace.t.iter().zip(&out.trace.true_force) {
        if *t >= CRASH_S - 1.0 {
            assert!(
                (f - PRESS_N).abs() <= BAND_N,
                "outage {outage_s} s: true force {f:.1} N at {t:.3} s, outside 50 ± 10 N"
            );
        }
    }
    // And it keeps pressing: settled back at 50 N at the end.
    let last = *out.trace.true_force.last().unwrap();
    assert!((last - PRESS_N).abs() < 1.0, "ends at {last} N");
}

#[test]
fn a_restart_after_150_ms_resumes_the_press_bumplessly() {
    resumes_bumplessly(0.15);
}

#[test]
fn a_restart_after_600_ms_resumes_the_press_bumplessly() {
    resumes_bumplessly(0.6);
}

#[test]
fn without_the_state_record_the_new_process_answers_nothing_of_the_running_session() {
    for outage in [0.15, 0.6] {
        let (out, rec, _, s) = run(outage, "cold");
        let k0 = crash_cycle(&s);
        let answered: Vec<_> = rec.sent.iter().filter(|(k, _)| *k >= k0).collect();
        assert!(
            answered.is_empty(),
            "outage {outage} s: fail-stop answered the running session: {answered:?}"
        );
        // The robot holds what it applied: the force stays where it was.
        let last = *out.trace.true_force.last().unwrap();
        assert!((last - PRESS_N).abs() < BAND_N, "ends at {last} N");
    }
}
