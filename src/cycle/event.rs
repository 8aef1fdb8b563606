//! What the cycle path tells the rest of the process, as fixed-size values.
//!
//! The cycle thread never formats or writes a log line. The endpoint queues
//! [`GatewayEvent`]s in a preallocated queue and hands them to its
//! `CycleIo::event` in its flow; the gateway's moves them into a bounded SPSC ring, and a control-plane task turns
//! them into rate-limited `tracing` lines and `/gateway/log` recording
//! messages. Every variant is `Copy`: pushing one never allocates.

use std::fmt;
use std::net::SocketAddr;

use crate::cycle::StopReason;
use crate::rsi::telegram::TelegramError;
use crate::time::{Mono, Nanos};

/// Severity, mapped to `tracing` levels and `foxglove.Log` levels by the consumer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum EventLevel {
    /// Normal operation worth a line (a session started).
    Info,
    /// Something an integrator should look at (a gap, a stranger).
    Warn,
    /// The robot was or is being stopped.
    Error,
}

/// One event, stamped with the gateway's monotonic receive time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GatewayEvent {
    /// Monotonic ns (the `now` the endpoint was given).
    pub at_ns: Mono,
    /// What happened.
    pub kind: EventKind,
}

/// The kinds of events; see [`EventKind::level`] and the `Display` text.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// A controller session was confirmed: the first one, a confirmed RSI
    /// restart or a confirmed reconnect. The law starts from zero.
    SessionStarted {
        /// The controller's address (IP and port), latched for the session.
        peer: SocketAddr,
        /// IPOC of the telegram that confirmed it.
        ipoc: u64,
        /// Whether a previous session existed.
        restart: bool,
    },
    /// An IPOC jump (backwards, or forwards beyond the gap limit): a candidate
    /// restart, answered with the held correction and not acted on until confirmed.
    RestartCandidate {
        /// Sender.
        peer: SocketAddr,
        /// The jumping IPOC.
        ipoc: u64,
        /// The session's last IPOC.
        last_ipoc: u64,
    },
    /// A telegram from the controller's address whose IPOC does not belong to
    /// the run (ahead of the elapsed time, or a replay from far back): not
    /// answered, nothing changed.
    Suspect {
        /// Sender.
        peer: SocketAddr,
        /// The suspect IPOC.
        ipoc: u64,
        /// The session's last IPOC.
        last_ipoc: u64,
        /// It was suspect because it leads the session's clock (`rsi.clock_check`).
        ahead_of_clock: bool,
    },
    /// Telegrams the controller sent never arrived (an IPOC gap).
    Gap {
        /// IPOC after the gap.
        ipoc: u64,
        /// Telegrams missed.
        missed: u64,
    },
    /// The same IPOC again (answered with the decided correction).
    Duplicate {
        /// The repeated IPOC.
        ipoc: u64,
    },
    /// An IPOC older than one already answered.
    Stale {
        /// The old IPOC.
        ipoc: u64,
    },
    /// A reply left later than `rsi.late_after`.
    LateReply {
        /// Its IPOC.
        ipoc: u64,
        /// Receive → send, ns.
        turnaround_ns: Nanos,
    },
    /// Telegrams left unanswered because a newer one was queued behind them.
    Backlog {
        /// How many.
        skipped: u64,
    },
    /// No usable force any more (stale, flagged or missing samples): the law holds.
    SensorUnusable {
        /// IPOC of the first cycle without usable force.
        ipoc: u64,
    },
    /// Usable force again after an outage.
    SensorRecovered {
        /// IPOC of the first usable cycle.
        ipoc: u64,
        /// How long the outage lasted, ns.
        outage_ns: Nanos,
    },
    /// The gateway asks the controller to stop RSI (latched).
    SafetyStop {
        /// IPOC of the first reply carrying the stop.
        ipoc: u64,
        /// Why.
        reason: StopReason,
        /// The RECEIVE list has a `Stop` element, set to 1: RSI stops. Without one
        /// the gateway can only hold its correction.
        rsi_stop: bool,
    },
    /// A latched stop was cleared (confirmed new session, condition gone).
    StopCleared {
        /// IPOC of the first reply without the stop.
        ipoc: u64,
    },
    /// The robot program switched the law on or off (`control.enable_source`).
    LawEnabled {
        /// IPOC of the switch.
        ipoc: u64,
        /// On or off.
        enabled: bool,
    },
    /// A datagram or connection from an address that may not talk to us.
    Stranger {
        /// Its source.
        from: SocketAddr,
    },
    /// A telegram that does not parse.
    Invalid {
        /// Its source.
        from: SocketAddr,
        /// Why (with the byte offset).
        error: TelegramError,
    },
    /// A datagram far larger than the configured layout can produce, dropped unparsed.
    Oversize {
        /// Its source.
        from: SocketAddr,
        /// Its length, bytes.
        len: usize,
    },
    /// The reply guard clipped the correction to the bounded step.
    StepLimited {
        /// IPOC of the reply.
        ipoc: u64,
    },
    /// A restarted gateway continued a running session from the state record
    /// (bumpless: its first reply is the correction the robot applies).
    Resumed {
        /// The controller.
        peer: SocketAddr,
        /// IPOC of the first telegram answered.
        ipoc: u64,
        /// Controller cycles the gateway did not answer while it was down.
        missed: u64,
    },
    /// Fail-stop: a session may be running that this process did not see
    /// begin and cannot resume; no telegram is answered until the controller
    /// has been silent for the restart gap (its late limit stops RSI).
    FailStop {
        /// Why it cannot resume.
        reason: crate::cycle::restart::FailStopReason,
    },
    /// Fail-stop ended: the controller was silent for the restart gap.
    FailStopEnded,
    /// The run-time setpoint from the telegram (`control.setpoint_source`) is
    /// outside the law's range (or not finite): refused, the last valid one is
    /// held. Emitted when the refusals begin; every refused cycle is counted.
    SetpointRefused {
        /// IPOC of the first refused telegram.
        ipoc: u64,
        /// The value it carried, in the law's setpoint unit.
        value: f64,
        /// The largest magnitude accepted (`control.setpoint_bound`).
        bound: f64,
    },
    /// The telegram's setpoint is inside the law's range again.
    SetpointAccepted {
        /// IPOC of the first accepted telegram.
        ipoc: u64,
        /// The value it carried.
        value: f64,
    },
    /// Per-axis mode: the telegram's selection (`control.selection_source`) or
    /// a target (`control.target_sources`) is hostile (not a whole bitmask
    /// 0..=63 within `control.axes`, out of range, not finite): refused for
    /// that cycle, the selection and targets in effect are held. Emitted when
    /// the refusals begin; every refused cycle is counted.
    TaskRefused {
        /// IPOC of the first refused telegram.
        ipoc: u64,
        /// The selection it carried (NaN when the telegram carried none).
        selection: f64,
    },
    /// The telegram's selection and targets are accepted again.
    TaskAccepted {
        /// IPOC of the first accepted telegram.
        ipoc: u64,
    },
}

