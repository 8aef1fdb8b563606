//! The mock KR C2 controller's logic (sans-IO): what a KR C2 running
//! Ethernet RSI XML sends, how it judges the replies, and how the robot moves.
//!
//! Per cycle (`tick`): the reply to the previous telegram is either in (its
//! correction is applied) or it is late (counted, reported in `Delay D`, and
//! the output held per the element's `HOLDON`); then the robot model advances
//! one cycle towards start pose + correction, and the next telegram is built
//! with the actual pose in `RIst`, the commanded pose (start + correction) in
//! `RSol` and an IPOC that is a millisecond timestamp advancing by the cycle.
//! Too many late replies stop RSI the way the KR C2 does (`eERXmaxLatePackages`,
//! `eERXmaxLateInPercent` over `eERXmaxFieldOfView`).
//!
//! The robot is an arm (`kin`, `MockParams::robot`, KR 16-2 by default): `ASPos`
//! is the commanded configuration, `AIPos` the inverse kinematics of `RIst` on the
//! branch the start pose was reached on (the one nearest `MockParams::start_axes`),
//! continued cycle by cycle. The correction element follows the config's RECEIVE
//! list ([`crate::rsi::correction`]): `RKorr` adds X Y Z A B C to the start pose
//! (POSCORR-style limits); `AK` adds A1..A6 to the start axes (AXISCORR-style
//! limits) and the commanded pose is their forward kinematics. Either way the
//! plant (lag + dead time) acts on the Cartesian pose — per X Y Z A B C for
//! `RKorr`, per X Y Z and the rotation vector from the start orientation for `AK`
//! — so `RIst` is what the plant says. A commanded configuration beyond a software
//! limit, a motion near a singularity, or a pose out of reach stops RSI with the
//! controller's message.
//!
//! The transport around it (UDP/TCP, real-time pacing or lockstep) lives in
//! `harness::mock_krc`; the lockstep experiments drive it directly.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use thiserror::Error;

use crate::config::CorrectionMode;
use crate::kin::pose::abc_from_rotation;
use crate::kin::{
    AXIS_NAMES, Axes, Follower, KinError, Robot, RobotConfig, Singularity, Violation, iso_from_pose,
};
use crate::rsi::config::RsiConfig;
use crate::rsi::correction::{self, CorrectionKind};
use crate::rsi::telegram::{TelegramEncoder, TelegramParser};
use crate::sim::plant::{Plant, PlantError, PlantParams};

const AXES: [&str; 6] = ["X", "Y", "Z", "A", "B", "C"];
const JOINTS: [&str; 6] = AXIS_NAMES;

/// Why the mock cannot be built from a config.
#[derive(Debug, Error)]
pub enum MockError {
    /// The robot model rejected its parameters.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// The Ethernet config lacks something the mock needs.
    #[error("{origin}: {what}")]
    Config {
        /// Config file.
        origin: String,
        /// What is missing.
        what: String,
    },
    /// The RECEIVE list has no correction element the mock can apply.
    #[error("{origin}")]
    Correction {
        /// Config file.
        origin: String,
        /// What was found and what is supported.
        #[source]
        source: correction::CorrectionError,
    },
    /// The robot model, or its start pose, is unusable.
    #[error("mock robot ({what})")]
    Kinematics {
        /// What was being set up.
        what: &'static str,
        /// Why.
        #[source]
        source: KinError,
    },
    /// The start configuration is beyond a software limit.
    #[error("mock robot: start axes {axes:?} put {axis} beyond its software limit")]
    StartBeyondLimit {
        /// The start axes (deg).
        axes: Axes,
        /// The axis.
        axis: &'static str,
    },
}

/// Why the mock controller stopped RSI; the texts are the KR C2's.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// More consecutive late replies than `eERXmaxLatePackages`.
    MaxLatePackages {
        /// Consecutive late replies when stopped.
        consecutive: u32,
    },
    /// Late share over the window exceeded `eERXmaxLateInPercent`.
    MaxLateInPercent {
        /// Late replies in the window.
        late: u32,
        /// Window length (`eERXmaxFieldOfView`).
        window: u32,
    },
    /// The gateway asked to stop (RECEIVE `Stop` = 1).
    StopRequested,
    /// The commanded configuration passed a software limit (`$SOFTP_END`/`$SOFTN_END`).
    SoftwareLimit {
        /// 0-based axis.
        axis: usize,
        /// The upper limit (`+A3`) rather than the lower.
        above: bool,
        /// The commanded angle, deg.
        value: f64,
    },
    /// The commanded motion came too close to a singularity.
    Singularity {
        /// Which one.
        kind: Singularity,
        /// Wrist/elbow: deg from the singular angle; shoulder: mm from the A1 axis.
        distance: f64,
    },
    /// The commanded pose is out of the arm's reach.
    Workspace,
}

