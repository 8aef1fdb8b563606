//! Emulator ↔ SensorClient over 127.0.0.1 with every injected fault, and a scripted
//! sensor for forged and implausible records. Bounded waits only.

use std::net::SocketAddr;
use std::time::Duration;

use forcegate::ft::Wrench;
use forcegate::ft::client::RecordFate;
use forcegate::ft::rdt::{Calibration, Command, Record};
use forcegate::ft::{SampleRecord, health::HealthConfig, health::UsabilityPolicy};
use forcegate::gateway::sensor::{
    SensorClient, SensorConfig, SensorError, SensorHandle, SensorReading,
};
use forcegate::platform::clock;
use forcegate::sim::ft_device::{DeviceConfig, Fault};
use forcegate::time::Nanos;
use tokio::runtime::Runtime;

mod common;
use common::{Emu, FakeSensor};

/// Counts the allocations of the thread that turned counting on (the cycle thread's
/// side must allocate nothing).
#[global_allocator]
static GLOBAL: common::alloc::Counting = common::alloc::Counting;

/// Starts a client on `rt` with no recorder.
fn start(rt: &Runtime, config: SensorConfig) -> Result<(SensorClient, SensorHandle), SensorError> {
    SensorClient::start(config, rt.handle(), None)
}

fn start_emu(config: DeviceConfig) -> Emu {
    Emu::start(config, 42)
}

fn device() -> DeviceConfig {
    DeviceConfig {
        initial_ft_sequence: 1_000_000,
        ..DeviceConfig::default()
    }
}

fn client(addr: SocketAddr) -> SensorConfig {
    SensorConfig {
        // loopback under a loaded CI box: be lenient about freshness
        health: HealthConfig {
            policy: UsabilityPolicy {
                stale_after_ns: Nanos::from_millis(100),
                ..Default::default()
            },
            ..Default::default()
        },
        ..SensorConfig::new(addr)
    }
}

const W: Wrench = Wrench::from_arrays([1.0, -2.0, 3.0], [0.1, -0.2, 0.3]);

