//! The one lockstep driver: mock KR C2 → the scenario's `[link]` (`sim::link`,
//! also `gateway-crash`) → the endpoint `serve` runs, through its own flow
//! (`RsiEndpoint::exchange`) → the link → the mock, in one world, with no
//! sockets and no clock. Experiments, the commissioning move (`identify
//! --lockstep`) and tests drive it; an [`Observer`] sees everything.

use thiserror::Error;

use crate::config::GatewayConfig;
use crate::cycle::SensorInput;
use crate::cycle::endpoint::{CycleIo, EndpointError, Handled, RsiEndpoint};
use crate::cycle::event::GatewayEvent;
use crate::cycle::record::CycleRecord;
use crate::cycle::restart::{self, FailStopReason, RECORD_LEN, RecordWriter, Snapshot, Startup};
use crate::rsi::config::{ConfigError, RsiConfig};
use crate::sim::link::{Addresses, Applied, Datagram, Link, Source};
use crate::sim::mock_krc::{MockError, MockKrc, MockParams, ReplyOutcome};
use crate::sim::scenario::Scenario;
use crate::sim::world::World;
use crate::time::{Mono, Nanos};

/// The boot identity lockstep state records carry (one simulated boot).
const LOCKSTEP_BOOT: u64 = 1;

/// The KR C2 UDP Ethernet config the experiments speak (telegram layout).
pub const ETHERNET_CONFIG: &str = include_str!("../../rsi_configs/krc2/ethernet_udp.xml");

/// Why a lockstep run could not run.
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

/// Observers of a lockstep run.
pub trait Observer {
    /// What the gateway's sensor path delivers in `cycle`; a test may change
    /// it (blind the sensor, say) before the endpoint sees it.
    fn sense(&mut self, _cycle: u64, _input: &mut SensorInput) {}
    /// Every datagram the endpoint handled, in order.
    fn exchange(&mut self, _x: &Exchange<'_>) {}
    /// Every reply that reached the mock controller, in order.
    fn delivered(&mut self, _d: &Delivered<'_>) {}
    /// The cycle record of every reply (as `serve` hands it to its recorder).
    fn record(&mut self, _record: &CycleRecord) {}
    /// Every event of the endpoint, in order.
    fn event(&mut self, _event: &GatewayEvent) {}
}

impl Observer for () {}

/// The lockstep side of the endpoint's flow: the cycle's reading, the state
/// record kept as a tmpfs would keep it, records and events to the observer.
struct Io<'a> {
    sensor: SensorInput,
    state: Option<(&'a mut [u8], &'a mut RecordWriter)>,
    observer: &'a mut dyn Observer,
}

impl CycleIo for Io<'_> {
    fn sensor(
        &mut self,
        _now: Mono,
        _pending: Option<&crate::cycle::endpoint::Pending>,
    ) -> SensorInput {
        self.sensor
    }
    fn state_boot(&self) -> Option<u64> {
        self.state.as_ref().map(|_| LOCKSTEP_BOOT)
    }
    fn persist(&mut self, snapshot: &Snapshot) {
        if let Some((bytes, writer)) = self.state.as_mut() {
            writer.write(bytes, snapshot);
        }
    }
    fn record(&mut self, record: &CycleRecord) {
        self.observer.record(record);
    }
    fn event(&mut self, event: GatewayEvent) {
        self.observer.event(&event);
    }
}

/// Mock controller + link + endpoint + world, cycle by cycle.
pub struct Lockstep {
    /// The endpoint (rebuilt by a `gateway-crash` restart).
    pub endpoint: RsiEndpoint,
    /// The controller.
    pub mock: MockKrc,
    /// The cell the mock's tool moves in.
    pub world: World,
    /// The link between the two (`LinkStats`: what it did).
    pub link: Link,
    /// The controller cycle as the gateway counts it (`gw.rsi.cycle`).
    pub cycle_ns: Nanos,
    rsi: RsiConfig,
    gw: GatewayConfig,
    addresses: Addresses,
    /// `gateway-crash` faults: (down from cycle, up again at, resume from the record).
    crashes: Vec<(u64, Option<u64>, bool)>,
    /// The dead process's state record (kept as the tmpfs would keep it).
    state: Vec<u8>,
    writer: RecordWriter,
    down: bool,
    gap_ns: Nanos,
    cycle_s: f64,
    telegram: Vec<u8>,
    reply: Vec<u8>,
    arriving: Vec<Datagram>,
    back: Vec<Vec<u8>>,
}

