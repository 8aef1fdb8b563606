//! The controller the cycle calls once per telegram: setpoint → law(s) → limits → correction.
//!
//! Unusable force (`force_usable == false`, or a non-finite force or position): the
//! correction is HELD at the last value sent and no law state advances. Why hold: in
//! absolute mode zeroing would jump the robot back to the start pose, and integrating a
//! stale force winds up (damping / I laws would keep pushing into the part). The gateway
//! decides how long a hold may last before it stops RSI.

use super::axis::AxisInput;
use super::config::{ControlConfig, LawKind};
use super::contact::ContactDetector;
use super::damping::Damping;
use super::error::ControlError;
use super::explicit_i::ExplicitI;
use super::explicit_p::ExplicitP;
use super::impedance::Impedance;
use super::limits::AxisLimit;
use super::schedule::Schedule;
use super::stiffness::Stiffness;
use super::task_space::TaskSpace;
use nalgebra::Vector3;

/// What the cycle hands the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlInput {
    /// Seconds since RSI start (drives the schedule).
    pub t: f64,
    /// This cycle's length, s (non-positive or non-finite: the nominal dt is used).
    pub dt: f64,
    /// Processed wrench in the base frame, N / N·m (used in per-axis mode).
    pub reaction_base: [f64; 6],
    /// Pressing force F along n, N (used in contact-direction mode).
    pub contact_force: f64,
    /// Actual pose minus pose at start (RIst − RIst_start), mm / deg.
    pub actual_offset: [f64; 6],
    /// False when the force sample is stale or invalid: hold the correction.
    pub force_usable: bool,
    /// Run-time setpoint from a telegram field; overrides the schedule when `Some`.
    pub external_setpoint: Option<f64>,
}

/// What the controller hands back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Absolute offset from the pose at start to send (RKorr), mm / deg.
    pub correction: [f64; 6],
    /// Setpoint in effect (X_d mm, Ẋ_d mm/s or F_d N).
    pub setpoint: f64,
    /// Contact state (any selected axis in per-axis mode).
    pub in_contact: bool,
    /// A limit clipped the correction this cycle.
    pub saturated: bool,
    /// Law that ran.
    pub law: LawKind,
    /// ΔX along n (per-axis mode: the first selected axis).
    pub along_n: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum AxisLaw {
    None,
    Stiffness(Stiffness),
    Damping(Damping),
    Impedance(Impedance),
    ExplicitP(ExplicitP),
    ExplicitI(ExplicitI),
}

impl AxisLaw {
    fn step(&mut self, i: &AxisInput) -> f64 {
        match self {
            AxisLaw::None => 0.0,
            AxisLaw::Stiffness(l) => l.step(i),
            AxisLaw::Damping(l) => l.step(i),
            AxisLaw::Impedance(l) => l.step(i),
            AxisLaw::ExplicitP(l) => l.step(i),
            AxisLaw::ExplicitI(l) => l.step(i),
        }
    }

    /// Anti-windup for the laws with memory; stiffness and P are memoryless in the command.
    fn track(&mut self, setpoint: f64, applied: f64) {
        match self {
            AxisLaw::Damping(l) => l.track(applied),
            AxisLaw::Impedance(l) => l.track(setpoint, applied),
            AxisLaw::ExplicitI(l) => l.track(applied),
            AxisLaw::None | AxisLaw::Stiffness(_) | AxisLaw::ExplicitP(_) => {}
        }
    }