impl EventKind {
    /// Severity.
    pub fn level(&self) -> EventLevel {
        match self {
            EventKind::SessionStarted { .. }
            | EventKind::SensorRecovered { .. }
            | EventKind::StopCleared { .. }
            | EventKind::LawEnabled { .. }
            | EventKind::FailStopEnded
            | EventKind::SetpointAccepted { .. }
            | EventKind::TaskAccepted { .. } => EventLevel::Info,
            EventKind::SafetyStop { .. } | EventKind::FailStop { .. } => EventLevel::Error,
            _ => EventLevel::Warn,
        }
    }

    /// A stable name per kind (rate limiting, metrics labels, recordings).
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::SessionStarted { .. } => "session_started",
            EventKind::RestartCandidate { .. } => "restart_candidate",
            EventKind::Suspect { .. } => "suspect",
            EventKind::Gap { .. } => "gap",
            EventKind::Duplicate { .. } => "duplicate",
            EventKind::Stale { .. } => "stale",
            EventKind::LateReply { .. } => "late_reply",
            EventKind::Backlog { .. } => "backlog",
            EventKind::SensorUnusable { .. } => "sensor_unusable",
            EventKind::SensorRecovered { .. } => "sensor_recovered",
            EventKind::SafetyStop { .. } => "safety_stop",
            EventKind::StopCleared { .. } => "stop_cleared",
            EventKind::LawEnabled { .. } => "law_enabled",
            EventKind::Stranger { .. } => "stranger",
            EventKind::Invalid { .. } => "invalid",
            EventKind::Oversize { .. } => "oversize",
            EventKind::StepLimited { .. } => "step_limited",
            EventKind::Resumed { .. } => "resumed",
            EventKind::FailStop { .. } => "fail_stop",
            EventKind::FailStopEnded => "fail_stop_ended",
            EventKind::SetpointRefused { .. } => "setpoint_refused",
            EventKind::SetpointAccepted { .. } => "setpoint_accepted",
            EventKind::TaskRefused { .. } => "task_refused",
            EventKind::TaskAccepted { .. } => "task_accepted",
        }
    }
}

