//! The controller the cycle calls once per telegram: setpoint → law(s) → limits → correction.
//!
//! Unusable force (`force_usable == false`, or a non-finite force or position): the
//! correction is HELD at the last value sent and no law state advances. Why hold: in
//! absolute mode zeroing would jump the robot back to the start pose, and integrating a
//! stale force winds up (damping / I laws would keep pushing into the part). The gateway
//! decides how long a hold may last before it stops RSI.

use super::approach::{Approach, ApproachInput, LagModel, Target};
use super::axis::AxisInput;
use super::config::{AXIS_NAMES, ControlConfig, DT_CAP_CYCLES, LawKind, TaskFrame, TurnAbout};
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
use super::torque::Torque;
use super::tracking::SurfaceTracker;
use crate::kin::pose::{AbcRotation, abc_from_rotation};
use nalgebra::{Rotation3, Vector3};

/// What per-axis mode's task frame needs besides [`ControlInput`]: the
/// actual pose (`RIst`) and the pose at RSI start, X Y Z (mm) A B C (deg) —
/// without them the rotational axes and the tool frame hold their correction —
/// and the robot program's run-time selection and targets, if it sends them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TaskInput {
    /// The actual pose this cycle.
    pub actual: Option<[f64; 6]>,
    /// The pose at RSI start (what `RKorr` offsets).
    pub start: Option<[f64; 6]>,
    /// `control.selection_source`: the force-controlled axes as a bitmask
    /// (bit 0 = X … bit 5 = C), a subset of `control.axes`.
    pub selection: Option<f64>,
    /// `control.target_sources.<axis>`: the axis's target (the law's setpoint
    /// unit; A B C: τ_d, N·m).
    pub targets: [Option<f64>; 6],
}

/// Whether `v` is a selection bitmask within `available`: a whole number
/// 0..=63 with no bit outside it.
fn selection_mask(v: f64, available: [bool; 6]) -> Option<[bool; 6]> {
    if !(v.is_finite() && (0.0..=63.0).contains(&v) && v.fract() == 0.0) {
        return None;
    }
    let bits = v as u8;
    let mask: [bool; 6] = std::array::from_fn(|k| bits & (1 << k) != 0);
    mask.iter()
        .zip(available)
        .all(|(m, a)| !m || a)
        .then_some(mask)
}

/// Rotational axes A, B, C turn about Z, Y, X (KUKA's `Rz(A)·Ry(B)·Rx(C)`):
/// the index of each one's torque / rotation-vector component.
const ROT_COMPONENT: [usize; 3] = [2, 1, 0];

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
    /// The contact gain in effect (d_contact N·s/mm, ki_contact mm/(N·s), c N/mm;
    /// 0 for laws without one), first selected axis.
    pub gain: f64,
    /// The run-time setpoint from the telegram was outside the law's range
    /// ([`setpoint_bound`]) or not finite: refused, the last valid one held.
    pub setpoint_refused: bool,
    /// The run-time selection or an axis target from the telegram was refused
    /// (not a bitmask within `control.axes`; a target not finite or beyond its
    /// bound): the last valid one stays in effect.
    pub task_refused: bool,
}

#[derive(Debug, Clone, PartialEq)]
enum AxisLaw {
    None,
    Stiffness(Stiffness),
    Damping(Damping),
    Impedance(Impedance),
    ExplicitP(ExplicitP),
    ExplicitI(ExplicitI),
    Torque(Torque),
}

impl AxisLaw {
    fn step(&mut self, i: &AxisInput) -> f64 {
        match self {
            AxisLaw::None => 0.0,
            AxisLaw::Torque(l) => l.step(i),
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
            AxisLaw::Torque(l) => l.track(applied),
            AxisLaw::None | AxisLaw::Stiffness(_) | AxisLaw::ExplicitP(_) => {}
        }
    }

