//! The pure per-telegram step: robot state, the sensor's wrench and `now` in,
//! the correction to send out. The same code runs behind real sockets in
//! `serve` and in the lockstep simulation (`sim::experiment`), which is what
//! makes the simulation a test of the product rather than of a model of it.
//!
//! Order inside one step: tare (first cycles only) → wrench processing
//! (bias, gravity, frames, filter, deadband, contact force) → control law →
//! limits → absolute or relative correction. No allocation, no clock, no I/O:
//! everything it needs is built in `new`.
//!
//! Safety rules that hold for every reply, whatever the telegram stream does:
//! the law's `dt` is capped at [`DT_CAP_CYCLES`] cycles (an IPOC gap cannot
//! make it integrate a second's worth in one step); the force limit, the
//! stale-sensor hold and `sensor.max_hold` are evaluated on every telegram
//! that is answered, including duplicates and stale ones ([`Cycle::hold`]);
//! `max_hold` is measured both in robot time and in the gateway's own time;
//! a latched stop survives a new session until its condition is gone.

pub mod admission;
pub mod axis;
pub mod counters;
pub mod endpoint;
pub mod event;
pub mod event_ring;
pub mod guard;
pub mod record;
pub mod record_estimator;
pub mod restart;
pub mod turnaround;

use thiserror::Error;

use crate::analysis::CellModel;
use crate::analysis::adaptive::{Adapter, CellUncertainty};
use crate::config::GatewayConfig;
use crate::control::{ControlError, ControlInput, Controller, LawKind, TaskInput};
use crate::ft::Wrench;
use crate::ft::processing::{ProcessingError, TareAccumulator, WrenchProcessor};
use crate::ident::{CellEstimate, CellEstimator, Sample};
use crate::time::{Mono, Nanos};

/// The start-up tare ends after this many cycles of readings even if fewer
/// than `tare.samples` samples arrived (120 ms at 12 ms).
const TARE_MAX_CYCLES: u32 = 10;

pub use crate::control::config::DT_CAP_CYCLES;

/// What the gateway knows about the robot after parsing one telegram.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotState {
    /// The telegram's IPOC.
    pub ipoc: u64,
    /// Actual Cartesian pose `RIst` X Y Z A B C (mm, deg), if sent.
    pub actual: Option<[f64; 6]>,
    /// Programmed pose `RSol`, if sent.
    pub programmed: Option<[f64; 6]>,
    /// Actual axis angles `AIPos` A1..A6 (deg), if sent.
    pub axes_actual: Option<[f64; 6]>,
    /// Programmed axis angles `ASPos` A1..A6 (deg), if sent.
    pub axes_programmed: Option<[f64; 6]>,
    /// `Delay D`: the controller's late-packet count, if sent.
    pub delay: Option<f64>,
    /// Run-time setpoint from the configured telegram field, if any.
    pub setpoint: Option<f64>,
    /// Law switch from the configured telegram field (`control.enable_source`):
    /// `Some(false)` holds the correction; `None` (no field) runs the law.
    pub enabled: Option<bool>,
    /// Per-axis mode's selection from the configured field
    /// (`control.selection_source`): a bitmask, bit 0 = X … bit 5 = C.
    pub selection: Option<f64>,
    /// Per-axis targets from the configured fields (`control.target_sources`).
    pub targets: [Option<f64>; 6],
    /// Operator's stop reset from the configured field (`control.reset_source`):
    /// a latched stop is cleared when this was set in [`RESET_HOLD_TELEGRAMS`]
    /// consecutive telegrams and its condition is gone.
    pub reset: Option<bool>,
    /// Controller cycles since the session's first telegram, counted from the
    /// IPOC (gaps included). Robot time is `cycle_index × cycle`: the
    /// controller's clock, not ours, so lockstep runs are deterministic.
    pub cycle_index: u64,
}

/// The sensor's contribution to one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorInput {
    /// Raw wrench in the sensor frame (N, N·m): the mean of the samples since
    /// the previous cycle (decimation without aliasing), or the newest sample.
    pub wrench: Option<Wrench>,
    /// Samples behind `wrench`.
    pub samples: u32,
    /// Fresh, status-clean and finite (decided by the sensor's health tracking).
    pub usable: bool,
}

impl SensorInput {
    /// No sensor (law `none`, or the sensor is not configured).
    pub const NONE: SensorInput = SensorInput {
        wrench: None,
        samples: 0,
        usable: false,
    };
}

/// What one step decided.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleOutput {
    /// Values for the correction element X Y Z A B C, in the configured mode
    /// (set by the endpoint, the one place that converts to relative).
    pub correction: [f64; 6],
    /// Total correction from the start pose (absolute), mm / deg.
    pub absolute: [f64; 6],
    /// Robot time since the first telegram of the session, s.
    pub t: f64,
    /// Time step the law integrated, s (0 when it did not run).
    pub dt: f64,
    /// Pressing force F along the contact direction, N (0 without a sensor).
    pub force: f64,
    /// Processed reaction wrench in the base frame (Fx..Tz).
    pub reaction_base: [f64; 6],
    /// Whether the force was usable this cycle.
    pub force_usable: bool,
    /// Setpoint in effect (X_d mm, Ẋ_d mm/s or F_d N by law).
    pub setpoint: f64,
    /// The telegram's run-time setpoint was outside the law's range (or not
    /// finite): refused for this cycle, the last valid one held.
    pub setpoint_refused: bool,
    /// The telegram's per-axis selection or an axis target was refused
    /// (`control.selection_source`, `control.target_sources`): the last valid
    /// one stays in effect, the robot is not stopped.
    pub task_refused: bool,
    /// Contact state from the law's gain switching.
    pub in_contact: bool,
    /// A correction limit clipped the output.
    pub saturated: bool,
    /// The law's contact gain in effect (d_contact, ki_contact or c; 0 if none).
    pub gain: f64,
    /// Still collecting the start-up tare: the law has not run yet.
    pub taring: bool,
    /// The law ran this cycle (false: held, taring, stopped, disabled, repeated).
    pub law_ran: bool,
    /// The law is switched on (`control.enable_source`, or no such field).
    pub enabled: bool,
    /// The gateway asks the controller to stop RSI (latched).
    pub stop: Option<StopReason>,
    /// A latched stop was cleared by this step.
    pub stop_cleared: bool,
    /// The online identification's estimate after this cycle (`None`: it does not
    /// run, or did not run this cycle), for the recording.
    pub estimate: Option<CellEstimate>,
}