const RSI_STOPPED: &str = "SEN: RSI execution error <execute> - RSI stopped";

impl StopReason {
    /// The messages a KR C2 shows (pendant and RSIerrors.log).
    pub fn controller_messages(&self) -> Vec<String> {
        match self {
            StopReason::MaxLatePackages { consecutive } => vec![
                format!(
                    "ERX: Defined timeout limit was reached. Answer from server missed! ({consecutive} consecutive late packages, eERXmaxLatePackages)"
                ),
                "SEN: RSI execution error <execute> - RSI stopped".into(),
            ],
            StopReason::MaxLateInPercent { late, window } => vec![
                format!(
                    "ERX: Too many late packages: {late} of the last {window} (eERXmaxLateInPercent / eERXmaxFieldOfView)"
                ),
                "SEN: RSI execution error <execute> - RSI stopped".into(),
            ],
            StopReason::StopRequested => vec!["RSI stopped by sensor (Stop)".into()],
            StopReason::SoftwareLimit { axis, above, value } => vec![
                format!(
                    "Software limit switch {}{} ({value:.3} deg commanded)",
                    if *above { '+' } else { '-' },
                    JOINTS.get(*axis).copied().unwrap_or("A?")
                ),
                RSI_STOPPED.into(),
            ],
            StopReason::Singularity { kind, distance } => vec![
                match kind {
                    Singularity::Wrist => format!(
                        "Wrist axis singularity: A4 and A6 aligned (A5 {distance:.3} deg from 0)"
                    ),
                    Singularity::Elbow => format!(
                        "Arm extended: elbow singularity (A3 {distance:.3} deg from stretched)"
                    ),
                    Singularity::Shoulder => format!(
                        "Overhead singularity: wrist centre {distance:.1} mm from the A1 axis"
                    ),
                },
                RSI_STOPPED.into(),
            ],
            StopReason::Workspace => vec![
                "Workspace error: commanded pose out of reach".into(),
                RSI_STOPPED.into(),
            ],
        }
    }
}

/// The robot program's own motion under RSI (`[robot.path]` of a scenario): a
/// KRL `LIN` from the start pose along `direction` (base frame), starting
/// `delay` after RSI start, its speed ramping up over `ramp` to `speed`, on at
/// that speed, ramping down over `ramp` to a stop after `distance` — the
/// trapezoid a KUKA interpolator runs. The gateway's correction is added to
/// it, as RSI's is to the programmed path; the robot model (lag, dead time)
/// acts on the sum.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PathParams {
    /// Direction of the LIN (base frame, any length > 0).
    pub direction: [f64; 3],
    /// Length of the LIN, mm.
    pub distance: f64,
    /// Programmed speed, mm/s.
    pub speed: f64,
    /// Time of each speed ramp (up and down).
    #[serde(with = "crate::units::duration::seconds")]
    pub ramp: f64,
    /// Robot time from RSI start to the start of the motion.
    #[serde(with = "crate::units::duration::seconds")]
    pub delay: f64,
}

impl Default for PathParams {
    fn default() -> Self {
        Self {
            direction: [1.0, 0.0, 0.0],
            distance: 100.0,
            speed: 50.0,
            ramp: 0.5,
            delay: 1.0,
        }
    }
}

impl PathParams {
    /// The ramp actually run, s: `ramp`, or shorter when `distance` is too
    /// short to reach `speed` (a triangle).
    fn ramp_run(&self) -> f64 {
        self.ramp.min(self.distance / self.speed)
    }

    /// Top speed reached, mm/s.
    fn top_speed(&self) -> f64 {
        if self.ramp <= 0.0 {
            self.speed
        } else {
            self.speed * self.ramp_run() / self.ramp
        }
    }

    /// Robot time of the motion's start and stop (end of the ramp down), s.
    pub fn interval(&self) -> (f64, f64) {
        let v = self.top_speed();
        let r = self.ramp_run();
        let cruise = (self.distance / v - r).max(0.0);
        (self.delay, self.delay + 2.0 * r + cruise)
    }

