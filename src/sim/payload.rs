//! `forcegate identify-payload --lockstep SCENARIO`: the tool tilted through a few
//! orientations by the gateway's `[[script]]` (absolute A B C corrections, ramped
//! one step per cycle at `control.limits.max_rotation_rate`), against the
//! scenario's mock KR C2 in lockstep, through the real endpoint. Every cycle the
//! robot's `RIst` and the raw sensor-frame reading of the scenario's world (which
//! puts the tool load's weight into it at the robot's orientation, `sim::world`)
//! go to [`HoldDetector`]; the held orientations are what `ident::payload::fit`
//! fits. Deterministic; no sockets, no clock.
//!
//! [`check_tilt`] is the check of the result: the tool tilted again with the
//! compensation a config gives, the gateway's own `WrenchProcessor` run on every
//! cycle's raw reading and `RIst` (the script does not run the law, so the cycle
//! does not process the force itself).

use std::time::Duration;

use crate::config::{GatewayConfig, ScriptStep};
use crate::ft::Wrench;
use crate::ft::processing::WrenchProcessor;
use crate::ident::payload::{HoldConfig, HoldDetector, Still};
use crate::rsi::config::RsiConfig;
use crate::sim::lockstep::{ETHERNET_CONFIG, ExperimentError, Lockstep, Observer};
use crate::sim::scenario::Scenario;

/// Rest before the first ramp, s.
pub const LEAD_IN: f64 = 0.2;

/// The tilt sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltPlan {
    /// Tilt of each held orientation from the start pose, deg (B and C).
    pub tilt_deg: f64,
    /// Time each orientation counts as held (after the robot settled), s.
    pub hold_s: f64,
    /// Time the robot is given to settle after a ramp, s (a few `T_Rob`).
    pub settle_s: f64,
    /// Ramp rate, deg/s (`control.limits.max_rotation_rate`).
    pub rate: f64,
}

impl TiltPlan {
    /// The plan for `gw`: ramps at its `max_rotation_rate`, settling for
    /// `6·T_Rob + T_d` of its `[cell]`.
    pub fn for_config(gw: &GatewayConfig, tilt_deg: f64, hold_s: f64) -> Self {
        Self {
            tilt_deg,
            hold_s,
            settle_s: 6.0 * gw.cell.t_rob + gw.cell.t_d,
            rate: gw.control.limits.max_rotation_rate,
        }
    }

    /// The A B C corrections held in turn: the start orientation, ±tilt about B,
    /// ±tilt about C, and both at once (the gravity direction in the tool frame
    /// then points along three independent directions; a tilt about A, the base
    /// Z axis for a tool pointing down, would not change it).
    pub fn orientations(&self) -> Vec<[f64; 3]> {
        let t = self.tilt_deg;
        vec![
            [0.0, 0.0, 0.0],
            [0.0, t, 0.0],
            [0.0, -t, 0.0],
            [0.0, 0.0, t],
            [0.0, 0.0, -t],
            [0.0, t, t],
            [0.0, 0.0, 0.0],
        ]
    }

    /// The sequence as script steps at cycle `h` s, and its duration, s.
    pub fn script(&self, h: f64) -> (Vec<ScriptStep>, f64) {
        ramps(
            &self.orientations(),
            self.rate,
            self.settle_s + self.hold_s,
            h,
        )
    }
}

/// Ramps from one A B C correction to the next at `rate` deg/s (one step per
/// cycle `h`), each held for `dwell` s; returns the steps and the end time, s.
pub fn ramps(targets: &[[f64; 3]], rate: f64, dwell: f64, h: f64) -> (Vec<ScriptStep>, f64) {
    let mut steps = Vec::new();
    let mut t = LEAD_IN;
    let mut from = [0.0; 3];
    let push = |steps: &mut Vec<ScriptStep>, t: f64, abc: [f64; 3]| {
        steps.push(ScriptStep {
            at: Duration::from_secs_f64(t.max(0.0)),
            correction: [0.0, 0.0, 0.0, abc[0], abc[1], abc[2]],
        });
    };
    for to in targets {
        let span = (0..3).map(|i| (to[i] - from[i]).abs()).fold(0.0, f64::max);
        let n = (span / (rate.max(1e-6) * h)).ceil().max(1.0) as usize;
        for k in 1..=n {
            let f = k as f64 / n as f64;
            t += h;
            push(
                &mut steps,
                t,
                std::array::from_fn(|i| from[i] + (to[i] - from[i]) * f),
            );
        }
        t += dwell;
        from = *to;
    }
    (steps, t)
}

/// What the tilts found.
#[derive(Debug, Clone, PartialEq)]
pub struct Collected {
    /// The held orientations, in order.
    pub stills: Vec<Still>,
    /// Cycles run.
    pub cycles: u64,
    /// Why the mock stopped RSI, if it did.
    pub stopped: Option<String>,
}

