//! Axis corrections (`AK.A1..A6`): the law's Cartesian correction, bounded by the
//! reply guard, mapped to axis angles through the kinematics at the current pose.
//!
//! At the session's first telegram the start axes are taken from `ASPos` (what the
//! controller adds `#ABSOLUTE` corrections to), else `AIPos`, and the start pose is
//! their forward kinematics. Every later telegram: target = start pose ⊕ ΔX (X Y Z
//! added, A B C added, as the mock and a Cartesian `RKorr` apply them), its axis
//! angles by Newton's method from the last commanded ones (the same branch,
//! continuous), then
//!
//! - absolute mode: AK = target axes − start axes;
//! - relative mode: AK = the increment since the previous reply.
//!
//! Before the first non-zero correction, the start pose must agree with the pose
//! the controller reports for the same axes (`RSol` for `ASPos`, `RIst` for
//! `AIPos`) within `robot.model_tolerance`: a model, tool or base that does not
//! match the arm would send every correction the wrong way (the review measured
//! 351 N against a 50 N target with a KR 6 model on a KR 16).
//!
//! A target beyond a software limit, too close to a singularity or out of reach is
//! never sent: the mapping holds (absolute: the last AK again; relative: zeros) and
//! latches a [`StopReason`] that the endpoint sends as `Stop` = 1 with the reason in
//! `EStr`. The [`JointGuard`] bounds every step. No allocation.

use crate::config::CorrectionMode;
use crate::cycle::guard::JointGuard;
use crate::cycle::{RobotState, StopReason};
use crate::kin::{Axes, Robot, Violation, iso_from_pose};

/// The axis angles and pose of the session's start.
#[derive(Debug, Clone, Copy)]
struct Start {
    axes: Axes,
    pose: [f64; 6],
    /// Distance (mm) between `pose` and the controller's pose for the axes.
    model_error: Option<f64>,
}

/// What one telegram's mapping decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStep {
    /// The AK values for the wire (absolute or relative per the mode), deg.
    pub sent: [f64; 6],
    /// Total axis correction from the start axes, deg.
    pub absolute: [f64; 6],
    /// The joint guard cut the step.
    pub clipped: bool,
    /// The mapping's latched stop, if any.
    pub stop: Option<StopReason>,
}

/// The per-session mapping of Cartesian corrections to axis corrections.
#[derive(Debug, Clone)]
pub struct AxisMapper {
    robot: Robot,
    mode: CorrectionMode,
    guard: JointGuard,
    start: Option<Start>,
    stop: Option<StopReason>,
}

impl AxisMapper {
    /// A mapper for `robot` at a controller cycle of `cycle_s` seconds.
    pub fn new(robot: Robot, mode: CorrectionMode, cycle_s: f64) -> Self {
        let guard = JointGuard::new(robot.max_joint_rate(), cycle_s);
        Self {
            robot,
            mode,
            guard,
            start: None,
            stop: None,
        }
    }

    /// A new session: new start axes, zero correction, the latch cleared (it is
    /// decided again on the new start).
    pub(crate) fn new_session(&mut self) {
        self.start = None;
        self.stop = None;
        self.guard.new_session();
    }

    /// The cycle cleared its latched stop (operator reset): map again.
    pub(crate) fn clear_stop(&mut self) {
        self.stop = None;
    }

    /// The latched stop, if any.
    pub fn stop(&self) -> Option<StopReason> {
        self.stop
    }

    /// Axis angles the session started at (deg), once known.
    pub fn start_axes(&self) -> Option<Axes> {
        self.start.map(|s| s.axes)
    }

    /// The largest AK step per reply (deg).
    pub fn max_step(&self) -> [f64; 6] {
        self.guard.max_step()
    }

    /// The wire values of a reply that must not advance (a duplicate or stale
    /// telegram, or a hold): the last absolute correction, or no increment.
    pub fn hold(&self) -> [f64; 6] {
        match self.mode {
            CorrectionMode::Absolute => self.guard.last(),
            CorrectionMode::Relative => [0.0; 6],
        }
    }

    fn held(&self) -> AxisStep {
        AxisStep {
            sent: self.hold(),
            absolute: self.guard.last(),
            clipped: false,
            stop: self.stop,
        }
    }

    fn latch(&mut self, reason: StopReason) -> AxisStep {
        self.stop.get_or_insert(reason);
        self.held()
    }

