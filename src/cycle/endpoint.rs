//! One controller's protocol work, independent of the transport (sans-IO,
//! quinn-style): datagrams with their source address and `now` in, replies
//! with their destination out. The same endpoint answers real sockets in
//! `serve` and the mock controller in lockstep runs.
//!
//! Transport policy lives here, once: who may talk ([`admission`]), which
//! telegram of a backlog is answered, the session's IPOC rules
//! ([`Session`]), the bounded step of every reply ([`ReplyGuard`]). A
//! transport offers everything it drained from its socket with
//! [`RsiEndpoint::offer`] — each telegram is parsed exactly once — then asks
//! for the one reply with [`RsiEndpoint::answer`] (one datagram: [`RsiEndpoint::handle`]):
//! a [`Reply`] value, which borrows the endpoint until [`Reply::sent`] or
//! [`Reply::failed`] consumes it. Sensor reading, restart record, cycle record
//! and events go through [`CycleIo`], in the endpoint's order. Buffers are
//! built once; the steady state allocates nothing.
//!
//! [`admission`]: crate::cycle::admission

use std::collections::VecDeque;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};

use crate::config::{CorrectionMode, GatewayConfig};
use crate::cycle::admission::{Admission, AdmissionConfig, Progress, Source};
use crate::cycle::axis::AxisMapper;
use crate::cycle::event::{EventKind, GatewayEvent};
use crate::cycle::guard::ReplyGuard;
use crate::cycle::record::{CycleRecord, ReplyKind, ReplyStatus};
use crate::cycle::restart::{FailStopReason, Snapshot, Startup};
use crate::cycle::{Cycle, CycleError, CycleOutput, RobotState, SensorInput, StopReason};
use crate::kin::Robot;
use crate::rsi::config::RsiConfig;
use crate::rsi::correction::{self, CorrectionKind};
use crate::rsi::layout::Layout;
use crate::rsi::session::{Session, SessionStats, SessionTiming, Verdict};
use crate::rsi::telegram::{
    MAX_IPOC_DIGITS, MAX_TELEGRAM_LEN, Telegram, TelegramEncoder, TelegramError, TelegramParser,
};
use crate::time::{Mono, Nanos};

const AXES: [&str; 6] = ["X", "Y", "Z", "A", "B", "C"];
const JOINTS: [&str; 6] = ["A1", "A2", "A3", "A4", "A5", "A6"];

/// `EStr` while nothing is wrong.
const IDLE_MESSAGE: &str = "forcegate";

/// Events kept for the control plane between two polls; more are counted as dropped.
const EVENT_QUEUE: usize = 256;

/// A session whose controller has been silent this long is not running
/// (the controller stopped RSI).
pub const SESSION_IDLE_NS: Nanos = Nanos::from_millis(250);

/// The one simulated controller's address of tests and benchmarks (`sim::lockstep` uses `sim::link`'s).
pub const SIMULATED_CONTROLLER: SocketAddr =
    SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), 49_152);

/// What happened to one datagram handled on its own ([`RsiEndpoint::exchange`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Handled {
    /// The law's reply is in the output buffer.
    Reply,
    /// A duplicate or stale IPOC: answered with the correction already
    /// decided (the law did not run, the limits were evaluated).
    Repeated(Verdict),
    /// A candidate for a new session: answered with a zero correction.
    Provisional,
    /// Not answered: a stranger, a suspect IPOC, or an unconfirmed restart.
    Ignored,
    /// Rejected (does not parse, or far too large); nothing to send.
    Invalid,
}

impl Handled {
    /// Whether a reply was made.
    pub fn replied(&self) -> bool {
        matches!(
            self,
            Handled::Reply | Handled::Repeated(_) | Handled::Provisional
        )
    }
}

impl From<ReplyKind> for Handled {
    fn from(kind: ReplyKind) -> Self {
        match kind {
            ReplyKind::Law => Handled::Reply,
            ReplyKind::Duplicate => Handled::Repeated(Verdict::Duplicate),
            ReplyKind::Stale => Handled::Repeated(Verdict::Stale),
            ReplyKind::Provisional => Handled::Provisional,
        }
    }
}

/// Why a datagram handled on its own ([`RsiEndpoint::handle`]) gets no reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Silent {
    /// From an address that may not talk now.
    Stranger,
    /// Too large, or not a valid telegram.
    Invalid,
    /// Valid but not answered (suspect IPOC, unconfirmed restart, fail-stop).
    Ignored,
}

impl From<Silent> for Handled {
    fn from(s: Silent) -> Self {
        match s {
            Silent::Stranger | Silent::Ignored => Handled::Ignored,
            Silent::Invalid => Handled::Invalid,
        }
    }
}

/// The transport side of one reply, called by the endpoint in this order:
/// [`sensor`](Self::sensor) (only when a reply is made),
/// [`session_started`](Self::session_started), [`persist`](Self::persist)
/// (before the reply leaves), then, once the send's outcome is reported,
/// [`record`](Self::record) and the queued [`event`](Self::event)s. `serve`
/// implements it once for UDP and TCP (`gateway::cycle_thread::cycle_io`), lockstep once
/// (`sim::lockstep`). Nothing here may allocate, block or log.
pub trait CycleIo {
    /// The sensor's latest contribution for the reply made at `now` from
    /// `pending` (`None`: a provisional zero reply, no law runs).
    fn sensor(&mut self, now: Mono, pending: Option<&Pending>) -> SensorInput;
    /// A new session begins with this reply: the sensor stream should be restarted.
    fn session_started(&mut self) {}
    /// The boot identity restart-state records carry; `None`: no record is kept.
    fn state_boot(&self) -> Option<u64> {
        None
    }
    /// This reply's restart-state record, before the reply leaves (one step
    /// ahead if the process dies before the send: the successor's hold absorbs it).
    fn persist(&mut self, _snapshot: &Snapshot) {}
    /// The reply's cycle record, with its send outcome.
    fn record(&mut self, _record: &CycleRecord) {}
    /// One event, in order (also those of telegrams that got no reply).
    fn event(&mut self, _event: GatewayEvent) {}
}

/// The telegram a reply is computed from, as the sensor side may need it: a
/// wrench computed from the robot's own pose in the same cycle (`serve
/// --virtual-environment`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pending {
    /// The telegram's robot state (`RIst` …).
    pub state: RobotState,
    /// The session's start pose the correction is measured from (`None`: the
    /// session has none yet, so this telegram's `RIst` becomes it).
    pub start_pose: Option<[f64; 6]>,
}

/// A fixed sensor reading; records and events are dropped.
impl CycleIo for SensorInput {
    fn sensor(&mut self, _now: Mono, _pending: Option<&Pending>) -> SensorInput {
        *self
    }
}

/// Tools and tests: a fixed reading, and every event collected.
impl CycleIo for (SensorInput, Vec<GatewayEvent>) {
    fn sensor(&mut self, _now: Mono, _pending: Option<&Pending>) -> SensorInput {
        self.0
    }
    fn event(&mut self, event: GatewayEvent) {
        self.1.push(event);
    }
}

