//! What the cycle thread publishes about itself, as a plain struct of atomics.
//!
//! The cycle thread owns the deadline, so it may not lock, allocate or format
//! anything to tell the rest of the process how it is doing. It only *stores*
//! and *increments* atomics in one shared [`Telemetry`] (`Arc<Telemetry>`);
//! the control plane (`/metrics`, `/health`, systemd `STATUS=` and the
//! watchdog) only *loads* them, at its own pace, through [`Telemetry::snapshot`].
//! Nothing here is registered by name or looked up per cycle.
//!
//! Every value is an independent `Relaxed` atomic: a snapshot is not a
//! consistent cut across fields (a scrape may see `answered` one telegram
//! ahead of `telegrams`), which is what metrics tolerate and what buys a
//! cycle-side cost of a few uncontended stores.
//!
//! The per-telegram calls are [`Telemetry::store_rsi`] (the endpoint's
//! cumulative counters), [`Telemetry::record_turnaround`],
//! [`Telemetry::store_sensor`] and [`Telemetry::store_control`]; the
//! per-wake-up call is [`Telemetry::beat`] (at least every 100 ms, telegram or
//! not: the systemd watchdog and `/health` watch it); state changes go through
//! [`Telemetry::observe_event`] for every [`GatewayEvent`] the cycle emits.

use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering::Relaxed};
use std::time::Duration;

use crate::cycle::StopReason;
use crate::cycle::counters::{AtomicRsiCounters, RsiCounters};
use crate::cycle::event::{EventKind, GatewayEvent};
use crate::time::{Mono, Nanos};

/// Upper bounds of the turnaround histogram's buckets, ns: from 10 µs to past
/// the KR C2's 12 ms deadline. A turnaround above the last bound lands in the
/// overflow (`+Inf`) bucket.
pub const TURNAROUND_BOUNDS_NS: [u64; 13] = [
    10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000, 2_000_000, 5_000_000, 10_000_000,
    12_000_000, 20_000_000, 50_000_000,
];

/// Buckets including the overflow bucket.
pub const TURNAROUND_BUCKETS: usize = TURNAROUND_BOUNDS_NS.len() + 1;

/// Facts fixed when `serve` starts (not atomics: they never change).
#[derive(Debug, Clone, PartialEq)]
pub struct TelemetryInfo {
    /// The law's name as in `control.law` (`"damping"`, `"none"`, …, or `"script"`).
    pub law: String,
    /// The configured RSI cycle (`rsi.cycle`).
    pub rsi_cycle: Duration,
    /// Whether the law needs force: then `/health` requires a fresh sensor during a session.
    pub sensor_required: bool,
}

/// What `forcegate_info` and `/health` say this gateway is (fixed at start; set
/// with [`Telemetry::with_identity`]). Tools that do not set it export empty
/// labels and `sensor = "none"`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Identity {
    /// `robot.model` as written in configs (`kr16_2`, …).
    pub robot_model: String,
    /// The config file `serve` was started with, as given.
    pub config_file: String,
    /// Where the wrench comes from: `"ati"` (an RDT sensor), `"virtual"`
    /// (`sensor.virtual_environment`) or `"none"`.
    pub sensor: &'static str,
}

/// The sensor hand-over as the cycle saw it.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SensorTelemetry {
    /// Samples received from the sensor (cumulative).
    pub samples: u64,
    /// Samples the sensor sent that never arrived (cumulative).
    pub lost: u64,
    /// Cycles whose newest sample was not usable (stale, flagged) (cumulative).
    pub stale: u64,
    /// Age of the newest sample when the cycle read it, ns; `None` before the first.
    pub age_ns: Option<Nanos>,
    /// The cycle had usable force.
    pub fresh: bool,
}

/// The law's inputs and output of the latest cycle.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ControlTelemetry {
    /// Pressing force along the contact direction n, N (NaN before the first reading).
    pub force_n: f64,
    /// The active setpoint, in the law's setpoint unit (NaN before the first cycle).
    pub setpoint: f64,
    /// Euclidean norm of the translational correction sent, mm.
    pub correction_norm_mm: f64,
}