/// Why the cycle asks the controller to stop RSI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// No usable force for longer than `sensor.max_hold`.
    SensorStale,
    /// The pressing force exceeded `control.limits.max_force`.
    ForceLimit,
    /// The force along (X Y Z) or the torque about (A B C) a task-frame axis
    /// exceeded its `control.limits.per_axis.<axis>` limit.
    AxisLimit {
        /// 0-based task-frame axis (0 = X … 5 = C).
        axis: u8,
    },
    /// An axis correction would take an axis beyond its software limit (`[robot]`).
    JointLimit {
        /// 0-based axis (0 = A1).
        axis: u8,
        /// Beyond the upper limit rather than the lower.
        above: bool,
    },
    /// An axis correction would take the arm too close to a singularity.
    Singularity(crate::kin::Singularity),
    /// The inverse kinematics of the correction failed (out of reach, no joint data).
    Kinematics,
    /// The `[robot]` model does not match the arm: the forward kinematics of
    /// the start axes is not the TCP pose the controller reports.
    ModelMismatch,
}

/// `EStr` texts of [`StopReason::AxisLimit`], per task-frame axis.
const AXIS_LIMIT_MESSAGES: [&str; 6] = [
    "forcegate: force along X above control.limits.per_axis.X.max_force - RSI stop",
    "forcegate: force along Y above control.limits.per_axis.Y.max_force - RSI stop",
    "forcegate: force along Z above control.limits.per_axis.Z.max_force - RSI stop",
    "forcegate: torque about A above control.limits.per_axis.A.max_torque - RSI stop",
    "forcegate: torque about B above control.limits.per_axis.B.max_torque - RSI stop",
    "forcegate: torque about C above control.limits.per_axis.C.max_torque - RSI stop",
];

/// `EStr` texts of [`StopReason::JointLimit`], per axis, `[below, above]`.
const JOINT_LIMIT_MESSAGES: [[&str; 2]; 6] = [
    [
        "forcegate: correction would pass the lower limit of A1 (-A1) - RSI stop",
        "forcegate: correction would pass the upper limit of A1 (+A1) - RSI stop",
    ],
    [
        "forcegate: correction would pass the lower limit of A2 (-A2) - RSI stop",
        "forcegate: correction would pass the upper limit of A2 (+A2) - RSI stop",
    ],
    [
        "forcegate: correction would pass the lower limit of A3 (-A3) - RSI stop",
        "forcegate: correction would pass the upper limit of A3 (+A3) - RSI stop",
    ],
    [
        "forcegate: correction would pass the lower limit of A4 (-A4) - RSI stop",
        "forcegate: correction would pass the upper limit of A4 (+A4) - RSI stop",
    ],
    [
        "forcegate: correction would pass the lower limit of A5 (-A5) - RSI stop",
        "forcegate: correction would pass the upper limit of A5 (+A5) - RSI stop",
    ],
    [
        "forcegate: correction would pass the lower limit of A6 (-A6) - RSI stop",
        "forcegate: correction would pass the upper limit of A6 (+A6) - RSI stop",
    ],
];

impl StopReason {
    /// The number `[rsi.status] stop_code` writes for KRL (0 is "no stop"):
    /// 1 sensor stale, 2 force limit, 3 joint limit, 4 singularity, 5 kinematics,
    /// 6 model mismatch, 7 a per-axis force / torque limit. Stable: robot
    /// programs branch on it.
    pub fn code(self) -> u8 {
        match self {
            StopReason::SensorStale => 1,
            StopReason::ForceLimit => 2,
            StopReason::JointLimit { .. } => 3,
            StopReason::Singularity(_) => 4,
            StopReason::Kinematics => 5,
            StopReason::ModelMismatch => 6,
            StopReason::AxisLimit { .. } => 7,
        }
    }

    /// A stable name (metrics labels, recordings, logs).
    pub fn name(self) -> &'static str {
        match self {
            StopReason::SensorStale => "sensor_stale",
            StopReason::ForceLimit => "force_limit",
            StopReason::JointLimit { .. } => "joint_limit",
            StopReason::Singularity(_) => "singularity",
            StopReason::Kinematics => "kinematics",
            StopReason::ModelMismatch => "model_mismatch",
            StopReason::AxisLimit { .. } => "axis_limit",
        }
    }

    /// The text sent in `EStr`.
    pub fn message(self) -> &'static str {
        use crate::kin::Singularity;
        match self {
            StopReason::SensorStale => {
                "forcegate: no usable force for longer than sensor.max_hold - RSI stop"
            }
            StopReason::ForceLimit => "forcegate: force above control.limits.max_force - RSI stop",
            StopReason::AxisLimit { axis } => AXIS_LIMIT_MESSAGES
                .get(usize::from(axis))
                .copied()
                .unwrap_or("forcegate: force above a per-axis limit - RSI stop"),
            StopReason::JointLimit { axis, above } => {
                JOINT_LIMIT_MESSAGES.get(usize::from(axis)).map_or(
                    "forcegate: correction would pass a software limit - RSI stop",
                    |m| m[usize::from(above)],
                )
            }
            StopReason::Singularity(Singularity::Wrist) => {
                "forcegate: correction too close to the wrist singularity (A5 near 0) - RSI stop"
            }
            StopReason::Singularity(Singularity::Elbow) => {
                "forcegate: correction too close to the elbow singularity (arm stretched) - RSI stop"
            }
            StopReason::Singularity(Singularity::Shoulder) => {
                "forcegate: correction too close to the shoulder singularity (wrist over A1) - RSI stop"
            }
            StopReason::Kinematics => {
                "forcegate: no axis angles for the correction (out of reach or no AIPos/ASPos) - RSI stop"
            }
            StopReason::ModelMismatch => {
                "forcegate: [robot] does not match the arm (FK of the axes is not the controller's TCP pose; check robot.model, robot.tool, $BASE) - RSI stop"
            }
        }
    }

    /// What went wrong, without the `- RSI stop` the `EStr` text ends with (for logs
    /// of a controller whose RECEIVE list has no `Stop` element: RSI goes on).
    pub fn cause(self) -> &'static str {
        let m = self.message();
        m.strip_suffix(" - RSI stop").unwrap_or(m)
    }

    /// A stop of the axis-correction mapping (limits, singularities, kinematics),
    /// which clears in a new session (the mapping restarts from the new start pose).
    pub(crate) fn is_kinematic(self) -> bool {
        matches!(
            self,
            StopReason::JointLimit { .. }
                | StopReason::Singularity(_)
                | StopReason::Kinematics
                | StopReason::ModelMismatch
        )
    }
}