    /// Distance travelled along the path at robot time `t`, mm.
    pub fn travelled(&self, t: f64) -> f64 {
        let (start, stop) = self.interval();
        if t <= start {
            return 0.0;
        }
        if t >= stop {
            return self.distance;
        }
        let v = self.top_speed();
        let r = self.ramp_run();
        let tau = t - start;
        let left = stop - t;
        if r > 0.0 && tau < r {
            0.5 * v / r * tau * tau
        } else if r > 0.0 && left < r {
            self.distance - 0.5 * v / r * left * left
        } else {
            v * (tau - 0.5 * r)
        }
    }

    /// Offset of the programmed pose from the start pose at `t`, X Y Z mm.
    pub fn offset(&self, t: f64) -> [f64; 3] {
        let d = self.direction;
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(len > 0.0 && len.is_finite()) {
            return [0.0; 3];
        }
        let s = self.travelled(t) / len;
        [d[0] * s, d[1] * s, d[2] * s]
    }

    /// The checks of the path's keys (`robot.path.<name>`): a non-zero finite
    /// direction, distance within 100 m, speed within 10 m/s (beyond any robot's
    /// TCP), ramp within 60 s and delay within 1 h.
    pub fn check(&self, f: &mut crate::config::Findings) {
        let d = self.direction;
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        f.require(
            "robot.path.direction",
            format!("{d:?}"),
            len > 1e-9 && len.is_finite(),
            "must be finite and non-zero",
        );
        let secs = crate::units::duration::format_seconds;
        let mut range = |key: &str, v: f64, shown: String, lo_open: bool, hi: f64, rule: &str| {
            let lo_ok = if lo_open { v > 0.0 } else { v >= 0.0 };
            f.require(key, shown, v.is_finite() && lo_ok && v <= hi, rule);
        };
        let (distance, speed) = (self.distance, self.speed);
        range(
            "robot.path.distance",
            distance,
            distance.to_string(),
            true,
            1e5,
            "must be > 0 mm and ≤ 100000 mm",
        );
        range(
            "robot.path.speed",
            speed,
            speed.to_string(),
            true,
            1e4,
            "must be > 0 mm/s and ≤ 10000 mm/s",
        );
        range(
            "robot.path.ramp",
            self.ramp,
            secs(self.ramp),
            false,
            60.0,
            "must be ≥ 0s and ≤ 60s",
        );
        range(
            "robot.path.delay",
            self.delay,
            secs(self.delay),
            false,
            3600.0,
            "must be ≥ 0s and ≤ 1h",
        );
    }
}

/// The longest `eERXmaxFieldOfView` window the mock keeps, telegrams.
pub const MAX_LATE_WINDOW: u32 = 100_000;

/// Mock parameters (the CLI and scenarios fill these).
#[derive(Debug, Clone)]
pub struct MockParams {
    /// Interpolation cycle, ms (IPOC step).
    pub cycle_ms: u64,
    /// How replies are interpreted.
    pub correction: CorrectionMode,
    /// Programmed (start) pose X Y Z A B C, mm / deg (the TCP of `robot.tool`).
    pub start_pose: [f64; 6],
    /// Where the arm's configuration is chosen (its Status/Turn): the inverse
    /// kinematics of `start_pose` nearest these axis angles (deg) is the start.
    pub start_axes: [f64; 6],
    /// The arm (kinematics, software limits, singularity guards).
    pub robot: RobotConfig,
    /// Robot model per degree of freedom.
    pub plant: PlantParams,
    /// Correction limits ±, per axis X..C (POSCORR-style: saturate, report).
    pub limits: [f64; 6],
    /// Axis correction limits ± A1..A6, deg (AXISCORR-style: saturate, report).
    pub axis_limits: [f64; 6],
    /// `eERXmaxLatePackages`: consecutive late replies tolerated (0: the first
    /// late reply stops RSI).
    pub max_late_consecutive: u32,
    /// `eERXmaxLateInPercent`, 0..=100: more late replies than this share of the
    /// window stop RSI (0: any late reply in the window; 100: never).
    pub max_late_percent: f64,
    /// `eERXmaxFieldOfView`: window for the percentage, 1..=[`MAX_LATE_WINDOW`]
    /// telegrams.
    pub window: u32,
    /// First IPOC (a millisecond timestamp on the real controller).
    pub ipoc_start: u64,
    /// Send the RSI 2.2 IPOC-only telegram first.
    pub ipoc_only_first: bool,
    /// RECEIVE element that carries the correction: `auto` (`RKorr`, `AK` or
    /// `AKorr`, whichever the config declares) or a name.
    pub correction_element: String,
    /// Whether RECEIVE `Stop` = 1 stops RSI (the STOP object is wired, as the
    /// shipped configs expect); `false` models a cell whose Stop output is not
    /// linked: requests are counted, the robot goes on.
    pub obey_stop: bool,
    /// The robot program's own motion under RSI (`RKorr` only); `None`: it
    /// stands at the start pose.
    pub path: Option<PathParams>,
}

