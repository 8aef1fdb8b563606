//! The pure per-telegram step: robot state (+ force sample) and `now` in, the
//! correction to send out. The same code runs behind real sockets in `serve`
//! and in the lockstep simulation, which is what makes the simulation a test
//! of the product rather than of a model of it.
//!
//! No allocation, no clock, no I/O: everything it needs is built in `new`.

pub mod endpoint;

use crate::config::{CorrectionMode, ScriptStep};

/// What the gateway knows about the robot after parsing one telegram.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotState {
    /// The telegram's IPOC.
    pub ipoc: u64,
    /// Actual Cartesian pose `RIst` X Y Z A B C (mm, deg), if sent.
    pub actual: Option<[f64; 6]>,
    /// Programmed pose `RSol`, if sent.
    pub programmed: Option<[f64; 6]>,
    /// `Delay D`: the controller's late-packet count, if sent.
    pub delay: Option<f64>,
    /// Run-time setpoint from the configured telegram field, if any.
    pub setpoint: Option<f64>,
    /// Controller cycles since the session's first telegram, counted from the
    /// IPOC (gaps included). Robot time is `cycle_index × cycle`: the
    /// controller's clock, not ours, so lockstep runs are deterministic.
    pub cycle_index: u64,
}

/// What one step decided.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CycleOutput {
    /// Values for the correction element X Y Z A B C, in the configured mode.
    pub correction: [f64; 6],
    /// Total correction from the start pose (absolute), mm / deg.
    pub absolute: [f64; 6],
    /// Robot time since the first telegram of the session, s.
    pub t: f64,
}

/// Correction source: a scripted profile or (later) a control law.
#[derive(Debug, Clone)]
enum Source {
    Zero,
    Script(Vec<(u64, [f64; 6])>),
}

/// The per-session cycle state.
#[derive(Debug, Clone)]
pub struct Cycle {
    mode: CorrectionMode,
    source: Source,
    cycle_ns: u64,
    sent_total: [f64; 6],
    start_pose: Option<[f64; 6]>,
}

impl Cycle {
    /// A cycle with a zero correction, or the scripted profile if non-empty.
    pub fn new(mode: CorrectionMode, cycle: std::time::Duration, script: &[ScriptStep]) -> Self {
        let source = if script.is_empty() {
            Source::Zero
        } else {
            Source::Script(
                script
                    .iter()
                    .map(|s| (s.at.as_nanos() as u64, s.correction))
                    .collect(),
            )
        };
        Self {
            mode,
            source,
            cycle_ns: cycle.as_nanos() as u64,
            sent_total: [0.0; 6],
            start_pose: None,
        }
    }

    /// Forgets the session (controller restarted RSI): time and totals restart.
    pub fn reset(&mut self) {
        self.sent_total = [0.0; 6];
        self.start_pose = None;
    }

    /// Pose at the first telegram of the session, if RIst is sent.
    pub fn start_pose(&self) -> Option<[f64; 6]> {
        self.start_pose
    }

    /// One telegram's worth of control.
    pub fn step(&mut self, state: &RobotState, _now_ns: u64) -> CycleOutput {
        if self.start_pose.is_none() {
            self.start_pose = state.actual;
        }
        let elapsed = state.cycle_index.saturating_mul(self.cycle_ns);
        let absolute = match &self.source {
            Source::Zero => [0.0; 6],
            Source::Script(steps) => steps
                .iter()
                .take_while(|(at, _)| *at <= elapsed)
                .last()
                .map_or([0.0; 6], |(_, c)| *c),
        };
        let correction = match self.mode {
            CorrectionMode::Absolute => absolute,
            CorrectionMode::Relative => std::array::from_fn(|i| absolute[i] - self.sent_total[i]),
        };
        self.sent_total = absolute;
        CycleOutput {
            correction,
            absolute,
            t: elapsed as f64 * 1e-9,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn script() -> Vec<ScriptStep> {
        vec![
            ScriptStep {
                at: Duration::from_millis(100),
                correction: [0.0, 0.0, -1.0, 0.0, 0.0, 0.0],
            },
            ScriptStep {
                at: Duration::from_millis(200),
                correction: [0.0, 0.0, -3.0, 0.0, 0.0, 0.0],
            },
        ]
    }

    #[test]
    fn zero_law_sends_zero() {
        let mut c = Cycle::new(CorrectionMode::Absolute, Duration::from_millis(12), &[]);
        assert_eq!(c.step(&RobotState::default(), 5).correction, [0.0; 6]);
    }

    #[test]
    fn script_absolute_and_relative() {
        let cycle = Duration::from_millis(12);
        let mut abs = Cycle::new(CorrectionMode::Absolute, cycle, &script());
        let mut rel = Cycle::new(CorrectionMode::Relative, cycle, &script());
        let mut rel_sum = 0.0;
        for k in 0..30u64 {
            let st = RobotState {
                cycle_index: k,
                ..RobotState::default()
            };
            let a = abs.step(&st, 0);
            let r = rel.step(&st, 0);
            rel_sum += r.correction[2];
            assert_eq!(a.absolute, r.absolute);
            assert!((rel_sum - a.correction[2]).abs() < 1e-12);
        }
        let late = RobotState {
            cycle_index: 40,
            ..RobotState::default()
        };
        assert_eq!(abs.step(&late, 0).correction[2], -3.0);
    }
}