/// The reply to a batch: send [`bytes`](Self::bytes) to [`to`](Self::to),
/// then [`sent`](Self::sent) or [`failed`](Self::failed) consume it (dropped,
/// it counts as not sent); until then the endpoint is borrowed:
///
/// ```
/// # use forcegate::cycle::{SensorInput, endpoint::RsiEndpoint};
/// # use forcegate::time::Mono;
/// fn serve(e: &mut RsiEndpoint, io: &mut SensorInput) {
///     if let Some(reply) = e.answer(Mono::ZERO, io) {
///         reply.sent(Mono::from_ns(1));
///     }
///     let _ = e.answer(Mono::from_ns(2), io);
/// }
/// ```
/// ```compile_fail,E0499
/// # use forcegate::cycle::{SensorInput, endpoint::RsiEndpoint};
/// # use forcegate::time::Mono;
/// fn twice(e: &mut RsiEndpoint, io: &mut SensorInput) {
///     let first = e.answer(Mono::ZERO, io); // still out: no second answer, no offer
///     let _ = e.answer(Mono::ZERO, io);
///     drop(first);
/// }
/// ```
/// ```compile_fail,E0382
/// # use forcegate::cycle::{SensorInput, endpoint::RsiEndpoint};
/// # use forcegate::time::Mono;
/// fn two_outcomes(e: &mut RsiEndpoint, io: &mut SensorInput) {
///     let reply = e.answer(Mono::ZERO, io).unwrap();
///     reply.sent(Mono::from_ns(1));
///     reply.failed(); // the outcome consumed it
/// }
/// ```
#[must_use = "send `bytes()` to `to()`, then report the outcome with `sent` or `failed`"]
pub struct Reply<'a, I: CycleIo + ?Sized> {
    endpoint: &'a mut RsiEndpoint,
    io: &'a mut I,
    to: SocketAddr,
    kind: ReplyKind,
    done: bool,
}

impl<I: CycleIo + ?Sized> Reply<'_, I> {
    /// Where to send it (the answered telegram's source; over TCP its connection).
    pub fn to(&self) -> SocketAddr {
        self.to
    }

    /// The encoded telegram.
    pub fn bytes(&self) -> &[u8] {
        &self.endpoint.out
    }

    /// How the telegram is answered.
    pub fn kind(&self) -> ReplyKind {
        self.kind
    }

    /// The reply left at `now` (monotonic): turnaround, record, events.
    pub fn sent(mut self, now: Mono) {
        self.done = true;
        self.endpoint.finish(Some(now), self.io);
    }

    /// The OS refused the reply (never fatal): counted, the record marked unsent.
    pub fn failed(mut self) {
        self.done = true;
        self.endpoint.finish(None, self.io);
    }
}

impl<I: CycleIo + ?Sized> Drop for Reply<'_, I> {
    fn drop(&mut self) {
        if !self.done {
            self.endpoint.finish(None, self.io);
        }
    }
}

/// What [`RsiEndpoint::offer`] made of one datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offered {
    /// From an address that may not talk now; dropped unparsed.
    Stranger,
    /// Too large for this layout, or not a valid telegram.
    Invalid,
    /// Valid but not answered (suspect IPOC, unconfirmed restart).
    Ignored,
    /// Valid and a candidate for this batch's reply.
    Answerable,
}

/// Counters beyond the session's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct EndpointStats {
    /// Datagrams / documents that were not valid telegrams (oversize included).
    pub invalid: u64,
    /// Of those, far larger than any telegram of the layout (dropped unparsed).
    pub oversize: u64,
    /// Datagrams from addresses that may not talk now.
    pub strangers: u64,
    /// Telegrams of session candidates, answered with a zero correction.
    pub provisional: u64,
    /// Replies whose correction the reply guard clipped.
    pub step_limited: u64,
    /// Telegrams whose run-time setpoint (`control.setpoint_source`) was
    /// outside the law's range or not finite: refused, the last valid one held.
    pub setpoints_refused: u64,
    /// Per-axis mode: telegrams whose selection (`control.selection_source`)
    /// or a target (`control.target_sources`) was refused (hostile): the
    /// selection and targets in effect held.
    pub tasks_refused: u64,
    /// Replies the OS refused to send (unreachable peer, port 0, …).
    pub send_errors: u64,
    /// Events dropped because the control plane did not poll in time.
    pub events_dropped: u64,
    /// Telegrams left unanswered in fail-stop (a session this process did
    /// not see begin and could not resume).
    pub fail_stop: u64,
    /// Sessions continued from a predecessor's state record.
    pub resumed: u64,
}

/// Where the endpoint stands with respect to sessions it did not see begin.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Lifecycle {
    /// Every session was seen from its first telegram (or resumed).
    Normal,
    /// Resumed from a state record: the recorded controller's next telegram
    /// must continue the run, anything else is fail-stop.
    Resuming { peer: SocketAddr, tcp: bool },
    /// Fail-stop: nothing is answered until no allowed source has sent for
    /// the restart gap.
    Blind {
        reason: FailStopReason,
        last_heard_ns: Mono,
        announced: bool,
    },
}

