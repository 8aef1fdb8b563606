//! What both RSI transports do once a socket is readable: offer everything
//! that arrived to the endpoint, read the sensor, take the one reply, and
//! after it is on the wire record its turnaround and hand the endpoint's
//! events to the control plane. Owned by the cycle thread's tasks.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::cycle::endpoint::{Answer, Offered, RsiEndpoint};
use crate::cycle::event_ring::EventSink;
use crate::cycle::record::CycleRecord;
use crate::cycle::turnaround::Turnaround;
use crate::gateway::sensor_source::SensorSource;
use crate::gateway::telemetry::{ControlTelemetry, RsiCounters, SensorTelemetry, Telemetry};
use crate::platform::clock::now_ns;

/// The cycle thread's state, shared by the UDP and TCP tasks.
pub struct Responder {
    /// Protocol endpoint and control cycle.
    pub endpoint: RsiEndpoint,
    /// Where the wrench comes from.
    pub sensor: SensorSource,
    /// Receive → send histogram.
    pub turnaround: Turnaround,
    /// Events for the control plane (logs, metrics, recording); `None` in
    /// tools that do not consume them.
    pub events: Option<EventSink>,
    /// What the control plane reads (`/metrics`, `/health`, systemd).
    pub telemetry: Option<Arc<Telemetry>>,
    /// Advanced on every wake-up of the cycle thread (telegram or not).
    pub heartbeat: Arc<AtomicU64>,
    /// One record per answered telegram, for the recorder; `None`: not recorded.
    pub records: Option<rtrb::Producer<CycleRecord>>,
    /// Records the recorder's ring had no room for.
    pub records_dropped: Arc<AtomicU64>,
    /// The restart-state record, rewritten in place after every reply.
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

impl Responder {
    /// A responder without an event consumer.
    pub fn new(endpoint: RsiEndpoint, sensor: SensorSource) -> Self {
        Self {
            endpoint,
            sensor,
            turnaround: Turnaround::new(),
            events: None,
            telemetry: None,
            heartbeat: Arc::new(AtomicU64::new(0)),
            records: None,
            records_dropped: Arc::new(AtomicU64::new(0)),
            state: None,
            sensor_unusable: 0,
            virtual_samples: 0,
        }
    }

    /// One datagram or framed document from `from`, received at `t_rx`.
    pub fn offer(&mut self, t_rx: u64, from: SocketAddr, bytes: &[u8]) -> Offered {
        self.endpoint.offer(t_rx, from, bytes)
    }

    /// The batch's reply into `out`, if any (the sensor is read only then).
    pub fn answer(&mut self, t_rx: u64, out: &mut Vec<u8>) -> Option<Answer> {
        // A virtual environment is evaluated on this very telegram's RIst.
        let (input, health) = self.sensor.read_for(t_rx, self.endpoint.pending());
        let answer = self.endpoint.answer(t_rx, &input, out);
        if answer.is_some_and(|a| a.new_session) {
            self.sensor.request_restart();
        }
        // Before the reply leaves: a process killed between here and the send
        // leaves a record one step ahead of what the robot applies, which the
        // successor's first reply (a hold) and the reply guard both absorb.
        if answer.is_some()
            && let Some(rec) = self.state.as_mut()
            && let Some(snap) = self.endpoint.snapshot(rec.boot_id, t_rx)
        {
            rec.writer.write(rec.file.bytes_mut(), &snap);
        }
        if answer.is_some() {
            if !input.usable {
                self.sensor_unusable += 1;
            }
            if let Some(t) = &self.telemetry {
                let (_, output) = self.endpoint.last();
                let [x, y, z, ..] = output.absolute;
                t.store_control(&ControlTelemetry {
                    force_n: output.force,
                    setpoint: output.setpoint,
                    correction_norm_mm: (x * x + y * y + z * z).sqrt(),
                });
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
                        age_ns: Some(0),
                        fresh: input.usable,
                    });
                }
            }
        }
        answer
    }

    /// The reply left (`sent`), or the OS refused it: account for it.
    pub fn sent(&mut self, sent: bool) {
        if sent {
            let (ns, _late) = self.endpoint.replied(now_ns());
            self.turnaround.record(ns);
            if let Some(t) = &self.telemetry {
                t.record_turnaround(ns);
            }
        } else {
            self.endpoint.note_send_error();
        }
        if let Some(record) = self.endpoint.take_record()
            && let Some(ring) = self.records.as_mut()
            && ring.push(record).is_err()
        {
            self.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if let Some(t) = &self.telemetry {
            t.store_rsi(&RsiCounters::from_stats(
                &self.endpoint.session_stats(),
                &self.endpoint.stats(),
            ));
        }
    }

    /// A clean stop: if no session can be running any more (the controller
    /// has been silent for the restart gap), the record is cleared, so the next
    /// start is a normal one; otherwise it stays for a successor to resume (or
    /// to be fail-stop on, once stale).
    pub fn close_state(&mut self, now_ns: u64) {
        if let Some(rec) = self.state.as_mut()
            && self.endpoint.controller_silent(now_ns)
        {
            rec.file.bytes_mut().fill(0);
        }
    }

    /// After each wake-up: the heartbeat advances and queued events move to
    /// the control plane's ring (drop and count when it is full, never block).
    pub fn tick(&mut self) {
        self.heartbeat.fetch_add(1, Ordering::Relaxed);
        if let Some(t) = &self.telemetry {
            let now = now_ns();
            t.beat(now);
            t.store_session_active(self.endpoint.session_active(now));
            t.store_fail_stop(self.endpoint.fail_stop_active(now));
            // Also while nothing is sent (fail-stop counts unanswered telegrams).
            t.store_rsi(&RsiCounters::from_stats(
                &self.endpoint.session_stats(),
                &self.endpoint.stats(),
            ));
        }
        while let Some(ev) = self.endpoint.poll_event() {
            if let Some(t) = &self.telemetry {
                t.observe_event(&ev);
            }
            if let Some(sink) = self.events.as_mut() {
                sink.emit(ev);
            }
        }
    }

    /// Events the control plane's ring had no room for.
    pub fn events_dropped(&self) -> u64 {
        self.events.as_ref().map_or(0, EventSink::dropped)
    }
}
