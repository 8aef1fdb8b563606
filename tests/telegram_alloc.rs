//! Proof that the per-cycle telegram path does not allocate: a counting
//! global allocator records allocations made by this test's thread while
//! ~1000 parse + encode cycles run after warm-up.

mod common;

use forcegate::rsi::{RsiConfig, TelegramEncoder, TelegramParser};
use forcegate::time::Mono;

use common::alloc;

#[global_allocator]
static GLOBAL: alloc::Counting = alloc::Counting;

/// The shipped laws (`rsi_configs/gateway/{law}.toml`), the config for
/// pressing while the robot moves (surface tracking) and the one that aligns a
/// flat tool (tool frame, torque laws on B and C).
const LAWS: [&str; 8] = [
    "none",
    "stiffness",
    "damping",
    "impedance",
    "explicit_p",
    "explicit_i",
    "follow_surface",
    "align_flat_tool",
];
const KRC2: &str = include_str!("../rsi_configs/krc2/ethernet_udp.xml");
const ROB: [&[u8]; 6] = [
    include_bytes!("../src/rsi/fixtures/rob_krc2_full.xml"),
    include_bytes!("../src/rsi/fixtures/rob_whitespace.xml"),
    include_bytes!("../src/rsi/fixtures/rob_unknown.xml"),
    include_bytes!("../src/rsi/fixtures/rob_missing_tech.xml"),
    include_bytes!("../src/rsi/fixtures/rob_ipoc_only.xml"),
    include_bytes!("../src/rsi/fixtures/rob_shuffled.xml"),
];
const REJECTED: [&[u8]; 4] = [
    include_bytes!("../src/rsi/fixtures/rej_nan.xml"),
    include_bytes!("../src/rsi/fixtures/rej_mismatched.xml"),
    include_bytes!("../src/rsi/fixtures/rej_entity.xml"),
    include_bytes!("../src/rsi/fixtures/rej_trailing.xml"),
];

#[test]
fn parse_and_encode_do_not_allocate_after_warm_up() {
    let config = RsiConfig::parse(KRC2, "ethernet_udp.xml").expect("shipped config parses");
    let send = config.send_layout();
    let receive = config.receive_layout();
    let rist_z = send.slot("RIst", Some("Z")).expect("RIst.Z");
    let estr = receive.slot("EStr", None).expect("EStr");
    let mut rob = TelegramParser::new(send.clone(), "Rob");
    let mut sen = TelegramParser::new(receive.clone(), "Sen");
    let mut reply = TelegramEncoder::new(receive.clone(), "Sen", "Type", &config.sentype, 4);
    let mut mock = TelegramEncoder::new(send.clone(), "Rob", "TYPE", "KUKA", 6);
    let mut correction = vec![0.0; receive.slots()];
    let mut state = vec![0.0; send.slots()];
    let mut out = Vec::new();
    let mut mock_out = Vec::new();
    let mut checksum = 0.0;

    let mut cycle = |i: usize, checksum: &mut f64| {
        // mock robot builds a telegram, gateway parses it and replies, mock validates
        state[rist_z] = 780.0 + i as f64 * 0.001;
        mock.encode_with_ipoc(1_000 + 12 * i as u64, &state, &mut mock_out);
        let t = rob.parse(&mock_out).expect("mock telegram parses");
        *checksum += t.value(rist_z).unwrap_or(0.0);
        correction[2] = -0.01 * (i % 100) as f64;
        correction[3] = if i % 7 == 0 { f64::NAN } else { 0.5 };
        reply.set_text(estr, if i % 2 == 0 { "ok & fine" } else { "<contact>" });
        reply.encode(t.ipoc_text(), &correction, &mut out);
        let r = sen.parse(&out).expect("reply parses");
        *checksum += r.value(2).unwrap_or(0.0) + r.text(estr).map_or(0, str::len) as f64;
        // fixtures with varied shapes, and rejected input
        let f = rob.parse(ROB[i % ROB.len()]).expect("fixture parses");
        *checksum += f.ipoc() as f64 + f.missing().count() as f64;
        let e = rob
            .parse(REJECTED[i % REJECTED.len()])
            .expect_err("fixture is rejected");
        *checksum += e.offset() as f64;
    };

    for i in 0..10 {
        cycle(i, &mut checksum);
    }
    alloc::set_counting(true);
    for i in 0..1000 {
        cycle(i, &mut checksum);
    }
    alloc::set_counting(false);
    let allocations = alloc::allocations();
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "allocations during 1000 warm cycles");
}

