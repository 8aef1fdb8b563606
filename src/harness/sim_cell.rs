//! `forcegate sim`: a whole simulated cell on real sockets — the mock KR C2
//! and the ATI RDT emulator sharing one world — against a gateway. The robot
//! pose from the mock's plant drives the environment; the emulator streams the
//! reaction the sensor would measure. The gateway cannot tell it from a cell.
//! The scenario's `[link]` faults (`sim::link`) sit between the mock and the
//! gateway's socket, exactly as in the lockstep experiment.

use std::io;
use std::net::SocketAddr;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use thiserror::Error;

use crate::analysis::metrics::ExperimentMetrics;
use crate::cycle::record::{CycleRecord, ReplyKind};
use crate::cycle::{CycleOutput, RobotState};
use crate::ft::SampleRecord;
use crate::ft::client::RecordFate;
use crate::ft::rdt::Calibration;
use crate::harness::ft_emulator::{EmulatorError, FtEmulator, RunningEmulator};
use crate::harness::mock_krc::{self as mock_io, MockReport, MockRun};
use crate::platform::clock;
use crate::record::RecorderTaps;
use crate::rsi::config::RsiConfig;
use crate::sim::experiment::{self, Recorded};
use crate::sim::ft_device::DeviceConfig;
use crate::sim::mock_krc::{MockError, MockKrc, MockStats};
use crate::sim::scenario::Scenario;

