//! `serve` ↔ `mock-krc` over real loopback sockets (UDP and TCP), lockstep:
//! zero late, every IPOC echoed, and the mock robot's pose under a scripted
//! correction step equals the analytic response of the plant model.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use forcegate::config::{CorrectionMode, GatewayConfig};
use forcegate::gateway::server::Gateway;
use forcegate::harness::mock_krc::{self as mock_io, MockRun};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::sim::plant::step_response;
use forcegate::time::Mono;

const CYCLES: u64 = 1200;
const STEP_Z: f64 = -2.0;

fn gateway_config(mode: &str) -> GatewayConfig {
    let text = format!(
        r#"
[rsi]
correction = "{mode}"
# The mock runs in lockstep, faster than real time: no IPOC clock check.
clock_check = false
[rsi.realtime]
fifo_priority = 0
lock_memory = false
[[script]]
at = "1200ms"
correction = [0.0, 0.0, {STEP_Z}, 0.0, 0.0, 0.0]
"#
    );
    GatewayConfig::parse(&text, "test", Path::new("."), &[]).expect("test config")
}

struct Trace {
    ipocs: Vec<u64>,
    answered: Vec<bool>,
    z: Vec<f64>,
    corr_z: Vec<f64>,
}

fn run(
    ethernet: &str,
    mode: CorrectionMode,
    mode_name: &str,
) -> (Trace, MockKrc, forcegate::gateway::server::ServeReport) {
    let rsi = RsiConfig::load(Path::new(ethernet)).expect("ethernet config");
    let cfg = gateway_config(mode_name);
    let listen: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let gw = Gateway::start(&cfg, &rsi, Some(listen)).expect("gateway starts");
    let params = MockParams {
        correction: mode,
        ..MockParams::default()
    };
    let mut mock = MockKrc::new(&rsi, params).expect("mock");
    let run = MockRun {
        gateway: gw.local_addr(),
        protocol: rsi.protocol,
        lockstep: true,
        cycle: Duration::from_millis(12),
        cycles: Some(CYCLES),
        reply_timeout: Duration::from_secs(5),
    };
    let stop = AtomicBool::new(false);
    let mut trace = Trace {
        ipocs: vec![],
        answered: vec![],
        z: vec![],
        corr_z: vec![],
    };
    let report = mock_io::run(&mut mock, &run, &stop, |x| {
        trace.ipocs.push(x.ipoc);
        trace.answered.push(x.answered);
        trace.z.push(x.mock.actual_pose()[2]);
        trace.corr_z.push(x.mock.correction()[2]);
    })
    .expect("mock runs");
    assert!(
        report.invalid_messages.is_empty(),
        "invalid replies: {:?}",
        report.invalid_messages
    );
    let gw_report = gw.stop().expect("gateway report");
    (trace, mock, gw_report)
}

fn check(trace: &Trace, mock: &MockKrc, gw: &forcegate::gateway::server::ServeReport) {
    let stats = mock.stats();
    assert_eq!(stats.sent, CYCLES);
    assert_eq!(stats.replies, CYCLES, "every telegram answered");
    assert_eq!(stats.late, 0);
    assert_eq!(stats.invalid, 0);
    assert!(trace.answered.iter().all(|&a| a));
    assert_eq!(gw.session.answered, CYCLES);
    assert_eq!(gw.session.missed, 0);
    assert_eq!(gw.endpoint.invalid, 0);
    // IPOC is a millisecond timestamp advancing by the cycle.
    assert!(trace.ipocs.windows(2).all(|w| w[1] == w[0] + 12));

    // The scripted step starts at robot time 1.2 s = cycle 100; the mock
    // applies it from the next tick on, through the exact plant model.
    let k0 = trace
        .corr_z
        .iter()
        .position(|&c| c != 0.0)
        .expect("step applied");
    assert_eq!(k0, 100, "step applied at the scripted cycle");
    let params = MockParams::default();
    let start_z = params.start_pose[2];
    for (k, &z) in trace.z.iter().enumerate().skip(k0 + 1) {
        let t = (k - k0) as f64 * 0.012;
        let expected = start_z + STEP_Z * step_response(&params.plant, t);
        let err = (z - expected).abs();
        // Within 1 % of the step (the reply carries 4 decimals).
        assert!(
            err <= 0.01 * STEP_Z.abs(),
            "cycle {k}: z {z} vs analytic {expected}"
        );
    }
    let final_z = *trace.z.last().unwrap();
    assert!((final_z - (start_z + STEP_Z)).abs() < 0.01 * STEP_Z.abs());
}

#[test]
fn udp_lockstep_absolute() {
    let (trace, mock, gw) = run(
        "rsi_configs/krc2/ethernet_udp.xml",
        CorrectionMode::Absolute,
        "absolute",
    );
    check(&trace, &mock, &gw);
}

#[test]
fn udp_lockstep_relative() {
    let (trace, mock, gw) = run(
        "rsi_configs/krc2/ethernet_udp.xml",
        CorrectionMode::Relative,
        "relative",
    );
    check(&trace, &mock, &gw);
}

#[test]
fn tcp_lockstep_absolute() {
    let (trace, mock, gw) = run(
        "rsi_configs/krc2/ethernet_tcp.xml",
        CorrectionMode::Absolute,
        "absolute",
    );
    check(&trace, &mock, &gw);
    assert_eq!(gw.tcp.map(|t| t.connections), Some(1));
}

#[test]
fn krc4_udp_lockstep() {
    let (trace, mock, gw) = run(
        "rsi_configs/krc4/ethernet.xml",
        CorrectionMode::Absolute,
        "absolute",
    );
    check(&trace, &mock, &gw);
}

/// One stray telegram one millisecond after a real one (a second tool on the
/// cell network replaying IPOC + 1) must not change the time base: the law's
/// dt stays one cycle, no phantom gaps.
#[test]
fn a_stray_ipoc_plus_one_does_not_speed_up_the_law() {
    use forcegate::cycle::SensorInput;
    use forcegate::cycle::endpoint::{RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::ft::Wrench;
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/damping.toml"),
        // Lockstep without a clock (now = 0): no IPOC clock check.
        &[
            "sensor.processing.tare.at_start=false".into(),
            "rsi.clock_check=false".into(),
        ],
    )
    .unwrap();
    let mut e = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    let mut out = Vec::new();
    let tel = |ipoc: u64| {
        format!(
            "<Rob TYPE=\"KUKA\"><RIst X=\"0\" Y=\"0\" Z=\"0\" A=\"0\" B=\"0\" C=\"0\"/><IPOC>{ipoc}</IPOC></Rob>"
        )
    };
    let mut ipocs: Vec<u64> = (0..40).map(|k| 10_000 + 12 * k).collect();
    ipocs.insert(10, 10_000 + 12 * 9 + 1);
    let mut z = Vec::new();
    for ipoc in ipocs {
        e.exchange(
            Mono::from_ns(0),
            SIMULATED_CONTROLLER,
            tel(ipoc).as_bytes(),
            &mut free,
            &mut out,
        );
        z.push(e.last().1.absolute[2]);
    }
    // Free-space damping approaches at Ẋ_d·d/d_free = 10 mm/s: 0.12 mm per cycle.
    let steps: Vec<f64> = z.windows(2).map(|w| w[0] - w[1]).collect();
    assert!(steps.iter().all(|s| (s - 0.12).abs() < 1e-9), "{steps:?}");
    assert_eq!(e.session_stats().missed, 0);
}