/// Why the cycle cannot be built from a config.
#[derive(Debug, Error)]
pub enum CycleError {
    /// The control section is invalid.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The adaptive gain cannot be set up for this law.
    #[error("control.adaptive")]
    Adaptive(#[source] crate::analysis::AnalysisError),
    /// The sensor processing section is invalid.
    #[error("sensor.processing")]
    Processing(#[from] ProcessingError),
}

/// Online identification of the cell and the adaptive contact gain (issue 12): the
/// estimator learns `T_Rob`, `T_d` and `c_E` from every cycle; the approach's landing
/// predicts with what it learnt (the `[cell]` prior until then) and, with
/// `control.adaptive`, the contact gain is re-designed for the phase margin. All of it
/// is allocation free (fixed-size sums, a factor-by-factor frequency response), so it
/// runs right here on the cycle, deterministically in lockstep.
struct Learning {
    estimator: CellEstimator,
    n: [f64; 6],
    prior: CellModel,
    adapter: Option<Adapter>,
    told: (f64, f64, f64),
}

impl Learning {
    fn new(cfg: &GatewayConfig, cycle_s: f64) -> Result<Option<Self>, CycleError> {
        let c = &cfg.control;
        if !(c.approach.enabled || c.adaptive) || c.law == LawKind::None {
            return Ok(None);
        }
        let adapter = if c.adaptive {
            let law = crate::analysis::report::law_params(c).map_err(CycleError::Adaptive)?;
            let c_target = crate::analysis::report::stiffness_target(&law, &cfg.cell);
            let a = &c.adaptation;
            Adapter::new(
                law,
                a.phase_margin,
                a.threshold,
                a.time_constant,
                a.max_ratio,
                c_target,
            )
        } else {
            None
        };
        Ok(Some(Self {
            estimator: CellEstimator::new(&c.identification, cycle_s, c.gain_switching.force_on),
            n: crate::ident::direction::direction(c),
            prior: CellModel {
                cycle: cycle_s,
                ..cfg.cell
            },
            adapter,
            told: (cfg.cell.c_e, cfg.cell.t_rob, cfg.cell.t_d),
        }))
    }
}

/// Correction source: a scripted profile or the control law.
#[derive(Debug, Clone)]
enum Source {
    Law,
    Script(Vec<(Nanos, [f64; 6])>),
}

/// The per-session cycle state.
pub struct Cycle {
    source: Source,
    cycle_ns: Nanos,
    cycle_s: f64,
    controller: Controller,
    processor: WrenchProcessor,
    tare: TareAccumulator,
    tare_samples: u32,
    processing: crate::ft::processing::ProcessingConfig,
    tared: bool,
    /// The first reading of a session averages whatever the sensor sent
    /// since the previous session (or since start-up): not what a tare at
    /// RSI start means, so it is left out.
    tare_fresh: bool,
    tare_cycles: u32,
    /// The correction in force (absolute, from the start pose): what the
    /// endpoint last sent ([`Cycle::commit`]); a step decides, a hold keeps it.
    in_force: [f64; 6],
    start_pose: Option<[f64; 6]>,
    last_index: Option<u64>,
    law: LawKind,
    max_hold_s: f64,
    max_hold_ns: Nanos,
    max_force: f64,
    /// `control.limits.per_axis.<axis>.max_force` / `max_torque`, per task-frame axis.
    axis_loads: [Option<f64>; 6],
    /// The per-axis limits are in the tool frame (`control.frame = "tool"`).
    tool_frame: bool,
    /// Robot time without usable force, s.
    unusable_for_s: f64,
    /// Gateway time of the last usable force (or of the session's start).
    last_usable_ns: Option<Mono>,
    stop: Option<StopReason>,
    /// The stop was latched in an earlier session: it clears as soon as its
    /// condition is gone.
    stop_from_earlier_session: bool,
    /// Consecutive advancing telegrams with the operator's reset set.
    reset_held: u32,
    /// Gateway time of the first of them.
    reset_since_ns: Mono,
    /// This press has cleared (or tried to clear) a stop already.
    reset_used: bool,
    learning: Option<Learning>,
    /// What the law's last step decided besides the correction (setpoint,
    /// contact state, contact gain): a held reply repeats it, so the cycle
    /// record, the restart record and the pass metrics of a duplicate or stale
    /// telegram say what is in force, not "free space, setpoint 0".
    decided: Decided,
}

/// The law's setpoint, contact state and contact gain of its last step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Decided {
    setpoint: f64,
    in_contact: bool,
    gain: f64,
}

/// Consecutive telegrams the operator's reset (`control.reset_source`) must
/// be set in before it clears a latched stop, spanning at least
/// `RESET_HOLD_TELEGRAMS − 1` cycles of the gateway's own time: one forged
/// datagram, or a burst of three sent within a millisecond, clears nothing,
/// while a robot program that sets the Tech variable keeps it set for many
/// cycles anyway.
pub const RESET_HOLD_TELEGRAMS: u32 = 3;

impl Cycle {
    /// Builds the cycle from the gateway config (law, processing, script).
    pub fn new(cfg: &GatewayConfig) -> Result<Self, CycleError> {
        let cycle_s = cfg.rsi.cycle.as_secs_f64();
        let source = if cfg.script.is_empty() {
            Source::Law
        } else {
            Source::Script(
                cfg.script
                    .iter()
                    .map(|s| (Nanos::from_ns(s.at.as_nanos() as u64), s.correction))
                    .collect(),
            )
        };
        let processing = &cfg.sensor.processing;
        let learning = if matches!(source, Source::Law) {
            Learning::new(cfg, cycle_s)?
        } else {
            None
        };
        let mut controller = Controller::new(&cfg.control, cycle_s)?;
        // The approach's landing predicts with the expected cell until it is identified.
        controller.set_cell(cfg.cell.t_rob, cfg.cell.t_d, cfg.cell.c_e);
        Ok(Self {
            source,
            cycle_ns: Nanos::from_ns(cfg.rsi.cycle.as_nanos() as u64),
            cycle_s,
            controller,
            processor: WrenchProcessor::new(processing)?,
            tare: TareAccumulator::new(),
            tare_samples: if processing.tare.at_start {
                processing.tare.samples
            } else {
                0
            },
            processing: processing.clone(),
            tared: false,
            tare_fresh: false,
            tare_cycles: 0,
            in_force: [0.0; 6],
            start_pose: None,
            last_index: None,
            law: cfg.control.law,
            max_hold_s: cfg.sensor.max_hold.as_secs_f64(),
            max_hold_ns: Nanos::from_duration(cfg.sensor.max_hold),
            max_force: cfg.control.limits.max_force,
            axis_loads: std::array::from_fn(|k| cfg.control.limits.axis_load(k)),
            tool_frame: cfg.control.frame == crate::control::TaskFrame::Tool,
            unusable_for_s: 0.0,
            last_usable_ns: None,
            stop: None,
            stop_from_earlier_session: false,
            reset_held: 0,
            reset_since_ns: Mono::ZERO,
            reset_used: false,
            learning,
            decided: Decided::default(),
        })
    }