/// Why the simulated cell could not run.
#[derive(Debug, Error)]
pub enum SimError {
    /// The emulator could not start.
    #[error(transparent)]
    Emulator(#[from] EmulatorError),
    /// The mock could not be built.
    #[error(transparent)]
    Mock(#[from] MockError),
    /// Socket trouble on the robot side.
    #[error("mock KR C2 socket")]
    Io(#[from] io::Error),
    /// The sensor model rejected its parameters.
    #[error("sensor model")]
    Sensor(#[from] crate::ft::processing::ProcessingError),
    /// Metrics failed.
    #[error("metrics: {0}")]
    Metrics(String),
}

/// What the cell saw.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CellReport {
    /// Metrics of the true contact force, as in `experiment`.
    pub metrics: ExperimentMetrics,
    /// The mock controller's counters (late replies!).
    pub mock: MockStats,
    /// Why the mock stopped RSI, if it did.
    pub stopped: Option<String>,
    /// Invalid replies (first few).
    pub invalid_replies: Vec<String>,
    /// What the scenario's `[link]` faults did.
    pub link: crate::sim::link::LinkStats,
    /// Time series.
    #[serde(skip)]
    pub trace: Recorded,
}

/// The cell's RDT emulator, driven by the world.
pub struct Sensor(RunningEmulator);

impl Sensor {
    /// Binds the emulator at `listen` with the scenario's sensor settings.
    pub fn start(s: &Scenario, listen: SocketAddr) -> Result<Self, SimError> {
        let rate = (f64::from(s.sensor.samples_per_cycle.max(1)) / s.robot.cycle)
            .round()
            .clamp(1.0, 7000.0);
        let config = DeviceConfig {
            calibration: Calibration::default(),
            output_rate_hz: rate as u32,
            records_per_packet: 1,
            noise_force_n: s.sensor.noise_force,
            noise_torque_nm: s.sensor.noise_torque,
            ..DeviceConfig::default()
        };
        Ok(Self(
            FtEmulator::bind(listen, config, s.sensor.seed)?.spawn()?,
        ))
    }

    /// Where the emulator listens.
    pub fn local_addr(&self) -> SocketAddr {
        self.0.local_addr()
    }
}

/// Runs the robot side of the cell against `gateway`, with the sensor already
/// started. Real-time pacing at the scenario's cycle.
pub fn run(
    s: &Scenario,
    rsi: &RsiConfig,
    gateway: SocketAddr,
    sensor: &Sensor,
    stop: &AtomicBool,
) -> Result<CellReport, SimError> {
    run_recorded(s, rsi, gateway, sensor, stop, None)
}

/// The setpoint the scenario's schedule gives at robot time `t` (steps).
fn scheduled_setpoint(s: &Scenario, t: f64) -> f64 {
    s.control
        .schedule
        .iter()
        .rev()
        .find(|p| p.at <= t)
        .map_or_else(|| s.control.default_setpoint(), |p| p.setpoint)
}

/// Like [`run`], recording the robot side into `recorder`'s taps (`sim
/// --record`): per exchange the telegram's state, the correction the mock
/// applied and the world's true contact force, and the wrench the emulator
/// streamed.
pub fn run_recorded(
    s: &Scenario,
    rsi: &RsiConfig,
    gateway: SocketAddr,
    sensor: &Sensor,
    stop: &AtomicBool,
    recorder: Option<&mut RecorderTaps>,
) -> Result<CellReport, SimError> {
    run_cell(s, rsi, gateway, sensor, stop, recorder, false)
}

/// Like [`run`], but the mock sends the next telegram as soon as the reply is
/// in (faster than real time: serve the gateway with `rsi.clock_check = false`).
/// The emulator still streams in real time at its rate, so the gateway reads
/// the newest sample it has, as it would from a real sensor.
pub fn run_lockstep(
    s: &Scenario,
    rsi: &RsiConfig,
    gateway: SocketAddr,
    sensor: &Sensor,
    stop: &AtomicBool,
) -> Result<CellReport, SimError> {
    run_cell(s, rsi, gateway, sensor, stop, None, true)
}

fn run_cell(
    s: &Scenario,
    rsi: &RsiConfig,
    gateway: SocketAddr,
    sensor: &Sensor,
    stop: &AtomicBool,
    mut recorder: Option<&mut RecorderTaps>,
    lockstep: bool,
) -> Result<CellReport, SimError> {
    let mut mock = MockKrc::new(rsi, s.mock_params())?;
    let mut world = s.world()?;
    // Robot at rest at the start pose: the sensor streams that before RSI starts.
    let shared = sensor.0.wrench().clone();
    shared.set(world.update(s.robot.start_pose, s.robot.cycle));
    let start_force = world.true_force();
    let run = MockRun {
        gateway,
        protocol: rsi.protocol,
        lockstep,
        cycle: Duration::from_secs_f64(s.robot.cycle),
        cycles: Some((s.duration / s.robot.cycle).round() as u64),
        reply_timeout: Duration::from_secs(1),
    };
    let mut rec = Recorded::default();
    let cycle = s.robot.cycle;
    let n = s.control.contact_direction;
    let norm = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        .sqrt()
        .max(f64::MIN_POSITIVE);
    let mut k = 0u64;
    let world_pos = std::cell::Cell::new(0.0);
    let true_force = std::cell::Cell::new(0.0);
    let wrench = std::cell::Cell::new(crate::ft::Wrench::ZERO);
    let report: MockReport = mock_io::run_faulty(
        &mut mock,
        &run,
        &s.link.faults,
        stop,
        |m| {
            let pose = m.actual_pose();
            let w = world.update(pose, cycle);
            wrench.set(w);
            shared.set(w);
            world_pos.set(world.position(pose));
            true_force.set(world.true_force());
        },
        |x| {
            // The commanded pose's offset from the start: the correction in mm
            // whether the controller takes RKorr or AK (axis degrees).
            let (cmd, start) = (x.mock.commanded_pose(), x.mock.start_pose());
            let c: [f64; 3] = std::array::from_fn(|i| cmd[i] - start[i]);
            rec.t.push(k as f64 * cycle);
            // The schedule's setpoint: the pass metrics' target (the gateway's own
            // setpoint is not on the wire).
            rec.setpoint.push(scheduled_setpoint(s, k as f64 * cycle));
            rec.true_force.push(true_force.get());
            rec.force.push(true_force.get());
            rec.position.push(world_pos.get());
            rec.correction
                .push((c[0] * n[0] + c[1] * n[1] + c[2] * n[2]) / norm);
            if let Some(taps) = recorder.as_deref_mut() {
                record_exchange(taps, s, &x, k, true_force.get(), wrench.get());
            }
            k += 1;
        },
    )?;
    if rec.t.is_empty() {
        // Stopped (Ctrl-C) before the first cycle ended: the start is the record.
        rec.t.push(0.0);
        rec.setpoint.push(scheduled_setpoint(s, 0.0));
        rec.true_force.push(start_force);
        rec.force.push(start_force);
        rec.position.push(0.0);
        rec.correction.push(0.0);
    }
    let metrics = experiment::metrics_of(s, &rec).map_err(SimError::Metrics)?;
    Ok(CellReport {
        metrics,
        mock: mock.stats(),
        stopped: mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
        invalid_replies: report.invalid_messages,
        link: report.link,
        trace: rec,
    })
}

/// The robot side's view of one exchange, as the recorder's records.
fn record_exchange(
    taps: &mut RecorderTaps,
    s: &Scenario,
    x: &mock_io::Exchange<'_>,
    k: u64,
    force: f64,
    wrench: crate::ft::Wrench,
) {
    let now = clock::now();
    let t = k as f64 * s.robot.cycle;
    let c = x.mock.correction();
    let sample = SampleRecord {
        t_ns: now,
        rdt_sequence: (k as u32).wrapping_add(1),
        ft_sequence: (k as u32).wrapping_add(1),
        status: 0,
        wrench,
        fate: RecordFate::Accepted,
        usable: true,
    };
    let _ = taps.sensor_records.push(sample);
    let record = CycleRecord {
        rx_ns: now,
        turnaround_ns: crate::time::Nanos::ZERO,
        late: !x.answered,
        sent: x.answered,
        session: 1,
        reply: ReplyKind::Law,
        state: RobotState {
            ipoc: x.ipoc,
            actual: Some(x.mock.actual_pose()),
            cycle_index: k,
            ..RobotState::default()
        },
        output: CycleOutput {
            correction: c,
            absolute: c,
            t,
            force,
            force_usable: true,
            setpoint: scheduled_setpoint(s, t),
            in_contact: force > s.control.gain_switching.force_on,
            law_ran: x.answered,
            enabled: true,
            ..CycleOutput::default()
        },
        law: s.control.law,
        mode: s.robot.correction,
        samples: 1,
        status: Default::default(),
    };
    let (ring, dropped) = &mut taps.cycle_records;
    if ring.push(record).is_err() {
        dropped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
}