/// Why an endpoint cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum EndpointError {
    /// The RECEIVE list has no usable correction element (`RKorr`, `AK`).
    #[error("{origin}")]
    Correction {
        /// Ethernet config file.
        origin: String,
        /// What was found and what is supported.
        #[source]
        source: crate::rsi::correction::CorrectionError,
    },
    /// Axis corrections need the robot's axis angles in the SEND list.
    #[error(
        "{origin}: axis corrections ({element}) need DEF_ASPos or DEF_AIPos in SEND (the start axes they are added to)"
    )]
    NoAxes {
        /// Ethernet config file.
        origin: String,
        /// The correction element.
        element: String,
    },
    /// `[robot]` is invalid (axis corrections need the kinematics).
    #[error("[robot]")]
    Robot(#[source] crate::kin::KinError),
    /// The law or the sensor processing cannot be built.
    #[error(transparent)]
    Cycle(#[from] CycleError),
    /// `control.setpoint_source` / `enable_source` / `reset_source` names a
    /// field the SEND list does not declare.
    #[error("{origin}: {key} {field:?} is not in the SEND list")]
    NoField {
        /// Ethernet config file.
        origin: String,
        /// The config key.
        key: &'static str,
        /// The configured field.
        field: String,
    },
    /// `rsi.status.*` names a field the RECEIVE list does not declare.
    #[error("{origin}: {key} {field:?} is not in the RECEIVE list")]
    NoReceiveField {
        /// Ethernet config file.
        origin: String,
        /// The config key.
        key: &'static str,
        /// The configured field.
        field: String,
    },
}

/// `[rsi.status]`: where each status goes in the reply, and what it needs.
#[derive(Debug, Clone)]
struct StatusSlots {
    /// in contact, in tolerance, law active, stop code.
    slots: [Option<usize>; 4],
    tolerance: f64,
    control: crate::control::ControlConfig,
    scripted: bool,
    /// What the last advancing reply told (a repeat tells it again).
    last: ReplyStatus,
}

impl StatusSlots {
    /// The status of a reply: `advanced` (the law decided this reply) or a repeat
    /// of the last one, with the stop of this reply.
    fn status(
        &mut self,
        advanced: bool,
        output: &CycleOutput,
        stop: Option<StopReason>,
    ) -> ReplyStatus {
        let mut st = if advanced {
            let law_active = !self.scripted && output.law_ran && stop.is_none();
            let in_tolerance = law_active
                && output.force_usable
                && self
                    .control
                    .target_force(output.setpoint)
                    .is_some_and(|f| (output.force - f).abs() <= self.tolerance);
            ReplyStatus {
                in_contact: !self.scripted && output.in_contact,
                in_tolerance,
                law_active,
                stop_code: 0,
            }
        } else {
            self.last
        };
        st.stop_code = stop.map_or(0, StopReason::code);
        if stop.is_some() {
            st.law_active = false;
            st.in_tolerance = false;
        }
        if advanced {
            self.last = st;
        }
        st
    }

    /// Writes `st` into the reply's values (allocation-free).
    fn write(&self, st: ReplyStatus, values: &mut [f64]) {
        let v = [
            f64::from(u8::from(st.in_contact)),
            f64::from(u8::from(st.in_tolerance)),
            f64::from(u8::from(st.law_active)),
            f64::from(st.stop_code),
        ];
        for (slot, x) in self.slots.iter().zip(v) {
            if let Some(cell) = slot.and_then(|s| values.get_mut(s)) {
                *cell = x;
            }
        }
    }
}

/// The keys of `control.target_sources.<axis>` (errors name them).
const TARGET_SOURCE_KEYS: [&str; 6] = [
    "control.target_sources.X",
    "control.target_sources.Y",
    "control.target_sources.Z",
    "control.target_sources.A",
    "control.target_sources.B",
    "control.target_sources.C",
];

/// Where the values the cycle needs sit in a parsed telegram.
#[derive(Debug, Clone)]
struct Fields {
    rist: [Option<usize>; 6],
    rsol: [Option<usize>; 6],
    aipos: [Option<usize>; 6],
    aspos: [Option<usize>; 6],
    delay: Option<usize>,
    setpoint: Option<usize>,
    enable: Option<usize>,
    reset: Option<usize>,
    selection: Option<usize>,
    targets: [Option<usize>; 6],
}

impl Fields {
    /// The robot state in `t` (the cycle index is filled in by the session).
    fn read(&self, t: &Telegram<'_>) -> RobotState {
        let six = |slots: &[Option<usize>; 6]| -> Option<[f64; 6]> {
            let mut v = [0.0; 6];
            for (i, s) in slots.iter().enumerate() {
                v[i] = t.value((*s)?)?;
            }
            Some(v)
        };
        let flag = |slot: Option<usize>| slot.and_then(|s| t.value(s)).map(|v| v >= 0.5);
        RobotState {
            ipoc: t.ipoc(),
            actual: six(&self.rist),
            programmed: six(&self.rsol),
            axes_actual: six(&self.aipos),
            axes_programmed: six(&self.aspos),
            delay: self.delay.and_then(|s| t.value(s)),
            setpoint: self.setpoint.and_then(|s| t.value(s)),
            enabled: flag(self.enable),
            reset: flag(self.reset),
            selection: self.selection.and_then(|s| t.value(s)),
            targets: self.targets.map(|slot| slot.and_then(|s| t.value(s))),
            cycle_index: 0,
        }
    }
}

/// The IPOC digits exactly as received, for the byte-for-byte echo.
#[derive(Debug, Clone, Copy)]
struct IpocText {
    bytes: [u8; MAX_IPOC_DIGITS],
    len: usize,
}

impl IpocText {
    fn of(text: &[u8]) -> Self {
        let mut bytes = [0u8; MAX_IPOC_DIGITS];
        let len = text.len().min(MAX_IPOC_DIGITS);
        if let (Some(dst), Some(src)) = (bytes.get_mut(..len), text.get(..len)) {
            dst.copy_from_slice(src);
        }
        Self { bytes, len }
    }

    fn as_bytes(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or_default()
    }
}

/// How the batch's chosen telegram is answered.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Plan {
    /// Run the law (first or fresh telegram of the session).
    Advance,
    /// The decided correction again (duplicate, stale), limits evaluated.
    Repeat(Verdict),
    /// Zero correction for a session candidate.
    Provisional,
}

impl Plan {
    fn rank(self) -> u8 {
        match self {
            Plan::Advance => 3,
            Plan::Repeat(_) => 2,
            Plan::Provisional => 1,
        }
    }
}

/// The telegram of the current batch that will be answered.
#[derive(Debug, Clone, Copy)]
struct Chosen {
    from: SocketAddr,
    rx_ns: Mono,
    reply: Plan,
    state: RobotState,
    ipoc: IpocText,
    ipoc_only: bool,
    epoch: u64,
}

/// The protocol endpoint for one controller.
pub struct RsiEndpoint {
    parser: TelegramParser,
    encoder: TelegramEncoder,
    fields: Fields,
    timing: SessionTiming,
    session: Session,
    admission: Admission,
    cycle: Cycle,
    guard: ReplyGuard,
    values: Vec<f64>,
    /// The encoded reply ([`Reply::bytes`]).
    out: Vec<u8>,
    estr: Option<usize>,
    stop_slot: Option<usize>,
    stop_sent: Option<StopReason>,
    status: StatusSlots,
    corr: [usize; 6],
    /// Axis corrections: the Cartesian correction mapped through the kinematics.
    axis: Option<AxisMapper>,
    mode: CorrectionMode,
    max_len: usize,
    stats: EndpointStats,
    last_error: Option<TelegramError>,
    last_output: CycleOutput,
    last_state: RobotState,
    cycle_index: u64,
    /// Counts sessions; a chosen telegram of an older session is not answered.
    epoch: u64,
    chosen: Option<Chosen>,
    batch_answerable: u64,
    new_session: bool,
    events: VecDeque<GatewayEvent>,
    usable_was: Option<bool>,
    unusable_since_ns: Mono,
    enabled_was: bool,
    /// The previous law telegram's setpoint was refused.
    setpoint_refused_was: bool,
    /// The previous law telegram's task (selection, targets) was refused.
    task_refused_was: bool,
    law: crate::control::LawKind,
    record: Option<CycleRecord>,
    lifecycle: Lifecycle,
    /// Identifies the config in state records (a foreign record never resumes).
    config_hash: u64,
    tcp: bool,
    /// The last reply was one a successor may continue from.
    snapshot_ready: bool,
}