    /// What the online identification has learnt so far (`None`: it does not run,
    /// i.e. neither `control.approach.enabled` nor `control.adaptive`).
    pub fn estimate(&self) -> Option<CellEstimate> {
        self.learning.as_ref().map(|l| l.estimator.estimate())
    }

    /// The law this cycle runs.
    pub fn law(&self) -> LawKind {
        self.law
    }

    /// A new RSI session (a confirmed restart or takeover): time, totals and
    /// law state restart; the tare is kept (the sensor did not move). A
    /// latched stop is **kept** until its condition is gone.
    pub(crate) fn new_session(&mut self) {
        self.tare_fresh = false;
        self.tare_cycles = 0;
        self.stop_from_earlier_session = self.stop.is_some();
        self.unusable_for_s = 0.0;
        self.last_usable_ns = None;
        self.in_force = [0.0; 6];
        self.start_pose = None;
        self.last_index = None;
        self.reset_held = 0;
        self.reset_used = false;
        self.decided = Decided::default();
        self.controller.reset();
        if let Some(l) = &mut self.learning {
            l.estimator.new_session();
        }
    }

    /// Forgets everything, the stop latch included (a new gateway run).
    pub fn reset(&mut self) {
        self.new_session();
        self.stop = None;
        self.stop_from_earlier_session = false;
    }

    /// Whether a successor process could continue this session from a
    /// restart record: the law runs (no script), with Cartesian corrections.
    pub(crate) fn resumable(&self) -> bool {
        matches!(self.source, Source::Law)
    }

    /// The sensor bias taken at RSI start, once tared.
    pub fn bias(&self) -> Option<[f64; 6]> {
        (self.tared && self.tare_samples > 0).then(|| self.processor.bias().to_array())
    }

    /// Continues the session a previous process recorded in `s` (same
    /// config): the correction in force, start pose, bias, latched stop,
    /// robot time and the law's state re-based bumplessly on the next step.
    /// The latch stays latched: only an operator reset or a confirmed new
    /// session clears it.
    pub fn resume(&mut self, s: &restart::Snapshot) {
        self.new_session();
        self.stop = s.stop;
        self.stop_from_earlier_session = false;
        self.in_force = s.correction;
        self.start_pose = s.start_pose;
        self.last_index = Some(s.cycle_index);
        if let Some([fx, fy, fz, tx, ty, tz]) = s.bias {
            let bias = Wrench::from_arrays([fx, fy, fz], [tx, ty, tz]);
            self.tared = self.processor.set_bias(bias).is_ok();
        }
        self.tare_fresh = true;
        self.controller
            .resume(&s.correction, s.in_contact, s.gain, s.setpoint);
        self.decided = Decided {
            setpoint: s.setpoint.unwrap_or_default(),
            in_contact: s.in_contact,
            gain: s.gain,
        };
        // The predecessor's cell becomes this process's prior until it identifies
        // its own (the online identification starts empty).
        if let (Some(l), Some([c_e, t_rob, t_d])) = (&mut self.learning, s.cell)
            && [c_e, t_rob, t_d].iter().all(|v| v.is_finite())
            && c_e > 0.0
            && t_rob >= 0.0
            && t_d >= 0.0
        {
            l.prior.c_e = c_e;
            l.prior.t_rob = t_rob;
            l.prior.t_d = t_d;
            l.told = (c_e, t_rob, t_d);
            self.controller.set_cell(t_rob, t_d, c_e);
        }
    }

    /// The cell the law uses (`[c_E, T_Rob, T_d]`: identified, else the config's)
    /// when the cycle identifies online, for the restart record.
    pub fn cell_in_use(&self) -> Option<[f64; 3]> {
        self.learning
            .as_ref()
            .map(|l| [l.told.0, l.told.1, l.told.2])
    }

    /// The last run-time setpoint from the telegram in effect.
    pub fn external_setpoint(&self) -> Option<f64> {
        self.controller.external_setpoint()
    }

    /// Pose at the first telegram of the session, if RIst is sent.
    pub fn start_pose(&self) -> Option<[f64; 6]> {
        self.start_pose
    }

    /// The latched stop, if any.
    pub fn stop(&self) -> Option<StopReason> {
        self.stop
    }

    /// The largest magnitude a run-time setpoint from the telegram may have.
    pub fn setpoint_bound(&self) -> f64 {
        self.controller.setpoint_bound()
    }

    /// Latches a stop decided after the law (the axis-correction mapping): the law
    /// holds from the next telegram on, as for a force-limit stop.
    pub(crate) fn latch_stop(&mut self, reason: StopReason) {
        if self.stop.is_none() {
            self.stop = Some(reason);
        }
    }

    /// One telegram's worth of control.
    pub fn step(&mut self, now: Mono, state: &RobotState, sensor: &SensorInput) -> CycleOutput {
        if self.start_pose.is_none() {
            self.start_pose = state.actual;
        }
        if self.last_usable_ns.is_none() {
            self.last_usable_ns = Some(now);
        }
        let elapsed_ns = self.cycle_ns.saturating_mul(state.cycle_index);
        let t = elapsed_ns.as_ns() as f64 * 1e-9;
        // dt spans an IPOC gap (the robot moved on for every missed cycle),
        // but never more than DT_CAP_CYCLES: a lost burst or a forged jump
        // cannot make the law integrate a second's worth in one reply.
        let cycles = self.last_index.map_or(1, |l| {
            state.cycle_index.saturating_sub(l).clamp(1, DT_CAP_CYCLES)
        });
        self.last_index = Some(state.cycle_index);
        let dt = cycles as f64 * self.cycle_s;
        // A run-time setpoint outside the law's range is refused whether or
        // not the law runs this cycle (the controller holds the last valid one).
        let bound = self.controller.setpoint_bound();
        let mut out = CycleOutput {
            t,
            enabled: state.enabled != Some(false),
            setpoint_refused: matches!(self.source, Source::Law)
                && self.law != LawKind::None
                && state
                    .setpoint
                    .is_some_and(|v| !crate::control::controller::setpoint_in_range(v, bound)),
            ..CycleOutput::default()
        };
        let absolute = match &self.source {
            Source::Script(steps) => steps
                .iter()
                .take_while(|(at, _)| *at <= elapsed_ns)
                .last()
                .map_or([0.0; 6], |(_, c)| *c),
            Source::Law => self.run_law(now, state, sensor, t, dt, &mut out),
        };
        // Standalone (no endpoint) what is decided is in force; the endpoint
        // commits what its guard let through instead.
        self.in_force = absolute;
        out.absolute = absolute;
        out
    }