    /// Makes the command this cycle `applied` (approach landing), bumplessly.
    fn rebase(&mut self, applied: f64, i: &AxisInput) {
        match self {
            AxisLaw::None => {}
            AxisLaw::Stiffness(l) => l.rebase(applied),
            AxisLaw::Damping(l) => l.track(applied),
            AxisLaw::Impedance(l) => l.rebase(i.setpoint, applied),
            AxisLaw::ExplicitP(l) => l.rebase(applied, i),
            AxisLaw::ExplicitI(l) => l.track(applied),
            AxisLaw::Torque(l) => l.track(applied),
        }
    }

    /// The adaptable contact gain, if the law has one.
    fn contact_gain(&self) -> Option<f64> {
        match self {
            AxisLaw::Stiffness(l) => Some(l.contact_gain()),
            AxisLaw::Damping(l) => Some(l.contact_gain()),
            AxisLaw::ExplicitI(l) => Some(l.contact_gain()),
            AxisLaw::None | AxisLaw::Impedance(_) | AxisLaw::ExplicitP(_) | AxisLaw::Torque(_) => {
                None
            }
        }
    }

    fn set_contact_gain(&mut self, g: f64, force: f64) {
        match self {
            AxisLaw::Stiffness(l) => l.set_contact_gain(g, force),
            AxisLaw::Damping(l) => l.set_contact_gain(g),
            AxisLaw::ExplicitI(l) => l.set_contact_gain(g),
            AxisLaw::None | AxisLaw::Impedance(_) | AxisLaw::ExplicitP(_) | AxisLaw::Torque(_) => {}
        }
    }

    /// Where the law settles with setpoint `r`, for the landing target.
    fn target(&self, r: f64, d_nominal: f64) -> Target {
        match self {
            AxisLaw::None | AxisLaw::Torque(_) => Target::Surface,
            AxisLaw::Stiffness(l) => Target::Spring {
                c: l.contact_gain(),
                x_d: r,
            },
            AxisLaw::Damping(_) => Target::Force(d_nominal * r),
            AxisLaw::Impedance(l) => match l.stiffness() {
                c if c > 0.0 => Target::Spring { c, x_d: r },
                _ => Target::Surface,
            },
            AxisLaw::ExplicitP(_) | AxisLaw::ExplicitI(_) => Target::Force(r),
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
            AxisLaw::Torque(l) => l.reset(),
        }
    }