/// Polls `read` until `pred` holds, for at most 5 s; fails with `what` otherwise.
fn wait_for(
    h: &mut SensorHandle,
    what: &str,
    mut pred: impl FnMut(&SensorReading) -> bool,
) -> SensorReading {
    let deadline = clock::now() + Nanos::from_millis(5_000);
    loop {
        let r = h.read(clock::now());
        if pred(&r) {
            return r;
        }
        assert!(
            clock::now() < deadline,
            "timed out waiting for {what}; last {r:?}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn close(a: &Wrench, b: &Wrench, tol: f64) -> bool {
    a.to_array()
        .iter()
        .zip(b.to_array())
        .all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn streams_exact_values_mean_and_reader_never_blocks() {
    let rt = common::runtime();
    let emu = start_emu(device());
    emu.wrench.set(W);
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    let r = wait_for(&mut h, "a usable sample", |r| r.usable);
    assert!(close(&r.latest.unwrap().wrench, &W, 1e-6));
    // mean since previous read
    h.read(clock::now());
    let r = wait_for(&mut h, "samples in the mean", |r| r.count > 0);
    assert!(close(&r.mean.unwrap(), &W, 1e-6), "{:?}", r.mean);
    // The reader loops freely; every sample is counted exactly once across reads.
    let start = h.read(clock::now()).health.received;
    let mut total = 0u64;
    for _ in 0..200_000 {
        let r = h.read(clock::now());
        total += u64::from(r.count);
        if let Some(m) = r.mean {
            assert!(close(&m, &W, 1e-6));
        }
    }
    let r = h.read(clock::now());
    total += u64::from(r.count);
    let end = r.health.received;
    assert_eq!(
        total,
        end - start,
        "sum of per-read counts = samples received"
    );
    assert_eq!(r.health.lost, 0);
    c.stop().unwrap();
}

#[test]
fn software_tare_and_hardware_bias() {
    let rt = common::runtime();
    let config = DeviceConfig {
        offset: Wrench::from([5.0, 0.0, -1.0, 0.0, 0.02, 0.0]),
        ..device()
    };
    let emu = start_emu(config);
    emu.wrench.set(W);
    let (c, mut h) = start(
        &rt,
        SensorConfig {
            tare_samples: 20,
            ..client(emu.addr)
        },
    )
    .unwrap();
    let expected_tare = W + config.offset;
    assert!(close(&h.tare(), &expected_tare, 1e-6), "{:?}", h.tare());
    let r = wait_for(&mut h, "usable", |r| r.usable);
    assert!(close(&r.latest.unwrap().wrench, &Wrench::ZERO, 1e-6));
    c.stop().unwrap();

    let (c, mut h) = start(
        &rt,
        SensorConfig {
            hardware_bias: true,
            ..client(emu.addr)
        },
    )
    .unwrap();
    let r = wait_for(&mut h, "usable", |r| r.usable);
    assert_eq!(r.latest.unwrap().wrench, Wrench::ZERO, "device-side bias");
    emu.wrench
        .set(W + Wrench::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
    let r = wait_for(&mut h, "the 1 N step", |r| {
        r.latest.is_some_and(|s| s.wrench.force[0] > 0.5)
    });
    assert!(close(
        &r.latest.unwrap().wrench,
        &Wrench::from([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        1e-6
    ));
    c.stop().unwrap();
}

#[test]
fn tare_timeout_names_the_address() {
    let rt = common::runtime();
    // A socket that never answers.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap();
    let err = start(
        &rt,
        SensorConfig {
            tare_samples: 10,
            startup_timeout: Duration::from_millis(200),
            ..SensorConfig::new(addr)
        },
    )
    .err()
    .unwrap();
    assert!(
        matches!(err, SensorError::TareTimeout { got: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains(&addr.to_string()));
}

#[test]
fn dropped_records_are_counted_lost() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::DropFraction(0.3));
    let r = wait_for(&mut h, "losses", |r| r.health.lost >= 20);
    assert_eq!(r.health.out_of_order, 0);
    emu.control.inject(Fault::DropFraction(0.0));
    c.stop().unwrap();
}

#[test]
fn silence_goes_stale_then_recovers() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::Silence {
        duration_ns: Nanos::from_ns(400_000_000),
    });
    let r = wait_for(&mut h, "stale", |r| {
        !r.usable && r.health.age_ns.is_some_and(|a| a > Nanos::from_millis(100))
    });
    assert!(
        r.latest.is_some(),
        "the last sample is kept but marked unusable"
    );
    let r = wait_for(&mut h, "recovery", |r| r.usable && r.health.lost > 0);
    assert!(r.health.reconnects >= 1, "start re-sent during silence");
    c.stop().unwrap();
}

#[test]
fn status_error_is_flagged_and_unusable() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::StatusError {
        status: 0x8000_0004,
        duration_ns: Nanos::from_ns(300_000_000),
    });
    let r = wait_for(&mut h, "status flagged", |r| {
        r.health.last_status == 0x8000_0004
    });
    assert!(!r.usable);
    assert!(r.health.status_errors > 0);
    let r = wait_for(&mut h, "clean again", |r| r.usable);
    assert_eq!(r.health.last_status, 0);
    // the latched monitor condition is a warning and stays usable
    emu.control.inject(Fault::LatchMonitor);
    let r = wait_for(&mut h, "latched", |r| r.health.last_status == 0x8001_0000);
    let r = if r.usable {
        r
    } else {
        wait_for(&mut h, "usable", |r| r.usable)
    };
    assert!(r.health.status_warnings > 0);
    c.stop().unwrap();
}

#[test]
fn freeze_is_an_ft_stall() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::Freeze {
        duration_ns: Nanos::from_ns(300_000_000),
    });
    let r = wait_for(&mut h, "stall", |r| r.health.ft_stalled);
    // Reported, but fresh records stay usable (fresh + clean + finite).
    assert!(r.usable);
    assert!(r.health.ft_stalls >= 1);
    let r = wait_for(&mut h, "unfrozen", |r| !r.health.ft_stalled);
    assert!(r.usable);
    c.stop().unwrap();
}

#[test]
fn device_restart_recovered_by_resend() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::Restart);
    let r = wait_for(&mut h, "restart detected and streaming again", |r| {
        r.health.device_restarts >= 1 && r.usable
    });
    assert!(r.health.reconnects >= 1);
    assert!(r.latest.unwrap().ft_sequence < 1_000_000);
    assert_eq!(r.health.ft_backward, 0);
    assert!(!r.bias_lost, "no device bias was used");
    c.stop().unwrap();
}

