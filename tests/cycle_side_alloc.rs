//! Proof that what the cycle thread calls to publish its state never
//! allocates: the telemetry stores and the event sink, including a push into a
//! full ring. A counting global allocator records allocations made by this
//! test's thread while the calls run.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use forcegate::cycle::StopReason;
use forcegate::cycle::counters::RsiCounters;
use forcegate::cycle::event::{EventKind, GatewayEvent};
use forcegate::cycle::event_ring::event_ring;
use forcegate::gateway::control_plane::telemetry::{
    ControlTelemetry, SensorTelemetry, Telemetry, TelemetryInfo,
};
use forcegate::time::Mono;

use common::alloc;

#[global_allocator]
static GLOBAL: alloc::Counting = alloc::Counting;

#[test]
fn publishing_cycle_state_never_allocates() {
    let telemetry = Telemetry::new(TelemetryInfo {
        law: "damping".into(),
        rsi_cycle: Duration::from_millis(4),
        sensor_required: true,
    });
    let (mut sink, _source) = event_ring(8);
    let peer: SocketAddr = "127.0.0.1:6008".parse().unwrap();
    let events = [
        EventKind::SessionStarted {
            peer,
            ipoc: 1,
            restart: false,
        },
        EventKind::Gap { ipoc: 5, missed: 2 },
        EventKind::SafetyStop {
            ipoc: 9,
            reason: StopReason::SensorStale,
            rsi_stop: true,
        },
        EventKind::StopCleared { ipoc: 10 },
        EventKind::LawEnabled {
            ipoc: 11,
            enabled: false,
        },
        EventKind::Stranger { from: peer },
    ];

    alloc::set_counting(true);
    for i in 0..1_000u64 {
        telemetry.beat(forcegate::time::Mono::from_ns(i * 4_000_000));
        telemetry.store_rsi(&RsiCounters {
            telegrams: i,
            answered: i,
            ..RsiCounters::default()
        });
        telemetry.record_turnaround(forcegate::time::Nanos::from_ns(i * 20_000));
        telemetry.store_sensor(&SensorTelemetry {
            samples: i * 4,
            lost: 0,
            stale: 0,
            age_ns: Some(forcegate::time::Nanos::from_ns(300_000)),
            fresh: true,
        });
        telemetry.store_control(&ControlTelemetry {
            force_n: 49.8,
            setpoint: 50.0,
            correction_norm_mm: i as f64 * 1e-3,
        });
        let kind = events[(i as usize) % events.len()];
        let ev = GatewayEvent {
            at_ns: Mono::from_ns(i),
            kind,
        };
        telemetry.observe_event(&ev);
        // Nobody drains: after 8 the ring is full and pushes drop and count.
        sink.emit(ev);
    }
    alloc::set_counting(false);

    assert_eq!(alloc::allocations(), 0, "the cycle side allocated");
    assert_eq!(sink.dropped(), 1_000 - 8);
    assert_eq!(telemetry.snapshot().turnaround.count(), 1_000);
}