    /// The correction in force (absolute): the one a hold repeats and the
    /// reply guard bounds the next step against.
    pub fn in_force(&self) -> [f64; 6] {
        self.in_force
    }

    /// What was actually sent (after the reply guard) becomes the correction in force.
    pub fn commit(&mut self, absolute: [f64; 6]) {
        self.in_force = absolute;
    }

    /// A telegram that must not advance the law (a duplicate or stale IPOC):
    /// the decided correction again, with every limit evaluated on the
    /// sensor's current reading — the force limit, the hold timer in gateway
    /// time — so a stream of such telegrams cannot hide a rising force.
    pub fn hold(&mut self, now: Mono, state: &RobotState, sensor: &SensorInput) -> CycleOutput {
        let mut out = CycleOutput {
            t: self.cycle_ns.saturating_mul(state.cycle_index).as_ns() as f64 * 1e-9,
            enabled: state.enabled != Some(false),
            absolute: self.in_force,
            ..CycleOutput::default()
        };
        if matches!(self.source, Source::Law) && self.law != LawKind::None && self.tared {
            out.setpoint = self.decided.setpoint;
            out.in_contact = self.decided.in_contact;
            out.gain = self.decided.gain;
            let abc = self
                .processing
                .tool_abc(state.actual.map(|p| [p[3], p[4], p[5]]));
            let raw = if sensor.usable { sensor.wrench } else { None };
            let processed = raw.and_then(|w| self.processor.peek(w, abc, self.cycle_s).ok());
            match processed {
                Some(p) => {
                    out.force = p.contact_force;
                    out.force_usable = true;
                    self.last_usable_ns = Some(now);
                    if let Some(r) = self.load_limit(&p, state.actual) {
                        self.stop = Some(r);
                    }
                }
                None => {
                    if self.wall_hold_exceeded(now) {
                        self.stop = Some(StopReason::SensorStale);
                    }
                }
            }
        }
        out.stop = self.stop;
        out
    }

    fn run_law(
        &mut self,
        now: Mono,
        state: &RobotState,
        sensor: &SensorInput,
        t: f64,
        dt: f64,
        out: &mut CycleOutput,
    ) -> [f64; 6] {
        if self.law == LawKind::None {
            return [0.0; 6];
        }
        let abc = self
            .processing
            .tool_abc(state.actual.map(|p| [p[3], p[4], p[5]]));
        let raw = if sensor.usable { sensor.wrench } else { None };
        if state.reset == Some(true) {
            if self.reset_held == 0 {
                self.reset_since_ns = now;
            }
            self.reset_held = self.reset_held.saturating_add(1);
        } else {
            self.reset_held = 0;
            self.reset_used = false;
        }
        // Fires once per press, when held for the telegrams and the time.
        let held_ns = now.saturating_since(self.reset_since_ns).as_ns() as f64;
        let span_ns = f64::from(RESET_HOLD_TELEGRAMS - 1) * self.cycle_s * 1e9;
        let operator_reset =
            !self.reset_used && self.reset_held >= RESET_HOLD_TELEGRAMS && held_ns >= span_ns * 0.9;
        if operator_reset {
            self.reset_used = true;
        }
        if let Some(reason) = self.stop {
            if self.stop_condition_gone(reason, raw, abc, state.actual, operator_reset) {
                self.stop = None;
                self.stop_from_earlier_session = false;
                out.stop_cleared = true;
            } else {
                out.stop = Some(reason);
                return self.in_force;
            }
        }
        if state.enabled == Some(false) {
            // The robot program switched the law off: hold, integrate nothing.
            out.force_usable = false;
            return self.in_force;
        }
        if raw.is_none() && self.note_unusable(now, dt, out) {
            return self.in_force;
        }
        if !self.tared {
            if self.tare_samples == 0 {
                self.tared = true;
            } else {
                if let Some(w) = raw {
                    if self.tare_fresh {
                        self.tare.push_mean(w, sensor.samples.max(1));
                        self.tare_cycles += 1;
                    }
                    self.tare_fresh = true;
                }
                // Enough samples, or enough cycles of them: a device that never
                // advances ft_sequence delivers one "new" sample per cycle.
                if self.tare.count() >= self.tare_samples || self.tare_cycles >= TARE_MAX_CYCLES {
                    if let Some(mean) = self.tare.mean() {
                        self.tared = self.processor.tare(mean, abc).is_ok();
                    }
                }
                if !self.tared {
                    out.taring = true;
                    return self.in_force;
                }
            }
        }
        let processed = raw.and_then(|w| self.processor.process(w, abc, dt).ok());
        let over_limit = processed
            .as_ref()
            .and_then(|p| self.load_limit(p, state.actual));
        let (force, reaction, usable) = match processed {
            Some(p) => (p.contact_force, p.base.to_array(), true),
            None => (0.0, [0.0; 6], false),
        };
        if usable {
            self.unusable_for_s = 0.0;
            self.last_usable_ns = Some(now);
            if let Some(r) = over_limit {
                self.stop = Some(r);
                out.stop = self.stop;
                out.force = force;
                return self.in_force;
            }
        } else if raw.is_some() && self.note_unusable(now, dt, out) {
            return self.in_force;
        }
        let offset = match (state.actual, self.start_pose) {
            (Some(a), Some(s)) => std::array::from_fn(|i| a[i] - s[i]),
            _ => [0.0; 6],
        };
        let control = self.controller.step_at(
            &ControlInput {
                t,
                dt,
                reaction_base: reaction,
                contact_force: force,
                actual_offset: offset,
                force_usable: usable && state.actual.is_some(),
                external_setpoint: state.setpoint,
            },
            &TaskInput {
                actual: state.actual,
                start: self.start_pose,
                selection: state.selection,
                targets: state.targets,
            },
        );
        if let Some(l) = &mut self.learning {
            let command = (0..6).map(|i| control.correction[i] * l.n[i]).sum();
            l.estimator.push(&Sample::along(
                &l.n,
                state.cycle_index,
                &offset,
                command,
                force,
                usable,
            ));
            let p = &l.prior;
            let estimate = l.estimator.estimate();
            out.estimate = Some(estimate);
            let (c_e, t_rob, t_d) = estimate.values_or(p.c_e, p.t_rob, p.t_d);
            if let Some(lag) = estimate.force_lag_cycles {
                self.controller.set_force_lag(lag);
            }
            if (c_e, t_rob, t_d) != l.told {
                self.controller.set_cell(t_rob, t_d, c_e);
                l.told = (c_e, t_rob, t_d);
            }
            if let Some(a) = &mut l.adapter {
                let cell = CellModel {
                    c_e,
                    t_rob,
                    t_d,
                    cycle: p.cycle,
                };
                // Only trusted values (identified, or held) reach the design, and
                // it moves only on a change they are confident of.
                let std = |e: Option<crate::ident::Estimated>| e.map_or(0.0, |e| e.std);
                let u = CellUncertainty {
                    c_e: std(estimate.stiffness),
                    t_rob: std(estimate.time_constant),
                    t_d: std(estimate.dead_time),
                };
                let g = a.update_within(&cell, &u, dt);
                self.controller.set_contact_gain(g, force);
            }
        }
        out.force = force;
        out.reaction_base = reaction;
        out.force_usable = usable;
        out.setpoint = control.setpoint;
        out.in_contact = control.in_contact;
        out.saturated = control.saturated;
        out.gain = control.gain;
        out.task_refused = control.task_refused;
        self.decided = Decided {
            setpoint: control.setpoint,
            in_contact: control.in_contact,
            gain: control.gain,
        };
        out.law_ran = usable && state.actual.is_some();
        out.dt = dt;
        control.correction
    }

