//! "Press with 30 N": the robot program writes the setpoint into a telegram
//! field (`Tech.C11` in the shipped Ethernet configs) and the gateway's law uses
//! it, overriding the configured one.

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::ft::Wrench;
use forcegate::rsi::config::RsiConfig;
use forcegate::time::Mono;

fn telegram(ipoc: u64, c11: f64) -> String {
    format!(
        "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"0.0\" C=\"0.0\"/>\
<Tech C11=\"{c11}\" C12=\"1\"/><IPOC>{ipoc}</IPOC></Rob>"
    )
}

#[test]
fn explicit_i_takes_its_force_setpoint_from_tech_c11() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/explicit_i.toml"),
        &[
            "control.setpoint_source=\"Tech.C11\"".into(),
            "sensor.processing.tare.at_start=false".into(),
            // Telegrams without a clock (now = 0): no IPOC clock check.
            "rsi.clock_check=false".into(),
        ],
    )
    .unwrap();
    let mut e = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut out = Vec::new();
    let mut free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    for (k, f) in [(0u64, 30.0), (1, 30.0), (2, 12.5)] {
        assert_eq!(
            e.exchange(
                Mono::from_ns(0),
                SIMULATED_CONTROLLER,
                telegram(1_000 + 12 * k, f).as_bytes(),
                &mut free,
                &mut out
            ),
            Handled::Reply
        );
        assert_eq!(e.last().1.setpoint, f, "cycle {k}");
    }
}

#[test]
fn an_undeclared_setpoint_field_is_a_config_error() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/explicit_i.toml"),
        &["control.setpoint_source=\"Tech.C99\"".into()],
    )
    .unwrap();
    let err = RsiEndpoint::new(&rsi, &cfg)
        .err()
        .expect("undeclared field rejected")
        .to_string();
    assert!(err.contains("Tech.C99"), "{err}");
}

#[test]
fn the_robot_program_switches_the_law_off_and_on_with_tech_c12() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/damping.toml"),
        &[
            "control.enable_source=\"Tech.C12\"".into(),
            "sensor.processing.tare.at_start=false".into(),
            // Telegrams without a clock (now = 0): no IPOC clock check.
            "rsi.clock_check=false".into(),
        ],
    )
    .unwrap();
    let mut e = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut out = Vec::new();
    let mut free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    let tel = |ipoc: u64, on: u8| {
        format!(
            "<Rob TYPE=\"KUKA\"><RIst X=\"500.0\" Y=\"0.0\" Z=\"800.0\" A=\"0.0\" B=\"0.0\" C=\"0.0\"/>\
<Tech C11=\"0\" C12=\"{on}\"/><IPOC>{ipoc}</IPOC></Rob>"
        )
    };
    let mut z = Vec::new();
    for (k, on) in [1u8, 1, 0, 0, 1].iter().enumerate() {
        e.exchange(
            Mono::from_ns(0),
            SIMULATED_CONTROLLER,
            tel(1_000 + 12 * k as u64, *on).as_bytes(),
            &mut free,
            &mut out,
        );
        z.push(e.last().1.absolute[2]);
    }
    // Free-space damping moves −Z while on; off holds exactly.
    assert!(z[1] < z[0]);
    assert_eq!(z[2], z[1]);
    assert_eq!(z[3], z[1]);
    assert!(z[4] < z[3]);
}

/// A setpoint outside the law's range (damping: |Ẋ_d| ≤ control.limits.max_rate)
/// is refused for that telegram — the last valid one is held — counted per
/// telegram, and announced once when the refusals begin and once when they end.
#[test]
fn an_out_of_range_setpoint_is_held_counted_and_announced_once() {
    use forcegate::cycle::event::EventKind;
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(
        Path::new("rsi_configs/gateway/damping.toml"),
        &[
            "control.setpoint_source=\"Tech.C11\"".into(),
            "sensor.processing.tare.at_start=false".into(),
            "rsi.clock_check=false".into(),
        ],
    )
    .unwrap();
    let bound = cfg.control.limits.max_rate;
    assert_eq!(cfg.control.setpoint_bound(), bound);
    let mut e = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut out = Vec::new();
    let free = SensorInput {
        wrench: Some(Wrench::ZERO),
        samples: 10,
        usable: true,
    };
    // 15 (what a KRL programmer thinking in N would write) is a valid Ẋ_d;
    // 75, -75 and a corrupted 1e308 are beyond max_rate = 50 mm/s.
    let sent = [8.0, 15.0, 75.0, -75.0, 1e308, 12.0, 75.0];
    let held = [8.0, 15.0, 15.0, 15.0, 15.0, 12.0, 12.0];
    let mut inbox = (free, Vec::new());
    for (k, (&v, &want)) in sent.iter().zip(&held).enumerate() {
        let t = telegram(1_000 + 12 * k as u64, v);
        assert_eq!(
            e.exchange(
                Mono::from_ns(0),
                SIMULATED_CONTROLLER,
                t.as_bytes(),
                &mut inbox,
                &mut out
            ),
            Handled::Reply
        );
        assert_eq!(e.last().1.setpoint, want, "telegram {k} ({v})");
        assert_eq!(e.last().1.setpoint_refused, v.abs() > bound, "{k}");
    }
    assert_eq!(e.stats().setpoints_refused, 4);
    let mut refused = Vec::new();
    let mut accepted = Vec::new();
    for ev in inbox.1 {
        match ev.kind {
            EventKind::SetpointRefused {
                ipoc,
                value,
                bound: b,
            } => {
                assert_eq!(b, bound);
                assert!(ev.kind.to_string().contains("-50..50"), "{}", ev.kind);
                refused.push((ipoc, value));
            }
            EventKind::SetpointAccepted { ipoc, value } => accepted.push((ipoc, value)),
            _ => {}
        }
    }
    assert_eq!(refused, [(1_024, 75.0), (1_072, 75.0)]);
    assert_eq!(accepted, [(1_060, 12.0)]);
}
