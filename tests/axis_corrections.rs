//! Axis-correction (`AK`) configs in the ROS-Industrial style, served through the
//! kinematics against the mock controller in axis-correction mode: `none` answers
//! zeros; the damping law reaches the same steady force as with `RKorr` (within
//! 1 %), in lockstep (the real endpoint, `sim::experiment::run_on`) and over
//! loopback (a real `Gateway` against `sim_cell`), at 12 ms (KR C2) and at 4 ms
//! (KR C4). Replies stay under 1024 bytes; `AIPos` in the telegrams is continuous
//! and consistent with `RIst` along the trajectory.
//!
//! Over loopback only what does not depend on scheduling is asserted (the law's
//! steady state is fixed by eq. 8 whatever the delay; late replies are tolerated by
//! the mock, HOLDON=1 keeps the last absolute correction).

mod common;

use std::path::Path;

use forcegate::config::{CorrectionMode, GatewayConfig};
use forcegate::harness::sim_cell;
use forcegate::kin::{Robot, RobotConfig, RobotModel};
use forcegate::rsi::config::RsiConfig;
use forcegate::rsi::telegram::TelegramParser;
use forcegate::sim::experiment::{self, Exchange, Observer, Outcome};
use forcegate::sim::mock_krc::MockParams;
use forcegate::sim::scenario::Scenario;

const KRC2_AK: &str = "rsi_configs/krc2/ros_rsi_ethernet_ak.xml";
const KRC4_AK: &str = "rsi_configs/krc4/ros_rsi_ethernet_ak.xml";
/// Eq. (8): F = d·Ẋ_d = 5 N·s/mm · 10 mm/s.
const STEADY_FORCE: f64 = 50.0;
const TOLERANCE: f64 = 0.01;

/// Damping in contact from the start, the paper's environment and dead time with a
/// faster robot (T_Rob = 100 ms instead of 500 ms): settled to ±0.3 % within 3 s, so
/// a served run's last second does not depend on when its transient ended.
fn scenario(cycle: &str, duration: &str, law: &str) -> Scenario {
    let text = format!(
        "duration = \"{duration}\"\n\
         [environment]\nstiffness = 82.0\nsurface = 0.0\n\
         [robot]\ntime_constant = \"100ms\"\ndead_time = \"36ms\"\ncycle = \"{cycle}\"\n\
         max_late_consecutive = 100000\nmax_late_percent = 100.0\n\
         [control]\nlaw = \"{law}\"\n[control.damping]\nd = 5.0\nvelocity = 10.0\n"
    );
    Scenario::parse(&text, "axis_corrections scenario", &[]).expect("scenario")
}

fn settled(t: &[f64], f: &[f64]) -> f64 {
    let end = t.last().copied().unwrap_or(0.0);
    let tail: Vec<f64> = t
        .iter()
        .zip(f)
        .filter(|(ti, _)| **ti > end - 1.0)
        .map(|(_, v)| *v)
        .collect();
    assert!(!tail.is_empty());
    tail.iter().sum::<f64>() / tail.len() as f64
}

/// Reads every telegram and reply: sizes, AK values, AIPos against RIst.
struct Watch {
    robot: Robot,
    rob: TelegramParser,
    sen: TelegramParser,
    aipos: [usize; 6],
    rist: [usize; 6],
    ak: [usize; 6],
    max_reply: usize,
    replies: u64,
    nonzero: u64,
    last_axes: Option<[f64; 6]>,
    max_axis_step: f64,
    max_fk_error: f64,
}

impl Watch {
    fn new(rsi: &RsiConfig, robot: RobotConfig) -> Self {
        let send = rsi.send_layout();
        let recv = rsi.receive_layout();
        let slot = |l: &forcegate::rsi::Layout, e: &str, a: &str| l.slot(e, Some(a)).unwrap();
        let joints = ["A1", "A2", "A3", "A4", "A5", "A6"];
        let pose = ["X", "Y", "Z", "A", "B", "C"];
        Self {
            robot: Robot::new(&robot).unwrap(),
            aipos: joints.map(|a| slot(&send, "AIPos", a)),
            rist: pose.map(|a| slot(&send, "RIst", a)),
            ak: joints.map(|a| slot(&recv, "AK", a)),
            rob: TelegramParser::new(send, "Rob"),
            sen: TelegramParser::new(recv, "Sen"),
            max_reply: 0,
            replies: 0,
            nonzero: 0,
            last_axes: None,
            max_axis_step: 0.0,
            max_fk_error: 0.0,
        }
    }
}

