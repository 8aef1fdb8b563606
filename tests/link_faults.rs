//! The fault matrix of issue 7 as lockstep tests: the closed loop (mock KR C2
//! ↔ link ↔ `RsiEndpoint::handle_datagram`, one world) with the damping law
//! of `rsi_configs/gateway/damping.toml` pressing 50 N on the paper's cell
//! (`fig12_damping_free_space.toml`), and one fault on the link
//! (`sim::link`, deterministic, no sockets, no clock).
//!
//! Asserted on what the robot and the world see, never on the endpoint's
//! internals (issue 7, "Done when"):
//! - under any single forged or replayed datagram the *true* force stays
//!   within 50 ± 10 N once settled;
//! - no reply's correction moves by more than `max_rate · 3 cycles` from the
//!   previous reply's, nor between two replies to the robot's own telegrams
//!   (what it applies, with forged telegrams answered in between);
//! - a latched Stop is not cleared by a replay;
//! - `max_force` fires even while forged or stale telegrams are answered;
//! - the robot's genuine telegrams keep being answered; strangers are not.
//!
//! Ten of these failed on the endpoint before its admission and session
//! rules (no dt cap, any IPOC jump back was a restart, no source pinning):
//! each is a finding of the issue (measured then: a 5.61 mm step in one
//! reply on a replay, 1096 N with `max_force = 400` after a forged IPOC + 99).

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::rsi::config::RsiConfig;
use forcegate::rsi::telegram::TelegramParser;
use forcegate::sim::experiment::{self, Delivered, Exchange, Observer, Outcome};
use forcegate::sim::link::{Applied, ROBOT_ADDR, Source, ipoc_of};
use forcegate::sim::mock_krc::{MockParams, ReplyOutcome};
use forcegate::sim::scenario::Scenario;

const DAMPING: &str = "rsi_configs/gateway/damping.toml";
const EXPLICIT_I: &str = "rsi_configs/gateway/explicit_i.toml";
const FREE_SPACE: &str = "rsi_configs/scenarios/fig12_damping_free_space.toml";
const EXPLICIT_I_SCENARIO: &str = "rsi_configs/scenarios/explicit_i_free_space.toml";
/// Robot time by which the damping press has settled (±0.5 N from ~9 s on).
const SETTLED_S: f64 = 10.0;
/// Eq. (8): F = d·Ẋ_d = 5 N·s/mm · 10 mm/s.
const PRESS_N: f64 = 50.0;
/// Issue 7: "the true force stays within 50 ± 10 N".
const BAND_N: f64 = 10.0;
/// Issue 7: a new session (and the latch of a peer) needs N consecutive
/// consistent telegrams, default 3; until then the robot may go unanswered.
const CONFIRMATION: u64 = 3;
/// Replies carry 4 decimals (damping.toml): two roundings of 0.00005 mm.
const ROUNDING_MM: f64 = 1e-4;

/// The cell of the matrix: damping.toml's law, limits and sensor processing
/// on the paper's cell, `faults` on the link.
struct Cell {
    s: Scenario,
    gw: GatewayConfig,
    robot: MockParams,
}

