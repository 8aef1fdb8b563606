//! The JSON messages of a recording, built on the recorder thread from the
//! cycle's fixed-size records (never on the cycle thread).
//!
//! Every message has a `header.stamp` (the acquisition time, as the MCAP
//! `log_time`) so Foxglove can order custom messages by "Header stamp". A
//! number that is not finite is left out rather than written as `null`
//! (the schemas declare plain `"number"`s, which is what Foxglove's plot
//! panel expects); an object with a non-finite component is left out whole.

use serde::{Deserialize, Serialize};

use crate::config::CorrectionMode;
use crate::control::{ControlConfig, LawKind};
use crate::cycle::StopReason;
use crate::cycle::event::{EventLevel, GatewayEvent};
use crate::cycle::record::{CycleRecord, ReplyKind};
use crate::ft::SampleRecord;
use crate::ft::client::RecordFate;
use crate::time::UnixNs;

/// `{sec, nsec}` as Foxglove's `time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds since the Unix epoch.
    pub sec: u32,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl Time {
    /// From a Unix-epoch instant (saturating in 2106).
    pub(crate) fn from_unix(t: UnixNs) -> Self {
        let ns = t.as_ns();
        Self {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `header {stamp, frame_id}`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The frame the values are in.
    #[serde(default)]
    pub frame_id: String,
}

/// A Cartesian pose X Y Z (mm) A B C (deg), KUKA's order: the kinematics' own type.
pub use crate::kin::pose::Pose;

/// Axis angles A1..A6, deg.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Axes {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub a5: f64,
    pub a6: f64,
}

impl Axes {
    fn from(v: [f64; 6]) -> Option<Self> {
        let [a1, a2, a3, a4, a5, a6] = v;
        v.iter().all(|c| c.is_finite()).then_some(Self {
            a1,
            a2,
            a3,
            a4,
            a5,
            a6,
        })
    }
}

/// `{x, y, z}`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    fn from(x: f64, y: f64, z: f64) -> Option<Self> {
        (x.is_finite() && y.is_finite() && z.is_finite()).then_some(Self { x, y, z })
    }
}

/// Force N and torque N·m.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchValue {
    /// N.
    pub force: Vector3,
    /// N·m.
    pub torque: Vector3,
}

fn fin(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// `/rsi/state`: what the robot reported in one answered telegram.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RsiState {
    /// Receive time; frame of the poses.
    pub header: Header,
    /// Sessions started so far in the gateway process (1 for the first).
    pub session: u64,
    /// The telegram's IPOC.
    pub ipoc: u64,
    /// Controller cycles since the session's first telegram (from the IPOC, gaps included).
    pub cycle_index: u64,
    /// Robot time since the session's first telegram, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// `RIst`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actual: Option<Pose>,
    /// `RSol`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub programmed: Option<Pose>,
    /// `AIPos`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes_actual: Option<Axes>,
    /// `ASPos`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes_programmed: Option<Axes>,
    /// `Delay D`: the controller's late-packet count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub delay: Option<f64>,
    /// Run-time setpoint from the configured Tech field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setpoint: Option<f64>,
    /// Law switch from the configured Tech field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Stop reset from the configured Tech field.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reset: Option<bool>,
}

/// `/rsi/correction`: the reply that went out.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RsiCorrection {
    /// Receive time of the telegram answered.
    pub header: Header,
    /// Session counter.
    pub session: u64,
    /// The IPOC echoed.
    pub ipoc: u64,
    /// `absolute` or `relative`.
    pub mode: String,
    /// `law`, `duplicate`, `stale` or `provisional`.
    pub reply: String,
    /// The correction element's values on the wire (in `mode`), mm / deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correction: Option<Pose>,
    /// Total correction from the session's start pose, mm / deg.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absolute: Option<Pose>,
    /// RECEIVE `Stop` = 1.
    pub stop: bool,
    /// The `EStr` text sent.
    pub estr: String,
    /// Why the stop (`sensor_stale`, `force_limit`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_reason: Option<String>,
    /// The reply left (false: the OS refused it).
    pub sent: bool,
    /// The status for the robot program (`[rsi.status]`); absent in older recordings.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<RsiStatus>,
}