impl Default for ControlTelemetry {
    fn default() -> Self {
        Self {
            force_n: f64::NAN,
            setpoint: f64::NAN,
            correction_norm_mm: 0.0,
        }
    }
}

/// Turnaround histogram counts (per bucket, not cumulative) and their sum.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TurnaroundCounts {
    /// Counts per bucket of [`TURNAROUND_BOUNDS_NS`], then the overflow bucket.
    pub buckets: [u64; TURNAROUND_BUCKETS],
    /// Sum of all recorded turnarounds.
    pub sum_ns: Nanos,
}

impl TurnaroundCounts {
    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.buckets.iter().sum()
    }
}

/// Everything a reader sees at one moment (field by field, see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TelemetrySnapshot {
    /// Telegram counters.
    pub rsi: RsiCounters,
    /// Sessions started (first, restarts, reconnects).
    pub sessions: u64,
    /// A controller is talking to us.
    pub session_active: bool,
    /// Receive → send turnaround.
    pub turnaround: TurnaroundCounts,
    /// Sensor hand-over.
    pub sensor: SensorTelemetry,
    /// Force, setpoint, correction.
    pub control: ControlTelemetry,
    /// The robot program has the law switched on.
    pub law_enabled: bool,
    /// The latched safety stop, if any.
    pub safety_stop: Option<StopReason>,
    /// Fail-stop: no telegram is answered until the controller has been
    /// silent for the restart gap.
    pub fail_stop: bool,
    /// The value of `sessions` when the current stop was latched.
    pub stop_session: u64,
    /// The pre-flight analysis called the law stable on the configured cell.
    pub preflight_stable: bool,
    /// Events dropped because the event ring was full.
    pub event_drops: u64,
    /// Records or events the recorder had to drop.
    pub recorder_drops: u64,
    /// The live view: clients connected, messages published, ring drops.
    pub live: LiveTelemetry,
    /// Cycle-thread wake-ups counted so far.
    pub heartbeat: u64,
    /// Monotonic time of the latest wake-up (`platform::clock::now`).
    pub heartbeat_ns: Mono,
}

impl TelemetrySnapshot {
    /// The stop that is latched for the current session (a stop from an
    /// earlier session no longer counts, even if nobody cleared it).
    pub(crate) fn latched_stop(&self) -> Option<StopReason> {
        self.safety_stop
            .filter(|_| self.stop_session == self.sessions)
    }
}

/// A stable label for a stop reason (metrics, health, status).
pub(crate) fn stop_reason_label(reason: StopReason) -> &'static str {
    reason.name()
}

/// One stop reason of each label, for exporting one series per label.
pub const STOP_REASONS: [StopReason; 7] = [
    StopReason::SensorStale,
    StopReason::ForceLimit,
    StopReason::AxisLimit { axis: 0 },
    StopReason::JointLimit {
        axis: 0,
        above: true,
    },
    StopReason::Singularity(crate::kin::Singularity::Wrist),
    StopReason::Kinematics,
    StopReason::ModelMismatch,
];

/// Every stop reason in the order of its code (index + 1; 0: none): sensor
/// stale, force limit, the joint limits (axis by axis, below then above), the
/// singularities, kinematics, model mismatch, the per-axis load limits (axis
/// by axis: codes 20..=25).
fn stop_reasons() -> impl Iterator<Item = StopReason> {
    use crate::kin::Singularity::{Elbow, Shoulder, Wrist};
    let joint = |axis| [false, true].map(move |above| StopReason::JointLimit { axis, above });
    [StopReason::SensorStale, StopReason::ForceLimit]
        .into_iter()
        .chain((0..6).flat_map(joint))
        .chain([Wrist, Elbow, Shoulder].map(StopReason::Singularity))
        .chain([StopReason::Kinematics, StopReason::ModelMismatch])
        .chain((0..6).map(|axis| StopReason::AxisLimit { axis }))
}

fn stop_code(reason: Option<StopReason>) -> u8 {
    let reason = reason.map(|r| match r {
        StopReason::JointLimit { axis, above } => StopReason::JointLimit {
            axis: axis.min(5),
            above,
        },
        r => r,
    });
    reason
        .and_then(|r| stop_reasons().position(|x| x == r))
        .map_or(0, |i| u8::try_from(i + 1).unwrap_or(0))
}