/// The flight recorder's hand-off on the cycle side: the endpoint's record
/// of each answered telegram taken and pushed into the recorder's ring, the
/// sensor's samples and the events pushed into theirs — with the recorder
/// thread running (it formats and writes on its own thread) and with a full
/// ring that drops and counts.
#[test]
fn the_recorder_hand_off_never_allocates() {
    use forcegate::config::GatewayConfig;
    use forcegate::cycle::endpoint::{RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::cycle::record::CycleRecord;
    use forcegate::ft::client::RecordFate;
    use forcegate::ft::{SampleRecord, Wrench};
    use forcegate::record::{Metadata, Recorder, RecorderConfig};
    use forcegate::rsi::config::RsiConfig;
    use forcegate::sim::mock_krc::{MockKrc, MockParams};

    let rsi =
        RsiConfig::parse(include_str!("../rsi_configs/krc2/ethernet_udp.xml"), "krc2").unwrap();
    let gw = GatewayConfig::default();
    let mut endpoint = RsiEndpoint::new(&rsi, &gw).unwrap();
    // Nobody answers this mock: it must not give up on the missing replies.
    let params = MockParams {
        max_late_consecutive: u32::MAX,
        max_late_percent: 100.0,
        ..MockParams::default()
    };
    let mut mock = MockKrc::new(&rsi, params).unwrap();
    let telegrams: Vec<Vec<u8>> = (0..1_100)
        .map(|_| {
            let mut t = Vec::new();
            mock.tick(&mut t);
            t
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("forcegate-alloc-{}", std::process::id()));
    // A file target's directory must exist (a missing one is refused).
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("alloc.mcap");
    let (recorder, taps) = Recorder::start(
        RecorderConfig::to_file(path, &gw),
        Metadata::new("test", &gw, ""),
    )
    .unwrap();
    // A ring nobody drains: full after 4, then every push drops and counts.
    let (full, _keep) = rtrb::RingBuffer::<CycleRecord>::new(4);
    let forcegate::record::RecorderTaps {
        cycle_records,
        mut sensor_records,
        events,
    } = taps;
    // The endpoint's flow hands this the restart-state record (issue 16),
    // the cycle records and the events.
    let mut io = HandOff {
        state: vec![0u8; forcegate::cycle::restart::RECORD_LEN],
        writer: forcegate::cycle::restart::RecordWriter::default(),
        ring: cycle_records,
        full,
        full_dropped: 0,
        counted: 0,
        events,
    };
    let mut step = |i: usize, io: &mut HandOff| {
        let now = i as u64 * 12_000_000;
        if let Ok(reply) =
            endpoint.handle(Mono::from_ns(now), SIMULATED_CONTROLLER, &telegrams[i], io)
        {
            reply.sent(Mono::from_ns(now + 30_000));
        }
        for s in 0..4u32 {
            let sample = SampleRecord {
                t_ns: Mono::from_ns(now + u64::from(s) * 3_000_000),
                rdt_sequence: i as u32 * 4 + s,
                ft_sequence: i as u32 * 4 + s,
                status: 0,
                wrench: Wrench::ZERO,
                fate: RecordFate::Accepted,
                usable: true,
            };
            let _ = sensor_records.push(sample);
        }
    };
    for i in 0..100 {
        step(i, &mut io);
    }
    alloc::set_counting(true);
    for i in 100..1_100 {
        step(i, &mut io);
    }
    alloc::set_counting(false);
    assert_eq!(alloc::allocations(), 0, "the hand-off allocated");
    let answered = io.counted;
    assert!(answered >= 1_000);
    assert_eq!(io.full_dropped, answered - 4);
    let stats = recorder.stop().unwrap();
    assert_eq!(stats.failed, None);
    assert_eq!(stats.cycles + stats.dropped.cycles, answered);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The recorder's side of the endpoint's flow in `serve`, by hand.
struct HandOff {
    state: Vec<u8>,
    writer: forcegate::cycle::restart::RecordWriter,
    ring: (
        rtrb::Producer<forcegate::cycle::record::CycleRecord>,
        std::sync::Arc<std::sync::atomic::AtomicU64>,
    ),
    full: rtrb::Producer<forcegate::cycle::record::CycleRecord>,
    full_dropped: u64,
    counted: u64,
    events: forcegate::cycle::event_ring::EventSink,
}

impl forcegate::cycle::endpoint::CycleIo for HandOff {
    fn sensor(
        &mut self,
        _now: Mono,
        _pending: Option<&forcegate::cycle::endpoint::Pending>,
    ) -> forcegate::cycle::SensorInput {
        forcegate::cycle::SensorInput::NONE
    }
    fn state_boot(&self) -> Option<u64> {
        Some(1)
    }
    fn persist(&mut self, snapshot: &forcegate::cycle::restart::Snapshot) {
        self.writer.write(&mut self.state, snapshot);
    }
    fn record(&mut self, record: &forcegate::cycle::record::CycleRecord) {
        self.counted += 1;
        let (ring, dropped) = &mut self.ring;
        if ring.push(*record).is_err() {
            dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        if self.full.push(*record).is_err() {
            self.full_dropped += 1;
        }
    }
    fn event(&mut self, event: GatewayEvent) {
        self.events.emit(event);
    }
}