/// `/rsi/correction.status`: what `[rsi.status]` tells the robot program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RsiStatus {
    /// In contact.
    pub in_contact: bool,
    /// Force within tolerance of the target.
    pub in_tolerance: bool,
    /// The force law is in charge.
    pub law_active: bool,
    /// Stop reason code (0: none).
    pub stop_code: u8,
}

/// One identified parameter of `/control/state.identification`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct IdentifiedValue {
    /// `identified`, `held` or `not identified`.
    pub status: String,
    /// The value (absent: not identified).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// One standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub std: Option<f64>,
    /// Held: the robot time (s of the session) the data last supported it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_since: Option<f64>,
}

impl IdentifiedValue {
    /// From the estimator's value.
    pub fn of(e: Option<crate::ident::Estimated>) -> Self {
        let e = e.filter(|e| e.value.is_finite());
        Self {
            status: crate::ident::status(e).to_string(),
            value: e.map(|e| e.value),
            std: e.and_then(|e| fin(e.std)),
            held_since: e.and_then(|e| e.held_since).and_then(fin),
        }
    }

    /// Back to the estimator's form (`None`: not identified).
    pub fn estimated(&self) -> Option<crate::ident::Estimated> {
        Some(crate::ident::Estimated {
            value: self.value?,
            std: self.std.unwrap_or(f64::INFINITY),
            held_since: self.held_since,
        })
    }
}

/// `/control/state.identification`: the online identification of the cell after
/// this cycle, as `demo` prints it and the adaptive gain uses it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Identification {
    /// `T_Rob`, s.
    pub t_rob: IdentifiedValue,
    /// `T_d`, s.
    pub t_d: IdentifiedValue,
    /// `c_E`, N/mm.
    pub c_e: IdentifiedValue,
}

impl Identification {
    /// From the cycle's estimate.
    pub fn of(e: &crate::ident::CellEstimate) -> Self {
        Self {
            t_rob: IdentifiedValue::of(e.time_constant),
            t_d: IdentifiedValue::of(e.dead_time),
            c_e: IdentifiedValue::of(e.stiffness),
        }
    }
}

/// `/control/state`: what the law saw and decided.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ControlState {
    /// Receive time of the telegram.
    pub header: Header,
    /// Session counter.
    pub session: u64,
    /// The IPOC.
    pub ipoc: u64,
    /// The law configured.
    pub law: String,
    /// `free` or `contact`.
    pub mode: String,
    /// In contact (the law's gain switching).
    pub contact: bool,
    /// Robot time since the session's first telegram, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<f64>,
    /// Time step the law integrated, s (0: it did not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt: Option<f64>,
    /// Setpoint in effect (X_d mm, Ẋ_d mm/s or F_d N by law).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub setpoint: Option<f64>,
    /// The force the law drives to, N, where the law defines one from its
    /// setpoint (damping d·Ẋ_d, explicit P/I F_d).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_force: Option<f64>,
    /// Pressing force F along n, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub force: Option<f64>,
    /// `target_force − force`, N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<f64>,
    /// Total correction along n, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correction: Option<f64>,
    /// Tool position along n from the session's first pose (RIst), mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<f64>,
    /// Name of the gain in use (`d_contact`, `kp`, …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain_name: Option<String>,
    /// Its value (in the config's unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
    /// Processed reaction wrench in the base frame (after bias, frames, filter).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reaction: Option<WrenchValue>,
    /// The force was usable this cycle.
    pub usable: bool,
    /// Sensor samples behind this cycle's force.
    pub samples: u32,
    /// A correction limit clipped the output.
    pub saturated: bool,
    /// Still collecting the start-up tare.
    pub taring: bool,
    /// The online identification after this cycle (absent: it does not run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identification: Option<Identification>,
    /// The law ran this cycle.
    pub law_ran: bool,
    /// The law is switched on.
    pub enabled: bool,
    /// Why the gateway asks the controller to stop RSI (latched).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_reason: Option<String>,
    /// A latched stop was cleared this cycle.
    pub stop_cleared: bool,
}