    /// Whether a latched stop may be cleared now: only in a new session (or
    /// on the operator's reset, held for [`RESET_HOLD_TELEGRAMS`]), and only when the sensor reads a usable
    /// force that is below the limit.
    fn stop_condition_gone(
        &self,
        reason: StopReason,
        raw: Option<Wrench>,
        abc: [f64; 3],
        actual: Option<[f64; 6]>,
        operator_reset: bool,
    ) -> bool {
        if !(self.stop_from_earlier_session || operator_reset) {
            return false;
        }
        if reason.is_kinematic() {
            // The mapping starts again from the new start pose; it stops again
            // before any reply that would pass the limit.
            return true;
        }
        let Some(p) = raw.and_then(|w| self.processor.peek(w, abc, self.cycle_s).ok()) else {
            return false;
        };
        match reason {
            StopReason::SensorStale => true,
            StopReason::ForceLimit | StopReason::AxisLimit { .. } => {
                self.load_limit(&p, actual).is_none()
            }
            _ => true,
        }
    }

    /// `control.limits.max_force` against the magnitude of the processed
    /// reaction force, not only its pressing component along n: a lateral
    /// load or a pull (a sign error in the mounting, a tool caught) is as
    /// much over the limit as a press.
    fn over_force_limit(&self, p: &crate::ft::processing::Processed) -> bool {
        let [fx, fy, fz, ..] = p.base.to_array();
        self.max_force > 0.0 && (fx * fx + fy * fy + fz * fz).sqrt() > self.max_force
    }

    /// Every load limit on this reading: `max_force` (the magnitude), then
    /// each axis's own (`control.limits.per_axis`: |force along| or |torque
    /// about| the task-frame axis; in the tool frame at `actual`'s A B C — a
    /// telegram without `RIst` leaves only the magnitude to check).
    fn load_limit(
        &self,
        p: &crate::ft::processing::Processed,
        actual: Option<[f64; 6]>,
    ) -> Option<StopReason> {
        if self.over_force_limit(p) {
            return Some(StopReason::ForceLimit);
        }
        if self.axis_loads.iter().all(Option::is_none) {
            return None;
        }
        let w = p.base.to_array();
        let (mut f, mut t) = (
            nalgebra::Vector3::new(w[0], w[1], w[2]),
            nalgebra::Vector3::new(w[3], w[4], w[5]),
        );
        if self.tool_frame {
            let a = actual?;
            let r = crate::kin::pose::rotation_from_abc(a[3], a[4], a[5]);
            f = r.inverse_transform_vector(&f);
            t = r.inverse_transform_vector(&t);
        }
        // A B C turn about Z Y X.
        let load = [f.x, f.y, f.z, t.z, t.y, t.x];
        (0u8..6).find_map(|k| {
            let limit = self.axis_loads[usize::from(k)]?;
            (load[usize::from(k)].abs() > limit).then_some(StopReason::AxisLimit { axis: k })
        })
    }

    /// Counts time without usable force; `true` once it exceeds `max_hold`
    /// in robot time or in gateway time (the stop is latched and reported).
    fn note_unusable(&mut self, now: Mono, dt: f64, out: &mut CycleOutput) -> bool {
        self.unusable_for_s += dt;
        if self.unusable_for_s > self.max_hold_s || self.wall_hold_exceeded(now) {
            self.stop = Some(StopReason::SensorStale);
            out.stop = self.stop;
            return true;
        }
        false
    }

