//! The gateway stops RSI itself when holding is no longer safe: the reply
//! carries `Stop` = 1 and the reason in `EStr`, and the mock KR C2 stops RSI
//! the way the controller's STOP object would.

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::{RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::ft::Wrench;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams, ReplyOutcome, StopReason};

fn run(sets: &[&str], sensor: impl Fn(u64) -> SensorInput) -> (MockKrc, Vec<String>) {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    // Lockstep without a clock (now = 0): no IPOC clock check.
    let mut all: Vec<String> = vec![
        "sensor.processing.tare.at_start=false".into(),
        "rsi.clock_check=false".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    let cfg = GatewayConfig::load(Path::new("rsi_configs/gateway/damping.toml"), &all).unwrap();
    let mut e = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
    let (mut tel, mut out) = (Vec::new(), Vec::new());
    let mut replies = Vec::new();
    for k in 0..200u64 {
        if mock.tick(&mut tel).is_none() {
            break;
        }
        e.exchange(0, SIMULATED_CONTROLLER, &tel, &mut sensor(k), &mut out);
        replies.push(String::from_utf8(out.clone()).unwrap());
        assert_eq!(mock.on_reply(&out), ReplyOutcome::Applied);
    }
    (mock, replies)
}

#[test]
fn a_sensor_that_goes_stale_stops_rsi_after_max_hold() {
    let free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    let (mock, replies) = run(&["sensor.max_hold=\"120ms\""], |k| {
        if k < 20 {
            free
        } else {
            SensorInput {
                usable: false,
                ..free
            }
        }
    });
    assert_eq!(mock.stop_reason(), Some(&StopReason::StopRequested));
    let last = replies.last().unwrap();
    assert!(last.contains("<Stop>1</Stop>"), "{last}");
    assert!(last.contains("sensor.max_hold"), "{last}");
    assert!(replies[5].contains("<Stop>0</Stop>"));
    // Held for 120 ms = 10 cycles, stopped in the 11th unusable one.
    assert_eq!(replies.len(), 20 + 11);
}

#[test]
fn a_force_above_max_force_stops_rsi_at_once() {
    let free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    let (mock, replies) = run(&["control.limits.max_force=80.0"], |k| {
        // Default mounting: pressing down reads sensor Fz = +F.
        let fz = if k < 30 { 0.0 } else { 90.0 };
        SensorInput {
            wrench: Some(Wrench::from([0.0, 0.0, fz, 0.0, 0.0, 0.0])),
            ..free
        }
    });
    assert_eq!(mock.stop_reason(), Some(&StopReason::StopRequested));
    assert_eq!(replies.len(), 31);
    assert!(replies.last().unwrap().contains("max_force"));
}