/// Records the recorder could not take (its rings were full), so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Dropped {
    /// Cycle records.
    pub cycles: u64,
    /// Sensor samples (as far as the recorder was told).
    pub samples: u64,
    /// Events.
    pub events: u64,
}

impl Dropped {
    /// All of them.
    pub fn total(&self) -> u64 {
        self.cycles
            .saturating_add(self.samples)
            .saturating_add(self.events)
    }
}

/// `/gateway/timing`: receive → send of one reply.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Receive time of the telegram.
    pub header: Header,
    /// Session counter.
    pub session: u64,
    /// The IPOC.
    pub ipoc: u64,
    /// Receive → send, ns (0 if the reply could not be sent).
    pub turnaround_ns: u64,
    /// Later than `rsi.late_after`.
    pub late: bool,
    /// The reply left.
    pub sent: bool,
    /// How it was answered.
    pub reply: String,
    /// The recorder's drop counters at this point (cumulative).
    #[serde(default)]
    pub recorder_dropped: Dropped,
}

/// `/ft/wrench`: one decoded RDT record.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    /// Arrival time; `sensor` frame.
    pub header: Header,
    /// Calibrated force, N, sensor frame (before the software tare).
    pub force: Vector3,
    /// Calibrated torque, N·m, sensor frame.
    pub torque: Vector3,
    /// Position in the current request's stream.
    pub rdt_sequence: u32,
    /// The sensor's internal sample number.
    pub ft_sequence: u32,
    /// Raw status word.
    pub status: u32,
    /// `accepted`, `duplicate`, `out_of_order` or `suspect`.
    pub fate: String,
    /// A value the cycle may use.
    pub usable: bool,
}

/// `/gateway/log`: `foxglove.Log`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Log {
    /// When it happened.
    pub timestamp: Time,
    /// 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL.
    pub level: u8,
    /// The text.
    pub message: String,
    /// `forcegate.<event kind>`, `forcegate.recorder` or, for a control-plane
    /// warning, `forcegate.<module>`.
    pub name: String,
    /// Source file of a control-plane warning (empty otherwise).
    #[serde(default)]
    pub file: String,
    /// Its source line (0 otherwise).
    #[serde(default)]
    pub line: u32,
}

/// `foxglove.Log` levels.
pub fn log_level(level: EventLevel) -> u8 {
    match level {
        EventLevel::Info => 2,
        EventLevel::Warn => 3,
        EventLevel::Error => 4,
    }
}

fn reply_name(r: ReplyKind) -> &'static str {
    match r {
        ReplyKind::Law => "law",
        ReplyKind::Duplicate => "duplicate",
        ReplyKind::Stale => "stale",
        ReplyKind::Provisional => "provisional",
    }
}

/// The stable name of a stop reason.
pub(crate) fn stop_name(r: StopReason) -> &'static str {
    r.name()
}

fn fate_name(f: RecordFate) -> &'static str {
    match f {
        RecordFate::Accepted => "accepted",
        RecordFate::Duplicate => "duplicate",
        RecordFate::OutOfOrder => "out_of_order",
        RecordFate::Suspect => "suspect",
    }
}

/// What the message builder needs to know about the law.
#[derive(Debug, Clone, PartialEq)]
pub struct LawInfo {
    /// The control section.
    pub control: ControlConfig,
}