    fn wall_hold_exceeded(&self, now: Mono) -> bool {
        self.last_usable_ns
            .is_some_and(|t| now.saturating_since(t) > self.max_hold_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn cfg(text: &str) -> GatewayConfig {
        GatewayConfig::parse(text, "t", Path::new("."), &[]).unwrap()
    }

    #[test]
    fn zero_law_sends_zero() {
        let mut c = Cycle::new(&cfg("")).unwrap();
        assert_eq!(
            c.step(Mono::from_ns(5), &RobotState::default(), &SensorInput::NONE)
                .absolute,
            [0.0; 6]
        );
    }

    #[test]
    fn damping_presses_along_n_and_holds_on_stale_force() {
        let text = "[control]\nlaw = \"damping\"\n[sensor.processing.tare]\nat_start = false\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let pose = [500.0, 0.0, 800.0, 0.0, 0.0, 0.0];
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some(pose),
            ..RobotState::default()
        };
        let free = SensorInput {
            wrench: Some(Wrench::ZERO),
            samples: 10,
            usable: true,
        };
        let mut last = 0.0;
        for k in 0..10 {
            let out = c.step(Mono::from_ns(0), &st(k), &free);
            // Default n = [0,0,-1]: moving towards the surface is −Z.
            assert!(out.absolute[2] <= last);
            last = out.absolute[2];
        }
        assert!(last < 0.0);
        let stale = SensorInput {
            usable: false,
            ..free
        };
        let held = c.step(Mono::from_ns(0), &st(10), &stale);
        assert_eq!(held.absolute[2], last);
        assert!(!held.force_usable);
    }

    #[test]
    fn a_stale_sensor_stops_rsi_after_max_hold_and_a_force_limit_stops_at_once() {
        let text = "[control]\nlaw = \"damping\"\n[control.limits]\nmax_force = 100.0\n[sensor]\nmax_hold = \"100ms\"\n[sensor.processing.tare]\nat_start = false\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            ..RobotState::default()
        };
        let free = SensorInput {
            wrench: Some(Wrench::ZERO),
            samples: 10,
            usable: true,
        };
        let stale = SensorInput {
            usable: false,
            ..free
        };
        assert_eq!(c.step(Mono::from_ns(0), &st(0), &free).stop, None);
        // 100 ms at 12 ms: the 9th unusable cycle is beyond the hold.
        let mut stopped_at = None;
        for k in 1..20 {
            if c.step(Mono::from_ns(0), &st(k), &stale).stop.is_some() {
                stopped_at = Some(k);
                break;
            }
        }
        assert_eq!(stopped_at, Some(9));
        // Latched even when the sensor comes back.
        assert_eq!(
            c.step(Mono::from_ns(0), &st(21), &free).stop,
            Some(StopReason::SensorStale)
        );
        c.new_session();
        // A new session with the sensor back clears the stop.
        assert_eq!(c.step(Mono::from_ns(0), &st(0), &free).stop, None);
        // Pressing above 100 N: stop now. Default mounting: sensor Fz = +F.
        let hard = SensorInput {
            wrench: Some(Wrench::from([0.0, 0.0, 150.0, 0.0, 0.0, 0.0])),
            ..free
        };
        assert_eq!(
            c.step(Mono::from_ns(0), &st(1), &hard).stop,
            Some(StopReason::ForceLimit)
        );
    }

    #[test]
    fn the_operator_reset_clears_a_stop_only_when_held_for_three_telegrams() {
        let text = "[control]\nlaw = \"damping\"\n[control.limits]\nmax_force = 100.0\n[sensor.processing.tare]\nat_start = false\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        const CYCLE: u64 = 12_000_000; // ns
        let st = |k, reset| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            reset: Some(reset),
            ..RobotState::default()
        };
        let at = |fz| SensorInput {
            wrench: Some(Wrench::from([0.0, 0.0, fz, 0.0, 0.0, 0.0])),
            samples: 10,
            usable: true,
        };
        assert_eq!(
            c.step(Mono::from_ns(0), &st(0, false), &at(150.0)).stop,
            Some(StopReason::ForceLimit)
        );
        // Force back below the limit; one telegram with the reset set (a
        // forged datagram) and then none: still stopped.
        let stopped = |c: &mut Cycle, k: u64, reset| {
            c.step(Mono::from_ns(k * CYCLE), &st(k, reset), &at(10.0))
                .stop
        };
        assert!(stopped(&mut c, 1, true).is_some());
        assert!(stopped(&mut c, 2, false).is_some());
        assert!(stopped(&mut c, 3, true).is_some());
        assert!(stopped(&mut c, 4, true).is_some());
        assert!(stopped(&mut c, 5, false).is_some());
        // Three telegrams with the reset within a millisecond (a forged
        // burst): not held long enough.
        for k in 0..3u64 {
            assert!(
                c.step(
                    Mono::from_ns(5 * CYCLE + k * 300_000),
                    &st(5, true),
                    &at(10.0)
                )
                .stop
                .is_some()
            );
        }
        assert!(stopped(&mut c, 5, false).is_some());
        // Held for three telegrams, two cycles: cleared.
        assert!(stopped(&mut c, 6, true).is_some());
        assert!(stopped(&mut c, 7, true).is_some());
        assert_eq!(stopped(&mut c, 8, true), None);
        // Held on, it does not clear the next stop by itself.
        assert_eq!(
            c.step(Mono::from_ns(9 * CYCLE), &st(9, true), &at(150.0))
                .stop,
            Some(StopReason::ForceLimit)
        );
        assert!(stopped(&mut c, 10, true).is_some());
        assert!(stopped(&mut c, 11, true).is_some());
    }