fn stop_from_code(code: u8) -> Option<StopReason> {
    stop_reasons().nth(usize::from(code).checked_sub(1)?)
}

/// No sample yet (`age_ns`).
const NO_AGE: u64 = u64::MAX;

/// The live view's counters (`record::live`), stored at 1 Hz by the control plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LiveTelemetry {
    /// Clients connected.
    pub clients: u64,
    /// Messages handed to the server for subscribed clients.
    pub published: u64,
    /// Records and events the feed lost to full recorder rings.
    pub ring_dropped: u64,
}

/// The published state; share it as `Arc<Telemetry>`.
#[derive(Debug)]
pub struct Telemetry {
    info: TelemetryInfo,
    identity: Identity,
    rsi: AtomicRsiCounters,
    sessions: AtomicU64,
    session_active: AtomicBool,
    turnaround: [AtomicU64; TURNAROUND_BUCKETS],
    turnaround_sum_ns: AtomicU64,
    sensor_samples: AtomicU64,
    sensor_lost: AtomicU64,
    sensor_stale: AtomicU64,
    sensor_age_ns: AtomicU64,
    sensor_fresh: AtomicBool,
    force_bits: AtomicU64,
    setpoint_bits: AtomicU64,
    correction_bits: AtomicU64,
    law_enabled: AtomicBool,
    fail_stop_active: AtomicBool,
    safety_stop: AtomicU8,
    stop_session: AtomicU64,
    preflight_stable: AtomicBool,
    event_drops: AtomicU64,
    recorder_drops: AtomicU64,
    live_clients: AtomicU64,
    live_published: AtomicU64,
    live_ring_dropped: AtomicU64,
    heartbeat: AtomicU64,
    heartbeat_ns: AtomicU64,
}

impl Telemetry {
    /// Fresh telemetry: all counters zero, no session, law enabled, pre-flight
    /// stable, sensor not fresh, no heartbeat yet (so `/health` reports the
    /// cycle thread as not started until its first [`beat`](Self::beat)).
    pub fn new(info: TelemetryInfo) -> Self {
        let nan = f64::NAN.to_bits();
        Self {
            info,
            identity: Identity {
                sensor: "none",
                ..Identity::default()
            },
            rsi: AtomicRsiCounters::default(),
            sessions: AtomicU64::new(0),
            session_active: AtomicBool::new(false),
            turnaround: std::array::from_fn(|_| AtomicU64::new(0)),
            turnaround_sum_ns: AtomicU64::new(0),
            sensor_samples: AtomicU64::new(0),
            sensor_lost: AtomicU64::new(0),
            sensor_stale: AtomicU64::new(0),
            sensor_age_ns: AtomicU64::new(NO_AGE),
            sensor_fresh: AtomicBool::new(false),
            force_bits: AtomicU64::new(nan),
            setpoint_bits: AtomicU64::new(nan),
            correction_bits: AtomicU64::new(0.0f64.to_bits()),
            law_enabled: AtomicBool::new(true),
            fail_stop_active: AtomicBool::new(false),
            safety_stop: AtomicU8::new(0),
            stop_session: AtomicU64::new(0),
            preflight_stable: AtomicBool::new(true),
            event_drops: AtomicU64::new(0),
            recorder_drops: AtomicU64::new(0),
            live_clients: AtomicU64::new(0),
            live_published: AtomicU64::new(0),
            live_ring_dropped: AtomicU64::new(0),
            heartbeat: AtomicU64::new(0),
            heartbeat_ns: AtomicU64::new(0),
        }
    }

    /// The facts fixed at start.
    pub fn info(&self) -> &TelemetryInfo {
        &self.info
    }

    /// With what `forcegate_info` and `/health` report about the gateway.
    pub fn with_identity(mut self, identity: Identity) -> Self {
        self.identity = identity;
        self
    }

    /// What the gateway is (robot, config file, wrench source).
    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    // ---- cycle side: stores and increments only -------------------------

    /// The cycle thread is alive: call on every wake-up (a telegram or the
    /// ≤ 100 ms idle timeout), with `platform::clock::now()`.
    pub fn beat(&self, now: Mono) {
        self.heartbeat_ns.store(now.as_ns(), Relaxed);
        self.heartbeat.fetch_add(1, Relaxed);
    }