#[test]
fn device_restart_after_hardware_bias_latches_unusable() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(
        &rt,
        SensorConfig {
            hardware_bias: true,
            ..client(emu.addr)
        },
    )
    .unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    emu.control.inject(Fault::Restart);
    let r = wait_for(&mut h, "bias lost", |r| r.bias_lost);
    assert!(!r.usable);
    let r = wait_for(&mut h, "fresh data after the restart", |r| {
        r.health.age_ns.is_some_and(|a| a < Nanos::from_millis(50)) && r.health.device_restarts >= 1
    });
    assert!(!r.usable && r.bias_lost, "stays unusable");
    c.stop().unwrap();
}

#[test]
fn buffered_mode_decodes_every_record() {
    let rt = common::runtime();
    let config = DeviceConfig {
        records_per_packet: 8,
        calibration: Calibration::new(1000.0, 1000.0).unwrap(),
        ..device()
    };
    let emu = start_emu(config);
    emu.wrench.set(W);
    let (c, mut h) = start(
        &rt,
        SensorConfig {
            stream_command: Command::StartBuffered,
            calibration: config.calibration,
            ..client(emu.addr)
        },
    )
    .unwrap();
    let r = wait_for(&mut h, "100 records", |r| r.health.received >= 100);
    assert_eq!(r.health.out_of_order, 0);
    assert_eq!(r.health.malformed, 0);
    c.stop().unwrap();
}

