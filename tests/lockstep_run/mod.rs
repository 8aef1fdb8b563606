//! Lockstep runs of a scenario for the approach / identification tests: the one
//! lockstep driver (`sim::lockstep`: mock KR C2 → link → the real endpoint → reply),
//! with the endpoint's cycle records fed to the served estimator as `serve` would.
#![allow(dead_code)]

use std::path::Path;

use forcegate::analysis::metrics::ExperimentMetrics;
use forcegate::config::GatewayConfig;
use forcegate::cycle::record_estimator::RecordEstimator;
use forcegate::ident::CellEstimate;
use forcegate::rsi::config::RsiConfig;
use forcegate::sim::experiment::{self, ETHERNET_CONFIG, Recorded};
use forcegate::sim::lockstep::Lockstep;
use forcegate::sim::scenario::Scenario;

/// One run.
pub struct Run {
    pub rec: Recorded,
    pub metrics: ExperimentMetrics,
    /// The estimate after every cycle (same index as `rec.t`).
    pub estimates: Vec<CellEstimate>,
    /// The cycle's own estimate (what `demo` prints and the adaptive gain uses)
    /// after every cycle, when the cycle identifies.
    pub cycle_estimates: Vec<Option<CellEstimate>>,
    /// The contact gain in effect every cycle.
    pub gain: Vec<f64>,
    pub stopped: Option<String>,
}

impl Run {
    /// First time the true force exceeds 1 N.
    pub fn contact(&self) -> Option<usize> {
        self.rec.true_force.iter().position(|f| *f > 1.0)
    }

    /// Whether the force returned to 0 after the first contact (a second impact).
    pub fn lifted_off(&self) -> bool {
        self.contact()
            .is_some_and(|i| self.rec.true_force.iter().skip(i + 1).any(|f| *f <= 0.0))
    }

    /// Time after contact from which the force stays within ±`band`·target.
    pub fn settled_after(&self, target: f64, band: f64) -> Option<f64> {
        let i0 = self.contact()?;
        let t0 = self.rec.t[i0];
        let last_out = self
            .rec
            .true_force
            .iter()
            .rposition(|f| (f - target).abs() > band * target)?;
        Some(
            self.rec
                .t
                .get(last_out + 1)
                .copied()
                .unwrap_or(f64::INFINITY)
                - t0,
        )
    }
}

pub fn scenario(path: &str, sets: &[String]) -> Scenario {
    Scenario::load(Path::new(path), sets).unwrap_or_else(|e| panic!("{path}: {e}"))
}

pub fn run(s: &Scenario) -> Run {
    let rsi = RsiConfig::parse(ETHERNET_CONFIG, "krc2").unwrap();
    let mut gw = GatewayConfig::default();
    gw.rsi.correction = s.robot.correction;
    gw.rsi.cycle = std::time::Duration::from_secs_f64(s.robot.cycle);
    gw.rsi.decimals = 6;
    gw.control = s.control.clone();
    gw.cell = s.cell;
    gw.sensor.processing = s.sensor.processing.clone();
    gw.sensor.processing.contact_direction = s.control.contact_direction;
    let mut served = Lockstep::new(s, &rsi, &gw, s.mock_params()).unwrap();
    let mut est = RecordEstimator::new(&gw.control, s.robot.cycle);
    let n = s.control.contact_direction;
    let cycles = (s.duration / s.robot.cycle).round() as u64;
    let mut rec = Recorded::default();
    let (mut estimates, mut gain) = (Vec::new(), Vec::new());
    let mut cycle_estimates = Vec::new();
    for k in 0..cycles {
        let Some(pose) = served.step(k, &mut est).unwrap() else {
            break;
        };
        let (_, out) = served.endpoint.last();
        let along = |v: [f64; 6]| v[0] * n[0] + v[1] * n[1] + v[2] * n[2];
        rec.t.push(out.t);
        rec.force.push(out.force);
        rec.true_force.push(served.world.true_force());
        rec.setpoint.push(out.setpoint);
        rec.position.push(served.world.position(pose));
        rec.correction.push(along(out.absolute));
        rec.in_contact.push(out.in_contact);
        estimates.push(est.estimate());
        cycle_estimates.push(served.endpoint.cell_estimate());
        gain.push(out.gain);
    }
    let metrics = experiment::metrics_of(s, &rec).unwrap();
    Run {
        rec,
        metrics,
        estimates,
        cycle_estimates,
        gain,
        stopped: served
            .mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
    }
}

/// The swept cells: c_E (N/mm), T_Rob (s), T_d (s).
pub fn grid(points: usize) -> Vec<(f64, f64, f64)> {
    let lin = |a: f64, b: f64, i: usize| a + (b - a) * i as f64 / (points - 1) as f64;
    let mut out = Vec::new();
    for i in 0..points {
        for j in 0..points {
            for k in 0..points {
                out.push((
                    lin(20.0, 200.0, i),
                    lin(0.2, 0.8, j),
                    // whole milliseconds, as a scenario writes them
                    (lin(24.0, 72.0, k)).round() / 1000.0,
                ));
            }
        }
    }
    out
}

pub fn cell_sets(c_e: f64, t: f64, td: f64) -> Vec<String> {
    vec![
        format!("environment.stiffness={c_e}"),
        format!("robot.time_constant=\"{}ms\"", (t * 1000.0).round()),
        format!("robot.dead_time=\"{}ms\"", (td * 1000.0).round()),
    ]
}