    /// The endpoint's cumulative counters (after each telegram).
    pub fn store_rsi(&self, c: &RsiCounters) {
        self.rsi.store(c);
    }

    /// One reply's receive → send time.
    pub fn record_turnaround(&self, turnaround: Nanos) {
        let turnaround_ns = turnaround.as_ns();
        let i = TURNAROUND_BOUNDS_NS.partition_point(|&bound| bound < turnaround_ns);
        if let Some(bucket) = self.turnaround.get(i) {
            bucket.fetch_add(1, Relaxed);
        }
        self.turnaround_sum_ns.fetch_add(turnaround_ns, Relaxed);
    }

    /// The sensor hand-over as this cycle saw it.
    pub fn store_sensor(&self, s: &SensorTelemetry) {
        self.sensor_samples.store(s.samples, Relaxed);
        self.sensor_lost.store(s.lost, Relaxed);
        self.sensor_stale.store(s.stale, Relaxed);
        self.sensor_age_ns
            .store(s.age_ns.map_or(NO_AGE, Nanos::as_ns), Relaxed);
        self.sensor_fresh.store(s.fresh, Relaxed);
    }

    /// Force along n, setpoint and correction of this cycle.
    pub fn store_control(&self, c: &ControlTelemetry) {
        self.force_bits.store(c.force_n.to_bits(), Relaxed);
        self.setpoint_bits.store(c.setpoint.to_bits(), Relaxed);
        self.correction_bits
            .store(c.correction_norm_mm.to_bits(), Relaxed);
    }

    /// Whether fail-stop holds (refreshed on every wake-up of the cycle thread).
    pub(crate) fn store_fail_stop(&self, active: bool) {
        self.fail_stop_active.store(active, Relaxed);
    }

    /// The robot program switched the law on or off.
    pub(crate) fn store_law_enabled(&self, enabled: bool) {
        self.law_enabled.store(enabled, Relaxed);
    }

    /// The stop the replies carry (`None` once cleared). A stop is tied to the
    /// session it was latched in: readers ignore it after a new session starts.
    pub(crate) fn store_safety_stop(&self, reason: Option<StopReason>) {
        self.stop_session
            .store(self.sessions.load(Relaxed), Relaxed);
        self.safety_stop.store(stop_code(reason), Relaxed);
    }

    /// A controller session was confirmed (first, restart or reconnect).
    pub(crate) fn record_session_started(&self) {
        self.sessions.fetch_add(1, Relaxed);
        self.session_active.store(true, Relaxed);
    }

    /// Whether a controller is talking to us (false once it fell silent).
    pub(crate) fn store_session_active(&self, active: bool) {
        self.session_active.store(active, Relaxed);
    }

    /// The pre-flight verdict (false when served with `--allow-unstable`).
    pub(crate) fn store_preflight_stable(&self, stable: bool) {
        self.preflight_stable.store(stable, Relaxed);
    }

    /// The event ring's cumulative drop count.
    pub(crate) fn store_event_drops(&self, dropped: u64) {
        self.event_drops.store(dropped, Relaxed);
    }

    /// The recorder's cumulative drop count.
    pub(crate) fn store_recorder_drops(&self, dropped: u64) {
        self.recorder_drops.store(dropped, Relaxed);
    }

    /// The live view's clients and cumulative counts.
    pub(crate) fn store_live(&self, live: &crate::record::LiveStats) {
        self.live_clients.store(live.clients, Relaxed);
        self.live_published.store(live.published, Relaxed);
        self.live_ring_dropped.store(live.ring_dropped, Relaxed);
    }

    /// Updates the state an event announces: sessions, the safety stop and the
    /// law switch. Call it for every event the cycle emits (whether or not the
    /// ring had room for it); the counters come from [`store_rsi`](Self::store_rsi).
    pub fn observe_event(&self, event: &GatewayEvent) {
        match event.kind {
            EventKind::SessionStarted { .. } => self.record_session_started(),
            EventKind::SafetyStop { reason, .. } => self.store_safety_stop(Some(reason)),
            EventKind::StopCleared { .. } => self.store_safety_stop(None),
            EventKind::LawEnabled { enabled, .. } => self.store_law_enabled(enabled),
            _ => {}
        }
    }