impl Default for MockParams {
    fn default() -> Self {
        Self {
            cycle_ms: 12,
            correction: CorrectionMode::Absolute,
            start_pose: [500.0, 0.0, 800.0, 0.0, 0.0, 180.0],
            start_axes: [0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
            robot: RobotConfig::default(),
            plant: PlantParams::default(),
            limits: [100.0, 100.0, 100.0, 10.0, 10.0, 10.0],
            axis_limits: [45.0; 6],
            max_late_consecutive: 10,
            max_late_percent: 20.0,
            window: 100,
            ipoc_start: 3_000_000,
            ipoc_only_first: false,
            correction_element: "auto".into(),
            obey_stop: true,
            path: None,
        }
    }
}

/// Counters a test or the CLI prints.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct MockStats {
    /// Telegrams sent.
    pub sent: u64,
    /// Valid replies applied.
    pub replies: u64,
    /// Cycles whose reply did not arrive in time (or was invalid).
    pub late: u64,
    /// Worst run of consecutive late replies.
    pub max_consecutive_late: u32,
    /// Replies rejected (wrong IPOC, Type, missing or non-numeric tags, bad XML).
    pub invalid: u64,
    /// Replies for an IPOC already judged late.
    pub stale: u64,
    /// Cycles in which a correction limit saturated.
    pub saturated: u64,
    /// Applied replies that carried `Stop` = 1.
    pub stop_requests: u64,
}

/// Outcome of feeding one reply.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplyOutcome {
    /// Valid and applied.
    Applied,
    /// For an older IPOC (arrived after its cycle ended).
    Stale,
    /// Rejected; the message says why.
    Invalid(String),
}

/// The mock KR C2.
pub struct MockKrc {
    params: MockParams,
    sentype: String,
    encoder: TelegramEncoder,
    parser: TelegramParser,
    values: Vec<f64>,
    send: SendSlots,
    recv_corr: [usize; 6],
    kind: CorrectionKind,
    robot: Robot,
    /// Start axes (the IK of the start pose), deg.
    start_axes: Axes,
    /// Start orientation (axis mode: the rotation plant acts on the rotation from it).
    start_rotation: Rotation3<f64>,
    /// Commanded pose (RSol) and configuration (ASPos).
    commanded: [f64; 6],
    axes_commanded: Axes,
    /// Actual configuration (AIPos): the IK of RIst, continued.
    axes_actual: Axes,
    /// The commanded (Cartesian correction) and the actual configuration, followed.
    track_commanded: Tracked,
    track_actual: Tracked,
    recv_stop: Option<usize>,
    recv_holdon: [bool; 6],
    required: Vec<usize>,
    plants: [Plant; 6],
    actual: [f64; 6],
    ipoc: u64,
    awaiting: Option<u64>,
    reply_in: bool,
    last_input: [f64; 6],
    correction: [f64; 6],
    consecutive_late: u32,
    window: Vec<bool>,
    window_pos: usize,
    /// Late replies in `window` (kept as it slides, not counted per cycle).
    late_in_window: u32,
    stats: MockStats,
    stopped: Option<StopReason>,
    first: bool,
    ipoc_only_pending: bool,
    /// The RECEIVE layout and every value of the last applied reply (what a robot
    /// program would read from the Ethernet object's outputs: `[rsi.status]`).
    recv_layout: crate::rsi::layout::Layout,
    received: Vec<Option<f64>>,
    /// Robot cycles moved so far (the path's clock).
    moves: u64,
}

/// A configuration the mock follows cycle by cycle (ASPos or AIPos), with the
/// pose it was last asked for: the same pose again (a robot at rest) is the same
/// answer, with no kinematics at all.
struct Tracked {
    follower: Follower,
    pose: Option<[f64; 6]>,
    /// The orientation of the last pose's A B C (the same angles: the same
    /// rotation, so only the position is converted again).
    rotation: Option<([u64; 3], UnitQuaternion<f64>)>,
}

impl Tracked {
    fn new(robot: &Robot, axes: &Axes) -> Result<Self, KinError> {
        Ok(Self {
            follower: Follower::new(robot, axes)?,
            pose: None,
            rotation: None,
        })
    }