    #[test]
    fn the_force_limit_catches_lateral_loads_and_pulls_not_only_presses() {
        // Review finding: Fx = 2147 N or Fz = -2147 N never tripped max_force.
        let text = "[control]\nlaw = \"damping\"\n[control.limits]\nmax_force = 100.0\n[sensor.processing.tare]\nat_start = false\n";
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            ..RobotState::default()
        };
        for (what, w) in [
            ("lateral", [150.0, 0.0, 0.0]),
            ("pull", [0.0, 0.0, -150.0]),
            ("press", [0.0, 0.0, 150.0]),
            ("oblique", [60.0, 60.0, 60.0]),
        ] {
            let mut c = Cycle::new(&cfg(text)).unwrap();
            let input = SensorInput {
                wrench: Some(Wrench::from([w[0], w[1], w[2], 0.0, 0.0, 0.0])),
                samples: 10,
                usable: true,
            };
            assert_eq!(
                c.step(Mono::from_ns(0), &st(0), &input).stop,
                Some(StopReason::ForceLimit),
                "{what}"
            );
        }
        // 99 N in any direction is below the limit.
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let input = SensorInput {
            wrench: Some(Wrench::from([70.0, 0.0, 70.0, 0.0, 0.0, 0.0])),
            samples: 10,
            usable: true,
        };
        assert_eq!(c.step(Mono::from_ns(0), &st(0), &input).stop, None);
    }

    #[test]
    fn a_per_axis_load_limit_stops_naming_its_axis_in_the_task_frame() {
        // Issue 18: per-axis mode in the tool frame, Z pressed, B turned by the
        // torque law; Z may take 80 N along the tool's axis, B 2 N·m; the
        // scalar max_force (the magnitude, 500 N) still holds.
        let text = "[control]\nlaw = \"damping\"\nframe = \"tool\"\naxes = [false, false, true, false, true, false]\n[control.per_axis.B.torque]\nd = 0.1\n[control.limits]\nmax_force = 500.0\nmax_rotation = 15.0\n[control.limits.per_axis.Z]\nmax_force = 80.0\nmax_rate = 20.0\n[control.limits.per_axis.B]\nmax_torque = 2.0\n[sensor.processing]\norientation = \"robot\"\n[sensor.processing.tare]\nat_start = false\n";
        // Tool pointing down, tilted 30° about base Y: sensor frame = tool frame.
        let pose = [500.0, 0.0, 800.0, 0.0, 30.0, 180.0];
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some(pose),
            ..RobotState::default()
        };
        let at = |w: [f64; 6]| SensorInput {
            wrench: Some(Wrench::from(w)),
            samples: 10,
            usable: true,
        };
        // 70 N along the tool's Z (the sensor reads the reaction, −z): no stop.
        let mut c = Cycle::new(&cfg(text)).unwrap();
        assert_eq!(
            c.step(
                Mono::from_ns(0),
                &st(0),
                &at([0.0, 0.0, -70.0, 0.0, 0.0, 0.0])
            )
            .stop,
            None
        );
        // 90 N along it: the Z limit, by name.
        let out = c.step(
            Mono::from_ns(0),
            &st(1),
            &at([0.0, 0.0, -90.0, 0.0, 0.0, 0.0]),
        );
        assert_eq!(out.stop, Some(StopReason::AxisLimit { axis: 2 }));
        let stop = out.stop.unwrap();
        assert_eq!(stop.code(), 7);
        assert!(
            stop.message().contains("along Z") && stop.message().contains("per_axis.Z.max_force")
        );
        // 90 N across the tool's axis is no Z load: only the magnitude counts there.
        let mut c = Cycle::new(&cfg(text)).unwrap();
        assert_eq!(
            c.step(
                Mono::from_ns(0),
                &st(0),
                &at([90.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            )
            .stop,
            None
        );
        // 2.5 N·m about the tool's Y: B's limit.
        let out = c.step(
            Mono::from_ns(0),
            &st(1),
            &at([0.0, 0.0, 0.0, 0.0, 2.5, 0.0]),
        );
        assert_eq!(out.stop, Some(StopReason::AxisLimit { axis: 4 }));
        assert!(out.stop.unwrap().message().contains("about B"));
        // The scalar magnitude limit keeps working alongside: 600 N across.
        let mut c = Cycle::new(&cfg(text)).unwrap();
        assert_eq!(
            c.step(
                Mono::from_ns(0),
                &st(0),
                &at([600.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            )
            .stop,
            Some(StopReason::ForceLimit)
        );
        // A held (duplicate) telegram evaluates the per-axis limits too.
        let mut c = Cycle::new(&cfg(text)).unwrap();
        assert_eq!(c.step(Mono::from_ns(0), &st(0), &at([0.0; 6])).stop, None);
        assert_eq!(
            c.hold(
                Mono::from_ns(0),
                &st(0),
                &at([0.0, 0.0, -90.0, 0.0, 0.0, 0.0])
            )
            .stop,
            Some(StopReason::AxisLimit { axis: 2 })
        );
        // Z's own correction speed (20 mm/s, tighter than max_rate): free
        // space moves 10·5/5 = 10 mm/s → within; the per-axis rate caps a faster law.
        let fast = text.replace("max_rate = 20.0", "max_rate = 5.0");
        let mut c = Cycle::new(&cfg(&fast)).unwrap();
        let a = c.step(Mono::from_ns(0), &st(0), &at([0.0; 6])).absolute;
        let moved = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        assert!((moved - 5.0 * 0.012).abs() < 1e-12, "{moved}");
    }

    #[test]
    fn a_run_time_setpoint_beyond_the_law_s_limits_is_ignored() {
        // Review finding: Tech.C11 = 1e308 (mm/s) was taken as Ẋ_d.
        let text = "[control]\nlaw = \"damping\"\n[control.limits]\nmax_rate = 50.0\n[sensor.processing.tare]\nat_start = false\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let st = |k, v| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            setpoint: Some(v),
            ..RobotState::default()
        };
        let free = SensorInput {
            wrench: Some(Wrench::ZERO),
            samples: 10,
            usable: true,
        };
        assert_eq!(c.step(Mono::from_ns(0), &st(0, 20.0), &free).setpoint, 20.0);
        for bad in [1e308, -1e20, 50.5] {
            assert_eq!(
                c.step(Mono::from_ns(0), &st(1, bad), &free).setpoint,
                20.0,
                "{bad}"
            );
        }
        assert_eq!(
            c.step(Mono::from_ns(0), &st(2, -50.0), &free).setpoint,
            -50.0
        );
    }

    #[test]
    fn tare_ends_after_ten_cycles_when_samples_trickle_in() {
        // One "new" sample per cycle (a device that never advances ft_sequence).
        let text = "[control]\nlaw = \"damping\"\n[sensor.processing.tare]\nsamples = 100\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let input = SensorInput {
            wrench: Some(Wrench::ZERO),
            samples: 0,
            usable: true,
        };
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            ..RobotState::default()
        };
        let taring: Vec<bool> = (0..13)
            .map(|k| c.step(Mono::from_ns(0), &st(k), &input).taring)
            .collect();
        // First reading left out, then ten cycles of readings.
        assert_eq!(taring.iter().filter(|t| **t).count(), 10, "{taring:?}");
        assert!(!taring[12]);
    }

    #[test]
    fn tare_runs_before_the_law() {
        let text = "[control]\nlaw = \"damping\"\n[sensor.processing.tare]\nsamples = 20\nat_start = true\n";
        let mut c = Cycle::new(&cfg(text)).unwrap();
        let offset = Wrench::from([0.0, 0.0, 7.0, 0.0, 0.0, 0.0]);
        let input = SensorInput {
            wrench: Some(offset),
            samples: 10,
            usable: true,
        };
        let st = |k| RobotState {
            cycle_index: k,
            actual: Some([0.0; 6]),
            ..RobotState::default()
        };
        // The session's first reading is left out; two more of 10 samples finish it.
        assert!(c.step(Mono::from_ns(0), &st(0), &input).taring);
        assert!(c.step(Mono::from_ns(0), &st(1), &input).taring);
        let out = c.step(Mono::from_ns(0), &st(2), &input);
        assert!(!out.taring);
        // The 7 N offset is tared away: free space reads 0 N.
        assert!(out.force.abs() < 1e-9, "{}", out.force);
    }
}
