//! `forcegate demo`: the whole exchange in one process over loopback with the
//! embedded default — the gateway answering a mock KR C2 in real time (12 ms
//! cycle, absolute-deadline pacing) under a scripted correction profile —
//! then a short result table.

use std::net::SocketAddr;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Result;

use forcegate::config::GatewayConfig;
use forcegate::gateway::mock_krc::{self as mock_io, MockRun};
use forcegate::gateway::server::Gateway;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::mock_krc::{MockKrc, MockParams};
use forcegate::sim::plant::step_response;

const ETHERNET: &str = include_str!("../../rsi_configs/krc2/ethernet_udp.xml");
const GATEWAY: &str = r#"
[rsi]
listen = "127.0.0.1:0"
correction = "absolute"
[rsi.realtime]
fifo_priority = 0
lock_memory = false

# A 1 mm step down along Z at 0.5 s, as a commissioning check would do.
[[script]]
at = "500ms"
correction = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
"#;

/// Runs the demo for `duration` of robot time.
pub fn run(duration: Duration) -> Result<ExitCode> {
    let rsi = RsiConfig::parse(ETHERNET, "embedded rsi_configs/krc2/ethernet_udp.xml")?;
    let cfg = GatewayConfig::parse(GATEWAY, "embedded demo config", Path::new("."), &[])?;
    let gw = Gateway::start(&cfg, &rsi, None)?;
    let params = MockParams::default();
    let cycle = Duration::from_millis(params.cycle_ms);
    let plant = params.plant;
    let start_z = params.start_pose[2];
    let mut mock = MockKrc::new(&rsi, params)?;
    let cycles = (duration.as_secs_f64() / cycle.as_secs_f64()).ceil() as u64;
    let run = MockRun {
        gateway: gw.local_addr(),
        protocol: rsi.protocol,
        lockstep: false,
        cycle,
        cycles: Some(cycles),
        reply_timeout: Duration::from_secs(1),
    };
    let stop = AtomicBool::new(false);
    eprintln!(
        "demo: gateway on {} ↔ mock KR C2 ({:?}, {} ms cycle), {} cycles, scripted −1 mm Z step at 0.5 s",
        gw.local_addr(),
        rsi.protocol,
        cycle.as_millis(),
        cycles
    );
    // The step's first telegram: the gateway's clock starts at the first
    // telegram; record where the robot's commanded Z first changed.
    let mut step_at: Option<u64> = None;
    let mut k = 0u64;
    let mut worst_err = 0.0f64;
    let report = mock_io::run(&mut mock, &run, &stop, |x| {
        k += 1;
        if step_at.is_none() && x.mock.correction()[2] != 0.0 {
            step_at = Some(k);
        }
        if let Some(k0) = step_at {
            let t = (k - k0) as f64 * cycle.as_secs_f64();
            let expected = start_z - step_response(&plant, t);
            worst_err = worst_err.max((x.mock.actual_pose()[2] - expected).abs());
        }
    })?;
    let stats = mock.stats();
    let gw_report = gw.stop()?;
    let pose = mock.actual_pose();
    let t = &gw_report.turnaround;
    println!(
        "forcegate demo — gateway ↔ mock KR C2 over loopback ({})",
        addr_kind(run.gateway)
    );
    println!("  {:<34} {:>12}", "cycles (telegrams sent)", stats.sent);
    println!("  {:<34} {:>12}", "replies applied", stats.replies);
    println!(
        "  {:<34} {:>12}",
        "late replies (robot's count)", stats.late
    );
    println!(
        "  {:<34} {:>12}",
        "late replies (gateway's count)", gw_report.session.late
    );
    println!("  {:<34} {:>9.1} µs", "turnaround p50", t.p50_us);
    println!("  {:<34} {:>9.1} µs", "turnaround p99", t.p99_us);
    println!("  {:<34} {:>9.1} µs", "turnaround max", t.max_us);
    println!(
        "  {:<34} X {:.3}  Y {:.3}  Z {:.3}  A {:.3}  B {:.3}  C {:.3}",
        "final pose (mm, deg)", pose[0], pose[1], pose[2], pose[3], pose[4], pose[5]
    );
    println!(
        "  {:<34} {:>9.4} mm",
        "max |Z − analytic plant response|", worst_err
    );
    for m in &report.invalid_messages {
        println!("  invalid reply: {m}");
    }
    if let Some(r) = mock.stop_reason() {
        for line in r.controller_messages() {
            println!("  KRC: {line}");
        }
        return Ok(ExitCode::from(1));
    }
    let ok = stats.replies > 0 && step_at.is_some();
    Ok(if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn addr_kind(a: SocketAddr) -> String {
    a.to_string()
}