    /// The configuration of `pose` that continues the followed one (Newton,
    /// [`Follower`]), or the nearest analytic branch if Newton does not converge.
    fn follow(&mut self, robot: &Robot, pose: &[f64; 6]) -> Result<Axes, StopReason> {
        let bits = |p: &[f64; 6]| p.map(f64::to_bits);
        if self.pose.is_some_and(|p| bits(&p) == bits(pose)) {
            return Ok(self.follower.axes());
        }
        let abc = [pose[3].to_bits(), pose[4].to_bits(), pose[5].to_bits()];
        let target = match self.rotation {
            Some((bits, r)) if bits == abc => {
                Isometry3::from_parts(Translation3::new(pose[0], pose[1], pose[2]), r)
            }
            _ => {
                let target = iso_from_pose(pose);
                self.rotation = Some((abc, target.rotation));
                target
            }
        };
        let axes = match self.follower.follow(robot, &target) {
            Ok(axes) => axes,
            Err(_) => {
                let axes = robot
                    .ik(pose, &self.follower.axes())
                    .map_err(|_| StopReason::Workspace)?;
                self.follower = Follower::new(robot, &axes).map_err(|_| StopReason::Workspace)?;
                axes
            }
        };
        self.pose = Some(*pose);
        Ok(axes)
    }
}

#[derive(Default)]
struct SendSlots {
    rist: [Option<usize>; 6],
    rsol: [Option<usize>; 6],
    aipos: [Option<usize>; 6],
    aspos: [Option<usize>; 6],
    delay: Option<usize>,
}

impl MockKrc {
    /// Builds the mock from the controller's Ethernet config.
    pub fn new(config: &RsiConfig, params: MockParams) -> Result<Self, MockError> {
        let send_layout = config.send_layout();
        let recv_layout = config.receive_layout();
        let mut send = SendSlots::default();
        for i in 0..6 {
            send.rist[i] = send_layout.slot("RIst", Some(AXES[i]));
            send.rsol[i] = send_layout.slot("RSol", Some(AXES[i]));
            send.aipos[i] = send_layout.slot("AIPos", Some(JOINTS[i]));
            send.aspos[i] = send_layout.slot("ASPos", Some(JOINTS[i]));
        }
        send.delay = send_layout.slot("Delay", Some("D"));
        let element =
            correction::resolve(&recv_layout, &params.correction_element).map_err(|source| {
                MockError::Correction {
                    origin: config.origin.clone(),
                    source,
                }
            })?;
        let kind = element.kind;
        if params.path.is_some() && kind == CorrectionKind::Axis {
            return Err(MockError::Config {
                origin: config.origin.clone(),
                what:
                    "a programmed path ([robot.path]) needs a Cartesian correction (RKorr), not AK"
                        .into(),
            });
        }
        let names = match kind {
            CorrectionKind::Cartesian => AXES,
            CorrectionKind::Axis => JOINTS,
        };
        let recv_corr = element.slots;
        let mut recv_holdon = [true; 6];
        for (i, attr) in names.iter().enumerate() {
            let tag = format!("{}.{attr}", element.element);
            if let Some(decl) = config.receive.iter().find(|d| d.tag == tag) {
                recv_holdon[i] = decl.holdon;
            }
        }
        let kin = |what| move |source| MockError::Kinematics { what, source };
        let robot = Robot::new(&params.robot).map_err(kin("robot"))?;
        let start_axes = robot
            .ik(&params.start_pose, &params.start_axes)
            .map_err(kin("start pose"))?;
        if let Err(l) = robot.check_limits(&start_axes) {
            return Err(MockError::StartBeyondLimit {
                axes: start_axes,
                axis: JOINTS.get(l.axis).copied().unwrap_or("A?"),
            });
        }
        let start_rotation = iso_from_pose(&params.start_pose)
            .rotation
            .to_rotation_matrix();
        let recv_stop = recv_layout.slot("Stop", None);
        let required: Vec<usize> = recv_layout
            .fields()
            .filter(|f| f.value_type != crate::rsi::config::ValueType::String)
            .map(|f| f.slot)
            .collect();
        let mut plants = Vec::with_capacity(6);
        for (i, v) in params.start_pose.into_iter().enumerate() {
            // Axis mode: the orientation plants act on the rotation vector from
            // the start orientation, which starts at zero.
            let initial = match kind {
                CorrectionKind::Axis if i >= 3 => 0.0,
                _ => v,
            };
            plants.push(Plant::new(params.plant, initial)?);
        }
        let plants: [Plant; 6] = plants.try_into().map_err(|_| MockError::Config {
            origin: config.origin.clone(),
            what: "internal: plant count".into(),
        })?;
        let window = vec![false; params.window.max(1) as usize];
        let track_commanded = Tracked::new(&robot, &start_axes).map_err(kin("start axes"))?;
        let track_actual = Tracked::new(&robot, &start_axes).map_err(kin("start axes"))?;
        Ok(Self {
            encoder: TelegramEncoder::new(send_layout.clone(), "Rob", "TYPE", "KUKA", 4),
            received: vec![None; recv_layout.slots()],
            recv_layout: recv_layout.clone(),
            parser: TelegramParser::new(recv_layout, "Sen"),
            values: vec![0.0; send_layout.slots()],
            sentype: config.sentype.clone(),
            send,
            recv_corr,
            kind,
            robot,
            start_axes,
            start_rotation,
            commanded: params.start_pose,
            axes_commanded: start_axes,
            axes_actual: start_axes,
            track_commanded,
            track_actual,
            recv_stop,
            recv_holdon,
            required,
            plants,
            actual: params.start_pose,
            ipoc: params.ipoc_start,
            awaiting: None,
            reply_in: false,
            last_input: [0.0; 6],
            correction: [0.0; 6],
            consecutive_late: 0,
            window,
            window_pos: 0,
            late_in_window: 0,
            stats: MockStats::default(),
            stopped: None,
            first: params.ipoc_only_first,
            ipoc_only_pending: false,
            moves: 0,
            params,
        })
    }

