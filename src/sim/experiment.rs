//! Lockstep experiments: the very `cycle` endpoint that `serve` runs, driven
//! by the mock KR C2's telegrams and the world's sensor model, with no sockets
//! and no clock. Deterministic and fast (seconds of robot time in
//! milliseconds); the telegrams are real bytes through the real parser and
//! encoder, so what an experiment shows is what the gateway does.
//!
//! Between the two sits the scenario's `[link]` (`sim::link`): with no faults
//! every telegram reaches the endpoint once, from the robot's address, in its
//! cycle; with faults the endpoint gets exactly the datagrams the link
//! decides, each through `RsiEndpoint::handle_datagram` with its source
//! address, and the mock gets the replies the link lets through.

use serde::Serialize;
use thiserror::Error;

use crate::analysis::metrics::{self, ExperimentMetrics, MetricsConfig, SegmentSpec, Trace};
use crate::config::GatewayConfig;
use crate::cycle::endpoint::{EndpointError, Handled, RsiEndpoint};
use crate::cycle::record::{CycleRecord, RecordSink, lockstep_sample};
use crate::cycle::restart::{self, FailStopReason, RECORD_LEN, RecordWriter, Startup};
use crate::rsi::config::{ConfigError, RsiConfig};
use crate::sim::link::{Addresses, Applied, Datagram, Link, LinkStats, Source};
use crate::sim::mock_krc::{MockError, MockKrc, MockParams, MockStats, ReplyOutcome};
use crate::sim::scenario::Scenario;

/// The boot identity lockstep state records carry (one simulated boot).
const LOCKSTEP_BOOT: u64 = 1;

/// The KR C2 UDP Ethernet config the experiments speak (telegram layout).
pub const ETHERNET_CONFIG: &str = include_str!("../../rsi_configs/krc2/ethernet_udp.xml");

/// Why an experiment could not run.
#[derive(Debug, Error)]
pub enum ExperimentError {
    /// The embedded Ethernet config is broken (a build defect).
    #[error(transparent)]
    Ethernet(#[from] ConfigError),
    /// Gateway and Ethernet config do not fit.
    #[error(transparent)]
    Endpoint(#[from] EndpointError),
    /// The robot model rejected its parameters.
    #[error(transparent)]
    Mock(#[from] MockError),
    /// The sensor model rejected its parameters.
    #[error("sensor model")]
    Sensor(#[from] crate::ft::processing::ProcessingError),
    /// The metrics could not be computed.
    #[error("metrics: {0}")]
    Metrics(String),
}

/// One sample per cycle.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Recorded {
    /// Robot time, s.
    pub t: Vec<f64>,
    /// Force the gateway measured (after processing), N.
    pub force: Vec<f64>,
    /// True contact force of the world, N.
    pub true_force: Vec<f64>,
    /// Setpoint in effect (law's unit).
    pub setpoint: Vec<f64>,
    /// Tool position along n from the start pose, mm.
    pub position: Vec<f64>,
    /// Correction along n (absolute), mm.
    pub correction: Vec<f64>,
    /// Contact state of the law.
    pub in_contact: Vec<bool>,
}

/// An experiment's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// Metrics (the `--json` document).
    pub metrics: ExperimentMetrics,
    /// The mock controller's counters.
    pub mock: MockStats,
    /// Why the mock stopped RSI, if it did.
    pub stopped: Option<String>,
    /// What the link did (all zero without `[link]` faults).
    pub link: LinkStats,
    /// Time series.
    #[serde(skip)]
    pub trace: Recorded,
}

/// One datagram the endpoint handled in a lockstep run, as an observer sees it.
#[derive(Debug)]
pub struct Exchange<'a> {
    /// Robot cycle (0-based).
    pub cycle: u64,
    /// Robot time of the cycle, s.
    pub t: f64,
    /// Who sent the datagram.
    pub source: Source,
    /// The address the endpoint saw.
    pub from: std::net::SocketAddr,
    /// What the link did to it (`None`: the robot's telegram as sent).
    pub fault: Option<Applied>,
    /// The datagram.
    pub telegram: &'a [u8],
    /// The endpoint's verdict.
    pub handled: &'a Handled,
    /// The reply it sent to `from`, if any.
    pub reply: Option<&'a [u8]>,
    /// True contact force of the world in this cycle, N.
    pub true_force: f64,
}

/// What the mock controller made of one reply that reached it.
#[derive(Debug)]
pub struct Delivered<'a> {
    /// Robot cycle.
    pub cycle: u64,
    /// The reply as it arrived.
    pub reply: &'a [u8],
    /// The mock's verdict.
    pub outcome: &'a ReplyOutcome,
}