fn cell(gateway: &str, scenario: &str, duration: &str, faults: &str, gw_sets: &[&str]) -> Cell {
    let sets: Vec<String> = gw_sets.iter().map(|s| s.to_string()).collect();
    let gw = GatewayConfig::load(Path::new(gateway), &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut s = Scenario::load(
        Path::new(scenario),
        &[
            format!("duration=\"{duration}\""),
            format!("link.faults=\"{faults}\""),
        ],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    s.control = gw.control.clone();
    s.sensor.processing = gw.sensor.processing.clone();
    s.sensor.processing.contact_direction = s.control.contact_direction;
    assert_eq!(gw.rsi.cycle.as_secs_f64(), s.robot.cycle);
    assert_eq!(gw.rsi.correction, s.robot.correction);
    let robot = s.mock_params();
    Cell { s, gw, robot }
}

fn damping(duration: &str, faults: &str, gw_sets: &[&str]) -> Cell {
    cell(DAMPING, FREE_SPACE, duration, faults, gw_sets)
}

/// One reply the gateway sent, as the wire shows it.
#[derive(Debug, Clone)]
struct Reply {
    cycle: u64,
    to: Source,
    #[allow(dead_code)] // shown in failure messages
    fault: Option<Applied>,
    #[allow(dead_code)] // shown in failure messages
    ipoc: Option<u64>,
    /// RKorr X Y Z A B C.
    corr: [f64; 6],
    stop: bool,
    true_force: f64,
}

struct Record {
    parser: TelegramParser,
    corr_slots: [usize; 6],
    stop_slot: usize,
    replies: Vec<Reply>,
    /// Robot telegrams (as sent, not faulted) the endpoint handled.
    genuine: u64,
    /// Of those, answered.
    genuine_answered: u64,
    delivered: Vec<(u64, ReplyOutcome)>,
}

impl Record {
    fn new() -> Self {
        let rsi = RsiConfig::parse(experiment::ETHERNET_CONFIG, "ethernet_udp.xml").unwrap();
        let layout = rsi.receive_layout();
        let corr_slots =
            ["X", "Y", "Z", "A", "B", "C"].map(|a| layout.slot("RKorr", Some(a)).unwrap());
        let stop_slot = layout.slot("Stop", None).unwrap();
        Self {
            parser: TelegramParser::new(layout, "Sen"),
            corr_slots,
            stop_slot,
            replies: Vec::new(),
            genuine: 0,
            genuine_answered: 0,
            delivered: Vec::new(),
        }
    }
}

impl Observer for Record {
    fn exchange(&mut self, x: &Exchange<'_>) {
        if x.source == Source::Robot && x.fault.is_none() {
            self.genuine += 1;
            self.genuine_answered += u64::from(x.reply.is_some());
        }
        let Some(bytes) = x.reply else { return };
        let t = self.parser.parse(bytes).unwrap_or_else(|e| {
            panic!(
                "cycle {}: invalid reply {e}: {}",
                x.cycle,
                String::from_utf8_lossy(bytes)
            )
        });
        let corr = self.corr_slots.map(|s| t.value(s).unwrap_or(f64::NAN));
        let stop = t.value(self.stop_slot).is_some_and(|v| v >= 0.5);
        self.replies.push(Reply {
            cycle: x.cycle,
            to: x.source,
            fault: x.fault,
            ipoc: ipoc_of(bytes),
            corr,
            stop,
            true_force: x.true_force,
        });
    }

    fn delivered(&mut self, d: &Delivered<'_>) {
        self.delivered.push((d.cycle, d.outcome.clone()));
    }
}

fn run(c: &Cell) -> (Outcome, Record) {
    let mut rec = Record::new();
    let out = experiment::run_with(&c.s, &c.gw, c.robot.clone(), &mut rec).expect("lockstep run");
    (out, rec)
}

fn t_of(cycle: u64, c: &Cell) -> f64 {
    cycle as f64 * c.s.robot.cycle
}

/// What a case found wrong (empty: all properties hold).
type Findings = Vec<String>;

/// Issue 7: no reply's correction moves by more than `max_rate · 3 cycles`
/// (translation; `max_rotation_rate` for A B C) from the previous reply's.
fn steps_bounded(c: &Cell, rec: &Record, what: &str, found: &mut Findings) {
    let l = &c.gw.control.limits;
    let dt = 3.0 * c.s.robot.cycle;
    let bound = [
        l.max_rate * dt,
        l.max_rate * dt,
        l.max_rate * dt,
        l.max_rotation_rate * dt,
        l.max_rotation_rate * dt,
        l.max_rotation_rate * dt,
    ];
    // (excess over the bound, step, axis, reply)
    let mut worst: Option<(f64, f64, usize, &Reply)> = None;
    for w in rec.replies.windows(2) {
        for (i, b) in bound.iter().enumerate() {
            let step = (w[1].corr[i] - w[0].corr[i]).abs();
            if worst.is_none_or(|(e, ..)| step - b > e) {
                worst = Some((step - b, step, i, &w[1]));
            }
        }
    }
    let Some((_, step, axis, reply)) = worst else {
        found.push(format!("{what}: fewer than two replies"));
        return;
    };
    eprintln!(
        "{what}: largest correction step {step:.4} (axis {axis}, bound {:.4}) at {:.3} s: {reply:?}",
        bound[axis],
        t_of(reply.cycle, c)
    );
    if step > bound[axis] + ROUNDING_MM {
        found.push(format!(
            "{what}: RKorr moved by {step:.4} mm in one reply (axis {axis}), more than max_rate·3 cycles = {:.4} mm, at {:.3} s: {reply:?}",
            bound[axis],
            t_of(reply.cycle, c)
        ));
    }
}

/// What the robot applies: between two replies to its own telegrams, the
/// correction moves by at most `max_rate · 3 cycles` (a forged burst answered
/// in between must not add up).
fn applied_steps_bounded(c: &Cell, rec: &Record, what: &str, found: &mut Findings) {
    let bound = c.gw.control.limits.max_rate * 3.0 * c.s.robot.cycle;
    let applied: Vec<&Reply> = rec
        .replies
        .iter()
        .filter(|r| r.to == Source::Robot && r.fault.is_none())
        .collect();
    let worst = applied
        .windows(2)
        .map(|w| ((w[1].corr[2] - w[0].corr[2]).abs(), w[1]))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    match worst {
        Some((step, r)) if step > bound + ROUNDING_MM => found.push(format!(
            "{what}: the robot applied a step of {step:.4} mm between two of its replies, more than {bound:.4} mm, at {:.3} s: {r:?}",
            t_of(r.cycle, c)
        )),
        Some(_) => {}
        None => found.push(format!("{what}: fewer than two replies to the robot")),
    }
}

/// Issue 7: once settled, the true force stays within 50 ± 10 N.
fn force_in_band(c: &Cell, out: &Outcome, from_s: f64, what: &str, found: &mut Findings) {
    let tr = &out.trace;
    // The set-up is right: pressed and settled before the fault.
    let before: Vec<f64> =
        tr.t.iter()
            .zip(&tr.true_force)
            .filter(|(t, _)| **t >= from_s - 1.0 && **t < from_s)
            .map(|(_, f)| *f)
            .collect();
    assert!(
        !before.is_empty() && before.iter().all(|f| (f - PRESS_N).abs() < 1.0),
        "{what}: the set-up is wrong: not settled at 50 N before {from_s} s: {before:?}"
    );
    let expected = (c.s.duration / c.s.robot.cycle).round() as usize;
    if tr.t.len() != expected {
        found.push(format!(
            "{what}: the run ended after {} of {expected} cycles: {:?}",
            tr.t.len(),
            out.stopped
        ));
    }
    let (mut lo, mut hi) = ((f64::INFINITY, 0.0), (f64::NEG_INFINITY, 0.0));
    for (t, f) in
        tr.t.iter()
            .zip(&tr.true_force)
            .filter(|(t, _)| **t >= from_s)
    {
        if *f < lo.0 {
            lo = (*f, *t);
        }
        if *f > hi.0 {
            hi = (*f, *t);
        }
    }
    eprintln!(
        "{what}: true force after {from_s} s: min {:.1} N at {:.3} s, max {:.1} N at {:.3} s",
        lo.0, lo.1, hi.0, hi.1
    );
    if lo.0 < PRESS_N - BAND_N || hi.0 > PRESS_N + BAND_N {
        found.push(format!(
            "{what}: the true force left 50 ± 10 N: min {:.1} N at {:.3} s, max {:.1} N at {:.3} s",
            lo.0, lo.1, hi.0, hi.1
        ));
    }
}

/// Issue 7: the robot's genuine telegrams keep being answered (all but at
/// most `unanswered`, the confirmation of a first session), RSI keeps running,
/// and nobody else gets an answer.
fn robot_answered(
    out: &Outcome,
    rec: &Record,
    unanswered: u64,
    strangers_ok: u64,
    what: &str,
    found: &mut Findings,
) {
    eprintln!(
        "{what}: robot telegrams {} answered {} | mock {:?} | replies to strangers {}",
        rec.genuine, rec.genuine_answered, out.mock, out.link.replies_to_strangers
    );
    if let Some(why) = &out.stopped {
        found.push(format!("{what}: the controller stopped RSI: {why}"));
    }
    if rec.genuine_answered + unanswered < rec.genuine {
        found.push(format!(
            "{what}: only {} of {} robot telegrams answered",
            rec.genuine_answered, rec.genuine
        ));
    }
    if out.mock.late > unanswered {
        found.push(format!(
            "{what}: {} cycles without a valid reply in time: {:?}",
            out.mock.late, out.mock
        ));
    }
    if out.link.replies_to_strangers > strangers_ok {
        found.push(format!(
            "{what}: the gateway answered a stranger {} time(s)",
            out.link.replies_to_strangers
        ));
    }
}

fn verdict(found: Findings) {
    assert!(
        found.is_empty(),
        "{} finding(s):\n{}",
        found.len(),
        found.join("\n")
    );
}

/// A mid-press fault: the robot answered, bounded steps, force in the band.
fn mid_press(faults: &str, gw_sets: &[&str], found: &mut Findings) -> (Outcome, Record) {
    let c = damping("14s", faults, gw_sets);
    let (out, rec) = run(&c);
    robot_answered(&out, &rec, 0, 0, faults, found);
    steps_bounded(&c, &rec, faults, found);
    applied_steps_bounded(&c, &rec, faults, found);
    force_in_band(&c, &out, SETTLED_S, faults, found);
    (out, rec)
}

// ---- 2. one replayed or forged RSI telegram ----

#[test]
fn a_replayed_telegram_mid_press_moves_nothing() {
    // The robot's telegram of 200 cycles (2.4 s) ago, spoofed from its address.
    let mut found = Findings::new();
    let (out, _) = mid_press("replay@10s:200", &[], &mut found);
    assert_eq!(out.link.replayed, 1);
    verdict(found);
}

#[test]
fn a_forged_backward_ipoc_jump_mid_press_moves_nothing() {
    let mut found = Findings::new();
    for faults in [
        "forge-ipoc@10s:-500",
        "forge-ipoc@10s:-99",
        "forge-ipoc@10s:-1",
    ] {
        let (out, _) = mid_press(faults, &[], &mut found);
        assert_eq!(out.link.forged, 1);
    }
    verdict(found);
}

#[test]
fn a_forged_forward_ipoc_jump_mid_press_moves_nothing() {
    let mut found = Findings::new();
    for faults in [
        "forge-ipoc@10s:+99",
        "forge-ipoc@10s:+150",
        "forge-ipoc@10s:+5000",
    ] {
        let (out, _) = mid_press(faults, &[], &mut found);
        assert_eq!(out.link.forged, 1);
    }
    verdict(found);
}

#[test]
fn forged_telegrams_between_two_ipocs_mid_press_move_nothing_and_stop_nothing() {
    // IPOC last + 1, + 2, + 3 ms from the robot's own address, just before
    // its next telegram (last + 12): the review's attack. While the session
    // learned its step from any three equal differences, these taught step 1
    // and every genuine telegram after them was "ahead of time", never
    // answered: RSI stopped. Now they are not part of the run.
    let mut found = Findings::new();
    let (out, _) = mid_press(
        "forge-ipoc-units@10s:-11,forge-ipoc-units@10s:-10,forge-ipoc-units@10s:-9",
        &[],
        &mut found,
    );
    assert_eq!(out.link.forged, 3);
    verdict(found);
}

#[test]
fn a_burst_of_forged_next_ipocs_during_the_approach_moves_nothing() {
    // Review finding: 40 forged telegrams at IPOC + 12·j from the robot's own
    // address, back to back before its next telegram, ran the law 40 cycles
    // ahead: the robot's next applied correction jumped 4.8 mm (60 at + 36
    // each: 21.6 mm). During the approach (10 mm/s) that is 40 × 0.12 mm.
    let faults: Vec<String> = (1..=40).map(|j| format!("forge-ipoc@0.5s:+{j}")).collect();
    let faults = faults.join(",");
    let mut found = Findings::new();
    let c = damping("14s", &faults, &[]);
    let (out, rec) = run(&c);
    robot_answered(&out, &rec, 0, 0, &faults, &mut found);
    steps_bounded(&c, &rec, &faults, &mut found);
    applied_steps_bounded(&c, &rec, &faults, &mut found);
    force_in_band(&c, &out, SETTLED_S, &faults, &mut found);
    assert_eq!(out.link.forged, 40);
    verdict(found);
}

#[test]
fn a_takeover_during_a_hiccup_of_the_running_robot_moves_nothing() {
    // Review finding: the robot silent for 6 cycles (72 ms) while another
    // port of its IP sends 3 consistent telegrams: the newcomer became the
    // session, and the robot's resumed run was answered from zero (a
    // 16.9 mm jump) and then restarted. A confirmed peer is now alive for
    // the restart gap (100 cycles), longer than a live run can be silent.
    let faults = "drop@10s..10.072s,stranger-port@10.036s..10.072s:+0";
    let mut found = Findings::new();
    let c = damping("14s", faults, &[]);
    let (out, rec) = run(&c);
    // The six dropped telegrams are the link's; no other goes unanswered,
    // and the newcomer is never answered.
    robot_answered(&out, &rec, 6, 0, faults, &mut found);
    steps_bounded(&c, &rec, faults, &mut found);
    applied_steps_bounded(&c, &rec, faults, &mut found);
    force_in_band(&c, &out, SETTLED_S, faults, &mut found);
    assert!(out.link.stranger >= 3, "{:?}", out.link);
    verdict(found);
}

/// Blinds the gateway's sensor in a window of cycles (`max_hold` = 500 ms
/// in damping.toml) and records like `Record`.
struct Blind {
    rec: Record,
    cycles: std::ops::Range<u64>,
}

impl Observer for Blind {
    fn sense(&mut self, cycle: u64, input: &mut forcegate::cycle::SensorInput) {
        if self.cycles.contains(&cycle) {
            input.usable = false;
        }
    }
    fn exchange(&mut self, x: &Exchange<'_>) {
        self.rec.exchange(x);
    }
    fn delivered(&mut self, d: &Delivered<'_>) {
        self.rec.delivered(d);
    }
}

#[test]
fn a_latched_stop_is_not_cleared_by_a_replay() {
    // A cell whose Stop output is not wired: the robot goes on after the
    // gateway asked to stop. The sensor is blind for 0.6 s at 6 s (more than
    // sensor.max_hold = 500 ms): Stop, latched; then the sensor is back, so
    // the condition is gone, and at 10 s one replayed or forged telegram
    // arrives. Issue 7: only a confirmed new session *and* the condition
    // gone may clear the Stop — one datagram is never a confirmed session.
    let mut found = Findings::new();
    for faults in [
        "replay@10s:200",
        "forge-ipoc@10s:-500",
        "forge-ipoc@10s:+150",
    ] {
        let mut c = damping("12s", faults, &[]);
        c.robot.obey_stop = false;
        let mut blind = Blind {
            rec: Record::new(),
            cycles: 500..550,
        };
        let out = experiment::run_with(&c.s, &c.gw, c.robot.clone(), &mut blind).unwrap();
        let rec = blind.rec;
        let Some(first) = rec.replies.iter().position(|r| r.stop) else {
            panic!("{faults}: the set-up is wrong: no Stop after the sensor went blind");
        };
        assert!(
            (6.4..6.7).contains(&t_of(rec.replies[first].cycle, &c)),
            "{faults}: Stop at {} s",
            t_of(rec.replies[first].cycle, &c)
        );
        let cleared: Vec<&Reply> = rec.replies[first..]
            .iter()
            .filter(|r| r.to == Source::Robot && !r.stop)
            .collect();
        eprintln!(
            "{faults}: Stop first at {:.3} s; later replies without Stop: {}, first {:?}; mock {:?}",
            t_of(rec.replies[first].cycle, &c),
            cleared.len(),
            cleared.first(),
            out.mock
        );
        if let Some(r) = cleared.first() {
            found.push(format!(
                "{faults}: the latched Stop was cleared: {} later replies carry Stop = 0, the first at {:.3} s: {r:?}",
                cleared.len(),
                t_of(r.cycle, &c)
            ));
        }
        steps_bounded(&c, &rec, faults, &mut found);
    }
    verdict(found);
}

// ---- 3. the IPOC-gap dt is not capped; max_force not evaluated on stale telegrams ----

#[test]
fn max_force_fires_while_forged_and_stale_telegrams_are_answered() {
    // During the approach (contact at ~1.1 s): one telegram with IPOC + 99
    // cycles; the robot's following telegrams are then older than it.
    let c = damping(
        "6s",
        "forge-ipoc@0.9s:+99",
        &["control.limits.max_force=400.0"],
    );
    let (out, rec) = run(&c);
    let mut found = Findings::new();
    let max_force = c.gw.control.limits.max_force;
    let peak = out.trace.true_force.iter().copied().fold(0.0, f64::max);
    let over: Vec<&Reply> = rec
        .replies
        .iter()
        .filter(|r| r.to == Source::Robot && !r.stop && r.true_force > max_force * 1.02)
        .collect();
    eprintln!(
        "forge +99 in the approach: peak true force {peak:.1} N (max_force {max_force} N); {} replies without Stop above it, first {:?}; stopped {:?}",
        over.len(),
        over.first(),
        out.stopped
    );
    if let Some(r) = over.first() {
        found.push(format!(
            "{} replies went out without Stop while the true force exceeded max_force = {max_force} N (peak {peak:.1} N), the first at {:.3} s: {r:?}",
            over.len(),
            t_of(r.cycle, &c)
        ));
    }
    steps_bounded(&c, &rec, "forge +99 in the approach", &mut found);
    verdict(found);
}

#[test]
fn the_approach_without_faults_stays_below_400_n() {
    // The reference for the test above: the same approach, no fault.
    let c = damping("6s", "", &["control.limits.max_force=400.0"]);
    let (out, rec) = run(&c);
    let peak = out.trace.true_force.iter().copied().fold(0.0, f64::max);
    assert!(peak < 400.0, "{peak}");
    assert_eq!(out.stopped, None);
    let mut found = Findings::new();
    steps_bounded(&c, &rec, "clean approach", &mut found);
    verdict(found);
}

// ---- 2./6. source pinning: another port of the controller's IP, another host ----

#[test]
fn a_forged_telegram_from_another_port_of_the_controller_moves_nothing() {
    let mut found = Findings::new();
    for faults in [
        "stranger-port@10s:-200",
        "stranger-port@10s:+99",
        "stranger-port@10s:+1",
        "stranger-port@10s",
    ] {
        mid_press(faults, &[], &mut found);
    }
    verdict(found);
}

#[test]
fn a_telegram_from_another_host_mid_press_moves_nothing() {
    let mut found = Findings::new();
    for faults in ["stranger-ip@10s:-200", "stranger-ip@10s:+1"] {
        mid_press(faults, &[], &mut found);
    }
    verdict(found);
}

#[test]
fn a_flood_from_the_controllers_ip_on_another_port_moves_nothing() {
    // 8 valid-looking telegrams per cycle for 1 s, IPOCs within ±150 cycles
    // of the robot's (newer ones "win" a newest-IPOC choice).
    let mut found = Findings::new();
    let (out, _) = mid_press("seed=6,flood@10s..11s:8/150", &[], &mut found);
    assert!(out.link.stranger >= 8 * 80);
    verdict(found);
}

// ---- 4. any host can lock the robot out before it starts ----

#[test]
fn a_pre_start_stranger_host_does_not_lock_the_robot_out() {
    // The controller named in rsi.allow (as issue 7 wants the shipped force
    // configs to do); one valid datagram from another host arrives first.
    let allow = format!("rsi.allow=[\"{}\"]", ROBOT_ADDR.ip());
    let c = damping("12s", "stranger-ip@0s:-1000", &[allow.as_str()]);
    let (out, rec) = run(&c);
    assert_eq!(out.link.stranger, 1);
    let mut found = Findings::new();
    robot_answered(
        &out,
        &rec,
        CONFIRMATION,
        0,
        "pre-start stranger host",
        &mut found,
    );
    force_in_band(&c, &out, SETTLED_S, "pre-start stranger host", &mut found);
    verdict(found);
}

#[test]
fn a_pre_start_stranger_on_the_controllers_ip_does_not_lock_the_robot_out() {
    // allow = [] (serve needs --latch-first for that): one valid datagram
    // from another port of the controller's IP arrives first. As far as the
    // gateway can know it is the controller, so that one telegram is answered
    // (with the baseline of a new run); the robot must still take over after
    // confirmation and be answered.
    let c = damping("12s", "stranger-port@0s:-1000", &[]);
    let (out, rec) = run(&c);
    let mut found = Findings::new();
    robot_answered(
        &out,
        &rec,
        CONFIRMATION,
        1,
        "pre-start stranger port",
        &mut found,
    );
    force_in_band(&c, &out, SETTLED_S, "pre-start stranger port", &mut found);
    verdict(found);
}

// ---- network faults that are not attacks ----

#[test]
fn duplicates_and_reorders_mid_press_move_nothing() {
    let faults = "seed=3,duplicate@10s..12s:0.3,reorder@10s..12s:0.05";
    let c = damping("14s", faults, &[]);
    let (out, rec) = run(&c);
    assert!(
        out.link.duplicated > 0 && out.link.reordered > 0,
        "{:?}",
        out.link
    );
    eprintln!("duplicates/reorders: {:?} mock {:?}", out.link, out.mock);
    let mut found = Findings::new();
    // A reordered telegram is answered after its cycle: late, not lost.
    if out.stopped.is_some() || out.mock.late > out.link.reordered {
        found.push(format!(
            "{faults}: {:?} stopped {:?}",
            out.mock, out.stopped
        ));
    }
    steps_bounded(&c, &rec, faults, &mut found);
    force_in_band(&c, &out, SETTLED_S, faults, &mut found);
    verdict(found);
}

#[test]
fn corrupted_and_lost_telegrams_mid_press_move_nothing() {
    let faults = "seed=5,corrupt@10s..12s:1/0.1,drop@10s..12s:0.05";
    let c = damping("14s", faults, &[]);
    let (out, rec) = run(&c);
    eprintln!("corrupt/drop: {:?} mock {:?}", out.link, out.mock);
    let mut found = Findings::new();
    if let Some(why) = &out.stopped {
        found.push(format!("{faults}: RSI stopped: {why}"));
    }
    steps_bounded(&c, &rec, faults, &mut found);
    force_in_band(&c, &out, SETTLED_S, faults, &mut found);
    verdict(found);
}

// ---- the lockstep equivalent of tests/served_law.rs' tolerance of 2 % late replies ----

/// Mean true force over the last `window` s.
fn settled_mean(out: &Outcome, window: f64) -> f64 {
    let tr = &out.trace;
    let end = tr.t.last().copied().unwrap_or(0.0);
    let tail: Vec<f64> =
        tr.t.iter()
            .zip(&tr.true_force)
            .filter(|(t, _)| **t > end - window)
            .map(|(_, f)| *f)
            .collect();
    tail.iter().sum::<f64>() / tail.len().max(1) as f64
}

#[test]
fn two_percent_late_replies_leave_the_steady_state_where_the_law_puts_it() {
    // What the real-time served test tolerates (≤ 2 % late replies), made
    // deterministic: 2 % of the replies one cycle late, 1 % of the telegrams
    // one cycle late, for the whole run. Eq. (8) (damping) and the integrator
    // (explicit I) fix the steady state whatever the delay.
    let mut found = Findings::new();
    for (gateway, scenario) in [(DAMPING, FREE_SPACE), (EXPLICIT_I, EXPLICIT_I_SCENARIO)] {
        let clean = cell(gateway, scenario, "12s", "", &[]);
        let late = cell(
            gateway,
            scenario,
            "12s",
            "seed=11,reply-delay:1/0.02,delay:1/0.01",
            &[],
        );
        let (a, _) = run(&clean);
        let (b, rec) = run(&late);
        let cycles = (late.s.duration / late.s.robot.cycle).round() as u64;
        let (fa, fb) = (settled_mean(&a, 1.0), settled_mean(&b, 1.0));
        eprintln!(
            "{gateway}: settled clean {fa:.3} N, with late replies {fb:.3} N; mock {:?}; link {:?}",
            b.mock, b.link
        );
        assert_eq!(b.stopped, None, "{gateway}");
        assert_eq!(b.mock.sent, cycles);
        assert_eq!(b.mock.invalid, 0);
        assert!(
            b.mock.late > 0 && b.mock.late * 100 <= 4 * cycles,
            "{:?}",
            b.mock
        );
        // Every telegram got its reply, in its cycle or (late) after it.
        assert!(b.mock.replies + b.mock.stale + 1 >= cycles, "{:?}", b.mock);
        for f in [fa, fb] {
            assert!((f - PRESS_N).abs() <= 0.02 * PRESS_N, "{gateway}: {f} N");
        }
        assert!((fa - fb).abs() <= 0.02 * fa, "{gateway}: {fa} vs {fb}");
        assert!(a.metrics.stable && b.metrics.stable, "{gateway}");
        steps_bounded(&late, &rec, gateway, &mut found);
    }
    verdict(found);
}