    /// Counters so far.
    pub fn stats(&self) -> MockStats {
        self.stats
    }

    /// Why RSI stopped, if it did.
    pub fn stop_reason(&self) -> Option<&StopReason> {
        self.stopped.as_ref()
    }

    /// The value of RECEIVE field `field` (`Fg.Contact`, `Stop`) in the last reply
    /// applied: what the robot program reads. `None`: not declared, or no reply yet.
    pub fn received(&self, field: &str) -> Option<f64> {
        self.recv_layout
            .slot_named(field)
            .and_then(|s| self.received.get(s).copied().flatten())
    }

    /// Actual pose (what RIst reports), mm / deg.
    pub fn actual_pose(&self) -> [f64; 6] {
        self.actual
    }

    /// Total correction currently commanded (after limits), mm / deg.
    pub fn correction(&self) -> [f64; 6] {
        self.correction
    }

    /// Programmed pose at RSI start.
    pub fn start_pose(&self) -> [f64; 6] {
        self.params.start_pose
    }

    /// The configuration the start pose was reached in (deg).
    pub fn start_axes(&self) -> Axes {
        self.start_axes
    }

    /// Actual axis angles (what AIPos reports), deg.
    pub fn axes_actual(&self) -> Axes {
        self.axes_actual
    }

    /// Commanded axis angles (ASPos), deg.
    pub fn axes_commanded(&self) -> Axes {
        self.axes_commanded
    }

    /// Commanded pose including the correction (RSol).
    pub fn commanded_pose(&self) -> [f64; 6] {
        self.commanded
    }

    /// Whether replies carry Cartesian (`RKorr`) or axis (`AK`) corrections.
    pub fn correction_kind(&self) -> CorrectionKind {
        self.kind
    }

    /// The arm.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The IPOC of the telegram awaiting its reply.
    pub fn awaiting(&self) -> Option<u64> {
        self.awaiting
    }

    /// One interpolation cycle: settle the previous reply, move the robot,
    /// write the next telegram into `out`. Returns its IPOC, or `None` once
    /// RSI has stopped.
    pub fn tick(&mut self, out: &mut Vec<u8>) -> Option<u64> {
        if self.stopped.is_some() {
            return None;
        }
        if self.awaiting.is_some() && !self.ipoc_only_pending {
            let late = !self.reply_in;
            self.judge(late);
            if late {
                self.hold();
            }
            if self.stopped.is_some() {
                return None;
            }
        }
        if let Err(reason) = self.move_robot() {
            self.stopped = Some(reason);
            return None;
        }
        if self.stats.sent > 0 {
            self.ipoc += self.params.cycle_ms;
        }
        self.fill_values();
        self.ipoc_only_pending = self.first;
        if self.first {
            // RSI 2.2: the object's first telegram carries only the IPOC; a
            // reply to it is accepted but not required (drivers skip it).
            self.first = false;
            out.clear();
            out.extend_from_slice(
                format!("<Rob TYPE=\"KUKA\"><IPOC>{}</IPOC></Rob>", self.ipoc).as_bytes(),
            );
        } else {
            self.encoder.encode_with_ipoc(self.ipoc, &self.values, out);
        }
        self.awaiting = Some(self.ipoc);
        self.reply_in = false;
        self.stats.sent += 1;
        Some(self.ipoc)
    }