/// Observers of a lockstep run (`run_with`).
pub trait Observer {
    /// What the gateway's sensor path delivers in `cycle`; a test may change
    /// it (blind the sensor, say) before the endpoint sees it.
    fn sense(&mut self, _cycle: u64, _input: &mut crate::cycle::SensorInput) {}
    /// Every datagram the endpoint handled, in order.
    fn exchange(&mut self, _x: &Exchange<'_>) {}
    /// Every reply that reached the mock controller, in order.
    fn delivered(&mut self, _d: &Delivered<'_>) {}
}

impl Observer for () {}

/// The law's name as in configs.
pub fn law_name(s: &Scenario) -> String {
    serde_json::to_value(s.control.law)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_else(|| format!("{:?}", s.control.law))
}

/// Runs a scenario in lockstep.
pub fn run(s: &Scenario) -> Result<Outcome, ExperimentError> {
    run_with(s, &s.gateway_config(), s.mock_params(), &mut ())
}

/// Runs a scenario in lockstep, handing every cycle's record, sensor
/// reading and event to `recorder` (`experiment --record`).
pub fn run_recorded(
    s: &Scenario,
    recorder: Option<&mut dyn RecordSink>,
) -> Result<Outcome, ExperimentError> {
    run_inner(s, &s.gateway_config(), s.mock_params(), &mut (), recorder)
}

/// Makes `s` the scenario for the user's own gateway config `gw` (`experiment --config
/// FILE`): the gateway runs `gw` as it is — its law, setpoint, limits, `[cell]`, sensor
/// processing — except `rsi.allow`, which is cleared (the lockstep robot has no address
/// on the cell's network). The scenario keeps its world, robot, link and duration; its
/// `[control]` is replaced by `gw`'s (so the world presses along `gw`'s contact
/// direction and the metrics name `gw`'s law and setpoints), and the robot is told
/// `gw`'s cycle and correction mode where they differ, as a real controller must be.
/// Returns the config to run and one line per change a user should know of.
pub fn own_gateway(s: &mut Scenario, mut gw: GatewayConfig) -> (GatewayConfig, Vec<String>) {
    let mut notes = Vec::new();
    if s.control.law != gw.control.law {
        notes.push(format!(
            "the scenario's [control] (law {}) is replaced by the config's (law {})",
            law_name(s),
            serde_json::to_value(gw.control.law)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| format!("{:?}", gw.control.law))
        ));
    }
    if !s.control.schedule.is_empty() && s.control.schedule != gw.control.schedule {
        notes.push(format!(
            "the scenario's [[schedule]] ({} setpoints) is not used: the config's own setpoint runs",
            s.control.schedule.len()
        ));
    }
    let cycle = gw.rsi.cycle.as_secs_f64();
    if (cycle - s.robot.cycle).abs() > 1e-9 {
        notes.push(format!(
            "the robot runs the config's rsi.cycle = {} (the scenario's robot.cycle was {} ms)",
            crate::units::duration::format(gw.rsi.cycle),
            s.robot.cycle * 1e3
        ));
        s.robot.cycle = cycle;
    }
    if s.robot.correction != gw.rsi.correction {
        notes.push(format!(
            "the robot applies corrections as the config's rsi.correction = {:?} says (the scenario's robot.correction was {:?})",
            gw.rsi.correction, s.robot.correction
        ));
        s.robot.correction = gw.rsi.correction;
    }
    if !gw.rsi.allow.is_empty() {
        gw.rsi.allow.clear();
        gw.rsi.latch_first = false;
    }
    s.control = gw.control.clone();
    s.cell = gw.cell;
    (gw, notes)
}

/// Runs `s` in lockstep on the gateway config `gw` (from [`own_gateway`]) and the
/// controller's Ethernet config `rsi` (the embedded KR C2 one when `None`), handing
/// every record to `recorder` when given.
pub fn run_gateway(
    s: &Scenario,
    rsi: Option<&RsiConfig>,
    gw: &GatewayConfig,
    recorder: Option<&mut dyn RecordSink>,
) -> Result<Outcome, ExperimentError> {
    match rsi {
        Some(rsi) => run_on_recorded(s, rsi, gw, s.mock_params(), &mut (), recorder),
        None => run_inner(s, gw, s.mock_params(), &mut (), recorder),
    }
}

/// Runs a scenario in lockstep against an endpoint built from `gw` (its
/// `[rsi]`, `[sensor]` limits and `[control]`) and a mock controller built
/// from `robot` (usually `s.mock_params()`), in the scenario's world and
/// link, telling `observer` about every datagram and reply.
pub fn run_with(
    s: &Scenario,
    gw: &GatewayConfig,
    robot: MockParams,
    observer: &mut dyn Observer,
) -> Result<Outcome, ExperimentError> {
    run_inner(s, gw, robot, observer, None)
}

fn run_inner(
    s: &Scenario,
    gw: &GatewayConfig,
    robot: MockParams,
    observer: &mut dyn Observer,
    recorder: Option<&mut dyn RecordSink>,
) -> Result<Outcome, ExperimentError> {
    let rsi = RsiConfig::parse(
        ETHERNET_CONFIG,
        "embedded rsi_configs/krc2/ethernet_udp.xml",
    )?;
    run_on_recorded(s, &rsi, gw, robot, observer, recorder)
}

/// Like [`run_with`], with the controller's Ethernet config `rsi` instead of the
/// embedded KR C2 one (e.g. an axis-correction config: the endpoint maps the
/// law's correction to `AK` and the mock applies it through its kinematics).
pub fn run_on(
    s: &Scenario,
    rsi: &RsiConfig,
    gw: &GatewayConfig,
    robot: MockParams,
    observer: &mut dyn Observer,
) -> Result<Outcome, ExperimentError> {
    run_on_recorded(s, rsi, gw, robot, observer, None)
}

fn run_on_recorded(
    s: &Scenario,
    rsi: &RsiConfig,
    gw: &GatewayConfig,
    robot: MockParams,
    observer: &mut dyn Observer,
    mut recorder: Option<&mut dyn RecordSink>,
) -> Result<Outcome, ExperimentError> {
    let mut endpoint = RsiEndpoint::new(rsi, gw)?;
    let mut mock = MockKrc::new(rsi, robot)?;
    let mut world = s.world()?;
    let n = s.control.contact_direction;
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let cycles = (s.duration / s.robot.cycle).round() as u64;
    // As the gateway counts it (`gateway_config`), so robot time below is
    // bit-identical to the endpoint's in a run without faults.
    let cycle_ns = std::time::Duration::from_secs_f64(s.robot.cycle).as_nanos() as u64;
    let addresses = Addresses::default();
    let mut link = Link::new(&s.link.faults, cycle_ns);
    let mut telegram = Vec::with_capacity(4096);
    let mut reply = Vec::with_capacity(4096);
    let mut arriving: Vec<Datagram> = Vec::new();
    let mut back: Vec<Vec<u8>> = Vec::new();
    let mut rec = Recorded::default();
    // `gateway-crash` faults: the process dies and a new one starts, with
    // the dead one's state record (kept here as the tmpfs would keep it).
    let crashes = s.link.faults.gateway_crashes(cycle_ns);
    let mut state = vec![0u8; if crashes.is_empty() { 0 } else { RECORD_LEN }];
    let mut writer = RecordWriter::default();
    let gap_ns = cycle_ns.saturating_mul(u64::from(gw.rsi.restart_gap_cycles));
    let mut down = false;
    for k in 0..cycles {
        if mock.tick(&mut telegram).is_none() {
            break;
        }
        for &(from, until, resume) in &crashes {
            if k == from {
                down = true;
            }
            if until == Some(k) {
                endpoint = RsiEndpoint::new(rsi, gw)?;
                let now = k * cycle_ns;
                // `cold`: the new process has no state file (`rsi.state_file = ""`).
                let startup = if resume {
                    restart::judge(&state, now, LOCKSTEP_BOOT, endpoint.config_hash(), gap_ns)
                } else {
                    Startup::FailStop(FailStopReason::NoStateFile)
                };
                endpoint.start(now, startup);
                writer = RecordWriter::after(&state);
                down = false;
            }
        }
        let pose = mock.actual_pose();
        let mut sensor = world.sense(pose, s.robot.cycle);
        observer.sense(k, &mut sensor);
        if let Some(r) = recorder.as_deref_mut()
            && let Some(x) = lockstep_sample(&sensor, k, k * cycle_ns)
        {
            r.sample(&x);
        }
        let true_force = world.true_force();
        link.recycle(&mut arriving);
        link.transmit(k * cycle_ns, &telegram, &mut arriving);
        for d in &arriving {
            let from = addresses.of(d.source);
            let handled = if down {
                Handled::Ignored
            } else {
                endpoint.handle_datagram(d.at_ns, from, &d.bytes, &sensor, &mut reply)
            };
            let answered = handled.replied();
            if answered
                && !crashes.is_empty()
                && let Some(snap) = endpoint.snapshot(LOCKSTEP_BOOT, d.at_ns)
            {
                writer.write(&mut state, &snap);
            }
            if let Some(r) = recorder.as_deref_mut() {
                if let Some(c) = endpoint.take_record() {
                    // Lockstep delivers every reply at once.
                    r.cycle(&CycleRecord { sent: true, ..c });
                }
                while let Some(e) = endpoint.poll_event() {
                    r.event(&e);
                }
            }
            if answered {
                // The endpoint answers the datagram's source address.
                link.reply(d.source, &reply);
            }
            observer.exchange(&Exchange {
                cycle: k,
                t: (k * cycle_ns) as f64 * 1e-9,
                source: d.source,
                from,
                fault: d.fault,
                telegram: &d.bytes,
                handled: &handled,
                reply: answered.then_some(reply.as_slice()),
                true_force,
            });
        }
        link.recycle_replies(&mut back);
        link.take_replies(&mut back);
        for r in &back {
            let outcome = mock.on_reply(r);
            observer.delivered(&Delivered {
                cycle: k,
                reply: r,
                outcome: &outcome,
            });
        }
        let (_, out) = endpoint.last();
        let along = |v: [f64; 6]| (v[0] * n[0] + v[1] * n[1] + v[2] * n[2]) / norm;
        // Robot time, not the endpoint's (which restarts with a session).
        rec.t.push((k * cycle_ns) as f64 * 1e-9);
        rec.force.push(out.force);
        rec.true_force.push(true_force);
        rec.setpoint.push(out.setpoint);
        rec.position.push(world.position(pose));
        rec.correction.push(along(out.absolute));
        rec.in_contact.push(out.in_contact);
    }
    let metrics = metrics_of(s, &rec).map_err(ExperimentError::Metrics)?;
    Ok(Outcome {
        metrics,
        mock: mock.stats(),
        stopped: mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
        link: link.stats(),
        trace: rec,
    })
}

/// The metrics of a recorded run (true contact force, schedule segments).
pub fn metrics_of(s: &Scenario, rec: &Recorded) -> Result<ExperimentMetrics, String> {
    metrics::compute(
        &s.name,
        &law_name(s),
        &Trace {
            t: &rec.t,
            force: &rec.true_force,
        },
        &segments(s, rec),
        &MetricsConfig::default(),
    )
    .map_err(|e| e.to_string())
}

/// Segments: one per schedule entry, or the whole run at the law's setpoint.
pub fn segments(s: &Scenario, rec: &Recorded) -> Vec<SegmentSpec> {
    let end = rec.t.last().copied().unwrap_or(0.0) + s.robot.cycle;
    if s.control.schedule.is_empty() {
        return vec![SegmentSpec {
            start_s: 0.0,
            end_s: end,
            setpoint: s.control.default_setpoint(),
        }];
    }
    let steps: Vec<(f64, f64)> = s
        .control
        .schedule
        .iter()
        .map(|p| (p.at, p.setpoint))
        .collect();
    // A schedule entry at (or after) the end of the run has no samples: drop it.
    metrics::segments_from_schedule(&steps, end)
        .into_iter()
        .filter(|g| rec.t.iter().any(|&t| t >= g.start_s && t < g.end_s))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CorrectionMode;

    #[test]
    fn own_gateway_serves_the_config_and_tells_the_robot_its_cycle_and_mode() {
        let mut s = Scenario::default();
        s.control.law = crate::control::LawKind::Stiffness;
        s.robot.cycle = 0.012;
        s.robot.correction = CorrectionMode::Absolute;
        let mut gw = GatewayConfig::default();
        gw.control.law = crate::control::LawKind::Damping;
        gw.rsi.cycle = std::time::Duration::from_millis(4);
        gw.rsi.correction = CorrectionMode::Relative;
        gw.rsi.allow = vec!["192.168.1.10".parse().unwrap()];
        gw.cell.c_e = 40.0;
        let (run, notes) = own_gateway(&mut s, gw);
        assert_eq!(run.control.law, crate::control::LawKind::Damping);
        assert!(
            run.rsi.allow.is_empty(),
            "the lockstep robot has no address"
        );
        assert_eq!(s.control.law, crate::control::LawKind::Damping);
        assert_eq!(s.cell.c_e, 40.0);
        assert!((s.robot.cycle - 0.004).abs() < 1e-12);
        assert_eq!(s.robot.correction, CorrectionMode::Relative);
        assert_eq!(notes.len(), 3, "{notes:?}");
        assert!(notes[0].contains("(law stiffness) is replaced by the config's (law damping)"));
        // It runs: the config's law on the scenario's world.
        let out = run_gateway(&s, None, &run, None).unwrap();
        assert_eq!(out.metrics.law, "damping");
    }
}