    fn is_torque(&self) -> bool {
        matches!(self, AxisLaw::Torque(_))
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Channel {
    law: AxisLaw,
    /// This axis's own constant setpoint (`control.per_axis`), if any.
    own_setpoint: Option<f64>,
    contact: ContactDetector,
    /// Lead-compensated approach (`control.approach.enabled`), else `None`: then the
    /// hysteresis detector alone switches the gains, as without it.
    approach: Option<Approach>,
    /// Surface tracking (`control.tracking.enabled`): its feed-forward is added
    /// to the law's command.
    tracking: Option<SurfaceTracker>,
    /// The feed-forward in the last command sent, mm.
    feed_forward: f64,
    /// `control.turn_about = "contact"`: how far this (translational) axis
    /// has followed the contact point the tool turns about, mm; added to the
    /// law's command like the tracking feed-forward.
    pivot: f64,
    /// Landing steps: `max_step` per reply instead of `max_rate·dt`.
    landing_step: f64,
    /// The nominal damping d of eq. (8) (damping law), for the landing target.
    d_nominal: f64,
    limit: AxisLimit,
    last: f64,
    /// A resumed session (`Controller::resume`): the next step holds `last`
    /// and re-bases the law on its real input, bumplessly.
    resumed: bool,
}

/// Force controller for all selected axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    kind: LawKind,
    space: TaskSpace,
    dt: f64,
    schedule: Schedule,
    channels: [Channel; 6],
    /// Largest magnitude a run-time setpoint from the telegram may have, in
    /// the law's unit (see [`setpoint_bound`]).
    setpoint_bound: f64,
    /// The last run-time setpoint inside the bound.
    last_external: Option<f64>,
    /// Per-axis mode's task frame (`control.frame`).
    frame: TaskFrame,
    /// Tool frame: the translation commanded so far, base frame, mm (the
    /// channels' increments, each turned into the base by the tool's
    /// orientation of its cycle).
    acc_translation: Vector3<f64>,
    /// Per-axis mode with rotational axes: the rotation commanded so far, base
    /// frame (commanded orientation = this · start orientation).
    acc_rotation: Rotation3<f64>,
    /// A resumed session in per-axis mode: its correction, turned into the
    /// accumulators at the next step that knows the start pose.
    resume_axes: Option<[f64; 6]>,
    /// The axes the robot program may select (`control.axes`).
    available: [bool; 6],
    /// The selection in effect (`control.axes`, or the last valid one from
    /// `control.selection_source`).
    active: [bool; 6],
    /// The largest magnitude of each axis's run-time target.
    target_bounds: [f64; 6],
    /// The last valid run-time target of each axis.
    targets: [Option<f64>; 6],
    /// `control.turn_about = "contact"`, with the force above which the
    /// centre of pressure is taken from the wrench (`gain_switching.force_on`), N.
    turn_about_contact: Option<f64>,
    /// The rotation the last cycle commanded, task frame, rad.
    last_turn: Vector3<f64>,
    /// The start and actual orientations' rotations (kept between cycles).
    start_rot: AbcRotation,
    actual_rot: AbcRotation,
}

/// The largest magnitude a run-time setpoint (`control.setpoint_source`)
/// may have ([`ControlConfig::setpoint_bound`], the law's unit from
/// [`LawKind::setpoint`]). A telegram value beyond it (a corrupted Tech field,
/// 1e308) is refused: the last setpoint inside the bound stays in effect, and
/// [`ControlOutput::setpoint_refused`] says so.
pub fn setpoint_bound(cfg: &ControlConfig) -> f64 {
    cfg.setpoint_bound()
}

/// Whether a run-time setpoint `v` is accepted: finite and `|v| ≤ bound`.
pub(crate) fn setpoint_in_range(v: f64, bound: f64) -> bool {
    v.is_finite() && v.abs() <= bound
}

fn build_law(cfg: &ControlConfig, dt: f64) -> AxisLaw {
    match cfg.law {
        LawKind::None => AxisLaw::None,
        LawKind::Stiffness => {
            let s = &cfg.stiffness;
            AxisLaw::Stiffness(
                Stiffness::new(
                    s.c,
                    s.filter_f1,
                    s.filter_f2,
                    s.filter_f3,
                    s.trajectory.map(|t| (t.max_velocity, t.max_acceleration)),
                )
                .with_blend(cfg.gain_switching.blend),
            )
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
        // The reply guard passes max_rate × 3 cycles per reply; a landing step stays
        // just inside it so the guard never clips (and counts) one.
        let guard_step = l.max_rate * (DT_CAP_CYCLES as f64 * dt);
        let landing_step = match cfg.approach.max_step {
            Some(s) if s > guard_step => {
                return Err(ControlError::Invalid {
                    key: "control.approach.max_step",
                    value: s,
                    why: "must be ≤ control.limits.max_rate × 3 cycles (the reply guard's bound)",
                });
            }
            Some(s) => s,
            None => guard_step * 0.999,
        };
        let prior = LagModel::new(0.5, 0.036, dt).unwrap_or(LagModel {
            delay: 0,
            a: 0.0,
            b1: 0.0,
            b0: 1.0,
            lag_s: 0.0,
        });
        let channels = std::array::from_fn(|i| {
            let (axis_cfg, own) = cfg.for_axis(i);
            let torque = (i >= 3 && cfg.axes.is_some())
                .then(|| cfg.per_axis.get(AXIS_NAMES[i]))
                .flatten()
                .and_then(|o| o.torque.clone());
            let (law, own_setpoint) = match &torque {
                Some(t) => (AxisLaw::Torque(Torque::new(t.d, t.lead)), Some(t.torque)),
                None => (
                    build_law(&axis_cfg, dt),
                    own.then(|| axis_cfg.default_setpoint()),
                ),
            };
            let approach_on = cfg.approach.enabled && torque.is_none();
            Channel {
                law,
                own_setpoint,
                contact: ContactDetector::new(g.force_on, g.force_off),
                approach: approach_on.then(|| {
                    Approach::new(
                        &cfg.approach,
                        g.force_on,
                        g.force_off,
                        landing_step,
                        dt,
                        prior,
                        82.0,
                    )
                }),
                tracking: (cfg.tracking.enabled && cfg.law != LawKind::None)
                    .then(|| SurfaceTracker::new(cfg.tracking, g.force_on, 82.0, 0.5 + 0.036)),
                feed_forward: 0.0,
                pivot: 0.0,
                landing_step,
                d_nominal: axis_cfg.damping.d,
                limit: {
                    // The axis's own limits (`control.limits.per_axis`), else the scalar ones.
                    let (max_abs, max_rate) = l.axis_correction(i);
                    AxisLimit { max_abs, max_rate }
                },
                last: 0.0,
                resumed: false,
            }
        });
        Ok(Self {
            kind: cfg.law,
            space,
            dt,
            schedule: Schedule::new(cfg.schedule.clone(), cfg.default_setpoint()),
            channels,
            setpoint_bound: setpoint_bound(cfg),
            last_external: None,
            frame: cfg.frame,
            acc_translation: Vector3::zeros(),
            acc_rotation: Rotation3::identity(),
            resume_axes: None,
            available: cfg.axes.unwrap_or([false; 6]),
            active: cfg.axes.unwrap_or([false; 6]),
            target_bounds: std::array::from_fn(|k| {
                if k < 3 {
                    setpoint_bound(cfg)
                } else {
                    cfg.limits.axis_load(k).unwrap_or(0.0)
                }
            }),
            targets: [None; 6],
            turn_about_contact: (cfg.turn_about == TurnAbout::Contact)
                .then_some(cfg.gain_switching.force_on),
            last_turn: Vector3::zeros(),
            start_rot: AbcRotation::default(),
            actual_rot: AbcRotation::default(),
        })
    }

    /// The largest magnitude a run-time setpoint may have ([`setpoint_bound`]).
    pub fn setpoint_bound(&self) -> f64 {
        self.setpoint_bound
    }

    /// One cycle without the robot's pose ([`step_at`](Self::step_at) with
    /// none): what the contact direction and the base frame's X Y Z need.
    pub fn step(&mut self, input: &ControlInput) -> ControlOutput {
        self.step_at(input, &TaskInput::default())
    }

    /// One cycle. No allocation, no clock. `pose` carries the actual and
    /// start poses per-axis mode's rotational axes and tool frame work with.
    pub fn step_at(&mut self, input: &ControlInput, pose: &TaskInput) -> ControlOutput {
        let dt = if input.dt.is_finite() && input.dt > 0.0 {
            input.dt
        } else {
            self.dt
        };
        let mut setpoint_refused = false;
        let setpoint = match input.external_setpoint {
            Some(v) if setpoint_in_range(v, self.setpoint_bound) => {
                self.last_external = Some(v);
                v
            }
            Some(_) => {
                setpoint_refused = true;
                self.last_external
                    .unwrap_or_else(|| self.schedule.value_at(input.t))
            }
            None => self.schedule.value_at(input.t),
        };
        let mut saturated = false;
        let mut in_contact = false;
        let mut correction = [0.0; 6];
        let mut along_n = 0.0;
        let task_refused = matches!(self.space, TaskSpace::Axes(_)) && !self.take_task(pose);
        if self.kind == LawKind::None {
            return ControlOutput {
                correction,
                setpoint,
                in_contact,
                saturated,
                law: self.kind,
                along_n,
                gain: 0.0,
                setpoint_refused,
                task_refused: false,
            };
        }
        match self.space {
            TaskSpace::Contact(n) => {
                let a = &input.actual_offset;
                let position = a[0] * n[0] + a[1] * n[1] + a[2] * n[2];
                let ch = &mut self.channels[0];
                let tangential = [
                    a[0] - position * n[0],
                    a[1] - position * n[1],
                    a[2] - position * n[2],
                ];
                let (v, s) = run(
                    ch,
                    input.contact_force,
                    position,
                    tangential,
                    setpoint,
                    input.force_usable,
                    dt,
                );
                saturated = s;
                in_contact = ch.in_contact();
                along_n = v;
                for k in 0..3 {
                    correction[k] = v * n[k];
                }
            }
            TaskSpace::Axes(_) => {
                let (s, c, n, a) = self.step_axes(self.active, input, pose, setpoint, dt);
                saturated = s;
                in_contact = c;
                along_n = n;
                correction = a;
            }
        }
        ControlOutput {
            correction,
            setpoint,
            in_contact,
            saturated,
            law: self.kind,
            along_n,
            gain: self.contact_gain().unwrap_or(0.0),
            setpoint_refused,
            task_refused,
        }
    }

    /// The robot program's selection and targets (`TaskInput`): a valid
    /// selection takes effect now — an axis switched on re-bases its law on
    /// the command it holds (the next step sends that again: bumpless), one
    /// switched off keeps its correction; a valid target replaces the axis's
    /// setpoint. `false` when any of them was refused (the last valid stays).
    fn take_task(&mut self, pose: &TaskInput) -> bool {
        let mut ok = true;
        if let Some(v) = pose.selection {
            match selection_mask(v, self.available) {
                Some(mask) => {
                    for (k, ch) in self.channels.iter_mut().enumerate() {
                        if mask[k] && !self.active[k] {
                            ch.resumed = true;
                        }
                    }
                    self.active = mask;
                }
                None => ok = false,
            }
        }
        for k in 0..6 {
            if let Some(v) = pose.targets[k] {
                if self.available[k] && setpoint_in_range(v, self.target_bounds[k]) {
                    self.targets[k] = Some(v);
                } else {
                    ok = false;
                }
            }
        }
        ok
    }

    /// Per-axis mode: each selected axis's law in the task frame, the
    /// correction in `RKorr`'s frame (the base: X Y Z offsets and the A B C
    /// of the commanded orientation minus the start's). Returns (saturated,
    /// in contact, the first selected axis's command, the correction).
    fn step_axes(
        &mut self,
        sel: [bool; 6],
        input: &ControlInput,
        pose: &TaskInput,
        setpoint: f64,
        dt: f64,
    ) -> (bool, bool, f64, [f64; 6]) {
        let rotational = self.available[3..].iter().any(|s| *s);
        let tool = self.frame == TaskFrame::Tool;
        let start_r = pose.start.map(|p| self.start_rot.get([p[3], p[4], p[5]]));
        let actual_r = pose.actual.map(|p| self.actual_rot.get([p[3], p[4], p[5]]));
        let mut resent = None;
        if let (Some(c), Some(s)) = (self.resume_axes, start_r) {
            self.resume_axes = None;
            self.rebase_axes(&c, &s, sel);
            // Every channel holds this step: send the correction in force as it
            // was, bit for bit (the accumulators hold it to rounding).
            resent = Some(c);
        }
        // The frame's rotation into the base; without it (no pose) the
        // rotational axes and the tool frame hold what is in force.
        let to_base = if tool {
            actual_r
        } else {
            Some(Rotation3::identity())
        };
        let usable = input.force_usable && to_base.is_some() && (!rotational || start_r.is_some());
        let r = to_base.unwrap_or_else(Rotation3::identity);
        let w = &input.reaction_base;
        let o = &input.actual_offset;
        let (mut force, mut torque) = (
            Vector3::new(w[0], w[1], w[2]),
            Vector3::new(w[3], w[4], w[5]),
        );
        let mut offset = Vector3::new(o[0], o[1], o[2]);
        if tool {
            // The base frame's values as they are (bit for bit); the tool
            // frame's seen along the tool's axes of this cycle.
            force = r.inverse_transform_vector(&force);
            torque = r.inverse_transform_vector(&torque);
            offset = r.inverse_transform_vector(&offset);
        }
        if let Some(force_on) = self.turn_about_contact
            && usable
        {
            // The centre of pressure ρ (⊥ f) of the reaction f, τ = ρ × f about
            // the TCP: ρ = f × τ / |f|² (m → mm). Last cycle's turn Δφ moved it
            // by Δφ × ρ: the pressed axes follow it back.
            let f2 = force.norm_squared();
            if f2 > force_on * force_on {
                let rho = force.cross(&torque) * (1e3 / f2);
                let moved = self.last_turn.cross(&rho);
                for k in 0..3 {
                    if sel[k] {
                        self.channels[k].pivot -= moved[k];
                    }
                }
            }
        }
        let (mut saturated, mut in_contact) = (false, false);
        let mut first = None;
        let mut step = [0.0; 6];
        for (k, ch) in self.channels.iter_mut().enumerate() {
            if !sel[k] {
                continue;
            }
            let (f, position) = if k < 3 {
                // Pressing force positive: −reaction (N), position along the axis.
                (-force[k], offset[k])
            } else {
                // Pressing torque positive: −reaction about the axis (N·m).
                (-torque[ROT_COMPONENT[k - 3]], o[k])
            };
            let before = ch.last;
            let axis_setpoint = self.targets[k].or(ch.own_setpoint).unwrap_or(setpoint);
            let (v, s) = run(ch, f, position, [0.0; 3], axis_setpoint, usable, dt);
            saturated |= s;
            if !ch.law.is_torque() {
                in_contact |= ch.in_contact();
            }
            step[k] = v - before;
            first.get_or_insert(v);
        }
        let mut correction = [0.0; 6];
        if tool {
            self.acc_translation += r * Vector3::new(step[0], step[1], step[2]);
            correction[..3].copy_from_slice(self.acc_translation.as_slice());
        } else {
            // An axis switched off keeps the correction it reached.
            for (c, ch) in correction[..3].iter_mut().zip(&self.channels) {
                *c = ch.last;
            }
        }
        self.last_turn = Vector3::zeros();
        for (i, c) in ROT_COMPONENT.iter().enumerate() {
            self.last_turn[*c] = step[3 + i].to_radians();
        }
        if rotational && let Some(s) = start_r {
            let mut phi = Vector3::zeros();
            for (i, c) in ROT_COMPONENT.iter().enumerate() {
                if self.available[3 + i] {
                    phi[*c] = if tool {
                        step[3 + i]
                    } else {
                        self.channels[3 + i].last
                    };
                }
            }
            let phi = phi.map(f64::to_radians);
            self.acc_rotation = if tool {
                Rotation3::from_scaled_axis(r * phi) * self.acc_rotation
            } else {
                Rotation3::from_scaled_axis(phi)
            };
            let abc = abc_from_rotation(&(self.acc_rotation * s));
            let p = pose.start.unwrap_or_default();
            for i in 0..3 {
                correction[3 + i] = wrap_deg(abc[i] - p[3 + i]);
            }
        }
        if let Some(c) = resent {
            correction = c;
        }
        (saturated, in_contact, first.unwrap_or(0.0), correction)
    }

    /// A resumed per-axis session: the accumulators from the correction in
    /// force, the channels' commands from them (base frame: the offsets and
    /// the rotation vector; tool frame: increments from zero).
    fn rebase_axes(&mut self, c: &[f64; 6], start: &Rotation3<f64>, sel: [bool; 6]) {
        self.acc_translation = Vector3::new(c[0], c[1], c[2]);
        let p = abc_from_rotation(start);
        let commanded = crate::kin::pose::rotation_from_abc(p[0] + c[3], p[1] + c[4], p[2] + c[5]);
        self.acc_rotation = commanded * start.inverse();
        let phi = self.acc_rotation.scaled_axis().map(f64::to_degrees);
        for (k, ch) in self.channels.iter_mut().enumerate() {
            ch.last = match (self.frame, k) {
                (TaskFrame::Tool, _) => 0.0,
                (TaskFrame::Base, 0..3) => c[k],
                (TaskFrame::Base, _) if sel[k] => phi[ROT_COMPONENT[k - 3]],
                _ => 0.0,
            };
        }
    }

    /// Back to the state at RSI start (zero correction, free space).
    pub fn reset(&mut self) {
        for ch in &mut self.channels {
            ch.law.reset();
            ch.contact.reset();
            if let Some(a) = &mut ch.approach {
                a.reset();
            }
            if let Some(t) = &mut ch.tracking {
                t.reset();
            }
            ch.feed_forward = 0.0;
            ch.last = 0.0;
            ch.resumed = false;
        }
        self.last_external = None;
        self.acc_translation = Vector3::zeros();
        self.acc_rotation = Rotation3::identity();
        self.resume_axes = None;
        self.last_turn = Vector3::zeros();
        self.active = self.available;
        self.targets = [None; 6];
        for ch in &mut self.channels {
            ch.pivot = 0.0;
        }
    }

    /// Continues a session that a previous gateway process ran (a restart
    /// during a running RSI session, `cycle::restart`): `correction` is the
    /// absolute correction in force (what the robot applies). The next step
    /// sends it again and re-bases each law on that step's real force and
    /// position (the bumpless transfer the approach's landing uses); from
    /// then on the law runs as before.
    pub fn resume(
        &mut self,
        correction: &[f64; 6],
        in_contact: bool,
        gain: f64,
        setpoint: Option<f64>,
    ) {
        self.reset();
        self.last_external = setpoint.filter(|v| v.is_finite() && v.abs() <= self.setpoint_bound);
        if gain > 0.0 && self.contact_gain().is_some_and(|g| g != gain) {
            self.set_contact_gain(gain, 0.0);
        }
        let along = match self.space {
            TaskSpace::Contact(n) => {
                Some(correction[0] * n[0] + correction[1] * n[1] + correction[2] * n[2])
            }
            TaskSpace::Axes(_) => None,
        };
        if along.is_none() {
            self.resume_axes = Some(*correction);
        }
        for (k, ch) in self.channels.iter_mut().enumerate() {
            let v = along.unwrap_or(correction[k]);
            ch.last = v;
            ch.resumed = true;
            ch.contact.set(in_contact);
            if let Some(a) = &mut ch.approach {
                a.resume(v, in_contact);
            }
        }
    }

    /// The robot model the approach's landing predicts with (the `[cell]` prior, or
    /// the identified `T_Rob`, `T_d`, s) and the environment stiffness prior, N/mm.
    /// Out-of-range values are ignored.
    pub(crate) fn set_cell(&mut self, time_constant: f64, dead_time: f64, stiffness: f64) {
        let model = LagModel::new(time_constant, dead_time, self.dt);
        for ch in &mut self.channels {
            if let Some(t) = &mut ch.tracking {
                t.set_cell(stiffness, time_constant, dead_time);
            }
            if let Some(a) = &mut ch.approach {
                if let Some(m) = model {
                    a.set_model(m);
                }
                a.set_stiffness_prior(stiffness);
            }
        }
    }

    /// Cycles by which the measured force lags `RIst` (identified), for the landing's
    /// surface fit.
    pub(crate) fn set_force_lag(&mut self, cycles: usize) {
        for ch in &mut self.channels {
            if let Some(a) = &mut ch.approach {
                a.set_force_lag(cycles);
            }
        }
    }

    /// The adaptable contact gain of the first force-controlled axis (d_contact,
    /// ki_contact or c), if the law has one.
    pub(crate) fn contact_gain(&self) -> Option<f64> {
        self.first_channel().and_then(|ch| ch.law.contact_gain())
    }

    /// Sets the contact gain of every axis (adaptive gains); bumpless. `force` is the
    /// current pressing force (stiffness re-bases F/c with it).
    pub(crate) fn set_contact_gain(&mut self, gain: f64, force: f64) {
        for ch in &mut self.channels {
            ch.law.set_contact_gain(gain, force);
        }
    }

    /// The last run-time setpoint from the telegram inside its bound.
    pub fn external_setpoint(&self) -> Option<f64> {
        self.last_external
    }

    fn first_channel(&self) -> Option<&Channel> {
        match self.space {
            TaskSpace::Contact(_) => self.channels.first(),
            TaskSpace::Axes(sel) => self
                .channels
                .iter()
                .zip(sel)
                .find(|(_, s)| *s)
                .map(|(ch, _)| ch),
        }
    }
}

impl Channel {
    fn in_contact(&self) -> bool {
        match &self.approach {
            Some(a) => a.in_contact(),
            None => self.contact.in_contact(),
        }
    }
}

/// Runs one axis: hold on unusable input, else contact → law → limits → anti-windup.
fn run(
    ch: &mut Channel,
    force: f64,
    position: f64,
    tangential: [f64; 3],
    setpoint: f64,
    usable: bool,
    dt: f64,
) -> (f64, bool) {
    if !(usable && force.is_finite() && position.is_finite()) {
        if let Some(a) = &mut ch.approach {
            a.sent(ch.last);
        }
        return (ch.last, false);
    }
    let detected = ch.contact.update(force);
    let in_contact = match &mut ch.approach {
        Some(a) => a.observe(force, position, dt),
        None => detected,
    };
    let input = AxisInput {
        force,
        position,
        setpoint,
        in_contact,
        dt,
    };
    if std::mem::take(&mut ch.resumed) {
        ch.law.rebase(ch.last - ch.feed_forward, &input);
        if let Some(a) = &mut ch.approach {
            a.sent(ch.last);
        }
        return (ch.last, false);
    }
    // The law runs in the frame that moves with the tracked surface.
    let mut ff = match &mut ch.tracking {
        Some(t) => t.update(force, position, tangential, in_contact, dt),
        None => 0.0,
    };
    if ch.pivot != 0.0 {
        ff += ch.pivot;
    }
    ch.feed_forward = ff;
    let raw = ch.law.step(&input) + ff;
    let target = ch.law.target(setpoint, ch.d_nominal);
    let law_step = ch.limit.max_rate * dt;
    let landing = ch.approach.as_mut().and_then(|a| {
        a.command(&ApproachInput {
            force,
            position,
            law_command: raw,
            previous: ch.last,
            target,
            law_step,
        })
    });
    let (out, clipped) = match landing {
        Some(u) => {
            // A landing step moves the command back towards the robot; it may be as
            // large as the reply guard allows (`landing_step`), never larger.
            let limit = AxisLimit {
                max_abs: ch.limit.max_abs,
                max_rate: ch.landing_step / dt,
            };
            let (out, clipped) = limit.apply(u, ch.last, dt);
            ch.law.rebase(out - ff, &input);
            (out, clipped)
        }
        None => {
            let (out, clipped) = ch.limit.apply(raw, ch.last, dt);
            if clipped {
                ch.law.track(setpoint, out - ff);
            }
            (out, clipped)
        }
    };
    if let Some(a) = &mut ch.approach {
        a.sent(out);
    }
    ch.last = out;
    (out, clipped)
}

/// An angle difference in (−180°, 180°].
fn wrap_deg(d: f64) -> f64 {
    let w = d - 360.0 * (d / 360.0).round();
    if w <= -180.0 { w + 360.0 } else { w }
}