impl Observer for Watch {
    fn exchange(&mut self, x: &Exchange<'_>) {
        let t = self.rob.parse(x.telegram).expect("telegram parses");
        let axes: [f64; 6] = std::array::from_fn(|i| t.value(self.aipos[i]).unwrap());
        let rist: [f64; 6] = std::array::from_fn(|i| t.value(self.rist[i]).unwrap());
        if let Some(prev) = self.last_axes {
            for (a, b) in axes.iter().zip(prev) {
                self.max_axis_step = self.max_axis_step.max((a - b).abs());
            }
        }
        self.last_axes = Some(axes);
        // The telegram carries 4 decimals: FK(AIPos) is RIst to ~1e-3 mm.
        let fk = self.robot.fk(&axes).unwrap();
        for i in 0..3 {
            self.max_fk_error = self.max_fk_error.max((fk[i] - rist[i]).abs());
        }
        if let Some(reply) = x.reply {
            self.max_reply = self.max_reply.max(reply.len());
            self.replies += 1;
            let r = self.sen.parse(reply).expect("reply parses");
            if self.ak.iter().any(|&s| r.value(s).unwrap() != 0.0) {
                self.nonzero += 1;
            }
        }
    }
}

/// Lockstep with the embedded RKorr config (the reference).
fn rkorr(s: &Scenario, robot: &RobotConfig) -> Outcome {
    let mut gw = s.gateway_config();
    gw.robot = robot.clone();
    let mock = MockParams {
        robot: robot.clone(),
        ..s.mock_params()
    };
    experiment::run_with(s, &gw, mock, &mut ()).expect("RKorr lockstep")
}

/// Lockstep with an AK config, watched.
fn ak(s: &Scenario, xml: &str, robot: &RobotConfig, mode: CorrectionMode) -> (Outcome, Watch) {
    let rsi = RsiConfig::load(Path::new(xml)).unwrap();
    let mut gw = s.gateway_config();
    gw.robot = robot.clone();
    gw.rsi.correction = mode;
    let mock = MockParams {
        robot: robot.clone(),
        correction: mode,
        ..s.mock_params()
    };
    let mut watch = Watch::new(&rsi, robot.clone());
    let out = experiment::run_on(s, &rsi, &gw, mock, &mut watch).expect("AK lockstep");
    (out, watch)
}

fn assert_clean(what: &str, out: &Outcome, cycles: u64) {
    assert_eq!(out.stopped, None, "{what}: the mock stopped RSI");
    assert_eq!(out.mock.sent, cycles, "{what}");
    assert_eq!(out.mock.replies, cycles, "{what}: {:?}", out.mock);
    assert_eq!(out.mock.invalid, 0, "{what}");
}

#[test]
fn none_answers_zero_axis_corrections() {
    let s = scenario("12ms", "2s", "none");
    let robot = RobotConfig::default();
    let (out, watch) = ak(&s, KRC2_AK, &robot, CorrectionMode::Absolute);
    assert_clean("none", &out, 167);
    assert_eq!(watch.replies, 167);
    assert_eq!(watch.nonzero, 0, "law none sends AK = 0");
    assert!(watch.max_reply < 1024, "{} bytes", watch.max_reply);
    assert_eq!(watch.max_axis_step, 0.0, "the robot does not move");
}

#[test]
fn damping_through_the_kinematics_reaches_the_rkorr_steady_force() {
    let s = scenario("12ms", "5s", "damping");
    let robot = RobotConfig::default();
    let reference = rkorr(&s, &robot);
    let cycles = 417;
    assert_clean("RKorr", &reference, cycles);
    let f_ref = settled(&reference.trace.t, &reference.trace.true_force);
    for mode in [CorrectionMode::Absolute, CorrectionMode::Relative] {
        let (out, watch) = ak(&s, KRC2_AK, &robot, mode);
        assert_clean("AK", &out, cycles);
        let f = settled(&out.trace.t, &out.trace.true_force);
        eprintln!(
            "KR C2 12 ms {mode:?}: settled force AK {f:.4} N, RKorr {f_ref:.4} N; largest reply {} B; AIPos step ≤ {:.4}°, |FK(AIPos) − RIst| ≤ {:.2e} mm",
            watch.max_reply, watch.max_axis_step, watch.max_fk_error
        );
        assert!(
            (f - f_ref).abs() <= TOLERANCE * f_ref,
            "{mode:?}: AK {f} N vs RKorr {f_ref} N"
        );
        assert!((f - STEADY_FORCE).abs() <= TOLERANCE * STEADY_FORCE, "{f}");
        assert!(
            watch.nonzero > cycles / 2,
            "AK replies carry the correction"
        );
        assert!(watch.max_reply < 1024, "{} bytes", watch.max_reply);
        // AIPos continuity: at most the joint motion of ~10 mm/s per cycle (well
        // under a tenth of a degree), never a branch flip; and FK(AIPos) = RIst.
        assert!(watch.max_axis_step < 0.1, "{}", watch.max_axis_step);
        assert!(watch.max_fk_error < 5e-3, "{}", watch.max_fk_error);
    }
}

