use super::*;
use crate::ft::rdt::decode_datagram;

const MS: u64 = 1_000_000;

fn req(cmd: Command, count: u32) -> [u8; 8] {
    Request::new(cmd, count).encode()
}

fn device(config: DeviceConfig) -> FtDevice<u8> {
    FtDevice::new(config, 7).unwrap()
}

/// Runs the device until `until_ns`, stepping time to each deadline as an I/O loop would;
/// returns (peer, records) per datagram.
fn run(d: &mut FtDevice<u8>, until_ns: u64, w: impl Fn(u64) -> Wrench) -> Vec<(u8, Vec<Record>)> {
    let mut out = Vec::new();
    let mut got = Vec::new();
    for _ in 0..100_000 {
        let Some(t) = d.next_deadline() else { break };
        if t > Mono::from_ns(until_ns) {
            break;
        }
        while let Some((peer, len)) = d.poll(t, |m| w(m.as_ns()), &mut out) {
            assert_eq!(len, out.len());
            got.push((peer, decode_datagram(&out).unwrap().collect()));
        }
    }
    got
}

fn fx(newtons: f64) -> impl Fn(u64) -> Wrench {
    move |_| Wrench::from([newtons, 0.0, 0.0, 0.0, 0.0, 0.0])
}

fn rdts(d: &[(u8, Vec<Record>)]) -> Vec<u32> {
    d.iter()
        .flat_map(|(_, r)| r.iter().map(|r| r.rdt_sequence))
        .collect()
}

#[test]
fn realtime_one_record_per_datagram_and_ft_rate() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    let got = run(&mut d, 9 * MS, fx(0.0));
    assert_eq!(got.len(), 10);
    assert!(got.iter().all(|(p, r)| *p == 1 && r.len() == 1));
    assert_eq!(rdts(&got), (1..=10).collect::<Vec<_>>());
    // 1 kHz output, 7 kHz internal: ft advances by 7 per record, from power-up (t = 0)
    let ft: Vec<u32> = got.iter().map(|(_, r)| r[0].ft_sequence).collect();
    assert_eq!(ft, (0..10).map(|k| 7 * k).collect::<Vec<_>>());
}

#[test]
fn second_client_takes_over() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    let a = run(&mut d, 4 * MS, fx(0.0));
    assert_eq!(rdts(&a), [1, 2, 3, 4, 5]);
    d.on_request(Mono::from_ns(5 * MS), 2, &req(Command::StartRealtime, 0))
        .unwrap();
    let b = run(&mut d, 9 * MS, fx(0.0));
    assert!(b.iter().all(|(p, _)| *p == 2), "old client gets nothing");
    assert_eq!(
        rdts(&b),
        [1, 2, 3, 4, 5],
        "rdt_sequence restarts per request"
    );
    // ft_sequence is not reset by the new request
    assert_eq!(b[0].1[0].ft_sequence, 35);
    assert_eq!(d.streaming_to(), Some(2));
}

#[test]
fn sample_count_stops_after_n() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 5))
        .unwrap();
    let got = run(&mut d, 100 * MS, fx(0.0));
    assert_eq!(rdts(&got), [1, 2, 3, 4, 5]);
    assert_eq!(d.next_deadline(), None);
    assert_eq!(d.streaming_to(), None);
}

#[test]
fn stop_ends_stream() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    d.on_request(Mono::from_ns(0), 3, &req(Command::Stop, 0))
        .unwrap();
    assert_eq!(d.next_deadline(), None);
    assert!(run(&mut d, 100 * MS, fx(0.0)).is_empty());
}

#[test]
fn buffered_packs_records_per_packet() {
    let config = DeviceConfig {
        records_per_packet: 10,
        ..DeviceConfig::default()
    };
    let mut d = device(config);
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartBuffered, 25))
        .unwrap();
    // the first datagram is due when its 10th record is sampled
    assert_eq!(d.next_deadline(), Some(Mono::from_ns(9 * MS)));
    let mut out = Vec::new();
    assert!(
        d.poll(Mono::from_ns(9 * MS - 1), |m| fx(0.0)(m.as_ns()), &mut out)
            .is_none()
    );
    let got = run(&mut d, 100 * MS, fx(0.0));
    let lens: Vec<usize> = got.iter().map(|(_, r)| r.len()).collect();
    assert_eq!(lens, [10, 10, 5]);
    assert_eq!(rdts(&got), (1..=25).collect::<Vec<_>>());
}