#[test]
fn takeover_by_another_client_is_survived() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    // A probe takes the stream over (one client at a time); once it is done the device
    // is silent for us until our re-sent start command takes it back.
    let report = forcegate::harness::ft_probe::probe(
        emu.addr,
        &forcegate::harness::ft_probe::ProbeOptions {
            count: 5,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(!report.samples.is_empty());
    let r = wait_for(&mut h, "stream taken back", |r| {
        r.usable && r.health.reconnects >= 1
    });
    assert_eq!(r.health.out_of_order, 0);
    c.stop().unwrap();
}

/// A record of a device that has been up for a while, with `force_x` N (1e6 counts/N).
fn record(rdt: u32, force_x: f64) -> Record {
    Record {
        rdt_sequence: rdt,
        ft_sequence: 1_000_000 + rdt,
        status: 0,
        counts: [(force_x * 1e6) as i32, 0, 0, 0, 0, 0],
    }
}

/// Pops everything the recorder ring holds.
fn drain(ring: &mut rtrb::Consumer<SampleRecord>) -> Vec<SampleRecord> {
    std::iter::from_fn(|| ring.pop().ok()).collect()
}

/// A scripted sensor and a client pinned to it, with a recorder ring; the start command
/// has been received.
fn scripted(
    rt: &Runtime,
) -> (
    FakeSensor,
    SocketAddr,
    SensorClient,
    SensorHandle,
    rtrb::Consumer<SampleRecord>,
) {
    let sensor = FakeSensor::bind();
    let (ring, consumer) = rtrb::RingBuffer::new(4096);
    let (c, h) = SensorClient::start(client(sensor.addr), rt.handle(), Some(ring)).unwrap();
    let (req, from) = sensor.request();
    assert_eq!(req.command, Command::StartRealtime);
    assert_eq!(
        from,
        c.local_addr(),
        "the client sends from its pinned socket"
    );
    (sensor, from, c, h, consumer)
}

#[test]
fn a_forged_stream_from_the_sensor_ip_on_another_port_is_never_used() {
    let rt = common::runtime();
    let (sensor, to, c, mut h, mut ring) = scripted(&rt);
    // Same IP as the sensor, another port: plausible records (the next rdt_sequence,
    // a fresh ft_sequence) that read 999 N, interleaved with the genuine 5 N stream.
    let forger = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let forge = |rdt| {
        let mut out = Vec::new();
        forcegate::ft::rdt::encode_records(&[record(rdt, 999.0)], &mut out);
        forger.send_to(&out, to).unwrap();
    };
    for i in 1..=200 {
        forge(i);
        sensor.send(to, &[record(i, 5.0)]);
        forge(i + 1);
    }
    let r = wait_for(&mut h, "the genuine stream", |r| {
        assert!(
            r.latest.is_none_or(|s| s.wrench.force[0] == 5.0),
            "forged value presented: {r:?}"
        );
        r.health.received >= 200
    });
    // The kernel dropped every forged datagram: the client never even decoded one.
    assert_eq!(r.health.received, 200, "{:?}", r.health);
    assert_eq!(
        (r.health.foreign, r.health.lost, r.health.out_of_order),
        (0, 0, 0)
    );
    assert_eq!(r.latest.unwrap().rdt_sequence, 200);
    let seen = drain(&mut ring);
    assert_eq!(seen.len(), 200);
    assert!(
        seen.iter()
            .all(|s| s.wrench.force[0] == 5.0 && s.fate == RecordFate::Accepted)
    );
    c.stop().unwrap();
}

#[test]
fn one_record_with_a_huge_rdt_sequence_does_not_derail_the_genuine_stream() {
    let rt = common::runtime();
    let (sensor, to, c, mut h, mut ring) = scripted(&rt);
    for i in 1..=20 {
        sensor.send(to, &[record(i, 5.0)]);
    }
    // Forged or corrupted: 2^30, and later 2^31, ahead of the stream.
    let mut forged = record(1 << 30, 0.0);
    sensor.send(to, &[forged]);
    for i in 21..=60 {
        sensor.send(to, &[record(i, 5.0)]);
    }
    forged.rdt_sequence = 1 << 31;
    sensor.send(to, &[forged]);
    for i in 61..=100 {
        sensor.send(to, &[record(i, 5.0)]);
    }
    let r = wait_for(&mut h, "all 102 records", |r| r.health.received >= 102);
    let hs = r.health;
    assert_eq!(
        (hs.suspect, hs.out_of_order, hs.lost, hs.resyncs),
        (2, 0, 0, 0),
        "{hs:?}"
    );
    assert_eq!(r.latest.unwrap().rdt_sequence, 100);
    assert_eq!(r.latest.unwrap().wrench.force[0], 5.0);
    assert!(r.usable, "the stream stays usable: {r:?}");
    let seen = drain(&mut ring);
    let suspects: Vec<u32> = seen
        .iter()
        .filter(|s| s.fate == RecordFate::Suspect)
        .map(|s| s.rdt_sequence)
        .collect();
    assert_eq!(suspects, [1 << 30, 1 << 31]);
    assert_eq!(seen.iter().filter(|s| s.usable).count(), 100);
    c.stop().unwrap();
    until_stop(&sensor);
}

#[test]
fn stop_sends_stop_to_the_sensor() {
    let rt = common::runtime();
    let (sensor, to, c, mut h, _ring) = scripted(&rt);
    sensor.send(to, &[record(1, 1.0)]);
    c.wait_streaming(Duration::from_secs(5)).unwrap();
    assert!(h.read(clock::now()).latest.is_some());
    c.stop().unwrap();
    until_stop(&sensor);
}

/// Reads requests until Stop (the backoff may have re-sent the start command meanwhile,
/// since the scripted sensor went quiet); fails if none comes within 5 s.
fn until_stop(sensor: &FakeSensor) {
    for _ in 0..1000 {
        match sensor.request().0.command {
            Command::Stop => return,
            c => assert!(c.starts_stream(), "unexpected {c:?}"),
        }
    }
    panic!("no Stop among 1000 requests");
}

#[test]
fn silent_for_1_2_s_then_back_and_a_new_session_restarts_the_stream() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(
        &rt,
        SensorConfig {
            max_hold: Some(Duration::from_millis(500)),
            ..client(emu.addr)
        },
    )
    .unwrap();
    c.wait_streaming(Duration::from_secs(5)).unwrap();
    emu.control.inject(Fault::Silence {
        duration_ns: Nanos::from_ns(1_200_000_000),
    });
    wait_for(&mut h, "silence past 1 s", |r| {
        !r.usable
            && r.health
                .age_ns
                .is_some_and(|a| a > Nanos::from_millis(1_000))
    });
    let r = wait_for(&mut h, "the stream back", |r| r.usable);
    let hs = r.health;
    assert!(
        hs.reconnects >= 1,
        "start re-sent during the silence: {hs:?}"
    );
    assert!(hs.lost > 0, "the silence is a gap: {hs:?}");
    assert_eq!(
        (hs.suspect, hs.out_of_order, hs.resyncs),
        (0, 0, 0),
        "{hs:?}"
    );
    // A new RSI session: the start command goes out at once and a new stream (numbered
    // from 1; the old one is past 1,200) flows.
    let before = hs.stream_restarts;
    h.request_restart();
    let r = wait_for(&mut h, "the new stream", |r| {
        r.usable
            && r.health.stream_restarts > before
            && r.latest.is_some_and(|s| s.rdt_sequence < 1000)
    });
    assert_eq!(r.health.out_of_order, 0, "{:?}", r.health);
    c.stop().unwrap();
    let device = emu.stop();
    assert!(device.ignored_requests >= 1, "{device:?}");
}

