//! The endpoint's safety rules, telegram by telegram (sans-IO, synthetic time).

use super::*;
use crate::ft::Wrench;
use std::path::Path;

const MS: u64 = 1_000_000;

fn rsi() -> RsiConfig {
    RsiConfig::parse(
        include_str!("../../../rsi_configs/krc2/ethernet_udp.xml"),
        "ethernet_udp.xml",
    )
    .unwrap()
}

fn damping(extra: &str) -> RsiEndpoint {
    let text = format!(
        "[control]\nlaw = \"damping\"\n[control.damping]\nd = 5.0\nvelocity = 10.0\n\
         [control.limits]\nmax_rate = 50.0\nmax_force = 400.0\n\
         [sensor.processing.tare]\nat_start = false\n{extra}"
    );
    let cfg = GatewayConfig::parse(&text, "t", Path::new("."), &[]).unwrap();
    RsiEndpoint::new(&rsi(), &cfg).unwrap()
}

fn telegram(ipoc: u64) -> Vec<u8> {
    format!(
        "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"0.0\" C=\"0.0\"/>\
         <IPOC>{ipoc}</IPOC></Rob>"
    )
    .into_bytes()
}

fn force(f: f64) -> SensorInput {
    SensorInput {
        wrench: Some(Wrench::from([0.0, 0.0, f, 0.0, 0.0, 0.0])),
        samples: 12,
        usable: true,
    }
}

fn robot() -> SocketAddr {
    "10.0.0.5:40001".parse().unwrap()
}

fn z_of(reply: &[u8]) -> f64 {
    let s = std::str::from_utf8(reply).unwrap();
    let a = s.find(" Z=\"").unwrap() + 4;
    let b = a + s[a..].find('"').unwrap();
    s[a..b].parse().unwrap()
}

/// The robot's stream for `cycles` cycles from IPOC 10_000 at 12 ms.
fn run_robot(e: &mut RsiEndpoint, from: u64, cycles: u64, f: f64, out: &mut Vec<u8>) -> Vec<f64> {
    (from..from + cycles)
        .map(|k| {
            let h = e.exchange(
                Mono::from_ns(k * 12 * MS),
                robot(),
                &telegram(10_000 + 12 * k),
                &mut force(f),
                out,
            );
            assert!(h.replied(), "cycle {k}: {h:?}");
            z_of(out)
        })
        .collect()
}

#[test]
fn a_forged_jump_ahead_is_not_answered_and_moves_nothing() {
    let mut e = damping("");
    let mut out = Vec::new();
    let z = run_robot(&mut e, 0, 50, 0.0, &mut out);
    // IPOC + 99 cycles, 1 ms after the last telegram, from the robot's own address.
    let h = e.exchange(
        Mono::from_ns(49 * 12 * MS + MS),
        robot(),
        &telegram(10_000 + 12 * 148),
        &mut force(0.0),
        &mut out,
    );
    assert_eq!(h, Handled::Ignored);
    let after = run_robot(&mut e, 50, 5, 0.0, &mut out);
    let step = (after[0] - z[49]).abs();
    assert!(step <= 0.12 + 1e-9, "one cycle of 10 mm/s, got {step}");
    assert_eq!(e.session_stats().suspect, 1);
    assert_eq!(e.session_stats().restarts, 0);
}

#[test]
fn a_replay_from_far_back_neither_restarts_nor_clears_a_stop() {
    let mut e = damping("");
    let mut out = Vec::new();
    run_robot(&mut e, 0, 30, 0.0, &mut out);
    // Over the force limit: the stop latches.
    let h = e.exchange(
        Mono::from_ns(30 * 12 * MS),
        robot(),
        &telegram(10_000 + 360),
        &mut force(500.0),
        &mut out,
    );
    assert_eq!(h, Handled::Reply);
    assert!(String::from_utf8_lossy(&out).contains("<Stop>1</Stop>"));
    // A replayed telegram from an old run, then the robot goes on.
    let h = e.exchange(
        Mono::from_ns(30 * 12 * MS + MS),
        robot(),
        &telegram(12),
        &mut force(0.0),
        &mut out,
    );
    assert_eq!(h, Handled::Ignored);
    for k in 31..40u64 {
        e.exchange(
            Mono::from_ns(k * 12 * MS),
            robot(),
            &telegram(10_000 + 12 * k),
            &mut force(0.0),
            &mut out,
        );
        assert!(
            String::from_utf8_lossy(&out).contains("<Stop>1</Stop>"),
            "cycle {k}"
        );
    }
    assert_eq!(e.session_stats().restarts, 0);
}

