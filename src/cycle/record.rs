//! One fixed-size record per answered telegram, for the flight recorder.
//!
//! The cycle thread fills it from what it already has (the parsed robot
//! state, the cycle's decision, what went on the wire) and pushes it into a
//! bounded SPSC ring after the reply left, so the turnaround is known. The
//! recorder thread turns records into MCAP messages (`/rsi/state`,
//! `/rsi/correction`, `/control/state`, `/gateway/timing`); the cycle thread
//! never formats JSON or touches a file. `Copy`, no heap: pushing one never
//! allocates.

use crate::config::CorrectionMode;
use crate::control::LawKind;
use crate::cycle::{CycleOutput, RobotState};
use crate::time::{Mono, Nanos};

/// How the telegram was answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplyKind {
    /// The law ran (first or fresh telegram of the session).
    Law,
    /// A duplicate IPOC: the decided correction again.
    Duplicate,
    /// A stale IPOC: the decided correction again.
    Stale,
    /// A session candidate: zero correction.
    Provisional,
}

/// Everything worth recording about one answered telegram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Monotonic receive time of the telegram.
    pub rx_ns: Mono,
    /// Receive → send (0 if the reply could not be sent).
    pub turnaround_ns: Nanos,
    /// The reply was later than `rsi.late_after`.
    pub late: bool,
    /// The reply left (false: the OS refused it).
    pub sent: bool,
    /// Sessions started so far (1 for the first), to tell sessions apart.
    pub session: u64,
    /// How it was answered.
    pub reply: ReplyKind,
    /// The robot's state as parsed.
    pub state: RobotState,
    /// The cycle's decision; `correction` is what went on the wire.
    pub output: CycleOutput,
    /// The law configured.
    pub law: LawKind,
    /// Absolute or relative corrections.
    pub mode: CorrectionMode,
    /// Sensor samples behind this cycle's force.
    pub samples: u32,
    /// The status told to the robot program (`[rsi.status]`).
    pub status: ReplyStatus,
}

/// The status of one reply for the robot program (`[rsi.status]`): computed every
/// reply, written to the RECEIVE fields that are configured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct ReplyStatus {
    /// The law's contact detection says "in contact".
    pub in_contact: bool,
    /// The law runs and the force is within `rsi.status.tolerance` of its target.
    pub in_tolerance: bool,
    /// The force law is in charge of the correction.
    pub law_active: bool,
    /// `StopReason::code` of the stop asked for, 0 for none.
    pub stop_code: u8,
}

/// Where a lockstep driver hands what the gateway's rings carry in `serve`:
/// the cycle's records, the sensor's samples and the endpoint's events. The
/// flight recorder (`record::Recorder`'s lockstep form) implements it, so
/// sans-IO drivers (`sim::experiment`) record without touching a file.
pub trait RecordSink {
    /// One answered telegram.
    fn cycle(&mut self, record: &CycleRecord);
    /// One sensor sample (in lockstep: the cycle's reading).
    fn sample(&mut self, sample: &crate::ft::SampleRecord);
    /// One event of the endpoint's queue.
    fn event(&mut self, event: &crate::cycle::event::GatewayEvent);
}

/// The sensor sample a lockstep driver records for one cycle: the cycle's
/// reading (the mean of what the sensor model produced), stamped `t`,
/// numbered by the cycle `k`. `None` without a wrench.
pub(crate) fn lockstep_sample(
    t: Mono,
    input: &crate::cycle::SensorInput,
    k: u64,
) -> Option<crate::ft::SampleRecord> {
    let seq = u32::try_from(k.wrapping_add(1) & u64::from(u32::MAX)).unwrap_or(0);
    input.wrench.map(|wrench| crate::ft::SampleRecord {
        t_ns: t,
        rdt_sequence: seq,
        ft_sequence: seq,
        status: 0,
        wrench,
        fate: crate::ft::client::RecordFate::Accepted,
        usable: input.usable,
    })
}