/// A hash of what a resumed session must share with the one recorded: the
/// effective config (less the listen address and the state file's path,
/// which name the same socket in other words), the controller XML's layout
/// and forcegate's version.
fn config_hash(rsi: &RsiConfig, cfg: &GatewayConfig) -> u64 {
    let mut same = cfg.clone();
    same.rsi.listen = None;
    same.rsi.state_file = None;
    let json = serde_json::to_vec(&same).unwrap_or_default();
    let layout = format!(
        "{} {:?} {} {:?} {:?}",
        env!("CARGO_PKG_VERSION"),
        rsi.protocol,
        rsi.sentype,
        rsi.send,
        rsi.receive
    );
    let a = crc32fast::hash(&json);
    let mut h = crc32fast::Hasher::new_with_initial(a);
    h.update(layout.as_bytes());
    (u64::from(a) << 32) | u64::from(h.finalize())
}

/// The largest datagram a controller with this SEND layout can plausibly
/// send: every value written at full precision, generous whitespace and a few
/// unknown elements. Anything larger is dropped before parsing.
fn max_telegram_len(layout: &Layout) -> usize {
    let fields: usize = layout
        .fields()
        .map(|f| f.element.len() + f.attr.map_or(0, str::len) + 48)
        .sum();
    let elements: usize = layout.elements().map(|e| 2 * e.name.len() + 16).sum();
    (4 * (fields + elements + 256) + 2048).min(MAX_TELEGRAM_LEN)
}

