//! The gateway's side of every reply ([`CycleIo`]), the same for UDP and TCP:
//! sensor hand-over, sensor restart, restart-state record, turnaround, the
//! recorder's and the control plane's rings, in the endpoint's order; a
//! transport only offers, answers, sends and reports the outcome.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::cycle::SensorInput;
use crate::cycle::counters::RsiCounters;
use crate::cycle::endpoint::{CycleIo, Pending, RsiEndpoint};
use crate::cycle::event::GatewayEvent;
use crate::cycle::event_ring::EventSink;
use crate::cycle::record::{CycleRecord, ReplyKind};
use crate::cycle::restart::Snapshot;
use crate::cycle::turnaround::Turnaround;
use crate::gateway::control_plane::telemetry::{ControlTelemetry, SensorTelemetry, Telemetry};
use crate::gateway::sensor::source::SensorSource;
use crate::time::{Mono, Nanos};

/// What the cycle thread owns: the endpoint and its I/O side. One task uses
/// it at a time (the UDP task, or the TCP task that owns every connection).
pub struct CycleSide {
    /// Protocol endpoint and control cycle.
    pub endpoint: RsiEndpoint,
    /// Everything around it.
    pub io: GatewayIo,
}

/// The gateway's [`CycleIo`].
pub struct GatewayIo {
    /// Where the wrench comes from.
    pub sensor: SensorSource,
    /// Receive → send histogram.
    pub turnaround: Turnaround,
    /// Events for the control plane (logs, metrics, recording); `None` in
    /// tools that do not consume them.
    pub events: Option<EventSink>,
    /// What the control plane reads (`/metrics`, `/health`, systemd).
    pub telemetry: Option<Arc<Telemetry>>,
    /// One record per answered telegram, for the recorder; `None`: not recorded.
    pub records: Option<rtrb::Producer<CycleRecord>>,
    /// Records the recorder's ring had no room for.
    pub records_dropped: Arc<AtomicU64>,
    /// The restart-state record, rewritten in place before every reply.
    pub state: Option<StateRecord>,
    /// Cycles whose sensor reading was not usable (for telemetry).
    sensor_unusable: u64,
    /// Samples a virtual environment delivered (for telemetry).
    virtual_samples: u64,
}

/// The memory-mapped restart-state record and its writer.
pub struct StateRecord {
    /// The mapped file.
    pub file: crate::platform::state_file::StateFile,
    /// Alternates the record's slots.
    pub writer: crate::cycle::restart::RecordWriter,
    /// This boot (written into every record).
    pub boot_id: u64,
}

impl CycleIo for GatewayIo {
    fn sensor(&mut self, now: Mono, pending: Option<&Pending>) -> SensorInput {
        // A virtual environment is evaluated on this very telegram's RIst.
        let (input, health) = self.sensor.read_for(now, pending);
        if !input.usable {
            self.sensor_unusable += 1;
        }
        if let Some(t) = &self.telemetry {
            if let Some(h) = health {
                t.store_sensor(&SensorTelemetry {
                    samples: h.received,
                    lost: h.lost,
                    stale: self.sensor_unusable,
                    age_ns: h.age_ns,
                    fresh: input.usable,
                });
            } else if let SensorSource::Virtual(_) = self.sensor {
                // Computed from this telegram: never lost, never old.
                self.virtual_samples += u64::from(input.samples);
                t.store_sensor(&SensorTelemetry {
                    samples: self.virtual_samples,
                    lost: 0,
                    stale: self.sensor_unusable,
                    age_ns: Some(Nanos::ZERO),
                    fresh: input.usable,
                });
            }
        }
        input
    }

    fn session_started(&mut self) {
        self.sensor.request_restart();
    }

    fn state_boot(&self) -> Option<u64> {
        self.state.as_ref().map(|s| s.boot_id)
    }

    fn persist(&mut self, snapshot: &Snapshot) {
        if let Some(rec) = self.state.as_mut() {
            rec.writer.write(rec.file.bytes_mut(), snapshot);
        }
    }

    fn record(&mut self, record: &CycleRecord) {
        if record.sent {
            self.turnaround.record(record.turnaround_ns);
        }
        if let Some(t) = &self.telemetry {
            if record.sent {
                t.record_turnaround(record.turnaround_ns);
            }
            if record.reply != ReplyKind::Provisional {
                let out = &record.output;
                let [x, y, z, ..] = out.absolute;
                t.store_control(&ControlTelemetry {
                    force_n: out.force,
                    setpoint: out.setpoint,
                    correction_norm_mm: (x * x + y * y + z * z).sqrt(),
                });
            }
        }
        if let Some(ring) = self.records.as_mut()
            && ring.push(*record).is_err()
        {
            self.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn event(&mut self, event: GatewayEvent) {
        if let Some(t) = &self.telemetry {
            t.observe_event(&event);
        }
        if let Some(sink) = self.events.as_mut() {
            sink.emit(event);
        }
    }
}

impl GatewayIo {
    /// No event consumer, no telemetry, no recorder, no state record.
    pub fn new(sensor: SensorSource) -> Self {
        Self {
            sensor,
            turnaround: Turnaround::new(),
            events: None,
            telemetry: None,
            records: None,
            records_dropped: Arc::new(AtomicU64::new(0)),
            state: None,
            sensor_unusable: 0,
            virtual_samples: 0,
        }
    }

    /// A clean stop: if no session can be running any more (the controller
    /// has been silent for the restart gap), the record is cleared, so the next
    /// start is a normal one; otherwise it stays for a successor to resume (or
    /// to be fail-stop on, once stale).
    pub(crate) fn close_state(&mut self, now: Mono, endpoint: &RsiEndpoint) {
        if let Some(rec) = self.state.as_mut()
            && endpoint.controller_silent(now)
        {
            rec.file.bytes_mut().fill(0);
        }
    }

    /// After each wake-up of the cycle thread: the telemetry's heartbeat advances and the
    /// endpoint's state goes to the telemetry (also while nothing is sent:
    /// fail-stop counts unanswered telegrams).
    pub fn tick(&mut self, now: Mono, endpoint: &RsiEndpoint) {
        if let Some(t) = &self.telemetry {
            t.beat(now);
            t.store_session_active(endpoint.session_active(now));
            t.store_fail_stop(endpoint.fail_stop_active(now));
            t.store_rsi(&RsiCounters::of(endpoint));
        }
    }

    /// Events the control plane's ring had no room for.
    pub fn events_dropped(&self) -> u64 {
        self.events.as_ref().map_or(0, EventSink::dropped)
    }
}

impl CycleSide {
    /// [`GatewayIo::tick`] at the monotonic now.
    pub fn tick(&mut self) {
        self.io.tick(crate::platform::clock::now(), &self.endpoint);
    }
}
