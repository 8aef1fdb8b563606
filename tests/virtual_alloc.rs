//! Proof that the virtual environment's seam on the cycle path allocates
//! nothing: `RsiEndpoint::exchange` → `CycleIo::sensor` with the pending
//! telegram → `VirtualSensor::sense`, as the gateway's I/O side runs it every
//! telegram under `serve --virtual-environment`, counted after warm-up. The same run checks the
//! physics end to end: the shipped damping law presses at d·Ẋ_d = 50 N against
//! the shipped 82 N/mm virtual wall (lockstep, deterministic).

mod common;

use std::path::Path;

use forcegate::config::GatewayConfig;
use forcegate::cycle::SensorInput;
use forcegate::cycle::endpoint::{CycleIo, Pending, RsiEndpoint, SIMULATED_CONTROLLER};
use forcegate::rsi::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::sim::virtual_env::{VirtualEnvironment, VirtualSensor};
use forcegate::time::Mono;

use common::alloc;

#[global_allocator]
static GLOBAL: alloc::Counting = alloc::Counting;

/// The gateway's virtual sensor seam, as `GatewayIo` runs it.
struct Virtual(VirtualSensor);

impl CycleIo for Virtual {
    fn sensor(&mut self, _now: Mono, pending: Option<&Pending>) -> SensorInput {
        match pending {
            Some(p) => self.0.sense(&p.state, p.start_pose),
            None => SensorInput::NONE,
        }
    }
}

#[test]
fn the_virtual_environment_cycle_does_not_allocate_and_presses_at_50_n() {
    let rsi = RsiConfig::load(Path::new("rsi_configs/krc2/ethernet_udp.xml")).unwrap();
    let cfg = GatewayConfig::load(Path::new("rsi_configs/gateway/damping.toml"), &[]).unwrap();
    let file = VirtualEnvironment::load(Path::new("rsi_configs/virtual/wall_82.toml")).unwrap();
    let mut io = Virtual(VirtualSensor::new(&file, &cfg).unwrap());
    let mut endpoint = RsiEndpoint::new(&rsi, &cfg).unwrap();
    let mut mock = MockKrc::new(&rsi, MockParams::default()).unwrap();
    let mut telegram = Vec::with_capacity(4096);
    let mut reply = Vec::with_capacity(4096);
    let mut counted = 0u64;
    let mut forces = Vec::with_capacity(3000);
    for k in 0..3000u64 {
        mock.tick(&mut telegram).unwrap();
        let now = k * 12_000_000;
        let measure = k >= 1000;
        let answered = alloc::counted(measure, || {
            endpoint.exchange(
                Mono::from_ns(now),
                SIMULATED_CONTROLLER,
                &telegram,
                &mut io,
                &mut reply,
            )
        });
        counted += u64::from(measure);
        assert!(answered.replied(), "cycle {k}: {answered:?}");
        mock.on_reply(&reply);
        forces.push(endpoint.last().1.force);
    }
    let allocations = alloc::take_allocations();
    assert_eq!(
        allocations, 0,
        "{allocations} allocations in {counted} cycles"
    );
    // The last 2 s: d·Ẋ_d = 5 N·s/mm × 10 mm/s (eq. 8), RIst to 4 decimals.
    let tail = &forces[forces.len() - 167..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!((mean - 50.0).abs() < 0.1, "{mean} N");
    // The wall is 5 mm ahead: 0.5 s of free approach at 10 mm/s first.
    assert!(
        forces[..30].iter().all(|f| *f == 0.0),
        "{:?}",
        &forces[..30]
    );
}
