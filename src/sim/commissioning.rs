//! `forcegate identify --lockstep SCENARIO`: the commissioning move against the
//! scenario's mock KR C2 in lockstep, through the real endpoint, the estimator fed the
//! endpoint's [`CycleRecord`]s exactly as `serve` feeds it from its ring.
//! Deterministic; no sockets, no clock.
//!
//! [`CycleRecord`]: crate::cycle::record::CycleRecord

use crate::config::GatewayConfig;
use crate::cycle::record::CycleRecord;
use crate::cycle::record_estimator::RecordEstimator;
use crate::ident::CellEstimate;
use crate::rsi::config::RsiConfig;
use crate::sim::commissioning_move as commissioning;
use crate::sim::lockstep::{ETHERNET_CONFIG, ExperimentError, Lockstep, Observer};
use crate::sim::scenario::Scenario;

/// Settling time after the move before the estimate is read, s.
pub const TAIL: f64 = 0.2;

/// The served estimator in lockstep: fed every cycle record, exactly as
/// `serve` feeds it from its ring.
impl Observer for RecordEstimator {
    fn record(&mut self, record: &CycleRecord) {
        self.feed(record);
    }
}

/// What the lockstep commissioning found.
#[derive(Debug, Clone, PartialEq)]
pub struct Commissioned {
    /// The estimate at the end of the move.
    pub estimate: CellEstimate,
    /// Records the estimator used.
    pub records: u64,
    /// The robot-lag fit as it stands at the end, trusted or not (diagnostics).
    pub lag_fit: Option<crate::ident::LagEstimate>,
    /// Why the mock stopped RSI, if it did.
    pub stopped: Option<String>,
}

/// Runs the commissioning move of `gw.control.identification` on the scenario's cell.
/// `gw` supplies the gateway side (limits, identification settings); its law is
/// replaced by the move.
pub fn run(s: &Scenario, gw: &GatewayConfig) -> Result<Commissioned, ExperimentError> {
    let rsi = RsiConfig::parse(
        ETHERNET_CONFIG,
        "embedded rsi_configs/krc2/ethernet_udp.xml",
    )?;
    let mut cfg = gw.clone();
    cfg.rsi.correction = s.robot.correction;
    cfg.rsi.cycle = std::time::Duration::from_secs_f64(s.robot.cycle);
    cfg.rsi.decimals = 6;
    let n = crate::ident::direction::direction(&cfg.control);
    cfg.script = commissioning::script(&cfg.control.identification, n, s.robot.cycle);
    let mut run = Lockstep::new(s, &rsi, &cfg, s.mock_params())?;
    let mut est = RecordEstimator::new(&cfg.control, s.robot.cycle);
    let duration = cfg.control.identification.duration + TAIL;
    let cycles = (duration / s.robot.cycle).round() as u64;
    for k in 0..cycles {
        if run.step(k, &mut est)?.is_none() {
            break;
        }
    }
    let mock = run.mock;
    Ok(Commissioned {
        estimate: est.estimate(),
        records: est.records(),
        lag_fit: est.estimator().lag_fit(),
        stopped: mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
    })
}