#[test]
fn stale_and_duplicate_telegrams_still_evaluate_the_force_limit() {
    let mut e = damping("");
    let mut out = Vec::new();
    run_robot(&mut e, 0, 20, 0.0, &mut out);
    // The robot's next telegrams arrive as duplicates of the last one while
    // the force rises past the limit: the stop must come on a repeated reply.
    let last = 10_000 + 12 * 19;
    let h = e.exchange(
        Mono::from_ns(20 * 12 * MS),
        robot(),
        &telegram(last),
        &mut force(450.0),
        &mut out,
    );
    assert_eq!(h, Handled::Repeated(Verdict::Duplicate));
    assert!(String::from_utf8_lossy(&out).contains("<Stop>1</Stop>"));
}

#[test]
fn no_reply_moves_more_than_three_cycles_of_max_rate() {
    let mut e =
        damping("[[script]]\nat = \"100ms\"\ncorrection = [0.0, 0.0, -30.0, 0.0, 0.0, 0.0]\n");
    let mut out = Vec::new();
    let z = run_robot(&mut e, 0, 60, 0.0, &mut out);
    let max = 50.0 * 3.0 * 0.012;
    for w in z.windows(2) {
        assert!((w[1] - w[0]).abs() <= max + 1e-9, "{} → {}", w[0], w[1]);
    }
    assert!(
        z.last().unwrap() < &-29.0,
        "the target is reached, rate-bounded"
    );
    assert!(e.stats().step_limited > 0);
}

#[test]
fn another_port_is_a_stranger_once_the_session_is_confirmed() {
    let mut e = damping("");
    let mut out = Vec::new();
    run_robot(&mut e, 0, 5, 0.0, &mut out);
    let other: SocketAddr = "10.0.0.5:40002".parse().unwrap();
    let h = e.exchange(
        Mono::from_ns(5 * 12 * MS),
        other,
        &telegram(10_000 + 60),
        &mut force(0.0),
        &mut out,
    );
    assert_eq!(h, Handled::Ignored);
    assert_eq!(e.stats().strangers, 1);
    // The robot is unaffected.
    run_robot(&mut e, 5, 5, 0.0, &mut out);
    assert_eq!(e.peer(), Some(robot()));
}

#[test]
fn one_datagram_before_the_robot_does_not_lock_it_out() {
    let mut e = damping("");
    let mut out = Vec::new();
    let squatter: SocketAddr = "10.0.0.9:5555".parse().unwrap();
    assert_eq!(
        e.exchange(
            Mono::from_ns(0),
            squatter,
            &telegram(777),
            &mut force(0.0),
            &mut out
        ),
        Handled::Reply
    );
    // The robot's first telegrams are answered with zeros, then it takes over.
    let mut handled = Vec::new();
    for k in 1..6u64 {
        handled.push(e.exchange(
            Mono::from_ns(k * 12 * MS),
            robot(),
            &telegram(10_000 + 12 * k),
            &mut force(0.0),
            &mut out,
        ));
        assert_eq!(z_of(&out), if k < 3 { 0.0 } else { z_of(&out) });
    }
    assert_eq!(&handled[..2], &[Handled::Provisional, Handled::Provisional]);
    assert_eq!(handled[2], Handled::Reply);
    assert_eq!(e.peer(), Some(robot()));
    // And now the squatter is the stranger.
    assert_eq!(
        e.exchange(
            Mono::from_ns(6 * 12 * MS),
            squatter,
            &telegram(800),
            &mut force(0.0),
            &mut out
        ),
        Handled::Ignored
    );
}

#[test]
fn a_restart_after_silence_needs_confirmation_and_keeps_a_stop_until_the_condition_is_gone() {
    let mut e = damping("");
    let mut out = Vec::new();
    run_robot(&mut e, 0, 10, 0.0, &mut out);
    e.exchange(
        Mono::from_ns(10 * 12 * MS),
        robot(),
        &telegram(10_120),
        &mut force(500.0),
        &mut out,
    );
    assert!(String::from_utf8_lossy(&out).contains("<Stop>1</Stop>"));
    // RSI restarted after 5 s: the IPOC (a ms clock) moved on by 5 s, same
    // port. Unanswered until confirmed.
    let t0 = 10 * 12 * MS + 5_000 * MS;
    let mut hs = Vec::new();
    for k in 0..3u64 {
        hs.push(e.exchange(
            Mono::from_ns(t0 + k * 12 * MS),
            robot(),
            &telegram(10_120 + 5_000 + 12 * k),
            &mut force(500.0),
            &mut out,
        ));
    }
    assert_eq!(&hs[..2], &[Handled::Ignored, Handled::Ignored]);
    assert_eq!(hs[2], Handled::Reply);
    assert_eq!(e.session_stats().restarts, 1);
    // The force is still above the limit: the stop stays.
    assert!(String::from_utf8_lossy(&out).contains("<Stop>1</Stop>"));
    // The controller rebooted (its IPOC clock starts again), the force is gone: cleared.
    let t1 = t0 + 5_000 * MS;
    for k in 0..3u64 {
        e.exchange(
            Mono::from_ns(t1 + k * 12 * MS),
            robot(),
            &telegram(12 + 12 * k),
            &mut force(0.0),
            &mut out,
        );
    }
    assert!(String::from_utf8_lossy(&out).contains("<Stop>0</Stop>"));
    // A new session starts from zero: one cycle of the law away from it.
    assert!(z_of(&out).abs() <= 0.12 + 1e-9, "{}", z_of(&out));
}