impl Lockstep {
    /// The endpoint for `gw` on the controller's Ethernet config `rsi`, a mock
    /// KR C2 with `robot`, and the scenario's world and link. The endpoint
    /// counts time as the gateway does (`gw.rsi.cycle`).
    pub fn new(
        s: &Scenario,
        rsi: &RsiConfig,
        gw: &GatewayConfig,
        robot: MockParams,
    ) -> Result<Self, ExperimentError> {
        let cycle_ns = Nanos::from_duration(gw.rsi.cycle);
        let crashes = s.link.faults.gateway_crashes(cycle_ns);
        Ok(Self {
            endpoint: RsiEndpoint::new(rsi, gw)?,
            mock: MockKrc::new(rsi, robot)?,
            world: s.world()?,
            rsi: rsi.clone(),
            gw: gw.clone(),
            link: Link::new(&s.link.faults, cycle_ns),
            addresses: Addresses::default(),
            state: vec![0u8; if crashes.is_empty() { 0 } else { RECORD_LEN }],
            crashes,
            writer: RecordWriter::default(),
            down: false,
            gap_ns: cycle_ns.saturating_mul(u64::from(gw.rsi.restart_gap_cycles)),
            cycle_s: s.robot.cycle,
            cycle_ns,
            telegram: Vec::with_capacity(4096),
            reply: Vec::with_capacity(4096),
            arriving: Vec::new(),
            back: Vec::new(),
        })
    }

    /// Cycle `k`: the mock's telegram through the link to the endpoint (with
    /// the world's reading), the replies through the link to the mock. The
    /// pose the telegram reported, or `None` once the mock has stopped RSI.
    pub fn step(
        &mut self,
        k: u64,
        observer: &mut dyn Observer,
    ) -> Result<Option<[f64; 6]>, ExperimentError> {
        if self.mock.tick(&mut self.telegram).is_none() {
            return Ok(None);
        }
        self.crash_faults(k)?;
        let pose = self.mock.actual_pose();
        let mut sensor = self.world.sense(pose, self.cycle_s);
        observer.sense(k, &mut sensor);
        let true_force = self.world.true_force();
        let now = Mono::ZERO + self.cycle_ns * k;
        self.link.recycle(&mut self.arriving);
        self.link.transmit(now, &self.telegram, &mut self.arriving);
        let keep_state = !self.crashes.is_empty();
        for d in &self.arriving {
            let from = self.addresses.of(d.source);
            let handled = if self.down {
                Handled::Ignored
            } else {
                let mut io = Io {
                    sensor,
                    state: keep_state.then_some((self.state.as_mut_slice(), &mut self.writer)),
                    observer: &mut *observer,
                };
                self.endpoint
                    .exchange(d.at_ns, from, &d.bytes, &mut io, &mut self.reply)
            };
            let answered = handled.replied();
            if answered {
                // The endpoint answers the datagram's source address.
                self.link.reply(d.source, &self.reply);
            }
            observer.exchange(&Exchange {
                cycle: k,
                t: now.as_ns() as f64 * 1e-9,
                source: d.source,
                from,
                fault: d.fault,
                telegram: &d.bytes,
                handled: &handled,
                reply: answered.then_some(self.reply.as_slice()),
                true_force,
            });
        }
        self.link.recycle_replies(&mut self.back);
        self.link.take_replies(&mut self.back);
        for r in &self.back {
            let outcome = self.mock.on_reply(r);
            observer.delivered(&Delivered {
                cycle: k,
                reply: r,
                outcome: &outcome,
            });
        }
        Ok(Some(pose))
    }

    /// `gateway-crash` faults: the process dies at their first cycle and a
    /// new one starts at their end, with the dead one's state record (or
    /// none: `cold`).
    fn crash_faults(&mut self, k: u64) -> Result<(), ExperimentError> {
        for &(from, until, resume) in &self.crashes {
            if k == from {
                self.down = true;
            }
            if until == Some(k) {
                self.endpoint = RsiEndpoint::new(&self.rsi, &self.gw)?;
                let now = Mono::ZERO + self.cycle_ns * k;
                // `cold`: the new process has no state file (`rsi.state_file = ""`).
                let startup = if resume {
                    restart::judge(
                        now,
                        &self.state,
                        LOCKSTEP_BOOT,
                        self.endpoint.config_hash(),
                        self.gap_ns,
                    )
                } else {
                    Startup::FailStop(FailStopReason::NoStateFile)
                };
                self.endpoint.start(now, startup);
                self.writer = RecordWriter::after(&self.state);
                self.down = false;
            }
        }
        Ok(())
    }
}