/// Keeps the cycle's raw reading for the cycle's `RIst`.
#[derive(Default)]
struct Reading(Option<Wrench>);

impl Observer for Reading {
    fn sense(&mut self, _cycle: u64, input: &mut crate::cycle::SensorInput) {
        self.0 = if input.usable { input.wrench } else { None };
    }
}

/// The lockstep endpoint config for `gw` on the scenario's robot, serving `script`.
fn lockstep_config(s: &Scenario, gw: &GatewayConfig, script: Vec<ScriptStep>) -> GatewayConfig {
    let mut cfg = gw.clone();
    cfg.rsi.correction = s.robot.correction;
    cfg.rsi.cycle = Duration::from_secs_f64(s.robot.cycle);
    cfg.rsi.decimals = 6;
    cfg.script = script;
    cfg
}

fn ethernet() -> Result<RsiConfig, ExperimentError> {
    Ok(RsiConfig::parse(
        ETHERNET_CONFIG,
        "embedded rsi_configs/krc2/ethernet_udp.xml",
    )?)
}

/// Runs `plan` on the scenario's cell with the gateway side of `gw` (its limits;
/// its law is replaced by the tilts) and collects the held orientations.
pub fn collect(
    s: &Scenario,
    gw: &GatewayConfig,
    plan: &TiltPlan,
    hold: HoldConfig,
) -> Result<Collected, ExperimentError> {
    let (script, end) = plan.script(s.robot.cycle);
    let cfg = lockstep_config(s, gw, script);
    let mut run = Lockstep::new(s, &ethernet()?, &cfg, s.mock_params())?;
    let mut holds = HoldDetector::new(hold);
    let mut reading = Reading::default();
    let cycles = (end / s.robot.cycle).ceil() as u64;
    let mut k = 0;
    while k < cycles {
        let Some(pose) = run.step(k, &mut reading)? else {
            break;
        };
        holds.push(pose, reading.0.take());
        k += 1;
    }
    holds.close();
    Ok(Collected {
        stills: holds.stills().to_vec(),
        cycles: k,
        stopped: run
            .mock
            .stop_reason()
            .map(|r| r.controller_messages().join(" / ")),
    })
}

/// The compensated wrench while the tool tilted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilted {
    /// Largest |compensated force| (all three components), N.
    pub max_force: f64,
    /// Largest |pressing force| along n, N.
    pub max_contact_force: f64,
    /// Largest tilt reached (RIst, from the start orientation, B or C), deg.
    pub max_tilt: f64,
    /// Cycles run.
    pub cycles: u64,
}

/// Tilts the tool by `tilt_deg` about B, back, then about C and back (free space),
/// and runs the compensation of `gw.sensor.processing` (its tool load, bias and
/// orientation source) on every cycle's raw reading and `RIst`.
pub fn check_tilt(
    s: &Scenario,
    gw: &GatewayConfig,
    tilt_deg: f64,
) -> Result<Tilted, ExperimentError> {
    let t = tilt_deg;
    let targets = [
        [0.0, t, 0.0],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, t],
        [0.0, 0.0, 0.0],
    ];
    let dwell = 6.0 * gw.cell.t_rob + gw.cell.t_d;
    let (script, end) = ramps(
        &targets,
        gw.control.limits.max_rotation_rate,
        dwell,
        s.robot.cycle,
    );
    let cfg = lockstep_config(s, gw, script);
    let mut processing = cfg.sensor.processing.clone();
    processing.contact_direction = cfg.control.contact_direction;
    let mut processor = WrenchProcessor::new(&processing)?;
    let mut run = Lockstep::new(s, &ethernet()?, &cfg, s.mock_params())?;
    let start = s.robot.start_pose;
    let mut reading = Reading::default();
    let mut out = Tilted {
        max_force: 0.0,
        max_contact_force: 0.0,
        max_tilt: 0.0,
        cycles: 0,
    };
    let cycles = (end / s.robot.cycle).ceil() as u64;
    for k in 0..cycles {
        let Some(pose) = run.step(k, &mut reading)? else {
            break;
        };
        out.cycles = k + 1;
        let Some(raw) = reading.0.take() else {
            continue;
        };
        let abc = processing.tool_abc(Some([pose[3], pose[4], pose[5]]));
        let p = processor.process(raw, abc, s.robot.cycle)?;
        out.max_force = out.max_force.max(p.base.force.norm());
        out.max_contact_force = out.max_contact_force.max(p.contact_force.abs());
        for i in 4..6 {
            let d = (pose[i] - start[i] + 180.0).rem_euclid(360.0) - 180.0;
            out.max_tilt = out.max_tilt.max(d.abs());
        }
    }
    Ok(out)
}
