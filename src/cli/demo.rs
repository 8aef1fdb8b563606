//! `forcegate demo`: the whole loop in one process over loopback with the embedded
//! default scenario (`rsi_configs/scenarios/demo.toml`): the gateway serving the
//! scenario's law — the shipped damping law of `rsi_configs/gateway/damping.toml` —
//! against a mock KR C2 and an ATI RDT emulator that share one simulated cell: the
//! robot starts 5 mm above an 82 N/mm surface, approaches at 10 mm/s and presses with
//! d·Ẋ_d = 50 N. Real time, 12 ms cycle, absolute-deadline pacing. The served config
//! is the scenario's [`Scenario::gateway_config`], validated like `serve`'s.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;
use toml::Value;

use forcegate::config::{Ethernet, GatewayConfig, Layers, validate_serving};
use forcegate::gateway::server::{Attachments, Gateway};
use forcegate::harness::sim_cell::{self, Sensor};
use forcegate::record::{Metadata, Recorder, RecorderConfig};
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::scenario::Scenario;

use super::flags::{LogArgs, duration};

const ETHERNET: &str = include_str!("../../rsi_configs/krc2/ethernet_udp.xml");
const SCENARIO: &str = include_str!("../../rsi_configs/scenarios/demo.toml");
const SCENARIO_ORIGIN: &str = "embedded rsi_configs/scenarios/demo.toml";

/// `forcegate demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Robot time to run.
    #[arg(long, default_value = "8s", value_parser = duration)]
    pub duration: Duration,
    /// Record the run as MCAP into FILE (the same recorder as `serve`); checked
    /// before the run: a FILE that cannot be created (its directory missing, or it
    /// exists and no --force) is an error at once.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Let --record replace an existing FILE (without it an existing file is refused).
    #[arg(long, requires = "record")]
    pub force: bool,
    /// Live view (Foxglove WebSocket, read-only) on this loopback address, e.g.
    /// 127.0.0.1:8765 (live.listen): the recording's topics while the demo runs.
    #[arg(long, value_name = "ADDR")]
    pub live: Option<std::net::SocketAddr>,
    #[command(flatten)]
    pub log: LogArgs,
}