#[test]
fn the_counter_counts() {
    alloc::set_counting(true);
    let v: Vec<u8> = Vec::with_capacity(std::hint::black_box(16));
    alloc::set_counting(false);
    drop(v);
    assert!(alloc::allocations() >= 1);
}

/// The whole per-telegram cycle of `serve` — parse, session, tare, wrench
/// processing, law, limits, encode — allocates nothing in steady state, for
/// every shipped law. The mock controller and world produce the inputs
/// (outside the counted region).
#[test]
fn the_whole_cycle_does_not_allocate_for_any_law() {
    use forcegate::config::GatewayConfig;
    use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::sim::mock_krc::{MockKrc, MockParams};
    let rsi = RsiConfig::parse(KRC2, "krc2").unwrap();
    for law in LAWS {
        let path = std::path::PathBuf::from(format!("rsi_configs/gateway/{law}.toml"));
        let cfg = GatewayConfig::load(&path, &[]).unwrap();
        let mut endpoint = RsiEndpoint::new(&rsi, &cfg).unwrap();
        // follow_surface: the robot's own LIN over a rising slope while the
        // counted cycles run (6 s ..= 8.5 s: tracking learns and feeds forward).
        let moving = law == "follow_surface";
        let params = MockParams {
            path: moving.then(|| forcegate::sim::mock_krc::PathParams {
                distance: 100.0,
                speed: 50.0,
                delay: 5.5,
                ..Default::default()
            }),
            ..MockParams::default()
        };
        let mut mock = MockKrc::new(&rsi, params).unwrap();
        // align_flat_tool: a flat face on a plate tilted 10°, turning while counted.
        let tilted = law == "align_flat_tool";
        let env = forcegate::sim::environment::EnvironmentParams {
            surface: if tilted { 4.6 } else { 1.0 },
            profile: if moving || tilted {
                forcegate::sim::environment::Profile::Plane {
                    slope: if tilted { 10.0 } else { 5.0 },
                    tilt: 0.0,
                }
            } else {
                forcegate::sim::environment::Profile::Flat
            },
            ..Default::default()
        };
        let mut world = alloc::world(env, &cfg, &mock);
        if tilted {
            world = world.with_face_radius(25.0);
        }
        let mut telegram = Vec::with_capacity(4096);
        let mut reply = Vec::with_capacity(4096);
        let mut counted = 0u64;
        for k in 0..1500u64 {
            mock.tick(&mut telegram).unwrap();
            let mut input = world.sense(mock.actual_pose(), 0.012);
            let measure = k >= 500;
            let handled = alloc::counted(measure, || {
                endpoint.exchange(
                    Mono::from_ns(k * 12_000_000),
                    SIMULATED_CONTROLLER,
                    &telegram,
                    &mut input,
                    &mut reply,
                )
            });
            counted += u64::from(measure);
            assert_eq!(handled, Handled::Reply, "{law}: cycle {k}");
            mock.on_reply(&reply);
        }
        let allocations = alloc::take_allocations();
        assert_eq!(
            allocations, 0,
            "{law}: {allocations} allocations in {counted} cycles"
        );
    }
}