    // ---- reader side: loads only ----------------------------------------

    /// The heartbeat counter alone (the watchdog's question).
    pub fn heartbeat(&self) -> u64 {
        self.heartbeat.load(Relaxed)
    }

    /// Loads every value.
    pub fn snapshot(&self) -> TelemetrySnapshot {
        let age = self.sensor_age_ns.load(Relaxed);
        TelemetrySnapshot {
            rsi: self.rsi.load(),
            sessions: self.sessions.load(Relaxed),
            session_active: self.session_active.load(Relaxed),
            turnaround: TurnaroundCounts {
                buckets: std::array::from_fn(|i| {
                    self.turnaround.get(i).map_or(0, |b| b.load(Relaxed))
                }),
                sum_ns: Nanos::from_ns(self.turnaround_sum_ns.load(Relaxed)),
            },
            sensor: SensorTelemetry {
                samples: self.sensor_samples.load(Relaxed),
                lost: self.sensor_lost.load(Relaxed),
                stale: self.sensor_stale.load(Relaxed),
                age_ns: (age != NO_AGE).then_some(Nanos::from_ns(age)),
                fresh: self.sensor_fresh.load(Relaxed),
            },
            control: ControlTelemetry {
                force_n: f64::from_bits(self.force_bits.load(Relaxed)),
                setpoint: f64::from_bits(self.setpoint_bits.load(Relaxed)),
                correction_norm_mm: f64::from_bits(self.correction_bits.load(Relaxed)),
            },
            law_enabled: self.law_enabled.load(Relaxed),
            fail_stop: self.fail_stop_active.load(Relaxed),
            safety_stop: stop_from_code(self.safety_stop.load(Relaxed)),
            stop_session: self.stop_session.load(Relaxed),
            preflight_stable: self.preflight_stable.load(Relaxed),
            event_drops: self.event_drops.load(Relaxed),
            recorder_drops: self.recorder_drops.load(Relaxed),
            live: LiveTelemetry {
                clients: self.live_clients.load(Relaxed),
                published: self.live_published.load(Relaxed),
                ring_dropped: self.live_ring_dropped.load(Relaxed),
            },
            heartbeat: self.heartbeat.load(Relaxed),
            heartbeat_ns: Mono::from_ns(self.heartbeat_ns.load(Relaxed)),
        }
    }
}

#[cfg(test)]
pub(crate) fn test_telemetry(law: &str, sensor_required: bool) -> Telemetry {
    Telemetry::new(TelemetryInfo {
        law: law.into(),
        rsi_cycle: Duration::from_millis(12),
        sensor_required,
    })
}

/// Counters with every value distinct (telegrams 10, answered 9, late 1, missed 2,
/// gaps 1, duplicates 3, stale 4, restarts 5, strangers 6, invalid 7, setpoints
/// refused 8), for tests that
/// follow each one through.
#[cfg(test)]
pub(crate) fn test_counters() -> RsiCounters {
    RsiCounters {
        telegrams: 10,
        answered: 9,
        late: 1,
        missed: 2,
        gaps: 1,
        duplicates: 3,
        stale: 4,
        restarts: 5,
        strangers: 6,
        invalid: 7,
        setpoints_refused: 8,
        tasks_refused: 13,
        fail_stop: 11,
        resumed: 12,
    }
}