/// Runs the demo for `--duration` of robot time, or until SIGINT/SIGTERM (the
/// table of what ran so far is printed then, exit 0).
pub fn run(a: DemoArgs) -> Result<ExitCode> {
    a.log.init()?;
    let stop = super::stop_on_signals()?;
    let rsi = RsiConfig::parse(ETHERNET, "embedded rsi_configs/krc2/ethernet_udp.xml")?;
    let mut scenario = Scenario::from_layers(
        Layers::text(SCENARIO, SCENARIO_ORIGIN, Path::new("."))?.flag(
            "--duration",
            "duration",
            Value::String(forcegate::units::duration::format(a.duration)),
        )?,
    )?;
    scenario.name = "demo".into();
    let sensor = Sensor::start(&scenario, "127.0.0.1:0".parse()?)?;
    let served = Layers::from_table(
        toml::Table::try_from(scenario.gateway_config())?,
        SCENARIO_ORIGIN,
        Path::new("."),
    )
    .flag("demo", "rsi.listen", Value::String("127.0.0.1:0".into()))?
    // A demo shares the machine with a desktop: no SCHED_FIFO, no mlockall.
    .flag("demo", "rsi.realtime.fifo_priority", Value::Integer(0))?
    .flag("demo", "rsi.realtime.lock_memory", Value::Boolean(false))?
    // The mock KR C2 sends from loopback: the only controller the demo answers.
    .flag(
        "demo",
        "rsi.allow",
        Value::Array(vec![Value::String("127.0.0.1".into())]),
    )?
    .flag(
        "demo",
        "sensor.address",
        Value::String(sensor.local_addr().to_string()),
    )?;
    let served = match a.live {
        Some(addr) => served.flag("--live", "live.listen", Value::String(addr.to_string()))?,
        None => served,
    };
    let serving = validate_serving(GatewayConfig::layered(served)?, Ethernet::Given(&rsi))?;
    for w in &serving.warnings {
        tracing::warn!("{w}");
    }
    let cfg = &serving.config;
    let live = super::start_live(cfg.live.listen)?;
    // The recorder as `serve` runs it: its own thread, fed by the rings (for
    // the live view alone without --record).
    let target = match &a.record {
        Some(path) => Some(RecorderConfig::to_file(path.clone(), cfg).overwriting(a.force)),
        None => live.as_ref().map(|_| RecorderConfig::live_view(cfg)),
    };
    let (recorder, attach) = match target {
        Some(rc) => {
            // Validated on serve's path: an unstable law was refused above.
            let verdict = if super::preflight_stable(cfg) {
                "stable"
            } else {
                "unstable"
            };
            let meta = Metadata::new("demo", cfg, ETHERNET).with_preflight(verdict);
            let feed = live.as_ref().map(forcegate::record::LiveServer::feed);
            let (recorder, taps) = Recorder::start_with_live(rc, meta, feed)?;
            let attach = Attachments {
                cycle_records: Some(taps.cycle_records),
                sensor_records: Some(taps.sensor_records),
                events: Some(taps.events),
                ..Attachments::default()
            };
            (Some(recorder), attach)
        }
        None => (None, Attachments::default()),
    };
    let gw = Gateway::start_with(
        cfg,
        &serving.rsi,
        None,
        // Its own token: on a signal the simulated cell ends first, then the gateway.
        &forcegate::platform::shutdown::Shutdown::new(),
        attach,
    )?;
    for w in gw.realtime_warnings() {
        tracing::warn!("{w}");
    }
    let damping = &cfg.control.damping;
    tracing::info!(
        "demo: gateway on {} (damping, d = {} → {} in contact, Ẋ_d = {} mm/s) ↔ mock KR C2 ({:?}, 12 ms) + ATI RDT emulator on {}; {:.0} s robot time…",
        gw.local_addr(),
        damping.d,
        damping.d_contact.unwrap_or(damping.d),
        damping.velocity,
        rsi.protocol,
        sensor.local_addr(),
        scenario.duration
    );
    let cell = sim_cell::run(&scenario, &rsi, gw.local_addr(), &sensor, stop.flag())?;
    let interrupted = stop.is_stopped();
    let report = gw.stop()?;
    drop(sensor);
    if let Some(recorder) = recorder {
        if let Some(h) = &report.sensor {
            recorder.set_sensor_dropped(h.recorder_dropped);
        }
        let stats = recorder.stop()?;
        super::stop_live(live, "demo");
        // Without --record the recorder ran for the live view alone.
        if a.record.is_some() {
            if let Some(why) = &stats.failed {
                tracing::error!("demo: recording failed: {why}");
            }
            tracing::info!(
                "demo: recorded {} telegrams, {} sensor samples, {} events ({} bytes) to {}",
                stats.cycles,
                stats.samples,
                stats.events,
                stats.bytes,
                stats
                    .files
                    .first()
                    .map_or_else(String::new, |p| p.display().to_string())
            );
        }
    }
    let m = &cell.metrics;
    let t = &report.turnaround;
    let expected = damping.d * damping.velocity;
    println!(
        "forcegate demo — damping control from free space, gateway ↔ mock KR C2 + RDT emulator over loopback"
    );
    row("cycles (telegrams sent)", cell.mock.sent.to_string());
    row("replies applied", cell.mock.replies.to_string());
    row("late replies (robot's count)", cell.mock.late.to_string());
    row(
        "late replies (gateway's count)",
        report.session.late.to_string(),
    );
    row(
        "turnaround p50 / p99 / max",
        format!("{:.1} / {:.1} / {:.1} µs", t.p50_us, t.p99_us, t.max_us),
    );
    if let Some(h) = &report.sensor {
        row(
            "sensor samples / lost",
            format!("{} / {}", h.received, h.lost),
        );
    }
    row(
        "time to contact",
        m.time_to_contact_s
            .map_or("never".into(), |v| format!("{v:.3} s")),
    );
    row(
        "approach compensation",
        if cfg.control.approach.enabled {
            format!("on ({:?} landing)", cfg.control.approach.landing).to_lowercase()
        } else {
            "off".into()
        },
    );
    row("peak force", format!("{:.1} N", m.peak_force_n));
    row(
        "final force (eq. 8: d·Ẋ_d)",
        format!("{:.2} N ({expected:.1} N)", m.final_force_n),
    );
    if let Some(e) = &report.cell_estimate {
        let v = |x, scale, unit: &str| {
            let decimals = if unit == "N/mm" { 2 } else { 1 };
            forcegate::ident::describe(x, scale, decimals, unit)
        };
        row(
            "identified cell (T_Rob, T_d, c_E)",
            format!(
                "{}, {}, {}  (simulated: {:.0} ms, {:.0} ms, {} N/mm)",
                v(e.time_constant, 1e3, "ms"),
                v(e.dead_time, 1e3, "ms"),
                v(e.stiffness, 1.0, "N/mm"),
                scenario.robot.time_constant * 1e3,
                scenario.robot.dead_time * 1e3,
                scenario.environment.stiffness
            ),
        );
    }
    if let Some(p) = report.last_pose {
        row(
            "final pose (mm, deg)",
            format!(
                "X {:.3}  Y {:.3}  Z {:.3}  A {:.2}  B {:.2}  C {:.2}",
                p[0], p[1], p[2], p[3], p[4], p[5]
            ),
        );
    }
    for msg in &cell.invalid_replies {
        println!("  invalid reply: {msg}");
    }
    if let Some(r) = &cell.stopped {
        println!("  KRC: {r}");
        println!(
            "  FAILED (exit 1): the mock KR C2 stopped RSI after {} telegrams ({} late by its count): the loop did not run to its end",
            cell.mock.sent, cell.mock.late
        );
        return Ok(ExitCode::from(1));
    }
    if interrupted {
        println!(
            "  interrupted (SIGINT/SIGTERM) after {:.2} s of robot time",
            cell.mock.sent as f64 * scenario.robot.cycle
        );
        return Ok(ExitCode::SUCCESS);
    }
    // Late replies are shown above (a loaded machine may deschedule a thread);
    // the demo fails when the loop did not close: RSI stopped, or no contact.
    match no_contact(&scenario, m) {
        None => Ok(ExitCode::SUCCESS),
        Some(why) => {
            println!("  FAILED (exit 1): {why}");
            Ok(ExitCode::from(1))
        }
    }
}

/// Why the demo fails when the tool never touched the surface (the check: a contact
/// instant), with the numbers: robot time run, the gap to the surface, the approach
/// speed and the robot time it needs.
fn no_contact(s: &Scenario, m: &forcegate::analysis::metrics::ExperimentMetrics) -> Option<String> {
    if m.time_to_contact_s.is_some() {
        return None;
    }
    let peak_force_n = m.peak_force_n;
    let gap = s.environment.surface;
    let speed = s.control.damping.velocity;
    let needs = (speed > 0.0 && gap.is_finite()).then(|| gap / speed);
    Some(format!(
        "no contact in {:.2} s of robot time (peak force {peak_force_n:.1} N): the tool starts {gap:.1} mm from the surface and approaches at {speed} mm/s{}",
        s.duration,
        needs.map_or(String::new(), |t| format!(
            ", so it needs about {t:.1} s plus the robot's lag to touch it; run longer (--duration, default 8s)"
        ))
    ))
}

fn row(label: &str, value: String) {
    println!("  {label:<34} {value}");
}
