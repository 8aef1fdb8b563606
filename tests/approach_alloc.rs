//! The cycle stays allocation free with the lead-compensated approach, the online
//! identification and the adaptive gains on: a counting global allocator records the
//! allocations of this test's thread while the whole per-telegram path runs through
//! the first contact — detection, the planned landing, the hold, the hand-over, the
//! identification of T_Rob, T_d and c_E and the gain re-designs they trigger.

mod common;

use common::alloc;

#[global_allocator]
static GLOBAL: alloc::Counting = alloc::Counting;

const KRC2: &str = include_str!("../rsi_configs/krc2/ethernet_udp.xml");

#[test]
fn approach_identification_and_adaptation_do_not_allocate() {
    use forcegate::config::GatewayConfig;
    use forcegate::cycle::endpoint::{Handled, RsiEndpoint, SIMULATED_CONTROLLER};
    use forcegate::rsi::RsiConfig;
    use forcegate::sim::mock_krc::{MockKrc, MockParams};
    use forcegate::time::Mono;
    let rsi = RsiConfig::parse(KRC2, "krc2").unwrap();
    for (law, surface) in [("damping", 3.0), ("explicit_i", 3.0), ("stiffness", 0.5)] {
        let path = std::path::PathBuf::from(format!("rsi_configs/gateway/{law}.toml"));
        let sets = [
            "control.adaptive=true".to_string(),
            // a cell the gateway does not expect: re-designs happen
            "cell.stiffness=40.0".to_string(),
        ];
        let cfg = GatewayConfig::load(&path, &sets).unwrap();
        assert!(cfg.control.approach.enabled && cfg.control.adaptive);
        let mut endpoint = RsiEndpoint::new(&rsi, &cfg).unwrap();
        let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
        let env = forcegate::sim::environment::EnvironmentParams {
            surface,
            stiffness: 150.0,
            ..Default::default()
        };
        let mut world = alloc::world(env, &cfg, &mock);
        let mut telegram = Vec::with_capacity(4096);
        let mut reply = Vec::with_capacity(4096);
        let mut counted = 0u64;
        let mut max_force = 0.0f64;
        let mut gains = Vec::with_capacity(2000);
        for k in 0..1500u64 {
            mock.tick(&mut telegram).unwrap();
            let mut input = world.sense(mock.actual_pose(), 0.012);
            max_force = max_force.max(world.true_force());
            let measure = k >= 20;
            let (handled, gain) = alloc::counted(measure, || {
                let handled = endpoint.exchange(
                    Mono::from_ns(k * 12_000_000),
                    SIMULATED_CONTROLLER,
                    &telegram,
                    &mut input,
                    &mut reply,
                );
                (handled, endpoint.last().1.gain)
            });
            counted += u64::from(measure);
            gains.push(gain);
            assert_eq!(handled, Handled::Reply, "{law}: cycle {k}");
            mock.on_reply(&reply);
        }
        let allocations = alloc::take_allocations();
        assert!(max_force > 5.0, "{law}: no contact in the counted window");
        let first = gains.first().copied().unwrap_or(0.0);
        assert!(
            gains.iter().any(|g| (g - first).abs() > 1e-6 * first.abs()),
            "{law}: the gain never changed"
        );
        assert_eq!(
            allocations, 0,
            "{law}: {allocations} allocations in {counted} cycles"
        );
    }
}
