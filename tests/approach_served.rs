//! The lead-compensated approach and the online identification served over loopback:
//! the shipped damping config (approach on) in a real `Gateway` (RSI thread + RDT
//! sensor client) against the simulated cell (mock KR C2 + RDT emulator) in real time,
//! the gateway's `cycle_records` ring drained into the `RecordEstimator` the way
//! `serve`'s control plane can.
//!
//! The served path sees the force about one sensor sample later than lockstep and
//! runs under real-time jitter, so the bounds are the physical bound rather
//! than the lockstep numbers; no wall-clock quantity is asserted.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use forcegate::config::GatewayConfig;
use forcegate::cycle::record::CycleRecord;
use forcegate::cycle::record_estimator::RecordEstimator;
use forcegate::gateway::server::{Attachments, Gateway};
use forcegate::harness::sim_cell::{self, Sensor};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::scenario::Scenario;

/// The shipped damping config on an ephemeral loopback port, without real-time privileges.
fn served_damping() -> GatewayConfig {
    GatewayConfig::load(
        Path::new("rsi_configs/gateway/damping.toml"),
        &[
            "rsi.listen=\"127.0.0.1:0\"".into(),
            "rsi.realtime.fifo_priority=0".into(),
            "rsi.realtime.lock_memory=false".into(),
        ],
    )
    .unwrap()
}

/// A `Gateway` for `cfg` whose cycle records go to the returned ring (8192 records,
/// the ones it has no room for counted in `dropped`).
fn start_with_cycle_records(
    cfg: &GatewayConfig,
    rsi: &RsiConfig,
    dropped: Arc<AtomicU64>,
) -> (Gateway, rtrb::Consumer<CycleRecord>) {
    let (producer, consumer) = rtrb::RingBuffer::<CycleRecord>::new(8192);
    let gw = Gateway::start_with(
        cfg,
        rsi,
        None,
        &forcegate::platform::shutdown::Shutdown::new(),
        Attachments {
            cycle_records: Some((producer, dropped)),
            ..Attachments::default()
        },
    )
    .unwrap();
    (gw, consumer)
}

#[test]
fn served_damping_lands_without_impact_and_identifies_the_robot() {
    let mut cfg = served_damping();
    assert!(cfg.control.approach.enabled, "shipped with the approach on");
    let mut s = Scenario::load(
        Path::new("rsi_configs/scenarios/approach_fast_paper.toml"),
        &[
            "duration=\"4s\"".into(),
            "robot.max_late_consecutive=1000".into(),
            "robot.max_late_percent=100.0".into(),
        ],
    )
    .unwrap();
    s.control = cfg.control.clone();
    s.sensor.processing = cfg.sensor.processing.clone();
    s.sensor.processing.contact_direction = s.control.contact_direction;
    let rsi = RsiConfig::load(cfg.rsi.ethernet_config.as_ref().unwrap()).unwrap();
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let sensor = Sensor::start(&s, any).unwrap();
    cfg.sensor.address = Some(sensor.local_addr());
    let dropped = Arc::new(AtomicU64::new(0));
    let (gw, mut consumer) = start_with_cycle_records(&cfg, &rsi, dropped.clone());
    let done = Arc::new(AtomicBool::new(false));
    let identifier = {
        let (done, control) = (done.clone(), cfg.control.clone());
        std::thread::spawn(move || {
            let mut est = RecordEstimator::new(&control, 0.012);
            loop {
                while let Ok(r) = consumer.pop() {
                    est.feed(&r);
                }
                if done.load(Ordering::Relaxed) {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            est
        })
    };
    let stop = AtomicBool::new(false);
    let cell = sim_cell::run(&s, &rsi, gw.local_addr(), &sensor, &stop);
    let report = gw.stop().unwrap();
    done.store(true, Ordering::Relaxed);
    let est = identifier.join().unwrap();
    drop(sensor);
    let cell = cell.unwrap();
    let m = &cell.metrics;
    let e = est.estimate();
    eprintln!(
        "served: peak {:.2} N, final {:.2} N, contact {:?} s, mock {:?}, records {} (dropped {}), estimate {e:?}",
        m.peak_force_n,
        m.final_force_n,
        m.time_to_contact_s,
        cell.mock,
        est.records(),
        dropped.load(Ordering::Relaxed)
    );
    assert_eq!(cell.stopped, None);
    assert_eq!(report.endpoint.invalid, 0);
    // The bound on the paper cell: F_d + c_E·v·(T_d + 24 ms) ≈ 99 N; the
    // uncompensated impact is ≈ 230 N.
    assert!(
        m.peak_force_n <= 50.0 + 82.0 * 10.0 * 0.060,
        "{}",
        m.peak_force_n
    );
    assert!(m.time_to_contact_s.is_some());
    // The robot's lag from the served records, within 10 % (T_d within a cycle).
    let t = e.time_constant.expect("T_Rob identified").value;
    let td = e.dead_time.expect("T_d identified").value;
    assert!((t - 0.5).abs() <= 0.05, "T_Rob {t}");
    assert!((td - 0.036).abs() <= 0.012, "T_d {td}");
    // c_E over sockets pairs each force with a RIst some sensor samples older or
    // newer depending on scheduling: it read 70.8 N/mm once under a parallel
    // `cargo test` at load 6–8 (10 % was exceeded by that alone). Within 20 % here;
    // the 10 % bound is the deterministic lockstep tests' (tests/identification.rs).
    let c = e.stiffness.expect("c_E identified").value;
    assert!((c - 82.0).abs() <= 16.4, "c_E {c}");
}

/// `forcegate identify` served: the commissioning move as the gateway's script, the
/// records from its ring, a simulated robot (T_Rob 0.65 s, T_d 60 ms) over loopback.
#[test]
fn served_commissioning_move_identifies_the_robot() {
    let mut cfg = served_damping();
    let n = forcegate::ident::direction::direction(&cfg.control);
    cfg.script = forcegate::sim::commissioning_move::script(&cfg.control.identification, n, 0.012);
    let s = Scenario::load(
        Path::new("rsi_configs/scenarios/approach_fast_paper.toml"),
        &[
            "duration=\"2.3s\"".into(),
            "robot.time_constant=\"650ms\"".into(),
            "robot.dead_time=\"60ms\"".into(),
            "robot.max_late_consecutive=1000".into(),
            "robot.max_late_percent=100.0".into(),
        ],
    )
    .unwrap();
    let rsi = RsiConfig::load(cfg.rsi.ethernet_config.as_ref().unwrap()).unwrap();
    let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
    let sensor = Sensor::start(&s, any).unwrap();
    let (gw, mut consumer) = start_with_cycle_records(&cfg, &rsi, Arc::new(AtomicU64::new(0)));
    let stop = AtomicBool::new(false);
    let cell = sim_cell::run(&s, &rsi, gw.local_addr(), &sensor, &stop).unwrap();
    gw.stop().unwrap();
    let mut est = RecordEstimator::new(&cfg.control, 0.012);
    while let Ok(r) = consumer.pop() {
        est.feed(&r);
    }
    let e = est.estimate();
    eprintln!("served commissioning: {e:?}, mock {:?}", cell.mock);
    assert_eq!(cell.stopped, None);
    let t = e.time_constant.expect("T_Rob identified").value;
    let td = e.dead_time.expect("T_d identified").value;
    assert!((t - 0.65).abs() <= 0.065, "T_Rob {t}");
    assert!(
        (td - 0.060).abs() <= 0.006 && (td - 0.060).abs() <= 0.012,
        "T_d {td}"
    );
    assert_eq!(e.delay_cycles, Some(5));
}