/// The same with the ROS-Industrial style axis-correction config: every law's
/// Cartesian correction is mapped to `AK` through the kinematics (Newton steps,
/// Jacobian, joint guard) without allocating, in both correction modes.
#[test]
fn the_axis_correction_cycle_does_not_allocate_for_any_law() {
    use forcegate::config::{CorrectionMode, GatewayConfig};
    use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::sim::mock_krc::{MockKrc, MockParams};
    let rsi = RsiConfig::parse(
        include_str!("../rsi_configs/krc2/ros_rsi_ethernet_ak.xml"),
        "krc2 ak",
    )
    .unwrap();
    for mode in [CorrectionMode::Absolute, CorrectionMode::Relative] {
        for law in LAWS {
            let path = std::path::PathBuf::from(format!("rsi_configs/gateway/{law}.toml"));
            let mut cfg = GatewayConfig::load(&path, &[]).unwrap();
            cfg.rsi.correction = mode;
            let mut endpoint = RsiEndpoint::new(&rsi, &cfg).unwrap();
            assert!(endpoint.max_axis_step().is_some(), "{law}: AK mode");
            let mut mock = MockKrc::new(
                &rsi,
                MockParams {
                    correction: mode,
                    ..MockParams::default()
                },
            )
            .unwrap();
            let env = forcegate::sim::environment::EnvironmentParams {
                surface: 1.0,
                ..Default::default()
            };
            let mut world = alloc::world(env, &cfg, &mock);
            let mut telegram = Vec::with_capacity(4096);
            let mut reply = Vec::with_capacity(4096);
            let mut moved = false;
            for k in 0..1500u64 {
                mock.tick(&mut telegram).unwrap();
                let mut input = world.sense(mock.actual_pose(), 0.012);
                let handled = alloc::counted(k >= 500, || {
                    endpoint.exchange(
                        Mono::from_ns(k * 12_000_000),
                        SIMULATED_CONTROLLER,
                        &telegram,
                        &mut input,
                        &mut reply,
                    )
                });
                assert_eq!(handled, Handled::Reply, "{law} {mode:?}: cycle {k}");
                mock.on_reply(&reply);
                moved |= mock.correction().iter().any(|v| *v != 0.0);
            }
            assert_eq!(mock.stop_reason(), None, "{law} {mode:?}");
            // `none` sends zeros; damping approaches at Ẋ_d from free space.
            if law == "none" || law == "damping" {
                assert_eq!(moved, law == "damping", "{law} {mode:?}: AK applied");
            }
            let allocations = alloc::take_allocations();
            assert_eq!(
                allocations, 0,
                "{law} {mode:?}: {allocations} allocations in 1000 AK cycles"
            );
        }
    }
}

/// The whole cycle with `[rsi.status]` writing all four status fields
/// (`ethernet_udp_status.xml`): computing and encoding them allocates nothing,
/// for every shipped law, and the mock reads them.
#[test]
fn the_status_fields_do_not_allocate_for_any_law() {
    use forcegate::config::{GatewayConfig, StatusSection};
    use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::sim::mock_krc::{MockKrc, MockParams};
    let rsi = RsiConfig::parse(
        include_str!("../rsi_configs/krc2/ethernet_udp_status.xml"),
        "krc2 status",
    )
    .unwrap();
    for law in LAWS {
        let path = std::path::PathBuf::from(format!("rsi_configs/gateway/{law}.toml"));
        let mut cfg = GatewayConfig::load(&path, &[]).unwrap();
        cfg.rsi.status = StatusSection {
            in_contact: Some("Fg.Contact".into()),
            in_tolerance: Some("Fg.Tol".into()),
            law_active: Some("Fg.Law".into()),
            stop_code: Some("Fg.Code".into()),
            tolerance: 5.0,
        };
        let mut endpoint = RsiEndpoint::new(&rsi, &cfg).unwrap();
        let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
        let env = forcegate::sim::environment::EnvironmentParams {
            surface: 1.0,
            ..Default::default()
        };
        let mut world = alloc::world(env, &cfg, &mock);
        let mut telegram = Vec::with_capacity(4096);
        let mut reply = Vec::with_capacity(4096);
        let mut law_active = 0u32;
        for k in 0..1500u64 {
            mock.tick(&mut telegram).unwrap();
            let mut input = world.sense(mock.actual_pose(), 0.012);
            let handled = alloc::counted(k >= 500, || {
                endpoint.exchange(
                    Mono::from_ns(k * 12_000_000),
                    SIMULATED_CONTROLLER,
                    &telegram,
                    &mut input,
                    &mut reply,
                )
            });
            assert_eq!(handled, Handled::Reply, "{law}: cycle {k}");
            mock.on_reply(&reply);
            law_active += u32::from(mock.received("Fg.Law") == Some(1.0));
        }
        let allocations = alloc::take_allocations();
        assert_eq!(allocations, 0, "{law}: {allocations} allocations");
        assert_eq!(mock.received("Fg.Code"), Some(0.0), "{law}");
        // `none` never runs a law; the force laws do.
        assert_eq!(law_active == 0, law == "none", "{law}: {law_active}");
    }
}