#[test]
fn calibrated_counts_offset_and_bias() {
    let config = DeviceConfig {
        calibration: Calibration::new(1000.0, 500.0).unwrap(),
        offset: Wrench::from([0.5, 0.0, 0.0, 0.0, 0.0, 0.25]),
        ..DeviceConfig::default()
    };
    let mut d = device(config);
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 1))
        .unwrap();
    let w = |_| Wrench::from([1.0, -2.0, 3.0, 0.1, -0.2, 0.3]);
    let got = run(&mut d, 10 * MS, w);
    assert_eq!(got[0].1[0].counts, [1500, -2000, 3000, 50, -100, 275]);
    // bias: subsequent output subtracts the raw reading at bias time
    d.on_request(Mono::from_ns(20 * MS), 1, &req(Command::SetSoftwareBias, 0))
        .unwrap();
    d.on_request(Mono::from_ns(20 * MS), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    let got = run(&mut d, 20 * MS, w);
    assert_eq!(got[0].1[0].counts, [0; 6]);
    let got = run(&mut d, 22 * MS, |_| {
        Wrench::from([3.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    });
    assert_eq!(got.last().unwrap().1[0].counts, [2000, 0, 0, 0, 0, 0]);
}

#[test]
fn saturation_clamps_and_flags() {
    let config = DeviceConfig {
        count_limit: 1000,
        ..DeviceConfig::default()
    };
    let mut d = device(config);
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 2))
        .unwrap();
    let got = run(&mut d, 10 * MS, |t| {
        let f = if t == 0 { -5.0 } else { 0.0005 };
        Wrench::from([f, 0.0, 0.0, 0.0, 0.0, 0.0])
    });
    assert_eq!(got[0].1[0].counts[0], -1000);
    assert_eq!(got[0].1[0].status, 0x8002_0000);
    assert_eq!(got[1].1[0].counts[0], 500);
    assert_eq!(got[1].1[0].status, 0);
}

#[test]
fn noise_is_seeded_and_gaussian_sized() {
    let config = DeviceConfig {
        noise_force_n: 0.1,
        noise_torque_nm: 0.0,
        output_rate_hz: 7000,
        ..DeviceConfig::default()
    };
    let collect = |seed| {
        let mut d: FtDevice<u8> = FtDevice::new(config, seed).unwrap();
        d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 4000))
            .unwrap();
        run(&mut d, u64::MAX, fx(0.0))
            .into_iter()
            .map(|(_, r)| r[0].counts)
            .collect::<Vec<_>>()
    };
    let a = collect(1);
    assert_eq!(a, collect(1));
    assert_ne!(a, collect(2));
    let n = a.len() as f64;
    let mean = a.iter().map(|c| f64::from(c[0])).sum::<f64>() / n;
    let var = a
        .iter()
        .map(|c| (f64::from(c[0]) - mean).powi(2))
        .sum::<f64>()
        / n;
    let std_n = var.sqrt() / 1e6;
    assert!((std_n - 0.1).abs() < 0.01, "std {std_n}");
    assert!(mean.abs() / 1e6 < 0.01);
    assert!(a.iter().all(|c| c[3] == 0), "no torque noise configured");
}

#[test]
fn drop_fraction_leaves_gaps() {
    let mut d = device(DeviceConfig::default());
    d.inject(Mono::from_ns(0), Fault::DropFraction(0.5));
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 1000))
        .unwrap();
    let got = rdts(&run(&mut d, u64::MAX, fx(0.0)));
    assert!(got.len() > 350 && got.len() < 650, "{}", got.len());
    assert!(got.windows(2).all(|w| w[1] > w[0]));
    assert_eq!(d.stats().records_dropped as usize, 1000 - got.len());
}

#[test]
fn silence_sends_nothing_ignores_requests_then_resumes() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    run(&mut d, 9 * MS, fx(0.0));
    d.inject(
        Mono::from_ns(10 * MS),
        Fault::Silence {
            duration_ns: Nanos::from_ns(20 * MS),
        },
    );
    assert!(run(&mut d, 29 * MS, fx(0.0)).is_empty());
    assert_eq!(
        d.on_request(Mono::from_ns(15 * MS), 2, &req(Command::StartRealtime, 0)),
        Ok(None)
    );
    let after = run(&mut d, 32 * MS, fx(0.0));
    assert!(after.iter().all(|(p, _)| *p == 1));
    assert_eq!(rdts(&after), [31, 32, 33], "stream kept counting");
}