    /// Maps the (guarded, absolute) Cartesian correction of this telegram.
    pub fn advance(&mut self, state: &RobotState, cartesian: &[f64; 6]) -> AxisStep {
        if self.stop.is_some() {
            return self.held();
        }
        let previous = self.guard.last();
        let moving = cartesian.iter().chain(previous.iter()).any(|v| *v != 0.0);
        if self.start.is_none() {
            // The axes and the controller's TCP pose for the same instant.
            let (axes, reported) = match state.axes_programmed {
                Some(a) => (Some(a), state.programmed.or(state.actual)),
                None => (state.axes_actual, state.actual.or(state.programmed)),
            };
            match axes.map(|a| (a, self.robot.fk(&a))) {
                Some((axes, Ok(pose))) => {
                    let model_error = reported.map(|r| {
                        ((pose[0] - r[0]).powi(2)
                            + (pose[1] - r[1]).powi(2)
                            + (pose[2] - r[2]).powi(2))
                        .sqrt()
                    });
                    self.start = Some(Start {
                        axes,
                        pose,
                        model_error,
                    });
                }
                // Zero needs no kinematics: `none`, or a law still taring.
                _ if !moving => return self.held(),
                _ => return self.latch(StopReason::Kinematics),
            }
        }
        let Some(start) = self.start else {
            return self.held();
        };
        if !moving {
            return self.held();
        }
        if start
            .model_error
            .is_some_and(|e| e.is_nan() || e > self.robot.model_tolerance())
        {
            return self.latch(StopReason::ModelMismatch);
        }
        let target: [f64; 6] = std::array::from_fn(|i| start.pose[i] + cartesian[i]);
        let seed: Axes = std::array::from_fn(|i| start.axes[i] + previous[i]);
        let q = match self.robot.ik_near(&iso_from_pose(&target), &seed) {
            Ok(q) => q,
            Err(_) => return self.latch(StopReason::Kinematics),
        };
        match self.robot.guard(&q) {
            Ok(()) => {}
            Err(Violation::Limit(l)) => {
                return self.latch(StopReason::JointLimit {
                    axis: u8::try_from(l.axis).unwrap_or(u8::MAX),
                    above: l.above,
                });
            }
            Err(Violation::Singular(s)) => return self.latch(StopReason::Singularity(s)),
        }
        let desired: [f64; 6] = std::array::from_fn(|i| q[i] - start.axes[i]);
        let (absolute, clipped) = self.guard.bound(desired);
        let sent = match self.mode {
            CorrectionMode::Absolute => absolute,
            CorrectionMode::Relative => std::array::from_fn(|i| absolute[i] - previous[i]),
        };
        AxisStep {
            sent,
            absolute,
            clipped,
            stop: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kin::{RobotConfig, RobotModel, Singularity};

    fn mapper(mode: CorrectionMode) -> AxisMapper {
        AxisMapper::new(Robot::preset(RobotModel::Kr16_2).unwrap(), mode, 0.012)
    }

    /// The scenarios' start: tool pointing down 500 mm in front of the KR 16-2.
    fn start(m: &AxisMapper) -> (Axes, RobotState) {
        let axes = m
            .robot
            .ik(
                &[500.0, 0.0, 800.0, 0.0, 0.0, 180.0],
                &[0.0, -90.0, 90.0, 0.0, 45.0, 0.0],
            )
            .unwrap();
        let state = RobotState {
            axes_programmed: Some(axes),
            axes_actual: Some(axes),
            ..RobotState::default()
        };
        (axes, state)
    }

    #[test]
    fn a_model_that_does_not_match_the_arm_stops_before_the_first_move() {
        let down = [0.0, 0.0, -0.1, 0.0, 0.0, 0.0];
        // The controller's pose for these axes agrees with the model (3 mm:
        // a tool calibrated to a few mm is fine).
        let mut m = mapper(CorrectionMode::Absolute);
        let (_, mut state) = start(&m);
        state.programmed = Some([500.0, 0.0, 803.0, 0.0, 0.0, 180.0]);
        assert_eq!(m.advance(&state, &down).stop, None);
        // The controller reports a TCP 120 mm away (another arm, another tool).
        let mut m = mapper(CorrectionMode::Absolute);
        let (_, mut state) = start(&m);
        state.programmed = Some([500.0, 0.0, 680.0, 0.0, 0.0, 180.0]);
        // Zero needs nothing; the first non-zero correction is never sent.
        assert_eq!(m.advance(&state, &[0.0; 6]).stop, None);
        let step = m.advance(&state, &down);
        assert_eq!(step.stop, Some(StopReason::ModelMismatch));
        assert_eq!(step.sent, [0.0; 6]);
        // Without RSol, RIst is compared (and without either, nothing is).
        let mut m = mapper(CorrectionMode::Absolute);
        let (_, mut state) = start(&m);
        state.axes_programmed = None;
        state.actual = Some([560.0, 0.0, 800.0, 0.0, 0.0, 180.0]);
        assert_eq!(
            m.advance(&state, &down).stop,
            Some(StopReason::ModelMismatch)
        );
    }

    #[test]
    fn zero_needs_no_kinematics_and_no_joint_data() {
        let mut m = mapper(CorrectionMode::Absolute);
        let step = m.advance(&RobotState::default(), &[0.0; 6]);
        assert_eq!(step.sent, [0.0; 6]);
        assert_eq!(step.stop, None);
        // A correction without AIPos/ASPos cannot be mapped: hold and stop.
        let step = m.advance(&RobotState::default(), &[0.0, 0.0, -0.1, 0.0, 0.0, 0.0]);
        assert_eq!(step.sent, [0.0; 6]);
        assert_eq!(step.stop, Some(StopReason::Kinematics));
    }

    #[test]
    fn absolute_and_relative_reach_start_plus_the_cartesian_correction() {
        for mode in [CorrectionMode::Absolute, CorrectionMode::Relative] {
            let mut m = mapper(mode);
            let (q0, state) = start(&m);
            let mut total = [0.0; 6];
            for k in 1..=50 {
                let dz = -0.05 * f64::from(k);
                let step = m.advance(&state, &[0.0, 0.0, dz, 0.0, 0.0, 0.0]);
                assert_eq!(step.stop, None);
                assert!(!step.clipped);
                for (t, s) in total.iter_mut().zip(step.sent) {
                    *t = match mode {
                        CorrectionMode::Absolute => s,
                        CorrectionMode::Relative => *t + s,
                    };
                }
                let q: Axes = std::array::from_fn(|i| q0[i] + total[i]);
                let p = m.robot.fk(&q).unwrap();
                let want = [500.0, 0.0, 800.0 + dz, 0.0, 0.0, 180.0];
                for i in 0..3 {
                    assert!((p[i] - want[i]).abs() < 1e-9, "{mode:?} {k}: {p:?}");
                }
            }
        }
    }

    #[test]
    fn a_target_beyond_a_limit_or_near_a_singularity_holds_and_stops() {
        // A software limit narrowed around the start: A3 may not grow by 0.5°.
        let robot = Robot::preset(RobotModel::Kr16_2).unwrap();
        let (q0, state) = start(&mapper(CorrectionMode::Absolute));
        let mut limits = *robot.joint_limits();
        limits[2][1] = q0[2] + 0.5;
        let narrow = Robot::new(&RobotConfig {
            joint_limits: Some(limits),
            ..RobotConfig::default()
        })
        .unwrap();
        let mut m = AxisMapper::new(narrow, CorrectionMode::Absolute, 0.012);
        let mut last = [0.0; 6];
        let mut stopped = None;
        for k in 1..=400 {
            // Down towards the robot's base: A3 opens.
            let step = m.advance(
                &state,
                &[-0.2 * f64::from(k), 0.0, -0.2 * f64::from(k), 0.0, 0.0, 0.0],
            );
            if step.stop.is_some() {
                stopped = Some(step);
                break;
            }
            last = step.sent;
        }
        let step = stopped.expect("the limit stops the mapping");
        assert_eq!(
            step.stop,
            Some(StopReason::JointLimit {
                axis: 2,
                above: true
            })
        );
        assert_eq!(step.sent, last, "held the last correction");
        assert!(q0[2] + last[2] <= limits[2][1]);
        // Latched: a harmless correction is held too, until a new session.
        assert_eq!(m.advance(&state, &[0.0; 6]).sent, last);
        m.new_session();
        assert_eq!(m.advance(&state, &[0.0; 6]).stop, None);

        // Wrist: start with A5 at 3°, the singularity guard at 2°.
        let mut m = mapper(CorrectionMode::Relative);
        let q = [0.0, -90.0, 90.0, 0.0, 3.0, 0.0];
        let state = RobotState {
            axes_programmed: Some(q),
            ..RobotState::default()
        };
        let mut stop = None;
        for k in 1..=2000 {
            // Rotate the tool back towards A5 = 0 (B from 87° to 90°).
            let s = m.advance(&state, &[0.0, 0.0, 0.0, 0.0, 0.01 * f64::from(k), 0.0]);
            if s.stop.is_some() {
                assert_eq!(s.sent, [0.0; 6], "relative hold sends no increment");
                stop = s.stop;
                break;
            }
        }
        assert_eq!(stop, Some(StopReason::Singularity(Singularity::Wrist)));
    }

    #[test]
    fn every_step_is_bounded_by_the_joint_guard() {
        let mut m = mapper(CorrectionMode::Absolute);
        let (_, state) = start(&m);
        let bound = m.max_step();
        let mut prev = [0.0; 6];
        // 30 mm at once: the Cartesian guard would let through 3.6 mm; the joint
        // guard alone bounds each reply here.
        for _ in 0..100 {
            let s = m.advance(&state, &[30.0, 0.0, -30.0, 0.0, 0.0, 0.0]);
            for i in 0..6 {
                assert!((s.sent[i] - prev[i]).abs() <= bound[i] + 1e-12);
            }
            prev = s.sent;
        }
        // … and it arrives.
        let q0 = m.start_axes().unwrap();
        let q: Axes = std::array::from_fn(|i| q0[i] + prev[i]);
        let p = m.robot.fk(&q).unwrap();
        assert!(
            (p[0] - 530.0).abs() < 1e-9 && (p[2] - 770.0).abs() < 1e-9,
            "{p:?}"
        );
    }
}
