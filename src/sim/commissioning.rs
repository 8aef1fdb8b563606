//! `forcegate identify --lockstep SCENARIO`: the commissioning move against the
//! scenario's mock KR C2 in lockstep, through the real endpoint, the estimator fed the
//! endpoint's [`CycleRecord`]s exactly as `serve` feeds it from its ring.
//! Deterministic; no sockets, no clock.
//!
//! [`CycleRecord`]: crate::cycle::record::CycleRecord

use crate::config::GatewayConfig;
use crate::cycle::endpoint::RsiEndpoint;
use crate::cycle::record_estimator::RecordEstimator;
use crate::ident::CellEstimate;
use crate::rsi::config::RsiConfig;
use crate::sim::commissioning_move as commissioning;
use crate::sim::experiment::{ETHERNET_CONFIG, ExperimentError};
use crate::sim::mock_krc::MockKrc;
use crate::sim::scenario::Scenario;
use crate::sim::world::World;

/// Settling time after the move before the estimate is read, s.
pub const TAIL: f64 = 0.2;

/// The served path in lockstep: the scenario's mock KR C2 and world, the real endpoint
/// answering as `serve` does (`replied` before the reply goes out), and the endpoint's
/// cycle records fed to a [`RecordEstimator`] as `serve` feeds it from its ring.
pub struct ServedLockstep {
    /// The endpoint under test.
    pub endpoint: RsiEndpoint,
    /// The controller.
    pub mock: MockKrc,
    /// The cell the mock's tool moves in.
    pub world: World,
    /// The estimator the records are fed to.
    pub est: RecordEstimator,
    cycle_s: f64,
    cycle_ns: u64,
    telegram: Vec<u8>,
    reply: Vec<u8>,
}

impl ServedLockstep {
    /// The endpoint for `cfg` and the scenario's mock controller on `rsi`, its world,
    /// and an estimator for `cfg.control`, at the scenario's cycle.
    pub fn new(
        rsi: &RsiConfig,
        cfg: &GatewayConfig,
        s: &Scenario,
    ) -> Result<Self, ExperimentError> {
        Ok(Self {
            endpoint: RsiEndpoint::new(rsi, cfg)?,
            mock: MockKrc::new(rsi, s.mock_params())?,
            world: s.world()?,
            est: RecordEstimator::new(&cfg.control, s.robot.cycle),
            cycle_s: s.robot.cycle,
            cycle_ns: (s.robot.cycle * 1e9).round() as u64,
            telegram: Vec::with_capacity(4096),
            reply: Vec::with_capacity(4096),
        })
    }

    /// Cycle `k`: the mock's telegram with the world's sensor reading through the
    /// endpoint, the reply to the mock, the cycle's record to the estimator. The pose
    /// the telegram reported, or `None` once the mock has stopped RSI.
    pub fn step(&mut self, k: u64) -> Option<[f64; 6]> {
        self.mock.tick(&mut self.telegram)?;
        let pose = self.mock.actual_pose();
        let sensor = self.world.sense(pose, self.cycle_s);
        let now = k * self.cycle_ns;
        if self
            .endpoint
            .handle(&self.telegram, &sensor, now, &mut self.reply)
            .replied()
        {
            self.endpoint.replied(now);
            self.mock.on_reply(&self.reply);
        }
        if let Some(r) = self.endpoint.take_record() {
            self.est.feed(&r);
        }
        Some(pose)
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
    let mut served = ServedLockstep::new(&rsi, &cfg, s)?;
    let duration = cfg.control.identification.duration + TAIL;
    let cycles = (duration / s.robot.cycle).round() as u64;
    for k in 0..cycles {
        if served.step(k).is_none() {
            break;
        }
    }
    let ServedLockstep { mock, est, .. } = served;
    Ok(Commissioned {
        estimate: est.estimate(),
        records: est.records(),
        lag_fit: est.estimator().lag_fit(),
        stopped: mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
    })
}