    /// Feeds one reply from the gateway.
    pub fn on_reply(&mut self, bytes: &[u8]) -> ReplyOutcome {
        let awaiting = self.awaiting;
        let sentype = self.sentype.as_str();
        let t = match self.parser.parse(bytes) {
            Ok(t) => t,
            Err(e) => {
                self.stats.invalid += 1;
                return ReplyOutcome::Invalid(format!("reply is not a valid <Sen> telegram: {e}"));
            }
        };
        if t.ipoc() != awaiting.unwrap_or(u64::MAX) || self.reply_in {
            if awaiting.is_some_and(|a| t.ipoc() < a) || self.reply_in {
                self.stats.stale += 1;
                return ReplyOutcome::Stale;
            }
            self.stats.invalid += 1;
            return ReplyOutcome::Invalid(format!(
                "IPOC {} does not match the telegram sent ({:?})",
                t.ipoc(),
                awaiting
            ));
        }
        if t.root_type() != Some(sentype) {
            self.stats.invalid += 1;
            return ReplyOutcome::Invalid(format!(
                "<Sen Type={:?}> does not match SENTYPE {sentype:?}",
                t.root_type().unwrap_or("")
            ));
        }
        for &slot in &self.required {
            if t.value(slot).is_none() {
                self.stats.invalid += 1;
                return ReplyOutcome::Invalid(format!(
                    "declared RECEIVE field #{slot} missing or not numeric"
                ));
            }
        }
        for (slot, v) in self.received.iter_mut().enumerate() {
            *v = t.value(slot);
        }
        let input: [f64; 6] = std::array::from_fn(|i| t.value(self.recv_corr[i]).unwrap_or(0.0));
        let stop = self
            .recv_stop
            .and_then(|s| t.value(s))
            .is_some_and(|v| v >= 0.5);
        self.apply(input);
        self.reply_in = true;
        self.stats.replies += 1;
        if stop {
            self.stats.stop_requests += 1;
            if self.params.obey_stop {
                self.stopped = Some(StopReason::StopRequested);
            }
        }
        ReplyOutcome::Applied
    }

    /// Commands start + correction, guards it like the controller, steps the
    /// plant and follows the actual pose with the inverse kinematics.
    fn move_robot(&mut self) -> Result<(), StopReason> {
        let (pose, axes) = match self.kind {
            CorrectionKind::Cartesian => {
                let path = match &self.params.path {
                    Some(p) => p.offset(self.moves as f64 * self.params.cycle_ms as f64 * 1e-3),
                    None => [0.0; 3],
                };
                let pose: [f64; 6] = std::array::from_fn(|i| {
                    self.params.start_pose[i]
                        + self.correction[i]
                        + if i < 3 { path[i] } else { 0.0 }
                });
                (pose, self.track_commanded.follow(&self.robot, &pose)?)
            }
            CorrectionKind::Axis => {
                let axes: Axes = std::array::from_fn(|i| self.start_axes[i] + self.correction[i]);
                let pose = self.robot.fk(&axes).map_err(|_| StopReason::Workspace)?;
                (unwrap_near(pose, &self.commanded), axes)
            }
        };
        self.guard(&axes)?;
        self.moves += 1;
        self.commanded = pose;
        self.axes_commanded = axes;
        match self.kind {
            CorrectionKind::Cartesian => {
                for (i, plant) in self.plants.iter_mut().enumerate() {
                    self.actual[i] = plant.step(pose[i]);
                }
            }
            CorrectionKind::Axis => {
                let target = iso_from_pose(&pose);
                let delta = (target.rotation.to_rotation_matrix() * self.start_rotation.inverse())
                    .scaled_axis()
                    .map(f64::to_degrees);
                let cmd = [pose[0], pose[1], pose[2], delta.x, delta.y, delta.z];
                let mut out = [0.0; 6];
                for (i, plant) in self.plants.iter_mut().enumerate() {
                    out[i] = plant.step(cmd[i]);
                }
                let lagged = Vector3::new(out[3], out[4], out[5]).map(f64::to_radians);
                let r = Rotation3::from_scaled_axis(lagged) * self.start_rotation;
                let [a, b, c] = abc_from_rotation(&r);
                self.actual = unwrap_near([out[0], out[1], out[2], a, b, c], &self.actual);
            }
        }
        self.axes_actual = self.track_actual.follow(&self.robot, &self.actual)?;
        Ok(())
    }