#[test]
fn a_kr_c4_at_4_ms_works_like_a_kr_c2_at_12_ms() {
    let s = scenario("4ms", "5s", "damping");
    let robot = RobotConfig {
        model: RobotModel::Kr6R900_2,
        ..RobotConfig::default()
    };
    let reference = rkorr(&s, &robot);
    let cycles = 1250;
    assert_clean("RKorr 4 ms", &reference, cycles);
    let (out, watch) = ak(&s, KRC4_AK, &robot, CorrectionMode::Absolute);
    assert_clean("AK 4 ms", &out, cycles);
    let (f, f_ref) = (
        settled(&out.trace.t, &out.trace.true_force),
        settled(&reference.trace.t, &reference.trace.true_force),
    );
    eprintln!(
        "KR C4 4 ms (KR 6 R900-2): settled force AK {f:.4} N, RKorr {f_ref:.4} N; largest reply {} B",
        watch.max_reply
    );
    assert!(
        (f - f_ref).abs() <= TOLERANCE * f_ref,
        "AK {f} vs RKorr {f_ref}"
    );
    assert!((f - STEADY_FORCE).abs() <= TOLERANCE * STEADY_FORCE, "{f}");
    assert!(watch.max_reply < 1024);
    assert!(watch.max_fk_error < 5e-3, "{}", watch.max_fk_error);
}

/// The served path: a real `Gateway` on 127.0.0.1 with the AK config, the mock
/// KR C2 (axis-correction mode, its kinematics) and the RDT emulator in real time.
fn served(xml: &str, cycle: &str, law: &str, duration: &str) -> (f64, sim_cell::CellReport) {
    let s = scenario(cycle, duration, law);
    let rsi = RsiConfig::load(Path::new(xml)).unwrap();
    let mut cfg: GatewayConfig = s.gateway_config();
    cfg.rsi.listen = Some("127.0.0.1:0".parse().unwrap());
    cfg.rsi.realtime.fifo_priority = 0;
    cfg.rsi.realtime.lock_memory = false;
    cfg.rsi.allow = vec!["127.0.0.1".parse().unwrap()];
    let (cell, report) = common::serve_cell(&s, &rsi, cfg);
    assert!(
        cell.invalid_replies.is_empty(),
        "{:?}",
        cell.invalid_replies
    );
    assert_eq!(cell.stopped, None, "the mock stopped RSI");
    assert_eq!(report.endpoint.invalid, 0);
    (settled(&cell.trace.t, &cell.trace.true_force), cell)
}

#[test]
fn served_over_loopback_none_answers_zeros_and_damping_matches_rkorr() {
    let (_, cell) = served(KRC2_AK, "12ms", "none", "1s");
    assert!(cell.mock.replies > 0);
    assert_eq!(cell.mock.stop_requests, 0);
    let s = scenario("12ms", "5s", "damping");
    let reference = rkorr(&s, &RobotConfig::default());
    let f_ref = settled(&reference.trace.t, &reference.trace.true_force);
    let (f, cell) = served(KRC2_AK, "12ms", "damping", "5s");
    eprintln!(
        "served KR C2 AK: settled {f:.4} N vs lockstep RKorr {f_ref:.4} N; mock {:?}",
        cell.mock
    );
    assert!(
        (f - f_ref).abs() <= TOLERANCE * f_ref,
        "served AK {f} vs RKorr {f_ref}"
    );
}

#[test]
fn served_over_loopback_at_4_ms() {
    let s = scenario("4ms", "5s", "damping");
    let reference = rkorr(&s, &RobotConfig::default());
    let f_ref = settled(&reference.trace.t, &reference.trace.true_force);
    let (f, cell) = served(KRC4_AK, "4ms", "damping", "5s");
    eprintln!(
        "served KR C4 4 ms AK: settled {f:.4} N vs lockstep RKorr {f_ref:.4} N; mock {:?}",
        cell.mock
    );
    assert!(
        (f - f_ref).abs() <= TOLERANCE * f_ref,
        "served AK {f} vs RKorr {f_ref}"
    );
}