/// A fresh sensor: 100 samples, 2 lost, 3 stale, the newest 1.5 ms old.
#[cfg(test)]
pub(crate) fn test_sensor() -> SensorTelemetry {
    SensorTelemetry {
        samples: 100,
        lost: 2,
        stale: 3,
        age_ns: Some(Nanos::from_ns(1_500_000)),
        fresh: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stop_reason_has_its_own_code_and_comes_back_from_it() {
        let codes: Vec<u8> = stop_reasons().map(|r| stop_code(Some(r))).collect();
        // 1..=19 as before the per-axis load limits, which take 20..=25.
        assert_eq!(codes, (1..=25).collect::<Vec<u8>>());
        for r in stop_reasons() {
            assert_eq!(stop_from_code(stop_code(Some(r))), Some(r));
        }
        assert_eq!(stop_code(None), 0);
        assert_eq!(stop_from_code(0), None);
        assert_eq!(stop_from_code(26), None);
        let beyond = StopReason::JointLimit {
            axis: 9,
            above: true,
        };
        assert_eq!(stop_code(Some(beyond)), 14, "clamped to the sixth axis");
    }
    use std::net::SocketAddr;

    #[test]
    fn turnarounds_land_in_their_buckets() {
        let t = test_telemetry("damping", true);
        // On a bound counts into that bucket (le = less or equal).
        for ns in [
            0,
            10_000,
            10_001,
            12_000_000,
            12_000_001,
            50_000_000,
            50_000_001,
            u64::MAX / 2,
        ] {
            t.record_turnaround(crate::time::Nanos::from_ns(ns));
        }
        let h = t.snapshot().turnaround;
        assert_eq!(h.buckets[0], 2, "0 and 10 µs");
        assert_eq!(h.buckets[1], 1, "10.001 µs");
        assert_eq!(h.buckets[10], 1, "12 ms");
        assert_eq!(h.buckets[11], 1, "12.000001 ms");
        assert_eq!(h.buckets[12], 1, "50 ms");
        assert_eq!(h.buckets[13], 2, "overflow");
        assert_eq!(h.count(), 8);
    }

    #[test]
    fn stores_are_what_snapshots_load() {
        let t = test_telemetry("damping", true);
        let c = test_counters();
        t.store_rsi(&c);
        let s = test_sensor();
        t.store_sensor(&s);
        t.store_control(&ControlTelemetry {
            force_n: 49.8,
            setpoint: 50.0,
            correction_norm_mm: 1.25,
        });
        t.beat(Mono::from_ns(77));
        t.store_event_drops(4);
        t.store_recorder_drops(5);
        t.store_preflight_stable(false);
        let snap = t.snapshot();
        assert_eq!(snap.rsi, c);
        assert_eq!(snap.sensor, s);
        assert_eq!(snap.control.force_n, 49.8);
        assert_eq!(snap.control.setpoint, 50.0);
        assert_eq!(snap.control.correction_norm_mm, 1.25);
        assert_eq!((snap.heartbeat, snap.heartbeat_ns), (1, Mono::from_ns(77)));
        assert_eq!((snap.event_drops, snap.recorder_drops), (4, 5));
        assert!(!snap.preflight_stable);
        t.store_sensor(&SensorTelemetry::default());
        assert_eq!(t.snapshot().sensor.age_ns, None);
    }

    #[test]
    fn events_drive_session_stop_and_law_state() {
        let t = test_telemetry("damping", true);
        let peer: SocketAddr = "127.0.0.1:6008".parse().unwrap();
        let ev = |kind| GatewayEvent {
            at_ns: crate::time::Mono::from_ns(1),
            kind,
        };
        t.observe_event(&ev(EventKind::SessionStarted {
            peer,
            ipoc: 1,
            restart: false,
        }));
        t.observe_event(&ev(EventKind::SafetyStop {
            ipoc: 9,
            reason: StopReason::SensorStale,
            rsi_stop: true,
        }));
        t.observe_event(&ev(EventKind::LawEnabled {
            ipoc: 9,
            enabled: false,
        }));
        let s = t.snapshot();
        assert_eq!(
            (s.sessions, s.session_active, s.law_enabled),
            (1, true, false)
        );
        assert_eq!(s.latched_stop(), Some(StopReason::SensorStale));
        // A new session releases a stop nobody cleared …
        t.observe_event(&ev(EventKind::SessionStarted {
            peer,
            ipoc: 100,
            restart: true,
        }));
        assert_eq!(t.snapshot().latched_stop(), None);
        // … and a stop in the new session latches again; StopCleared clears it.
        t.observe_event(&ev(EventKind::SafetyStop {
            ipoc: 120,
            reason: StopReason::ForceLimit,
            rsi_stop: true,
        }));
        assert_eq!(t.snapshot().latched_stop(), Some(StopReason::ForceLimit));
        t.observe_event(&ev(EventKind::StopCleared { ipoc: 130 }));
        assert_eq!(t.snapshot().safety_stop, None);
    }
}
