//! Lockstep experiments: the very `cycle` endpoint that `serve` runs, driven
//! by the mock KR C2's telegrams and the world's sensor model, with no sockets
//! and no clock. Deterministic and fast (seconds of robot time in
//! milliseconds); the telegrams are real bytes through the real parser and
//! encoder, so what an experiment shows is what the gateway does.
//!
//! Between the two sits the scenario's `[link]` (`sim::link`): with no faults
//! every telegram reaches the endpoint once, from the robot's address, in its
//! cycle; with faults the endpoint gets exactly the datagrams the link
//! decides, each with its source address, and the mock gets the replies the
//! link lets through. The loop is the one lockstep driver, `sim::lockstep`.

use serde::Serialize;

use crate::analysis::metrics::{self, ExperimentMetrics, MetricsConfig, SegmentSpec, Trace};
use crate::config::GatewayConfig;
use crate::cycle::SensorInput;
use crate::cycle::event::GatewayEvent;
use crate::cycle::record::{CycleRecord, RecordSink, lockstep_sample};
use crate::rsi::config::RsiConfig;
use crate::sim::link::LinkStats;
use crate::sim::lockstep::Lockstep;
pub use crate::sim::lockstep::{Delivered, ETHERNET_CONFIG, Exchange, ExperimentError, Observer};
use crate::sim::mock_krc::{MockParams, MockStats};
use crate::sim::scenario::Scenario;
use crate::time::{Mono, Nanos};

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
            s.control.law.name(),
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

/// The observer of a run and the recorder, as one observer: every reading
/// (as a sample at the cycle's time), record and event also to the recorder.
struct Recording<'a, 'b> {
    observer: &'a mut dyn Observer,
    recorder: Option<&'b mut dyn RecordSink>,
    cycle_ns: Nanos,
}

impl Observer for Recording<'_, '_> {
    fn sense(&mut self, cycle: u64, input: &mut SensorInput) {
        self.observer.sense(cycle, input);
        if let Some(r) = self.recorder.as_deref_mut()
            && let Some(x) = lockstep_sample(Mono::ZERO + self.cycle_ns * cycle, input, cycle)
        {
            r.sample(&x);
        }
    }
    fn exchange(&mut self, x: &Exchange<'_>) {
        self.observer.exchange(x);
    }
    fn delivered(&mut self, d: &Delivered<'_>) {
        self.observer.delivered(d);
    }
    fn record(&mut self, record: &CycleRecord) {
        self.observer.record(record);
        if let Some(r) = self.recorder.as_deref_mut() {
            r.cycle(record);
        }
    }
    fn event(&mut self, event: &GatewayEvent) {
        self.observer.event(event);
        if let Some(r) = self.recorder.as_deref_mut() {
            r.event(event);
        }
    }
}

fn run_on_recorded(
    s: &Scenario,
    rsi: &RsiConfig,
    gw: &GatewayConfig,
    robot: MockParams,
    observer: &mut dyn Observer,
    recorder: Option<&mut dyn RecordSink>,
) -> Result<Outcome, ExperimentError> {
    let mut run = Lockstep::new(s, rsi, gw, robot)?;
    let n = s.control.contact_direction;
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let cycles = (s.duration / s.robot.cycle).round() as u64;
    // As the gateway counts it (`gateway_config`), so robot time below is
    // bit-identical to the endpoint's in a run without faults.
    let cycle_ns = run.cycle_ns;
    let mut observer = Recording {
        observer,
        recorder,
        cycle_ns,
    };
    let mut rec = Recorded::default();
    for k in 0..cycles {
        let Some(pose) = run.step(k, &mut observer)? else {
            break;
        };
        let true_force = run.world.true_force();
        let (_, out) = run.endpoint.last();
        let along = |v: [f64; 6]| (v[0] * n[0] + v[1] * n[1] + v[2] * n[2]) / norm;
        // Robot time, not the endpoint's (which restarts with a session).
        rec.t.push((cycle_ns * k).as_ns() as f64 * 1e-9);
        rec.force.push(out.force);
        rec.true_force.push(true_force);
        rec.setpoint.push(out.setpoint);
        rec.position.push(run.world.position(pose));
        rec.correction.push(along(out.absolute));
        rec.in_contact.push(out.in_contact);
    }
    let metrics = metrics_of(s, &rec).map_err(ExperimentError::Metrics)?;
    Ok(Outcome {
        metrics,
        mock: run.mock.stats(),
        stopped: run
            .mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
        link: run.link.stats(),
        trace: rec,
    })
}

/// The force the law of `s` holds for setpoint `setpoint` (damping: `d·Ẋ_d`,
/// eq. 8; explicit laws: `F_d`); `None` for laws whose target is a position.
pub fn target_force(s: &Scenario, setpoint: f64) -> Option<f64> {
    use crate::control::LawKind;
    match s.control.law {
        LawKind::Damping => Some(s.control.damping.d * setpoint),
        LawKind::ExplicitP | LawKind::ExplicitI => Some(setpoint),
        LawKind::None | LawKind::Stiffness | LawKind::Impedance => None,
    }
}

/// The pass metrics of a run on a scenario with a `[robot.path]`: the true
/// contact force against the law's target force from motion start to stop.
pub fn pass_of(s: &Scenario, rec: &Recorded) -> Option<metrics::PassMetrics> {
    let path = s.robot.path?;
    let target: Option<Vec<f64>> = rec.setpoint.iter().map(|&v| target_force(s, v)).collect();
    let (from, to) = path.interval();
    metrics::pass(
        &rec.t,
        &rec.true_force,
        &target?,
        from,
        to,
        metrics::PASS_TOLERANCE_N,
        &MetricsConfig::default(),
    )
}

/// The metrics of a recorded run (true contact force, schedule segments, and
/// the pass when the robot moves along a path).
pub fn metrics_of(s: &Scenario, rec: &Recorded) -> Result<ExperimentMetrics, String> {
    let mut m = metrics_only(s, rec)?;
    m.pass = pass_of(s, rec);
    Ok(m)
}

fn metrics_only(s: &Scenario, rec: &Recorded) -> Result<ExperimentMetrics, String> {
    metrics::compute(
        &s.name,
        s.control.law.name(),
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