impl LawInfo {
    /// The gain the law uses in this contact state: its name and value.
    pub fn gain(&self, contact: bool) -> Option<(&'static str, f64)> {
        let c = &self.control;
        let pick = |base: (&'static str, f64),
                    free: Option<(&'static str, f64)>,
                    touch: Option<(&'static str, f64)>| {
            if contact { touch } else { free }.unwrap_or(base)
        };
        match c.law {
            LawKind::None => None,
            LawKind::Stiffness => Some(("c", c.stiffness.c)),
            LawKind::Impedance => Some(("d", c.impedance.d)),
            LawKind::Damping => Some(pick(
                ("d", c.damping.d),
                c.damping.d_free.map(|v| ("d_free", v)),
                c.damping.d_contact.map(|v| ("d_contact", v)),
            )),
            LawKind::ExplicitP => Some(pick(
                ("kp", c.explicit_p.kp),
                c.explicit_p.kp_free.map(|v| ("kp_free", v)),
                c.explicit_p.kp_contact.map(|v| ("kp_contact", v)),
            )),
            LawKind::ExplicitI => Some(pick(
                ("ki", c.explicit_i.ki),
                c.explicit_i.ki_free.map(|v| ("ki_free", v)),
                c.explicit_i.ki_contact.map(|v| ("ki_contact", v)),
            )),
        }
    }
}

/// Builds the messages of one session; keeps the session's first pose for
/// `position`.
#[derive(Debug, Clone)]
pub struct MessageBuilder {
    law: LawInfo,
    direction: [f64; 3],
    start_pose: Option<(u64, [f64; 6])>,
}

impl MessageBuilder {
    /// A builder for a law.
    pub fn new(control: &ControlConfig) -> Self {
        let n = control.contact_direction;
        let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let direction = if norm.is_finite() && norm > 0.0 {
            [n[0] / norm, n[1] / norm, n[2] / norm]
        } else {
            [0.0, 0.0, -1.0]
        };
        Self {
            law: LawInfo {
                control: control.clone(),
            },
            direction,
            start_pose: None,
        }
    }

    fn along(&self, v: &[f64; 6]) -> f64 {
        let n = self.direction;
        v[0] * n[0] + v[1] * n[1] + v[2] * n[2]
    }

    /// The four per-telegram messages of `r`, stamped `stamp`.
    pub fn cycle(
        &mut self,
        r: &CycleRecord,
        stamp: UnixNs,
        dropped: Dropped,
    ) -> (RsiState, RsiCorrection, ControlState, Timing) {
        let s = &r.state;
        let o = &r.output;
        let header = |frame: &str| Header {
            stamp: Time::from_unix(stamp),
            frame_id: frame.to_string(),
        };
        if let Some(p) = s.actual
            && self
                .start_pose
                .is_none_or(|(session, _)| session != r.session)
        {
            self.start_pose = Some((r.session, p));
        }
        let position = match (s.actual, self.start_pose) {
            (Some(p), Some((_, p0))) => {
                let d = [p[0] - p0[0], p[1] - p0[1], p[2] - p0[2], 0.0, 0.0, 0.0];
                fin(self.along(&d))
            }
            _ => None,
        };
        let reply = reply_name(r.reply).to_string();
        let stop_reason = o.stop.map(|x| stop_name(x).to_string());
        let state = RsiState {
            header: header("base"),
            session: r.session,
            ipoc: s.ipoc,
            cycle_index: s.cycle_index,
            t: fin(o.t),
            actual: s.actual.and_then(Pose::from_array),
            programmed: s.programmed.and_then(Pose::from_array),
            axes_actual: s.axes_actual.and_then(Axes::from),
            axes_programmed: s.axes_programmed.and_then(Axes::from),
            delay: s.delay.and_then(fin),
            setpoint: s.setpoint.and_then(fin),
            enabled: s.enabled,
            reset: s.reset,
        };
        let correction = RsiCorrection {
            header: header("base"),
            session: r.session,
            ipoc: s.ipoc,
            mode: match r.mode {
                CorrectionMode::Absolute => "absolute",
                CorrectionMode::Relative => "relative",
            }
            .to_string(),
            reply: reply.clone(),
            correction: Pose::from_array(o.correction),
            absolute: Pose::from_array(o.absolute),
            stop: o.stop.is_some(),
            estr: o.stop.map_or("forcegate", |x| x.message()).to_string(),
            stop_reason: stop_reason.clone(),
            sent: r.sent,
            status: Some(RsiStatus {
                in_contact: r.status.in_contact,
                in_tolerance: r.status.in_tolerance,
                law_active: r.status.law_active,
                stop_code: r.status.stop_code,
            }),
        };
        let target = self.law.control.target_force(o.setpoint);
        let force = fin(o.force);
        let gain = self.law.gain(o.in_contact);
        let rb = o.reaction_base;
        let reaction = Vector3::from(rb[0], rb[1], rb[2])
            .zip(Vector3::from(rb[3], rb[4], rb[5]))
            .map(|(force, torque)| WrenchValue { force, torque });
        let control = ControlState {
            header: header("base"),
            session: r.session,
            ipoc: s.ipoc,
            law: r.law.name().to_string(),
            mode: if o.in_contact { "contact" } else { "free" }.to_string(),
            contact: o.in_contact,
            t: fin(o.t),
            dt: fin(o.dt),
            setpoint: fin(o.setpoint),
            target_force: target,
            force,
            error: target.zip(force).and_then(|(t, f)| fin(t - f)),
            correction: fin(self.along(&o.absolute)),
            position,
            gain_name: gain.map(|g| g.0.to_string()),
            gain: gain.and_then(|g| fin(g.1)),
            reaction,
            usable: o.force_usable,
            samples: r.samples,
            saturated: o.saturated,
            taring: o.taring,
            identification: o.estimate.as_ref().map(Identification::of),
            law_ran: o.law_ran,
            enabled: o.enabled,
            stop_reason,
            stop_cleared: o.stop_cleared,
        };
        let timing = Timing {
            header: header(""),
            session: r.session,
            ipoc: s.ipoc,
            turnaround_ns: r.turnaround_ns.as_ns(),
            late: r.late,
            sent: r.sent,
            reply,
            recorder_dropped: dropped,
        };
        (state, correction, control, timing)
    }
}

/// `/ft/wrench` of one sample, stamped `stamp`.
pub fn wrench(s: &SampleRecord, stamp: UnixNs) -> WrenchStamped {
    let f = s.wrench.force;
    let t = s.wrench.torque;
    WrenchStamped {
        header: Header {
            stamp: Time::from_unix(stamp),
            frame_id: "sensor".into(),
        },
        force: Vector3::from(f.x, f.y, f.z).unwrap_or_default(),
        torque: Vector3::from(t.x, t.y, t.z).unwrap_or_default(),
        rdt_sequence: s.rdt_sequence,
        ft_sequence: s.ft_sequence,
        status: s.status,
        fate: fate_name(s.fate).into(),
        usable: s.usable,
    }
}

/// `/gateway/log` of one gateway event, stamped `stamp`.
pub(crate) fn event_log(e: &GatewayEvent, stamp: UnixNs) -> Log {
    Log {
        timestamp: Time::from_unix(stamp),
        level: log_level(e.kind.level()),
        message: e.kind.to_string(),
        name: format!("forcegate.{}", e.kind.name()),
        file: String::new(),
        line: 0,
    }
}

/// `/gateway/log` of a control-plane warning or error (`forcegate.<module>`,
/// e.g. `forcegate.gateway.sensor`), with its source location.
pub fn control_log(l: &crate::record::control_log::ControlLog) -> Log {
    let module = l.target.strip_prefix("forcegate::").unwrap_or(&l.target);
    Log {
        timestamp: Time::from_unix(l.unix_ns),
        level: l.level,
        message: l.message.clone(),
        name: format!("forcegate.{}", module.replace("::", ".")),
        file: l.file.clone(),
        line: l.line,
    }
}

/// `/gateway/log` of the recorder's own notes (rotation, drops, failure).
pub(crate) fn recorder_log(level: u8, message: String, stamp: UnixNs) -> Log {
    Log {
        timestamp: Time::from_unix(stamp),
        level,
        message,
        name: "forcegate.recorder".into(),
        file: String::new(),
        line: 0,
    }
}