    fn reset(&mut self) {
        match self {
            AxisLaw::None => {}
            AxisLaw::Stiffness(l) => l.reset(),
            AxisLaw::Damping(l) => l.reset(),
            AxisLaw::Impedance(l) => l.reset(),
            AxisLaw::ExplicitP(l) => l.reset(),
            AxisLaw::ExplicitI(l) => l.reset(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Channel {
    law: AxisLaw,
    /// This axis's own constant setpoint (`control.per_axis`), if any.
    own_setpoint: Option<f64>,
    contact: ContactDetector,
    limit: AxisLimit,
    last: f64,
}

/// Force controller for all selected axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    kind: LawKind,
    space: TaskSpace,
    dt: f64,
    schedule: Schedule,
    channels: [Channel; 6],
}

fn build_law(cfg: &ControlConfig, dt: f64) -> AxisLaw {
    match cfg.law {
        LawKind::None => AxisLaw::None,
        LawKind::Stiffness => {
            let s = &cfg.stiffness;
            AxisLaw::Stiffness(Stiffness::new(
                s.c,
                s.filter_f1,
                s.filter_f2,
                s.filter_f3,
                s.trajectory.map(|t| (t.max_velocity, t.max_acceleration)),
            ))
        }
        LawKind::Damping => {
            let d = &cfg.damping;
            AxisLaw::Damping(Damping::new(d.d, d.d_free, d.d_contact))
        }
        LawKind::Impedance => {
            let i = &cfg.impedance;
            AxisLaw::Impedance(Impedance::new(i.m, i.d, i.c, dt))
        }
        LawKind::ExplicitP => {
            let p = &cfg.explicit_p;
            AxisLaw::ExplicitP(ExplicitP::new(
                p.kp,
                p.kp_free,
                p.kp_contact,
                cfg.gain_switching.blend,
            ))
        }
        LawKind::ExplicitI => {
            let i = &cfg.explicit_i;
            AxisLaw::ExplicitI(ExplicitI::new(
                i.ki,
                i.ki_free,
                i.ki_contact,
                i.kp,
                i.integral_limit,
            ))
        }
    }
}

impl Controller {
    /// Validates `cfg` and builds the laws for the nominal cycle `dt` (s).
    pub fn new(cfg: &ControlConfig, dt: f64) -> Result<Self, ControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Invalid {
                key: "dt",
                value: dt,
                why: "cycle time must be > 0",
            });
        }
        cfg.validate()?;
        let space = match cfg.axes {
            Some(sel) => TaskSpace::Axes(sel),
            None => TaskSpace::Contact(Vector3::from(cfg.contact_direction)),
        };
        let l = &cfg.limits;
        let g = &cfg.gain_switching;
        let channels = std::array::from_fn(|i| {
            let (axis_cfg, own) = cfg.for_axis(i);
            Channel {
                law: build_law(&axis_cfg, dt),
                own_setpoint: own.then(|| axis_cfg.default_setpoint()),
                contact: ContactDetector::new(g.force_on, g.force_off),
                limit: if i < 3 {
                    AxisLimit {
                        max_abs: l.max_correction,
                        max_rate: l.max_rate,
                    }
                } else {
                    AxisLimit {
                        max_abs: l.max_rotation,
                        max_rate: l.max_rotation_rate,
                    }
                },
                last: 0.0,
            }
        });
        Ok(Self {
            kind: cfg.law,
            space,
            dt,
            schedule: Schedule::new(cfg.schedule.clone(), cfg.default_setpoint()),
            channels,
        })
    }

    /// The task space in use.
    pub fn task_space(&self) -> TaskSpace {
        self.space
    }

    /// One cycle. No allocation, no clock.
    pub fn step(&mut self, input: &ControlInput) -> ControlOutput {
        let dt = if input.dt.is_finite() && input.dt > 0.0 {
            input.dt
        } else {
            self.dt
        };
        let setpoint = match input.external_setpoint {
            Some(v) if v.is_finite() => v,
            _ => self.schedule.value_at(input.t),
        };
        let mut saturated = false;
        let mut in_contact = false;
        let mut correction = [0.0; 6];
        let mut along_n = 0.0;
        if self.kind == LawKind::None {
            return ControlOutput {
                correction,
                setpoint,
                in_contact,
                saturated,
                law: self.kind,
                along_n,
            };
        }
        match self.space {
            TaskSpace::Contact(n) => {
                let a = &input.actual_offset;
                let position = a[0] * n[0] + a[1] * n[1] + a[2] * n[2];
                let ch = &mut self.channels[0];
                let (v, s) = run(
                    ch,
                    input.contact_force,
                    position,
                    setpoint,
                    input.force_usable,
                    dt,
                );
                saturated = s;
                in_contact = ch.contact.in_contact();
                along_n = v;
                for k in 0..3 {
                    correction[k] = v * n[k];
                }
            }
            TaskSpace::Axes(sel) => {
                let mut first = true;
                for (k, ch) in self.channels.iter_mut().enumerate() {
                    if !sel[k] {
                        continue;
                    }
                    let force = -input.reaction_base[k];
                    let axis_setpoint = ch.own_setpoint.unwrap_or(setpoint);
                    let (v, s) = run(
                        ch,
                        force,
                        input.actual_offset[k],
                        axis_setpoint,
                        input.force_usable,
                        dt,
                    );
                    saturated |= s;
                    in_contact |= ch.contact.in_contact();
                    correction[k] = v;
                    if first {
                        along_n = v;
                        first = false;
                    }
                }
            }
        }
        ControlOutput {
            correction,
            setpoint,
            in_contact,
            saturated,
            law: self.kind,
            along_n,
        }
    }

    /// Back to the state at RSI start (zero correction, free space).
    pub fn reset(&mut self) {
        for ch in &mut self.channels {
            ch.law.reset();
            ch.contact.reset();
            ch.last = 0.0;
        }
    }
}

/// Runs one axis: hold on unusable input, else contact → law → limits → anti-windup.
fn run(
    ch: &mut Channel,
    force: f64,
    position: f64,
    setpoint: f64,
    usable: bool,
    dt: f64,
) -> (f64, bool) {
    if !(usable && force.is_finite() && position.is_finite()) {
        return (ch.last, false);
    }
    let in_contact = ch.contact.update(force);
    let raw = ch.law.step(&AxisInput {
        force,
        position,
        setpoint,
        in_contact,
        dt,
    });
    let (out, clipped) = ch.limit.apply(raw, ch.last, dt);
    if clipped {
        ch.law.track(setpoint, out);
    }
    ch.last = out;
    (out, clipped)
}