impl RsiEndpoint {
    /// Builds the endpoint from the controller's Ethernet config and ours.
    pub fn new(rsi: &RsiConfig, cfg: &GatewayConfig) -> Result<Self, EndpointError> {
        let send = rsi.send_layout();
        let recv = rsi.receive_layout();
        let correction =
            correction::resolve(&recv, &cfg.rsi.correction_element).map_err(|source| {
                EndpointError::Correction {
                    origin: rsi.origin.clone(),
                    source,
                }
            })?;
        let corr = correction.slots;
        let field =
            |key: &'static str, f: &Option<String>| -> Result<Option<usize>, EndpointError> {
                let Some(f) = f else { return Ok(None) };
                send.slot_named(f)
                    .map(Some)
                    .ok_or_else(|| EndpointError::NoField {
                        origin: rsi.origin.clone(),
                        key,
                        field: f.clone(),
                    })
            };
        let mut status_slots = [None; 4];
        for (slot, (key, f)) in status_slots.iter_mut().zip(cfg.rsi.status.fields()) {
            let Some(f) = f else { continue };
            *slot = Some(
                recv.slot_named(f)
                    .ok_or_else(|| EndpointError::NoReceiveField {
                        origin: rsi.origin.clone(),
                        key,
                        field: f.to_string(),
                    })?,
            );
        }
        let status = StatusSlots {
            slots: status_slots,
            tolerance: cfg.rsi.status.tolerance,
            control: cfg.control.clone(),
            scripted: !cfg.script.is_empty(),
            last: ReplyStatus::default(),
        };
        let fields = Fields {
            rist: std::array::from_fn(|i| send.slot("RIst", Some(AXES[i]))),
            rsol: std::array::from_fn(|i| send.slot("RSol", Some(AXES[i]))),
            aipos: std::array::from_fn(|i| send.slot("AIPos", Some(JOINTS[i]))),
            aspos: std::array::from_fn(|i| send.slot("ASPos", Some(JOINTS[i]))),
            delay: send.slot("Delay", Some("D")),
            setpoint: field("control.setpoint_source", &cfg.control.setpoint_source)?,
            enable: field("control.enable_source", &cfg.control.enable_source)?,
            reset: field("control.reset_source", &cfg.control.reset_source)?,
            selection: field("control.selection_source", &cfg.control.selection_source)?,
            targets: {
                let mut t = [None; 6];
                for (k, slot) in t.iter_mut().enumerate() {
                    let name = crate::control::config::AXIS_NAMES[k];
                    let f = cfg.control.target_sources.get(name).cloned();
                    *slot = field(TARGET_SOURCE_KEYS[k], &f)?;
                }
                t
            },
        };
        let axis = match correction.kind {
            CorrectionKind::Cartesian => None,
            CorrectionKind::Axis => {
                let complete = |slots: &[Option<usize>; 6]| slots.iter().all(Option::is_some);
                if !(complete(&fields.aspos) || complete(&fields.aipos)) {
                    return Err(EndpointError::NoAxes {
                        origin: rsi.origin.clone(),
                        element: correction.element.clone(),
                    });
                }
                let robot = Robot::new(&cfg.robot).map_err(EndpointError::Robot)?;
                Some(AxisMapper::new(
                    robot,
                    cfg.rsi.correction,
                    cfg.rsi.cycle.as_secs_f64(),
                ))
            }
        };
        let mut encoder =
            TelegramEncoder::new(recv.clone(), "Sen", "Type", &rsi.sentype, cfg.rsi.decimals);
        let estr = recv.slot("EStr", None);
        if let Some(slot) = estr {
            encoder.set_text(slot, IDLE_MESSAGE);
        }
        let cycle_ns = Nanos::from_duration(cfg.rsi.cycle).max(Nanos::from_ns(1));
        let mut timing =
            SessionTiming::for_cycle(cycle_ns, Nanos::from_duration(cfg.rsi.late_after));
        timing.restart_gap_ns = cycle_ns.saturating_mul(u64::from(cfg.rsi.restart_gap_cycles));
        timing.clock_check = cfg.rsi.clock_check;
        let reconnect_same_ip = rsi.protocol == crate::rsi::config::Protocol::Tcp;
        let admission = Admission::new(AdmissionConfig {
            allow: cfg.rsi.allow.clone(),
            peer_timeout_ns: cycle_ns.saturating_mul(u64::from(cfg.rsi.peer_timeout_cycles)),
            confirmations: cfg.rsi.confirmations,
            prior_step: timing.prior_step(),
            reconnect_same_ip,
        });
        let max_len = max_telegram_len(&send);
        Ok(Self {
            parser: TelegramParser::new(send, "Rob"),
            values: vec![0.0; recv.slots()],
            out: Vec::with_capacity(MAX_TELEGRAM_LEN),
            encoder,
            fields,
            session: Session::new(timing),
            timing,
            admission,
            cycle: Cycle::new(cfg)?,
            guard: ReplyGuard::new(&cfg.control.limits, cfg.rsi.cycle.as_secs_f64()),
            estr,
            stop_slot: recv.slot("Stop", None),
            stop_sent: None,
            status,
            corr,
            axis,
            mode: cfg.rsi.correction,
            max_len,
            stats: EndpointStats::default(),
            last_error: None,
            last_output: CycleOutput::default(),
            last_state: RobotState::default(),
            cycle_index: 0,
            epoch: 0,
            chosen: None,
            batch_answerable: 0,
            new_session: false,
            events: VecDeque::with_capacity(EVENT_QUEUE),
            usable_was: None,
            unusable_since_ns: Mono::ZERO,
            enabled_was: true,
            setpoint_refused_was: false,
            task_refused_was: false,
            law: cfg.control.law,
            record: None,
            lifecycle: Lifecycle::Normal,
            config_hash: config_hash(rsi, cfg),
            tcp: reconnect_same_ip,
            snapshot_ready: false,
        })
    }

    /// How this process starts, decided from its predecessor's state record
    /// (`cycle::restart::judge`); call once, before the first offer. Without
    /// a call the endpoint starts normally (lockstep runs, tests).
    pub fn start(&mut self, now: Mono, startup: Startup) {
        match startup {
            Startup::Normal => self.lifecycle = Lifecycle::Normal,
            Startup::FailStop(reason) => self.fail_stop(now, reason),
            Startup::Resume(s) if s.config_hash != self.config_hash => {
                self.fail_stop(now, FailStopReason::OtherConfig);
            }
            Startup::Resume(s) => self.resume(&s),
        }
    }

    /// Why the endpoint is fail-stop, if it is.
    pub(crate) fn fail_stop_reason(&self) -> Option<FailStopReason> {
        match self.lifecycle {
            Lifecycle::Blind { reason, .. } => Some(reason),
            _ => None,
        }
    }

    /// Whether fail-stop holds at `now`: telegrams are left unanswered
    /// until no allowed source has sent for the restart gap.
    pub(crate) fn fail_stop_active(&self, now: Mono) -> bool {
        matches!(self.lifecycle, Lifecycle::Blind { last_heard_ns, .. }
            if now.saturating_since(last_heard_ns) < self.timing.restart_gap_ns)
    }

    /// The hash state records carry for this config.
    pub fn config_hash(&self) -> u64 {
        self.config_hash
    }

    /// Ties state records to the socket `listen` names (a record of a
    /// gateway on another port, sharing a state file by mistake, is foreign).
    /// Call before [`start`](Self::start).
    pub(crate) fn bind_listen(&mut self, listen: SocketAddr) {
        let mut h = crc32fast::Hasher::new_with_initial(self.config_hash as u32);
        h.update(listen.to_string().as_bytes());
        self.config_hash = (self.config_hash & !0xffff_ffff) | u64::from(h.finalize());
    }

    fn resume(&mut self, s: &Snapshot) {
        if self.axis.is_some() || !self.cycle.resumable() || self.mode != CorrectionMode::Absolute {
            // Relative corrections: while unanswered, a robot with HOLDON
            // re-applies the last increment every cycle, so what it applies
            // after an outage is not what the record says. Axis corrections and
            // scripts: not resumed either.
            self.fail_stop(s.last_rx_ns, FailStopReason::NotResumable);
            return;
        }
        if !self.guard.admits(&s.correction) {
            // Beyond what this config could ever have sent: not its record.
            self.fail_stop(s.last_rx_ns, FailStopReason::Corrupt);
            return;
        }
        self.admission.resume(s.last_rx_ns, s.peer);
        self.session = Session::resumed(self.timing, s.last_ipoc, s.step, s.last_rx_ns);
        self.cycle.resume(s);
        self.cycle_index = s.cycle_index;
        self.epoch = self.epoch.wrapping_add(1);
        self.last_output = CycleOutput {
            correction: s.correction,
            absolute: s.correction,
            stop: s.stop,
            in_contact: s.in_contact,
            gain: s.gain,
            ..CycleOutput::default()
        };
        self.lifecycle = Lifecycle::Resuming {
            peer: s.peer,
            tcp: s.tcp,
        };
    }

    /// Answers nothing until the controller has been silent for the restart gap.
    fn fail_stop(&mut self, now: Mono, reason: FailStopReason) {
        if self.admission.peer().is_some() {
            let carried = self.session.stats();
            self.session = Session::new(self.timing);
            self.session.carry(carried);
            self.admission.forget();
            self.cycle.new_session();
        }
        self.lifecycle = Lifecycle::Blind {
            reason,
            last_heard_ns: now,
            announced: false,
        };
    }

    /// What a successor process needs to continue this session from the last
    /// reply, for the state record; `None` when there is nothing to continue
    /// (no session, a provisional reply, fail-stop, axis corrections or a
    /// scripted correction). Plain values: no allocation.
    pub fn snapshot(&self, now: Mono, boot_id: u64) -> Option<Snapshot> {
        // Written in every mode: a successor must know a session was running
        // even where it will not resume it (relative and axis corrections,
        // refused in `resume`), so that its start is fail-stop, not normal.
        if !self.snapshot_ready || self.lifecycle != Lifecycle::Normal {
            return None;
        }
        Some(Snapshot {
            config_hash: self.config_hash,
            boot_id,
            written_ns: now,
            last_rx_ns: self.session.last_rx_ns(),
            peer: self.admission.peer()?,
            tcp: self.tcp,
            last_ipoc: self.session.last_ipoc()?,
            step: self.session.step(),
            cycle_index: self.cycle_index,
            correction: self.cycle.in_force(),
            start_pose: self.cycle.start_pose(),
            bias: self.cycle.bias(),
            stop: self.cycle.stop(),
            in_contact: self.last_output.in_contact,
            gain: self.last_output.gain,
            setpoint: self.cycle.external_setpoint(),
            cell: self.cycle.cell_in_use(),
        })
    }

    /// Fail-stop's gate on an allowed datagram: `true` while it must not be
    /// answered (or even parsed).
    fn blind(&mut self, now: Mono) -> bool {
        let Lifecycle::Blind {
            reason,
            last_heard_ns,
            announced,
        } = self.lifecycle
        else {
            return false;
        };
        if now.saturating_since(last_heard_ns) >= self.timing.restart_gap_ns {
            self.lifecycle = Lifecycle::Normal;
            self.event(now, EventKind::FailStopEnded);
            return false;
        }
        if !announced {
            self.event(now, EventKind::FailStop { reason });
        }
        self.lifecycle = Lifecycle::Blind {
            reason,
            last_heard_ns: now,
            announced: true,
        };
        self.stats.fail_stop += 1;
        true
    }

    /// Offers one received datagram (UDP) or framed document (TCP) from
    /// `from`, received at `now`. Admission, the size bound and the parse
    /// happen here, once; the session's bookkeeping follows every valid
    /// telegram; the best candidate of the batch is kept for [`answer`](Self::answer).
    pub fn offer(&mut self, now: Mono, from: SocketAddr, bytes: &[u8]) -> Offered {
        let source = self.admission.source(now, from);
        if source == Source::Stranger
            && matches!(self.lifecycle, Lifecycle::Resuming { .. })
            && self.admission.allows(from)
        {
            // An allowed source other than the recorded controller speaks
            // first: the recorded session cannot be continued (fail-stop, not
            // a silent drop that would leave the robot guessing).
            self.fail_stop(now, FailStopReason::NotContinued);
            let _ = self.blind(now);
            return Offered::Ignored;
        }
        if source == Source::Stranger {
            self.stats.strangers += 1;
            self.event(now, EventKind::Stranger { from });
            return Offered::Stranger;
        }
        if self.blind(now) {
            return Offered::Ignored;
        }
        if bytes.len() > self.max_len {
            self.stats.invalid += 1;
            self.stats.oversize += 1;
            self.event(
                now,
                EventKind::Oversize {
                    from,
                    len: bytes.len(),
                },
            );
            return Offered::Invalid;
        }
        let (state, ipoc, ipoc_only) = match self.parser.parse(bytes) {
            Ok(t) => (
                self.fields.read(&t),
                IpocText::of(t.ipoc_text()),
                t.is_ipoc_only(),
            ),
            Err(error) => {
                self.stats.invalid += 1;
                self.last_error = Some(error);
                self.event(now, EventKind::Invalid { from, error });
                return Offered::Invalid;
            }
        };
        let source = match self.lifecycle {
            Lifecycle::Resuming { peer, tcp } => {
                let reconnected = tcp
                    && from != peer
                    && crate::cycle::admission::same_ip(from.ip(), peer.ip())
                    && matches!(
                        self.session.classify(now, state.ipoc),
                        Verdict::Fresh { .. }
                    );
                if reconnected {
                    // The controller reconnected to the restarted gateway and
                    // its telegram continues the recorded run: the new
                    // connection carries the session.
                    self.admission.rebind(from);
                    self.lifecycle = Lifecycle::Resuming { peer: from, tcp };
                    Source::Peer
                } else if source != Source::Peer || ipoc_only {
                    // Anyone else first, or the recorded peer beginning a new
                    // RSI run (its first telegram carries only the IPOC): the
                    // recorded session cannot be continued.
                    self.fail_stop(now, FailStopReason::NotContinued);
                    let _ = self.blind(now);
                    return Offered::Ignored;
                } else {
                    source
                }
            }
            _ => source,
        };
        let reply = match source {
            Source::Peer => self.peer_telegram(now, from, state.ipoc),
            _ => self.newcomer_telegram(now, from, state.ipoc),
        };
        let Some(reply) = reply else {
            return Offered::Ignored;
        };
        self.batch_answerable += 1;
        let state = RobotState {
            cycle_index: self.cycle_index,
            ..state
        };
        let better = self.chosen.is_none_or(|c| {
            c.epoch != self.epoch
                || reply.rank() > c.reply.rank()
                || (reply.rank() == c.reply.rank() && state.ipoc >= c.state.ipoc)
        });
        if better {
            self.chosen = Some(Chosen {
                from,
                rx_ns: now,
                reply,
                state,
                ipoc,
                ipoc_only,
                epoch: self.epoch,
            });
        }
        Offered::Answerable
    }

    /// A valid telegram of the session's peer: how it is to be answered, if at all.
    fn peer_telegram(&mut self, now: Mono, from: SocketAddr, ipoc: u64) -> Option<Plan> {
        let last_ipoc = self.session.last_ipoc().unwrap_or(0);
        let verdict = self.session.on_telegram(now, ipoc);
        if let Lifecycle::Resuming { .. } = self.lifecycle {
            match verdict {
                Verdict::Fresh { missed } => {
                    self.lifecycle = Lifecycle::Normal;
                    self.stats.resumed += 1;
                    self.event(
                        now,
                        EventKind::Resumed {
                            peer: from,
                            ipoc,
                            missed,
                        },
                    );
                }
                _ => {
                    self.fail_stop(now, FailStopReason::NotContinued);
                    let _ = self.blind(now);
                    return None;
                }
            }
        }
        match verdict {
            Verdict::First => {
                self.admission.peer_continued(now);
                self.cycle_index = 0;
                Some(Plan::Advance)
            }
            Verdict::Fresh { missed } => {
                self.admission.peer_continued(now);
                self.cycle_index = self.cycle_index.saturating_add(missed + 1);
                if missed > 0 {
                    self.event(now, EventKind::Gap { ipoc, missed });
                }
                Some(Plan::Advance)
            }
            v @ Verdict::Duplicate => {
                self.event(now, EventKind::Duplicate { ipoc });
                Some(Plan::Repeat(v))
            }
            v @ Verdict::Stale => {
                self.event(now, EventKind::Stale { ipoc });
                Some(Plan::Repeat(v))
            }
            Verdict::Suspect => {
                self.event(
                    now,
                    EventKind::Suspect {
                        peer: from,
                        ipoc,
                        last_ipoc,
                        ahead_of_clock: self.session.suspect_ahead_of_clock(),
                    },
                );
                None
            }
            Verdict::Restart => {
                self.event(
                    now,
                    EventKind::RestartCandidate {
                        peer: from,
                        ipoc,
                        last_ipoc,
                    },
                );
                match self.admission.restart_candidate(now, ipoc) {
                    Progress::Confirmed => {
                        self.begin_session(now, from, ipoc);
                        Some(Plan::Advance)
                    }
                    Progress::Pending(_) => None,
                }
            }
        }
    }

    /// A valid telegram from a source that may become the session's peer.
    fn newcomer_telegram(&mut self, now: Mono, from: SocketAddr, ipoc: u64) -> Option<Plan> {
        match self.admission.newcomer(now, from, ipoc) {
            Progress::Confirmed => {
                self.begin_session(now, from, ipoc);
                Some(Plan::Advance)
            }
            Progress::Pending(_) => {
                self.stats.provisional += 1;
                Some(Plan::Provisional)
            }
        }
    }

    /// A new session with `peer`, whose telegram `ipoc` is its first.
    fn begin_session(&mut self, now: Mono, peer: SocketAddr, ipoc: u64) {
        let restart = self.admission.peer().is_some();
        if restart {
            let carried = self.session.stats();
            self.session = Session::new(self.timing);
            self.session.carry(carried);
            self.cycle.new_session();
            if let Some(m) = self.axis.as_mut() {
                m.new_session();
            }
        }
        self.admission.start_session(now, peer);
        self.lifecycle = Lifecycle::Normal;
        // Counts the telegram and makes it the run's first IPOC.
        let _ = self.session.on_telegram(now, ipoc);
        self.cycle_index = 0;
        self.epoch = self.epoch.wrapping_add(1);
        self.new_session = true;
        self.usable_was = None;
        self.setpoint_refused_was = false;
        self.task_refused_was = false;
        self.event(
            now,
            EventKind::SessionStarted {
                peer,
                ipoc,
                restart,
            },
        );
    }

    /// Runs the cycle on the batch's chosen telegram with the sensor's latest
    /// contribution (read from `io` only now) and encodes the reply. `None`:
    /// nothing to send (the batch's events have gone to `io`).
    pub fn answer<'a, I: CycleIo + ?Sized>(
        &'a mut self,
        now: Mono,
        io: &'a mut I,
    ) -> Option<Reply<'a, I>> {
        let Some((to, kind)) = self.decide(now, io) else {
            self.flush(io);
            return None;
        };
        if let Some(boot) = io.state_boot()
            && let Some(snapshot) = self.snapshot(now, boot)
        {
            io.persist(&snapshot);
        }
        Some(Reply {
            endpoint: self,
            io,
            to,
            kind,
            done: false,
        })
    }

    /// One datagram on its own: [`offer`](Self::offer), then [`answer`](Self::answer).
    pub fn handle<'a, I: CycleIo + ?Sized>(
        &'a mut self,
        now: Mono,
        from: SocketAddr,
        bytes: &[u8],
        io: &'a mut I,
    ) -> Result<Reply<'a, I>, Silent> {
        let silent = match self.offer(now, from, bytes) {
            Offered::Answerable => None,
            Offered::Stranger => Some(Silent::Stranger),
            Offered::Invalid => Some(Silent::Invalid),
            Offered::Ignored => Some(Silent::Ignored),
        };
        if let Some(silent) = silent {
            self.chosen = None;
            self.batch_answerable = 0;
            self.flush(io);
            return Err(silent);
        }
        self.answer(now, io).ok_or(Silent::Ignored)
    }

    /// Lockstep (and tests): [`handle`](Self::handle), the reply copied into
    /// `out` and on the wire at `now`, the moment it was made.
    pub fn exchange<I: CycleIo + ?Sized>(
        &mut self,
        now: Mono,
        from: SocketAddr,
        bytes: &[u8],
        io: &mut I,
        out: &mut Vec<u8>,
    ) -> Handled {
        match self.handle(now, from, bytes, io) {
            Ok(reply) => {
                out.clear();
                out.extend_from_slice(reply.bytes());
                let handled = reply.kind().into();
                reply.sent(now);
                handled
            }
            Err(silent) => silent.into(),
        }
    }

    /// The send's outcome ([`Reply::sent`] at `sent`, or not sent): the
    /// turnaround, the record and the events go to `io`.
    fn finish<I: CycleIo + ?Sized>(&mut self, sent: Option<Mono>, io: &mut I) {
        if let Some(mut record) = self.record.take() {
            match sent {
                Some(now) => {
                    let (turnaround_ns, late) = self.session.on_reply(now);
                    record.turnaround_ns = turnaround_ns;
                    record.late = late;
                    record.sent = true;
                    if late {
                        let ipoc = self.last_state.ipoc;
                        self.event(
                            now,
                            EventKind::LateReply {
                                ipoc,
                                turnaround_ns,
                            },
                        );
                    }
                }
                None => self.stats.send_errors += 1,
            }
            io.record(&record);
        }
        self.flush(io);
    }

    /// Hands the queued events to `io`.
    fn flush<I: CycleIo + ?Sized>(&mut self, io: &mut I) {
        while let Some(event) = self.events.pop_front() {
            io.event(event);
        }
    }

    /// The relative/absolute conversion, the one place: what goes on the wire
    /// for the Cartesian correction `absolute` when `previous` was in force.
    fn wire(&self, previous: [f64; 6], absolute: [f64; 6]) -> [f64; 6] {
        match self.mode {
            CorrectionMode::Absolute => absolute,
            CorrectionMode::Relative => std::array::from_fn(|i| absolute[i] - previous[i]),
        }
    }

    /// The reply to the batch's chosen telegram, encoded into `out`, its
    /// record pending; `None`: nothing to send.
    fn decide<I: CycleIo + ?Sized>(
        &mut self,
        now: Mono,
        io: &mut I,
    ) -> Option<(SocketAddr, ReplyKind)> {
        let answerable = std::mem::take(&mut self.batch_answerable);
        let new_session = std::mem::take(&mut self.new_session);
        let chosen = self.chosen.take().filter(|c| c.epoch == self.epoch)?;
        let skipped = answerable.saturating_sub(1);
        self.session.note_backlog(skipped);
        if skipped > 0 {
            self.event(now, EventKind::Backlog { skipped });
        }
        self.session.answering(chosen.rx_ns);
        if chosen.ipoc_only {
            self.session.note_ipoc_only();
        }
        // The sensor-read point: the one reading this reply is computed from.
        let pending = (chosen.reply != Plan::Provisional).then(|| Pending {
            state: chosen.state,
            start_pose: self.cycle.start_pose(),
        });
        let sensor = io.sensor(now, pending.as_ref());
        if new_session {
            io.session_started();
        }
        let state = chosen.state;
        let previous = self.cycle.in_force();
        let output = match chosen.reply {
            Plan::Advance => {
                let output = self.cycle.step(now, &state, &sensor);
                self.note_setpoint(now, &state, output.setpoint_refused);
                self.note_task(now, &state, output.task_refused);
                let (absolute, clipped) = self.guard.bound(previous, output.absolute);
                self.cycle.commit(absolute);
                if clipped {
                    self.stats.step_limited += 1;
                    self.event(now, EventKind::StepLimited { ipoc: state.ipoc });
                }
                let correction = match self.axis.as_mut() {
                    None => self.wire(previous, absolute),
                    Some(m) => {
                        if output.stop_cleared {
                            m.clear_stop();
                        }
                        let step = m.advance(&state, &absolute);
                        if let Some(reason) = step.stop {
                            self.cycle.latch_stop(reason);
                        }
                        if step.clipped {
                            self.stats.step_limited += 1;
                            self.event(now, EventKind::StepLimited { ipoc: state.ipoc });
                        }
                        step.sent
                    }
                };
                CycleOutput {
                    correction,
                    absolute,
                    ..output
                }
            }
            Plan::Repeat(_) => {
                // The correction in force again (a hold does not move it).
                let output = self.cycle.hold(now, &state, &sensor);
                let correction = match &self.axis {
                    Some(m) => m.hold(),
                    None => self.wire(previous, previous),
                };
                CycleOutput {
                    correction,
                    absolute: previous,
                    ..output
                }
            }
            Plan::Provisional => CycleOutput::default(),
        };
        for (i, &slot) in self.corr.iter().enumerate() {
            if let Some(v) = self.values.get_mut(slot) {
                *v = output.correction[i];
            }
        }
        let stop = match chosen.reply {
            Plan::Provisional => None,
            _ => output
                .stop
                .or_else(|| self.axis.as_ref().and_then(AxisMapper::stop)),
        };
        if let Some(v) = self.stop_slot.and_then(|s| self.values.get_mut(s)) {
            *v = if stop.is_some() { 1.0 } else { 0.0 };
        }
        if stop != self.stop_sent {
            // Only when the reason changes: the text is copied into the
            // encoder's preallocated buffer, never per cycle.
            if let Some(slot) = self.estr {
                self.encoder
                    .set_text(slot, stop.map_or(IDLE_MESSAGE, |r| r.message()));
            }
            self.stop_sent = stop;
        }
        let status = match chosen.reply {
            Plan::Provisional => ReplyStatus::default(),
            Plan::Advance => self.status.status(true, &output, stop),
            Plan::Repeat(_) => self.status.status(false, &output, stop),
        };
        self.status.write(status, &mut self.values);
        self.encoder
            .encode(chosen.ipoc.as_bytes(), &self.values, &mut self.out);
        self.snapshot_ready = chosen.reply != Plan::Provisional;
        if chosen.reply != Plan::Provisional {
            self.note_transitions(now, &state, &output);
            self.last_output = output;
            self.last_state = state;
        }
        let kind = match chosen.reply {
            Plan::Advance => ReplyKind::Law,
            Plan::Repeat(Verdict::Duplicate) => ReplyKind::Duplicate,
            Plan::Repeat(_) => ReplyKind::Stale,
            Plan::Provisional => ReplyKind::Provisional,
        };
        self.record = Some(CycleRecord {
            rx_ns: chosen.rx_ns,
            turnaround_ns: Nanos::ZERO,
            late: false,
            sent: false,
            session: self.epoch,
            reply: kind,
            state,
            output: CycleOutput { stop, ..output },
            law: self.law,
            mode: self.mode,
            samples: sensor.samples,
            status,
        });
        Some((chosen.from, kind))
    }

    /// Counts a refused run-time setpoint; an event when refusals begin or end.
    fn note_setpoint(&mut self, now: Mono, state: &RobotState, refused: bool) {
        let ipoc = state.ipoc;
        let value = state.setpoint.unwrap_or(f64::NAN);
        if refused {
            self.stats.setpoints_refused += 1;
        }
        match (self.setpoint_refused_was, refused) {
            (false, true) => {
                let bound = self.cycle.setpoint_bound();
                self.event(now, EventKind::SetpointRefused { ipoc, value, bound });
            }
            (true, false) if state.setpoint.is_some() => {
                self.event(now, EventKind::SetpointAccepted { ipoc, value });
            }
            _ => {}
        }
        self.setpoint_refused_was = refused;
    }

    /// Counts a refused per-axis task (selection, targets); an event when
    /// refusals begin or end.
    fn note_task(&mut self, now: Mono, state: &RobotState, refused: bool) {
        let ipoc = state.ipoc;
        if refused {
            self.stats.tasks_refused += 1;
        }
        match (self.task_refused_was, refused) {
            (false, true) => {
                let selection = state.selection.unwrap_or(f64::NAN);
                self.event(now, EventKind::TaskRefused { ipoc, selection });
            }
            (true, false) => self.event(now, EventKind::TaskAccepted { ipoc }),
            _ => {}
        }
        self.task_refused_was = refused;
    }

    /// Events for changes the control plane should hear about once.
    fn note_transitions(&mut self, now: Mono, state: &RobotState, out: &CycleOutput) {
        let ipoc = state.ipoc;
        if out.stop_cleared {
            self.event(now, EventKind::StopCleared { ipoc });
        }
        if let Some(reason) = out.stop {
            if self.last_output.stop != Some(reason) {
                let rsi_stop = self.stop_slot.is_some();
                self.event(
                    now,
                    EventKind::SafetyStop {
                        ipoc,
                        reason,
                        rsi_stop,
                    },
                );
            }
        }
        if out.enabled != self.enabled_was {
            self.enabled_was = out.enabled;
            self.event(
                now,
                EventKind::LawEnabled {
                    ipoc,
                    enabled: out.enabled,
                },
            );
        }
        // Force usability only matters while the law is meant to run: not while
        // taring, switched off, or held by a latched safety stop (the law does not
        // read the force then; the sensor may be fine).
        if self.cycle.law() != crate::control::LawKind::None
            && out.enabled
            && !out.taring
            && out.stop.is_none()
        {
            let usable = out.force_usable;
            match self.usable_was {
                Some(true) if !usable => {
                    self.unusable_since_ns = now;
                    self.event(now, EventKind::SensorUnusable { ipoc });
                }
                Some(false) if usable => {
                    let outage_ns = now.saturating_since(self.unusable_since_ns);
                    self.event(now, EventKind::SensorRecovered { ipoc, outage_ns });
                }
                _ => {}
            }
            self.usable_was = Some(usable);
        }
    }

    /// The TCP connection from `from` ended (or was replaced).
    pub(crate) fn connection_closed(&mut self, from: SocketAddr) {
        self.admission.closed(from);
    }

    /// Counts a stranger the transport refused before offering anything
    /// (e.g. a TCP connection from an address that may not talk).
    pub(crate) fn note_stranger<I: CycleIo + ?Sized>(
        &mut self,
        now: Mono,
        from: SocketAddr,
        io: &mut I,
    ) {
        self.stats.strangers += 1;
        self.event(now, EventKind::Stranger { from });
        self.flush(io);
    }

    /// Whether a connection from `from` may be accepted now (TCP).
    pub fn admits(&self, now: Mono, from: SocketAddr) -> bool {
        self.admission.source(now, from) != Source::Stranger
    }

    fn event(&mut self, at: Mono, kind: EventKind) {
        if self.events.len() < EVENT_QUEUE {
            self.events.push_back(GatewayEvent { at_ns: at, kind });
        } else {
            self.stats.events_dropped += 1;
        }
    }

    /// Session counters.
    pub fn session_stats(&self) -> SessionStats {
        self.session.stats()
    }

    /// Transport-independent counters.
    pub fn stats(&self) -> EndpointStats {
        self.stats
    }

    /// Whether a session is running at `now`: its peer sent a telegram
    /// that continued the run within the last [`SESSION_IDLE_NS`].
    pub(crate) fn session_active(&self, now: Mono) -> bool {
        self.admission.peer().is_some() && !self.session.silent_for(now, SESSION_IDLE_NS)
    }

    /// Whether no session can be running: none began, or its controller has
    /// been silent for the restart gap (a clean stop may then clear the
    /// restart-state record). In fail-stop or while resuming: never.
    pub(crate) fn controller_silent(&self, now: Mono) -> bool {
        self.lifecycle == Lifecycle::Normal
            && (self.admission.peer().is_none()
                || self.session.silent_for(now, self.timing.restart_gap_ns))
    }

    /// The session's peer (IP and port), once a session began.
    pub fn peer(&self) -> Option<SocketAddr> {
        self.admission.peer()
    }

    /// The most recent rejection, for the off-cycle log.
    pub fn last_error(&self) -> Option<&TelegramError> {
        self.last_error.as_ref()
    }

    /// Last robot state and decision of the session (what was sent).
    pub fn last(&self) -> (RobotState, CycleOutput) {
        (self.last_state, self.last_output)
    }

    /// The largest datagram offered to the parser, bytes.
    #[cfg(test)]
    pub(crate) fn max_datagram(&self) -> usize {
        self.max_len
    }

    /// What the online identification has learnt so far, if it runs.
    pub fn cell_estimate(&self) -> Option<crate::ident::CellEstimate> {
        self.cycle.estimate()
    }

    /// The bound on the change between two replies, per axis X..C.
    pub fn max_step(&self) -> [f64; 6] {
        self.guard.max_step()
    }

    /// With axis corrections: the bound on the change between two AK replies,
    /// per axis A1..A6 (deg).
    pub fn max_axis_step(&self) -> Option<[f64; 6]> {
        self.axis.as_ref().map(AxisMapper::max_step)
    }
}

#[cfg(test)]
mod tests;