/// Tells whether a session start was announced.
struct Started(bool);

impl CycleIo for Started {
    fn sensor(
        &mut self,
        _now: Mono,
        _pending: Option<&crate::cycle::endpoint::Pending>,
    ) -> SensorInput {
        force(0.0)
    }
    fn session_started(&mut self) {
        self.0 = true;
    }
}

#[test]
fn a_batch_answers_the_newest_fresh_telegram_of_the_peer() {
    let mut e = damping("");
    // Queued while the gateway was busy: read at once, 48 ms after the first.
    assert_eq!(
        e.offer(Mono::from_ns(0), robot(), &telegram(1_000)),
        Offered::Answerable
    );
    for k in 1..5u64 {
        assert_eq!(
            e.offer(Mono::from_ns(48 * MS), robot(), &telegram(1_000 + 12 * k)),
            Offered::Answerable
        );
    }
    assert_eq!(
        e.offer(Mono::from_ns(48 * MS), robot(), b"junk"),
        Offered::Invalid
    );
    assert_eq!(
        e.offer(Mono::from_ns(48 * MS), robot(), &telegram(1_012)),
        Offered::Answerable
    );
    let mut io = Started(false);
    let a = e.answer(Mono::from_ns(48 * MS), &mut io).unwrap();
    assert_eq!(a.to(), robot());
    assert!(String::from_utf8_lossy(a.bytes()).contains("<IPOC>1048</IPOC>"));
    a.sent(Mono::from_ns(48 * MS));
    assert!(io.0, "a new session restarts the sensor stream");
    assert_eq!(e.session_stats().backlog_skipped, 5);
    assert!(e.answer(Mono::from_ns(0), &mut io).is_none());
}

#[test]
fn oversize_datagrams_are_dropped_unparsed() {
    let mut e = damping("");
    let mut out = Vec::new();
    let big = vec![b' '; e.max_datagram() + 1];
    assert_eq!(
        e.exchange(Mono::from_ns(0), robot(), &big, &mut force(0.0), &mut out),
        Handled::Invalid
    );
    assert_eq!(e.stats().oversize, 1);
}

#[test]
fn events_tell_what_happened() {
    let mut e = damping("");
    let mut out = Vec::new();
    let mut io = (force(0.0), Vec::new());
    for k in 0..3u64 {
        let h = e.exchange(
            Mono::from_ns(k * 12 * MS),
            robot(),
            &telegram(10_000 + 12 * k),
            &mut io,
            &mut out,
        );
        assert!(h.replied(), "cycle {k}: {h:?}");
    }
    let kinds: Vec<&str> = io.1.iter().map(|ev| ev.kind.name()).collect();
    assert_eq!(kinds.first(), Some(&"session_started"), "{kinds:?}");
}

#[test]
fn script_absolute_and_relative() {
    // The relative conversion is the endpoint's, in one place (it was the
    // cycle's, then overwritten here): the same script in both modes.
    let text = "[control.limits]\nmax_rate = 200.0\n\
                [[script]]\nat = \"100ms\"\ncorrection = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]\n\
                [[script]]\nat = \"200ms\"\ncorrection = [0.0, 0.0, -3.0, 0.0, 0.0, 0.0]\n";
    let base = GatewayConfig::parse(text, "t", Path::new("."), &[]).unwrap();
    let mut rel_cfg = base.clone();
    rel_cfg.rsi.correction = CorrectionMode::Relative;
    let mut abs = RsiEndpoint::new(&rsi(), &base).unwrap();
    let mut rel = RsiEndpoint::new(&rsi(), &rel_cfg).unwrap();
    let (mut out_a, mut out_r) = (Vec::new(), Vec::new());
    let mut rel_sum = 0.0;
    for k in 0..30u64 {
        let (now, t) = (k * 12 * MS, telegram(10_000 + 12 * k));
        let none = &mut { SensorInput::NONE };
        assert_eq!(
            abs.exchange(Mono::from_ns(now), robot(), &t, none, &mut out_a),
            Handled::Reply
        );
        assert_eq!(
            rel.exchange(Mono::from_ns(now), robot(), &t, none, &mut out_r),
            Handled::Reply
        );
        rel_sum += z_of(&out_r);
        assert_eq!(abs.last().1.absolute, rel.last().1.absolute);
        assert!((rel_sum - z_of(&out_a)).abs() < 1e-12);
    }
    let late = telegram(10_000 + 12 * 40);
    abs.exchange(
        Mono::from_ns(40 * 12 * MS),
        robot(),
        &late,
        &mut { SensorInput::NONE },
        &mut out_a,
    );
    assert_eq!(z_of(&out_a), -3.0);
}