    /// The controller's monitoring of a commanded configuration: software limits
    /// always, singularities when the command moves.
    fn guard(&self, axes: &Axes) -> Result<(), StopReason> {
        let moved = axes
            .iter()
            .zip(self.axes_commanded.iter())
            .any(|(a, b)| (a - b).abs() > 1e-9);
        match self.robot.guard(axes) {
            Ok(()) => Ok(()),
            Err(Violation::Limit(l)) => Err(StopReason::SoftwareLimit {
                axis: l.axis,
                above: l.above,
                value: l.value,
            }),
            Err(Violation::Singular(kind)) if moved => {
                let m = self.robot.singularity_measures(axes);
                Err(StopReason::Singularity {
                    kind,
                    distance: match kind {
                        Singularity::Wrist => m.wrist_deg,
                        Singularity::Elbow => m.elbow_deg,
                        Singularity::Shoulder => m.shoulder_mm,
                    },
                })
            }
            Err(Violation::Singular(_)) => Ok(()),
        }
    }

    fn apply(&mut self, input: [f64; 6]) {
        self.last_input = input;
        let mut saturated = false;
        for (i, (&inc, total)) in input.iter().zip(self.correction.iter_mut()).enumerate() {
            let wanted = match self.params.correction {
                CorrectionMode::Absolute => inc,
                CorrectionMode::Relative => *total + inc,
            };
            let lim = match self.kind {
                CorrectionKind::Cartesian => self.params.limits[i],
                CorrectionKind::Axis => self.params.axis_limits[i],
            };
            let clamped = wanted.clamp(-lim, lim);
            saturated |= clamped != wanted;
            *total = clamped;
        }
        if saturated {
            self.stats.saturated += 1;
        }
    }

    /// No valid reply this cycle: HOLDON=1 keeps the last value, HOLDON=0 zeroes it.
    fn hold(&mut self) {
        let held: [f64; 6] = std::array::from_fn(|i| {
            if self.recv_holdon[i] {
                self.last_input[i]
            } else {
                0.0
            }
        });
        match self.params.correction {
            CorrectionMode::Absolute => self.apply(held),
            // With HOLDON=1 a relative stream re-applies its last increment —
            // exactly the hazard real cells hit; emulated on purpose.
            CorrectionMode::Relative => self.apply(held),
        }
    }

    fn judge(&mut self, late: bool) {
        let n = self.window.len();
        let left = std::mem::replace(&mut self.window[self.window_pos], late);
        self.late_in_window = self.late_in_window + u32::from(late) - u32::from(left);
        self.window_pos = (self.window_pos + 1) % n;
        if late {
            self.stats.late += 1;
            self.consecutive_late += 1;
            self.stats.max_consecutive_late =
                self.stats.max_consecutive_late.max(self.consecutive_late);
        } else {
            self.consecutive_late = 0;
        }
        let late_in_window = self.late_in_window;
        if self.consecutive_late > self.params.max_late_consecutive {
            self.stopped = Some(StopReason::MaxLatePackages {
                consecutive: self.consecutive_late,
            });
        } else if self.stats.sent >= n as u64
            && f64::from(late_in_window) * 100.0 / n as f64 > self.params.max_late_percent
        {
            self.stopped = Some(StopReason::MaxLateInPercent {
                late: late_in_window,
                window: n as u32,
            });
        }
    }

    fn fill_values(&mut self) {
        let s = &self.send;
        for i in 0..6 {
            if let Some(k) = s.rist[i] {
                self.values[k] = self.actual[i];
            }
            if let Some(k) = s.rsol[i] {
                self.values[k] = self.commanded[i];
            }
            if let Some(k) = s.aipos[i] {
                self.values[k] = self.axes_actual[i];
            }
            if let Some(k) = s.aspos[i] {
                self.values[k] = self.axes_commanded[i];
            }
        }
        if let Some(k) = s.delay {
            self.values[k] = self.stats.late as f64;
        }
    }
}

/// `pose` with its A B C moved by whole turns to lie within 180° of `near`'s, so a
/// lag per angle never runs the long way round.
fn unwrap_near(mut pose: [f64; 6], near: &[f64; 6]) -> [f64; 6] {
    for i in 3..6 {
        let d = pose[i] - near[i];
        pose[i] = near[i] + (d - 360.0 * (d / 360.0).round());
    }
    pose
}