impl fmt::Display for EventKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            EventKind::SessionStarted {
                peer,
                ipoc,
                restart,
            } => {
                let what = if restart {
                    "new RSI session (restart)"
                } else {
                    "RSI session"
                };
                write!(f, "{what} with controller {peer} confirmed at IPOC {ipoc}")
            }
            EventKind::RestartCandidate {
                peer,
                ipoc,
                last_ipoc,
            } => write!(
                f,
                "IPOC jump from {last_ipoc} to {ipoc} ({peer}): restart candidate, held until confirmed"
            ),
            EventKind::Suspect {
                peer,
                ipoc,
                last_ipoc,
                ahead_of_clock: true,
            } => write!(
                f,
                "IPOC {ipoc} from {peer} runs ahead of the session's clock at {last_ipoc} (a forged burst; a mock controller faster than real time needs rsi.clock_check = false): ignored"
            ),
            EventKind::Suspect {
                peer,
                ipoc,
                last_ipoc,
                ahead_of_clock: false,
            } => write!(
                f,
                "IPOC {ipoc} from {peer} does not belong to the run at {last_ipoc} (forged or replayed): ignored"
            ),
            EventKind::Gap { ipoc, missed } => {
                write!(f, "{missed} telegram(s) missed before IPOC {ipoc}")
            }
            EventKind::Duplicate { ipoc } => write!(f, "duplicate IPOC {ipoc}"),
            EventKind::Stale { ipoc } => write!(f, "stale IPOC {ipoc} (older than one answered)"),
            EventKind::LateReply {
                ipoc,
                turnaround_ns,
            } => write!(
                f,
                "late reply to IPOC {ipoc}: {:.3} ms",
                turnaround_ns.as_ns() as f64 * 1e-6
            ),
            EventKind::Backlog { skipped } => {
                write!(f, "{skipped} queued telegram(s) skipped for a newer one")
            }
            EventKind::SensorUnusable { ipoc } => {
                write!(
                    f,
                    "no usable force from IPOC {ipoc}: the law holds its correction"
                )
            }
            EventKind::SensorRecovered { ipoc, outage_ns } => write!(
                f,
                "usable force again at IPOC {ipoc} after {:.0} ms",
                outage_ns.as_ns() as f64 * 1e-6
            ),
            EventKind::SafetyStop {
                ipoc,
                reason,
                rsi_stop,
            } => {
                if rsi_stop {
                    write!(
                        f,
                        "safety stop at IPOC {ipoc}: {} (Stop = 1 sent)",
                        reason.message()
                    )
                } else {
                    write!(
                        f,
                        "safety stop at IPOC {ipoc}: {}: holding the correction (the RSI config has no Stop element, RSI is not stopped)",
                        reason.cause()
                    )
                }
            }
            EventKind::StopCleared { ipoc } => write!(f, "safety stop cleared at IPOC {ipoc}"),
            EventKind::LawEnabled { ipoc, enabled } => {
                let s = if enabled { "on" } else { "off (hold)" };
                write!(f, "robot program switched the law {s} at IPOC {ipoc}")
            }
            EventKind::Stranger { from } => write!(f, "ignored a datagram from stranger {from}"),
            EventKind::Invalid { from, error } => {
                write!(f, "invalid telegram from {from}: {error}")
            }
            EventKind::Oversize { from, len } => {
                write!(
                    f,
                    "dropped a {len}-byte datagram from {from}: larger than any telegram of this layout"
                )
            }
            EventKind::StepLimited { ipoc } => {
                write!(
                    f,
                    "reply to IPOC {ipoc}: correction step clipped to the bounded step"
                )
            }
            EventKind::Resumed { peer, ipoc, missed } => write!(
                f,
                "resumed the running RSI session of {peer} at IPOC {ipoc} from the state record ({missed} cycle(s) unanswered): holding the correction in force, then the law goes on"
            ),
            EventKind::FailStop { reason } => {
                let why = reason.describe();
                write!(
                    f,
                    "fail-stop: an RSI session may be running that this process did not see begin ({why}): answering nothing until the controller is silent for the restart gap (its late limit stops RSI)"
                )
            }
            EventKind::FailStopEnded => write!(
                f,
                "fail-stop ended: the controller was silent for the restart gap; the next session is answered"
            ),
            EventKind::SetpointRefused { ipoc, value, bound } => write!(
                f,
                "setpoint {} from the telegram at IPOC {ipoc} is outside the law's range -{}..{}: refused, the last valid setpoint is held (counted in setpoints_refused)",
                crate::units::number(value),
                crate::units::number(bound),
                crate::units::number(bound)
            ),
            EventKind::SetpointAccepted { ipoc, value } => write!(
                f,
                "setpoint {} from the telegram at IPOC {ipoc} is inside the law's range again",
                crate::units::number(value)
            ),
            EventKind::TaskRefused { ipoc, selection } => write!(
                f,
                "task from the telegram at IPOC {ipoc} refused (selection {}): control.selection_source must be a whole bitmask 0..=63 with no bit outside control.axes, each control.target_sources value finite and within its bound; the selection and targets in effect are held (counted in tasks_refused)",
                crate::units::number(selection)
            ),
            EventKind::TaskAccepted { ipoc } => write!(
                f,
                "task (selection, targets) from the telegram at IPOC {ipoc} accepted again"
            ),
        }
    }
}

impl fmt::Display for GatewayEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.kind.fmt(f)
    }
}