#[test]
fn request_restart_brings_a_stopped_stream_back_without_the_backoff() {
    let rt = common::runtime();
    let emu = start_emu(device());
    // A backoff that never fires within the test: only request_restart can help.
    let (c, mut h) = start(
        &rt,
        SensorConfig {
            backoff_initial: Duration::from_secs(3600),
            backoff_max: Duration::from_secs(3600),
            ..client(emu.addr)
        },
    )
    .unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    // The device reboots and streams nothing until asked.
    emu.control.inject(Fault::Restart);
    wait_for(&mut h, "stale", |r| !r.usable);
    h.request_restart();
    let r = wait_for(&mut h, "streaming after the restart request", |r| {
        r.usable && r.health.device_restarts >= 1
    });
    assert_eq!(
        r.health.reconnects, 0,
        "the backoff never fired: {:?}",
        r.health
    );
    assert_eq!(r.health.stream_restarts, 2, "{:?}", r.health);
    c.stop().unwrap();
}

#[test]
fn every_decoded_record_is_offered_to_the_recorder_and_a_full_ring_is_counted() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (ring, mut consumer) = rtrb::RingBuffer::new(16);
    let (c, mut h) = SensorClient::start(client(emu.addr), rt.handle(), Some(ring)).unwrap();
    let r = wait_for(&mut h, "100 records", |r| r.health.received >= 100);
    // Nobody popped: 16 kept, every other one dropped and counted, none waited for.
    assert_eq!(
        r.health.recorder_dropped,
        r.health.received - 16,
        "{:?}",
        r.health
    );
    let kept = drain(&mut consumer);
    assert_eq!(kept.len(), 16);
    assert!(
        kept.windows(2)
            .all(|w| w[1].rdt_sequence == w[0].rdt_sequence + 1)
    );
    assert!(kept.windows(2).all(|w| w[1].t_ns >= w[0].t_ns));
    c.stop().unwrap();
}

#[test]
fn waiting_for_the_stream_is_bounded_and_names_the_sensor() {
    let rt = common::runtime();
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap();
    let (c, _h) = start(&rt, SensorConfig::new(addr)).unwrap();
    let err = c.wait_streaming(Duration::from_millis(200)).unwrap_err();
    assert!(matches!(err, SensorError::NotStreaming { .. }), "{err}");
    assert!(err.to_string().contains(&addr.to_string()), "{err}");
    let err = rt
        .block_on(c.streaming(Duration::from_millis(100)))
        .unwrap_err();
    assert!(matches!(err, SensorError::NotStreaming { .. }), "{err}");
    c.stop().unwrap();

    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    rt.block_on(c.streaming(Duration::from_secs(5))).unwrap();
    assert!(h.read(clock::now()).latest.is_some());
    c.stop().unwrap();
}

#[test]
fn connection_refused_is_counted_and_the_client_keeps_asking() {
    let rt = common::runtime();
    // A port nobody listens on: every request earns an ICMP port unreachable.
    let addr = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap();
    let (c, mut h) = start(&rt, SensorConfig::new(addr)).unwrap();
    let r = wait_for(&mut h, "refusals and re-sends", |r| {
        r.health.refused >= 2 && r.health.stream_restarts >= 3
    });
    assert!(r.latest.is_none());
    c.stop().unwrap();
}

#[test]
fn read_and_request_restart_allocate_nothing() {
    let rt = common::runtime();
    let emu = start_emu(device());
    let (c, mut h) = start(&rt, client(emu.addr)).unwrap();
    wait_for(&mut h, "usable", |r| r.usable);
    let mut samples = 0u64;
    let allocations = common::alloc::during(|| {
        for i in 0..20_000 {
            let r = h.read(clock::now());
            samples += u64::from(r.count);
            if i % 5_000 == 0 {
                h.request_restart();
            }
        }
    });
    assert_eq!(allocations, 0, "the cycle thread's side allocated");
    wait_for(&mut h, "usable after the restarts", |r| r.usable);
    c.stop().unwrap();
    std::hint::black_box(samples);
}