#[test]
fn status_error_for_a_while() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    d.inject(
        Mono::from_ns(0),
        Fault::StatusError {
            status: 0x8000_0004,
            duration_ns: Nanos::from_ns(3 * MS),
        },
    );
    let st: Vec<u32> = run(&mut d, 5 * MS, fx(0.0))
        .iter()
        .map(|(_, r)| r[0].status)
        .collect();
    assert_eq!(st, [0x8000_0004, 0x8000_0004, 0x8000_0004, 0, 0, 0]);
}

#[test]
fn freeze_holds_ft_and_values() {
    let mut d = device(DeviceConfig::default());
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    d.inject(
        Mono::from_ns(0),
        Fault::Freeze {
            duration_ns: Nanos::from_ns(3 * MS),
        },
    );
    let got = run(&mut d, 4 * MS, |t| {
        Wrench::from([t as f64 * 1e-9, 0.0, 0.0, 0.0, 0.0, 0.0])
    });
    let ft: Vec<u32> = got.iter().map(|(_, r)| r[0].ft_sequence).collect();
    let fx: Vec<i32> = got.iter().map(|(_, r)| r[0].counts[0]).collect();
    assert_eq!(ft, [0, 0, 0, 21, 28]);
    assert_eq!(fx, [0, 0, 0, 3000, 4000]);
    assert_eq!(rdts(&got), [1, 2, 3, 4, 5]);
}

#[test]
fn restart_stops_stream_and_resets_ft() {
    let config = DeviceConfig {
        initial_ft_sequence: 1_000_000,
        ..DeviceConfig::default()
    };
    let mut d = device(config);
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    let before = run(&mut d, 10 * MS, fx(0.0));
    assert_eq!(before.last().unwrap().1[0].ft_sequence, 1_000_070);
    d.inject(Mono::from_ns(11 * MS), Fault::Restart);
    assert_eq!(d.next_deadline(), None);
    d.on_request(Mono::from_ns(12 * MS), 1, &req(Command::StartRealtime, 0))
        .unwrap();
    let after = run(&mut d, 12 * MS, fx(0.0));
    assert_eq!(after[0].1[0].rdt_sequence, 1);
    assert_eq!(after[0].1[0].ft_sequence, 7, "1 ms after the reboot");
}

#[test]
fn latch_and_reset() {
    let mut d = device(DeviceConfig::default());
    d.inject(Mono::from_ns(0), Fault::LatchMonitor);
    d.on_request(Mono::from_ns(0), 1, &req(Command::StartRealtime, 1))
        .unwrap();
    assert_eq!(run(&mut d, MS, fx(0.0))[0].1[0].status, 0x8001_0000);
    d.on_request(
        Mono::from_ns(2 * MS),
        1,
        &req(Command::ResetThresholdLatch, 0),
    )
    .unwrap();
    d.on_request(Mono::from_ns(2 * MS), 1, &req(Command::StartRealtime, 1))
        .unwrap();
    assert_eq!(run(&mut d, 3 * MS, fx(0.0))[0].1[0].status, 0);
}

#[test]
fn malformed_requests_rejected() {
    let mut d = device(DeviceConfig::default());
    assert!(
        d.on_request(Mono::from_ns(0), 1, &[0x12, 0x34, 0, 2])
            .is_err()
    );
    assert!(
        d.on_request(Mono::from_ns(0), 1, &[0, 0, 0, 2, 0, 0, 0, 0])
            .is_err()
    );
    assert_eq!(d.stats().rejected_requests, 2);
    assert_eq!(d.next_deadline(), None);
}

#[test]
fn config_ranges() {
    for c in [
        DeviceConfig {
            output_rate_hz: 7001,
            ..DeviceConfig::default()
        },
        DeviceConfig {
            records_per_packet: 41,
            ..DeviceConfig::default()
        },
        DeviceConfig {
            noise_force_n: -1.0,
            ..DeviceConfig::default()
        },
    ] {
        assert!(FtDevice::<u8>::new(c, 0).is_err());
    }
}
