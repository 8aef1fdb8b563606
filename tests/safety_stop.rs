//! The gateway stops RSI itself when holding is no longer safe: the reply
//! carries `Stop` = 1 and the reason in `EStr`, and the mock KR C2 stops RSI
//! the way the controller's STOP object would.

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::cycle::SensorInput;
use forcegate::ft::Wrench;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::lockstep::{Delivered, Lockstep, Observer};
use forcegate::sim::mock_krc::{MockKrc, MockParams, ReplyOutcome, StopReason};
use forcegate::sim::scenario::Scenario;

/// The synthetic reading of every cycle in; every reply as the mock got it out.
struct Watch<F> {
    sensor: F,
    replies: Vec<String>,
}

impl<F: Fn(u64) -> SensorInput> Observer for Watch<F> {
    fn sense(&mut self, cycle: u64, input: &mut SensorInput) {
        *input = (self.sensor)(cycle);
    }
    fn delivered(&mut self, d: &Delivered<'_>) {
        self.replies
            .push(String::from_utf8(d.reply.to_vec()).unwrap());
        assert_eq!(*d.outcome, ReplyOutcome::Applied);
    }
}

fn run(sets: &[&str], sensor: impl Fn(u64) -> SensorInput) -> (MockKrc, Vec<String>) {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    // The sensor is synthetic: no IPOC clock check either.
    let mut all: Vec<String> = vec![
        "sensor.processing.tare.at_start=false".into(),
        "rsi.clock_check=false".into(),
    ];
    all.extend(sets.iter().map(|s| s.to_string()));
    let cfg = GatewayConfig::load(Path::new("rsi_configs/gateway/damping.toml"), &all).unwrap();
    let mut lockstep =
        Lockstep::new(&Scenario::default(), &rsi, &cfg, MockParams::default()).unwrap();
    let mut watch = Watch {
        sensor,
        replies: Vec::new(),
    };
    for k in 0..200u64 {
        if lockstep.step(k, &mut watch).unwrap().is_none() {
            break;
        }
    }
    (lockstep.mock, watch.replies)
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
